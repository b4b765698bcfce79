"""A motion's retrieval features without its whole motion array: BVH -> ``(frames, 24)`` float32.

Indexing and query clips need only the features, so the frame lines are parsed, put through forward
kinematics (only the joints the features use) and turned into features one block of about
``bvh.BLOCK_BYTES`` at a time. Peak memory is the file's bytes, the ``(frames, 24)`` float32 result
(0.13x a CMU file's size) and one block's temporaries, instead of the float64 motion array, world
rotations and positions of every frame at once (5.9x the file for a 2M-frame file; bench_memory.py).

The result equals ``motion_from_bvh(parse_bvh(...), positions=False)``: FK is per frame, and the
zero-length tolerance uses the same sampled body size. Errors are the same too, and come in the
same order (parse errors and frame-count errors before skeleton and feature errors).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .bvh import (BINARY_REASON, BLOCK_BYTES, BvhHeader, BvhMotion, _parse_rows, check_frame_count,
                  iter_motion_blocks, parse_header)
from .errors import MocapError
from .features import FEATURE_DIM, body_size, limb_features, size_sample_step
from .kinematics import world_positions
from .safe_io import check_memory, read_bytes
from .skeletons import SkeletonKind, detect_roles

# Peak memory of reading one file for its features, in multiples of its size: the bytes, a CRLF
# copy when line ends need normalising, the features, a block (bench_memory.py measures ~1.2x for LF).
MEMORY_FACTOR = 2.3


@dataclass
class ClipFeatures:
    """``features (frames, 24)`` float32 of one file, with what an index entry records about it."""

    path: str
    features: np.ndarray
    frame_time: float
    skeleton: str
    first_frame: int

    @property
    def num_frames(self) -> int:
        return int(self.features.shape[0])


def _sample_lines(header: BvhHeader, rows: np.ndarray, block_bytes: int) -> bytes:
    """The frame lines numbered ``rows`` (sorted, 0-based), joined by newlines, found block by block
    with the same cuts as :func:`bvh.iter_motion_blocks` (newline positions by numpy, no parsing)."""
    raw, out, pos, row = header.raw, [], header.start, 0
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
                        block_bytes: int = BLOCK_BYTES) -> ClipFeatures:
    """Features of BVH text, parsed and computed in frame blocks (see the module docstring).

    Raises:
        MocapError: as :func:`bvh.parse_bvh` then :func:`motion.motion_from_bvh` would.
    """
    header = parse_header(raw, path, frame_time=frame_time)
    hier, path = header.hierarchy, header.path
    try:
        roles = detect_roles(hier.names, hier.parents, extra=tuple(skeletons), path=path)
        joints = roles.feature_joints()
        sub_roles = roles.subset(joints)
    except MocapError as exc:
        roles, later = None, exc  # reported once the frame lines have been checked
    else:
        later = None
    check_memory(header.rows * FEATURE_DIM * 4, path, f"the features of {header.rows} frames")
    features = np.empty((header.rows, FEATURE_DIM), np.float32)

    def block_motion(block):
        return BvhMotion(path, hier, header.frame_time, block)

    size = None
    if roles is not None and header.end - header.start > block_bytes:
        # Several blocks: the tolerance's body size from the frames body_size samples in the whole.
        rows = np.arange(0, header.rows, size_sample_step(header.rows))
        try:
            sample = _parse_rows(_sample_lines(header, rows, block_bytes), 1, hier.num_channels, path)
            size = body_size(world_positions(block_motion(sample), joints), sampled=True)
        except MocapError:
            size = None  # a malformed line: the block loop below reports it with its line number
    for first, block in iter_motion_blocks(header, block_bytes):
        if roles is None or later is not None:
            continue  # only checking the remaining frame lines
        try:
            positions = world_positions(block_motion(block), joints)
            block_size = size if size is not None else body_size(positions)
            features[first:first + len(block)] = limb_features(positions, sub_roles, path,
                                                               size=block_size, frame0=first)
        except MocapError as exc:
            later = exc
    check_frame_count(header)
    if later is not None:
        raise later
    if header.rows == 0:
        raise MocapError("no frames", path)
    first = 1 if roles.synthetic_first_frame and not include_tpose and header.rows > 1 else 0
    return ClipFeatures(path, features, header.frame_time, roles.kind, first)


def read_clip_features(path: str | Path, *, frame_time: float | None = None,
                       skeletons: Iterable[SkeletonKind] = (), include_tpose: bool = False) -> ClipFeatures:
    """:func:`features_from_bytes` of a file read through :func:`safe_io.read_bytes` (a FIFO, a
    device, a file that cannot fit in memory or binary data refused before parsing)."""
    raw, _ = read_bytes(path, "BVH file", memory_factor=MEMORY_FACTOR, reject_nul=BINARY_REASON)
    return features_from_bytes(raw, path, frame_time=frame_time, skeletons=skeletons,
                               include_tpose=include_tpose)


def clip_features_for(path: str | Path) -> np.ndarray:
    """``(frames, 24)`` float32 features of a query clip (defaults of :func:`read_clip_features`)."""
    return read_clip_features(path).features
