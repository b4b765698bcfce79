"""The per-frame arrays an index stores: a registry of named specs, each computed at index time.

Every quantity a retrieval method reads per library frame is one entry here. The indexer already
has each file's joint positions; it calls every spec's ``compute`` on them and stores the result as
its own checksummed ``<name>-<run id>.npy`` beside the manifest (index format v2, ``index.py``).
A query memory-maps what it needs and never reads a library BVH file.

To add a descriptor, append one :class:`FrameArraySpec` to :data:`FRAME_ARRAYS` (or call
:func:`register_frame_array` from the module that defines it, imported below). Changing a spec's
``version`` or columns makes every index built with the old one rebuild its arrays on the next
``mocapsphere index`` (the manifest records each array's name, version and columns).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, cast

import numpy as np

from .errors import MocapError
from .skeletons import SkeletonRoles

if TYPE_CHECKING:
    from .bvh import BvhMotion

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass
class FrameSource:
    """What a spec computes from: one parsed motion, as the indexer (or a query clip reader) has it.

    Attributes:
        path: the file (for error messages).
        bvh: the parsed file (``bvh.BvhMotion``: hierarchy, channels, frame time).
        roles: role joints resolved in the FULL hierarchy (``skeletons.SkeletonRoles``).
        frame_time: seconds per frame (after any per-library override).
        first_frame: first frame used for retrieval.
        features: ``(frames, 24)`` float32 paper limb features (already computed).
        feature_positions: ``(frames, j, 3)`` world positions of ``roles.feature_joints()`` only,
            indexed by ``feature_roles`` (root, spine top, hips, knees, ankles, shoulders, elbows...).
        feature_roles: ``roles.subset(roles.feature_joints())``.
    """

    path: str
    bvh: object
    roles: SkeletonRoles
    frame_time: float
    first_frame: int
    features: np.ndarray
    feature_positions: np.ndarray
    feature_roles: SkeletonRoles
    _all_positions: np.ndarray | None = field(default=None, repr=False)

    @property
    def frames(self) -> int:
        return int(self.features.shape[0])

    def positions(self) -> np.ndarray:
        """``(frames, joints, 3)`` float64 world positions of EVERY joint of the hierarchy (indexed
        like ``roles``), computed on first use (a spec needing hands, head or feet pays for it)."""
        if self._all_positions is None:
            from .kinematics import world_positions

            self._all_positions = world_positions(cast("BvhMotion", self.bvh))  # or its lazy stand-in
        return self._all_positions


@dataclass(frozen=True)
class FrameArraySpec:
    """One stored per-frame array.

    Attributes:
        name: key and file stem (``[a-z][a-z0-9_]*``); methods ask the index for it by this name.
        columns: one name per column (the manifest records them).
        version: bump when ``compute`` changes meaning, so old indexes rebuild this array.
        compute: ``FrameSource -> (frames, len(columns))`` float32, finite.
        doc: one line for the manifest and the docs.
    """

    name: str
    columns: tuple[str, ...]
    version: int
    compute: Callable[[FrameSource], np.ndarray]
    doc: str = ""


#: name -> spec, in storage order. "features" (the paper's 24-D limb vectors) is always first.
FRAME_ARRAYS: dict[str, FrameArraySpec] = {}


def register_frame_array(spec: FrameArraySpec) -> FrameArraySpec:
    """Add ``spec`` to :data:`FRAME_ARRAYS` (a second spec of the same name is an error)."""
    if not _NAME.match(spec.name):
        raise ValueError(f"frame array name {spec.name!r} must match {_NAME.pattern}")
    if spec.name in FRAME_ARRAYS and FRAME_ARRAYS[spec.name] is not spec:
        raise ValueError(f"frame array {spec.name!r} is registered twice")
    if not spec.columns:
        raise ValueError(f"frame array {spec.name!r} has no columns")
    FRAME_ARRAYS[spec.name] = spec
    return spec


def array_signature(names=None) -> dict[str, dict]:
    """``{name: {"version", "columns"}}`` of the registered arrays (what an index must match to reuse)."""
    names = list(FRAME_ARRAYS) if names is None else names
    return {n: {"version": FRAME_ARRAYS[n].version, "columns": list(FRAME_ARRAYS[n].columns)} for n in names}


def compute_frame_arrays(source: FrameSource, names=None) -> dict[str, np.ndarray]:
    """Every registered array (or those in ``names``) of one motion: ``{name: (frames, k) float32}``.

    Raises:
        MocapError: a spec returned the wrong shape or a non-finite value (never stored silently).
    """
    out = {}
    for name in (FRAME_ARRAYS if names is None else names):
        spec = FRAME_ARRAYS.get(name)
        if spec is None:
            raise MocapError(f"unknown frame array {name!r}; known: {', '.join(FRAME_ARRAYS)}", source.path)
        arr = np.ascontiguousarray(spec.compute(source), dtype=np.float32)
        if arr.shape != (source.frames, len(spec.columns)):
            raise MocapError(f"frame array {name!r} has shape {arr.shape}, expected "
                             f"({source.frames}, {len(spec.columns)})", source.path)
        if not np.isfinite(arr).all():
            bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
            raise MocapError(f"frame array {name!r} is not finite at frame {bad}", source.path)
        out[name] = arr
    return out


def source_from_motion(motion) -> FrameSource:
    """The :class:`FrameSource` of a ``motion.Motion`` (loaded with or without all positions)."""
    joints = motion.roles.feature_joints()
    if motion.positions.shape[1] == len(motion.names):  # all joints computed: pick the feature joints
        feature_positions, full = motion.positions[:, joints], motion.positions
    else:  # positions=False: only the feature joints, in feature_joints() order
        feature_positions, full = motion.positions, None
    return FrameSource(str(motion.path), motion.bvh, motion.roles, float(motion.frame_time),
                       int(motion.first_frame), motion.features, feature_positions,
                       motion.roles.subset(joints), full)


def source_from_clip(clip) -> FrameSource:
    """The :class:`FrameSource` of a ``clipfeatures.ClipFeatures`` (features and feature-joint
    positions computed in frame blocks; every joint's positions only when a spec asks)."""
    joints = clip.roles.feature_joints()
    return FrameSource(str(clip.path), clip.bvh, clip.roles, float(clip.frame_time), int(clip.first_frame),
                       clip.features, clip.feature_positions, clip.roles.subset(joints))


def file_frame_arrays(path, *, frame_time: float | None = None, names=None) -> tuple[object, dict]:
    """``(clip, {name: (frames, k)})`` of one file outside any index (a query clip); ``clip`` is a
    ``clipfeatures.ClipFeatures`` (``frame_time``, ``first_frame``, ``features``)."""
    from .clipfeatures import read_clip_features  # blockwise: bounded memory, safe_io reading

    clip = read_clip_features(path, frame_time=frame_time)
    return clip, compute_frame_arrays(source_from_clip(clip), names)


# -- the built-in arrays ---------------------------------------------------------------------------

def _features(src: FrameSource) -> np.ndarray:
    return src.features


def _channels(src: FrameSource) -> np.ndarray:
    from .channels import channels_from_positions

    return channels_from_positions(src.feature_positions, src.feature_roles, src.frame_time)


def _hands(src: FrameSource) -> np.ndarray:
    from .descriptors import hand_positions

    return hand_positions(src.feature_positions, src.feature_roles, src.path)


def _feet(src: FrameSource) -> np.ndarray:
    from .gait import slower_foot_speed

    return slower_foot_speed(src.feature_positions, src.feature_roles, src.frame_time)


def _register_builtins() -> None:
    from .channels import CHANNEL_NAMES, CHANNELS_VERSION
    from .features import FEATURE_DIM
    from .skeletons import LIMB_ORDER

    cols = tuple(f"{limb}.{axis}" for limb in LIMB_ORDER for axis in "xyz")
    assert len(cols) == FEATURE_DIM
    register_frame_array(FrameArraySpec(
        "features", cols, 1, _features,
        "the paper's 24-D feature: 8 unit limb vectors in the body frame (Wei et al.)"))
    register_frame_array(FrameArraySpec(
        "channels", tuple(CHANNEL_NAMES), CHANNELS_VERSION, _channels,
        "root motion relative to the facing: speed, ahead, aside, turn (channels.py)"))
    from .descriptors import HANDS_COLUMNS, HANDS_VERSION

    register_frame_array(FrameArraySpec(
        "hands", HANDS_COLUMNS, HANDS_VERSION, _hands,
        "wrist positions relative to the root in the body frame, in leg lengths (descriptors.py)"))
    from .gait import FEET_COLUMNS, FEET_VERSION

    register_frame_array(FrameArraySpec(
        "feet", FEET_COLUMNS, FEET_VERSION, _feet,
        "the slower ankle's horizontal speed in leg lengths per second: flight when a run (gait.py)"))


_register_builtins()
