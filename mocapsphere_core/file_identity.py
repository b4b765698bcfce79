"""Has a library file changed since the index read it?

An index run reuses every motion whose file is unchanged, so the test runs once per library file on
every run (and every time the browser opens a folder). Hashing every file made that test the cost of
re-opening an index that is current: 3.2 of 6.8 s at 4M frames (7,840 files). The test here hashes
only when the file's status cannot settle it, as git does for its index:

* **Size or mtime differ**: changed (no hash).
* **Trusted status**: size, mtime, ctime and inode as recorded, and the recorded version was last
  modified (mtime and ctime) at least :data:`RACY_NS` before the run that read or hashed it began
  (``seen_ns``): unchanged, no hash. ``ctime`` cannot be set by a user and moves on every write and
  on ``utime`` (``touch -d``, ``cp -p``, ``rsync -t``, ``tar x`` putting an mtime back); the margin
  covers a rewrite within one timestamp tick of the read (coarse kernel clocks, 2-second FAT times),
  which keeps mtime and ctime: any write after the run began stamps a time past ``seen_ns``.
* **Anything else** (an index written before these fields existed, an inode or ctime that moved,
  a file modified just before the run): the SHA-1 of its bytes decides.

A wall clock set back by more than the margin between two runs defeats the status test as it does
make's and git's; ``mocapsphere index --rehash`` (``build_index(rehash=True)``) hashes every file.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Protocol

from . import safe_io
from .errors import MocapError

#: How long before the reading run's start the recorded version must have been modified for its
#: status alone to be trusted (nanoseconds).
RACY_NS = 3_000_000_000

#: Verdicts of :func:`check`.
CHANGED, SAME, HASHED = "changed", "same", "hashed"


class Recorded(Protocol):
    """What an index entry records of its file (``index.IndexEntry``)."""

    size: int
    mtime_ns: int
    sha1: str
    ctime_ns: int | None
    inode: int | None
    seen_ns: int | None


def status_fields(info: os.stat_result) -> dict:
    """The status fields an entry records beside size and mtime: ``{ctime_ns, inode}``."""
    return {"ctime_ns": int(info.st_ctime_ns), "inode": int(info.st_ino)}


def trusted(entry: Recorded, info: os.stat_result) -> bool:
    """True when ``info`` (the file's status now) alone shows the file is what ``entry`` recorded."""
    return (entry.seen_ns is not None and entry.ctime_ns is not None and entry.inode is not None
            and info.st_size == entry.size and info.st_mtime_ns == entry.mtime_ns
            and info.st_ctime_ns == entry.ctime_ns and info.st_ino == entry.inode
            and max(entry.mtime_ns, entry.ctime_ns) < entry.seen_ns - RACY_NS)


def check(path: Path, entry: Recorded, *, rehash: bool = False) -> tuple[str, os.stat_result | None]:
    """``(verdict, status)`` of ``path`` against ``entry``: :data:`CHANGED`, :data:`SAME` (status
    trusted, not hashed) or :data:`HASHED` (hashed, the same bytes); ``status`` is None when the file
    cannot be stat'ed. ``rehash``: never trust the status."""
    try:
        info = path.stat()
    except OSError:
        return CHANGED, None
    if info.st_size != entry.size or info.st_mtime_ns != entry.mtime_ns:
        return CHANGED, info
    if not rehash and trusted(entry, info):
        return SAME, info
    return (HASHED if sha1_file(path) == entry.sha1 else CHANGED), info


def sha1_file(path: Path) -> str | None:
    """Content hash of a file (None when it cannot be read as a regular file): a rewrite within one
    mtime tick, or one whose mtime was put back, keeps size and mtime but not the hash."""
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
