"""The "robust" method: the paper's cover domains and Remark / part sequences, made robust.

The paper's idea is kept whole: each key pose has a cover domain (balls around its centres), each frame
gets the pose whose domain it lies in, the labels are simplified, and a motion matches when its
simplified sequence contains the Remark Sequence (similar) or a part sequence (main similar). What
changes, each rule aimed at a measured failure of the paper's method:

1. **A radius per pose** (:func:`radii.auto_radii`), not one global delta. A frame's label is the pose
   with the smallest *relative* distance ``d_k / r_k``, covered when that is ``<= 1``. The query's
   ``delta``, when given, sets every radius to it (the paper's rule); its ``radius_scale`` multiplies
   the automatic radii; the result's ``at_delta(d)`` scales all radii by ``d / delta``. Since every
   radius scales alike, a frame's nearest pose does not depend on the scale: the query keeps the
   per-row relative distance at scale 1, and each delta is one threshold pass.
2. **Minimum duration** in seconds, not frames: covered runs shorter than ``MIN_RUN_S`` are noise and
   dropped before simplification (at 30 Hz and at 120 Hz alike).
3. **Cyclic Remark Sequences**: when the query marks a pose again after its last pose, any rotation
   of ``[1..p]`` matches, so a walk that starts in mid-stride matches too.
4. **Motion channels** (the index's ``channels`` frame array) beside the 24-D limb vector, weighted.
5. **Ranking by match quality**: completeness (1 for a full Remark Sequence, ``(p-1)/p`` for a part
   sequence) times mean closeness ``1 - d/r`` of the covered frames in the matched segments.
6. **Relative coverage**: a motion is retrieved only when the fraction of its frames that the cover
   domains cover is at least ``MIN_RELATIVE_COVERAGE`` x that fraction in the query clip itself.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from ..channels import weight_vector
from ..cover import check_delta, nearest_pose_distances, pose_minimum, row_norms_sq
from ..radii import auto_radii
from ..sequence import part_sequences, remark_sequence
from ..protocols import IndexLike
from .base import (CoverResult, QueryClip, features_row_sq, first_frames, index_motion_parity, invalid_rows,
                   run_rows)
from .registry import Method, register_method
from .value_changes import SKIP_ROWS, skipping_value_changes, value_changes

NAME = "robust"
MIN_RUN_S = 0.1
USE_PARTS = True
#: Rule 6: a motion covered less than this fraction of the query clip's own coverage is dropped
#: (0 turns the rule off). Chosen on the leave-one-out runs of both shared datasets together.
MIN_RELATIVE_COVERAGE = 0.4


def is_cyclic(key_poses) -> bool:
    """A query is cyclic when pose 1 is marked again after a frame of its last pose ``p >= 2``."""
    if len(key_poses) < 2:
        return False
    return max(key_poses[0]) > min(key_poses[-1])


def _rotations(seq: tuple[int, ...]) -> list[tuple[int, ...]]:
    return [seq[i:] + seq[:i] for i in range(len(seq))]


def patterns(p: int, cyclic: bool) -> tuple[list, list]:
    """``(full, parts)``: the Remark Sequence patterns and the part-sequence patterns to search.
    Cyclic queries search every rotation of ``[1..p]`` and the part sequences of every rotation."""
    full = [remark_sequence(p)]
    parts = part_sequences(p) if USE_PARTS else []
    if cyclic and p >= 2:
        full = _rotations(remark_sequence(p))
        parts = sorted({tuple(x) for r in full for x in
                        ([r[:k] + r[k + 1:] for k in range(p)] if USE_PARTS and p >= 3 else [])})
    return full, parts


def min_run_frames(frame_time) -> np.ndarray:
    """Minimum run length in frames for each frame time (``MIN_RUN_S`` seconds, at least 1)."""
    return np.maximum(1, np.ceil(MIN_RUN_S / np.asarray(frame_time, np.float64) - 1e-9)).astype(np.int64)


def drop_short_runs(rows: np.ndarray, labels: np.ndarray, groups: np.ndarray, min_run):
    """Rule 2 on covered rows: ``(rows, labels, groups)`` without the runs shorter than their group's
    minimum.

    Args:
        rows: ``(c,)`` sorted covered rows; labels: ``(c,)`` their poses.
        groups: ``(c,)`` motion of each row (a run never crosses motions).
        min_run: ``(motions,)`` minimum run length in frames per motion (looked up at run starts
            only), or one int for every row.
    """
    if rows.size == 0:
        return rows, labels, groups
    brk = np.empty(rows.size, dtype=bool)
    brk[0] = True
    np.not_equal(rows[1:] - rows[:-1], 1, out=brk[1:])
    brk[1:] |= labels[1:] != labels[:-1]
    brk[1:] |= groups[1:] != groups[:-1]
    first = np.flatnonzero(brk)
    length = np.diff(np.r_[first, rows.size])
    need = min_run[groups[first]] if isinstance(min_run, np.ndarray) else min_run
    short = length < need
    if not short.any():
        return rows, labels, groups
    keep = np.repeat(~short, length)
    return rows[keep], labels[keep], groups[keep]


class RobustResult(CoverResult):
    """The robust method over one index.

    Attributes:
        radii: ``(p,)`` per-pose radius at the result's own ``delta``.
        delta: the mean radius (automatic radii times the query's ``radius_scale``, or the query's
            delta); ``auto_delta`` the mean automatic radius (scale 1).
        nearest: ``(total_frames,)`` int16 pose of the smallest relative distance.
        relative: ``(total_frames,)`` float32 that relative distance ``d / r`` at ``delta``
            (``inf`` on rows before ``first_frame``).
    """

    method = NAME

    def __init__(self, index, query, centres, radii, auto_delta, nearest, relative, cyclic, weights,
                 clip_nearest=None, clip_relative=None, clip_frame_time: float = 1 / 30):
        self.radii = np.asarray(radii, np.float64)
        super().__init__(index, query, len(centres), float(self.radii.mean()), auto_delta)
        self.centres, self.weights = centres, weights
        self.nearest, self.relative = nearest, relative
        self._block_min: np.ndarray | None = None  # per SKIP_ROWS rows, the smallest relative (first pass)
        self.cyclic = cyclic
        self.clip_nearest, self.clip_relative = clip_nearest, clip_relative
        self._clip_min_run = int(min_run_frames(clip_frame_time))
        self._min_run = index.derived("robust_min_run", lambda: min_run_frames(index.frame_times()))
        self._motion_parity = index_motion_parity(index)
        self._valid_count = index.derived("valid_count", lambda: np.diff(self.starts) - np.minimum(
            first_frames(index), np.diff(self.starts)))

    def radii_at(self, delta=None) -> np.ndarray:
        """``(p,)`` the per-pose radii at scale ``delta`` (proportional to the automatic ones)."""
        return self.radii * (self._delta(delta) / self.delta)

    def _limit(self, delta: float) -> np.float32:
        return np.float32(delta / self.delta)

    @cached_property
    def _run_key(self) -> np.ndarray:
        """``(total_frames,)`` unsigned, threshold-free: ``2 * nearest + motion parity``, never 0 on a
        row that can be covered; it changes wherever a covered run cannot continue (a new pose, a new
        motion), so a threshold pass finds runs with one comparison of neighbours."""
        key = self.nearest.astype(np.uint8 if self.nearest.size == 0 or int(self.nearest.max()) < 127
                                  else np.uint32)
        np.add(key, key, out=key)  # doubled by an add: ``key <<= 1`` took 3x as long (4M rows: 1.4 ms)
        key |= self._motion_parity
        return key

    def covered_runs(self, delta):
        # Rule 2 on runs found in whole-index byte arrays (:func:`value_changes`), at 4M frames ~10x
        # fewer items than the 1-30% covered rows, whose per-row masks and gathers were most of a
        # re-threshold; runs shorter than their motion's minimum are dropped.
        n = self.relative.size
        bounds, at = self._value_changes(self._limit(delta))
        inside = np.flatnonzero(at)
        after = np.empty(bounds.size, dtype=np.int64)  # the next change after each, or n
        after[:-1] = bounds[1:]
        after[-1:] = n
        starts, ends = bounds[inside], after[inside] - 1
        labels = (at[inside] >> 1).astype(self.nearest.dtype)  # the key holds the pose: no gather
        motion = self._row_motion[starts]
        keep = ends - starts + 1 >= self._min_run[motion]
        if not keep.all():
            starts, ends, labels, motion = starts[keep], ends[keep], labels[keep], motion[keep]
        return starts, ends, labels, motion

    def _value_changes(self, limit) -> tuple[np.ndarray, np.ndarray]:
        """:func:`.value_changes.value_changes` of the relative distances at ``limit``: the first call
        reads every row and keeps the block minimums, later ones read only the blocks they reach
        (:func:`.value_changes.skipping_value_changes`; the same answer)."""
        block_min = self._block_min
        if block_min is not None:
            found = skipping_value_changes(self.relative, limit, self._run_key, block_min, SKIP_ROWS)
            if found is not None:
                return found
            return value_changes(self.relative, limit, self._run_key)
        block_min = np.empty(-(-self.relative.size // SKIP_ROWS), dtype=np.float32)
        found = value_changes(self.relative, limit, self._run_key, block_min, SKIP_ROWS)
        self._block_min = block_min  # whole, or never set: a twin on another thread reads it as it is
        return found

    def covered(self, delta):
        """``(rows, labels, motion)`` of every covered row (:meth:`covered_runs`, row by row)."""
        starts, ends, labels, motion = self.covered_runs(delta)
        length = ends - starts + 1
        return run_rows(starts, ends), np.repeat(labels, length), np.repeat(motion, length)

    def closeness(self, delta, rows, labels):
        return 1.0 - self.relative[rows].astype(np.float64) / float(self._limit(delta))

    def frame_values(self):
        return self.relative

    def patterns(self):
        return patterns(self.poses, self.cyclic)

    def coverage(self, delta=None) -> np.ndarray:
        """``(motions,)`` fraction of each motion's valid frames with a non-zero robust label."""
        return self.covered_counts(delta) / np.maximum(self._valid_count, 1)

    def clip_coverage(self, delta=None) -> float:
        """The query clip's own covered fraction (rule 6), or 0 when the clip's frames are unknown."""
        if self.clip_relative is None or not len(self.clip_relative):
            return 0.0
        rel = self.clip_relative
        rows = np.flatnonzero(rel <= self._limit(self._delta(delta)))
        zeros = np.zeros(rows.size, np.int32)
        rows = drop_short_runs(rows, self.clip_nearest[rows], zeros, self._clip_min_run)[0]
        return rows.size / max(1, int(np.isfinite(rel).sum()))

    def filter_matches(self, delta, kinds, segs):
        bar = MIN_RELATIVE_COVERAGE * self.clip_coverage(delta)
        if bar > 0 and kinds.any():
            drop = (kinds > 0) & (self.coverage(delta) < bar)
            if drop.any():
                kinds = np.where(drop, 0, kinds).astype(np.int8)
                keep = ~drop[segs[0]]
                segs = tuple(x[keep] for x in segs)
        return kinds, segs

    def score_factor(self, kinds):
        return np.where(kinds == 1, 1.0, (self.poses - 1) / max(self.poses, 1))

    def rank_keys(self, entries, kinds, scores):
        return (-scores,)

    def json_extra(self, delta):
        return {"radii": [round(float(r), 6) for r in self.radii_at(delta)]}

    def stage1_rows(self, rows) -> np.ndarray:
        """``(k, D)`` float32 library ``rows`` (a slice or row numbers) in the centres' space: the
        features, then the weighted channels when the centres carry them (robust: when a weight is
        not 0; verified: always)."""
        feats = np.asarray(self.index.features[rows], np.float32)
        if np.asarray(self.centres[0]).shape[-1] == feats.shape[1]:
            return feats
        chan = np.asarray(self.index.array("channels")[rows], np.float32)
        return np.concatenate([feats, chan * self.weights[None, :]], axis=1)

    def _all_distances(self):
        return nearest_pose_distances(self.stage1_rows(slice(None)), self.centres)


def library_row_sq(index, w: np.ndarray) -> np.ndarray:
    """``(total_frames,)`` ``||f||^2 + ||w * channels||^2`` of every row, computed once per index
    object and weight vector (query-independent)."""
    def compute():
        sq = features_row_sq(index)
        if w.any():
            ch = index.array("channels")
            sq = sq + row_norms_sq(ch * w[None, :])
        return sq
    return index.derived(("robust_row_sq", tuple(w.tolist())), compute)


def run_robust(index: IndexLike, query, clip: QueryClip, *, weights=None) -> RobustResult:
    """The robust matcher over ``index`` for ``query`` and its ``clip`` (a ``base.QueryClip``).
    ``weights``: the motion channels' weights (default ``channels.DEFAULT_WEIGHTS``)."""
    w = weight_vector(weights)
    centres = clip.feature_centres(index)
    feats = index.features
    clip_rows = np.asarray(clip.features, np.float32)
    extra: tuple[tuple[np.ndarray, np.ndarray], ...] = ()  # (array, its column weights) per extra source
    clip_extra: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    if w.any():
        ch = clip.array("channels")
        centres = [np.concatenate([c, ch[np.asarray(f, np.intp)] * w[None, :]], axis=1)
                   for c, f in zip(centres, query.key_poses)]
        extra, clip_extra = ((index.array("channels"), w),), ((ch, w),)
    auto = auto_radii(centres)
    if query.delta is not None:
        radii = np.full(len(centres), float(query.delta))
    else:  # automatic, times the query's radius_scale (the app's slider as a file field)
        radii = auto * float(query.radius_scale or 1.0)
    check_delta(float(radii.mean()))
    nearest, relative = pose_minimum(feats, centres, scales=radii, extra=extra, invalid=invalid_rows(index),
                                     row_sq=library_row_sq(index, w))
    clip_nearest = clip_relative = None
    if MIN_RELATIVE_COVERAGE > 0:
        clip_valid = np.arange(len(clip_rows)) >= clip.first_frame
        clip_nearest, clip_relative = pose_minimum(clip_rows, centres, scales=radii, extra=clip_extra,
                                                   valid=clip_valid)
    return RobustResult(index, query, centres, radii, float(auto.mean()), nearest, relative,
                        is_cyclic(query.key_poses), w, clip_nearest, clip_relative, clip.frame_time)


def run(index: IndexLike, query, clip: QueryClip) -> RobustResult:
    return run_robust(index, query, clip)


METHOD = register_method(Method(
    name=NAME, run=run, arrays=("features", "channels"), slider="scale", label="robust",
    description="per-pose radii, minimum durations, cyclic sequences, motion channels, relative coverage"))
