"""Euler channels -> local rotations -> world joint positions ``(frames, joints, 3)``.

BVH Euler angles are in degrees and intrinsic in the listed order: channels ``Zrotation Yrotation
Xrotation`` give ``R = Rz(z) @ Ry(y) @ Rx(x)``. A joint's local translation is its OFFSET, with
each component that has a position channel replaced by that channel's value (the convention of
files that carry positions on every joint, such as Bandai Namco's).

All frames are processed at once; the only Python loops run over the hierarchy's depth levels
(about ten for a human skeleton) and rotation orders, never over frames. Internally matrices are
stored component-major, ``(joints, 3, 3, frames)``, so each step is a few flat multiply-adds over
contiguous frame vectors: applying ``R @ Raxis(angle)`` only mixes two columns of ``R``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .bvh import BvhMotion, Hierarchy

_AXIS = {"X": 0, "Y": 1, "Z": 2}
_PLANE = ((1, 2), (2, 0), (0, 1))  # the two coordinates a rotation about X, Y, Z mixes


def axis_rotations(axis: int, degrees: np.ndarray) -> np.ndarray:
    """Rotation matrices about one coordinate axis (right-handed, counter-clockwise).

    Args:
        axis: 0, 1 or 2 for X, Y, Z.
        degrees: any shape ``S``.
    Returns:
        ``S + (3, 3)`` float64.
    """
    radians = np.radians(degrees)
    c, s = np.cos(radians), np.sin(radians)
    out = np.zeros(np.shape(degrees) + (3, 3))
    i, j = _PLANE[axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def euler_matrices(bvh: BvhMotion, joint: int) -> np.ndarray:
    """Local rotation of one joint for every frame, ``(frames, 3, 3)`` (reference path for tests)."""
    hier = bvh.hierarchy
    out = np.broadcast_to(np.eye(3), (bvh.num_frames, 3, 3)).copy()
    start = hier.channel_starts[joint]
    for k, chan in enumerate(hier.channels[joint]):
        if chan.endswith("rotation"):
            out = out @ axis_rotations(_AXIS[chan[0]], bvh.motion[:, start + k])
    return out


def ancestor_closure(hier: Hierarchy, joints: Sequence[int]) -> np.ndarray:
    """Sorted joint indices of ``joints`` and all their ancestors (what FK needs to place them)."""
    needed: set[int] = set()
    for joint in joints:
        joint = int(joint)
        while joint >= 0 and joint not in needed:
            needed.add(joint)
            joint = int(hier.parents[joint])
    return np.array(sorted(needed), dtype=np.int64)


def _channel_columns(hier: Hierarchy, joint: int) -> tuple[tuple[int, ...], list[int], list[tuple[int, int]]]:
    """Rotation axes in order, their motion columns, and (axis, column) of position channels."""
    start = int(hier.channel_starts[joint])
    axes, rot_cols, pos_cols = [], [], []
    for k, chan in enumerate(hier.channels[joint]):
        if chan.endswith("rotation"):
            axes.append(_AXIS[chan[0]])
            rot_cols.append(start + k)
        else:
            pos_cols.append((_AXIS[chan[0]], start + k))
    return tuple(axes), rot_cols, pos_cols


def forward_kinematics(bvh: BvhMotion, joints: Sequence[int] | None = None, *,
                       rotations: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
    """World rotations and positions of every frame.

    Args:
        bvh: the parsed file.
        joints: joints wanted (default all); only they and their ancestors are computed.
        rotations: also return world rotations; ``False`` skips the rotations of joints that
            no computed joint hangs from (faster when only positions are needed).
    Returns:
        rotations ``(frames, len(joints), 3, 3)`` (or ``None``) and positions
        ``(frames, len(joints), 3)``, float64, C-contiguous, file units and axes, in ``joints`` order.
    """
    hier = bvh.hierarchy
    frames = bvh.num_frames
    wanted = np.arange(hier.num_joints) if joints is None else np.asarray(joints, dtype=np.int64)
    computed = ancestor_closure(hier, wanted.tolist())
    slot_of = {int(j): s for s, j in enumerate(computed)}
    count = len(computed)
    parent_slot = np.full(count, -1, dtype=np.int64)
    depth = np.zeros(count, dtype=np.int64)
    for s, j in enumerate(computed):  # parents precede children in BVH order
        p = int(hier.parents[j])
        if p >= 0:
            parent_slot[s] = slot_of[p]
            depth[s] = depth[slot_of[p]] + 1
    has_child = np.zeros(count, dtype=bool)
    has_child[parent_slot[parent_slot >= 0]] = True
    need_rotation = has_child | rotations

    motion_t = bvh.motion.T  # (channels, frames): frame vectors contiguous after the gather
    world_r = np.empty((count, 3, 3, frames))
    world_p = np.empty((count, 3, frames))
    for level in range(int(depth.max()) + 1 if count else 0):
        slots = np.flatnonzero(depth == level)
        # Translations: OFFSET, with position channels replacing their components.
        local_t = np.repeat(hier.offsets[computed[slots]][:, :, None], frames, axis=2)
        by_order: dict[tuple[int, ...], list[tuple[int, list[int]]]] = {}
        for k, slot in enumerate(slots):
            axes, rot_cols, pos_cols = _channel_columns(hier, int(computed[slot]))
            for axis, col in pos_cols:
                local_t[k, axis] = motion_t[col]
            if need_rotation[slot]:
                by_order.setdefault(axes, []).append((k, rot_cols))
        parents = parent_slot[slots]
        if level == 0:
            world_p[slots] = local_t
            base = np.broadcast_to(np.eye(3)[None, :, :, None], (len(slots), 3, 3, frames))
        else:
            parent_r = world_r[parents]  # (n, 3, 3, frames)
            world_p[slots] = world_p[parents] + np.einsum("nikf,nkf->nif", parent_r, local_t)
            base = parent_r
        for axes, members in by_order.items():
            rows = np.array([m[0] for m in members])
            rot = np.array(base[rows])  # copy: columns are mixed in place below
            if axes:
                angles = np.radians(motion_t[np.array([m[1] for m in members])])  # (n, axes, frames)
                cos, sin = np.cos(angles)[:, None], np.sin(angles)[:, None]
                for k, axis in enumerate(axes):
                    i, j = _PLANE[axis]
                    col_i, col_j = rot[:, :, i].copy(), rot[:, :, j]
                    c, s = cos[:, :, k], sin[:, :, k]
                    rot[:, :, i] = c * col_i + s * col_j
                    rot[:, :, j] = c * col_j - s * col_i
            world_r[slots[rows]] = rot
    order = np.array([slot_of[int(j)] for j in wanted], dtype=np.int64)
    positions = np.ascontiguousarray(world_p[order].transpose(2, 0, 1))
    if not rotations:
        return None, positions
    return np.ascontiguousarray(world_r[order].transpose(3, 0, 1, 2)), positions


def world_positions(bvh: BvhMotion, joints: Sequence[int] | None = None) -> np.ndarray:
    """World joint positions ``(frames, len(joints), 3)`` float64 (all joints by default)."""
    return forward_kinematics(bvh, joints, rotations=False)[1]


def end_site_positions(bvh: BvhMotion) -> tuple[np.ndarray, np.ndarray]:
    """World positions of End Sites, for drawing heads, toes and fingertips.

    Returns:
        parent joint index of each End Site ``(sites,)`` and positions ``(frames, sites, 3)``.
    """
    hier = bvh.hierarchy
    owners = np.flatnonzero(~np.isnan(hier.end_sites[:, 0]))
    rotations, positions = forward_kinematics(bvh, owners.tolist())
    tips = positions + (rotations @ hier.end_sites[owners][None, :, :, None])[..., 0]
    return owners, tips
