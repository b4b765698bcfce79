"""Export of the results at the current delta, as JSON or CSV."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from app.state.messages import USER_ERRORS, describe


class ExportActions:
    """Mixin of :class:`~app.state.browser.BrowserState`."""

    def export_results(self, path: str | Path) -> bool:
        """Results at the current delta as JSON (the core's ``to_json``) or CSV, by the suffix."""
        path = Path(path)
        if self.result is None:
            self.warn("run a query first")
            return False
        try:
            if path.suffix.lower() == ".csv":
                with open(path, "w", newline="", encoding="utf-8") as fh:
                    w = csv.writer(fh)
                    w.writerow(["rank", "file", "match", "score", "segments", "label"])
                    for i, r in enumerate(self.rows, 1):
                        segs = ";".join(f"{a}-{b}" for a, b in r.segments)
                        w.writerow([i, r.file, r.match, f"{r.score:.6g}", segs, r.label or ""])
            else:
                data = self.result.to_json(self.delta)
                text = data if isinstance(data, str) else json.dumps(data, indent=2)
                path.write_text(text)
        except USER_ERRORS as exc:
            self.error(f"{path}: results not exported: {describe(exc)}")
            return False
        self.info(f"results exported to {path}")
        return True

    def export_segments(self, folder: str | Path, rows: list[int] | None = None) -> list[Path]:
        """The matched segments of the results at the current delta (or only result indices ``rows``) as
        trimmed BVH files (the core's :func:`~mocapsphere_core.export_bvh.export_segments`) into a new
        or empty ``folder``."""
        from mocapsphere_core.export_bvh import export_segments

        if not self.rows:
            self.warn("no results to export: run a query first")
            return []

        def load(file):
            m = self.motions.load_now(self.entry_abs(self.find_entry(file)))
            return m.bvh, int(getattr(m, "first_frame", 0))

        folder = Path(folder).expanduser()
        try:
            chosen = self.rows if rows is None else [self.rows[r] for r in rows if 0 <= r < len(self.rows)]
            paths = export_segments(chosen, load, folder)
        except Exception as exc:  # noqa: BLE001 - any failure is a message, never a crash
            self.error(f"segments not exported: {describe(exc)}")
            return []
        self.info(f"{len(paths)} matched segments exported as BVH to {folder.resolve()} (list: segments.csv)")
        return paths

