"""The browser's UI state: plain Python objects, no GL, testable on their own.

Panels draw this state and call its methods (the *actions*); the window only feeds it time and input.
Everything a user does goes through :class:`BrowserState`, so tests and the scripted mode drive the very
same code paths as clicks do.  Errors from the core (bad files, folders, query files) become
:class:`Message` entries and never escape an action.

Core functions are injected (:class:`Core`) so the state can be unit-tested with small fakes.
"""

from __future__ import annotations

import csv
import json
import os
import queue
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from app.clock import PlaybackClock, SharedClock

GRID_TILES = 9  # 3x3 side-by-side grid


# ---------------------------------------------------------------------------------------------
# per-user cache dir (autosave, layout, index cache)


def cache_dir() -> Path:
    """``$MOCAPSPHERE_CACHE`` or ``$XDG_CACHE_HOME/mocapsphere`` or ``~/.cache/mocapsphere`` (created)."""
    env = os.environ.get("MOCAPSPHERE_CACHE")
    if env:
        d = Path(env)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        d = Path(base) / "mocapsphere"
    d.mkdir(parents=True, exist_ok=True)
    return d


# ---------------------------------------------------------------------------------------------
# core adapter


@dataclass
class Core:
    """The core functions the state uses; tests swap in fakes."""

    build_index: Callable | None = None
    load_motion: Callable | None = None
    run_query: Callable | None = None
    make_query: Callable | None = None
    load_query: Callable | None = None
    save_query: Callable | None = None

    @classmethod
    def real(cls) -> "Core":
        from mocapsphere_core import index as _index
        from mocapsphere_core import motion as _motion
        from mocapsphere_core import query as _query

        return cls(
            build_index=_index.build_index,
            load_motion=_motion.load_motion,
            run_query=_query.run_query,
            make_query=_query.Query,
            load_query=_query.load_query,
            save_query=_query.save_query,
        )


# ---------------------------------------------------------------------------------------------
# small value objects


@dataclass
class Message:
    level: str  # "info" | "warning" | "error"
    text: str
    time: float = field(default_factory=time.time)


@dataclass
class KeyPose:
    """Pose k of the Remark Sequence: one or more example frames (each gives a centre M_j,k)."""

    frames: list[int]


@dataclass
class ResultRow:
    """One retrieved motion as the results panel shows it."""

    entry: int  # index into library entries
    file: str
    match: str  # "similar" | "main_similar"
    score: float
    segments: list[tuple[int, int]]  # inclusive frame ranges of the matched runs
    label: str | None = None
    name: str = ""  # short display name

    @property
    def segment(self) -> tuple[int, int]:
        return self.segments[0] if self.segments else (0, 0)


def _describe(exc: BaseException) -> str:
    return str(exc) or exc.__class__.__name__


# ---------------------------------------------------------------------------------------------
# suggestions (delegate to mocapsphere_core when it offers them)


def suggest_key_poses(features: np.ndarray, start: int, end: int, p: int = 4, *,
                      frame_time: float | None = None, first_frame: int = 0) -> list[list[int]]:
    """Propose ``p`` key poses in ``[start, end]`` of a clip's ``(frames, 24)`` features.

    Returns per pose its example frames (Remark-Sequence order).  Delegates to
    ``mocapsphere_core.suggest.suggest_key_poses`` (cycle-aware, marks each pose in every steady cycle)
    when the core has it; otherwise :func:`cluster_key_poses`, one frame per pose.
    """
    try:
        from mocapsphere_core.suggest import suggest_key_poses as core_suggest
    except ImportError:
        core_suggest = None
    if core_suggest is not None and frame_time:
        try:
            sug = core_suggest(features, frame_time, poses=int(p), frame_range=(int(start), int(end)),
                               first_frame=int(first_frame))
            poses = [sorted({int(f) for f in fs}) for fs in sug.key_poses if len(fs)]
            if poses:
                return poses
        except Exception:  # a core change or an odd clip: the local rule still answers
            pass
    return [[f] for f in cluster_key_poses(features, start, end, p)]


def cluster_key_poses(features: np.ndarray, start: int, end: int, p: int = 4) -> list[int]:
    """``p`` key-pose frames in ``[start, end]``: k-means on the range's feature trajectory.

    Farthest-point seeding (deterministic) puts the seeds at the trajectory's extremes; each cluster is
    represented by its frame nearest the centre, returned in time order (the Remark Sequence's order).
    """
    start, end = sorted((int(start), int(end)))
    x = np.asarray(features[start : end + 1], dtype=np.float64)
    n = len(x)
    if n == 0:
        return []
    p = max(1, min(int(p), n))
    # farthest-point seeds from the range's first frame: spread over the trajectory's extremes
    seeds = [0]
    d = np.linalg.norm(x - x[0], axis=1)
    for _ in range(1, p):
        i = int(np.argmax(d))
        seeds.append(i)
        d = np.minimum(d, np.linalg.norm(x - x[i], axis=1))
    centres = x[seeds].copy()
    for _ in range(20):  # Lloyd iterations, vectorised over frames
        dist = np.linalg.norm(x[:, None, :] - centres[None, :, :], axis=2)
        lab = np.argmin(dist, axis=1)
        new = np.array([x[lab == k].mean(axis=0) if np.any(lab == k) else centres[k] for k in range(p)])
        if np.allclose(new, centres):
            break
        centres = new
    dist = np.linalg.norm(x[:, None, :] - centres[None, :, :], axis=2)
    reps = sorted({int(np.argmin(dist[:, k])) for k in range(p)})
    return [start + r for r in reps]


def suggest_delta_from_poses(centres: list[np.ndarray]) -> float | None:
    """A delta from the query's own poses: the core's ``default_delta`` (half the median distance between
    centres of different poses, so typical cover domains do not overlap); half the smallest such
    distance when the core is not importable.

    ``centres``: per pose an ``(m_k, 24)`` array.  ``None`` with fewer than two poses.
    """
    if len(centres) < 2:
        return None
    try:  # the core's own default (half the median distance between different poses' centres)
        from mocapsphere_core.query import default_delta

        return float(default_delta(centres))
    except ImportError:  # pragma: no cover - core not importable
        pass
    best = np.inf
    for a in range(len(centres)):
        for b in range(a + 1, len(centres)):
            d = np.linalg.norm(centres[a][:, None, :] - centres[b][None, :, :], axis=2)
            best = min(best, float(d.min()))
    if not np.isfinite(best) or best <= 0:
        return None
    return round(0.5 * best, 3)


def best_f1_delta(curve: dict[str, np.ndarray]) -> float | None:
    """The delta of the best F1 on a precision-recall sweep (``delta``, ``f1`` arrays)."""
    if not curve or len(curve.get("delta", ())) == 0:
        return None
    f1 = np.asarray(curve["f1"], dtype=float)
    if not np.any(f1 > 0):
        return None
    return float(np.asarray(curve["delta"])[int(np.argmax(f1))])


# ---------------------------------------------------------------------------------------------
# evaluation over one query (labels known)


def prf(retrieved: set[str], relevant: set[str]) -> tuple[float, float, float]:
    """Precision, recall and F1 of a retrieved set of files against the relevant ones."""
    tp = len(retrieved & relevant)
    precision = tp / len(retrieved) if retrieved else 0.0
    recall = tp / len(relevant) if relevant else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return precision, recall, f1


def read_labels_csv(path: Path) -> dict[str, str]:
    """``file -> label`` from a labels CSV: the core's reader (``label`` column, else Bandai's ``content``)."""
    try:
        from mocapsphere_core.evaluate import read_labels
    except ImportError:  # pragma: no cover - core not importable
        read_labels = None
    if read_labels is not None:
        try:
            return read_labels(path, "label")
        except Exception:
            return read_labels(path, "content")
    out: dict[str, str] = {}
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            f, lab = (row.get("file") or "").strip(), (row.get("label") or "").strip()
            if f and lab:
                out[Path(f).name] = lab
    return out


# ---------------------------------------------------------------------------------------------
# background motion loading


class MotionCache:
    """Motions loaded on a worker thread, so opening a result or filling the grid never stalls a frame.

    ``get(path)`` returns the loaded motion, or ``None`` while it loads (it queues the load), or raises
    nothing: a failure is kept in ``errors[path]``.
    """

    def __init__(self, load: Callable, capacity: int = 32):
        self._load = load
        self.capacity = capacity
        self._items: dict[str, Any] = {}
        self.errors: dict[str, str] = {}
        self._pending: set[str] = set()
        self._queue: queue.Queue[str] = queue.Queue()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._work, name="motion-loader", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            path = self._queue.get()
            try:
                m = self._load(path)
                with self._lock:
                    self._items[path] = m
                    while len(self._items) > self.capacity:
                        self._items.pop(next(iter(self._items)))
            except Exception as exc:  # a bad file becomes an error entry, never a crash
                with self._lock:
                    self.errors[path] = _describe(exc)
            finally:
                with self._lock:
                    self._pending.discard(path)

    def get(self, path: str) -> Any | None:
        with self._lock:
            if path in self._items:
                return self._items[path]
            if path in self.errors or path in self._pending:
                return None
            self._pending.add(path)
        self._queue.put(path)
        return None

    def load_now(self, path: str) -> Any:
        """Load synchronously (raises the core's error); cached for later ``get``."""
        with self._lock:
            if path in self._items:
                return self._items[path]
        m = self._load(path)
        with self._lock:
            self._items[path] = m
            self.errors.pop(path, None)
        return m

    def busy(self) -> bool:
        with self._lock:
            return bool(self._pending)


# ---------------------------------------------------------------------------------------------
# the state


class BrowserState:
    """Everything the browser shows; every user action is a method here.

    Library: ``data_dir``, ``index`` (a ``LibraryIndex`` or ``None``), ``indexing``, ``progress``
    (done, total), ``labels`` (base file name -> label), ``filter_text``.
    Clip view: ``selected`` (entry index), ``motion`` (a ``Motion``), ``clock`` (:class:`PlaybackClock`),
    ``selection`` (inclusive frame range of the query clip or ``None``).
    Query: ``key_poses`` (list of :class:`KeyPose` in Remark-Sequence order), ``delta``, ``method``,
    ``result`` (the core ``QueryResult``), ``rows`` (ranked :class:`ResultRow` at the current delta).
    Grid: ``grid_clock`` (:class:`SharedClock`), ``grid_page``.
    """

    def __init__(self, core: Core | None = None, *, autosave_path: Path | None = None, workers: int | None = None):
        self.core = core or Core.real()
        self.messages: list[Message] = []
        self.workers = workers
        # library
        self.data_dir: Path | None = None
        self.index = None
        self.indexing = False
        self.progress: tuple[int, int] = (0, 0)
        self.progress_file: str = ""
        self.labels: dict[str, str] = {}
        self.filter_text = ""
        self._index_thread: threading.Thread | None = None
        self._entry_labels = None  # (index, labels per entry)
        self._entry_names = None  # (index, display names per entry)
        self._filtered = None  # ((index, filter), entries)
        self._index_done: queue.Queue = queue.Queue()
        self.motions = MotionCache(self._load_motion_abs)
        # clip view
        self.selected: int | None = None
        self.motion = None
        self.clock = PlaybackClock()
        self.selection: tuple[int, int] | None = None
        self._pending_select: tuple[int, int | None] | None = None
        self._pending_path: str | None = None
        # query
        self.key_poses: list[KeyPose] = []
        self.delta = 0.6
        self.method = "paper"
        self.query_clip: str | None = None  # path (as in the query JSON) the key poses belong to
        self.query_entry: int | None = None
        self.result = None
        self.rows: list[ResultRow] = []
        self.last_delta_ms = 0.0
        self.last_query_ms = 0.0
        self.pr_curve: dict[str, np.ndarray] | None = None
        self.result_selected: int | None = None
        self._labels_cache: dict[tuple[int, float], np.ndarray] = {}
        # grid
        self.view_mode = "clip"  # what the 3D viewport shows: "clip" or "grid" (side by side)
        self.grid_clock = SharedClock()
        self.grid_page = 0
        self.tiles = GRID_TILES
        # autosave
        self.autosave_path = autosave_path if autosave_path is not None else cache_dir() / "autosave-query.json"
        self._dirty = False
        self._restored = False

    # -- messages ----------------------------------------------------------------------------

    def info(self, text: str) -> None:
        self.messages.append(Message("info", text))

    def error(self, text: str) -> None:
        self.messages.append(Message("error", text))

    def warn(self, text: str) -> None:
        self.messages.append(Message("warning", text))

    # -- library -----------------------------------------------------------------------------

    def open_library(self, data_dir: str | Path, *, wait: bool = False) -> None:
        """Index ``data_dir`` in the background (cached, incremental); the UI keeps running."""
        d = Path(data_dir).expanduser()
        if not d.is_dir():
            self.error(f"{d}: not a readable folder")
            return
        if self.indexing:
            self.warn("indexing already running; wait for it to finish")
            return
        self.data_dir = d.resolve()
        self.labels = {}
        self._entry_labels = None
        for cand in (d / "labels.csv", d.parent / "labels.csv"):
            if cand.is_file():
                try:
                    self.labels = read_labels_csv(cand)
                except Exception as exc:
                    self.warn(f"{cand}: labels not read: {_describe(exc)}")
                break
        self.indexing = True
        self.progress = (0, 0)
        def run():
            try:  # the core caches the index per folder and re-reads only new or changed files
                idx = self.core.build_index(self.data_dir, None, workers=self.workers, progress=self._on_progress)
                self._index_done.put(("ok", idx))
            except Exception as exc:
                self._index_done.put(("error", f"{d}: indexing failed: {_describe(exc)}"))
                traceback.print_exc()

        self._index_thread = threading.Thread(target=run, name="indexer", daemon=True)
        self._index_thread.start()
        if wait:
            self.wait_index()

    def _on_progress(self, *args, **kwargs) -> None:
        """Progress callback of ``build_index``: accepts (done, total[, path]) or a progress object."""
        try:
            if len(args) >= 2:
                done, total = int(args[0]), int(args[1])
                self.progress_file = str(args[2]) if len(args) > 2 else ""
            elif len(args) == 1:
                p = args[0]
                done, total = int(getattr(p, "done", 0)), int(getattr(p, "total", 0))
                self.progress_file = str(getattr(p, "path", "") or "")
            else:
                done, total = int(kwargs.get("done", 0)), int(kwargs.get("total", 0))
            self.progress = (done, total)
        except Exception:
            pass

    def wait_index(self, timeout: float = 600.0) -> None:
        t0 = time.time()
        while self.indexing and time.time() - t0 < timeout:
            if self._index_thread is not None:
                self._index_thread.join(0.05)
            self.update(0.0)

    def _index_ready(self, idx) -> None:
        self.index = idx
        self._labels_cache.clear()
        n_err = len(getattr(idx, "errors", []) or [])
        self.info(f"indexed {len(idx.entries)} motions from {self.data_dir}" + (f", {n_err} failed" if n_err else ""))
        if self._pending_select is not None:
            e, f = self._pending_select
            self._pending_select = None
            self.select(e, frame=f)
        if self._pending_path is not None:
            path, self._pending_path = self._pending_path, None
            self.select_path(path)
        if not self._restored:
            self._restored = True
            self.restore_autosave()

    def entry_label(self, i: int) -> str | None:
        """The label of entry ``i`` (index entry's own, else the labels CSV by path or base name)."""
        cache = self._entry_labels
        if cache is None or cache[0] is not self.index:
            labs = []
            for e in self.index.entries:
                lab = getattr(e, "label", None)
                labs.append(lab or self.labels.get(e.path) or self.labels.get(Path(e.path).name))
            cache = self._entry_labels = (self.index, labs)
        return cache[1][i]

    def entry_name(self, i: int) -> str:
        """A short display name: the file stem without the prefix every file shares ("dataset-1_")."""
        cache = self._entry_names
        if cache is None or cache[0] is not self.index:
            stems = [Path(e.path).stem for e in self.index.entries]
            prefix = os.path.commonprefix(stems) if len(stems) > 1 else ""
            cut = max(prefix.rfind("_"), prefix.rfind("-"))
            prefix = prefix[:cut + 1] if cut >= 3 else ""
            cache = self._entry_names = (self.index, [st[len(prefix):] or st for st in stems])
        return cache[1][i]

    def entry_abs(self, i: int) -> str:
        return str(Path(self.data_dir) / self.index.entries[i].path)

    def find_entry(self, path: str | Path) -> int | None:
        """The entry whose relative path, absolute path or base name is ``path``."""
        if self.index is None:
            return None
        p = str(path)
        base = Path(p).name
        for i, e in enumerate(self.index.entries):
            if e.path == p or self.entry_abs(i) == p or str(Path(self.entry_abs(i)).resolve()) == p:
                return i
        hits = [i for i, e in enumerate(self.index.entries) if Path(e.path).name == base]
        return hits[0] if len(hits) == 1 else None

    def filtered_entries(self) -> list[int]:
        """Entries whose path or label contains the filter text (case-insensitive)."""
        if self.index is None:
            return []
        f = self.filter_text.strip().lower()
        key = (self.index, f)
        if self._filtered is not None and self._filtered[0] == key:
            return self._filtered[1]
        out = []
        for i, e in enumerate(self.index.entries):
            if not f or f in e.path.lower() or f in (self.entry_label(i) or "").lower():
                out.append(i)
        self._filtered = (key, out)
        return out

    def library_errors(self) -> list[tuple[str, str]]:
        """Files that failed to index, as (path, message)."""
        if self.index is None:
            return []
        out = []
        for err in getattr(self.index, "errors", []) or []:
            if isinstance(err, (tuple, list)) and len(err) >= 2:
                out.append((str(err[0]), str(err[1])))
            elif isinstance(err, dict):
                out.append((str(err.get("path", "")), str(err.get("message", err.get("error", "")))))
            else:
                msg = getattr(err, "error", None) or getattr(err, "message", None) or err
                out.append((str(getattr(err, "path", "") or ""), str(msg)))
        return out

    def _load_motion_abs(self, path: str):
        return self.core.load_motion(path)

    # -- selection and playback --------------------------------------------------------------

    def select(self, entry: int, *, frame: int | None = None, segment: tuple[int, int] | None = None) -> bool:
        """Open entry ``entry`` in the clip view (synchronously: one file, tens of ms)."""
        if self.index is None:
            if self.indexing:
                self._pending_select = (entry, frame)
            return False
        if not 0 <= entry < len(self.index.entries):
            self.error(f"no motion #{entry}")
            return False
        path = self.entry_abs(entry)
        try:
            m = self.motions.load_now(path)
        except Exception as exc:
            self.error(f"{path}: {_describe(exc)}")
            return False
        self.selected = entry
        self.motion = m
        n = int(m.positions.shape[0])
        first = int(getattr(m, "first_frame", 0))
        self.clock.reset(n, float(m.frame_time), start=first)
        if segment is not None:
            self.clock.set_range(*segment)
            self.clock.seek(segment[0])
            self.clock.playing = True
        elif frame is not None:
            self.clock.seek(frame)
        # a new clip starts a new query selection unless it is the query's own clip
        if self.query_entry == entry and self.selection is not None:
            pass
        else:
            self.selection = None
        return True

    def select_path(self, path: str) -> bool:
        """Open the motion at ``path`` (relative, absolute or a unique base name)."""
        if self.index is None and self.indexing:
            self._pending_path = path  # opened as soon as the index is ready
            return False
        i = self.find_entry(path)
        if i is None:
            self.error(f"{path}: not in the library")
            return False
        return self.select(i)

    def set_selection(self, start: int | None, end: int | None = None) -> None:
        """The query clip: inclusive range on the current motion (``None`` clears it)."""
        if self.motion is None:
            return
        if start is None:
            self.selection = None
            self.clock.clear_range()
            return
        end = start if end is None else end
        a, b = sorted((int(start), int(end)))
        n = self.clock.frames
        a, b = max(0, min(a, n - 1)), max(0, min(b, n - 1))
        self.selection = (a, b)
        self.clock.set_range(a, b)

    def play_toggle(self) -> None:
        self.clock.toggle()

    def step(self, n: int) -> None:
        self.clock.step(n)

    def seek(self, frame: int) -> None:
        self.clock.seek(frame)

    # -- key poses ---------------------------------------------------------------------------

    def _ensure_query_clip(self) -> bool:
        """Key poses belong to one clip; marking on another clip starts a new query."""
        if self.motion is None or self.selected is None:
            self.warn("open a motion first")
            return False
        rel = self.index.entries[self.selected].path
        if self.query_entry is not None and self.query_entry != self.selected and self.key_poses:
            self.info(f"new query on {rel} (previous key poses cleared)")
            self.key_poses = []
            self.result, self.rows = None, []
        self.query_entry = self.selected
        self.query_clip = rel
        return True

    def mark_new_pose(self, frame: int | None = None) -> None:
        """Mark ``frame`` (default: the current frame) as a new key pose at the end of the sequence."""
        if not self._ensure_query_clip():
            return
        f = self.clock.frame if frame is None else int(frame)
        if self._owner(f) is not None:
            self.warn(f"frame {f} is already pose {self._owner(f) + 1}")
            return
        self.key_poses.append(KeyPose([f]))
        self._query_changed()

    def _owner(self, frame: int) -> int | None:
        for k, kp in enumerate(self.key_poses):
            if frame in kp.frames:
                return k
        return None

    def mark_example(self, k: int, frame: int | None = None) -> None:
        """Mark ``frame`` as another example (another centre) of pose ``k`` (0-based)."""
        if not self._ensure_query_clip() or not 0 <= k < len(self.key_poses):
            return
        f = self.clock.frame if frame is None else int(frame)
        owner = self._owner(f)
        if owner is not None and owner != k:
            self.warn(f"frame {f} is already pose {owner + 1}")
            return
        if f not in self.key_poses[k].frames:
            self.key_poses[k].frames.append(f)
        self._query_changed()

    def delete_pose(self, k: int) -> None:
        if 0 <= k < len(self.key_poses):
            del self.key_poses[k]
            self._query_changed()

    def delete_example(self, k: int, j: int) -> None:
        if 0 <= k < len(self.key_poses) and 0 <= j < len(self.key_poses[k].frames):
            del self.key_poses[k].frames[j]
            if not self.key_poses[k].frames:
                del self.key_poses[k]
            self._query_changed()

    def move_pose(self, k: int, to: int) -> None:
        """Reorder: move pose ``k`` to position ``to`` in the Remark Sequence."""
        if 0 <= k < len(self.key_poses) and 0 <= to < len(self.key_poses) and k != to:
            kp = self.key_poses.pop(k)
            self.key_poses.insert(to, kp)
            self._query_changed()

    def jump_to_pose(self, k: int, j: int = 0) -> None:
        if not 0 <= k < len(self.key_poses):
            return
        if self.query_entry is not None and self.selected != self.query_entry:
            self.select(self.query_entry)
        self.clock.playing = False
        self.clock.seek(self.key_poses[k].frames[min(j, len(self.key_poses[k].frames) - 1)])

    def clear_poses(self) -> None:
        self.key_poses = []
        self._query_changed()

    def key_frames(self) -> list[tuple[int, int]]:
        """(frame, pose k 1-based) for every example frame, for ticks on the timeline."""
        return [(f, k + 1) for k, kp in enumerate(self.key_poses) for f in kp.frames]

    def suggest_poses(self, p: int = 4) -> list[int]:
        """Replace the key poses by ``p`` suggested ones over the selected range (or the whole clip)."""
        if self.motion is None:
            self.warn("open a motion first")
            return []
        a, b = self.selection or (int(getattr(self.motion, "first_frame", 0)), self.clock.frames - 1)
        poses = suggest_key_poses(np.asarray(self.motion.features), a, b, p,
                                  frame_time=float(self.motion.frame_time),
                                  first_frame=int(getattr(self.motion, "first_frame", 0)))
        if not self._ensure_query_clip():
            return []
        self.key_poses = [KeyPose(list(fs)) for fs in poses]
        self.info(f"suggested {len(poses)} key poses in frames {a}-{b}: {[fs[0] for fs in poses]}"
                  + (f" ({sum(map(len, poses))} example frames)" if sum(map(len, poses)) > len(poses) else ""))
        self._query_changed()
        return [fs[0] for fs in poses]

    def pose_centres(self) -> list[np.ndarray]:
        feats = self._query_features()
        if feats is None:
            return []
        return [np.asarray(feats[kp.frames], dtype=np.float64) for kp in self.key_poses]

    def _query_features(self):
        if self.query_entry is None:
            return None
        if self.selected == self.query_entry and self.motion is not None:
            return np.asarray(self.motion.features)
        try:
            return np.asarray(self.motions.load_now(self.entry_abs(self.query_entry)).features)
        except Exception as exc:
            self.error(_describe(exc))
            return None

    # -- delta -------------------------------------------------------------------------------

    def set_delta(self, delta: float) -> None:
        """Threshold the kept distances again: cheap, called on every slider move."""
        self.delta = float(max(1e-4, delta))
        self._refresh_rows()
        self._dirty = True

    def suggest_delta(self) -> float | None:
        """Best-F1 delta when labels are known and a query ran, else from the poses' own spacing."""
        d = None
        if self.pr_curve is not None:
            d = best_f1_delta(self.pr_curve)
            how = "best F1 against the clip's label"
        if d is None:
            d = suggest_delta_from_poses(self.pose_centres())
            how = "from the spacing of the key poses: half the median distance between different poses"
        if d is None:
            self.warn("mark at least two key poses to suggest delta")
            return None
        self.info(f"suggested delta {d:.3f} ({how})")
        self.set_delta(d)
        return d

    # -- running the query -------------------------------------------------------------------

    def build_query(self):
        if not self.key_poses or self.query_clip is None:
            raise ValueError("mark at least one key pose")
        return self.core.make_query(
            clip=self.query_clip,
            key_poses=[list(kp.frames) for kp in self.key_poses],
            delta=self.delta,
            method=self.method,
            frame_range=tuple(self.selection) if self.selection and self.selected == self.query_entry else None,
        )

    def run_query(self) -> bool:
        """Compute the distances once (the expensive step); later delta moves only threshold."""
        if self.index is None:
            self.warn("no library open")
            return False
        try:
            q = self.build_query()
        except Exception as exc:
            self.warn(_describe(exc))
            return False
        t0 = time.perf_counter()
        try:
            feats = self._query_features()
            self.result = self.core.run_query(self.index, q, clip_features=feats)
        except Exception as exc:
            self.error(f"query failed: {_describe(exc)}")
            return False
        self.last_query_ms = (time.perf_counter() - t0) * 1000
        self._labels_cache.clear()
        self.grid_page = 0
        self.result_selected = None
        self.grid_clock.restart()
        self._refresh_rows()
        self._compute_pr_curve()
        if self.rows:
            self.view_mode = "grid"  # show what was found, side by side
        self.info(f"query ran in {self.last_query_ms:.0f} ms: {len(self.rows)} results at delta {self.delta:.3f}")
        return True

    def _refresh_rows(self) -> None:
        if self.result is None:
            self.rows = []
            return
        t0 = time.perf_counter()
        self.rows = self.rows_at(self.delta)
        self.last_delta_ms = (time.perf_counter() - t0) * 1000
        if self.result_selected is not None and self.result_selected >= len(self.rows):
            self.result_selected = None
        self.grid_page = min(self.grid_page, max(0, self.grid_pages() - 1))

    def rows_at(self, delta: float) -> list[ResultRow]:
        """Ranked results at ``delta``: similar first, then main similar (the core's order)."""
        matches = self.result.at_delta(delta)
        rows = []
        for m in matches:
            entry = getattr(m, "entry", None)
            if entry is None:
                entry = self.find_entry(m.file)
            segs = [tuple(int(v) for v in s[:2]) for s in (getattr(m, "segments", None) or [])]
            rows.append(
                ResultRow(
                    entry=-1 if entry is None else int(entry),
                    file=str(m.file),
                    match=str(m.match),
                    score=float(getattr(m, "score", 0.0)),
                    segments=segs,
                    label=self.entry_label(entry) if entry is not None else None,
                    name=self.entry_name(entry) if entry is not None else Path(str(m.file)).stem,
                )
            )
        order = {"similar": 0, "main_similar": 1}
        rows.sort(key=lambda r: order.get(r.match, 2))  # stable: keeps the core's ranking inside a kind
        return rows

    def cover_labels(self, entry: int) -> np.ndarray | None:
        """Per-frame cover labels (0 = uncovered) of ``entry`` at the current delta, cached."""
        if self.result is None or entry < 0:
            return None
        key = (entry, self.delta)
        lab = self._labels_cache.get(key)
        if lab is None:
            try:
                lab = np.asarray(self.result.labels_for(entry, self.delta))
            except Exception as exc:
                self.error(f"cover labels: {_describe(exc)}")
                lab = np.zeros(0, np.int16)
            if len(self._labels_cache) > 512:
                self._labels_cache.clear()
            self._labels_cache[key] = lab
        return lab

    def open_result(self, r: int) -> None:
        """Open result ``r`` in the clip view, looping its first matched segment."""
        if not 0 <= r < len(self.rows):
            return
        row = self.rows[r]
        self.result_selected = r
        if row.entry >= 0 and self.select(row.entry, segment=row.segment):
            self.view_mode = "clip"

    # -- evaluation --------------------------------------------------------------------------

    def query_label(self) -> str | None:
        return None if self.query_entry is None or self.index is None else self.entry_label(self.query_entry)

    def relevant_files(self) -> set[str]:
        lab = self.query_label()
        if lab is None:
            return set()
        return {e.path for i, e in enumerate(self.index.entries) if self.entry_label(i) == lab}

    def evaluation(self) -> tuple[float, float, float] | None:
        """(precision, recall, F1) of the current results against the query clip's label."""
        rel = self.relevant_files()
        if not rel or self.result is None:
            return None
        return prf({self.index.entries[r.entry].path for r in self.rows if r.entry >= 0}, rel)

    def _compute_pr_curve(self) -> None:
        rel = self.relevant_files()
        if not rel or self.result is None:
            self.pr_curve = None
            return
        if hasattr(self.result, "match_kinds"):  # the real core: its own sweep, one pass per delta
            try:
                from mocapsphere_core import evaluate as ev

                labels = {e.path: self.entry_label(i) for i, e in enumerate(self.index.entries)
                          if self.entry_label(i)}
                rows = ev.sweep_delta(self.result, labels, self.query_label(), ev.default_deltas(self.result))
                self.pr_curve = {k: np.asarray(rows[k]) for k in ("delta", "precision", "recall", "f1")}
                return
            except Exception as exc:
                self.warn(f"delta sweep: {_describe(exc)}")
        deltas = np.linspace(0.05, 2.0, 40)
        ps, rs, fs = [], [], []
        for d in deltas:
            rows = self.rows_at(float(d))
            p, r, f = prf({self.index.entries[x.entry].path for x in rows if x.entry >= 0}, rel)
            ps.append(p), rs.append(r), fs.append(f)
        self.pr_curve = {"delta": deltas, "precision": np.array(ps), "recall": np.array(rs), "f1": np.array(fs)}

    # -- grid --------------------------------------------------------------------------------

    def grid_pages(self) -> int:
        return max(1, -(-len(self.rows) // self.tiles))

    def grid_rows(self) -> list[int]:
        """Result indices shown on the current grid page."""
        a = self.grid_page * self.tiles
        return list(range(a, min(a + self.tiles, len(self.rows))))

    def page(self, d: int) -> None:
        self.grid_page = int(np.clip(self.grid_page + d, 0, self.grid_pages() - 1))

    # -- files -------------------------------------------------------------------------------

    def query_dict(self) -> dict:
        d = {
            "clip": self.query_clip,
            "key_poses": [list(kp.frames) for kp in self.key_poses],
            "delta": self.delta,
            "method": self.method,
        }
        if self.selection:
            d["frame_range"] = list(self.selection)
        return d

    def save_query(self, path: str | Path) -> bool:
        try:
            q = self.build_query()
            if self.core.save_query is not None:
                self.core.save_query(q, path)
            else:
                Path(path).write_text(json.dumps(self.query_dict(), indent=2))
        except Exception as exc:
            self.error(f"{path}: query not saved: {_describe(exc)}")
            return False
        self.info(f"query saved to {path}")
        return True

    def load_query(self, path: str | Path, *, run: bool = True) -> bool:
        """Load a query JSON (the core schema); a malformed file is reported, the state kept."""
        try:
            q = self.core.load_query(path)
            clip, poses = q.clip, [list(map(int, k)) for k in q.key_poses]
            delta = None if q.delta is None else float(q.delta)  # None: the core's default, from the poses
            method = str(getattr(q, "method", "paper"))
        except Exception as exc:
            self.error(f"{path}: {_describe(exc)}")
            return False
        return self._apply_query(clip, poses, delta, method, run=run, source=str(path))

    def _apply_query(self, clip, poses, delta, method, *, run: bool, source: str) -> bool:
        if self.index is None:
            self.error(f"{source}: open a library first")
            return False
        e = self.find_entry(clip)
        if e is None and self.data_dir is not None:
            try:
                e = self.find_entry(str(Path(clip).resolve().relative_to(self.data_dir)))
            except Exception:
                e = None
        if e is None:
            self.error(f"{source}: clip {clip} is not in this library")
            return False
        if not self.select(e):
            return False
        self.query_entry, self.query_clip = e, self.index.entries[e].path
        self.key_poses = [KeyPose(p) for p in poses if p]
        self.method = method
        if delta is None:  # the schema's default: from the query's own poses (the core's default_delta)
            delta = suggest_delta_from_poses(self.pose_centres()) or self.delta
        self.delta = delta
        allf = [f for p in poses for f in p]
        if allf:
            pad = 10
            self.set_selection(max(0, min(allf) - pad), min(self.clock.frames - 1, max(allf) + pad))
            self.clock.seek(allf[0])
        self.result, self.rows = None, []
        self._dirty = True
        if run:
            self.run_query()
        return True

    def export_results(self, path: str | Path) -> bool:
        """Results at the current delta as JSON (the core's ``to_json``) or CSV, by the suffix."""
        path = Path(path)
        if self.result is None:
            self.warn("run a query first")
            return False
        try:
            if path.suffix.lower() == ".csv":
                with open(path, "w", newline="", encoding="utf-8") as fh:
                    w = csv.writer(fh)
                    w.writerow(["rank", "file", "match", "score", "segments", "label"])
                    for i, r in enumerate(self.rows, 1):
                        segs = ";".join(f"{a}-{b}" for a, b in r.segments)
                        w.writerow([i, r.file, r.match, f"{r.score:.6g}", segs, r.label or ""])
            else:
                data = self.result.to_json(self.delta)
                text = data if isinstance(data, str) else json.dumps(data, indent=2)
                path.write_text(text)
        except Exception as exc:
            self.error(f"{path}: results not exported: {_describe(exc)}")
            return False
        self.info(f"results exported to {path}")
        return True

    # -- autosave ----------------------------------------------------------------------------

    def _query_changed(self) -> None:
        self._dirty = True
        if self.result is not None:
            self.result, self.rows, self.pr_curve = None, [], None  # stale: poses changed

    def autosave(self, force: bool = False) -> None:
        """Write the current query (plus library folder) atomically when it changed."""
        if not (self._dirty or force) or self.autosave_path is None:
            return
        self._dirty = False
        data = dict(self.query_dict(), data_dir=str(self.data_dir) if self.data_dir else None)
        data["selection"] = list(self.selection) if self.selection else None
        try:
            self.autosave_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.autosave_path.with_suffix(".tmp")
            tmp.write_text(json.dumps(data, indent=2))
            os.replace(tmp, self.autosave_path)
        except Exception as exc:
            self.warn(f"autosave failed: {_describe(exc)}")

    def restore_autosave(self) -> bool:
        """Bring back the last session's query when it belongs to the open library."""
        p = self.autosave_path
        if p is None or not p.is_file() or self.index is None:
            return False
        try:
            d = json.loads(p.read_text())
            if d.get("data_dir") != str(self.data_dir) or not d.get("clip") or not d.get("key_poses"):
                return False
            ok = self._apply_query(d["clip"], d["key_poses"], float(d.get("delta", 0.6)),
                                   d.get("method", "paper"), run=False, source=str(p))
            if ok and d.get("selection"):
                self.set_selection(*d["selection"])
            if ok:
                self.info("restored the last session's query (autosave)")
            return ok
        except Exception as exc:
            self.warn(f"{p}: autosave not restored: {_describe(exc)}")
            return False

    # -- per frame ---------------------------------------------------------------------------

    def update(self, dt: float) -> None:
        """Advance clocks and pick up finished background work; called once per UI frame."""
        try:
            status, value = self._index_done.get_nowait()
        except queue.Empty:
            pass
        else:
            self.indexing = False
            if status == "ok":
                self._index_ready(value)
            else:
                self.error(value)
        self.clock.advance(dt)
        self.grid_clock.advance(dt)

    # -- scripted actions (tests, --script) ---------------------------------------------------

    def dispatch(self, action: dict) -> None:
        """Apply one scripted action, e.g. ``{"select": "07_01.bvh"}`` or ``{"mark": 120}``."""
        (name, arg), = action.items() if len(action) == 1 else [(action.get("do"), action.get("arg"))]
        fn = {
            "open": lambda a: self.open_library(a, wait=True),
            "wait_index": lambda a: self.wait_index(),
            "select": lambda a: self.select_path(a) if isinstance(a, str) else self.select(int(a)),
            "seek": lambda a: self.seek(int(a)),
            "range": lambda a: self.set_selection(*a) if a else self.set_selection(None),
            "mark": lambda a: self.mark_new_pose(a),
            "mark_example": lambda a: self.mark_example(int(a[0]), a[1] if len(a) > 1 else None),
            "suggest_poses": lambda a: self.suggest_poses(int(a or 4)),
            "delta": lambda a: self.set_delta(float(a)),
            "suggest_delta": lambda a: self.suggest_delta(),
            "run_query": lambda a: self.run_query(),
            "load_query": lambda a: self.load_query(a),
            "save_query": lambda a: self.save_query(a),
            "export": lambda a: self.export_results(a),
            "open_result": lambda a: self.open_result(int(a)),
            "play": lambda a: setattr(self.clock, "playing", bool(True if a is None else a)),
            "page": lambda a: self.page(int(a)),
            "view": lambda a: setattr(self, "view_mode", "grid" if a == "grid" else "clip"),
            "filter": lambda a: setattr(self, "filter_text", str(a)),
        }.get(name)
        if fn is None:
            self.error(f"unknown scripted action {name!r}")
            return
        try:
            fn(arg)
        except Exception as exc:
            self.error(f"action {name}: {_describe(exc)}")
