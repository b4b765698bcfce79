"""Which folders an indexing run may write into, its temporaries, and free space.

An index run replaces ``manifest.json`` and deletes feature files it no longer names, so it must
never run in a folder that holds someone else's files. It writes only into a folder that

- does not exist yet (it is created), or is empty, or
- carries :data:`MARKER`, the file this program writes into every index folder it creates, or
- holds a manifest this program wrote before the marker existed (its ``format`` line), or
- holds nothing but this program's lock and temporaries (a run killed before writing its marker).

Temporaries (``*.tmp`` beside the manifest and the feature files) are removed on every exit path
of a write and again at the start of the next run, under the lock, so a failed write (a full disk)
never leaves the space it took behind.
"""

from __future__ import annotations

import fnmatch
import os
import stat
from pathlib import Path

from .errors import MocapError
from .safe_io import check_name, free_bytes, no_space_reason, open_regular, os_error, printable

MARKER = "MOCAPSPHERE-INDEX"
MARKER_TEXT = ("This folder is a MocapSphere index. `mocapsphere index` replaces the files in it;\n"
               "keep nothing else here.\n")
LEGACY_FORMAT_LINE = b'"format": "mocapsphere-index"'
# Our own names: the lock, temporaries of killed or failed writes (new layouts add theirs here).
TEMPORARY_PATTERNS = ("*.npy.tmp", "manifest.json.*.tmp", f"{MARKER}.*.tmp")
OWN_PATTERNS = ("index.lock", *TEMPORARY_PATTERNS)


def _is_ours(folder: Path, names: list[str]) -> bool:
    if MARKER in names:
        return True
    if "manifest.json" in names:
        try:
            fd, _ = open_regular(folder / "manifest.json", "manifest")  # never blocks on a FIFO
        except MocapError:
            return False
        try:
            if LEGACY_FORMAT_LINE in os.read(fd, 4096):
                return True
        except OSError:
            return False
        finally:
            os.close(fd)
    return all(any(fnmatch.fnmatchcase(n, p) for p in OWN_PATTERNS) for n in names)


def prepare(out: Path) -> Path:
    """Create or check the index folder ``out`` and mark it as ours; one-line MocapError otherwise.

    Called before anything is written, the lock file included."""
    check_name(out)
    try:
        info = os.stat(out)
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise os_error(exc, out, "cannot use the index folder") from None
    if info is not None and not stat.S_ISDIR(info.st_mode):
        raise MocapError("the index folder exists and is not a folder: give a new or empty folder", out)
    if info is None:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise os_error(exc, out, "cannot create the index folder") from None
    try:
        names = os.listdir(out)
    except OSError as exc:
        raise os_error(exc, out, "cannot list the index folder") from None
    if names and not _is_ours(out, names):
        shown = ", ".join(printable(n) for n in sorted(names)[:4]) + (", ..." if len(names) > 4 else "")
        raise MocapError(f"not a MocapSphere index folder (it holds {shown}); nothing was written: "
                         f"give a new or empty folder, or remove these files", out)
    if MARKER not in names:
        write_marker(out)
    return out


def write_marker(out: Path) -> None:
    tmp = out / f"{MARKER}.{os.getpid()}.tmp"
    try:
        tmp.write_text(MARKER_TEXT, encoding="ascii")
        os.replace(tmp, out / MARKER)
    except OSError as exc:
        remove_quietly(tmp)
        raise os_error(exc, out / MARKER, "cannot write the index folder", needed=len(MARKER_TEXT)) from None


def remove_quietly(path: Path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def clean_temporaries(out: Path, keep: tuple[str, ...] = ()) -> None:
    """Remove this program's temporaries in ``out`` (the caller holds the lock)."""
    try:
        names = os.listdir(out)
    except OSError:
        return
    for name in names:
        if name not in keep and any(fnmatch.fnmatchcase(name, p) for p in TEMPORARY_PATTERNS):
            remove_quietly(out / name)


def ensure_space(out: Path, needed: int) -> None:
    """Refuse a write of ``needed`` bytes that cannot fit, before any byte is written."""
    free = free_bytes(out)
    if free is not None and free < needed:
        raise MocapError(no_space_reason(out, needed), out)


def write_failure(exc: OSError, path: Path, needed: int) -> MocapError:
    """A failed write as a one-line error ("no space left on /mnt (needed ~N MB, ...)")."""
    error = os_error(exc, path, "cannot write the index", needed=needed)
    return MocapError(f"{error.reason}; the previous index is unchanged", error.path)
