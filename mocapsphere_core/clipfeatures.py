"""What indexing and a query clip need of a BVH file, without its whole motion array.

The frame lines are parsed, put through forward kinematics (only the joints the features use) and
turned into features one block of about ``bvh.BLOCK_BYTES`` at a time. What is kept for the whole
motion: the file's bytes, the ``(frames, 24)`` float32 features (0.13x a CMU file's size) and the
feature joints' ``(frames, j, 3)`` float64 positions (0.5x; the frame arrays of
``frame_arrays.py`` compute from them, some over time); not the float64 motion array, nor world
rotations and positions of every joint and frame at once (5.9x the file for a 2M-frame file
before; see bench_memory.py). The full motion array is parsed only if a frame array asks for
every joint (``FrameSource.positions()``).

The result equals ``motion_from_bvh(parse_bvh(...), positions=False)``: FK is per frame, and the
zero-length tolerance uses the same sampled body size. Errors are the same too, and come in the
same order (parse errors and frame-count errors before skeleton and feature errors).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bvh import (BINARY_REASON, BLOCK_BYTES, PARSE_MEMORY_FACTOR, BvhHeader, BvhMotion, _parse_rows,
                  check_frame_count, iter_motion_blocks, parse_header)
from .errors import MocapError
from .features import FEATURE_DIM, body_size, limb_features, size_sample_step
from .kinematics import world_positions
from .safe_io import check_memory, read_bytes
from .motion import _roles as motion_roles  # the one roles rule (table, then names and topology)
from .skeletons import SkeletonKind, SkeletonRoles

# A file is refused (one line naming its size) when this many times its size cannot fit in the memory
# available: the bytes, the feature-joint positions (~0.5x) and features (0.13x), a block's
# temporaries; bench_memory.py measures the peak.
MEMORY_FACTOR = 2.0


class _LazyMotion:
    """A ``BvhMotion`` stand-in whose ``(frames, channels)`` motion array is parsed on first use:
    from the bytes when kept, else by reading the file again (the bytes, 1x the file's size, are
    then freed before the frame arrays are computed)."""

    def __init__(self, header: BvhHeader, keep_bytes: bool, frame_time: float | None):
        self.path, self.hierarchy, self.frame_time = header.path, header.hierarchy, header.frame_time
        self._rows, self._override = header.rows, frame_time
        self._motion: np.ndarray | None = None
        self._header = header if keep_bytes else None

    @property
    def num_frames(self) -> int:
        return self._rows

    @property
    def motion(self) -> np.ndarray:
        if self._motion is None:
            header = self._header
            if header is None:
                from .readers import decompressed

                raw, _ = read_bytes(self.path, "motion file", memory_factor=PARSE_MEMORY_FACTOR)
                header = parse_header(decompressed(raw, self.path), self.path, frame_time=self._override)
                if header.rows != self._rows:
                    raise MocapError("the file changed while it was being read", self.path)
            motion = np.empty((header.rows, self.hierarchy.num_channels))
            for first, block in iter_motion_blocks(header):
                motion[first:first + len(block)] = block
            self._motion = motion
        return self._motion


@dataclass
class ClipFeatures:
    """One file's features and feature-joint positions, with what an index entry records about it.

    Attributes:
        features: ``(frames, 24)`` float32.
        feature_positions: ``(frames, j, 3)`` float64 world positions of ``roles.feature_joints()``.
        bvh: the parsed header; its ``motion`` is parsed only when asked for.
    """

    path: str
    features: np.ndarray
    frame_time: float
    skeleton: str
    first_frame: int
    feature_positions: np.ndarray
    roles: SkeletonRoles
    bvh: object

    @property
    def num_frames(self) -> int:
        return int(self.features.shape[0])



def _sample_lines(header: BvhHeader, rows: np.ndarray, block_bytes: int) -> bytes:
    """The frame lines numbered ``rows`` (sorted, 0-based), joined by newlines, found block by block
    with the same cuts as :func:`bvh.iter_motion_blocks` (newline positions by numpy, no parsing)."""
    out: list[bytes] = []
    raw, pos, row = header.raw, header.start, 0
    while pos < header.end and len(out) < len(rows):
        cut = raw.find(b"\n", min(pos + block_bytes, header.end), header.end)
        cut = header.end if cut < 0 else cut
        newlines = np.flatnonzero(np.frombuffer(raw, np.uint8, cut - pos, pos) == 10) + pos
        starts = np.concatenate([[pos], newlines + 1])
        ends = np.concatenate([newlines, [cut]])
        wanted = rows[(rows >= row) & (rows < row + len(starts))] - row
        out.extend(bytes(raw[starts[i]:ends[i]]) for i in wanted.tolist())
        row += len(starts)
        pos = cut + 1
    return b"\n".join(out)


def features_from_bytes(raw: bytes | bytearray, path: str | Path, *, frame_time: float | None = None,
                        skeletons: Iterable[SkeletonKind] = (), include_tpose: bool = False,
                        block_bytes: int = BLOCK_BYTES, keep_bytes: bool = True) -> ClipFeatures:
    """Features of BVH text, parsed and computed in frame blocks (see the module docstring).

    ``keep_bytes=False``: the result does not hold on to ``raw`` (a caller that drops its own
    reference frees it); a frame array asking for every joint then reads the file ``path`` again.

    Raises:
        MocapError: as :func:`bvh.parse_bvh` then :func:`motion.motion_from_bvh` would.
    """
    header = parse_header(raw, path, frame_time=frame_time)
    hier, path = header.hierarchy, header.path

    def block_motion(block):
        return BvhMotion(path, hier, header.frame_time, block)

    state: dict = {}  # roles, joints, sub_roles, features, kept, size; "later": a deferred error

    def start(first_rows: np.ndarray) -> None:
        """Roles from the hierarchy and frame 0 (motion.py's one rule), then the whole-motion arrays."""
        try:
            roles = motion_roles(block_motion(first_rows), skeletons, path)
        except MocapError as exc:
            state["later"] = exc  # reported once the frame lines have been checked
            return
        joints = roles.feature_joints()
        check_memory(header.rows * (FEATURE_DIM * 4 + len(joints) * 24), path,
                     f"the features of {header.rows} frames")
        state.update(roles=roles, joints=joints, sub_roles=roles.subset(joints),
                     features=np.empty((header.rows, FEATURE_DIM), np.float32),
                     kept=np.empty((header.rows, len(joints), 3)), size=None)
        if header.end - header.start > block_bytes:
            # Several blocks: the tolerance's body size from the frames body_size samples in the whole.
            rows = np.arange(0, header.rows, size_sample_step(header.rows))
            try:
                sample = _parse_rows(_sample_lines(header, rows, block_bytes), 1, hier.num_channels, path)
                state["size"] = body_size(world_positions(block_motion(sample), joints), sampled=True)
            except MocapError:
                pass  # a malformed line: the block loop reports it with its line number

    if header.rows == 0:
        start(np.empty((0, hier.num_channels)))
    for first, block in iter_motion_blocks(header, block_bytes):
        if first == 0:
            start(block[:1])
        if "later" in state:
            continue  # only checking the remaining frame lines
        try:
            positions = world_positions(block_motion(block), state["joints"])
            state["kept"][first:first + len(block)] = positions
            size = state["size"] if state["size"] is not None else body_size(positions)
            state["features"][first:first + len(block)] = limb_features(positions, state["sub_roles"], path,
                                                                        size=size, frame0=first)
        except MocapError as exc:
            state["later"] = exc
    check_frame_count(header)
    if "later" in state:
        raise state["later"]
    if header.rows == 0:
        raise MocapError("no frames", path)
    roles = state["roles"]
    first = 1 if roles.synthetic_first_frame and not include_tpose and header.rows > 1 else 0
    return ClipFeatures(path, state["features"], header.frame_time, roles.kind, first, state["kept"], roles,
                        _LazyMotion(header, keep_bytes, frame_time))


def read_motion_clip(path: str | Path, *, frame_time: float | None = None,
                     skeletons: Iterable[SkeletonKind] = (), include_tpose: bool = False,
                     asf: str | Path | None = None) -> tuple[ClipFeatures, str, os.stat_result]:
    """One motion file of any supported format as a :class:`ClipFeatures`, with the SHA-1 of its
    bytes as stored and their ``fstat``: what the indexer records.

    ``.bvh`` and ``.bvh.gz`` (and names of no known format, tried as BVH) are read through
    :func:`safe_io.read_bytes` (a FIFO, a device, a file that cannot fit in memory or binary data
    refused before parsing; a ``.gz`` inflated with the cap of ``readers.decompressed``) and
    computed in frame blocks; ``.amc`` goes through ``readers.read_motion_file`` (its ASF) and
    :func:`motion.motion_from_bvh` (AMC files are small: one capture take).
    """
    from .discover import motion_format
    from .readers import decompressed

    if motion_format(path) == "amc":
        from .motion import motion_from_bvh
        from .readers import read_motion_file

        raw, bvh = read_motion_file(path, frame_time=frame_time, asf=asf)
        info = os.stat(path)
        motion = motion_from_bvh(bvh, skeletons=skeletons, include_tpose=include_tpose, positions=False)
        clip = ClipFeatures(str(path), motion.features, motion.frame_time, motion.roles.kind, motion.first_frame,
                            motion.positions, motion.roles, motion.bvh)
        return clip, hashlib.sha1(raw).hexdigest(), info
    gz = str(path).lower().endswith(".gz")
    raw, info = read_bytes(path, "motion file", memory_factor=MEMORY_FACTOR,
                           reject_nul=None if gz else BINARY_REASON)
    sha1 = hashlib.sha1(raw).hexdigest()
    data = decompressed(raw, path)
    del raw  # the caller keeps no reference: the bytes are freed once the blocks are parsed
    clip = features_from_bytes(data, path, frame_time=frame_time, skeletons=skeletons,
                               include_tpose=include_tpose, keep_bytes=False)
    return clip, sha1, info


def read_clip_features(path: str | Path, *, frame_time: float | None = None,
                       skeletons: Iterable[SkeletonKind] = (), include_tpose: bool = False) -> ClipFeatures:
    """:func:`read_motion_clip` without the hash: a query clip outside the index."""
    return read_motion_clip(path, frame_time=frame_time, skeletons=skeletons, include_tpose=include_tpose)[0]


def clip_features_for(path: str | Path) -> np.ndarray:
    """``(frames, 24)`` float32 features of a query clip (defaults of :func:`read_clip_features`)."""
    return read_clip_features(path).features
