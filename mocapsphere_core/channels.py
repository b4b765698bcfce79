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

The index (``index.py``) holds only the 24-D features, and its format is not ours to change, so the
channels of a library are computed lazily from its files (the few joints the body frame needs, ~2 s
per 100 k frames) and cached beside the index as ``channels-<key>.npy``, keyed by the index's
feature checksum and this module's version, so a rebuilt index never reuses stale channels.
A matcher appends ``weights * channels`` to the features (:func:`weighted`), so a pose's centre
carries its root motion and the Euclidean distance adds ``sum_c (w_c * dc)^2`` under the root.
"""

from __future__ import annotations

import hashlib
import json
import os
import uuid
from pathlib import Path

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


def _central_difference(x: np.ndarray, span: int, frame_time: float) -> np.ndarray:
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
    from .features import body_frames

    _, axes = body_frames(positions, roles)
    j = roles.joints
    legs = []
    for side in ("left", "right"):
        upper = np.linalg.norm(positions[:, j[f"knee_{side}"]] - positions[:, j[f"hip_{side}"]], axis=-1)
        lower = np.linalg.norm(positions[:, j[f"ankle_{side}"]] - positions[:, j[f"knee_{side}"]], axis=-1)
        legs.append(upper + lower)
    leg = float(np.median(np.concatenate(legs)))
    if not leg > 0:
        raise MocapError("zero leg length: cannot normalise root speed")
    span = max(1, int(round(SMOOTH_SECONDS / 2 / frame_time)))
    root = positions[:, roles.root]
    vel = _central_difference(root, span, frame_time)  # (frames, 3)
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
    turn = _central_difference(yaw, span, frame_time)
    return np.stack([speed, forward / floor, lateral / floor, turn], axis=1).astype(np.float32)


def motion_channels(path, frame_time: float | None = None) -> np.ndarray:
    """``(frames, 4)`` channels of one motion file (only the body-frame joints are computed)."""
    from .kinematics import world_positions
    from .readers import read_motion_file
    from .skeletons import detect_roles

    bvh = read_motion_file(path, frame_time=frame_time)[1]
    roles = detect_roles(bvh.hierarchy.names, bvh.hierarchy.parents, path=str(path),
                         offsets=bvh.hierarchy.offsets)
    joints = roles.feature_joints()
    return channels_from_positions(world_positions(bvh, joints), roles.subset(joints), bvh.frame_time)


def _cache_key(index) -> str:
    try:
        manifest = json.loads((Path(index.path) / "manifest.json").read_text())
        base = manifest["features_sha256"]
    except (OSError, ValueError, KeyError, TypeError):
        return ""
    return hashlib.sha1(f"{base}:{CHANNELS_VERSION}:{SMOOTH_SECONDS}:{SPEED_FLOOR}".encode()).hexdigest()[:16]


_MEMO: dict = {}


def library_channels(index) -> np.ndarray:
    """``(total_frames, 4)`` float32 channels of every indexed motion, rows as ``index.features``.

    Read from the cache file beside the index when its key matches, else computed from the files and
    written there (atomically; an unwritable folder only costs the recomputation next time). Indexes
    without a folder or data files (tests, in-memory) must carry a ``channels`` attribute instead.
    """
    own = getattr(index, "channels", None)
    if own is not None:
        own = np.asarray(own, dtype=np.float32)
        if own.shape != (int(index.starts[-1]), len(CHANNEL_NAMES)):
            raise MocapError(f"index channels have shape {own.shape}")
        return own
    folder = getattr(index, "path", None)
    key = _cache_key(index) if folder is not None else ""
    if key and key in _MEMO:
        return _MEMO[key]
    cache = Path(folder) / f"channels-{key}.npy" if key else None
    if cache is not None and cache.exists():
        try:
            out = np.load(cache, allow_pickle=False)
            if out.shape == (int(index.starts[-1]), len(CHANNEL_NAMES)):
                _MEMO[key] = out
                return out
        except (OSError, ValueError):
            pass
    blocks = []
    for entry in index.entries:
        path = Path(index.data_dir) / entry.path
        try:
            ch = motion_channels(path, frame_time=entry.frame_time)
        except (MocapError, OSError) as exc:
            raise MocapError(f"cannot compute motion channels: {exc}", path) from None
        if ch.shape[0] != entry.frames:
            raise MocapError(f"file has {ch.shape[0]} frames, the index says {entry.frames}: re-index", path)
        blocks.append(ch)
    out = (np.concatenate(blocks) if blocks else np.zeros((0, len(CHANNEL_NAMES)))).astype(np.float32)
    if cache is not None:
        tmp = cache.with_name(cache.name + f".{uuid.uuid4().hex[:8]}.tmp")
        try:
            np.save(tmp, out, allow_pickle=False)
            os.replace(tmp, cache)
        except OSError:
            tmp.unlink(missing_ok=True)
    if key:
        _MEMO[key] = out
    return out


def weighted(features: np.ndarray, channels: np.ndarray, weights=None) -> np.ndarray:
    """``(n, 24 + channels)`` float32: the features with ``weights * channels`` appended."""
    w = weight_vector(weights)
    return np.concatenate([np.asarray(features, np.float32), np.asarray(channels, np.float32) * w[None, :]],
                          axis=1)
