"""Skeleton topology for drawing, unit normalisation and the figure colour palette.

Drawing units are skeleton heights: a clip's positions ``(frames, joints, 3)`` in file
units (CMU inches*0.45, Bandai centimetres, Y up) are divided by the skeleton's height and
shifted so the clip's lowest point sits on the ground (y = 0) and its first root is at x = z = 0.
So CMU and Bandai figures come out the same size and framing needs no per-format code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Distinct per-skeleton colours (linear-ish RGB in 0..1), after the Tableau 10 palette.
PALETTE = np.array([
    [0.12, 0.47, 0.71], [0.89, 0.40, 0.10], [0.17, 0.63, 0.17], [0.84, 0.15, 0.16],
    [0.58, 0.40, 0.74], [0.55, 0.34, 0.29], [0.89, 0.47, 0.76], [0.05, 0.45, 0.45],
    [0.74, 0.74, 0.13], [0.09, 0.75, 0.81],
])

LEFT_SHADE, RIGHT_SHADE = 0.45, -0.35   # left limbs lighter (towards white), right darker


def skeleton_color(i: int) -> np.ndarray:
    return PALETTE[i % len(PALETTE)].copy()


def skeleton_height(positions: np.ndarray) -> float:
    """Standing height in file units from ``(frames, joints, 3)`` positions.

    The median over frames of the vertical extent: robust to the odd crouch or jump and
    independent of the file's units.
    """
    pos = np.asarray(positions, float)
    extent = pos[..., 1].max(axis=-1) - pos[..., 1].min(axis=-1)
    h = float(np.median(extent))
    if not np.isfinite(h) or h <= 0:
        h = float(np.ptp(pos.reshape(-1, 3), axis=0).max()) or 1.0
    return h


def shade(color: np.ndarray, side: np.ndarray) -> np.ndarray:
    """Per-element colours ``(n, 3)``: ``color`` lightened for side +1, darkened for -1."""
    side = np.asarray(side)[:, None].astype(float)
    c = np.asarray(color, float)[None, :]
    lighter = c + (1 - c) * LEFT_SHADE
    darker = c * (1 + RIGHT_SHADE)
    return np.where(side > 0, lighter, np.where(side < 0, darker, c))


@dataclass
class Skeleton:
    """What the renderer needs to know about a skeleton.

    parents: ``(joints,)`` int, -1 for a root. side: ``(joints,)`` int8, -1 right, 0 centre,
    +1 left. bones: ``(bones, 2)`` (child, parent) pairs with non-zero length, inside the body.
    joints: ``(n,)`` indices of joints drawn as spheres (one per distinct position).
    root: the body's root joint (the skeleton roles' pelvis). Only it and its descendants are
    drawn: a BVH ROOT above it (Bandai's ``joint_Root``, a reference point on the floor) is not
    part of the body.
    """

    parents: np.ndarray
    side: np.ndarray
    bones: np.ndarray
    joints: np.ndarray
    root: int = 0

    @property
    def body(self) -> np.ndarray:
        """``(n,)`` indices of the root and its descendants (the joints that make the figure)."""
        return np.nonzero(body_mask(self.parents, self.root))[0]

    @classmethod
    def build(cls, parents, side=None, rest: np.ndarray | None = None, root: int = 0) -> "Skeleton":
        """From parents, sides and a rest pose ``(joints, 3)`` used to drop zero-length bones
        (CMU's LHipJoint/RHipJoint/LowerBack-style zero OFFSETs). ``root``: the body's root
        joint; its strict ancestors and the bones to them are left out."""
        parents = np.asarray(parents, np.int64)
        n = len(parents)
        root = int(root)
        side = np.zeros(n, np.int8) if side is None else np.asarray(side, np.int8)
        body = body_mask(parents, root)
        child = np.nonzero((parents >= 0) & body)[0]
        child = child[child != root]          # the root's own bone goes to an ancestor
        keep = np.ones(len(child), bool)
        if rest is not None:
            rest = np.asarray(rest, float)
            scale = max(float(np.ptp(rest, axis=0).max()), 1e-9)
            length = np.linalg.norm(rest[child] - rest[parents[child]], axis=1)
            keep = length > 1e-4 * scale
        bones = np.c_[child[keep], parents[child[keep]]]
        # A joint whose bone has zero length coincides with its parent: one sphere is enough.
        coincident = np.zeros(n, bool)
        coincident[child[~keep]] = True
        return cls(parents, side, bones, np.nonzero(body & ~coincident)[0], root)

    @classmethod
    def from_motion(cls, motion) -> "Skeleton":
        """From a ``mocapsphere_core.motion.Motion`` (body rooted at ``motion.roles.root``)."""
        rest = motion.positions[0]
        return cls.build(motion.bvh.hierarchy.parents, motion.roles.side, rest, root=motion.roles.root)


def body_mask(parents, root: int = 0) -> np.ndarray:
    """``(joints,)`` bool: True for ``root`` and its descendants. BVH lists a parent before
    its children, so one pass in file order suffices (a few dozen joints, not per frame)."""
    parents = np.asarray(parents, np.int64)
    mask = np.zeros(len(parents), bool)
    if len(parents):
        mask[int(root)] = True
        for j in range(int(root) + 1, len(parents)):
            mask[j] = parents[j] >= 0 and mask[parents[j]]
    return mask


def normalise(positions: np.ndarray, height: float | None = None, *, root: int = 0,
              joints: np.ndarray | None = None) -> np.ndarray:
    """File-unit ``(frames, joints, 3)`` -> drawing units (heights), ground at y = 0 (the lowest
    of ``joints``, default all), first frame's ``root`` joint at x = z = 0. Returns float32 of
    the same shape."""
    pos = np.asarray(positions, float)
    body = pos if joints is None else pos[:, joints]
    h = skeleton_height(body) if height is None else float(height)
    out = pos / h
    shift = np.array([out[0, root, 0], body[..., 1].min() / h, out[0, root, 2]])
    return (out - shift).astype(np.float32)


def heading_rotation(positions: np.ndarray, root: int = 0) -> np.ndarray:
    """Rotate normalised ``(frames, joints, 3)`` about Y so the ``root`` joint travels along +X
    (filmstrips spread along X). A clip that barely moves is returned unchanged."""
    path = positions[:, root]  # (frames, 3) of the root joint
    d = path[-1] - path[0]
    if np.hypot(d[0], d[2]) < 0.2:
        return positions
    a = np.arctan2(d[2], d[0])            # rotate by +a about Y maps (cos a, sin a) onto +X
    c, s = np.cos(a), np.sin(a)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], np.float32)
    origin = np.array([path[0, 0], 0, path[0, 2]], np.float32)
    return ((positions - origin) @ rot.T + origin).astype(np.float32)
