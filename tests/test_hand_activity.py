"""Hand activity (``hand_activity.py``: raised, reversals, lead) and the verified method's hand checks: known
answers on synthetic wrists, then the real waves and raises of bandai2 and the dribbles of CMU."""

from __future__ import annotations

import numpy as np

from mocapsphere_core.methods.window_checks import CheckRows, Context, HandCheck, HandLeadCheck, query_checks
from mocapsphere_core.methods.verified import query_weights
from checked_queries import tally_with_and_without_checks, with_and_without_checks
from mocapsphere_core.hand_activity import LEAD, column_steps, hand_lead, hand_reversals, wrist_paths, wrist_raised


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
    wrong, _ = tally_with_and_without_checks(index, labels, lambda lab: lab.startswith("raise-up"),
                                             lambda q, m: m.startswith("raise-up") and m != q)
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


def dribbling(seconds, fps, hand="left", vertical=0.25, swing=0.1):
    """(frames, 6) hands rows of a walk at 1 cycle/s whose ``hand`` bounces a ball (up and down
    ``vertical`` leg lengths, 2 bounces per cycle) while the other swings forwards and back ``swing``."""
    t = np.arange(int(seconds * fps)) / fps
    h = np.zeros((len(t), 6))
    h[:, [0, 3]] = 0.3, -0.3
    bounce, other = (0, 3) if hand == "left" else (3, 0)
    h[:, bounce + 1] = -0.1 + vertical * np.abs(np.sin(2 * np.pi * t))
    h[:, bounce + 2] = 0.2 + 0.3 * vertical * np.sin(2 * np.pi * t)
    h[:, other + 1] = -0.4
    h[:, other + 2] = swing * np.sin(2 * np.pi * t)
    return h


def test_wrist_paths_sum_each_wrists_travel_and_never_span_two_motions():
    h = np.zeros((4, 6))
    h[:, 1] = [0.0, 0.3, 0.3, 0.7]  # left wrist up 0.3, still, then (next motion) 0.4 more
    h[:, 5] = [0.0, 0.0, 0.4, 0.4]
    paths = wrist_paths(h, np.array([0, 0, 0, 1]))
    np.testing.assert_allclose(paths, [[0, 0], [0.3, 0], [0, 0.4], [0, 0]])


def test_a_bouncing_hand_leads_and_a_walks_arm_swing_does_not():
    fps = 120
    left, right = hand_lead(dribbling(4.0, fps)), hand_lead(dribbling(4.0, fps, hand="right"))
    assert left >= LEAD and right <= -LEAD and left == -right
    walk = np.zeros((4 * fps, 6))
    t = np.arange(len(walk)) / fps
    walk[:, 2], walk[:, 5] = 0.2 * np.sin(2 * np.pi * t), -0.2 * np.sin(2 * np.pi * t)  # arms swing alike
    assert hand_lead(walk) == 0.0
    walk[:, 5] *= 0.3  # one arm swings far more, forwards and back: not up and down, not hand-led
    assert hand_lead(walk) == 0.0
    assert hand_lead(dribbling(4.0, fps, vertical=0.05, swing=0.1)) == 0.0  # both hands move about alike


def test_hand_lead_check_keeps_a_bouncing_hand_either_one_and_drops_an_arm_swinging_forwards_and_back():
    fps = 30
    t = np.arange(3 * fps) / fps
    walk = np.zeros((len(t), 6))
    walk[:, 2], walk[:, 5] = 0.2 * np.sin(2 * np.pi * t), -0.06 * np.sin(2 * np.pi * t)  # the left arm swings more
    rows = np.concatenate([dribbling(3.0, fps), dribbling(3.0, fps, hand="right"), dribbling(3.0, fps, swing=0.5),
                           walk, dribbling(3.0, fps, vertical=0.05, swing=0.1)])
    motion = np.repeat([0, 1, 2, 3, 4], 3 * fps)
    checked = CheckRows(np.zeros((len(rows), 4)), rows, np.zeros((len(rows), 1)), motion, np.full(len(rows), 1 / fps))
    for lead in (1.0, -1.0):  # the query's leading hand does not matter
        penalty, off = HandLeadCheck(duration=2.0, lead=lead).compare(checked)
        ends = (np.arange(1, 6) * 3 * fps - 1).tolist()
        # bouncing left, bouncing right: kept; the other arm swinging far more forwards and back, a walk
        # whose left arm swings more, both hands moving about alike: dropped
        assert off[ends].tolist() == [False, False, True, True, True]
        assert not penalty.any()


def test_column_steps_are_each_columns_change_within_a_motion():
    h = np.zeros((4, 6))
    h[:, 1] = [0.0, 0.3, 0.1, 0.7]
    h[:, 5] = [0.0, -0.2, -0.2, 0.4]
    steps = column_steps(h, np.array([0, 0, 0, 1]))
    want = np.zeros((4, 6))
    want[1:3, 1], want[1, 5] = [0.3, 0.2], 0.2  # the fourth row starts a motion: 0
    np.testing.assert_allclose(steps, want)


def test_a_hand_led_travelling_query_ignores_its_direction_and_checks_the_leading_hand():
    fps = 120
    hands = dribbling(4.0, fps)
    channels = np.zeros((len(hands), 4), np.float32)
    channels[:, 0], channels[:, 1] = 1.2, 1.2  # travels straight ahead at 1.2 legs/s
    w = query_weights(channels, (0, len(hands) - 1), hands)
    plain = query_weights(channels, (0, len(hands) - 1))
    assert w[1] == w[2] == 0.0 and plain[1] > 0 and w[0] == plain[0] and w[3] == plain[3]
    checks = query_checks(channels, hands, np.zeros((len(hands), 1)), (0, len(hands) - 1), (0, len(hands) - 1),
                          1 / fps, w, 4)
    assert [type(c).__name__ for c in checks] == ["HandCheck", "HandLeadCheck"] and checks[1].lead > 0
    standing = channels.copy()
    standing[:, :2] = 0.0
    checks = query_checks(standing, hands, np.zeros((len(hands), 1)), (0, len(hands) - 1), (0, len(hands) - 1),
                          1 / fps, query_weights(standing, (0, len(hands) - 1), hands), 4)
    assert [type(c).__name__ for c in checks] == ["HandCheck"]  # a gesture made standing: no lead check


def test_real_backwards_dribble_finds_the_dribbles_of_every_direction_and_no_walk(cmu):
    from mocapsphere_core.evaluate import label_of, loo_query
    from mocapsphere_core.query import run_query

    index, labels = cmu
    q, feats = loo_query(index, index.find("bvh/06_06.bvh"), "verified")
    result = run_query(index, q, clip_features=feats)
    found = {m.file: label_of(m.file, labels) for m in result.at_delta()}
    dribbles = {f for f, lab in found.items() if lab == "dribble"} - {"bvh/06_06.bvh"}
    # forwards (06_02-06_05), backwards (06_07), sideways (06_08, 06_09) and about (06_10, 06_11)
    assert len(dribbles) >= 8 and {"bvh/06_03.bvh", "bvh/06_08.bvh", "bvh/06_10.bvh"} <= dribbles
    assert "walk" not in found.values()


def test_wrist_paths_are_the_norms_of_the_column_changes_bit_for_bit():
    """``wrist_paths`` sums each wrist's squared changes in ``(n,)`` temporaries (a 4M-frame dribble
    query verifies 1.25M rows): the same bits as ``np.linalg.norm`` over the wrist's 3 columns."""
    from mocapsphere_core.hand_activity import column_changes

    rng = np.random.default_rng(1)
    hands = rng.normal(size=(5000, 6)).astype(np.float32)
    motion = np.sort(rng.integers(0, 40, len(hands)))
    changes = column_changes(hands, motion)
    want = np.linalg.norm(changes.reshape(len(changes), 2, 3), axis=2)
    assert np.array_equal(wrist_paths(hands, motion), want)
    assert np.array_equal(wrist_paths(hands, motion, changes), want)
    assert not wrist_paths(hands, motion)[np.flatnonzero(np.diff(motion, prepend=-1))].any()  # motion starts


def test_window_wrist_sums_are_the_window_sums_of_paths_and_steps_bit_for_bit():
    """``window_wrist_sums`` (the match's lead check: one ``(n,)`` column at a time) gives the bits of
    ``window_sum`` over ``wrist_paths`` and ``column_steps`` of the same rows, for windows anywhere in
    any motion, and holds a few ``(n,)`` float64 arrays at once, not the ``(n, 16)`` of the sums."""
    import tracemalloc

    from mocapsphere_core.hand_activity import column_steps, window_wrist_sums
    from mocapsphere_core.root_checks import window_around, window_sum

    rng = np.random.default_rng(2)
    hands = rng.normal(size=(200_000, 6)).astype(np.float32)
    motion = np.sort(rng.integers(0, 300, len(hands)))
    at = np.sort(rng.choice(len(hands), 500, replace=False))
    span = rng.integers(1, 400, at.size)
    lo, hi = window_around(motion, span - 1, np.zeros(at.size, np.int64), at=at)
    tracemalloc.start()
    paths, steps = window_wrist_sums(hands, motion, lo, hi)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    np.testing.assert_array_equal(paths, window_sum(wrist_paths(hands, motion), lo, hi))
    np.testing.assert_array_equal(steps, window_sum(column_steps(hands, motion), lo, hi))
    assert peak < 5 * 8 * len(hands)  # bytes: four (n,) float64 columns at once (the sums held sixteen)


def test_a_wrist_is_raised_above_the_float64_threshold_whatever_the_rows_dtype():
    """``wrist_raised`` compares float32 rows in float32 (no float64 copy) with the answer of the
    float64 threshold, on every float32 within 50 ulps of ``RAISED_HEIGHT`` (0.2 rounds up in float32,
    to 0.2000000030: that float32 is above it, the one below is not), and float64 rows as they are."""
    from mocapsphere_core.hand_activity import HEIGHT, RAISED_HEIGHT, wrist_raised

    near = np.float32(RAISED_HEIGHT)
    heights = near + (np.arange(-50, 51) * np.spacing(near)).astype(np.float32)
    rows = np.zeros((len(heights), 6), np.float32)
    rows[:, HEIGHT[0]], rows[:, HEIGHT[1]] = heights, heights[::-1]
    want = rows[:, list(HEIGHT)].astype(np.float64) > RAISED_HEIGHT
    assert want[50, 0] and not want[49, 0] and want.sum() == 2 * 51
    np.testing.assert_array_equal(wrist_raised(rows), want)
    np.testing.assert_array_equal(wrist_raised(rows.astype(np.float64)), want)


def test_a_standing_query_judges_only_the_hands_it_clearly_raises_or_lowers():
    """A standing query's hand raised on a share of its context between ``RAISED_FRACTION`` and
    ``CLEARLY_RAISED`` is not judged (``raised`` None for it): a match is not dropped for doing either
    with that hand; below, the hand is lowered, from ``CLEARLY_RAISED`` raised, and judged."""
    from mocapsphere_core.methods.window_checks import CLEARLY_RAISED

    fps, seconds = 30, 4.0
    n = int(seconds * fps)
    standing = np.zeros((n, 4), np.float32)
    for share, want in ((0.0, False), (0.05, False), (0.15, None), (CLEARLY_RAISED, True), (0.6, True)):
        hands = np.zeros((n, 6), np.float32)
        hands[:, 1], hands[:, 4] = -0.4, -0.4  # both wrists low
        hands[:int(round(share * n)), 1] = 0.7  # the left one raised on ``share`` of the rows
        checks = query_checks(standing, hands, np.zeros((n, 1)), (0, n - 1), (0, n - 1), 1 / fps,
                              query_weights(standing, (0, n - 1), hands), 1)
        assert checks[0].raised == (want, False), share
    unsure = HandCheck(duration=seconds, context=Context(reach=0.0), raised=(None, False), reversals=(0.0, 0.0))
    up, down = wrists(seconds, fps), wrists(seconds, fps)
    down[:, 1] = -0.4
    rows = np.concatenate([up, down])
    checked = CheckRows(np.zeros((len(rows), 4)), rows, np.zeros((len(rows), 1)), np.repeat([0, 1], n),
                        np.full(len(rows), 1 / fps))
    assert not unsure.fails(checked, np.array([n - 1, 2 * n - 1])).any()  # left hand up or down: both pass
    judged = HandCheck(duration=seconds, context=Context(reach=0.0), raised=(False, False), reversals=(0.0, 0.0))
    assert judged.fails(checked, np.array([n - 1, 2 * n - 1])).tolist() == [True, False]
