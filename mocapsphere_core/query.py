"""Queries by example: the query file schema, and running a query over a library index.

Query file (JSON), shared by the app, the CLI and the tests::

    {"clip": "bvh/09_01.bvh",            # path relative to the index's data dir, or absolute
     "key_poses": [[12, 40], [75], [130]],  # key_poses[k]: 0-based MOTION frames of the clip marked as pose k+1
     "delta": 0.6,                        # optional; absent -> default_delta(centres)
     "method": "robust",                  # optional, default "robust"; "paper" = the paper's method
     "radius_scale": 1.3,                 # optional, robust only, not with "delta": radii = 1.3 x automatic
     "name": "run", "frame_range": [0, 200]}  # optional

A clip path that is not absolute is looked up relative to the index's data dir, then relative to the
query file's folder. Unknown fields are errors, so typos never pass silently.

:func:`run_query` computes the distances from every library frame to each pose's nearest centre ONCE;
:meth:`QueryResult.at_delta` is then one threshold pass plus a vectorised simplify/search over the whole
index, cheap enough for the app's delta slider.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .cover import check_delta, labels_from_nearest, nearest_pose, nearest_pose_distances
from .errors import MocapError
from .safe_io import load_json, printable, probe_file
from .validate import positive_float32
from .sequence import find_occurrences, part_sequences, remark_sequence, simplify, simplify_covered

QUERY_FIELDS = ("clip", "key_poses", "delta", "method", "radius_scale", "name", "frame_range")
REQUIRED_FIELDS = ("clip", "key_poses")
DEFAULT_METHOD = "robust"  # "paper" is the paper's method, exactly

# default_delta: this fraction of the median distance between centres of different poses, so that
# typical balls of two different poses do not overlap. With one pose (no pair) or coincident poses the
# query carries no scale, and FALLBACK_DELTA (a radius in the 24-D unit-bone-vector space) is used.
DEFAULT_DELTA_FRACTION = 0.5
FALLBACK_DELTA = 0.6

RADIUS_SCALE_MAX = 1e37

SIMILAR = "similar"
MAIN_SIMILAR = "main_similar"
_KIND_NAMES = {1: SIMILAR, 2: MAIN_SIMILAR}


def _short(value) -> str:
    """A value's repr cut to one short line, for error messages."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= 60 else text[:57] + "..."


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


@dataclass
class Query:
    """A parsed, schema-checked query. ``source`` is the query file (for messages and clip lookup).

    ``radius_scale`` (robust only, never with ``delta``): every automatic per-pose radius times this
    positive factor, so ``radius_scale=s`` matches ``run_query(q without it).at_delta(s * result.delta)``
    (the app's delta slider under robust). ``delta`` under robust instead sets every radius to delta.
    """

    clip: str
    key_poses: list[list[int]]
    delta: float | None = None
    method: str = DEFAULT_METHOD
    radius_scale: float | None = None
    name: str | None = None
    frame_range: tuple[int, int] | None = None
    source: str | None = field(default=None, compare=False)

    @property
    def poses(self) -> int:
        """The number of key poses p (the Remark Sequence is ``[1..p]``)."""
        return len(self.key_poses)

    def _error(self, reason: str) -> MocapError:
        return MocapError(reason, path=self.source)

    @classmethod
    def from_dict(cls, d, source=None) -> "Query":
        """Check ``d`` against the schema; every problem is a one-line MocapError naming ``source``."""
        def fail(reason):
            return MocapError(reason, path=None if source is None else str(source))

        if not isinstance(d, dict):
            raise fail(f"a query must be a JSON object, got {type(d).__name__}")
        unknown = [k for k in d if k not in QUERY_FIELDS]
        if unknown:
            raise fail(f"unknown field(s) {', '.join(map(_short, unknown))}; allowed: {', '.join(QUERY_FIELDS)}")
        for k in REQUIRED_FIELDS:
            if k not in d:
                raise fail(f"missing field '{k}'")

        clip = d["clip"]
        if not isinstance(clip, str) or not clip.strip():
            raise fail(f"'clip' must be a non-empty path string, got {_short(clip)}")

        poses = d["key_poses"]
        if not isinstance(poses, (list, tuple)):
            raise fail(f"'key_poses' must be a list of lists of frame numbers, got {_short(poses)}")
        if not poses:
            raise fail("'key_poses' is empty: mark at least one key pose")
        key_poses, owner = [], {}
        for k, frames in enumerate(poses):
            if not isinstance(frames, (list, tuple)):
                raise fail(f"key pose {k + 1} must be a list of frame numbers, got {_short(frames)}")
            if not frames:
                raise fail(f"key pose {k + 1} has no frames")
            for f in frames:
                if not _is_int(f):
                    raise fail(f"key pose {k + 1}: frame {_short(f)} is not an integer")
                if f < 0:
                    raise fail(f"key pose {k + 1}: frame {f} is negative")
                if owner.get(int(f), k) != k:
                    raise fail(f"frame {f} is marked as both pose {owner[int(f)] + 1} and pose {k + 1}")
                owner[int(f)] = k
            key_poses.append([int(f) for f in frames])

        delta = d.get("delta")
        if delta is not None:
            delta = positive_float32(delta, "'delta'", fail)

        method = d.get("method", DEFAULT_METHOD)
        if not isinstance(method, str) or method not in MATCHERS:
            raise fail(f"unknown method {_short(method)}; known: {', '.join(sorted(MATCHERS))}")

        radius_scale = check_radius_scale(d.get("radius_scale"), method, delta, fail)

        name = d.get("name")
        if name is not None and not isinstance(name, str):
            raise fail(f"'name' must be a string, got {_short(name)}")

        frame_range = d.get("frame_range")
        if frame_range is not None:
            if (not isinstance(frame_range, (list, tuple)) or len(frame_range) != 2
                    or not all(_is_int(v) for v in frame_range)):
                raise fail(f"'frame_range' must be [start, end] integers, got {_short(frame_range)}")
            if not 0 <= frame_range[0] <= frame_range[1]:
                raise fail(f"'frame_range' {frame_range} must satisfy 0 <= start <= end")
            frame_range = (int(frame_range[0]), int(frame_range[1]))

        return cls(clip=clip, key_poses=key_poses, delta=delta, method=method, radius_scale=radius_scale, name=name,
                   frame_range=frame_range, source=None if source is None else str(source))

    def to_dict(self) -> dict:
        """The JSON object of this query (``from_dict(q.to_dict()) == q``)."""
        d = {"clip": self.clip, "key_poses": [list(f) for f in self.key_poses], "method": self.method}
        if self.delta is not None:
            d["delta"] = self.delta
        if self.radius_scale is not None:
            d["radius_scale"] = self.radius_scale
        if self.name is not None:
            d["name"] = self.name
        if self.frame_range is not None:
            d["frame_range"] = list(self.frame_range)
        return d

    def resolve_clip(self, data_dir=None) -> Path:
        """The clip file: absolute path; else under ``data_dir``; else beside the query file."""
        clip = Path(self.clip).expanduser()
        candidates = [clip] if clip.is_absolute() else []
        if not clip.is_absolute():
            if data_dir is not None:
                candidates.append(Path(data_dir) / clip)
            if self.source is not None:
                candidates.append(Path(self.source).parent / clip)
        problems = []
        for c in candidates:
            problem = probe_file(c)  # never raises: a name too long or a symlink loop is a reason
            if problem is None:
                return c
            problems.append(f"{c}: {problem}")
        raise self._error(f"clip {_short(self.clip)} not found ({'; '.join(problems)})")

    def check_frames(self, frames: int) -> None:
        """Raise a MocapError naming the query file unless every frame lies in the clip's 0..frames-1."""
        for k, fs in enumerate(self.key_poses):
            for f in fs:
                if f >= frames:
                    raise self._error(
                        f"key pose {k + 1}: frame {f} is out of range for clip '{self.clip}' "
                        f"({frames} frames, 0..{frames - 1})")
        if self.frame_range is not None and self.frame_range[1] >= frames:
            raise self._error(
                f"'frame_range' {list(self.frame_range)} is out of range for clip '{self.clip}' ({frames} frames)")


def check_radius_scale(scale, method, delta, fail=MocapError):
    """``scale`` as a float (None when absent); ``fail(reason)`` builds the one-line error when it is not
    a finite positive number, or is given with method "paper" or together with ``delta``."""
    if scale is None:
        return None
    # Radii are at most 2*sqrt(8) (unit limb vectors): the bound keeps scale x radius finite in float32.
    scale = positive_float32(scale, "'radius_scale'", fail, hi=RADIUS_SCALE_MAX)
    if method != "robust":
        raise fail(f"'radius_scale' is only for method \"robust\", not {_short(method)}")
    if delta is not None:
        raise fail("give 'delta' (every radius) or 'radius_scale' (x the automatic radii), not both")
    return float(scale)


def load_query(path) -> Query:
    """Read and check a query JSON file; every problem is a one-line MocapError naming the file
    (a FIFO, a device, a huge or deeply nested file included: see :mod:`safe_io`)."""
    return Query.from_dict(load_json(path, "query"), source=path)


def save_query(query: Query, path) -> None:
    """Write ``query`` as JSON (the schema above)."""
    Path(path).write_text(json.dumps(query.to_dict(), indent=2) + "\n", encoding="utf-8")


def default_delta(centres) -> float:
    """The delta used when a query gives none, from the query alone.

    ``DEFAULT_DELTA_FRACTION`` x the median Euclidean distance over all pairs of centres belonging to
    DIFFERENT poses; ``FALLBACK_DELTA`` when there is no such pair (one pose) or that median is 0.

    Args:
        centres: list of ``(m_k, 24)`` arrays, one per pose.
    """
    dists = []
    for a in range(len(centres)):
        for b in range(a + 1, len(centres)):
            ca, cb = np.asarray(centres[a], np.float64), np.asarray(centres[b], np.float64)
            dists.append(np.sqrt(((ca[:, None, :] - cb[None, :, :]) ** 2).sum(-1)).ravel())
    if not dists:
        return FALLBACK_DELTA
    med = float(np.median(np.concatenate(dists)))
    return DEFAULT_DELTA_FRACTION * med if med > 0 and math.isfinite(med) else FALLBACK_DELTA


@dataclass
class _Pass:
    """One delta's threshold pass over the whole index, all arrays in global rows: ``rows (c,)`` covered
    rows; per simplified element ``(e,)``: ``values``, ``starts``, ``ends``, ``motion``."""

    rows: np.ndarray
    values: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    motion: np.ndarray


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


def valid_rows(index) -> np.ndarray:
    """``(total_frames,)`` bool: False for rows before each entry's ``first_frame`` (never covered)."""
    return row_tables(index)[0]


def row_tables(index) -> tuple[np.ndarray, np.ndarray]:
    """``(valid (total_frames,) bool, motion of each row (total_frames,) int32)``, cached on the index
    object: they depend only on the index, and rebuilding them cost ~30 ms per query at 4M frames."""
    cached = getattr(index, "_row_tables_cache", None)
    starts = np.asarray(index.starts, dtype=np.int64)
    if cached is not None and cached[0] is index.starts:
        return cached[1]
    counts = np.diff(starts)
    first = np.array([getattr(e, "first_frame", 0) or 0 for e in index.entries], dtype=np.int64)
    local = np.arange(starts[-1], dtype=np.int64) - np.repeat(starts[:-1], counts)
    tables = (local >= np.repeat(first, counts),
              np.repeat(np.arange(len(index.entries), dtype=np.int32), counts))
    try:
        index._row_tables_cache = (index.starts, tables)
    except AttributeError:  # an index type without attributes: recompute next time
        pass
    return tables


class QueryResult:
    """The paper's method over one index: distances kept, matches for any delta on demand.

    Attributes:
        distances: ``(total_frames, p)`` float32, distance of each row to each pose's nearest centre.
        nearest: ``(total_frames,)`` int16 1-based nearest pose (ties: lower pose number).
        min_distance: ``(total_frames,)`` float32, its distance; ``inf`` on rows before ``first_frame``.
        delta: the query's delta, or :func:`default_delta` when it gave none.
    """

    def __init__(self, index, query: Query, distances: np.ndarray, delta: float):
        self.index = index
        self.query = query
        self.entries = list(index.entries)
        self.starts = np.asarray(index.starts, dtype=np.int64)
        self.files = [str(e.path) for e in self.entries]
        self.distances = distances
        valid, row_motion = row_tables(index)
        self.nearest, self.min_distance = nearest_pose(distances, valid)
        self.poses = distances.shape[1]
        self.delta = check_delta(delta)
        # (total_frames,) motion of each row, so per-delta passes gather instead of searching.
        self._row_motion = row_motion
        self._pass = (None, None)  # (delta, _Pass) of the last threshold pass

    def _delta(self, delta) -> float:
        return self.delta if delta is None else check_delta(delta)

    def _threshold(self, delta: float) -> "_Pass":
        """The one threshold pass at ``delta`` (cached for the last delta): covered rows and the
        simplified Cover Sequences of the whole index."""
        if self._pass[0] != delta:
            rows = np.flatnonzero(self.min_distance <= np.float32(delta))
            values, rs, re_, motion = simplify_covered(rows, self.nearest[rows], self._row_motion[rows])
            self._pass = (delta, _Pass(rows, values, rs, re_, motion))
        return self._pass[1]

    def labels(self, delta=None) -> np.ndarray:
        """``(total_frames,)`` int16 cover labels of the whole index at ``delta`` (default: ``self.delta``)."""
        return labels_from_nearest(self.nearest, self.min_distance, self._delta(delta))

    def labels_for(self, entry_index: int, delta=None) -> np.ndarray:
        """``(frames,)`` int16 cover labels of one motion (for the app's cover strip)."""
        lo, hi = self.starts[entry_index], self.starts[entry_index + 1]
        return labels_from_nearest(self.nearest[lo:hi], self.min_distance[lo:hi], self._delta(delta))

    def sequence_for(self, entry_index: int, delta=None):
        """One motion's simplified Cover Sequence ``(values, starts, ends)`` in its frame numbers."""
        return simplify(self.labels_for(entry_index, delta))

    def _search(self, delta: float, with_segments: bool):
        """Vectorised over the whole index: ``kinds (motions,) int8`` (0 none, 1 similar, 2 main similar)
        and, if asked, the matched segments as global rows ``(seg_motion, seg_start, seg_end)``, each
        distinct occurrence once, sorted by row (so also grouped by motion)."""
        ps = self._threshold(delta)
        values, rs, re_, motion = ps.values, ps.starts, ps.ends, ps.motion
        kinds = np.zeros(len(self.entries), dtype=np.int8)
        seg = []
        full = remark_sequence(self.poses)
        hit = find_occurrences(values, full, motion)
        kinds[motion[hit]] = 1
        seg.append((rs[hit], re_[hit + len(full) - 1]))
        for part in part_sequences(self.poses):
            hit = find_occurrences(values, part, motion)
            hit = hit[kinds[motion[hit]] != 1]  # a similar motion keeps only its full occurrences
            kinds[motion[hit]] = 2
            seg.append((rs[hit], re_[hit + len(part) - 1]))
        if not with_segments:
            return kinds, None
        seg_s, seg_e = (np.concatenate(x) for x in zip(*seg))
        order = np.lexsort((seg_e, seg_s))
        seg_s, seg_e = seg_s[order], seg_e[order]
        keep = np.ones(seg_s.size, dtype=bool)
        keep[1:] = (seg_s[1:] != seg_s[:-1]) | (seg_e[1:] != seg_e[:-1])
        seg_s, seg_e = seg_s[keep], seg_e[keep]
        return kinds, (self._row_motion[seg_s].astype(np.int64), seg_s, seg_e)

    def match_kinds(self, delta=None) -> np.ndarray:
        """``(motions,)`` int8: 0 not retrieved, 1 similar, 2 main similar. Cheapest per-delta pass."""
        return self._search(self._delta(delta), with_segments=False)[0]

    def scores(self, delta, seg_m, seg_s, seg_e) -> np.ndarray:
        """``(motions,)`` float64: mean of ``1 - min_distance / delta`` over the covered frames in the
        union of a motion's matched segments (1 = every frame on a centre, 0 = on the ball's rim).

        ``seg_*`` are ``(segments,)`` as returned by ``_search``: sorted by start row."""
        n = len(self.entries)
        if seg_s.size == 0:
            return np.zeros(n)
        covered = self._threshold(delta).rows
        # Only the covered rows inside matched motions matter: restrict the prefix sum to those.
        lo = np.searchsorted(covered, seg_s[0])
        hi = np.searchsorted(covered, seg_e.max(), side="right")
        covered = covered[lo:hi]
        closeness = np.empty(covered.size + 1)
        closeness[0] = 0.0
        np.cumsum(1.0 - self.min_distance[covered].astype(np.float64) / delta, out=closeness[1:])
        # Merge overlapping segments so no frame counts twice (rows of different motions never overlap).
        reach = np.maximum.accumulate(seg_e)
        new = np.ones(seg_s.size, dtype=bool)
        new[1:] = seg_s[1:] > reach[:-1]
        first = np.flatnonzero(new)
        a = np.searchsorted(covered, seg_s[first], side="left")
        b = np.searchsorted(covered, np.maximum.reduceat(seg_e, first), side="right")
        total = np.bincount(seg_m[first], weights=closeness[b] - closeness[a], minlength=n)
        count = np.bincount(seg_m[first], weights=(b - a).astype(np.float64), minlength=n)
        return np.where(count > 0, total / np.maximum(count, 1), 0.0)

    def at_delta(self, delta=None) -> list[Match]:
        """The ranked matches at ``delta`` (default: ``self.delta``).

        Ranking: every "similar" before every "main_similar"; within each, higher score first (see
        :meth:`scores`); then file path, for determinism.
        """
        delta = self._delta(delta)
        kinds, (seg_m, seg_s, seg_e) = self._search(delta, with_segments=True)
        score = self.scores(delta, seg_m, seg_s, seg_e)
        # Segments per motion: seg_m is sorted, so each motion's segments are one slice. Frame numbers
        # are made local and turned into Python lists in one pass (thousands of matches at 4M frames).
        matched = np.flatnonzero(kinds)
        lo = np.searchsorted(seg_m, matched, side="left").tolist()
        hi = np.searchsorted(seg_m, matched, side="right").tolist()
        base = self.starts[seg_m] if seg_m.size else np.zeros(0, np.int64)
        local = np.stack([seg_s - base, seg_e - base], axis=1).tolist()
        kind_names = [_KIND_NAMES[int(k)] for k in kinds[matched]]
        scores = score[matched].tolist()
        matches = [Match(file=self.files[i], entry=i, match=kind_names[j], score=scores[j],
                         segments=local[lo[j]:hi[j]]) for j, i in enumerate(matched.tolist())]
        matches.sort(key=lambda mt: (mt.match != SIMILAR, -mt.score, mt.file))
        return matches

    def to_json(self, delta=None) -> dict:
        """``{"delta": D, "results": [{"file", "match", "score", "segments"}, ...]}`` in rank order."""
        delta = self._delta(delta)
        return {"delta": delta,
                "results": [{"file": m.file, "match": m.match, "score": round(m.score, 6),
                             "segments": m.segments} for m in self.at_delta(delta)]}


def query_centres(query: Query, clip_features) -> list[np.ndarray]:
    """The centres: ``[clip_features[key_poses[k]] for k]``, each ``(m_k, 24)`` float32 (frames checked)."""
    clip_features = np.asarray(clip_features, dtype=np.float32)
    if clip_features.ndim != 2:
        raise MocapError(f"clip features must be (frames, dims), got shape {clip_features.shape}",
                         path=query.source)
    query.check_frames(clip_features.shape[0])
    return [clip_features[np.asarray(f, dtype=np.intp)] for f in query.key_poses]


def _run_paper(index, query: Query, centres: list[np.ndarray], clip_features=None) -> QueryResult:
    """The paper's hyper-sphere cover matcher (it needs only the centres, not the whole clip)."""
    features = index.features
    if features.ndim != 2 or features.shape[1] != centres[0].shape[1]:
        raise MocapError(f"index features have shape {features.shape}, clip features have "
                         f"{centres[0].shape[1]} columns", path=query.source)
    distances = nearest_pose_distances(features, centres)
    delta = query.delta if query.delta is not None else default_delta(centres)
    return QueryResult(index, query, distances, delta)


def _run_robust(index, query: Query, centres: list[np.ndarray], clip_features=None):
    """The default matcher: per-pose radii, minimum durations, cyclic Remark Sequences, motion
    channels, ranking by match quality (see :mod:`mocapsphere_core.robust`)."""
    from .robust import run_robust  # lazy: robust imports this module's Match
    return run_robust(index, query, centres, clip_features=clip_features)


# Method name -> matcher(index, query, centres, clip_features=None) -> result with at_delta / to_json /
# labels_for; clip_features is the whole clip's (frames, 24) features, for rules that look at the clip.
# New methods are added here; "paper" stays exactly the paper's method.
MATCHERS: dict[str, Callable] = {"paper": _run_paper, "robust": _run_robust}


def run_query(index, query: Query, *, clip_features=None) -> QueryResult:
    """Run ``query`` over ``index``.

    Args:
        index: a LibraryIndex (``entries``, ``features (total_frames, 24)``, ``starts (motions+1,)``,
            ``data_dir``).
        query: a checked :class:`Query`.
        clip_features: optional ``(frames, 24)`` features of the query clip; when None the clip is
            resolved (:meth:`Query.resolve_clip`) and loaded with ``motion.load_motion``.
    """
    if query.method not in MATCHERS:
        raise MocapError(f"unknown method {_short(query.method)}; known: {', '.join(sorted(MATCHERS))}",
                         path=query.source)
    check_radius_scale(getattr(query, "radius_scale", None), query.method, query.delta,
                       lambda reason: MocapError(reason, path=query.source))
    if clip_features is None:
        from .clipfeatures import clip_features_for  # lazy: the heavier parsing floor; blockwise
        clip_features = clip_features_for(query.resolve_clip(getattr(index, "data_dir", None)))
    return MATCHERS[query.method](index, query, query_centres(query, clip_features),
                                  clip_features=clip_features)


def format_results_table(result: QueryResult, delta=None, limit: int | None = None) -> str:
    """A plain-text ranked table of the matches at ``delta`` for the CLI."""
    delta = result._delta(delta)
    matches = result.at_delta(delta)
    lines = [f"delta {delta:.4g}: {len(matches)} of {len(result.entries)} motions retrieved "
             f"({sum(m.match == SIMILAR for m in matches)} similar)"]
    if matches:
        shown = matches[:limit] if limit else matches
        names = [printable(m.file) for m in shown]  # escaped: a name never breaks or fakes a line
        width = max(len(n) for n in names)
        lines.append(f"{'rank':>4}  {'file':<{width}}  {'match':<12}  {'score':>6}  segments")
        for r, (m, name) in enumerate(zip(shown, names), 1):
            segs = " ".join(f"{s}-{e}" for s, e in m.segments)
            lines.append(f"{r:>4}  {name:<{width}}  {m.match:<12}  {m.score:6.3f}  {segs}")
    return "\n".join(lines)
