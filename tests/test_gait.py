"""gait: the slower foot's speed (the ``feet`` frame array) on synthetic gaits with known answers,
then the flight check on the real walks and runs of bandai1 and CMU."""

from __future__ import annotations

import numpy as np
import pytest

from checked_queries import tally_with_and_without_checks
from mocapsphere_core.gait import FLIGHT_FRACTION, FLIGHT_SPEED, in_flight, slower_foot_speed
from test_channels import LEG, REST, ROLES

FPS = 120


def gait(seconds, speed, flight_share, fps=FPS):
    """(frames, 14, 3): REST carried forward (+Z) at ``speed`` legs/s. Each step the stance ankle
    stands still while the other swings; for ``flight_share`` of each 0.5 s step both ankles move
    with the body (a run's flight), else one of them stands (a walk's stance)."""
    t = np.arange(int(round(seconds * fps))) / fps
    pos = np.repeat(REST[None], len(t), axis=0).copy()
    pos[:, :, 2] += speed * LEG * t[:, None]
    phase = (t % 0.5) / 0.5
    stance = phase >= flight_share  # one foot on the ground
    left_stands = (t % 1.0) < 0.5
    for ankle, stands in ((6, left_stands & stance), (7, ~left_stands & stance)):
        z = pos[:, ankle, 2].copy()
        start = np.flatnonzero(np.diff(np.r_[False, stands]) > 0)
        for s in start:  # freeze the foot from where it lands while it stands
            run = s + np.flatnonzero(~stands[s:])[0] if (~stands[s:]).any() else len(t)
            z[s:run] = z[s]
        pos[:, ankle, 2] = z
    return pos


def test_a_walk_always_has_a_foot_standing_and_a_run_flies():
    walk = slower_foot_speed(gait(3, 1.4, 0.0), ROLES, 1 / FPS)
    run = slower_foot_speed(gait(3, 2.8, 0.4), ROLES, 1 / FPS)
    assert walk.shape == (3 * FPS, 1) and walk.dtype == np.float32
    assert in_flight(walk).mean() < 0.1  # only where the smoothing spans a foot's landing
    assert in_flight(run).mean() > FLIGHT_FRACTION
    # In flight the slower foot moves with the body, in legs per second.
    assert np.median(run[in_flight(run), 0]) == pytest.approx(2.8, rel=0.05)


def test_independent_of_body_size_and_frame_rate():
    a = slower_foot_speed(gait(2, 2.8, 0.4), ROLES, 1 / FPS)
    small = gait(2, 2.8, 0.4) * 0.5  # half the size at the same legs per second
    np.testing.assert_allclose(slower_foot_speed(small, ROLES, 1 / FPS), a, atol=1e-5)
    at30 = slower_foot_speed(gait(2, 2.8, 0.4, fps=30), ROLES, 1 / 30)
    assert abs(in_flight(at30).mean() - in_flight(a).mean()) < 0.1
    assert FLIGHT_SPEED < 2.8


def test_real_walks_and_runs_keep_to_their_gait(bandai1):
    index, labels = bandai1
    wrong, mine = tally_with_and_without_checks(index, labels, lambda lab: lab in ("walk", "run"),
                                                lambda q, m: m == ("run" if q == "walk" else "walk"))
    # 45 queries: the flight check drops most walks from run queries and runs from walk queries
    # (measured 355 -> 35) and keeps what matches the gait (908 -> 904).
    assert wrong[True] < 0.2 * wrong[False], wrong
    assert mine[True] >= 0.9 * mine[False], mine
