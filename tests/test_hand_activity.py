"""Hand activity (``hand_activity.py``: raised, reversals) and the verified method's hand check: known answers on
synthetic wrists, then the real waves and raises of bandai2."""

from __future__ import annotations

import numpy as np

from mocapsphere_core.methods.window_checks import CheckRows, Context, HandCheck
from checked_queries import with_and_without_checks
from mocapsphere_core.hand_activity import hand_reversals, wrist_raised


def wrists(seconds, fps, swings_per_s=0.0, amplitude=0.3, tremble=0.0, seed=0):
    """(frames, 6) hands rows: the left wrist swings sideways ``swings_per_s`` full cycles per second
    around x = 0.3 (leg lengths), the right one hangs still; ``tremble`` adds noise."""
    t = np.arange(int(seconds * fps)) / fps
    h = np.zeros((len(t), 6))
    h[:, 0] = 0.3 + amplitude * np.sin(2 * np.pi * swings_per_s * t)
    h[:, 1], h[:, 4], h[:, 3] = 0.7, -0.4, -0.3
    h += np.random.default_rng(seed).normal(scale=tremble, size=h.shape)
    return h


def test_a_swinging_hand_reverses_twice_per_cycle_and_a_still_one_never():
    fps = 30
    h = wrists(3.0, fps, swings_per_s=2.0)  # 6 cycles: 12 turning points, the first at 1/8 cycle
    flips = hand_reversals(h, np.zeros(len(h), int), np.full(len(h), 1 / fps))
    assert flips[:, 0].sum() == 12 and flips[:, 1].sum() == 0
    still = wrists(3.0, fps, tremble=0.002)  # a held hand trembles below MIN_SPEED: no reversal
    assert hand_reversals(still, np.zeros(len(still), int), np.full(len(still), 1 / fps)).sum() == 0


def test_reversals_never_span_two_motions():
    fps = 30
    a = wrists(1.0, fps, swings_per_s=0.0)
    a[:, 0] = np.linspace(0.0, 0.5, len(a))  # moving right to the end of motion 0
    b = a[::-1].copy()  # motion 1 moves left from the start
    rows = np.concatenate([a, b])
    motion = np.repeat([0, 1], len(a))
    assert hand_reversals(rows, motion, np.full(len(rows), 1 / fps)).sum() == 0


def test_hand_check_flags_windows_whose_hands_swing_differently():
    fps = 30
    wave, raise_ = wrists(3.0, fps, swings_per_s=2.0), wrists(3.0, fps)
    rows = np.concatenate([wave, raise_])
    motion = np.repeat([0, 1], len(wave))
    check = HandCheck(duration=3.0, context=Context(reach=0.0), raised=(True, False), reversals=(11.0, 0.0))
    rows_checked = CheckRows(np.zeros((len(rows), 4)), rows, np.zeros((len(rows), 1)), motion,
                             np.full(len(rows), 1 / fps))
    penalty, off = check.compare(rows_checked)
    assert not off[len(wave) - 1] and off[-1]  # the whole wave passes, the still hand fails
    assert not penalty.any()
    lowered = HandCheck(duration=3.0, context=Context(reach=0.0), raised=(False, False), reversals=(11.0, 0.0))
    assert lowered.compare(rows_checked)[1][len(wave) - 1]


def test_raised_wrists():
    h = wrists(1.0, 30)  # left wrist at y 0.7, right at -0.4
    np.testing.assert_array_equal(wrist_raised(h)[0], [1.0, 0.0])


def test_real_raises_keep_to_their_hands(bandai2):
    index, labels = bandai2
    wrong = {True: 0, False: 0}
    for side, found in with_and_without_checks(index, labels, lambda lab: lab.startswith("raise-up")):
        for checked in (True, False):
            wrong[checked] += sum(lab.startswith("raise-up") and lab != side for lab in found[checked])
    # 42 queries: raises of the other hand(s) are dropped (the raised-hands test)
    assert wrong[True] < 0.2 * wrong[False], wrong


def test_real_left_waves_no_longer_find_left_raises(bandai2):
    index, labels = bandai2
    counts = {True: {}, False: {}}
    for _, found in with_and_without_checks(index, labels, lambda lab: lab == "wave-left-hand"):
        for checked in (True, False):
            for lab in found[checked]:
                counts[checked][lab] = counts[checked].get(lab, 0) + 1
    # 14 queries: the check drops most of the raises of the same hand and keeps most waves.
    assert counts[True].get("raise-up-left-hand", 0) < 0.5 * counts[False]["raise-up-left-hand"], counts
    assert counts[True]["wave-left-hand"] >= 0.9 * counts[False]["wave-left-hand"], counts
