"""suggest: cycle detection, key-pose suggestion and automatic radii on synthetic feature curves."""

import numpy as np
import pytest

from mocapsphere_core.errors import MocapError
from mocapsphere_core.suggest import auto_radii, detect_period, suggest_key_poses


def cyclic_curve(seconds, fps, period_s=1.0, lead_in_s=0.0):
    """(frames, 24): a closed loop in feature space (period_s per cycle) after a still lead-in."""
    t = np.arange(int(round(seconds * fps))) / fps
    phase = 2 * np.pi * np.clip(t - lead_in_s, 0, None) / period_s
    f = np.zeros((len(t), 24))
    f[:, 0], f[:, 1], f[:, 2] = np.cos(phase), np.sin(phase), 0.5 * np.sin(2 * phase)
    return f.astype(np.float32)


def gesture(fps):
    """(frames, 24): still, one smooth raise and lower of a limb, still (no cycle)."""
    t = np.arange(int(4 * fps)) / fps
    f = np.zeros((len(t), 24), np.float32)
    f[:, 5] = 1.5 * np.exp(-((t - 2.0) / 0.4) ** 2)
    return f


@pytest.mark.parametrize("fps", [30, 120])
def test_period_in_seconds_at_any_frame_rate(fps):
    period = detect_period(cyclic_curve(4, fps, period_s=0.9), 1 / fps)
    assert period is not None and abs(period / fps - 0.9) <= 0.02
    assert detect_period(gesture(fps), 1 / fps) is None  # rises once and never falls back: not a cycle


def test_cyclic_suggestion_marks_every_cycle_in_order():
    fps = 30
    f = cyclic_curve(5, fps, period_s=1.0, lead_in_s=1.0)
    s = suggest_key_poses(f, 1 / fps, poses=3)
    assert s.cyclic and abs(s.period - 30) <= 1
    assert s.window[0] >= 25  # the steadiest cycle, not the still lead-in
    primary = [k[0] for k in s.key_poses]
    assert len(primary) == 3 and primary == sorted(primary)
    assert all(s.window[0] <= x <= s.window[1] for x in primary)
    # Distinct poses covering the cycle's phases: the picks lie about a third of the loop apart.
    d = [np.linalg.norm(f[a] - f[b]) for a, b in zip(primary, primary[1:])]
    assert min(d) > 1.0
    # Each pose is also marked in the other cycles (>= 3 of the 4 moving cycles), never twice.
    for k in s.key_poses:
        assert sum(np.linalg.norm(f[x] - f[k[0]]) < 0.1 for x in k) >= 3  # same phase, other cycles
        assert len(k) >= 3 * 3  # each with its +-NEIGHBOUR_S neighbours
    flat = [x for k in s.key_poses for x in k]
    assert len(flat) == len(set(flat))


def test_gesture_suggestion_covers_the_motion_not_the_stillness():
    fps = 120
    f = gesture(fps)
    s = suggest_key_poses(f, 1 / fps, poses=3, first_frame=1)
    assert not s.cyclic and s.window == (1, len(f) - 1)
    primary = [k[0] for k in s.key_poses]
    # Equal shares of pose change: all picks fall in the moving part (1.2 .. 2.8 s), in order.
    assert primary == sorted(primary) and all(1.2 * fps < x < 2.8 * fps for x in primary)
    assert min(x for k in s.key_poses for x in k) >= 1


def test_suggestion_respects_frame_range_and_rejects_bad_input():
    f = cyclic_curve(4, 30)
    s = suggest_key_poses(f, 1 / 30, poses=2, frame_range=(10, 80))
    assert all(10 <= x <= 80 for k in s.key_poses for x in k)
    with pytest.raises(MocapError):
        suggest_key_poses(f, 1 / 30, poses=0)
    with pytest.raises(MocapError):
        suggest_key_poses(f, 1 / 30, frame_range=(90, 80))


def test_auto_radii_from_separation_and_spread():
    a, b, far = np.zeros(24), np.zeros(24), np.zeros(24)
    b[0], far[1] = 1.0, 10.0
    r = auto_radii([a[None], b[None], far[None]], separation=0.5, spread=1.0, lo=0.1, hi=100)
    np.testing.assert_allclose(r, [0.5, 0.5, 0.5 * 10.0])  # far's nearest other pose is a
    # A pose whose own centres spread wide gets at least that spread; bounds clip.
    spread = np.stack([a, a + 0.0])
    spread[1, 2] = 0.8
    r = auto_radii([spread, far[None]], separation=0.01, spread=1.0, lo=0.1, hi=5)
    assert r[0] == pytest.approx(0.8) and r[1] == pytest.approx(0.1)
    assert auto_radii([a[None]], hi=2.0).tolist() == [2.0]  # one pose: no scale, the upper bound


def test_suggest_delta_for_both_methods():
    from mocapsphere_core.query import default_delta
    from mocapsphere_core.suggest import suggest_delta

    cs = [np.eye(24)[[0]] * 2, np.eye(24)[[1]] * 2, np.eye(24)[[2]] * 2]
    d, radii = suggest_delta(cs)
    assert radii.shape == (3,) and d == pytest.approx(radii.mean())
    d, radii = suggest_delta(cs, "paper")
    assert d == default_delta(cs) and radii.tolist() == [d] * 3
