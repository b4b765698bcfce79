"""Heading change (``heading.py``), the turning-clip window of the suggestion, and the verified
method's heading check: unit tests with known answers, then the real turning walks of bandai2."""

from __future__ import annotations

import numpy as np
import pytest

from mocapsphere_core.heading import TURN, heading_change, trailing_change, turns
from mocapsphere_core.suggest import suggest_key_poses
from test_suggest import cyclic_curve


def channels_turning(frames, frame_time, total_deg, start=0.5, end=0.8):
    """(frames, 4) channels of a walk at 1 leg/s forwards that turns ``total_deg`` degrees, evenly,
    between fractions ``start`` and ``end`` of the clip."""
    ch = np.zeros((frames, 4), np.float32)
    ch[:, 0], ch[:, 1] = 1.0, 1.0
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


def test_trailing_change_never_reaches_into_the_previous_motion():
    turn = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0])
    motion = np.array([0, 0, 0, 1, 1, 1, 1])
    step = np.full(7, 0.5)
    got = trailing_change(turn, step, motion, np.full(7, 2))
    np.testing.assert_allclose(got, [0.5, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0])


@pytest.mark.parametrize("deg, whole", [(90.0, True), (-95.0, True), (10.0, False), (720.0, False)])
def test_a_cyclic_clip_that_turns_reports_the_whole_clip_as_its_window(deg, whole):
    fps = 30
    f = cyclic_curve(10, fps)
    plain = suggest_key_poses(f, 1 / fps)
    s = suggest_key_poses(f, 1 / fps, channels=channels_turning(len(f), 1 / fps, deg))
    assert plain.window[1] - plain.window[0] < fps * 1.2  # one period without channels
    assert s.key_poses == plain.key_poses  # poses from the steadiest cycle either way
    assert (s.window == (0, len(f) - 1)) == whole


# -- real data: bandai2's walks turning left, right and straight -------------------------------------

def test_real_turning_walks_find_their_own_direction_only(bandai2):
    from mocapsphere_core.evaluate import label_of, loo_query
    from mocapsphere_core.query import run_query

    index, labels = bandai2
    for name, want in (("bvh/dataset-2_walk-turn-left_normal_019.bvh", "walk-turn-left"),
                       ("bvh/dataset-2_walk-turn-right_elderly_017.bvh", "walk-turn-right")):
        i = index.find(name)
        q, feats = loo_query(index, i, "verified")
        e = index.entries[i]
        assert q.frame_range == (e.first_frame, len(feats) - 1)  # the whole turning clip
        result = run_query(index, q, clip_features=feats)
        assert result.heading is not None
        found = [label_of(m.file, labels) for m in result.at_delta()]
        assert found == [want] * 14, found  # every style, nothing else
        js = result.to_json()
        assert len(js["results"]) == 14
        # Without the check (the heading set to None) the same stage 1 keeps the other walks.
        result.heading = None
        result._found = (None, None)
        loose = {label_of(m.file, labels) for m in result.at_delta()}
        assert loose - {want}, loose


def test_real_straight_walk_query_has_no_heading_check(bandai2):
    from mocapsphere_core.evaluate import loo_query
    from mocapsphere_core.query import run_query

    index, _ = bandai2
    i = index.find("bvh/dataset-2_walk_normal_014.bvh")
    q, feats = loo_query(index, i, "verified")
    assert run_query(index, q, clip_features=feats).heading is None
