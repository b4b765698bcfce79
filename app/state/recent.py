"""The libraries the browser remembers, in ONE file, ``<cache>/libraries.json``::

    {"recent": ["/abs/folder", ...], "options": {"/abs/folder": {"frame_time": ..., ...}}}

``recent``: the folders opened, newest first (File > Recent folders; a start without
DATA_DIR reopens the first one that still exists). ``options``: the ``build_index`` options each was
opened with (``--fps``, ``--fps-table``, ``--skeletons``, ``--asf``), used again when it is opened
without them. Written (atomically) when a folder is opened (before its index is ready: a quit
mid-index reopens it).

Migration: earlier versions kept two files, ``libraries.json`` as ``{"last": F, "libraries": {F: opts}}``
(written on open) and ``recent-folders.json`` as ``[F, ...]`` (written after indexing). The first read
merges both into the one file and removes ``recent-folders.json``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from app.state.userdirs import cache_dir

FILE = "libraries.json"
OLD_RECENT = "recent-folders.json"  # read once by the migration, then removed
KEEP = 8
OPTION_KEYS = ("frame_time", "fps_table", "skeletons", "asf")


def _load(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None


def _strings(items) -> list[str]:
    return [p for p in items if isinstance(p, str)] if isinstance(items, list) else []


def _write(data: dict) -> None:
    """Atomically (a failure to write is not worth a message: remembering is a convenience)."""
    path = cache_dir() / FILE
    try:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data, indent=1), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        pass


def _read() -> dict:
    """``{"recent": [...], "options": {...}}`` from the one file, migrating the old two once."""
    data = _load(cache_dir() / FILE)
    data = data if isinstance(data, dict) else {}
    recent = _strings(data.get("recent"))
    kept = data.get("options")
    options: dict = dict(kept) if isinstance(kept, dict) else {}
    migrated = False
    if "last" in data or "libraries" in data:  # the old libraries.json
        old = data.get("libraries")
        options = {**(old if isinstance(old, dict) else {}), **options}
        recent += _strings([data.get("last")])
        migrated = True
    old_recent = cache_dir() / OLD_RECENT
    if old_recent.exists():
        recent += _strings(_load(old_recent))
        migrated = True
    recent = list(dict.fromkeys(recent))[:KEEP]  # newest first, each once
    out = {"recent": recent, "options": {k: v for k, v in options.items() if isinstance(v, dict)}}
    if migrated:
        _write(out)
        try:
            old_recent.unlink(missing_ok=True)
        except OSError:
            pass
    return out


def recent_folders() -> list[Path]:
    """The remembered folders, newest first (unreadable or malformed file: none)."""
    return [Path(p) for p in _read()["recent"]]


def last_folder() -> Path | None:
    """The most recent folder that still exists (for a start without DATA_DIR)."""
    return next((p for p in recent_folders() if p.is_dir()), None)


def remembered_options(folder: str | Path) -> dict:
    """The options last used for ``folder`` (``{}`` when none)."""
    return dict(_read()["options"].get(str(Path(folder).resolve()), {}))


def remember_library(folder: str | Path, options: dict) -> None:
    """Put ``folder`` first among the recent ones and record its options."""
    data = _read()
    key = str(Path(folder).resolve())
    data["recent"] = ([key] + [p for p in data["recent"] if p != key])[:KEEP]
    data["options"][key] = {k: v for k, v in options.items() if k in OPTION_KEYS}
    _write(data)
