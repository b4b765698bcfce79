"""What every method shares: the query clip as a method sees it, and the result base class.

A method labels library rows with key poses (0 = uncovered) at a threshold ``delta``; everything
after that is common and lives in :class:`CoverResult`: simplification of the Cover Sequences of
the whole index, the Remark / part sequence search, segment de-duplication, scores, the ranked
matches, the full ranking of every file (threshold-free, for average precision), labels and the
JSON the CLI prints. A subclass provides the per-delta covered rows and their closeness.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ..cover import check_delta, column_squares, row_norms_sq
from ..errors import MocapError
from ..protocols import IndexLike
from ..sequence import (find_any_occurrence, part_sequences, patterns_by_length, remark_sequence, simplify,
                        simplify_runs)

SIMILAR = "similar"
MAIN_SIMILAR = "main_similar"
KIND_NAMES = {1: SIMILAR, 2: MAIN_SIMILAR}
KIND_CODES = {name: code for code, name in KIND_NAMES.items()}


@dataclass
class Match:
    """One retrieved motion.

    ``file`` is the entry's path relative to the data dir; ``entry`` its index in ``index.entries``;
    ``match`` "similar" (contains the Remark Sequence) or "main_similar" (contains a part sequence);
    ``segments`` every occurrence's ``[start_frame, end_frame]`` (inclusive, file frame numbers).
    """

    file: str
    entry: int
    match: str
    score: float
    segments: list[list[int]]


class QueryClip:
    """The query's clip: its frame arrays for the whole clip, frame time and first frame.

    When the clip is an indexed file its arrays are the index's rows (no file is read); otherwise
    the clip file is read once, on first need, and its arrays computed like the indexer does.
    ``features`` may be given by the caller (the app and evaluate already hold them).
    """

    def __init__(self, index: IndexLike, query, features=None):
        self.query = query
        self.index = index
        self.entry = index.find(query.clip)
        self._given = None if features is None else np.asarray(features, dtype=np.float32)
        self._file = None  # (motion, {name: array}) of a clip outside the index

    def _read(self):
        if self._file is None:
            from ..frame_arrays import file_frame_arrays

            self._file = file_frame_arrays(self.query.resolve_clip(self.index.data_dir))
        return self._file

    @property
    def features(self) -> np.ndarray:
        """``(frames, 24)`` float32 paper features of the whole clip."""
        if self._given is not None:
            return self._given
        return self.array("features")

    def array(self, name: str) -> np.ndarray:
        """``(frames, k)`` frame array ``name`` of the whole clip."""
        if name == "features" and self._given is not None:
            return self._given
        if self.entry is not None:
            return np.asarray(self.index.motion_array(name, self.entry), dtype=np.float32)
        arrays = self._read()[1]
        if name not in arrays:
            raise MocapError(f"unknown frame array {name!r}", self.query.source)
        return arrays[name]

    @property
    def frame_time(self) -> float:
        if self.entry is not None:
            return float(self.index.entries[self.entry].frame_time)
        return float(self._read()[0].frame_time)

    @property
    def first_frame(self) -> int:
        if self.entry is not None:
            return int(self.index.entries[self.entry].first_frame)
        return int(self._read()[0].first_frame)

    def centres(self, name: str = "features") -> list[np.ndarray]:
        """Per pose ``k`` the rows of frame array ``name`` at its marked frames: ``(m_k, k_cols)``.
        Frame numbers are checked against the clip (a MocapError names the query file)."""
        arr = self.features if name == "features" else self.array(name)
        if arr.ndim != 2:
            raise MocapError(f"clip features must be (frames, dims), got shape {arr.shape}", self.query.source)
        self.query.check_frames(arr.shape[0])
        return [arr[np.asarray(f, dtype=np.intp)] for f in self.query.key_poses]

    def feature_centres(self, index) -> list[np.ndarray]:
        """:meth:`centres` of the 24-D features, checked against ``index.features`` ``(N, 24)``:
        every method compares the two, and a mismatch is the query file's error."""
        centres = self.centres("features")
        feats = index.features
        if feats.ndim != 2 or feats.shape[1] != centres[0].shape[1]:
            raise MocapError(f"index features have shape {feats.shape}, clip features have "
                             f"{centres[0].shape[1]} columns", path=self.query.source)
        return centres


def features_row_sq(index) -> np.ndarray:
    """``(total_frames,)`` float32 ``||f||^2`` of the index's features, computed once per index object
    (query-independent; the distance kernel adds it after its minimum over centres)."""
    return index.derived("features_row_sq", lambda: row_norms_sq(index.features))


def channel_squares(index) -> np.ndarray:
    """``(4, total_frames)`` float32 squares of the index's ``channels`` columns, computed once per index
    object (query-independent; :func:`..cover.pose_minimum`'s ``extra_squares``)."""
    return index.derived("channel_squares", lambda: column_squares(index.array("channels")))


def first_frames(index) -> np.ndarray:
    """``(motions,)`` int64 each motion's ``first_frame`` (its rows before it are never covered), kept
    per index object: one Python pass over the entries, not one per query or per delta."""
    return index.derived("first_frames", lambda: np.array([e.first_frame for e in index.entries], np.int64))


def path_ranks(index) -> np.ndarray:
    """``(motions,)`` int64 each entry's rank among the index's paths in Python's string order (the last
    key of :meth:`CoverResult.sort_key`, for :meth:`CoverResult.at_delta`'s lexsort), kept per index."""
    def ranks() -> np.ndarray:
        paths = [str(e.path) for e in index.entries]
        out = np.empty(len(paths), np.int64)
        out[sorted(range(len(paths)), key=paths.__getitem__)] = np.arange(len(paths))
        return out
    return index.derived("path_ranks", ranks)


def invalid_rows(index) -> np.ndarray:
    """``(k,)`` int64 rows before each motion's ``first_frame`` (never covered), kept per index object."""
    return index.derived("invalid_rows", lambda: np.flatnonzero(~index.row_tables()[0]))


def motion_parity(row_motion: np.ndarray) -> np.ndarray:
    """``(n,)`` uint8 0/1, flipping at every row whose motion differs from the previous row's: two
    adjacent rows of different motions always differ (empty motions skipped), a threshold pass can
    find motion boundaries in one byte per row instead of comparing ``(n,)`` int32 motions."""
    flips = np.empty(row_motion.size, dtype=bool)
    if row_motion.size:
        flips[0] = False
        np.not_equal(row_motion[1:], row_motion[:-1], out=flips[1:])
    out = np.cumsum(flips, dtype=np.uint8)  # wraps modulo 256: the parity stays exact
    out &= 1
    return out


def index_motion_parity(index) -> np.ndarray:
    """:func:`motion_parity` of the index's rows, computed once per index object."""
    return index.derived("motion_parity", lambda: motion_parity(index.row_tables()[1]))


def run_rows(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """``(sum(ends - starts + 1),)`` int64: every row of the runs ``[starts[i], ends[i]]``, in order."""
    length = ends - starts + 1
    return np.arange(int(length.sum()), dtype=np.int64) + np.repeat(starts - (np.cumsum(length) - length), length)


@dataclass
class _Pass:
    """One delta's threshold pass over the whole index (global rows). The covered rows come as runs
    ``(r,)``: ``run_starts``, ``run_ends`` (inclusive, ascending, never across motions), their poses
    ``run_labels`` and motions ``run_motion`` (``unit``: every run is one row, ``run_ends`` is
    ``run_starts``). Per simplified element ``(e,)``: ``values``, ``starts``, ``ends``, ``motion``."""

    run_starts: np.ndarray
    run_ends: np.ndarray
    run_labels: np.ndarray
    run_motion: np.ndarray
    unit: bool
    values: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    motion: np.ndarray

    def rows_of(self, sel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(rows (c,), labels (c,), length (k,))``: the covered rows of the runs ``sel`` (an index
        array or slice of ``k`` runs) in order, their poses and each run's row count."""
        starts, labels = self.run_starts[sel], self.run_labels[sel]
        if self.unit:
            return starts, labels, np.ones(starts.size, dtype=np.int64)
        ends = self.run_ends[sel]
        length = ends - starts + 1
        return run_rows(starts, ends), np.repeat(labels, length), length

    @cached_property
    def rows(self) -> np.ndarray:
        """``(c,)`` every covered row, ascending."""
        return self.rows_of(slice(None))[0]

    @cached_property
    def labels(self) -> np.ndarray:
        """``(c,)`` the pose of every covered row (:attr:`rows`)."""
        return self.rows_of(slice(None))[1]


class CoverResult:
    """A method's result over one index: per-row labels at any ``delta`` on demand, and everything
    derived from them. Subclasses implement :meth:`covered`, :meth:`closeness` and
    :meth:`frame_values`; the rest are optional hooks.

    Attributes:
        method: the method's registry name.
        delta: the threshold ``at_delta(None)`` uses (the app's slider value).
        auto_delta: the method's automatic threshold (scale 1); ``delta / auto_delta`` is the
            slider's scale (``radius_scale`` in a query file of a ``slider="scale"`` method).
        poses: the number of key poses p.
        entries, files, starts: the index's motions, their paths and row offsets.
        any_order: the key poses match in any order (the verified method's long window that does not
            repeat), not only in their Remark Sequence's order (False: as marked).
        ranked_by: what orders the matches (``"score"``; the verified method: ``"verified"`` or
            ``"pose_distance"``), for the app's result list and the JSON header.
    """

    method = ""
    ranked_by = "score"
    any_order = False

    def __init__(self, index: IndexLike, query, poses: int, delta: float, auto_delta: float | None = None):
        self.index = index
        self.query = query
        self.entries = list(index.entries)
        self.starts = np.asarray(index.starts, dtype=np.int64)
        self.files = [str(e.path) for e in self.entries]
        self.poses = int(poses)
        self.delta = check_delta(delta)
        self.auto_delta = check_delta(auto_delta) if auto_delta is not None else self.delta
        self._valid, self._row_motion = index.row_tables()
        # (delta, its _Pass / its _search answer) for the last delta; (None, None) before the first
        self._pass_cache: tuple[float | None, Any] = (None, None)
        self._found: tuple[float | None, Any] = (None, None)

    def twin(self) -> CoverResult:
        """Another result of the same query over the same per-row arrays (shared, never written after
        the query), with its own per-delta caches: what a second thread thresholds while this one is
        in use (the app's background delta sweep), without running the query again. Take it on the
        thread that uses this result: a subclass copies what it has computed so far."""
        other = copy.copy(self)
        other._pass_cache, other._found = (None, None), (None, None)
        return other

    # -- what a method provides ---------------------------------------------------------------

    def covered(self, delta: float) -> tuple:
        """``(rows (c,) int64 sorted, labels (c,) int16 >= 1)``: the covered rows at ``delta``; a method
        that has gathered their motions already may return ``(rows, labels, motion (c,))``."""
        raise NotImplementedError

    def covered_runs(self, delta: float) -> tuple:
        """``(starts (r,), ends (r,), labels (r,), motion (r,))``: the covered rows at ``delta`` as
        ascending runs of one pose in one motion (``ends`` inclusive). Default: :meth:`covered`, each
        row a run of its own (``ends is starts``); a method that finds runs directly overrides this."""
        out = self.covered(delta)
        rows, labels = out[0], out[1]
        return rows, rows, labels, out[2] if len(out) > 2 else self._row_motion[rows]

    def closeness(self, delta: float, rows: np.ndarray, labels: np.ndarray) -> np.ndarray:
        """``(c,)`` float64 closeness of covered rows (1 = on a centre, 0 = on the threshold)."""
        raise NotImplementedError

    def frame_values(self) -> np.ndarray:
        """``(total_frames,)`` float32, threshold-free: how far each row is from the query in the
        method's own units (lower = closer; ``inf`` on rows never covered). Ranks the files that no
        threshold retrieves (:meth:`ranking`)."""
        raise NotImplementedError

    def patterns(self) -> tuple[list, list]:
        """``(full, parts)``: the label patterns searched; a full one makes a motion "similar",
        a part one "main_similar". Default: the Remark Sequence and its part sequences."""
        return [remark_sequence(self.poses)], part_sequences(self.poses)

    def filter_matches(self, delta: float, kinds: np.ndarray, segs: tuple) -> tuple[np.ndarray, tuple]:
        """A method's further rule on the matches (default: none)."""
        return kinds, segs

    def score_factor(self, kinds: np.ndarray) -> np.ndarray | float:
        """``(motions,)`` factor on the mean closeness (default 1)."""
        return 1.0

    def rank_keys(self, entries: np.ndarray, kinds: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, ...]:
        """The rank order's keys before the path, most significant first, each ``(k,)``, of the matches
        ``entries`` ``(k,)`` with their ``kinds`` (1 similar, 2 main similar) and ``scores`` (float64):
        :meth:`at_delta` sorts by them and then the path in one ``np.lexsort``, :meth:`sort_key` gives
        the same key for one match. Default: every "similar" first, then higher score."""
        return (kinds != KIND_CODES[SIMILAR], -scores)

    def sort_keys(self, matches: list[Match]) -> list[tuple]:
        """The rank order's key of each of ``matches``: its :meth:`rank_keys` as Python numbers, then its
        path (a key that compares across indexes: shard-by-shard answers merge by it into the
        one-process order), computed for all at once."""
        entries = np.array([m.entry for m in matches], np.int64)
        kinds = np.array([KIND_CODES[m.match] for m in matches], np.int8)
        keys = [np.asarray(k).tolist() for k in self.rank_keys(entries, kinds, np.array([m.score for m in matches],
                                                                                       np.float64))]
        return list(zip(*keys, [m.file for m in matches]))

    def sort_key(self, match: Match):
        """:meth:`sort_keys` of one match."""
        return self.sort_keys([match])[0]

    def json_extra(self, delta: float) -> dict:
        """Keys of :meth:`to_json` between ``delta`` and ``results`` (default none)."""
        return {}

    # -- shared --------------------------------------------------------------------------------

    def _delta(self, delta) -> float:
        return self.delta if delta is None else check_delta(delta)

    def scale_of(self, delta=None) -> float:
        """``delta / auto_delta``: the slider's scale at ``delta``."""
        return self._delta(delta) / self.auto_delta

    def _pass(self, delta: float) -> _Pass:
        """The one threshold pass at ``delta`` (cached for the last delta)."""
        if self._pass_cache[0] != delta:
            starts, ends, labels, motion = self.covered_runs(delta)
            ps = _Pass(starts, ends, labels, motion, ends is starts, *simplify_runs(starts, ends, labels, motion))
            self._pass_cache = (delta, ps)
        return self._pass_cache[1]

    def covered_counts(self, delta=None) -> np.ndarray:
        """``(motions,)`` int64: the number of covered rows of each motion at ``delta``."""
        ps = self._pass(self._delta(delta))
        k = np.searchsorted(ps.run_starts, self.starts)  # runs are sorted: run counts per motion
        if ps.unit:
            return np.diff(k)
        total = np.zeros(ps.run_starts.size + 1, dtype=np.int64)
        np.cumsum(ps.run_ends - ps.run_starts + 1, out=total[1:])
        return np.diff(total[k])

    def labels(self, delta=None) -> np.ndarray:
        """``(total_frames,)`` int16 cover labels of the whole index at ``delta``."""
        ps = self._pass(self._delta(delta))
        out = np.zeros(int(self.starts[-1]), dtype=np.int16)
        out[ps.rows] = ps.labels
        return out

    def labels_for(self, entry_index: int, delta=None) -> np.ndarray:
        """``(frames,)`` int16 cover labels of one motion (for the app's cover strip)."""
        ps = self._pass(self._delta(delta))
        lo, hi = int(self.starts[entry_index]), int(self.starts[entry_index + 1])
        a, b = np.searchsorted(ps.run_starts, [lo, hi])
        rows, labels, _ = ps.rows_of(slice(int(a), int(b)))
        out = np.zeros(hi - lo, dtype=np.int16)
        out[rows - lo] = labels
        return out

    def sequence_for(self, entry_index: int, delta=None):
        """One motion's simplified Cover Sequence ``(values, starts, ends)`` in its frame numbers."""
        return simplify(self.labels_for(entry_index, delta))

    def _search(self, delta: float):
        """``kinds (motions,) int8`` (0 none, 1 similar, 2 main similar) and the matched segments as
        global rows ``(seg_motion, seg_start, seg_end)``, each distinct occurrence once, sorted by row
        (so grouped by motion), after :meth:`filter_matches`. Cached for the last delta."""
        if self._found[0] != delta:
            ps = self._pass(delta)
            values, rs, re_, motion = ps.values, ps.starts, ps.ends, ps.motion
            kinds = np.zeros(len(self.entries), dtype=np.int8)
            full, parts = self.patterns()
            seg = [(np.zeros(0, np.int64), np.zeros(0, np.int64))]
            # Patterns of one length are searched together (sequence.find_any_occurrence).
            for length, pats in patterns_by_length(full):
                hit = find_any_occurrence(values, pats, motion)
                kinds[motion[hit]] = 1
                seg.append((rs[hit], re_[hit + length - 1]))
            for length, pats in patterns_by_length(parts):
                hit = find_any_occurrence(values, pats, motion)
                hit = hit[kinds[motion[hit]] != 1]  # a similar motion keeps only its full occurrences
                kinds[motion[hit]] = 2
                seg.append((rs[hit], re_[hit + length - 1]))
            seg_s, seg_e = (np.concatenate(x).astype(np.int64) for x in zip(*seg))
            order = np.lexsort((seg_e, seg_s))
            seg_s, seg_e = seg_s[order], seg_e[order]
            keep = np.ones(seg_s.size, dtype=bool)
            keep[1:] = (seg_s[1:] != seg_s[:-1]) | (seg_e[1:] != seg_e[:-1])
            seg_s, seg_e = seg_s[keep], seg_e[keep]
            segs = (self._row_motion[seg_s].astype(np.int64), seg_s, seg_e)
            self._found = (delta, self.filter_matches(delta, kinds, segs))
        return self._found[1]

    def match_kinds(self, delta=None) -> np.ndarray:
        """``(motions,)`` int8: 0 not retrieved, 1 similar, 2 main similar. Cheapest per-delta pass."""
        return self._search(self._delta(delta))[0]

    def scores(self, delta, kinds, seg_m, seg_s, seg_e) -> np.ndarray:
        """``(motions,)`` float64: :meth:`score_factor` x the mean :meth:`closeness` over the covered
        rows in the union of a motion's matched segments. ``seg_*`` are sorted by start row."""
        n = len(self.entries)
        if seg_s.size == 0:
            return np.zeros(n)
        ps = self._pass(delta)
        # Merge overlapping segments so no row counts twice (rows of different motions never overlap).
        reach = np.maximum.accumulate(seg_e)
        new = np.ones(seg_s.size, dtype=bool)
        new[1:] = seg_s[1:] > reach[:-1]
        first = np.flatnonzero(new)
        # Segments start and end on run bounds (elements are runs merged), so the runs inside a merged
        # segment are those starting at or after its start and ending at or before its end.
        a = np.searchsorted(ps.run_starts, seg_s[first], side="left")
        b = np.searchsorted(ps.run_ends, np.maximum.reduceat(seg_e, first), side="right")
        # The covered rows inside the merged segments, summed per motion by bincount (in row order):
        # a motion's score depends on its own rows only, never on where it sits in the library (a
        # prefix sum over the library did), so a shard scores it exactly as the whole library does.
        size = b - a
        pos = np.arange(int(size.sum())) + np.repeat(a - (np.cumsum(size) - size), size)
        if ps.unit:  # every run one row (the paper method)
            rows, labels = ps.run_starts[pos], ps.run_labels[pos]
        else:  # rows per merged segment
            rows, labels, length = ps.rows_of(pos)
            total_len = np.zeros(pos.size + 1, dtype=np.int64)
            np.cumsum(length, out=total_len[1:])
            ends = np.cumsum(size)
            size = total_len[ends] - total_len[ends - size]
        owner = np.repeat(seg_m[first], size)
        total = np.bincount(owner, weights=self.closeness(delta, rows, labels), minlength=n)
        count = np.bincount(seg_m[first], weights=size, minlength=n)  # integers, exact in float64
        return self.score_factor(kinds) * np.where(count > 0, total / np.maximum(count, 1), 0.0)

    def at_delta(self, delta=None) -> list[Match]:
        """The ranked matches at ``delta`` (default: ``self.delta``), ordered by :meth:`sort_key`: one
        ``np.lexsort`` of :meth:`rank_keys` and each path's rank among the index's paths (a Python sort
        by ``sort_key`` took 0.5-1.8 ms for 544-1,664 matches at 4M frames, per re-threshold)."""
        delta = self._delta(delta)
        kinds, (seg_m, seg_s, seg_e) = self._search(delta)
        score = self.scores(delta, kinds, seg_m, seg_s, seg_e)
        matched = np.flatnonzero(kinds)
        keys = self.rank_keys(matched, kinds[matched], score[matched])
        matched = matched[np.lexsort((path_ranks(self.index)[matched],) + tuple(reversed(keys)))]
        # Segments per motion: seg_m is sorted, so each motion's segments are one slice. Frame numbers
        # are made local and turned into Python lists in one pass (thousands of matches at 4M frames).
        lo = np.searchsorted(seg_m, matched, side="left").tolist()
        hi = np.searchsorted(seg_m, matched, side="right").tolist()
        base = self.starts[seg_m] if seg_m.size else np.zeros(0, np.int64)
        local = np.stack([seg_s - base, seg_e - base], axis=1).tolist()
        entries = matched.tolist()
        names = [KIND_NAMES[k] for k in kinds[matched].tolist()]
        files = [self.files[i] for i in entries]
        segments = [local[a:b] for a, b in zip(lo, hi)]
        return list(map(Match, files, entries, names, score[matched].tolist(), segments))  # positional: 2x faster

    def file_values(self) -> np.ndarray:
        """``(motions,)`` float64: the smallest :meth:`frame_values` of each motion (threshold-free)."""
        values = np.asarray(self.frame_values(), dtype=np.float64)
        out = np.full(len(self.entries), np.inf)
        nonempty = np.flatnonzero(np.diff(self.starts) > 0)
        if nonempty.size:
            out[nonempty] = np.minimum.reduceat(values, self.starts[nonempty])
        return out

    def ranking(self, delta=None) -> np.ndarray:
        """``(motions,)`` int64: EVERY entry, best first: the matches at ``delta`` in rank order, then
        the others by :meth:`file_values` (here their closest frame), then path. Average precision over
        this list needs no threshold for the files the threshold does not retrieve."""
        matched = [m.entry for m in self.at_delta(delta)]
        seen = np.zeros(len(self.entries), dtype=bool)
        seen[matched] = True
        rest = np.flatnonzero(~seen)
        values = self.file_values()[rest]
        order = sorted(range(rest.size), key=lambda j: (values[j], self.files[rest[j]]))
        return np.array(matched + rest[order].tolist(), dtype=np.int64)

    def to_json(self, delta=None) -> dict:
        """``{"delta": D, ..., "results": [{"file", "match", "score", "segments"}, ...]}`` in rank order."""
        delta = self._delta(delta)
        return {"delta": delta, **self.json_extra(delta),
                "results": [self.json_row(m) for m in self.at_delta(delta)]}

    @staticmethod
    def json_row(match: Match) -> dict:
        """One match as a :meth:`to_json` result row (score rounded to 6 places)."""
        return {"file": match.file, "match": match.match, "score": round(match.score, 6),
                "segments": match.segments}

    @cached_property
    def distances(self) -> np.ndarray:
        """``(total_frames, p)`` float32 per-pose distances (computed on first use: the query itself
        keeps only the per-row minimum). Subclasses provide :meth:`_all_distances`."""
        return self._all_distances()

    def _all_distances(self) -> np.ndarray:
        raise NotImplementedError
