"""The window checks' fast counting (integer counts over cumulative sums, one log per distinct count)
gives what their plain statement gives, row by row, on random rows of several motions; the context
rules on small known cases."""

import numpy as np
import pytest

from mocapsphere_core.hand_activity import hand_reversals, wrist_raised
from mocapsphere_core.methods.window_checks import (CLEARLY_LOWERED, CLEARLY_RAISED, OSCILLATION_TOLERANCE,
                                                    CheckRows, Context, HandCheck, HandLeadCheck, RootChecks,
                                                    context_range, query_context)
from mocapsphere_core.root_checks import AHEAD, ASIDE, TURN, window_around


def plain_window(motion, j, before, after):
    """Rows j - before .. j + after of j's motion, by looking (the statement window_around computes)."""
    same = np.flatnonzero(motion == motion[j])
    return max(j - before, same[0]), min(j + after, same[-1]) + 1


def test_window_around_is_its_statement():
    rng = np.random.default_rng(5)
    for _ in range(30):
        n = int(rng.integers(1, 200))
        motion = np.sort(rng.integers(0, 6, n))
        before, after = rng.integers(0, 30, n), rng.integers(0, 30, n)
        lo, hi = window_around(motion, before, after)
        want = np.array([plain_window(motion, j, before[j], after[j]) for j in range(n)])
        np.testing.assert_array_equal(np.stack([lo, hi], axis=1), want)


def test_hand_check_equals_its_statement_row_by_row():
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(40):
        n = int(rng.integers(1, 300))
        motion = np.sort(rng.integers(0, 5, n))
        hands = (rng.standard_normal((n, 6)) * 0.4).astype(np.float32)
        step = rng.choice([1 / 30, 4 / 120], n)
        check = HandCheck(duration=float(rng.uniform(0.2, 3)), context=Context(reach=float(rng.uniform(0, 4))),
                          raised=tuple(bool(x) for x in rng.random(2) < 0.5),
                          reversals=tuple(float(x) for x in rng.integers(0, 8, 2)))
        lifted = wrist_raised(hands)
        flips = hand_reversals(hands, motion, step) * lifted  # reversals count while the hand is raised
        want = np.zeros(n, dtype=bool)
        for j in range(n):
            back = int(max(1, round((check.duration + check.context.reach / 2) / step[j]))) - 1
            ahead = int(max(0, round(check.context.reach / 2 / step[j])))
            a, b = plain_window(motion, j, back, ahead)
            share = lifted[a:b].sum(axis=0) / (b - a)
            # A hand differs only when clearly doing the other: raised on >= CLEARLY_RAISED of the rows
            # against a lowered query hand, on < CLEARLY_LOWERED against a raised one.
            differs = [share[k] < CLEARLY_LOWERED if check.raised[k] else share[k] >= CLEARLY_RAISED
                       for k in range(2)]
            ratio = np.abs(np.log((flips[a:b].sum(axis=0) + 1.0) / (np.asarray(check.reversals) + 1.0)))
            want[j] = any(differs) or (ratio > OSCILLATION_TOLERANCE).any()
        penalty, off = check.compare(CheckRows(np.zeros((n, 4), np.float32), hands, np.zeros((n, 1)), motion, step))
        np.testing.assert_array_equal(off, want)
        assert not penalty.any()
        seen |= set(off.tolist())
    assert seen == {True, False}  # not vacuous


def walk(seconds, direction_deg=0.0, turn_deg_s=0.0, fps=10):
    """(frames, 4) channels of a walk at 1.4 legs/s in one body-frame direction, turning steadily."""
    n = int(seconds * fps)
    ch = np.zeros((n, 4))
    ch[:, 0] = 1.4
    ch[:, AHEAD], ch[:, ASIDE] = np.cos(np.radians(direction_deg)), np.sin(np.radians(direction_deg))
    ch[:, TURN] = np.radians(turn_deg_s)
    return ch


def rows_of(*motions, fps=10):
    ch = np.concatenate(motions)
    motion = np.repeat(np.arange(len(motions)), [len(m) for m in motions])
    return CheckRows(ch, np.zeros((len(ch), 6), np.float32), np.zeros((len(ch), 1)), motion,
                     np.full(len(ch), 1.0 / fps))


def test_straight_ahead_and_diagonal_walks_do_not_match_however_close_their_angles():
    rows = rows_of(walk(3, 4.0), walk(3, 14.0))  # 10 degrees apart: within DIRECTION_TOLERANCE
    _, off = RootChecks(duration=1.0, direction=np.radians(2.0), heading=None).compare(rows)
    assert not off[29] and off[59]  # the straight query keeps the straight walk only
    _, off = RootChecks(duration=1.0, direction=np.radians(16.0), heading=None).compare(rows)
    assert off[29] and not off[59]  # and a diagonal query the diagonal one


def test_a_straight_context_rejects_a_cycle_next_to_a_corner():
    # Motion 0 walks straight 6 s; motion 1 walks straight 2 s, turns 90 degrees in 2 s, walks on 2 s.
    corner = np.concatenate([walk(2), walk(2, turn_deg_s=45.0), walk(2)])
    rows = rows_of(walk(6), corner)
    window = RootChecks(duration=1.0, direction=0.0, heading=None)
    assert not window.compare(rows)[1][[19, 79]].any()  # one straight cycle alone: both pass
    context = RootChecks(duration=1.0, direction=0.0, heading=None, straight=Context(reach=4.0))
    off = context.compare(rows)[1]
    assert not off[:60].any()  # the straight walk passes everywhere
    assert off[60 + 19]  # its first straight cycle ends 0.1 s before the corner: the context holds it


def test_query_context_reaches_as_far_as_the_clip_allows():
    ft = 0.1
    assert context_range((40, 49), (0, 99), ft) == (0, 99)  # 5 s each side, clipped to the clip
    assert context_range((0, 9), (0, 200), ft) == (0, 59)
    assert query_context((0, 9), (0, 200), ft).reach == pytest.approx(5.0)
    assert query_context((10, 19), (10, 19), ft).reach == 0.0


def test_flight_is_judged_over_a_full_window_even_at_a_motions_start():
    # 10 rows per second; the motion's first 2 rows fly (a stumble), then it walks: its slower foot stands.
    feet = np.zeros((40, 1))
    feet[:2, 0] = 3.0
    rows = CheckRows(walk(4.0), np.zeros((40, 6), np.float32), feet, np.zeros(40, np.int64), np.full(40, 0.1))
    off = RootChecks(duration=1.0, direction=0.0, heading=None, runs=False).compare(rows)[1]
    assert not off.any()  # row 1's window is rows 0-9 (2 of 10 in flight), not rows 0-1 (all of them)
    off = RootChecks(duration=1.0, direction=0.0, heading=None, runs=True).compare(rows)[1]
    assert off.all()  # and a running query matches none of it


def test_direction_over_the_context_averages_out_a_zigzag():
    # 1 s at +25 degrees, 1 s at -25 degrees, four times: straight ahead on average.
    zigzag = np.concatenate([walk(1.0, 25.0 if k % 2 == 0 else -25.0) for k in range(8)])
    rows = rows_of(zigzag)
    over_window = RootChecks(duration=1.0, direction=0.0, heading=None).compare(rows)[1]
    over_context = RootChecks(duration=1.0, direction=0.0, heading=None,
                              direction_over=Context(reach=4.0)).compare(rows)[1]
    assert over_window[9] and over_window[19]  # one cycle alone goes 25 degrees to a side
    assert not over_context[20:60].any()  # 5 s around it: straight ahead


def _random_check_rows(rng, n):
    """Random library rows of several motions at two verification steps (float32, as gathered)."""
    motion = np.sort(rng.integers(0, 6, n))
    ch = np.zeros((n, 4), np.float32)
    ch[:, 0] = rng.uniform(0, 2, n)
    angle = rng.normal(0, 0.5, n)
    ch[:, AHEAD], ch[:, ASIDE] = np.cos(angle), np.sin(angle)
    ch[:, TURN] = rng.normal(0, 1.0, n)
    hands = (rng.standard_normal((n, 6)) * 0.4).astype(np.float32)
    feet = rng.uniform(0, 3, (n, 1)).astype(np.float32)
    return CheckRows(ch, hands, feet, motion, rng.choice([1 / 30, 4 / 120], n))


def test_asking_some_rows_gives_what_asking_every_row_gives_there():
    # The verified method asks a check only at the rows that can decide a motion (its best path
    # ends); row for row that must be what evaluating every row gives, bit for bit.
    rng = np.random.default_rng(11)
    kinds = set()
    for trial in range(60):
        n = int(rng.integers(1, 400))
        rows = _random_check_rows(rng, n)
        duration, reach = float(rng.uniform(0.1, 3)), float(rng.uniform(0, 4))
        checks = [
            RootChecks(duration=duration, direction=float(rng.normal(0, 0.3)), heading=None,
                       straight=Context(reach) if trial % 2 else None, runs=bool(trial % 3),
                       direction_over=Context(reach) if trial % 4 < 2 else None),
            RootChecks(duration=duration, direction=float(rng.normal(0, 0.3)), heading=float(rng.choice([-1.5, 1.5])),
                       runs=None if trial % 2 else True),
            HandCheck(duration=duration, context=Context(reach), raised=(bool(trial % 2), True) if trial % 3 else None,
                      reversals=(float(rng.integers(0, 6)), float(rng.integers(0, 6)))),
            HandLeadCheck(duration=duration, lead=float(rng.choice([-1.0, 1.0]))),
        ]
        at = np.sort(rng.choice(n, int(rng.integers(1, n + 1)), replace=False))
        for check in checks:
            every_penalty, every_off = check.compare(rows)
            np.testing.assert_array_equal(check.fails(rows, at), every_off[at])
            some = check.penalty(rows, at)
            if some is None:
                assert not every_penalty.any()
            else:
                np.testing.assert_array_equal(some, every_penalty[at])
            kinds |= {(type(check).__name__, bool(x)) for x in every_off}
    assert len(kinds) == 6  # every kind of check both passes and fails some rows: not vacuous
