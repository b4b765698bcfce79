"""channels: root speed, travel direction and turning rate relative to the body, from synthetic skeletons."""

import numpy as np
import pytest

from mocapsphere_core.channels import CHANNEL_NAMES, channels_from_positions, weight_vector, weighted
from mocapsphere_core.errors import MocapError
from mocapsphere_core.skeletons import SkeletonRoles

ROLE_NAMES = ("root", "spine_top", "hip_left", "hip_right", "knee_left", "knee_right", "ankle_left",
              "ankle_right", "shoulder_left", "shoulder_right", "elbow_left", "elbow_right",
              "wrist_left", "wrist_right")
# A standing body facing +Z (left hip at +X): OZ = (hip_left - hip_right) x up = +Z.
REST = np.array([[0, 1, 0], [0, 1.5, 0], [0.1, 1, 0], [-0.1, 1, 0], [0.1, 0.5, 0], [-0.1, 0.5, 0],
                 [0.1, 0, 0], [-0.1, 0, 0], [0.2, 1.5, 0], [-0.2, 1.5, 0], [0.2, 1.2, 0], [-0.2, 1.2, 0],
                 [0.2, 0.9, 0], [-0.2, 0.9, 0]], dtype=np.float64)
LEG = 1.0  # upper + lower leg of REST
ROLES = SkeletonRoles("test", {n: i for i, n in enumerate(ROLE_NAMES)},
                      np.array([[2, 4], [3, 5], [4, 6], [5, 7], [8, 10], [9, 11], [10, 12], [11, 13]]),
                      np.zeros(len(ROLE_NAMES), np.int8))


def moving(seconds, fps, velocity=(0, 0, 0), yaw_rate=0.0, scale=1.0):
    """(frames, 14, 3): REST (scaled) turning about Y at yaw_rate rad/s while its root moves at velocity."""
    t = np.arange(int(round(seconds * fps))) / fps
    yaw = yaw_rate * t
    c, s = np.cos(yaw), np.sin(yaw)
    # Rotation about +Y by yaw takes +Z towards +X: facing (sin, 0, cos).
    rot = np.zeros((len(t), 3, 3))
    rot[:, 0, 0], rot[:, 0, 2], rot[:, 1, 1], rot[:, 2, 0], rot[:, 2, 2] = c, s, 1, -s, c
    body = np.einsum("fij,kj->fki", rot, REST * scale)
    return body + (np.asarray(velocity, float)[None, :] * t[:, None])[:, None, :]


def test_forward_backward_and_side_steps():
    for velocity, expect in (((0, 0, 1.3), (1.3, 1, 0)), ((0, 0, -0.9), (0.9, -1, 0)),
                             ((0.8, 0, 0), (0.8, 0, 1)), ((-0.8, 0, 0), (0.8, 0, -1))):
        ch = channels_from_positions(moving(2, 30, velocity), ROLES, 1 / 30)
        assert ch.shape == (60, len(CHANNEL_NAMES))
        np.testing.assert_allclose(np.median(ch[:, :3], axis=0), expect, atol=1e-5)
        np.testing.assert_allclose(ch[:, 3], 0, atol=1e-6)


def test_standing_has_no_direction_and_turning_left_is_positive():
    still = channels_from_positions(moving(1, 30), ROLES, 1 / 30)
    np.testing.assert_allclose(still, 0, atol=1e-6)
    # Facing turns from +Z towards +X, the body's left at the start: a left turn.
    turning = channels_from_positions(moving(2, 30, yaw_rate=1.0), ROLES, 1 / 30)
    np.testing.assert_allclose(turning[5:-5, 3], 1.0, rtol=1e-3)


def test_independent_of_frame_rate_and_body_size():
    a = channels_from_positions(moving(2, 30, (0, 0, 1.2)), ROLES, 1 / 30)
    b = channels_from_positions(moving(2, 120, (0, 0, 1.2)), ROLES, 1 / 120)
    big = channels_from_positions(moving(2, 30, (0, 0, 2.4), scale=2.0), ROLES, 1 / 30)
    np.testing.assert_allclose(np.median(a, 0), np.median(b, 0), atol=1e-5)
    np.testing.assert_allclose(a, big, atol=1e-5)
    assert np.median(a[:, 0]) == pytest.approx(1.2 / LEG)


def test_weights_and_index_side_matrix():
    w = weight_vector({"speed": 2.0})
    assert w.tolist() == [2.0, 0.0, 0.0, 0.0]
    with pytest.raises(MocapError, match="unknown channel"):
        weight_vector({"sped": 1.0})
    out = weighted(np.zeros((3, 24)), np.ones((3, 4)), {"speed": 2.0, "turn": 0.5})
    assert out.shape == (3, 28) and out[0, 24:].tolist() == [2.0, 0.0, 0.0, 0.5]

    # An in-memory index carries its channels as a frame array; a wrong length is an error.
    from mocapsphere_core.index import index_from_features

    idx = index_from_features([("a.bvh", np.zeros((3, 24)), 1 / 30, 0)], arrays={"channels": [np.ones((3, 4))]})
    assert idx.array("channels").shape == (3, 4)
    with pytest.raises(MocapError, match="frames"):
        index_from_features([("a.bvh", np.zeros((3, 24)), 1 / 30, 0)], arrays={"channels": [np.ones((2, 4))]})
    with pytest.raises(MocapError, match="no frame array 'channels'"):
        index_from_features([("a.bvh", np.zeros((3, 24)), 1 / 30, 0)]).array("channels")
