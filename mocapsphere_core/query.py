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

:func:`run_query` looks the method up in the registry (``methods.METHODS``) and runs it: each method
computes its per-row distances ONCE; the result's ``at_delta`` is then one threshold pass plus a
vectorised simplify/search over the whole index (``methods.base.CoverResult``), cheap enough for the
app's delta slider. ``"method"`` absent means ``methods.DEFAULT_METHOD``. ``radius_scale`` is allowed
for methods whose slider scales their automatic thresholds (``Method.slider == "scale"``).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MocapError
from .methods import DEFAULT_METHOD, MAIN_SIMILAR, METHODS, SIMILAR, CoverResult, Match, QueryClip, get_method
from .methods.paper import PaperResult
from .protocols import IndexLike
from .radii import DEFAULT_DELTA_FRACTION, FALLBACK_DELTA, default_delta
from .safe_io import load_json, printable, probe_file
from .validate import positive_float32

QUERY_FIELDS = ("clip", "key_poses", "delta", "method", "radius_scale", "name", "frame_range")
REQUIRED_FIELDS = ("clip", "key_poses")
RADIUS_SCALE_MAX = 1e37
QueryResult = PaperResult  # the paper method's result (the name older callers import)
MATCHERS = METHODS  # method name -> methods.Method (the registry)
__all__ = ["Query", "load_query", "save_query", "run_query", "query_centres", "format_results_table",
           "default_delta", "Match", "CoverResult", "QueryResult", "DEFAULT_METHOD", "SIMILAR", "MAIN_SIMILAR",
           "DEFAULT_DELTA_FRACTION", "FALLBACK_DELTA"]


def _short(value) -> str:
    """A value's repr cut to one short line, for error messages."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= 60 else text[:57] + "..."


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


@dataclass
class Query:
    """A parsed, schema-checked query. ``source`` is the query file (for messages and clip lookup).

    ``radius_scale`` (methods with ``slider == "scale"`` only, never with ``delta``): every automatic
    threshold times this positive factor, so ``radius_scale=s`` matches
    ``run_query(q without it).at_delta(s * result.auto_delta)`` (the app's slider under such a method).
    ``delta`` under such a method instead sets every threshold to delta.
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
        for key in REQUIRED_FIELDS:
            if key not in d:
                raise fail(f"missing field '{key}'")

        clip = d["clip"]
        if not isinstance(clip, str) or not clip.strip():
            raise fail(f"'clip' must be a non-empty path string, got {_short(clip)}")

        poses = d["key_poses"]
        if not isinstance(poses, (list, tuple)):
            raise fail(f"'key_poses' must be a list of lists of frame numbers, got {_short(poses)}")
        if not poses:
            raise fail("'key_poses' is empty: mark at least one key pose")
        owner: dict[int, int] = {}  # frame -> its pose
        key_poses = []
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
        if not isinstance(method, str) or method not in METHODS:
            raise fail(f"unknown method {_short(method)}; known: {', '.join(sorted(METHODS))}")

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
        """The JSON object of this query (``from_dict(q.to_dict()) == q``); frame numbers as Python ints
        (a query built from ``suggest.suggest_key_poses`` holds numpy integers, which ``json`` refuses)."""
        d: dict[str, Any] = {"clip": self.clip, "key_poses": [[int(x) for x in f] for f in self.key_poses],
                             "method": self.method}
        if self.delta is not None:
            d["delta"] = self.delta
        if self.radius_scale is not None:
            d["radius_scale"] = self.radius_scale
        if self.name is not None:
            d["name"] = self.name
        if self.frame_range is not None:
            d["frame_range"] = [int(x) for x in self.frame_range]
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
    a finite positive number, or is given with a method whose slider is its delta (the paper's), or
    together with ``delta``."""
    if scale is None:
        return None
    # Radii are at most 2*sqrt(8) (unit limb vectors): the bound keeps scale x radius finite in float32.
    scale = positive_float32(scale, "'radius_scale'", fail, hi=RADIUS_SCALE_MAX)
    if method not in METHODS or METHODS[method].slider != "scale":
        scaled = sorted(n for n, m in METHODS.items() if m.slider == "scale")
        raise fail(f"'radius_scale' is only for method(s) {', '.join(scaled)}, not {_short(method)}")
    if delta is not None:
        raise fail("give 'delta' (every radius) or 'radius_scale' (x the automatic radii), not both")
    return float(scale)


def load_query(path) -> Query:
    """Read and check a query JSON file; every problem is a one-line MocapError naming the file
    (a FIFO, a device, a huge or deeply nested file included: see :mod:`safe_io`)."""
    return Query.from_dict(load_json(path, "query"), source=path)


def save_query(query: Query, path) -> None:
    """Write ``query`` as JSON (the schema above)."""
    from .safe_io import write_output

    write_output(path, json.dumps(query.to_dict(), indent=2) + "\n", "query file")


def valid_rows(index) -> np.ndarray:
    """``(total_frames,)`` bool: False for rows before each entry's ``first_frame`` (never covered)."""
    return index.row_tables()[0]


def query_centres(query: Query, clip_features) -> list[np.ndarray]:
    """The centres: ``[clip_features[key_poses[k]] for k]``, each ``(m_k, 24)`` float32 (frames checked)."""
    clip_features = np.asarray(clip_features, dtype=np.float32)
    if clip_features.ndim != 2:
        raise MocapError(f"clip features must be (frames, dims), got shape {clip_features.shape}",
                         path=query.source)
    query.check_frames(clip_features.shape[0])
    return [clip_features[np.asarray(f, dtype=np.intp)] for f in query.key_poses]


def run_query(index: IndexLike, query: Query, *, clip_features=None) -> CoverResult:
    """Run ``query`` over ``index`` with its method (``query.method``, looked up in the registry).

    Args:
        index: a ``LibraryIndex`` (see ``protocols.IndexLike``).
        query: a checked :class:`Query`.
        clip_features: optional ``(frames, 24)`` features of the whole query clip; when None they are
            the index's rows when the clip is an indexed file (no file read), else read from the clip.
    Returns:
        The method's result (a ``methods.base.CoverResult``; ``PaperResult`` for "paper").
    """
    method = get_method(query.method, source=query.source)
    check_radius_scale(query.radius_scale, query.method, query.delta,
                       lambda reason: MocapError(reason, path=query.source))
    return method.run(index, query, QueryClip(index, query, clip_features))


def format_results_table(result: CoverResult, delta=None, limit: int | None = None) -> str:
    """A plain-text ranked table of the matches at ``delta`` for the CLI, built from the rows of
    ``result.to_json`` (so it is the same on every engine), with any method-specific row field (such
    as ``verified``, the cost a method ranks by) as a column of its own."""
    delta = result._delta(delta)
    rows = result.to_json(delta)["results"]
    lines = [f"delta {delta:.4g}: {len(rows)} of {len(result.entries)} motions retrieved "
             f"({sum(r['match'] == SIMILAR for r in rows)} similar)"]
    if rows:
        shown = rows[:limit] if limit else rows
        names = [printable(r["file"]) for r in shown]  # escaped: a name never breaks or fakes a line
        width = max(len(n) for n in names)
        extra = [k for k in shown[0] if k not in ("file", "match", "score", "segments")]
        head = "".join(f"  {k:>8}" for k in extra)
        lines.append(f"{'rank':>4}  {'file':<{width}}  {'match':<12}  {'score':>6}{head}  segments")
        for n, (r, name) in enumerate(zip(shown, names), 1):
            segs = " ".join(f"{s}-{e}" for s, e in r["segments"])
            cols = "".join(f"  {r[k]:8.4f}" if isinstance(r[k], float) else f"  {r[k]!s:>8}" for k in extra)
            lines.append(f"{n:>4}  {name:<{width}}  {r['match']:<12}  {r['score']:6.3f}{cols}  {segs}")
    return "\n".join(lines)


def print_result(result, delta, *, as_json: bool) -> None:
    """Print a query result as the `query --json` schema or as the ranked table (one engine or another)."""
    if as_json:
        json.dump(result.to_json(delta), sys.stdout)
        sys.stdout.write("\n")
    else:
        print(format_results_table(result, delta))
