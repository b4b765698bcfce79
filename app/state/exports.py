"""Export actions: the results at the current delta as JSON or CSV, the matched segments as BVH.
Functions of the :class:`~app.state.browser.BrowserState` (bound there as its methods)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from typing import TYPE_CHECKING

from app.state.messages import USER_ERRORS, describe
from mocapsphere_core.export_bvh import export_segments as core_export_segments
from mocapsphere_core.safe_io import write_output

if TYPE_CHECKING:
    from app.state.browser import BrowserState


def export_results(state: BrowserState, path: str | Path) -> bool:
    """Results at the current delta as JSON (the core's ``to_json``) or CSV, by the suffix."""
    path = Path(path)
    if state.results.result is None:
        state.messages.warn("run a query first")
        return False
    try:
        if path.suffix.lower() == ".csv":
            buf = io.StringIO(newline="")
            w = csv.writer(buf)
            w.writerow(["rank", "file", "match", "score", "segments", "label"])
            for i, r in enumerate(state.results.rows, 1):
                segs = ";".join(f"{a}-{b}" for a, b in r.segments)
                w.writerow([i, r.file, r.match, f"{r.score:.6g}", segs, r.label or ""])
            text = buf.getvalue()
        else:
            data = state.results.result.to_json(state.session.delta)
            text = data if isinstance(data, str) else json.dumps(data, indent=2)
        write_output(path, text, "results")  # the core's one writer: no FIFO, no half-written file
    except USER_ERRORS as exc:
        state.messages.error(f"{path}: results not exported: {describe(exc)}")
        return False
    state.messages.info(f"results exported to {path}")
    return True

def export_segments(state: BrowserState, folder: str | Path, rows: list[int] | None = None) -> list[Path]:
    """The matched segments of the results at the current delta (or only result indices ``rows``) as
    trimmed BVH files (the core's :func:`~mocapsphere_core.export_bvh.export_segments`) into a new
    or empty ``folder``."""
    rows_shown = state.results.rows
    if not rows_shown:
        state.messages.warn("no results to export: run a query first")
        return []

    def load(file):
        lib = state.library
        entry = lib.find_entry(file)
        if entry is None:
            raise ValueError(f"{file}: not in the library")
        m = lib.motions.load_now(lib.entry_abs(entry))
        return m.bvh, int(m.first_frame)

    folder = Path(folder).expanduser()
    try:
        chosen = rows_shown if rows is None else [rows_shown[r] for r in rows if 0 <= r < len(rows_shown)]
        paths = core_export_segments(chosen, load, folder)
    except Exception as exc:  # noqa: BLE001 - any failure is a message, never a crash
        state.messages.error(f"segments not exported: {describe(exc)}")
        return []
    state.messages.info(f"{len(paths)} matched segments exported as BVH to {folder.resolve()} (list: segments.csv)")
    return paths

