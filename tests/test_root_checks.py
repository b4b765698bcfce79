"""Root checks (``root_checks.py``): heading change and travel direction over a window, the
turning-clip window of the suggestion, and the verified method's checks: unit tests with known
answers, then the real turning walks of bandai2 and the diagonal walks of bandai1."""

from __future__ import annotations

import numpy as np
import pytest

from checked_queries import tally_with_and_without_checks
from mocapsphere_core.methods.window_checks import CheckRows, HandCheck, RootChecks
from mocapsphere_core.root_checks import (AHEAD, ASIDE, TURN, angle_between, heading_change, trailing_direction,
                                          trailing_heading_change, trailing_sum, travel_direction, turns)
from mocapsphere_core.suggest import suggest_key_poses
from test_suggest import cyclic_curve


def channels_turning(frames, frame_time, total_deg, start=0.5, end=0.8):
    """(frames, 4) channels of a walk at 1 leg/s forwards that turns ``total_deg`` degrees, evenly,
    between fractions ``start`` and ``end`` of the clip."""
    ch = np.zeros((frames, 4), np.float32)
    ch[:, 0], ch[:, AHEAD] = 1.0, 1.0
    a, b = int(start * frames), int(end * frames)
    ch[a:b, TURN] = np.radians(total_deg) / ((b - a) * frame_time)
    return ch


def test_heading_change_integrates_the_turn_channel():
    ch = channels_turning(300, 1 / 30, 90.0)
    assert heading_change(ch, 1 / 30) == pytest.approx(np.radians(90.0), rel=1e-5)
    assert heading_change(ch, 1 / 30, 0, 100) == 0.0  # before the turn
    assert heading_change(ch, 1 / 30, 5, 4) == 0.0  # empty range
    assert turns(np.radians(90)) and turns(-np.radians(90))
    assert not turns(np.radians(20)) and not turns(np.radians(400))  # straight; a spin


def test_trailing_windows_never_reach_into_the_previous_motion():
    turn = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0])
    motion = np.array([0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(trailing_sum(turn, motion, np.full(7, 2)), [1, 2, 2, 2, 4, 4, 4])
    got = trailing_heading_change(turn, np.full(7, 0.5), motion, np.full(7, 2))
    np.testing.assert_allclose(got, [0.5, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0])


def test_travel_direction_and_angles():
    ch = np.zeros((10, 4))
    ch[:, AHEAD], ch[:, ASIDE] = np.cos(0.3), np.sin(0.3)
    assert travel_direction(ch) == pytest.approx(0.3)
    motion = np.zeros(10, int)
    ch[:5, ASIDE] = -np.sin(0.3)  # first half to the right, second to the left: straight on average
    d = trailing_direction(ch[:, AHEAD], ch[:, ASIDE], motion, np.full(10, 10))
    assert d[-1] == pytest.approx(0.0, abs=1e-12) and d[0] == pytest.approx(-0.3)
    np.testing.assert_allclose(angle_between(np.array([np.pi - 0.1, -np.pi + 0.1, 0.5]), 0.0),
                               [np.pi - 0.1, np.pi - 0.1, 0.5])
    assert angle_between(np.array([np.pi - 0.1]), -np.pi + 0.1)[0] == pytest.approx(0.2)  # wraps


def test_root_checks_penalise_and_flag_rows_off_course():
    straight = channels_turning(40, 0.1, 0.0)
    diagonal = straight.copy()
    diagonal[:, AHEAD], diagonal[:, ASIDE] = np.cos(0.6), np.sin(0.6)  # 34 degrees to the left
    rows = np.concatenate([straight, diagonal]).astype(np.float64)
    motion = np.repeat([0, 1], 40)
    step = np.full(80, 0.1)
    penalty, off = RootChecks(duration=1.0, direction=0.0, heading=None).compare(
        CheckRows(rows, None, None, motion, step))
    assert not off[:40].any() and off[50:].all()
    assert penalty[:40].max() == pytest.approx(0.0, abs=1e-9)
    assert penalty[79] == pytest.approx(0.6 / np.radians(45))
    turning = channels_turning(40, 0.1, 90.0, 0.0, 0.5)  # the whole 90 degrees within its first 2 s
    checks = RootChecks(duration=2.0, direction=0.0, heading=np.radians(90))
    penalty, off = checks.compare(
        CheckRows(np.concatenate([straight, turning]).astype(np.float64), None, None, motion, step))
    assert off[:40].all()  # the straight walk never turns 90 degrees
    assert not off[59] and penalty[59] == pytest.approx(0.0, abs=1e-6)  # exactly the turn


@pytest.mark.parametrize("deg, whole", [(90.0, True), (-95.0, True), (10.0, False), (720.0, False)])
def test_a_cyclic_clip_that_turns_reports_the_whole_clip_as_its_window(deg, whole):
    fps = 30
    f = cyclic_curve(10, fps)
    plain = suggest_key_poses(f, 1 / fps)
    s = suggest_key_poses(f, 1 / fps, channels=channels_turning(len(f), 1 / fps, deg))
    assert plain.window[1] - plain.window[0] < fps * 1.2  # one period without channels
    assert s.key_poses == plain.key_poses  # poses from the steadiest cycle either way
    assert (s.window == (0, len(f) - 1)) == whole


# -- real data --------------------------------------------------------------------------------------

def _run(index, name):
    from mocapsphere_core.evaluate import loo_query
    from mocapsphere_core.query import run_query

    q, feats = loo_query(index, index.find(name), "verified")
    return q, feats, run_query(index, q, clip_features=feats)


def test_real_turning_walks_find_their_own_direction_only(bandai2):
    from mocapsphere_core.evaluate import label_of

    index, labels = bandai2
    for name, want in (("bvh/dataset-2_walk-turn-left_normal_019.bvh", "walk-turn-left"),
                       ("bvh/dataset-2_walk-turn-right_elderly_017.bvh", "walk-turn-right")):
        q, feats, result = _run(index, name)
        assert q.frame_range == (index.entries[index.find(name)].first_frame, len(feats) - 1)  # whole clip
        (check,) = result.checks
        assert isinstance(check, RootChecks) and check.heading is not None
        found = [label_of(m.file, labels) for m in result.at_delta()]
        assert found == [want] * 14, found  # every style, nothing else
        assert len(result.to_json()["results"]) == 14
        # Without the checks the same stage 1 keeps the other walks.
        result.checks = ()
        result._found = (None, None)
        loose = {label_of(m.file, labels) for m in result.at_delta()}
        assert loose - {want}, loose


def test_real_straight_walks_leave_the_turning_walks_out(bandai2):
    index, labels = bandai2
    turning, mine = tally_with_and_without_checks(index, labels, lambda lab: lab == "walk",
                                                  lambda q, m: m.startswith("walk-turn"))
    # 14 queries, each one straight cycle: without the context, the turning walks' straight cycles
    # match it as well (measured 390 of them); with it, the corner within the context drops them all
    # and the straight walks stay (194 of 194).
    assert turning[True] < 0.1 * turning[False], turning
    assert mine[True] >= 0.9 * mine[False], mine


def test_real_queries_get_the_checks_of_what_they_do(bandai2):
    index, _ = bandai2
    (wave,) = _run(index, "bvh/dataset-2_wave-left-hand_masculine_017.bvh")[2].checks  # stands still
    assert isinstance(wave, HandCheck) and wave.reversals[0] >= 3 > wave.reversals[1]  # the left hand swings
    (straight,) = _run(index, "bvh/dataset-2_walk_normal_014.bvh")[2].checks
    assert isinstance(straight, RootChecks) and straight.heading is None  # travels straight: direction only


def test_real_diagonal_walks_keep_to_their_side(bandai1):
    index, labels = bandai1
    other = {"walk-left": "walk-right", "walk-right": "walk-left"}
    wrong, mine = tally_with_and_without_checks(index, labels, lambda lab: lab in other,
                                                lambda q, m: m in (other[q], "walk", "run", "dash"))
    # 30 queries: the checks drop most matches that travel another way and keep most of their own side
    # (measured: other ways 623 -> 37, own side 415 -> 371; the straight-ahead rule drops the diagonal
    # takes that keep within 10 degrees of ahead, like a walk).
    assert wrong[True] < 0.1 * wrong[False], wrong
    assert mine[True] >= 0.85 * mine[False], mine
