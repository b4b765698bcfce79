"""What the File menu, the shortcuts and the panels ask for: folders, query files, exports and pictures.

Each asks through :class:`app.panels.dialogs.Dialogs` (the desktop's dialog, else a typed prompt) with
a default in the user's output folder (:func:`app.state.outputs.output_dir`) under a name that is not
taken yet, so nothing lands in the current directory or overwrites an earlier file.
"""

from __future__ import annotations

from pathlib import Path

from app.state.outputs import next_free, output_dir

QUERY_FILTER = ["Query files (*.json)", "*.json", "All files", "*"]
PNG_FILTER = ["PNG images (*.png)", "*.png"]


def open_folder(ui, s) -> None:
    ui.dialogs.open_folder("Open folder", s.library.data_dir or Path.home(), s.open_library)


def load_query(ui, s) -> None:
    default = s.last_query_file or output_dir()
    ui.dialogs.open_file("Load query", default, QUERY_FILTER, s.load_query)


def save_query(ui, s) -> None:
    if not s.session.key_poses:
        s.messages.warn("nothing to save yet: mark key poses on a clip first (K)")
        return
    default = s.last_query_file or next_free("query", ".json")
    ui.dialogs.save_file("Save query", default, QUERY_FILTER, s.save_query)


def export_results(ui, s, suffix: str) -> None:
    flt = ["CSV (*.csv)", "*.csv"] if suffix == ".csv" else ["JSON (*.json)", "*.json"]
    ui.dialogs.save_file("Export results", next_free("results", suffix), flt, s.export_results)


def export_segments(ui, s, row: int | None = None) -> None:
    """The matched segments (of every result, or of result ``row``) as BVH files into a new folder
    (``segments-NNNN`` in the output folder by default; it must be new or empty)."""
    if not s.results.rows:
        s.messages.warn("no results to export: run a query first")
        return
    what = "all results" if row is None else f"result {row + 1}"
    ui.dialogs.prompt(f"Export the matched segments of {what} (BVH) into a new folder",
                      str(next_free("segments", "")),
                      lambda p: s.export_segments(p, None if row is None else [row]))


def screenshot(ui, s, ask: bool = True) -> None:
    path = next_free("screenshot", ".png")
    if not ask:  # F12: straight to the next free name; the status line shows where
        ui.request_screenshot = str(path)
        return
    ui.dialogs.save_file("Save screenshot", path, PNG_FILTER, lambda p: setattr(ui, "request_screenshot", p))


def contact_sheet(ui, s) -> None:
    ui.dialogs.save_file("Save contact sheet", next_free("contact-sheet", ".png"), PNG_FILTER,
                         lambda p: setattr(ui, "request_contact_sheet", p))


def grid_video(ui, s) -> None:
    """The grid's current page as it plays: MP4 with the video extra, else an animated GIF."""
    try:
        import imageio_ffmpeg  # noqa: F401
        suffix, flt = ".mp4", ["MP4 video (*.mp4)", "*.mp4", "GIF (*.gif)", "*.gif"]
    except ImportError:
        suffix, flt = ".gif", ["GIF (*.gif)", "*.gif", "APNG (*.apng)", "*.apng"]
    ui.dialogs.save_file("Save grid video", next_free("grid", suffix), flt,
                         lambda p: setattr(ui, "request_grid_video", p))
