"""Which library the browser opens at start, and the indexing options remembered per library.

- ``mocapsphere-browser DATA_DIR``: that folder.
- no ``DATA_DIR``: the folder opened last (recorded in ``<cache>/libraries.json`` whenever a
  library is opened), else, on a first start or when that folder is gone, the bundled CMU sample.
- ``--fps``, ``--fps-table``, ``--skeletons``, ``--asf`` apply to the library opened and are
  remembered for it: a later start on the same folder without them uses them again.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from app.state.userdirs import cache_dir

STATE_FILE = "libraries.json"
OPTION_KEYS = ("frame_time", "fps_table", "skeletons", "asf")


def _state_path() -> Path:
    return cache_dir() / STATE_FILE


def _read_state() -> dict:
    try:
        data = json.loads(_state_path().read_text(encoding="utf-8"))
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def options_from_args(args) -> dict:
    """Index options given on the command line (absent ones left out)."""
    out = {}
    if getattr(args, "fps", None):
        out["frame_time"] = 1.0 / float(args.fps)
    for key in ("fps_table", "skeletons", "asf"):
        value = getattr(args, key, None)
        if value:
            out[key] = str(Path(value).expanduser().resolve())
    return out


def remember_library(data_dir: str | Path, options: dict) -> None:
    """Record ``data_dir`` as the last library and its options (atomically; errors ignored:
    remembering is a convenience, never a reason to fail)."""
    state = _read_state()
    key = str(Path(data_dir).resolve())
    state["last"] = key
    state.setdefault("libraries", {})[key] = {k: v for k, v in options.items() if k in OPTION_KEYS}
    try:
        path = _state_path()
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(state, indent=1), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        pass


def startup_library(data_dir: str | None, given: dict) -> tuple[Path | None, dict, str]:
    """The folder to open at start, its options, and why (for the message log).

    ``given`` are the options on the command line; when empty, the ones remembered for the
    folder are used.
    """
    state = _read_state()
    if data_dir:
        folder, why = Path(data_dir).expanduser(), "given on the command line"
    else:
        last = state.get("last")
        if last and Path(last).is_dir():
            folder, why = Path(last), "the library opened last"
        else:
            from mocapsphere_core.sample import sample_dir

            folder = sample_dir()
            why = "the bundled CMU sample (first start)" if not last else \
                f"the bundled CMU sample (the last library, {last}, is gone)"
    remembered = state.get("libraries", {}).get(str(folder.resolve()), {}) if folder.is_dir() else {}
    return folder, (given or dict(remembered)), why


def remembered_options(data_dir: str | Path) -> dict:
    """The options last used for ``data_dir`` (``{}`` when none)."""
    return dict(_read_state().get("libraries", {}).get(str(Path(data_dir).resolve()), {}))


def motion_options(options: dict, data_dir: Path | None, path: str | Path) -> dict:
    """``load_motion`` keyword arguments for one file of a library opened with ``options``
    (its rate from the fps table or ``--fps``, the role table, the ASF)."""
    from mocapsphere_core.framerate import frame_time_for, read_fps_table
    from mocapsphere_core.skeletons import load_role_table

    out = {}
    settings = {"frame_time": options.get("frame_time"),
                "fps_table": read_fps_table(options["fps_table"]) if options.get("fps_table") else None}
    try:
        rel = Path(path).resolve().relative_to(Path(data_dir).resolve()).as_posix() if data_dir else Path(path).name
    except ValueError:
        rel = Path(path).name
    frame_time = frame_time_for(rel, settings)
    if frame_time:
        out["frame_time"] = frame_time
    if options.get("skeletons"):
        out["skeletons"] = load_role_table(options["skeletons"])
    if options.get("asf"):
        out["asf"] = options["asf"]
    return out
