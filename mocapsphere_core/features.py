"""Body frame and the paper's 24-D limb feature: 8 unit bone vectors ``(frames, 24)`` float32.

Body frame per frame (Wei et al.): origin at the root; OY = unit(spine_top - root); preliminary
OX' = hip_left - hip_right; OZ = unit(OX' x OY); OX = OY x OZ. Expressing the limb vectors in it
removes position and facing; making them unit vectors removes scale.
"""

from __future__ import annotations

import numpy as np

from .errors import MocapError
from .skeletons import LIMB_ORDER, SkeletonRoles

#: A frame axis or bone shorter than this fraction of the skeleton's size is treated as zero:
#: building a frame from it would turn rounding noise into a direction.
DEGENERATE_FRACTION = 1e-6
FEATURE_DIM = 3 * len(LIMB_ORDER)


def size_sample_step(frames: int) -> int:
    """Every how many frames :func:`body_size` samples a motion of ``frames`` frames."""
    return max(1, frames // 64)


def body_size(positions: np.ndarray, *, sampled: bool = False) -> float:
    """A length for relative tolerances: the skeleton's largest extent over up to 64 sampled frames
    (the body's own size, not the distance it travels; sampling keeps it off the hot path).
    ``sampled``: ``positions`` already holds just the sampled frames (blockwise readers)."""
    if not positions.size:
        return 1.0
    sample = positions if sampled else positions[::size_sample_step(len(positions))]
    extent = float(np.ptp(sample, axis=1).max())
    return extent if np.isfinite(extent) and extent > 0 else 1.0


def body_frames(positions: np.ndarray, roles: SkeletonRoles, path: str | None = None,
                size: float | None = None, frame0: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The paper's body frame for every frame.

    Args:
        positions: ``(frames, joints, 3)`` world positions, indexed like the hierarchy.
        roles: which joints are root, spine top and hips.
        size: the skeleton's size for the zero-length tolerance (default :func:`body_size`).
        frame0: the file's frame number of ``positions[0]`` (for messages, when given a block).
    Returns:
        origins ``(frames, 3)`` and axes ``(frames, 3, 3)`` whose rows are OX, OY, OZ (unit,
        orthogonal, right-handed), so ``axes @ v`` expresses a world vector ``v`` in the frame.
    Raises:
        MocapError: when the up axis or the hip axis is (near) zero, or the two are parallel.
    """
    finite = np.isfinite(positions).reshape(len(positions), -1).all(axis=1)
    if not finite.all():  # huge but finite file values can overflow in FK; inf - inf gives NaN
        bad = np.flatnonzero(~finite)
        raise MocapError(f"joint positions are not finite (values too large) in {bad.size} frame(s), "
                         f"first frame {frame0 + int(bad[0])}", path)
    origin = positions[:, roles.root]
    up = positions[:, roles.spine_top] - origin
    across = positions[:, roles.hip_left] - positions[:, roles.hip_right]
    tolerance = DEGENERATE_FRACTION * (body_size(positions) if size is None else size)
    up_len = np.linalg.norm(up, axis=-1)
    forward = np.cross(across, up)
    forward_len = np.linalg.norm(forward, axis=-1)
    for length, what in ((up_len, "up axis (root to spine top)"),
                         (np.linalg.norm(across, axis=-1), "hip axis (right hip to left hip)"),
                         (forward_len / np.maximum(up_len, tolerance), "hip axis across the up axis")):
        bad = np.flatnonzero(length <= tolerance)
        if bad.size:
            raise MocapError(f"degenerate body frame: {what} has zero length in {bad.size} frame(s), "
                             f"first frame {frame0 + int(bad[0])}; check the skeleton's role table", path)
    oy = up / up_len[:, None]
    oz = forward / forward_len[:, None]
    ox = np.cross(oy, oz)
    return origin, np.stack([ox, oy, oz], axis=1)


def limb_features(positions: np.ndarray, roles: SkeletonRoles, path: str | None = None, *,
                  size: float | None = None, frame0: int = 0) -> np.ndarray:
    """The 24-D feature: 8 limb directions as unit vectors in the body frame.

    Args:
        positions: ``(frames, joints, 3)`` world positions, indexed like the hierarchy.
        roles: the skeleton's roles; limbs in :data:`~mocapsphere_core.skeletons.LIMB_ORDER`.
        size, frame0: when ``positions`` is one block of a longer motion, that motion's
            :func:`body_size` and the block's first frame number (so blocks give what the whole gives).
    Returns:
        ``(frames, 24)`` float32: limb ``i`` occupies columns ``3i:3i+3`` as (x, y, z) in OX, OY, OZ.
    """
    size = body_size(positions) if size is None else size
    _, axes = body_frames(positions, roles, path, size, frame0)
    bones = positions[:, roles.limbs[:, 1]] - positions[:, roles.limbs[:, 0]]  # (frames, 8, 3)
    lengths = np.linalg.norm(bones, axis=-1)
    zero = lengths <= DEGENERATE_FRACTION * size
    if zero.any():
        frame, limb = np.argwhere(zero)[0]
        raise MocapError(f"zero-length limb {LIMB_ORDER[limb]} in frame {frame0 + int(frame)}", path)
    local = np.einsum("fij,fbj->fbi", axes, bones / lengths[..., None])
    return np.ascontiguousarray(local.reshape(len(positions), FEATURE_DIM), dtype=np.float32)


def leg_length(positions: np.ndarray, roles, purpose: str) -> float:
    """Median over frames of upper + lower leg, both legs: the skeleton's length unit.

    Args:
        positions: ``(frames, joints, 3)`` world positions indexed like ``roles``.
        purpose: what the length normalises, for the error message.
    """
    j = roles.joints
    legs = []
    for side in ("left", "right"):
        upper = np.linalg.norm(positions[:, j[f"knee_{side}"]] - positions[:, j[f"hip_{side}"]], axis=-1)
        lower = np.linalg.norm(positions[:, j[f"ankle_{side}"]] - positions[:, j[f"knee_{side}"]], axis=-1)
        legs.append(upper + lower)
    leg = float(np.median(np.concatenate(legs)))
    if not leg > 0:
        raise MocapError(f"zero leg length: cannot normalise {purpose}")
    return leg
