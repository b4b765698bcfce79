"""Where the browser writes what a user asks for (screenshots, contact sheets, exports, saved queries):
a user folder, never the current directory, and names that never overwrite an earlier file."""

from __future__ import annotations

import os
import re
from pathlib import Path


def _xdg_documents() -> Path | None:
    """The XDG documents folder (``$XDG_DOCUMENTS_DIR`` or ``~/.config/user-dirs.dirs``), if it exists."""
    env = os.environ.get("XDG_DOCUMENTS_DIR")
    if not env:
        conf = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config") / "user-dirs.dirs"
        try:
            m = re.search(r'^XDG_DOCUMENTS_DIR="?([^"\n]*)"?', conf.read_text(), re.M)
        except OSError:
            m = None
        env = m.group(1).replace("$HOME", str(Path.home())) if m else None
    d = Path(env).expanduser() if env else None
    return d if d is not None and d.is_dir() and d != Path.home() else None


def output_dir() -> Path:
    """``$MOCAPSPHERE_OUTPUT``, else ``<XDG documents>/MocapSphere``, else ``~/MocapSphere`` (created)."""
    env = os.environ.get("MOCAPSPHERE_OUTPUT")
    docs = _xdg_documents()
    d = Path(env).expanduser() if env else (docs / "MocapSphere" if docs else Path.home() / "MocapSphere")
    d.mkdir(parents=True, exist_ok=True)
    return d


def next_free(stem: str, suffix: str, folder: Path | None = None) -> Path:
    """``folder/stem-0001.suffix`` with the first number not taken (so nothing is ever overwritten)."""
    folder = output_dir() if folder is None else Path(folder)
    taken = {p.name for p in folder.glob(f"{stem}-*{suffix}")} if folder.is_dir() else set()
    n = 1
    while f"{stem}-{n:04d}{suffix}" in taken:
        n += 1
    return folder / f"{stem}-{n:04d}{suffix}"
