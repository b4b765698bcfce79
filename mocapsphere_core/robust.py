"""The default matcher, "robust": the paper's cover domains and Remark / part sequences, made robust.

The paper's idea is kept whole: each key pose has a cover domain (balls around its centres), each frame
gets the pose whose domain it lies in, the labels are simplified, and a motion matches when its
simplified sequence contains the Remark Sequence (similar) or a part sequence (main similar). What
changes, each rule aimed at a measured failure of the paper's method:

1. **A radius per pose** (:func:`suggest.auto_radii`), not one global delta: a pose far from all the
   others gets a large ball, two near-mirror poses (a walk's passing poses) get balls that do not
   overlap. A frame's label is the pose with the smallest *relative* distance ``d_k / r_k``, covered
   when that is ``<= 1``. The query's ``delta``, when given, sets every radius to it (the paper's
   rule); its ``radius_scale`` multiplies the automatic radii; the result's ``at_delta(d)`` scales all
   radii by ``d / delta``.
2. **Minimum duration** in seconds, not frames: covered runs shorter than ``MIN_RUN_S`` are noise and
   dropped before simplification (at 30 Hz and at 120 Hz alike).
3. **Cyclic Remark Sequences**: when the query marks a pose again after its last pose (the suggestion
   does so for every cycle of a repeated motion), any rotation of ``[1..p]`` matches, so a walk that
   starts in mid-stride matches too.
4. **Motion channels** (:mod:`channels`) beside the 24-D limb vector: root speed along and across the
   facing and turning rate, weighted, so a walk, a walk backwards, a side step and a run differ.
5. **Ranking by match quality**: completeness (1 for a full Remark Sequence, ``(p-1)/p`` for a part
   sequence) times mean closeness ``1 - d/r`` of the covered frames in the matched segments.
6. **Relative coverage**: a motion is retrieved only when the fraction of its frames that the cover
   domains cover is at least ``MIN_RELATIVE_COVERAGE`` x that fraction in the query clip itself (the
   whole clip from its first frame, labelled by the same rules). A long take that only passes
   through the motion (a few steps between climbing frames) is not "a walk"; a clip that is itself
   half standing still sets a low bar for gestures with the same stillness. Uses the query alone.
"""

from __future__ import annotations

import numpy as np

from .channels import library_channels, motion_channels, weight_vector
from .cover import check_delta, nearest_pose_distances
from .errors import MocapError
from .sequence import find_occurrences, part_sequences, remark_sequence, simplify, simplify_covered
from .suggest import auto_radii

METHOD = "robust"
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


_AUGMENTED: dict = {}


def _library(index, weights) -> np.ndarray:
    """``(total_frames, 24 + channels)`` weighted library matrix, kept per index object."""
    key = (id(index), tuple(weights.tolist()))
    hit = _AUGMENTED.get(key)
    if hit is not None and hit[0] is index:
        return hit[1]
    feats = np.asarray(index.features, np.float32)
    if not weights.any():
        out = feats
    else:
        out = np.concatenate([feats, library_channels(index) * weights[None, :]], axis=1)
    _AUGMENTED.clear()  # one library at a time: bounded memory
    _AUGMENTED[key] = (index, out)
    return out


def _clip_entry(index, query) -> int | None:
    """The index entry of the query clip when the clip is an indexed file, else None."""
    for i, e in enumerate(index.entries):
        if str(e.path) == query.clip:
            return i
    return None


def _clip_channels(index, query) -> np.ndarray:
    """``(frames, channels)`` of the query clip: its index rows when it is an indexed file, else read."""
    i = _clip_entry(index, query)
    if i is not None:
        return library_channels(index)[index.starts[i]:index.starts[i + 1]]
    return motion_channels(query.resolve_clip(getattr(index, "data_dir", None)))


def _clip_frames(index, query, clip_features) -> tuple[np.ndarray, float, int]:
    """``(features (frames, 24), frame_time, first_frame)`` of the whole query clip."""
    i = _clip_entry(index, query)
    if i is not None:
        e = index.entries[i]
        feats = clip_features if clip_features is not None else index.features[index.starts[i]:index.starts[i + 1]]
        return (np.asarray(feats, np.float32), float(getattr(e, "frame_time", 1 / 30) or 1 / 30),
                int(getattr(e, "first_frame", 0) or 0))
    from .clipfeatures import read_clip_features  # blockwise: features only, bounded memory

    m = read_clip_features(query.resolve_clip(getattr(index, "data_dir", None)))
    feats = m.features if clip_features is None else clip_features
    return np.asarray(feats, np.float32), float(m.frame_time), int(m.first_frame)


_ROWS: dict = {}


def _row_frames_cached(index) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_row_frames` plus ``(motions,)`` valid frames per motion, kept for the last index object."""
    key = (id(index), id(index.starts), id(index.entries), len(index.entries))
    hit = _ROWS.get(key)
    if hit is not None and hit[0] is index:  # a re-indexed library has new starts / entries objects
        return hit[1]
    motion, min_run, valid = _row_frames(index)
    out = (motion, min_run, valid, np.bincount(motion, weights=valid, minlength=len(index.entries)))
    _ROWS.clear()  # one library at a time: bounded memory
    _ROWS[key] = (index, out)
    return out


def _row_frames(index) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row: motion number, minimum run length in frames, validity (not before first_frame).
    Motion and validity are the paper matcher's per-index tables (:func:`query.row_tables`)."""
    from .query import row_tables  # lazy: query imports this module lazily too

    valid, motion = row_tables(index)
    counts = np.diff(np.asarray(index.starts, np.int64))
    ft = np.array([float(getattr(e, "frame_time", 1 / 30) or 1 / 30) for e in index.entries])
    min_run = np.maximum(1, np.ceil(MIN_RUN_S / ft - 1e-9)).astype(np.int64)
    return motion, np.repeat(min_run, counts), valid


def robust_labels(relative: np.ndarray, motion: np.ndarray, min_run: np.ndarray, valid: np.ndarray
                  ) -> np.ndarray:
    """The robust Cover Sequence of all rows: ``(n,)`` int16 (0 = uncovered).

    Args:
        relative: ``(n, p)`` distance to each pose over that pose's radius (covered when <= 1).
        motion: ``(n,)`` motion of each row (runs never cross motions).
        min_run: ``(n,)`` minimum run length in frames for each row's motion.
        valid: ``(n,)`` False rows are never covered.
    """
    n, p = relative.shape
    best = np.argmin(relative, axis=1)
    rel_best = relative[np.arange(n), best]
    covered = (rel_best <= 1.0) & valid
    labels = np.where(covered, best + 1, 0).astype(np.int16)
    # Minimum duration: runs (of one label, within one motion) shorter than min_run become 0.
    if n:
        change = np.r_[True, (labels[1:] != labels[:-1]) | (motion[1:] != motion[:-1])]
        first = np.flatnonzero(change)
        length = np.diff(np.r_[first, n])
        short = (length < min_run[first]) & (labels[first] != 0)
        if short.any():
            labels[np.repeat(short, length)] = 0
    return labels


class RobustResult:
    """The robust matcher over one index (same interface as ``query.QueryResult``).

    Attributes:
        distances: ``(total_frames, p)`` float32 distance of each row to each pose's nearest centre
            (limb features plus weighted channels).
        radii: ``(p,)`` per-pose radius at the result's own ``delta``.
        delta: the scale the radii are quoted at: the query's delta, else the mean radius (automatic radii
            times the query's ``radius_scale``).
    """

    def __init__(self, index, query, distances: np.ndarray, radii: np.ndarray, cyclic: bool,
                 clip_distances: np.ndarray | None = None, clip_frame_time: float = 1 / 30,
                 clip_first_frame: int = 0):
        from .query import MAIN_SIMILAR, SIMILAR

        self._names = {1: SIMILAR, 2: MAIN_SIMILAR}
        self.index = index
        self.query = query
        self.entries = list(index.entries)
        self.starts = np.asarray(index.starts, dtype=np.int64)
        self.files = [str(e.path) for e in self.entries]
        self.distances = distances
        self.poses = distances.shape[1]
        self.radii = np.asarray(radii, np.float64)
        self.delta = check_delta(float(self.radii.mean()))
        self.cyclic = cyclic
        self._row_motion, self._min_run, self._valid, self._valid_count = _row_frames_cached(index)
        # Rule 6: the clip's own (frames, p) distances, labelled like the library at every delta.
        self.clip_distances = clip_distances
        if clip_distances is not None:
            n = len(clip_distances)
            self._clip_rows = (np.zeros(n, np.int32),
                               np.full(n, max(1, int(np.ceil(MIN_RUN_S / clip_frame_time - 1e-9))), np.int64),
                               np.arange(n) >= clip_first_frame)
        self._cache = (None, None)
        self._found = (None, None)

    def _delta(self, delta) -> float:
        return self.delta if delta is None else check_delta(delta)

    def radii_at(self, delta=None) -> np.ndarray:
        """``(p,)`` the per-pose radii at scale ``delta`` (proportional to the automatic ones)."""
        return self.radii * (self._delta(delta) / self.delta)

    def _pass(self, delta: float):
        if self._cache[0] != delta:
            r = self.radii_at(delta).astype(np.float32)
            relative = self.distances / r[None, :]
            labels = robust_labels(relative, self._row_motion, self._min_run, self._valid)
            rows = np.flatnonzero(labels)
            simp = simplify_covered(rows, labels[rows], self._row_motion[rows])
            self._cache = (delta, (labels, relative, simp))
        return self._cache[1]

    def labels(self, delta=None) -> np.ndarray:
        """``(total_frames,)`` int16 robust cover labels."""
        return self._pass(self._delta(delta))[0]

    def labels_for(self, entry_index: int, delta=None) -> np.ndarray:
        lo, hi = self.starts[entry_index], self.starts[entry_index + 1]
        return self.labels(delta)[lo:hi]

    def sequence_for(self, entry_index: int, delta=None):
        return simplify(self.labels_for(entry_index, delta))

    def coverage(self, delta=None) -> np.ndarray:
        """``(motions,)`` fraction of each motion's valid frames with a non-zero robust label."""
        labels = self._pass(self._delta(delta))[0]
        covered = np.concatenate([[0], np.cumsum(labels > 0, dtype=np.int64)])
        inside = np.diff(covered[self.starts])  # labels are 0 before first_frame
        return inside / np.maximum(self._valid_count, 1)

    def clip_coverage(self, delta=None) -> float:
        """The query clip's own covered fraction (rule 6), or 0 when the clip's frames are unknown."""
        if self.clip_distances is None or not len(self.clip_distances):
            return 0.0
        r = self.radii_at(self._delta(delta)).astype(np.float32)
        labels = robust_labels(self.clip_distances / r[None, :], *self._clip_rows)
        valid = self._clip_rows[2]
        return float(np.count_nonzero(labels[valid])) / max(1, int(valid.sum()))

    def _search(self, delta: float):
        """``kinds (motions,) int8`` and the matched segments ``(motion, start_row, end_row)`` after
        the relative-coverage rule (cached for the last delta)."""
        if self._found[0] != delta:
            kinds, segs = self._search_sequences(delta)
            bar = MIN_RELATIVE_COVERAGE * self.clip_coverage(delta)
            if bar > 0 and kinds.any():
                drop = (kinds > 0) & (self.coverage(delta) < bar)
                if drop.any():
                    kinds = np.where(drop, 0, kinds).astype(np.int8)
                    keep = ~drop[segs[0]]
                    segs = tuple(x[keep] for x in segs)
            self._found = (delta, (kinds, segs))
        return self._found[1]

    def _search_sequences(self, delta: float):
        """Rules 1-5: ``kinds (motions,) int8`` and the matched segments ``(motion, start, end)``."""
        values, rs, re_, motion = self._pass(delta)[2]
        kinds = np.zeros(len(self.entries), dtype=np.int8)
        full, parts = patterns(self.poses, self.cyclic)
        seg = [(np.zeros(0, np.int64), np.zeros(0, np.int64))]
        for pat in full:
            hit = find_occurrences(values, pat, motion)
            kinds[motion[hit]] = 1
            seg.append((rs[hit], re_[hit + len(pat) - 1]))
        for pat in parts:
            hit = find_occurrences(values, pat, motion)
            hit = hit[kinds[motion[hit]] != 1]
            kinds[motion[hit]] = 2
            seg.append((rs[hit], re_[hit + len(pat) - 1]))
        seg_s, seg_e = (np.concatenate(x).astype(np.int64) for x in zip(*seg))
        keep = kinds[self._row_motion[seg_s]] == 1 if seg_s.size else np.zeros(0, bool)
        # A similar motion keeps only its full occurrences (parts of it are in the list too).
        n_full = sum(len(s) for s, _ in seg[1:1 + len(full)])
        is_full = np.arange(seg_s.size) < n_full
        keep = ~keep | is_full
        seg_s, seg_e = seg_s[keep], seg_e[keep]
        order = np.lexsort((seg_e, seg_s))
        seg_s, seg_e = seg_s[order], seg_e[order]
        if seg_s.size:
            uniq = np.r_[True, (seg_s[1:] != seg_s[:-1]) | (seg_e[1:] != seg_e[:-1])]
            seg_s, seg_e = seg_s[uniq], seg_e[uniq]
        return kinds, (self._row_motion[seg_s].astype(np.int64), seg_s, seg_e)

    def match_kinds(self, delta=None) -> np.ndarray:
        return self._search(self._delta(delta))[0]

    def scores(self, delta, kinds, seg_m, seg_s, seg_e) -> np.ndarray:
        """``(motions,)`` completeness x mean closeness ``1 - d/r`` of covered rows in matched segments."""
        n = len(self.entries)
        labels, relative = self._pass(delta)[:2]
        if seg_s.size == 0:
            return np.zeros(n)
        inside = np.zeros(labels.size + 1, np.int64)
        np.add.at(inside, seg_s, 1)
        np.add.at(inside, seg_e + 1, -1)
        rows = np.flatnonzero((np.cumsum(inside[:-1]) > 0) & (labels > 0))
        close = 1.0 - relative[rows, labels[rows] - 1].astype(np.float64)
        m = self._row_motion[rows]
        total = np.bincount(m, weights=close, minlength=n)
        count = np.bincount(m, minlength=n)
        complete = np.where(kinds == 1, 1.0, (self.poses - 1) / max(self.poses, 1))
        return np.where(count > 0, complete * total / np.maximum(count, 1), 0.0)

    def at_delta(self, delta=None):
        """Ranked matches: by score (completeness x closeness), then file path."""
        from .query import Match

        delta = self._delta(delta)
        kinds, (seg_m, seg_s, seg_e) = self._search(delta)
        score = self.scores(delta, kinds, seg_m, seg_s, seg_e)
        lo = np.searchsorted(seg_m, np.arange(len(self.entries)), side="left")
        hi = np.searchsorted(seg_m, np.arange(len(self.entries)), side="right")
        out = []
        for i in np.flatnonzero(kinds):  # loop over matched motions only
            base = self.starts[i]
            segs = np.stack([seg_s[lo[i]:hi[i]] - base, seg_e[lo[i]:hi[i]] - base], axis=1).tolist()
            out.append(Match(file=self.files[i], entry=int(i), match=self._names[int(kinds[i])],
                             score=float(score[i]), segments=segs))
        out.sort(key=lambda mt: (-mt.score, mt.file))
        return out

    def to_json(self, delta=None) -> dict:
        delta = self._delta(delta)
        return {"delta": delta, "radii": [round(float(r), 6) for r in self.radii_at(delta)],
                "results": [{"file": m.file, "match": m.match, "score": round(m.score, 6),
                             "segments": m.segments} for m in self.at_delta(delta)]}


def run_robust(index, query, centres, *, weights=None, clip_features=None) -> RobustResult:
    """The robust matcher (``MATCHERS["robust"]``): see the module docstring for the rules.

    ``clip_features``: the ``(frames, 24)`` features of the whole query clip when the caller has them
    (else they are read from the index rows, or the clip file, for rule 6)."""
    w = weight_vector(weights)
    feats = np.asarray(index.features)
    if feats.ndim != 2 or feats.shape[1] != centres[0].shape[1]:
        raise MocapError(f"index features have shape {feats.shape}, clip features have "
                         f"{centres[0].shape[1]} columns", path=query.source)
    clip, clip_ft, clip_first = _clip_frames(index, query, clip_features)
    if w.any():
        ch = _clip_channels(index, query)
        centres = [np.concatenate([c, ch[np.asarray(f, np.intp)] * w[None, :]], axis=1)
                   for c, f in zip(centres, query.key_poses)]
        clip = np.concatenate([clip, ch * w[None, :]], axis=1)
    distances = nearest_pose_distances(_library(index, w), centres)
    clip_distances = nearest_pose_distances(clip, centres) if MIN_RELATIVE_COVERAGE > 0 else None
    if query.delta is not None:
        radii = np.full(len(centres), float(query.delta))
    else:  # automatic, times the query's radius_scale (the app's slider as a file field)
        radii = auto_radii(centres) * float(getattr(query, "radius_scale", None) or 1.0)
    return RobustResult(index, query, distances, radii, is_cyclic(query.key_poses), clip_distances,
                        clip_ft, clip_first)
