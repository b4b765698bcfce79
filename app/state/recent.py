"""Recently opened library folders (File > Recent folders; a start without DATA_DIR reopens the last).

Kept as a JSON list, newest first, in the per-user cache (``recent-folders.json``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from app.state.userdirs import cache_dir

KEEP = 8


def _path() -> Path:
    return cache_dir() / "recent-folders.json"


def recent_folders() -> list[Path]:
    """The remembered folders, newest first (unreadable or malformed file: none)."""
    try:
        data = json.loads(_path().read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return []
    if not isinstance(data, list):
        return []
    return [Path(p) for p in data if isinstance(p, str)][:KEEP]


def remember_folder(folder: str | Path) -> None:
    """Put ``folder`` first (atomically written; a failure to write is not worth a message)."""
    f = str(Path(folder).resolve())
    items = [f] + [str(p) for p in recent_folders() if str(p) != f]
    try:
        tmp = _path().with_suffix(".tmp")
        tmp.write_text(json.dumps(items[:KEEP], indent=1), encoding="utf-8")
        os.replace(tmp, _path())
    except OSError:
        pass


def last_folder() -> Path | None:
    """The most recent folder that still exists (for a start without DATA_DIR)."""
    return next((p for p in recent_folders() if p.is_dir()), None)
