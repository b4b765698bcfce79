"""A library on disk: a JSON manifest plus one ``(total_frames, 24)`` float32 feature matrix.

Layout of an index folder::

    manifest.json          format, version, settings, per-motion rows, errors, checksums
    features-<id>.npy      all motions' features stacked; motion i is rows starts[i]:starts[i+1]
    index.lock             held while a run writes (two runs on one folder take turns)
    MOCAPSPHERE-INDEX      marks the folder as an index: no run writes into a folder without it
                           unless the folder is new or empty (see index_folder.py)

Writes are atomic: a new feature file under a fresh name is written and fsynced, then the
manifest that names it replaces the old one by ``os.replace``. A crash at any point leaves the
previous manifest and the feature file it names intact. Loading verifies version and checksums
and never unpickles. Re-running reuses every motion whose size, mtime and SHA-1 are unchanged.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import time
import uuid
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from . import index_folder, safe_io, validate
from .bvh import BINARY_REASON
from .clipfeatures import MEMORY_FACTOR, features_from_bytes
from .errors import MocapError
from .features import FEATURE_DIM
from .skeletons import SkeletonKind, load_role_table

INDEX_FORMAT = "mocapsphere-index"
INDEX_VERSION = 1
FEATURE_NAME = "paper-limbs-24"  # what the columns mean: 8 unit limb vectors in the body frame
MANIFEST = "manifest.json"
LOCK = "index.lock"
BVH_SUFFIXES = (".bvh",)
FEATURES_PATTERN = r"features-[0-9a-f]{1,64}\.npy"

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
    """

    path: str
    frames: int
    frame_time: float
    skeleton: str
    first_frame: int
    size: int
    mtime_ns: int
    sha1: str

    @property
    def duration(self) -> float:
        return self.frames * self.frame_time


@dataclass
class IndexError_:
    """A file that could not be indexed, with the reader's message (``path:line: reason``)."""

    path: str
    error: str


@dataclass
class LibraryIndex:
    """A loaded index.

    Attributes:
        data_dir: the library folder the entries' paths are relative to.
        path: the index folder.
        entries: indexed motions, sorted by path.
        features: ``(total_frames, 24)`` float32 (memory-mapped when loaded from disk).
        starts: ``(motions + 1,)`` int64 row offsets; row ``starts[i] + f`` is frame ``f`` of motion ``i``.
        errors: files that failed, with their messages.
        settings: the options it was built with.
    """

    data_dir: Path
    path: Path | None
    entries: list[IndexEntry]
    features: np.ndarray
    starts: np.ndarray
    errors: list[IndexError_] = field(default_factory=list)
    settings: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def total_frames(self) -> int:
        return int(self.starts[-1])

    def motion_features(self, i: int) -> np.ndarray:
        """``(frames, 24)`` features of motion ``i``."""
        return self.features[self.starts[i]:self.starts[i + 1]]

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

    def retrieval_mask(self) -> np.ndarray:
        """``(total_frames,)`` bool: False on frames before each motion's ``first_frame``."""
        mask = np.ones(self.total_frames, dtype=bool)
        for entry, start in zip(self.entries, self.starts[:-1]):
            mask[start:start + entry.first_frame] = False
        return mask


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
    """BVH files below ``data_dir`` (recursive, sorted, hidden folders and ``skip`` left out)."""
    found = []
    skip = skip.resolve() if skip is not None else None
    for folder, dirs, files in os.walk(data_dir, followlinks=False):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")
                         and (skip is None or Path(folder, d).resolve() != skip))
        found.extend(Path(folder, f) for f in files if f.lower().endswith(BVH_SUFFIXES))
    return sorted(found)


def _extract(task: tuple[str, str, dict]) -> tuple[str, dict | None, np.ndarray | None, str | None]:
    """Worker: read one file, return (rel path, entry fields, features, error message)."""
    abs_path, rel, settings = task
    try:
        # Regular files only, never blocking, refused early when they cannot fit in memory; parsed
        # and turned into features in frame blocks (clipfeatures.py: peak ~1.2x the file's size).
        raw, info = safe_io.read_bytes(abs_path, "BVH file", memory_factor=MEMORY_FACTOR,
                                       reject_nul=BINARY_REASON)
        sha1 = hashlib.sha1(raw).hexdigest()
        clip = features_from_bytes(raw, abs_path, frame_time=settings.get("frame_time"),
                                   skeletons=_skeletons(settings.get("skeletons")),
                                   include_tpose=bool(settings.get("include_tpose")))
        fields = dict(path=rel, frames=clip.num_frames, frame_time=clip.frame_time,
                      skeleton=clip.skeleton, first_frame=clip.first_frame,
                      size=info.st_size, mtime_ns=info.st_mtime_ns, sha1=sha1)
        return rel, fields, clip.features, None
    except MocapError as exc:
        return rel, None, None, str(exc)
    except MemoryError:
        return rel, None, None, f"{abs_path}: out of memory while reading it"
    except Exception as exc:  # noqa: BLE001 - unreadable file, or a reader bug: report, go on
        return rel, None, None, f"{abs_path}: {type(exc).__name__}: {exc}"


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


def build_index(data_dir: str | Path, out: str | Path | None = None, *, workers: int | None = None,
                progress: Progress | None = None, frame_time: float | None = None,
                include_tpose: bool = False, skeletons: str | Path | None = None,
                lock_timeout: float = 600.0) -> LibraryIndex:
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
    Returns:
        The new index. Files that failed are listed in ``errors``; the good ones are indexed.
    """
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise MocapError("not a folder", data_dir)
    out = Path(out) if out is not None else default_index_dir(data_dir)
    settings = {"feature": FEATURE_NAME, "frame_time": frame_time, "include_tpose": bool(include_tpose),
                "skeletons": str(Path(skeletons).resolve()) if skeletons else None}
    if frame_time is not None:
        validate.number(frame_time, "frame time override", 1.0 / validate.FPS_RANGE[1],
                        1.0 / validate.FPS_RANGE[0])
    if skeletons:
        load_role_table(skeletons)  # a bad table is the caller's error, not every file's
    index_folder.prepare(out)  # never writes into a folder holding someone else's files
    with _Lock(out, lock_timeout):
        index_folder.clean_temporaries(out)  # of a run that died or failed (a full disk)
        existing = _load_existing(out)
        previous = _load_reusable(existing, data_dir, settings)
        files = find_bvh_files(data_dir, skip=out)
        rels = [f.relative_to(data_dir).as_posix() for f in files]
        reuse: dict[str, tuple[IndexEntry, np.ndarray]] = {}
        tasks = []
        for path, rel in zip(files, rels):
            old = previous.get(rel)
            if old is not None:
                try:
                    info = path.stat()
                except OSError:
                    info = None
                if (info is not None and info.st_size == old[0].size and info.st_mtime_ns == old[0].mtime_ns
                        and _sha1_file(path) == old[0].sha1):
                    reuse[rel] = old
                    continue
            tasks.append((str(path), rel, settings))
        results = _run_tasks(tasks, workers, progress, done=len(reuse), total=len(files))
        entries, blocks, errors = [], [], []
        for rel in rels:
            if rel in reuse:
                entry, feats = reuse[rel]
            elif rel in results and results[rel][0] is not None:
                fields, feats = results[rel]
                entry = IndexEntry(**fields)
            else:
                errors.append(IndexError_(rel, results[rel][1] if rel in results else "not read"))
                continue
            entries.append(entry)
            blocks.append(np.asarray(feats, dtype=np.float32))
        if errors and not entries and existing is not None and len(existing.entries):
            raise IndexKept(f"all {len(errors)} files failed; the previous index of {len(existing.entries)} "
                            f"motions is kept unchanged", out, errors=errors)
        if (existing is not None and len(reuse) == len(entries) and entries == existing.entries
                and errors == existing.errors and existing.settings == settings):
            # Nothing changed: writing again would only need room for a second copy (a full disk).
            # Matrices nobody names (a run that died after its manifest was in place) still go.
            del blocks, reuse, previous, existing
            _remove_unnamed(out, _named_features(out / MANIFEST))
            return load_index(out)
        features = np.concatenate(blocks) if blocks else np.empty((0, FEATURE_DIM), np.float32)
        starts = _row_starts(entries)
        index = LibraryIndex(data_dir.resolve(), out, entries, features, starts, errors, settings)
        write_index(index, out)
        # Free the in-memory matrix and its blocks before the reload maps the file: at 4M frames each
        # copy is 384 MB, and keeping them alive put the build's peak RSS at 1.2 GB (bench_scale.py).
        del index, features, blocks, results, reuse, previous
    return load_index(out)


def _run_tasks(tasks, workers, progress, done, total) -> dict[str, tuple]:
    """Extract features for ``tasks`` in worker processes; returns rel -> (fields, features) or
    rel -> (None, error message)."""
    results: dict[str, tuple] = {}
    workers = max(1, workers or os.cpu_count() or 1)

    def record(item):
        nonlocal done
        rel, fields, feats, error = item
        results[rel] = (fields, feats) if error is None else (None, error)
        done += 1
        if progress is not None:
            progress(done, total, rel)

    if workers == 1 or len(tasks) <= 1:
        for task in tasks:
            record(_extract(task))
        return results
    # Forked workers start in milliseconds; large files first keep both cores busy to the end.
    tasks = sorted(tasks, key=lambda t: -_size(t[0]))
    with ProcessPoolExecutor(workers, mp_context=get_context("fork")) as pool:
        for item in pool.map(_extract, tasks, chunksize=max(1, len(tasks) // (workers * 8))):
            record(item)
    return results


def _sha1_file(path: Path) -> str | None:
    """Content hash of a file about to be reused: a rewrite within one mtime tick, or one whose
    mtime was put back, keeps size and mtime but not the hash (hashing costs far less than parsing)."""
    digest = hashlib.sha1()
    try:
        fd, _ = safe_io.open_regular(path)
    except MocapError:
        return None
    try:
        with os.fdopen(fd, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    except OSError:
        return None
    return digest.hexdigest()


def _size(path: str) -> int:
    try:
        return os.stat(path).st_size
    except OSError:
        return 0


class IndexKept(MocapError):
    """A run in which every file failed: the previous non-empty index was not replaced.
    ``errors`` lists the files' failures."""

    def __init__(self, reason, path=None, line=None, errors=()):
        super().__init__(reason, path, line)
        self.errors = list(errors)


def _load_existing(out: Path) -> LibraryIndex | None:
    """The index already in ``out``, or None when missing or corrupt (then it is rebuilt)."""
    try:
        return load_index(out, mmap=True)
    except MocapError:
        return None


def _load_reusable(old: LibraryIndex | None, data_dir: Path,
                   settings: dict) -> dict[str, tuple[IndexEntry, np.ndarray]]:
    """Entries of the existing index that may be reused (same settings and library), else {}."""
    if old is None:
        return {}
    if old.settings != settings or old.data_dir != data_dir.resolve():
        return {}
    return {e.path: (e, old.motion_features(i)) for i, e in enumerate(old.entries)}


def _fsync_write(path: Path, write: Callable) -> None:
    with open(path, "wb") as handle:
        write(handle)
        handle.flush()
        os.fsync(handle.fileno())


def write_index(index: LibraryIndex, out: Path) -> None:
    """Write atomically: features under a new name, then the manifest naming it replaces the old."""
    name = f"features-{uuid.uuid4().hex[:12]}.npy"
    features = np.ascontiguousarray(index.features, dtype=np.float32)
    body = {
        "format": INDEX_FORMAT,
        "version": INDEX_VERSION,
        "data_dir": str(index.data_dir),
        "settings": index.settings,
        "features_file": name,
        "features_shape": list(features.shape),
        "features_sha256": _sha256_array(features),
        "motions": [asdict(e) for e in index.entries],
        "errors": [asdict(e) for e in index.errors],
        "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    text = json.dumps(body, indent=1)
    manifest = {"manifest_sha256": hashlib.sha256(text.encode()).hexdigest(), **body}
    manifest_bytes = json.dumps(manifest, indent=1).encode()
    needed = features.nbytes + 128 + 2 * len(manifest_bytes)
    tmp_features = out / (name + ".tmp")
    tmp_manifest = out / (MANIFEST + f".{uuid.uuid4().hex[:8]}.tmp")
    try:
        index_folder.ensure_space(out, needed)  # refuse before writing a byte
        _fsync_write(tmp_features, lambda h: np.save(h, features, allow_pickle=False))
        os.replace(tmp_features, out / name)
        _fsync_write(tmp_manifest, lambda h: h.write(manifest_bytes))
        os.replace(tmp_manifest, out / MANIFEST)
        _fsync_dir(out)
    except OSError as exc:
        # The old manifest still names the old matrix: drop what this write made, keep that.
        for made in (tmp_features, tmp_manifest):
            index_folder.remove_quietly(made)
        if _named_features(out / MANIFEST) != name:
            index_folder.remove_quietly(out / name)
        raise index_folder.write_failure(exc, out, needed) from None
    except MocapError as exc:  # from ensure_space, before anything was written
        raise MocapError(f"{exc.reason}; the previous index is unchanged", exc.path) from None
    _remove_unnamed(out, name)


def _remove_unnamed(out: Path, name: str | None) -> None:
    """Older matrices nobody names any more, and temporary files of runs killed mid-write
    (the caller holds the lock, so no other run is writing them)."""
    if name is None:
        return
    for stale in [*out.glob("features-*.npy*"), *out.glob(MANIFEST + ".*.tmp")]:
        if stale.name != name:
            index_folder.remove_quietly(stale)


def _named_features(manifest: Path) -> str | None:
    """The feature file the manifest on disk names (None when unreadable: then nothing is removed)."""
    try:
        name = safe_io.load_json(manifest, "manifest", safe_io.MANIFEST_LIMIT).get("features_file")
    except (MocapError, AttributeError):
        return None
    return name if isinstance(name, str) else None


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _sha256_array(array: np.ndarray) -> str:
    if array.size == 0:  # memoryview cannot cast an empty (0, 24) view
        return hashlib.sha256(b"").hexdigest()
    return hashlib.sha256(memoryview(np.ascontiguousarray(array)).cast("B")).hexdigest()


def load_index(path: str | Path, *, mmap: bool = True, verify: bool = True) -> LibraryIndex:
    """Load an index folder (or a library folder, meaning its default index).

    Args:
        mmap: memory-map the feature matrix instead of reading it.
        verify: check the feature checksum (reads the whole matrix once).
    Raises:
        MocapError: missing, from another version, truncated or corrupt (never half-used).
    """
    try:
        return _load_index(path, mmap=mmap, verify=verify)
    except _Superseded:
        # A writer replaced the manifest and removed the matrix we were about to open between our
        # two reads: the new manifest names a complete new matrix, so read again (once).
        return _load_index(path, mmap=mmap, verify=verify)


class _Superseded(Exception):
    """The manifest read no longer names an existing matrix: a newer one has replaced it."""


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
        if manifest.get("version") != INDEX_VERSION:
            raise MocapError(f"index version {manifest.get('version')} (this build reads "
                             f"{INDEX_VERSION}): rebuild it", manifest_path)
        if hashlib.sha256(json.dumps(body, indent=1).encode()).hexdigest() != manifest["manifest_sha256"]:
            raise MocapError("manifest checksum mismatch (corrupt index): rebuild it", manifest_path)
        # A checksum proves integrity, not validity: every field's type and range.
        validate.manifest_v1(manifest, manifest_path, feature_dim=FEATURE_DIM,
                             features_pattern=FEATURES_PATTERN)
        entries = [IndexEntry(**m) for m in manifest["motions"]]
        errors = [IndexError_(**e) for e in manifest["errors"]]
        features_path = folder / manifest["features_file"]
        shape = tuple(manifest["features_shape"])
    except (ValueError, KeyError, TypeError) as exc:
        raise MocapError(f"corrupt manifest ({type(exc).__name__}): rebuild the index", manifest_path) from None
    if not features_path.exists() and (folder / MANIFEST).read_bytes() != raw:
        raise _Superseded()
    try:
        features = safe_io.load_npy(features_path, mmap=mmap, what="feature matrix")
    except MocapError as exc:
        raise MocapError(f"{exc.reason}: rebuild the index", features_path) from None
    except (OSError, ValueError, EOFError) as exc:  # EOFError: an empty (truncated) file
        raise MocapError(f"cannot read feature matrix ({safe_io.os_reason(exc)}): rebuild the index",
                         features_path) from None
    if features.shape != shape or features.dtype != np.float32 or (shape and shape[1] != FEATURE_DIM):
        raise MocapError(f"feature matrix is {features.shape} {features.dtype}, manifest says {shape}",
                         features_path)
    if verify and _sha256_array(features) != manifest["features_sha256"]:
        raise MocapError("feature checksum mismatch (corrupt index): rebuild it", features_path)
    starts = _row_starts(entries)
    if int(starts[-1]) != shape[0]:
        raise MocapError("manifest frame counts do not add up to the feature matrix", manifest_path)
    return LibraryIndex(Path(manifest["data_dir"]), folder, entries, features, starts, errors,
                        manifest["settings"])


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
                        skeleton: str = "synthetic") -> LibraryIndex:
    """An in-memory index from ``(path, (frames, 24) features, frame_time, first_frame)`` tuples
    (tests, benchmarks and clips outside any library)."""
    entries, mats = [], []
    for path, feats, frame_time, first in blocks:
        feats = np.asarray(feats, dtype=np.float32)
        entries.append(IndexEntry(path, len(feats), float(frame_time), skeleton, int(first), 0, 0, ""))
        mats.append(feats)
    features = np.concatenate(mats) if mats else np.empty((0, FEATURE_DIM), np.float32)
    starts = _row_starts(entries)
    return LibraryIndex(Path(data_dir).resolve(), None, entries, features, starts)
