"""Optional motion channels beside the 24-D limb vector: root motion relative to the body's facing.

The paper's body frame removes position and facing by design, so a walk, a walk backwards, a side
step and a slow run can share their limb poses. These channels put back, per frame, what the body
frame removes, in units that do not depend on the skeleton's size or the frame rate:

=========== ======================================================================== =========
channel     meaning                                                                  unit
=========== ======================================================================== =========
``speed``   horizontal root speed / leg length                                       legs/s
``ahead``   travel direction along the facing: ``v_forward / max(|v|, SPEED_FLOOR)`` 1
``aside``   travel direction to the body's left: ``v_left / max(|v|, SPEED_FLOOR)``  1
``turn``    yaw rate of the facing direction, positive when turning to the left      rad/s
=========== ======================================================================== =========

The direction channels are the unit travel direction in the body's own floor frame (forward = (1, 0),
backwards = (-1, 0), a side step to the left = (0, 1)) faded towards 0 when the body hardly moves, so
standing still has no direction. Splitting speed from direction keeps a slow old man's walk and a brisk
walk in the same direction close, while a walk backwards is far from a walk forwards at any speed.

Facing = the body frame's OZ (``unit(hip_right->hip_left x up)``) projected on the floor; leg length
= median over frames of upper + lower leg, both legs averaged. Velocities are central differences over
``SMOOTH_SECONDS`` (a time, not a frame count, so 30 Hz and 120 Hz data see the same smoothing).

The channels are one of the index's frame arrays (``frame_arrays.py``): computed at index time
from the joint positions the indexer already has, stored beside the features, memory-mapped on load.
A matcher appends ``weights * channels`` to the features (:func:`weighted`), so a pose's centre
carries its root motion and the Euclidean distance adds ``sum_c (w_c * dc)^2`` under the root.
"""

from __future__ import annotations

import numpy as np

from .errors import MocapError

CHANNEL_NAMES = ("speed", "ahead", "aside", "turn")
CHANNELS_VERSION = 2
#: Below this speed (legs/s) the direction channels fade towards 0 (standing has no direction).
SPEED_FLOOR = 0.5
#: Central-difference span for velocities: long enough to average a gait's within-step sway, short
#: enough to follow a start or a stop.
SMOOTH_SECONDS = 0.3
#: Weights per channel (24-D distance units per legs/s, per unit of direction, per rad/s), chosen on
#: the leave-one-out runs of BOTH shared datasets together (docs/quality.md). A walk (~1.4 legs/s) and
#: a run (~2.5-4) then differ by 1.5-4 units, as much as a wholly different limb pose; walking forwards
#: and backwards differ by 12 (direction (1,0) vs (-1,0)), a 25-degree side step by ~2.6. Turning is
#: weighted little: style (a proud or a chimpira walk) sways the hips more than it turns the body.
DEFAULT_WEIGHTS = {"speed": 1.5, "ahead": 6.0, "aside": 6.0, "turn": 0.1}


def weight_vector(weights=None) -> np.ndarray:
    """``(channels,)`` float32 in :data:`CHANNEL_NAMES` order; unknown names are errors."""
    weights = DEFAULT_WEIGHTS if weights is None else weights
    unknown = set(weights) - set(CHANNEL_NAMES)
    if unknown:
        raise MocapError(f"unknown channel(s) {sorted(unknown)}; known: {', '.join(CHANNEL_NAMES)}")
    return np.array([float(weights.get(n, 0.0)) for n in CHANNEL_NAMES], dtype=np.float32)


def central_difference(x: np.ndarray, span: int, frame_time: float) -> np.ndarray:
    """``(frames, ...)`` derivative by ``(x[t+span] - x[t-span]) / (2 span dt)``, edges clamped."""
    n = x.shape[0]
    if n < 2:
        return np.zeros_like(x)
    idx = np.arange(n)
    hi = np.minimum(idx + span, n - 1)
    lo = np.maximum(idx - span, 0)
    dt = ((hi - lo) * frame_time).reshape((-1,) + (1,) * (x.ndim - 1))
    return (x[hi] - x[lo]) / np.maximum(dt, 1e-9)


def channels_from_positions(positions: np.ndarray, roles, frame_time: float) -> np.ndarray:
    """The channels of one motion.

    Args:
        positions: ``(frames, joints, 3)`` world positions (Y up), indexed as ``roles``.
        roles: the skeleton roles (root, hips, knees, ankles; see ``skeletons.SkeletonRoles``).
        frame_time: seconds per frame.
    Returns:
        ``(frames, 4)`` float32 columns :data:`CHANNEL_NAMES`.
    """
    from .features import body_frames, leg_length

    _, axes = body_frames(positions, roles)
    leg = leg_length(positions, roles, "root speed")
    span = max(1, int(round(SMOOTH_SECONDS / 2 / frame_time)))
    root = positions[:, roles.root]
    vel = central_difference(root, span, frame_time)  # (frames, 3)
    fwd = axes[:, 2, :].copy()  # OZ: facing
    fwd[:, 1] = 0.0
    norm = np.linalg.norm(fwd, axis=-1)
    fwd /= np.maximum(norm, 1e-9)[:, None]
    left = np.stack([fwd[:, 2], np.zeros(len(fwd)), -fwd[:, 0]], axis=1)  # up x forward: the body's left
    forward = np.einsum("ij,ij->i", vel, fwd) / leg
    lateral = np.einsum("ij,ij->i", vel, left) / leg
    speed = np.hypot(forward, lateral)
    floor = np.maximum(speed, SPEED_FLOOR)
    yaw = np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 2]))
    turn = central_difference(yaw, span, frame_time)
    return np.stack([speed, forward / floor, lateral / floor, turn], axis=1).astype(np.float32)


def weighted(features: np.ndarray, channels: np.ndarray, weights=None) -> np.ndarray:
    """``(n, 24 + channels)`` float32: the features with ``weights * channels`` appended."""
    w = weight_vector(weights)
    return np.concatenate([np.asarray(features, np.float32), np.asarray(channels, np.float32) * w[None, :]],
                          axis=1)
