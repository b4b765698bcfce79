"""Which library the browser opens at start, and the indexing options of a library.

- ``mocapsphere-browser DATA_DIR``: that folder.
- no ``DATA_DIR``: the folder opened last (:mod:`app.state.recent`, ``<cache>/libraries.json``), else,
  on a first start or when that folder is gone, the bundled CMU sample.
- ``--fps``, ``--fps-table``, ``--skeletons``, ``--asf`` apply to the library opened and are
  remembered for it: a later start on the same folder without them uses them again.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from app.state.recent import recent_folders, remembered_options

def options_from_args(args) -> dict:
    """Index options given on the command line (absent ones left out)."""
    out: dict[str, Any] = {}
    if getattr(args, "fps", None):
        out["frame_time"] = 1.0 / float(args.fps)
    for key in ("fps_table", "skeletons", "asf"):
        value = getattr(args, key, None)
        if value:
            out[key] = str(Path(value).expanduser().resolve())
    return out


def startup_library(data_dir: str | None, given: dict) -> tuple[Path | None, dict, str]:
    """The folder to open at start, its options, and why (for the message log).

    ``given`` are the options on the command line; when empty, the ones remembered for the
    folder are used.
    """
    if data_dir:
        folder, why = Path(data_dir).expanduser(), "given on the command line"
    else:
        recent = recent_folders()
        last = next((p for p in recent if p.is_dir()), None)
        if last is not None:
            folder, why = last, "the library opened last"
        else:
            from mocapsphere_core.sample import sample_dir

            folder = sample_dir()
            why = "the bundled CMU sample (first start)" if not recent else \
                f"the bundled CMU sample (the last library, {recent[0]}, is gone)"
    remembered = remembered_options(folder) if folder.is_dir() else {}
    return folder, (given or remembered), why


def motion_options(options: dict, data_dir: Path | None, path: str | Path) -> dict:
    """``load_motion`` keyword arguments for one file of a library opened with ``options``
    (its rate from the fps table or ``--fps``, the role table, the ASF)."""
    from mocapsphere_core.framerate import frame_time_for, read_fps_table
    from mocapsphere_core.skeletons import load_role_table

    out: dict[str, Any] = {}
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
