"""The per-user cache folder (autosave, window layout, index cache)."""

from __future__ import annotations

import os
from pathlib import Path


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
