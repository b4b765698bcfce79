"""A loaded motion: the file, its skeleton roles, world positions and features, in one object."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bvh import BvhMotion
from .errors import MocapError
from .features import limb_features
from .kinematics import world_positions
from .skeletons import SkeletonKind, SkeletonRoles, detect_roles


@dataclass
class Motion:
    """One motion clip ready for retrieval and display.

    Attributes:
        path: the file.
        bvh: the parsed file (hierarchy and channels).
        roles: role joints resolved in this hierarchy.
        positions: ``(frames, joints, 3)`` float64 world positions, file units, Y up.
        features: ``(frames, 24)`` float32 limb feature per frame.
        frame_time: seconds per frame.
        first_frame: first frame used for retrieval: 1 when frame 0 is a converter's synthetic
            T-pose (cgspeed CMU files), else 0. The T-pose stays loadable and drawable.
    """

    path: str
    bvh: BvhMotion
    roles: SkeletonRoles
    positions: np.ndarray
    features: np.ndarray
    frame_time: float
    first_frame: int

    @property
    def num_frames(self) -> int:
        return int(self.features.shape[0])

    @property
    def names(self) -> tuple[str, ...]:
        return self.bvh.hierarchy.names

    @property
    def parents(self) -> np.ndarray:
        return self.bvh.hierarchy.parents


def load_motion(path: str | Path, *, frame_time: float | None = None,
                skeletons: Iterable[SkeletonKind] = (), include_tpose: bool = False,
                positions: bool = True, asf: str | Path | None = None) -> Motion:
    """Read a motion file (BVH or AMC, optionally ``.gz``) and compute what retrieval and
    display need. An AMC becomes an equivalent BVH (:mod:`.asf`); ``asf`` is its ``--asf``.

    Args:
        frame_time: seconds per frame overriding the file's (a per-library setting).
        skeletons: user role-table entries tried before the built-in ones.
        include_tpose: retrieve frame 0 even when the dialect marks it as a synthetic T-pose.
        positions: keep all joints' world positions; ``False`` computes only the joints the
            features need (faster indexing) and leaves ``positions`` holding just those,
            ordered as ``roles.feature_joints()``.
    """
    from .readers import read_motion_file  # readers -> asf -> bvh; kept out of import time

    bvh = read_motion_file(path, frame_time=frame_time, asf=asf)[1]
    return motion_from_bvh(bvh, skeletons=skeletons, include_tpose=include_tpose, positions=positions)


def motion_from_bvh(bvh: BvhMotion, *, skeletons: Iterable[SkeletonKind] = (),
                    include_tpose: bool = False, positions: bool = True) -> Motion:
    """The :class:`Motion` of an already parsed file (see :func:`load_motion`)."""
    path = bvh.path
    roles = _roles(bvh, skeletons, path)
    if bvh.num_frames == 0:
        raise MocapError("no frames", path)
    if positions:
        world = world_positions(bvh)
        features = limb_features(world, roles, path)
    else:
        joints = roles.feature_joints()
        world = world_positions(bvh, joints)
        features = limb_features(world, roles.subset(joints), path)
    first = 1 if roles.synthetic_first_frame and not include_tpose and bvh.num_frames > 1 else 0
    return Motion(path, bvh, roles, world, features, bvh.frame_time, first)


def _roles(bvh: BvhMotion, skeletons, path) -> SkeletonRoles:
    """The table's roles; for the fallback also the rest pose (OFFSETs with position channels
    from frame 0) and frame 0's world positions (computed only when the table has no entry)."""
    from .skeleton_detect import rest_offsets

    hier = bvh.hierarchy
    if not bvh.num_frames:
        return detect_roles(hier.names, hier.parents, extra=tuple(skeletons), path=path, offsets=hier.offsets)
    rest = rest_offsets(hier.offsets, hier.channels, bvh.motion[0])
    try:
        return detect_roles(hier.names, hier.parents, extra=tuple(skeletons), path=path, offsets=rest)
    except MocapError as first:
        if not first.reason.startswith("not a human skeleton"):
            raise
        one = BvhMotion(bvh.path, hier, bvh.frame_time, bvh.motion[:1])
        pose = world_positions(one)[0]
        return detect_roles(hier.names, hier.parents, extra=tuple(skeletons), path=path, offsets=rest, pose=pose)
