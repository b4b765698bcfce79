"""A library on disk: a JSON manifest plus one checksummed ``.npy`` per frame array (format v2).

Layout of an index folder::

    manifest.json          format, version, settings, per-motion rows, errors, and per frame array
                           its file, shape, columns, version and SHA-256
    <array>-<run id>.npy   one per spec of ``frame_arrays.FRAME_ARRAYS`` (``features`` (N, 24),
                           ``channels`` (N, 4), ...): all motions stacked, motion i is rows
                           starts[i]:starts[i+1]
    index.lock             held while a run writes (two runs on one folder take turns)
    MOCAPSPHERE-INDEX      marks the folder as an index: no run writes into a folder without it
                           unless the folder is new or empty (index_folder.py)

Every per-frame quantity a method reads is computed here, at index time, from the joint positions
the indexer already has, so a query never reads a library BVH file. Writes are atomic: the arrays
go under fresh names (written to ``*.tmp``, fsynced, renamed), then the manifest that names them
replaces the old one by ``os.replace``. A crash at any point leaves the previous manifest and the
files it names intact; the next run removes whatever a dead one left. Loading memory-maps every
array, verifies ``features`` at once and every other array on its first use, and never unpickles.
An index of format v1 (features only) is recognised (:class:`OldIndexFormat`) and rebuilt by
:func:`open_index` with a one-line notice. Re-running reuses every motion whose file is unchanged
(:mod:`.file_identity`: its status when that settles it, else its SHA-1).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from . import file_identity, heap, index_folder, layout, safe_io, validate
from .clipfeatures import read_motion_clip
from .discover import find_motion_files
from .errors import MocapError
from .features import FEATURE_DIM
from .frame_arrays import FRAME_ARRAYS, array_signature, compute_frame_arrays, source_from_clip
from .framerate import (entries_rate_check, frame_time_for, library_rate_contradictions, motion_speeds,
                        read_fps_table)
from .readers import find_asf
from .skeletons import SkeletonKind, load_role_table

if TYPE_CHECKING:
    from .motion import Motion

INDEX_FORMAT = "mocapsphere-index"
INDEX_VERSION = 2
FEATURE_NAME = "paper-limbs-24"  # what the columns mean: 8 unit limb vectors in the body frame
MANIFEST = "manifest.json"
LOCK = "index.lock"
ARRAY_FILE = r"[a-z][a-z0-9_]*-[0-9a-f]+\.npy"

Progress = Callable[[int, int, str], None]


@dataclass
class IndexEntry:
    """One indexed motion.

    Attributes:
        path: POSIX path relative to the data folder.
        frames: frame count (rows in the feature matrix).
        frame_time: seconds per frame (after any override).
        skeleton: the role-table kind detected.
        first_frame: first frame used for retrieval (1 when frame 0 is a synthetic T-pose).
        size, mtime_ns, sha1: of the file when it was read, for invalidation.
        ctime_ns, inode, seen_ns: its status then, and when the run that last read or hashed it began
            (:mod:`.file_identity`: a current file is then not hashed again); None in an index
            written before they existed.
    """

    path: str
    frames: int
    frame_time: float
    skeleton: str
    first_frame: int
    size: int
    mtime_ns: int
    sha1: str
    speeds: dict | None = None  # framerate.motion_speeds: limb rad/s, root body heights/s
    # The skeleton file an AMC motion was read with ({path, size, mtime_ns, sha1}): an edited .asf
    # changes every one of its motions, so reuse checks it like the motion file itself.
    companion: dict | None = None
    ctime_ns: int | None = None
    inode: int | None = None
    seen_ns: int | None = None

    @property
    def duration(self) -> float:
        return self.frames * self.frame_time


@dataclass
class IndexError_:
    """A file that could not be indexed, with the reader's message (``path:line: reason``)."""

    path: str
    error: str


class _StoredArray:
    """A memory-mapped frame array whose checksum is verified on first use (``verify``)."""

    def __init__(self, name: str, path: Path, data: np.ndarray, sha256: str, verify: bool):
        self.name, self.path, self.data, self.sha256, self.pending = name, path, data, sha256, verify

    def get(self) -> np.ndarray:
        if self.pending:
            if _sha256_array(self.data) != self.sha256:
                raise MocapError(f"frame array '{self.name}' checksum mismatch (corrupt index): rebuild it",
                                 self.path)
            self.pending = False
        return self.data


#: Derived tables kept per index object at most (the oldest goes first): the verified method keeps 8
#: (row norms, squared channels, first frames, invalid rows, motion parity, minimum runs, valid counts,
#: the paths' rank order), each robust weight vector one more.
DERIVED_ENTRIES = 10


class LibraryIndex:
    """A loaded (or in-memory) index: what every retrieval method reads (see ``protocols.IndexLike``).

    Attributes:
        data_dir: the library folder the entries' paths are relative to.
        path: the index folder (None for an in-memory index).
        entries: indexed motions, sorted by path.
        starts: ``(motions + 1,)`` int64 row offsets; row ``starts[i] + f`` is frame ``f`` of motion ``i``.
        errors: files that failed, with their messages.
        settings: the options it was built with.
        skipped: files below the library not read, by reason (``discover.Discovery.records()``).
        rate_notes: the files whose motion contradicts their frame rate
            (``framerate.rate_contradictions``), found when the index was written; None when not
            recorded (an in-memory index, or one written before they were): computed on demand.

    Frame arrays: :meth:`array` gives ``(total_frames, k)`` float32 by name (memory-mapped when loaded
    from disk); :attr:`features` is ``array("features")``, the paper's ``(total_frames, 24)``.
    """

    def __init__(self, data_dir: Path, path: Path | None, entries: list[IndexEntry],
                 arrays: Mapping[str, np.ndarray | _StoredArray], starts: np.ndarray,
                 errors: list[IndexError_] | None = None, settings: dict | None = None,
                 skipped: list[dict] | None = None, rate_notes: list[dict] | None = None):
        self.data_dir = Path(data_dir)
        self.path = None if path is None else Path(path)
        self.entries = entries
        # In-memory arrays take the stored layout (layout.py), so every index computes alike.
        self._arrays = {name: a if isinstance(a, _StoredArray) else layout.in_layout(name, a)
                        for name, a in arrays.items()}
        self.starts = np.asarray(starts, dtype=np.int64)
        self.errors = list(errors or [])
        self.settings = dict(settings or {})
        self.skipped = list(skipped or [])
        self.rate_notes = None if rate_notes is None else list(rate_notes)
        self._tables: tuple[np.ndarray, np.ndarray] | None = None
        self._frame_times: np.ndarray | None = None
        self._derived: dict = {}
        self._derived_lock = threading.Lock()
        total = int(self.starts[-1])
        for name, arr in self._arrays.items():
            data = arr.data if isinstance(arr, _StoredArray) else arr
            if data.ndim != 2 or data.shape[0] != total:
                raise MocapError(f"frame array '{name}' has shape {data.shape}, the index has {total} frames",
                                 self.path)

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def total_frames(self) -> int:
        return int(self.starts[-1])

    @property
    def array_names(self) -> tuple[str, ...]:
        return tuple(self._arrays)

    def has_array(self, name: str) -> bool:
        return name in self._arrays

    def array_files(self) -> list[str]:
        """File names of the stored arrays (empty for an in-memory index)."""
        return [a.path.name for a in self._arrays.values() if isinstance(a, _StoredArray)]

    def array(self, name: str) -> np.ndarray:
        """``(total_frames, k)`` float32 frame array ``name`` (checksum verified on first use).

        Raises:
            MocapError: the index has no such array (built before its spec existed: re-index), or
                its file is corrupt.
        """
        arr = self._arrays.get(name)
        if arr is None:
            raise MocapError(f"this index has no frame array '{name}' (it has: {', '.join(self._arrays)}); "
                             f"re-run `mocapsphere index`", self.path)
        return arr.get() if isinstance(arr, _StoredArray) else arr

    @property
    def features(self) -> np.ndarray:
        """``(total_frames, 24)`` float32: the paper's limb features."""
        return self.array("features")

    def motion_array(self, name: str, i: int) -> np.ndarray:
        """``(frames, k)`` rows of frame array ``name`` for motion ``i``."""
        return self.array(name)[self.starts[i]:self.starts[i + 1]]

    def motion_features(self, i: int) -> np.ndarray:
        """``(frames, 24)`` features of motion ``i``."""
        return self.motion_array("features", i)

    def find(self, path: str | Path) -> int | None:
        """Entry number of a file given relative to the data folder or absolutely, else None."""
        target = Path(path)
        if target.is_absolute():
            try:
                target = target.resolve().relative_to(self.data_dir.resolve())
            except ValueError:
                return None
        key = target.as_posix()
        for i, entry in enumerate(self.entries):
            if entry.path == key:
                return i
        return None

    def frame_times(self) -> np.ndarray:
        """``(motions,)`` float64 seconds per frame of each motion (read-only; built once per index object:
        the pass over 7,840 entries took 0.6-0.9 ms, paid by every verification of a re-threshold)."""
        if self._frame_times is None:  # not a derived() entry: those are evicted, this is 63 KB
            times = np.array([e.frame_time for e in self.entries], dtype=np.float64)
            times.flags.writeable = False
            self._frame_times = times
        return self._frame_times

    def row_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """``(valid (total_frames,) bool, motion (total_frames,) int32)``: False on rows before each
        motion's ``first_frame``, and the motion of each row. Computed once per index object (they
        cost ~30 ms at 4M frames, more than a threshold pass)."""
        if self._tables is None:
            counts = np.diff(self.starts)
            first = np.minimum(np.array([e.first_frame for e in self.entries], dtype=np.int64), counts)
            # Only the few rows before each first_frame are listed (no (total_frames,) int64 temporaries:
            # at 4M frames they were 100 MB of a query process's peak memory).
            before = np.arange(int(first.sum()), dtype=np.int64) - np.repeat(np.cumsum(first) - first, first)
            valid = np.ones(self.total_frames, dtype=bool)
            valid[np.repeat(self.starts[:-1], first) + before] = False
            self._tables = (valid, np.repeat(np.arange(len(self.entries), dtype=np.int32), counts))
        return self._tables

    def derived(self, key, compute: Callable[[], object]):
        """A value computed from this index once and kept with it (row norms, weighted tables...):
        ``compute()`` on the first call with ``key``. Bounded: a few entries per index object."""
        value = self._derived.get(key, _MISSING)
        if value is _MISSING:
            value = compute()
            # The browser queries on threads (a background query, a delta sweep) over one index: two may
            # compute one key (the same value), but the table must not change size mid-eviction.
            with self._derived_lock:
                if key not in self._derived and len(self._derived) >= DERIVED_ENTRIES:
                    self._derived.pop(next(iter(self._derived)))
                self._derived[key] = value
        return value

    def retrieval_mask(self) -> np.ndarray:
        """``(total_frames,)`` bool: False on frames before each motion's ``first_frame``."""
        return self.row_tables()[0]


_MISSING = object()  # LibraryIndex.derived: no value yet (None is a value)


def _row_starts(entries) -> np.ndarray:
    """``(motions + 1,)`` int64 first row of each motion in the feature matrix, plus the total."""
    return np.concatenate([[0], np.cumsum([e.frames for e in entries], dtype=np.int64)]).astype(np.int64)


def cache_root() -> Path:
    """Where indexes go by default: ``$MOCAPSPHERE_CACHE``, else ``$XDG_CACHE_HOME/mocapsphere``,
    else ``~/.cache/mocapsphere``. Never inside a data folder, which may be read-only."""
    if os.environ.get("MOCAPSPHERE_CACHE"):
        return Path(os.environ["MOCAPSPHERE_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mocapsphere"


def default_index_dir(data_dir: str | Path) -> Path:
    """The cache folder for a library: its name plus a hash of its absolute path."""
    resolved = Path(data_dir).resolve()
    digest = hashlib.sha1(str(resolved).encode("utf-8")).hexdigest()[:12]
    return cache_root() / "indexes" / f"{resolved.name or 'root'}-{digest}"


def find_bvh_files(data_dir: Path, skip: Path | None = None) -> list[Path]:
    """Motion files below ``data_dir`` (BVH, AMC, ``.gz``; see :mod:`.discover`)."""
    return find_motion_files(data_dir, skip).files


def _extract(task: tuple[str, str, dict]) -> tuple[str, dict | None, dict | None, str | None]:
    """Worker: read one file, return (rel path, entry fields, {array name: (frames, k)}, error message)."""
    abs_path, rel, settings = task
    try:
        # Regular files only, never blocking, refused early when they cannot fit in memory; BVH
        # parsed and turned into features in frame blocks (clipfeatures.py: peak well under 2x the file).
        clip, sha1, info = read_motion_clip(abs_path, frame_time=frame_time_for(rel, settings),
                                            skeletons=_skeletons(settings.get("skeletons")),
                                            include_tpose=bool(settings.get("include_tpose")),
                                            asf=settings.get("asf"))
        source = source_from_clip(clip)
        arrays = compute_frame_arrays(source)
        fields = dict(path=rel, frames=clip.num_frames, frame_time=clip.frame_time,
                      skeleton=clip.skeleton, first_frame=clip.first_frame,
                      size=info.st_size, mtime_ns=info.st_mtime_ns, sha1=sha1, speeds=_speeds(source),
                      companion=_companion(abs_path, settings), **file_identity.status_fields(info))
        return rel, fields, arrays, None
    except MocapError as exc:
        return rel, None, None, str(exc)
    except MemoryError:
        return rel, None, None, f"{abs_path}: out of memory while reading it"
    except Exception as exc:  # noqa: BLE001 - unreadable file, or a reader bug: report, go on
        return rel, None, None, f"{abs_path}: {type(exc).__name__}: {exc}"


def _speeds(src) -> dict:
    """Limb and root speeds of a motion from its ``frame_arrays.FrameSource`` (feature joints only)."""
    pos = src.feature_positions[src.first_frame:]
    j = src.feature_roles.joints
    leg = (np.linalg.norm(pos[:, j["hip_left"]] - pos[:, j["knee_left"]], axis=1)
           + np.linalg.norm(pos[:, j["knee_left"]] - pos[:, j["ankle_left"]], axis=1))
    return motion_speeds(src.features[src.first_frame:], pos[:, j["root"]],
                         float(np.median(leg)) if len(leg) else 0.0, src.frame_time)


_SKELETON_CACHE: dict[str, tuple[SkeletonKind, ...]] = {}


def _skeletons(path: str | None) -> tuple[SkeletonKind, ...]:
    if not path:
        return ()
    if path not in _SKELETON_CACHE:
        _SKELETON_CACHE[path] = load_role_table(path)
    return _SKELETON_CACHE[path]


class _Lock:
    """An exclusive ``flock`` on the index folder's lock file, waited for up to ``timeout`` s."""

    def __init__(self, folder: Path, timeout: float):
        self.file = folder / LOCK
        self.timeout = timeout
        self.handle = None

    def __enter__(self):
        # Never blocks on a FIFO, never follows a symlink; a folder or FIFO there is a one-line error.
        self.handle = os.fdopen(safe_io.open_lock_file(self.file), "r+")
        deadline = time.monotonic() + self.timeout
        while True:
            try:
                fcntl.flock(self.handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return self
            except BlockingIOError:
                if time.monotonic() > deadline:
                    self.handle.close()
                    raise MocapError(f"another indexing run holds the lock for {self.timeout:.0f} s",
                                     self.file) from None
                time.sleep(0.1)

    def __exit__(self, *exc):
        fcntl.flock(self.handle, fcntl.LOCK_UN)
        self.handle.close()


def index_settings(*, frame_time: float | None = None, include_tpose: bool = False,
                   skeletons: str | Path | None = None, fps_table: str | Path | None = None,
                   asf: str | Path | None = None) -> dict:
    """The settings an index is built with (an index is reused only under equal settings)."""
    return {"feature": FEATURE_NAME, "frame_time": frame_time, "include_tpose": bool(include_tpose),
            "skeletons": str(Path(skeletons).resolve()) if skeletons else None,
            "arrays": array_signature(),
            "fps_table": read_fps_table(fps_table) if fps_table else None,
            "asf": str(Path(asf).resolve()) if asf else None}


def build_index(data_dir: str | Path, out: str | Path | None = None, *, workers: int | None = None,
                progress: Progress | None = None, frame_time: float | None = None,
                include_tpose: bool = False, skeletons: str | Path | None = None,
                lock_timeout: float = 600.0, notice: Callable[[str], None] | None = None,
                fps_table: str | Path | None = None, asf: str | Path | None = None,
                cancel=None, rehash: bool = False) -> LibraryIndex:
    """Index every BVH file below ``data_dir``, re-reading only new or changed files.

    Args:
        data_dir: the library folder (only read).
        out: the index folder; default :func:`default_index_dir`.
        workers: processes for feature extraction (default: CPU count).
        progress: called as ``progress(done, total, rel_path)`` after each file read.
        frame_time: seconds per frame for every file of this library, overriding the files'
            ``Frame Time`` (raw amc2bvh output claims 30 fps for 120 Hz data).
        include_tpose: retrieve frame 0 of dialects whose frame 0 is a synthetic T-pose.
        skeletons: a user role-table file (JSON or TOML) tried before the built-in table.
        lock_timeout: seconds to wait for another run on the same index folder.
        notice: called with a one-line message when an old-format index there is rebuilt.
        fps_table: a CSV ``file,fps`` of per-file rates (recorded in the settings; wins over
            ``frame_time``).
        asf: the ASF skeleton for AMC files whose folder does not settle it.
        cancel: an object with ``is_set()`` (a ``threading.Event``): once set, the run stops after the
            files being read and raises :class:`IndexCancelled`; nothing is written (the index in
            ``out`` is what it was). The browser sets it when it quits while a folder indexes.
        rehash: hash every file that looks unchanged (:func:`.file_identity.check`), however old its
            status; by default a file whose status settles it is not read.
    Returns:
        The new index. Files that failed are listed in ``errors``; the good ones are indexed.
    """
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise MocapError("not a folder", data_dir)
    out = Path(out) if out is not None else default_index_dir(data_dir)
    settings = index_settings(frame_time=frame_time, include_tpose=include_tpose, skeletons=skeletons,
                              fps_table=fps_table, asf=asf)
    if frame_time is not None:
        validate.number(frame_time, "frame time override", 1.0 / validate.FPS_RANGE[1],
                        1.0 / validate.FPS_RANGE[0])
    if skeletons:
        load_role_table(skeletons)  # a bad table is the caller's error, not every file's
    index_folder.prepare(out)  # never writes into a folder holding someone else's files
    with _Lock(out, lock_timeout):
        # Before anything is read: a file written after this instant is never trusted on its status
        # alone by the next run (file_identity.RACY_NS).
        run_start = time.time_ns()
        index_folder.clean_temporaries(out)  # of a run that died or failed (a full disk)
        existing, existing_motions = _load_existing(out, notice)
        previous = _load_reusable(existing, data_dir, settings)
        discovery = find_motion_files(data_dir, skip=out)
        files = discovery.files
        rels = [f.relative_to(data_dir).as_posix() for f in files]
        reuse, tasks = _split_reuse(files, rels, previous, settings, rehash=rehash, run_start=run_start,
                                    cancel=cancel)
        if tasks and not reuse:
            # Nothing of the old index is used: drop its maps now (no reference to them may remain).
            # Their verification read every page, which otherwise stayed in this process's resident set
            # for the whole build: at 4M frames with every file changed, build tree PSS 1,255 -> 681 MiB.
            previous.clear()
            existing = None
        results = _run_tasks(tasks, workers, progress, done=len(reuse), total=len(files), cancel=cancel)
        blocks: dict[str, list[np.ndarray]] = {name: [] for name in FRAME_ARRAYS}
        arrays: dict | None  # each motion's, then None once they are in `blocks`
        entries, errors = [], []
        for rel in rels:
            if rel in reuse:
                entry, arrays = reuse[rel]
            elif rel in results and results[rel][0] is not None:
                fields, arrays = results[rel]
                entry = IndexEntry(**fields, seen_ns=run_start)
            else:
                errors.append(IndexError_(rel, results[rel][1] if rel in results else "not read"))
                continue
            entries.append(entry)
            for name in FRAME_ARRAYS:
                blocks[name].append(np.asarray(arrays[name], dtype=np.float32))
        if errors and not entries and existing_motions:
            raise IndexKept(f"all {len(errors)} files failed; the previous index of {existing_motions} "
                            f"motions is kept unchanged", out, errors=errors)
        if (existing is not None and len(reuse) == len(entries)
                and (entries == existing.entries
                     or [_content(e) for e in entries] == [_content(e) for e in existing.entries])
                and errors == existing.errors and existing.settings == settings
                and all(layout.has_layout(n, cast(_StoredArray, a).data)  # loaded: every array is stored
                        for n, a in existing._arrays.items())):
            # No motion changed: writing the arrays again would only need room for a second copy (a
            # full disk). Files nobody names (a run that died after its manifest was in place) still go.
            keep = {MANIFEST, LOCK, *existing.array_files()}
            del blocks, reuse, previous
            if entries != existing.entries or existing.rate_notes is None:
                # Only what the files' status records (hashed this run), or the frame-rate notes of an
                # index written before they were recorded: the same arrays under a new manifest.
                try:
                    _write_manifest(out, _array_records(existing), data_dir=existing.data_dir, entries=entries,
                                    errors=errors, settings=settings, skipped=discovery.records(),
                                    rate_notes=library_rate_contradictions(existing))
                    return load_index(out)
                except OSError:
                    pass  # (a full disk): the old manifest stays, and the next run tries again
            for stale in _stale_names(out, keep):
                index_folder.remove_quietly(stale)
            return existing  # loaded and verified above: reading the manifest again cost 1.2 s at 4M
        _check_cancel(cancel)  # the last point before anything is written
        # From here only `blocks` holds the per-motion arrays, and the writer drops each block once it
        # is on disk: the frame arrays are never in memory twice (stacking them first, then saving,
        # put the 4M build's peak at 1,191 MiB RSS; see layout.save_blocks).
        results.clear()
        reuse.clear()
        previous.clear()
        existing = arrays = None  # (arrays: the last motion's, when any)
        # Found once per write (every file against its pose neighbours: 2.1 s at 7,840 files) and
        # recorded: the CLI's summary and the browser print them after every run and every open.
        rate_notes = entries_rate_check(entries, blocks["features"])
        _write_files(out, {name: (blocks.pop(name), len(FRAME_ARRAYS[name].columns)) for name in FRAME_ARRAYS},
                     data_dir=data_dir.resolve(), entries=entries, errors=errors, settings=settings,
                     skipped=discovery.records(), rate_notes=rate_notes)
        del blocks
        heap.release_freed_memory()  # the blocks' pages, before the reload maps the files (heap.py)
    return load_index(out)


def _split_reuse(files, rels, previous: dict, settings: dict, *, rehash: bool, run_start: int, cancel
                 ) -> tuple[dict[str, tuple[IndexEntry, dict]], list[tuple[str, str, dict]]]:
    """``(reuse, tasks)``: the files whose entry in ``previous`` still holds (rel -> (entry, arrays)),
    by :func:`.file_identity.check` and their ``.asf``; a task to read for every other file."""
    reuse: dict[str, tuple[IndexEntry, dict]] = {}
    asf_seen: dict = {}  # _companion's records of this run
    tasks = []
    for path, rel in zip(files, rels):  # loop over files: what can be reused (stat, maybe hash)
        _check_cancel(cancel)
        old = previous.get(rel)
        if old is not None:
            verdict, info = file_identity.check(path, old[0], rehash=rehash)
            if verdict != file_identity.CHANGED and _companion(path, settings, asf_seen) == old[0].companion:
                reuse[rel] = (old[0] if verdict == file_identity.SAME else _rehashed(old[0], info, run_start),
                              old[1])
                continue
        tasks.append((str(path), rel, settings))
    return reuse, tasks


#: Files per task batch sent to a worker. A worker holds its batch's results until the batch is done,
#: and files go largest first: at 4M frames, batches of len(tasks) // 16 = 490 files grew each worker
#: to 280 MiB (one to 713) and the tree to 1.1 GiB; batches of 8 keep workers at ~41 MiB, and the
#: build took 38 s instead of 42 s (the parent is fed evenly).
CHUNK_TASKS = 8


def _run_tasks(tasks, workers, progress, done, total, cancel=None) -> dict[str, tuple]:
    """Extract frame arrays for ``tasks`` in worker processes; returns rel -> (fields, arrays) or
    rel -> (None, error message). ``cancel``: :func:`build_index`'s."""
    results: dict[str, tuple] = {}
    workers = max(1, workers or os.cpu_count() or 1)

    def record(item):
        nonlocal done
        rel, fields, arrays, error = item
        results[rel] = (fields, arrays) if error is None else (None, error)
        done += 1
        if progress is not None:
            progress(done, total, rel)
        _check_cancel(cancel)

    if workers == 1 or len(tasks) <= 1:
        for task in tasks:
            record(_extract(task))
        return results
    # Forked workers start in milliseconds; large files first keep both cores busy to the end.
    tasks = sorted(tasks, key=lambda t: -_size(t[0]))
    with ProcessPoolExecutor(workers, mp_context=get_context("fork")) as pool:
        # A cancel (or Ctrl-C) raised in `record` closes the map's iterator, which cancels the batches
        # not started; the pool then waits only for the ones being read.
        for item in pool.map(_extract, tasks, chunksize=max(1, min(CHUNK_TASKS, len(tasks) // (workers * 8)))):
            record(item)
    return results


def _check_cancel(cancel) -> None:
    if cancel is not None and cancel.is_set():
        raise IndexCancelled("indexing cancelled; nothing written")


def _companion(path, settings: dict, seen: dict | None = None) -> dict | None:
    """``{path, size, mtime_ns, sha1}`` of the ``.asf`` an AMC file is read with (None for other files,
    or when none is found: reading the motion then fails and says why). ``seen``: one index run's
    records by (path, size, mtime), so a skeleton shared by many trials is hashed once per run."""
    name = str(path).lower()
    if not name.endswith((".amc", ".amc.gz")):
        return None
    try:
        asf = find_asf(path, settings.get("asf"))
        info = asf.stat()
    except (MocapError, OSError):
        return None
    key = (str(asf.resolve()), info.st_size, info.st_mtime_ns)
    if seen is not None and key in seen:
        return seen[key]
    record = {"path": key[0], "size": key[1], "mtime_ns": key[2], "sha1": file_identity.sha1_file(asf) or "0" * 40}
    if seen is not None:
        seen[key] = record
    return record


def _content(entry: IndexEntry) -> IndexEntry:
    """``entry`` without the fields that only record its file's status (:mod:`.file_identity`):
    equal for two records of the same motion data."""
    return replace(entry, ctime_ns=None, inode=None, seen_ns=None)


def _rehashed(entry: IndexEntry, info, run_start: int) -> IndexEntry:
    """``entry`` of a file just hashed unchanged, with its status now (so the next run need not hash
    it), unless its status was already trusted (``--rehash``: nothing to record) or even the new one
    would not be (a file modified moments before this run): then the entry as it was, and in the
    second case the next run hashes it again."""
    if file_identity.trusted(entry, info):
        return entry
    fresh = replace(entry, ctime_ns=int(info.st_ctime_ns), inode=int(info.st_ino), seen_ns=run_start)
    return fresh if file_identity.trusted(fresh, info) else entry


def _array_records(index: LibraryIndex) -> dict[str, dict]:
    """The manifest's ``arrays`` of a loaded index whose settings are this build's."""
    records = {}
    for name, stored in index._arrays.items():
        if not isinstance(stored, _StoredArray):
            raise MocapError(f"frame array '{name}' is not stored in an index folder", index.path)
        records[name] = _array_record(name, stored.path.name, list(stored.data.shape), stored.sha256)
    return records


def _array_record(name: str, file: str, shape: list[int], sha256: str) -> dict:
    """One entry of the manifest's ``arrays``: the file, its shape and checksum, and the spec's version
    and columns (``frame_arrays.FRAME_ARRAYS``; None for an array no spec names)."""
    spec = FRAME_ARRAYS.get(name)
    return {"file": file, "shape": shape, "sha256": sha256, "version": spec.version if spec else None,
            "columns": list(spec.columns) if spec else None}


def _size(path: str) -> int:
    try:
        return os.stat(path).st_size
    except OSError:
        return 0


class IndexCancelled(MocapError):
    """A run stopped by its ``cancel`` (:func:`build_index`) before writing anything."""


class IndexKept(MocapError):
    """A run in which every file failed: the previous non-empty index was not replaced.
    ``errors`` lists the files' failures."""

    def __init__(self, reason, path=None, line=None, errors=()):
        super().__init__(reason, path, line)
        self.errors = list(errors)


def _load_existing(out: Path, notice=None) -> tuple[LibraryIndex | None, int]:
    """The index already in ``out`` (None when missing, corrupt or of an older format: then it is
    rebuilt) and how many motions it holds (also for an older format, which must not be lost)."""
    try:
        old = load_index(out, mmap=True)
    except OldIndexFormat as exc:
        if notice is not None:
            notice(f"{exc.path}: index format v{exc.version}; rebuilding it as format v{INDEX_VERSION}")
        motions = exc.manifest.get("motions")
        return None, len(motions) if isinstance(motions, list) else 0
    except MocapError:
        return None, 0  # missing or corrupt: rebuild from scratch
    return old, len(old.entries)


def _load_reusable(old: LibraryIndex | None, data_dir: Path, settings: dict) -> dict[str, tuple[IndexEntry, dict]]:
    """Entries of the existing index that may be reused (same settings, arrays and library), else {}.
    Every array is verified here (a corrupt one means: read every file again)."""
    if old is None or old.settings != settings or old.data_dir != data_dir.resolve():
        return {}
    try:
        arrays = {name: old.array(name) for name in FRAME_ARRAYS}
    except MocapError:
        return {}  # corrupt: rebuild from scratch
    return {e.path: (e, {name: a[old.starts[i]:old.starts[i + 1]] for name, a in arrays.items()})
            for i, e in enumerate(old.entries)}


def _fsync_write(path: Path, write: Callable) -> None:
    with open(path, "wb") as handle:
        write(handle)
        handle.flush()
        os.fsync(handle.fileno())


def _stale_names(out: Path, keep: set[str]) -> list[Path]:
    """Files of this folder that no manifest names: older arrays (any ``name-<hex>.npy``), v1
    leftovers, and temporary files of runs killed mid-write. The caller holds the lock."""
    pattern = re.compile(r"^[a-z][a-z0-9_]*-[0-9a-f]{8,}\.npy(\..*)?$|^" + re.escape(MANIFEST) + r"\..*\.tmp$|.*\.tmp$")
    return [p for p in out.iterdir() if p.name not in keep and pattern.match(p.name) and p.is_file()]


def write_index(index: LibraryIndex, out: Path) -> None:
    """Write atomically: every frame array under a new name, then the manifest naming them replaces
    the old one. A failure at any step removes what this write made before raising; a full disk
    is refused before the first byte when the free space is known to be too small."""
    arrays = {name: ([index.array(name)], int(index.array(name).shape[1])) for name in index.array_names}
    _write_files(out, arrays, data_dir=index.data_dir, entries=index.entries, errors=index.errors,
                 settings=index.settings, skipped=index.skipped, rate_notes=index.rate_notes)


def _write_files(out: Path, arrays: dict[str, tuple[list[np.ndarray], int]], *, data_dir: Path, entries,
                 errors, settings: dict, skipped,
                 rate_notes: list[dict] | Callable[[], list[dict]] | None = None) -> None:
    """:func:`write_index` of frame arrays given as ``name -> (per-motion (frames, width) blocks,
    width)``, in motion order; each list is consumed as its file is written (layout.save_blocks).
    ``rate_notes``: the manifest's frame-rate notes, or a function giving them, called once the
    arrays are written (``framerate.entries_rate_check``)."""
    run = uuid.uuid4().hex[:12]
    rows = {name: sum(len(b) for b in blocks) for name, (blocks, _) in arrays.items()}
    needed = sum(4 * rows[name] * width + 128 for name, (_, width) in arrays.items()) \
        + 512 * (len(entries) + len(errors) + 8)
    made: list[Path] = []
    try:
        out.mkdir(parents=True, exist_ok=True)  # callers other than build_index (shards) rely on it
        index_folder.ensure_space(out, needed)
        written = _write_arrays(out, run, arrays, rows, made)
        if callable(rate_notes):
            heap.release_freed_memory()  # the consumed blocks' pages first: the search's blocks add to them
            rate_notes = rate_notes()
        _write_manifest(out, written, data_dir=data_dir, entries=entries, errors=errors, settings=settings,
                        skipped=skipped, rate_notes=rate_notes)
    except OSError as exc:
        # The old manifest still names the old arrays: drop what this write made, keep those.
        named = _named_files(out / MANIFEST)
        for path in made:
            if path.name not in named:
                index_folder.remove_quietly(path)
        raise index_folder.write_failure(exc, out, needed) from None
    except MocapError as exc:  # from ensure_space, before anything was written
        raise MocapError(f"{exc.reason}; the previous index is unchanged", exc.path) from None


def _named_files(manifest: Path) -> set[str]:
    """The array files the manifest on disk names (empty when unreadable)."""
    try:
        arrays = safe_io.load_json(manifest, "manifest", safe_io.MANIFEST_LIMIT).get("arrays")
        return {a["file"] for a in arrays.values() if isinstance(a.get("file"), str)}
    except (MocapError, AttributeError, TypeError, KeyError):
        return set()


def _write_arrays(out: Path, run: str, arrays: dict, rows: dict, made: list) -> dict[str, dict]:
    """Each frame array as ``<name>-<run>.npy`` (atomically); returns the manifest's ``arrays``."""
    written: dict[str, dict] = {}
    for name in list(arrays):
        blocks, width = arrays.pop(name)  # the lists are consumed: no reference stays here
        file = f"{name}-{run}.npy"
        made.append(out / file)
        digest: list[str] = []
        _atomic_write(out / file, lambda h, b=blocks, n=name, w=width: digest.append(layout.save_blocks(h, n, b, w)))
        del blocks
        written[name] = _array_record(name, file, [rows[name], width], digest[0])
    return written


def _write_manifest(out: Path, arrays: dict[str, dict], *, data_dir: Path, entries, errors, settings: dict,
                    skipped, rate_notes: list[dict] | None = None) -> None:
    """The manifest naming ``arrays`` replaces the old one (atomically); then files nobody names go."""
    body = {
        "format": INDEX_FORMAT,
        "version": INDEX_VERSION,
        "data_dir": str(data_dir),
        "settings": settings,
        "arrays": arrays,
        "motions": [asdict(e) for e in entries],
        "errors": [asdict(e) for e in errors],
        "skipped": skipped,
        "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    if rate_notes is not None:
        body["rate_contradictions"] = rate_notes
    text = json.dumps(body, indent=1)
    manifest = {"manifest_sha256": hashlib.sha256(text.encode()).hexdigest(), **body}
    _atomic_write(out / MANIFEST, lambda h: h.write(json.dumps(manifest, indent=1).encode()),
                  tmp_name=MANIFEST + f".{uuid.uuid4().hex[:8]}.tmp")
    _fsync_dir(out)
    for stale in _stale_names(out, {MANIFEST, LOCK, *(a["file"] for a in arrays.values())}):
        index_folder.remove_quietly(stale)


def _atomic_write(final: Path, write: Callable, tmp_name: str | None = None) -> None:
    """``write(handle)`` into a temporary file beside ``final``, fsync, rename over ``final``; the
    temporary file never survives a failure (a kill is cleaned up by the next run)."""
    tmp = final.with_name(tmp_name or final.name + ".tmp")
    try:
        _fsync_write(tmp, write)
        os.replace(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _sha256_array(array: np.ndarray) -> str:
    if array.size == 0:  # memoryview cannot cast an empty (0, 24) view
        return hashlib.sha256(b"").hexdigest()
    digest = hashlib.sha256()
    for chunk in layout.row_major_chunks(array):  # row-major bytes whatever the layout
        digest.update(chunk)
    return digest.hexdigest()


class OldIndexFormat(MocapError):
    """An index of an older format: :func:`open_index` and :func:`build_index` rebuild it.
    ``version``: the format it has; ``manifest``: its parsed manifest."""

    path: str  # always set: the manifest's

    def __init__(self, manifest_path: Path, version, manifest: dict):
        super().__init__(f"index format v{version} (this build reads v{INDEX_VERSION}): rebuild it with "
                         f"`mocapsphere index`", manifest_path)
        self.version, self.manifest = version, manifest


def load_index(path: str | Path, *, mmap: bool = True, verify: bool = True) -> LibraryIndex:
    """Load an index folder (or a library folder, meaning its default index).

    Args:
        mmap: memory-map the frame arrays instead of reading them.
        verify: check each array's checksum: ``features`` now, every other array on first use.
    Raises:
        OldIndexFormat: an index of format v1 (:func:`open_index` rebuilds it).
        MocapError: missing, from another version, truncated or corrupt (never half-used).
    """
    try:
        return _load_index(path, mmap=mmap, verify=verify)
    except _Superseded:
        # A writer replaced the manifest and removed the arrays we were about to open between our
        # two reads: the new manifest names complete new arrays, so read again (once).
        return _load_index(path, mmap=mmap, verify=verify)


def open_index(path: str | Path, *, notice: Callable[[str], None] | None = None, **kwargs) -> LibraryIndex:
    """:func:`load_index`, except that an index of an older format is rebuilt first (same library,
    same settings), with one line to ``notice``. What the CLI and the app use. A sharded index
    (``distributed.shards``: a folder holding ``catalogue.json``) is loaded whole, in this process."""
    if (Path(path) / "catalogue.json").is_file():
        from .distributed.shards import load_sharded  # lazy: shards builds on this module

        return load_sharded(path, **kwargs)
    try:
        index = load_index(path, **kwargs)
    except OldIndexFormat as exc:
        old = exc.manifest
        folder = Path(exc.path).parent
        settings = old.get("settings") or {}
        data_dir = old.get("data_dir")
        if not isinstance(data_dir, str) or not Path(data_dir).is_dir():
            raise MocapError(f"index format v{exc.version} of a library that is gone ({data_dir}): "
                             f"run `mocapsphere index DATA_DIR`", exc.path) from None
        if notice is not None:
            notice(f"{exc.path}: index format v{exc.version}; rebuilding it as format v{INDEX_VERSION}")
        _rebuild(data_dir, folder, settings)
        return load_index(folder, **kwargs)
    want, have = array_signature(), index.settings.get("arrays") or {}
    names = sorted(n for n in set(want) | set(have) if want.get(n) != have.get(n))
    if not names or index.path is None or index.settings.get("fps_table") or not Path(index.data_dir).is_dir():
        return index  # up to date, or not rebuildable here: a method needing a new array says so
    if notice is not None:
        notice(f"{index.path}: built without the current frame arrays ({', '.join(names)}); rebuilding them")
    _rebuild(index.data_dir, index.path, index.settings, asf=index.settings.get("asf"), notice=notice)
    return load_index(index.path, **kwargs)


def _rebuild(data_dir, folder, settings: dict, **kwargs) -> None:
    """:func:`build_index` of ``data_dir`` into ``folder`` with an index's recorded ``settings``."""
    build_index(data_dir, folder, frame_time=settings.get("frame_time"),
                include_tpose=bool(settings.get("include_tpose")), skeletons=settings.get("skeletons"), **kwargs)


class _Superseded(Exception):
    """The manifest read no longer names an existing array file: newer ones have replaced it."""


def _load_index(path: str | Path, *, mmap: bool, verify: bool) -> LibraryIndex:
    folder = Path(path)
    if not (folder / MANIFEST).exists() and folder.is_dir() and find_bvh_files(folder)[:1]:
        folder = default_index_dir(folder)
    manifest_path = folder / MANIFEST
    try:
        raw, _ = safe_io.read_bytes(manifest_path, "manifest", safe_io.MANIFEST_LIMIT)
    except MocapError as exc:
        if os.path.lexists(manifest_path):
            raise MocapError(f"{exc.reason}: rebuild the index", manifest_path) from None
        raise MocapError("no index here (run `mocapsphere index DATA_DIR` first)", manifest_path) from None
    try:
        manifest = safe_io.parse_json(raw, manifest_path)
    except MocapError as exc:
        raise MocapError(f"corrupt manifest ({exc.reason}): rebuild the index", manifest_path) from None
    try:
        if not isinstance(manifest, dict):
            raise TypeError("manifest is not a JSON object")
        body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
        if manifest.get("format") != INDEX_FORMAT:
            raise MocapError("not a MocapSphere index", manifest_path)
        if hashlib.sha256(json.dumps(body, indent=1).encode()).hexdigest() != manifest["manifest_sha256"]:
            raise MocapError("manifest checksum mismatch (corrupt index): rebuild it", manifest_path)
        if isinstance(manifest.get("version"), int) and manifest["version"] < INDEX_VERSION:
            raise OldIndexFormat(manifest_path, manifest["version"], manifest)
        if manifest.get("version") != INDEX_VERSION:
            raise MocapError(f"index version {validate.short(manifest.get('version'))} (this build reads "
                             f"{INDEX_VERSION}): rebuild it", manifest_path)
        # A checksum proves integrity, not validity: every field's type and range.
        validate.manifest(manifest, manifest_path, motion_fields=_fields(IndexEntry),
                          error_fields=_fields(IndexError_), feature_dim=FEATURE_DIM, array_file=ARRAY_FILE)
        entries = [IndexEntry(**m) for m in manifest["motions"]]
        errors = [IndexError_(**e) for e in manifest["errors"]]
        specs = {name: (folder / a["file"], tuple(a["shape"]), a["sha256"]) for name, a in manifest["arrays"].items()}
        if "features" not in specs:
            raise KeyError("features")
    except (ValueError, KeyError, TypeError) as exc:
        raise MocapError(f"corrupt manifest ({type(exc).__name__}): rebuild the index", manifest_path) from None
    starts = _row_starts(entries)
    arrays = {}
    for name, (file, shape, sha) in specs.items():
        if not file.exists() and _read_or_none(folder / MANIFEST) != raw:
            raise _Superseded()
        if file.parent != folder or not re.fullmatch(ARRAY_FILE, file.name):
            raise MocapError(f"manifest names an odd array file {file.name!r}: rebuild the index", manifest_path)
        try:
            data = safe_io.load_npy(file, mmap=mmap, what=f"frame array '{name}'")
        except MocapError as exc:  # a FIFO, a device, a broken symlink...
            raise MocapError(f"{exc.reason}: rebuild the index", file) from None
        except (OSError, ValueError, EOFError) as exc:  # EOFError: an empty (truncated) file
            raise MocapError(f"cannot read frame array '{name}' ({safe_io.os_reason(exc)}): rebuild the index",
                             file) from None
        if data.shape != shape or data.dtype != np.float32 or len(shape) != 2 or shape[0] != int(starts[-1]):
            raise MocapError(f"frame array '{name}' is {data.shape} {data.dtype}, manifest says {shape} "
                             f"({int(starts[-1])} frames)", file)
        if name == "features" and shape[1] != FEATURE_DIM:
            raise MocapError(f"feature matrix has {shape[1]} columns, expected {FEATURE_DIM}", file)
        arrays[name] = _StoredArray(name, file, data, sha, verify)
    index = LibraryIndex(Path(manifest["data_dir"]), folder, entries, arrays, starts, errors,
                         manifest["settings"], manifest.get("skipped", []), manifest.get("rate_contradictions"))
    index.array("features")  # verified now: every method reads it
    return index


def _read_or_none(path: Path) -> bytearray | None:
    try:
        return safe_io.read_bytes(path, "manifest", safe_io.MANIFEST_LIMIT)[0]
    except MocapError:
        return None


def _fields(cls) -> tuple[str, ...]:
    from dataclasses import fields

    return tuple(f.name for f in fields(cls))


def stale_entries(index: LibraryIndex) -> list[str]:
    """Paths of entries whose file is gone or changed (size or mtime) since indexing."""
    stale = []
    for entry in index.entries:
        try:
            info = (index.data_dir / entry.path).stat()
        except OSError:
            stale.append(entry.path)
            continue
        if info.st_size != entry.size or info.st_mtime_ns != entry.mtime_ns:
            stale.append(entry.path)
    return stale


def index_from_features(blocks: Iterable[tuple[str, np.ndarray, float, int]], data_dir: str | Path = ".",
                        skeleton: str = "synthetic", arrays: dict[str, Iterable[np.ndarray]] | None = None
                        ) -> LibraryIndex:
    """An in-memory index from ``(path, (frames, 24) features, frame_time, first_frame)`` tuples
    (tests, benchmarks and clips outside any library).

    ``arrays``: further frame arrays, ``{name: [(frames, k) per block]}`` (e.g. ``channels``); a
    method asking for an array the index lacks gets a MocapError naming it.
    """
    entries, mats = [], []
    for path, feats, frame_time, first in blocks:
        feats = np.asarray(feats, dtype=np.float32)
        entries.append(IndexEntry(path, len(feats), float(frame_time), skeleton, int(first), 0, 0, ""))
        mats.append(feats)
    stacked = {"features": layout.stack("features", mats, FEATURE_DIM)}
    for name, parts in (arrays or {}).items():
        parts = [np.asarray(p, dtype=np.float32) for p in parts]
        if [len(p) for p in parts] != [len(m) for m in mats]:
            raise MocapError(f"frame array '{name}' blocks have {[len(p) for p in parts]} frames, the "
                             f"features {[len(m) for m in mats]}")
        width = len(FRAME_ARRAYS[name].columns) if name in FRAME_ARRAYS else (parts[0].shape[1] if parts else 0)
        stacked[name] = layout.stack(name, parts, width)
    return LibraryIndex(Path(data_dir).resolve(), None, entries, stacked, _row_starts(entries))


def index_from_motions(motions: Iterable[tuple[str, Motion]], data_dir: str | Path = ".") -> LibraryIndex:
    """An in-memory index of already loaded ``motion.Motion`` objects ``(path, motion)``, with every
    registered frame array computed as the indexer does (tests and benchmarks on real files)."""
    from .frame_arrays import compute_frame_arrays, source_from_motion

    motions = list(motions)
    arrays = [compute_frame_arrays(source_from_motion(m)) for _, m in motions]
    blocks = [(p, m.features, m.frame_time, m.first_frame) for p, m in motions]
    skeleton = motions[0][1].roles.kind if motions else "synthetic"
    return index_from_features(blocks, data_dir, skeleton,
                               arrays={n: [a[n] for a in arrays] for n in FRAME_ARRAYS if n != "features"})
