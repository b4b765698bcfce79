"""Export of the results at the current delta, as JSON or CSV."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from app.state.messages import describe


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
        except Exception as exc:
            self.error(f"{path}: results not exported: {describe(exc)}")
            return False
        self.info(f"results exported to {path}")
        return True
