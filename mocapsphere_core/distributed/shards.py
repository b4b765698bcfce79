"""A sharded index: shards of whole motions, each an ordinary index folder, and a catalogue naming them.

Layout of a sharded index folder::

    catalogue.json              format, version, settings, shard size, per shard: name, folder,
                                motions, frames, SHA-256 of its manifest; failed files; own checksum
    shards/<name>-<id>/         one index folder per shard (``index.write_index``: manifest + matrix)
    index.lock                  held while a run writes

Why shards of whole motions: a frame's cover label depends only on its own features and the query,
and a Cover Sequence never crosses a motion, so every per-motion result (kind, score, segments) of a
shard equals the one-process result, and the ranking is an exact merge (:mod:`.merge`).

Writes are atomic per shard and for the catalogue: a changed shard is written to a fresh folder
(never over the one the current catalogue names), then the catalogue naming the new folders replaces
the old one by ``os.replace``, and only then are folders nobody names removed. A crash at any point
leaves the previous catalogue and every shard it names intact. The catalogue's per-shard checksum
covers that shard's manifest, whose own checksums cover its matrix, so a damaged shard is reported by
name on load.

Incremental: a file stays in the shard it was assigned to; only new or changed files are read
again, only shards whose members changed are rewritten, and new files top up the last shard, then
open new ones of at most ``shard_frames`` frames.

Nothing here imports Ray: the work is passed in as an engine (:class:`LocalEngine` by default, Ray
tasks from :mod:`.ray_engine`) with two operations: read files (``extract``) and write shards
(``write_shards``). A motion's frame arrays reach the shard writer as a *source*: ``("arrays",
{name: rows})`` in memory, ``("shard", folder, i)`` motion ``i`` of an existing shard folder (read
by the writer, so an incremental run never moves unchanged data through the driver), or an
engine's own kind (Ray: an object in the cluster's object store, never fetched by the driver).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .. import file_identity, layout
from ..errors import MocapError
from ..frame_arrays import FRAME_ARRAYS
from ..skeletons import load_role_table
from ..index import (IndexEntry, IndexError_, LibraryIndex, Progress, _fsync_dir, _fsync_write, _Lock,
                     _rehashed, _row_starts, _run_tasks, default_index_dir, find_bvh_files,
                     index_settings, load_index, write_index)

CATALOGUE = "catalogue.json"
CATALOGUE_FORMAT = "mocapsphere-sharded-index"
CATALOGUE_VERSION = 1
SHARDS_DIR = "shards"
#: Default shard size: what one query core answers in ~0.3 s (docs/scale.md), 384 MB of float32.
DEFAULT_SHARD_FRAMES = 4_000_000

#: One motion for a shard writer: its entry and where its frame arrays are (see the module docstring).
Member = tuple[IndexEntry, tuple]


@dataclass
class ShardInfo:
    """One shard as the catalogue names it: ``folder`` relative to the catalogue's folder."""

    name: str
    folder: str
    motions: int
    frames: int
    manifest_sha256: str


@dataclass
class Catalogue:
    """A loaded catalogue (see the module docstring); ``path`` is the sharded index folder."""

    path: Path
    data_dir: Path
    settings: dict
    shard_frames: int
    shards: list[ShardInfo]
    errors: list[IndexError_] = field(default_factory=list)

    @property
    def total_frames(self) -> int:
        return sum(s.frames for s in self.shards)

    @property
    def motions(self) -> int:
        return sum(s.motions for s in self.shards)

    def shard_dir(self, shard: ShardInfo) -> Path:
        return self.path / shard.folder


def default_sharded_dir(data_dir: str | Path) -> Path:
    """The cache folder of a library's sharded index (beside its single-process index)."""
    single = default_index_dir(data_dir)
    return single.with_name(single.name + "-shards")


def is_sharded(path: str | Path) -> bool:
    """True when ``path`` is a sharded index folder (it holds a catalogue)."""
    return (Path(path) / CATALOGUE).is_file()


def resolve_sharded(path: str | Path) -> Path:
    """A sharded index folder, or a library folder meaning its default sharded index."""
    path = Path(path)
    if not is_sharded(path) and path.is_dir() and find_bvh_files(path)[:1]:
        return default_sharded_dir(path)
    return path


def _sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_catalogue(path: str | Path) -> Catalogue:
    """Read and check a catalogue (format, version, its own checksum); never half-used.

    Raises:
        MocapError: missing, another version, or corrupt.
    """
    folder = resolve_sharded(path)
    file = folder / CATALOGUE
    try:
        raw = file.read_bytes()
    except OSError:
        raise MocapError("no sharded index here (run `mocapsphere index DATA_DIR --engine ray` or "
                         "`mocapsphere shard INDEX` first)", file) from None
    try:
        doc = json.loads(raw)
        if not isinstance(doc, dict) or doc.get("format") != CATALOGUE_FORMAT:
            raise MocapError("not a MocapSphere sharded index", file)
        if doc.get("version") != CATALOGUE_VERSION:
            raise MocapError(f"catalogue version {doc.get('version')} (this build reads {CATALOGUE_VERSION}): "
                             "rebuild it", file)
        body = {k: v for k, v in doc.items() if k != "catalogue_sha256"}
        if _body_sha256(body) != doc["catalogue_sha256"]:
            raise MocapError("catalogue checksum mismatch (corrupt index): rebuild it", file)
        return Catalogue(folder, Path(doc["data_dir"]), doc["settings"], int(doc["shard_frames"]),
                         [ShardInfo(**s) for s in doc["shards"]], [IndexError_(**e) for e in doc["errors"]])
    except (ValueError, KeyError, TypeError) as exc:
        raise MocapError(f"corrupt catalogue ({type(exc).__name__}): rebuild the index", file) from None


def _body_sha256(body: dict) -> str:
    return hashlib.sha256(json.dumps(body, indent=1).encode()).hexdigest()


def load_shard(catalogue: Catalogue, shard: ShardInfo, *, mmap: bool = True, verify: bool = True) -> LibraryIndex:
    """One shard as an index of its own, after checking it is the one the catalogue names.

    Raises:
        MocapError: ``shard NAME: ...`` when its manifest's checksum differs from the catalogue's,
            or the shard itself is missing, truncated or corrupt.
    """
    return load_shard_at(catalogue.path, shard, mmap=mmap, verify=verify)


def load_shard_at(root: str | Path, shard: ShardInfo, *, mmap: bool = True, verify: bool = True) -> LibraryIndex:
    """:func:`load_shard` given the sharded index folder ``root`` and the shard's description as a
    catalogue named it (a Ray actor pins the version its driver opened: a shard re-indexed since
    fails its checksum or is gone, never silently mixed with the others' version)."""
    folder = Path(root) / shard.folder
    try:
        actual = _sha256_file(folder / "manifest.json")
    except OSError:
        raise MocapError(f"shard {shard.name}: missing (rebuild with `mocapsphere index`)", folder) from None
    if actual != shard.manifest_sha256:
        raise MocapError(f"shard {shard.name}: checksum mismatch with the catalogue (corrupt or replaced): "
                         "rebuild with `mocapsphere index`", folder / "manifest.json")
    try:
        index = load_index(folder, mmap=mmap, verify=verify)
    except MocapError as exc:
        raise MocapError(f"shard {shard.name}: {exc.reason}", exc.path, exc.line) from None
    if len(index.entries) != shard.motions or index.total_frames != shard.frames:
        raise MocapError(f"shard {shard.name}: {len(index.entries)} motions / {index.total_frames} frames, "
                         f"the catalogue says {shard.motions} / {shard.frames}", folder)
    return index


def _array_names(shards: list[LibraryIndex]) -> list[str]:
    """The frame arrays every shard holds, in registry order."""
    names = [n for n in FRAME_ARRAYS if all(s.has_array(n) for s in shards)]
    return names or ["features"]


def _stack(name: str, blocks: list[np.ndarray]) -> np.ndarray:
    # Straight into the stored layout (column-major features and channels): one copy, not two.
    width = blocks[0].shape[1] if blocks else len(FRAME_ARRAYS[name].columns)
    return layout.stack(name, blocks, width)


def load_sharded(path: str | Path, *, mmap: bool = True, verify: bool = True) -> LibraryIndex:
    """The whole sharded index as one :class:`LibraryIndex` in this process: entries sorted by path as
    a single-process index has them, every frame array gathered from the shards (read into memory)."""
    catalogue = load_catalogue(path)
    parts: list[tuple[IndexEntry, LibraryIndex, int]] = []  # (entry, shard index, entry number)
    shards = [load_shard(catalogue, s, mmap=mmap, verify=verify) for s in catalogue.shards]
    for shard in shards:
        parts.extend((e, shard, i) for i, e in enumerate(shard.entries))
    parts.sort(key=lambda part: part[0].path)
    entries = [e for e, _, _ in parts]
    arrays = {name: _stack(name, [shard.motion_array(name, i) for _, shard, i in parts])
              for name in _array_names(shards)}
    return LibraryIndex(catalogue.data_dir, catalogue.path, entries, arrays, _row_starts(entries),
                        list(catalogue.errors), dict(catalogue.settings))


# -- building ---------------------------------------------------------------------------------------

class LocalEngine:
    """Files read by local processes (``index._run_tasks``), shards written by this process."""

    def __init__(self, workers: int | None = None):
        self.workers = workers

    def extract(self, tasks: list, progress: Progress | None, done: int, total: int) -> dict:
        """``{rel: (entry fields, source) | (None, error)}`` for ``index._extract`` tasks, calling
        ``progress(done, total, rel)`` per file."""
        results = _run_tasks(tasks, self.workers, progress, done, total)
        return {rel: (fields, ("arrays", value) if fields is not None else value)
                for rel, (fields, value) in results.items()}

    def write_shards(self, jobs: list[tuple]) -> list[ShardInfo]:
        """Write every ``(out, name, data_dir, settings, members)`` job (:func:`write_shard`)."""
        return [write_shard(*job) for job in jobs]


def _previous(out: Path, data_dir: Path, settings: dict) -> tuple[dict, list[str]]:
    """``({rel: (shard name, entry, ("shard", folder, i))}, old shard names)`` of the existing
    catalogue when it is for the same library and settings (frame arrays included), else empty. A
    shard that no longer verifies (any of its arrays) contributes nothing: its files are read again."""
    try:
        catalogue = load_catalogue(out)
    except MocapError:
        return {}, []
    if catalogue.settings != settings or catalogue.data_dir != data_dir.resolve():
        return {}, []
    old = {}
    for shard in catalogue.shards:
        try:
            index = load_shard(catalogue, shard)
            for name in FRAME_ARRAYS:
                index.array(name)  # verifies each one (a shard missing an array is read again)
        except MocapError:
            continue
        folder = str(catalogue.shard_dir(shard))
        for i, entry in enumerate(index.entries):
            old[entry.path] = (shard.name, entry, ("shard", folder, i))
    return old, [s.name for s in catalogue.shards]


def assign_shards(frames: dict[str, int], previous: dict[str, str], shard_frames: int,
                  names: list[str]) -> dict[str, list[str]]:
    """Shard name -> member paths (sorted).

    Args:
        frames: path -> frame count of every file to index.
        previous: path -> shard name, for files already in a shard (they stay there).
        shard_frames: most frames per new shard (a single larger motion gets a shard of its own).
        names: shard names used before (new names continue after them, so a name is never reused).
    """
    if shard_frames < 1:
        raise MocapError(f"--shard-frames must be a positive number of frames, got {shard_frames}")
    groups: dict[str, list[str]] = {}
    fill: dict[str, int] = {}
    fresh = []
    for rel in sorted(frames):
        name = previous.get(rel)
        if name is None:
            fresh.append(rel)
            continue
        groups.setdefault(name, []).append(rel)
        fill[name] = fill.get(name, 0) + frames[rel]
    used = [int(n[1:]) for n in [*names, *groups] if n[1:].isdigit()]
    number = max(used, default=-1) + 1
    current = max(groups) if groups else None
    for rel in fresh:
        if current is None or (fill[current] > 0 and fill[current] + frames[rel] > shard_frames):
            current = f"s{number:05d}"
            number += 1
            groups[current], fill[current] = [], 0
        groups[current].append(rel)
        fill[current] += frames[rel]
    return {name: sorted(members) for name, members in sorted(groups.items())}


def _resolve(source: tuple, opened: dict) -> dict:
    """``{array: rows}`` of one member's source (``arrays`` or ``shard``; engines resolve their own)."""
    if source[0] == "arrays":
        return source[1]
    if source[0] == "shard":
        _, folder, i = source
        if folder not in opened:  # verified by the driver under the lock just before
            opened[folder] = load_index(folder, verify=False)
        index = opened[folder]
        return {n: index.motion_array(n, i) for n in index.array_names}
    raise MocapError(f"unknown frame-array source {source[0]!r}")


def write_shard(out: Path, name: str, data_dir: Path, settings: dict, members: list[Member]) -> ShardInfo:
    """Write one shard (its members' entries and frame arrays) to a fresh folder (atomic:
    ``write_index``) and describe it for the catalogue."""
    out = Path(out)
    rel_folder = f"{SHARDS_DIR}/{name}-{uuid.uuid4().hex[:12]}"
    folder = out / rel_folder
    opened: dict = {}
    resolved = sorted(((e, _resolve(src, opened)) for e, src in members), key=lambda m: m[0].path)
    entries = [e for e, _ in resolved]
    arrays = {n: _stack(n, [a[n] for _, a in resolved]) for n in resolved[0][1]}
    index = LibraryIndex(data_dir, folder, entries, arrays, _row_starts(entries), [], settings)
    write_index(index, folder)
    return ShardInfo(name, rel_folder, len(entries), index.total_frames, _sha256_file(folder / "manifest.json"))


def write_catalogue(out: Path, data_dir: Path, settings: dict, shard_frames: int, shards: list[ShardInfo],
                    errors: list[IndexError_]) -> None:
    """Replace the catalogue atomically, then remove shard folders it does not name."""
    body = {"format": CATALOGUE_FORMAT, "version": CATALOGUE_VERSION, "data_dir": str(data_dir),
            "settings": settings, "shard_frames": int(shard_frames),
            "motions": sum(s.motions for s in shards), "frames": sum(s.frames for s in shards),
            "shards": [asdict(s) for s in shards], "errors": [asdict(e) for e in errors],
            "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    doc = {"catalogue_sha256": _body_sha256(body), **body}
    tmp = out / f"{CATALOGUE}.{uuid.uuid4().hex[:8]}.tmp"
    _fsync_write(tmp, lambda h: h.write(json.dumps(doc, indent=1).encode()))
    os.replace(tmp, out / CATALOGUE)
    _fsync_dir(out)
    named = {Path(s.folder).name for s in shards}
    for folder in (out / SHARDS_DIR).glob("*"):  # older shard versions and folders of killed runs
        if folder.name not in named:
            shutil.rmtree(folder, ignore_errors=True)
    for stale in out.glob(f"{CATALOGUE}.*.tmp"):
        stale.unlink(missing_ok=True)


def build_sharded_index(data_dir: str | Path, out: str | Path | None = None, *,
                        shard_frames: int = DEFAULT_SHARD_FRAMES, engine=None,
                        workers: int | None = None, progress: Progress | None = None,
                        frame_time: float | None = None, include_tpose: bool = False,
                        skeletons: str | Path | None = None, fps_table: str | Path | None = None,
                        asf: str | Path | None = None, lock_timeout: float = 600.0,
                        rehash: bool = False) -> Catalogue:
    """Index every BVH file below ``data_dir`` into shards, re-reading only new or changed files.

    A file is unchanged by :func:`..file_identity.check`, as for ``index.build_index``: its status when
    that settles it, else its SHA-1. A shard with a file hashed unchanged is written again with that
    file's status recorded (from the arrays it holds, nothing read), so the next run need not hash it.

    Args:
        out: the sharded index folder; default :func:`default_sharded_dir`.
        shard_frames: most frames per new shard.
        engine: reads files and writes shards (:class:`LocalEngine` of ``workers`` processes by default).
        progress, frame_time, include_tpose, skeletons, fps_table, asf, lock_timeout, rehash: as for
            ``index.build_index`` (the settings are the same, so a split index continues).
    Returns:
        The new catalogue (failed files in ``errors``; the good ones are indexed).
    """
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise MocapError("not a folder", data_dir)
    if shard_frames < 1:
        raise MocapError(f"--shard-frames must be a positive number of frames, got {shard_frames}")
    out = Path(out) if out is not None else default_sharded_dir(data_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = index_settings(frame_time=frame_time, include_tpose=include_tpose, skeletons=skeletons,
                              fps_table=fps_table, asf=asf)
    if skeletons:
        load_role_table(skeletons)  # a bad table is the caller's error, not every file's
    engine = engine or LocalEngine(workers)
    root = data_dir.resolve()
    with _Lock(out, lock_timeout):
        run_start = time.time_ns()  # before any file is read (file_identity.RACY_NS)
        old, old_names = _previous(out, data_dir, settings)
        files = find_bvh_files(data_dir, skip=out)
        members: dict[str, Member] = {}
        tasks, errors = [], []
        refreshed = set()  # hashed unchanged, their status recorded anew: their shard is written again
        for path in files:
            rel = path.relative_to(data_dir).as_posix()
            if rel in old:
                verdict, info = file_identity.check(path, old[rel][1], rehash=rehash)
                if verdict != file_identity.CHANGED:
                    entry = old[rel][1] if verdict == file_identity.SAME else _rehashed(old[rel][1], info, run_start)
                    if entry is not old[rel][1]:
                        refreshed.add(rel)
                    members[rel] = (entry, old[rel][2])
                    continue
            tasks.append((str(path), rel, settings))
        results = engine.extract(tasks, progress, len(members), len(files))
        reread = set()
        for _, rel, _ in tasks:
            fields, value = results.get(rel, (None, "not read"))
            if fields is None:
                errors.append(IndexError_(rel, value))
                continue
            members[rel] = (IndexEntry(**fields, seen_ns=run_start), value)
            reread.add(rel)
        errors.sort(key=lambda e: e.path)
        previous = {rel: old[rel][0] for rel in members if rel in old}
        groups = assign_shards({rel: m[0].frames for rel, m in members.items()}, previous, shard_frames,
                               old_names)
        kept = _kept_shards(out, old_names)
        by_name: dict[str, ShardInfo] = {}
        jobs = []
        for name, rels in groups.items():
            before = {rel for rel, (s, _, _) in old.items() if s == name}
            if name in kept and before == set(rels) and not (reread | refreshed) & set(rels):
                by_name[name] = kept[name]  # untouched: the same folder, the same checksum
            else:
                jobs.append((out, name, root, settings, [members[r] for r in rels]))
        by_name.update((info.name, info) for info in engine.write_shards(jobs))
        shards = [by_name[name] for name in groups]
        del members, old, results, jobs
        write_catalogue(out, root, settings, shard_frames, shards, errors)
    return load_catalogue(out)


def _kept_shards(out: Path, names: list[str]) -> dict[str, ShardInfo]:
    """The current catalogue's shard descriptions by name (empty when there is none)."""
    if not names:
        return {}
    return {s.name: s for s in load_catalogue(out).shards}


def split_index(index_path: str | Path, out: str | Path | None = None, *,
                shard_frames: int = DEFAULT_SHARD_FRAMES, lock_timeout: float = 600.0) -> Catalogue:
    """Split a single-process index into a sharded one (``mocapsphere shard``), nothing read again.

    ``out`` defaults to the index folder's name plus ``-shards``, beside it; the result indexes the
    same library with the same settings, so ``mocapsphere index --engine ray`` continues it.
    """
    index = load_index(index_path)
    assert index.path is not None  # loaded from its folder
    out = Path(out) if out is not None else index.path.with_name(index.path.name + "-shards")
    if out.resolve() == Path(index.path).resolve():
        raise MocapError("the sharded index needs a folder of its own (--out)", out)
    out.mkdir(parents=True, exist_ok=True)
    with _Lock(out, lock_timeout):
        groups = assign_shards({e.path: e.frames for e in index.entries}, {}, shard_frames, [])
        number = {e.path: i for i, e in enumerate(index.entries)}
        arrays = {n: index.array(n) for n in index.array_names}  # verified before anything is copied

        def rows(i):
            return {n: a[index.starts[i]:index.starts[i + 1]] for n, a in arrays.items()}
        shards = [write_shard(out, name, index.data_dir, index.settings,
                              [(index.entries[number[r]], ("arrays", rows(number[r]))) for r in rels])
                  for name, rels in groups.items()]
        write_catalogue(out, index.data_dir, index.settings, shard_frames, shards, list(index.errors))
    return load_catalogue(out)
