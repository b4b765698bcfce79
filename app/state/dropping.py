"""Files and folders dropped on the window (GLFW's drop callback; ``{"drop": [...]}`` in scripts)."""

from __future__ import annotations

from pathlib import Path

MOTION_SUFFIXES = (".bvh", ".amc", ".bvh.gz", ".amc.gz")


class DropActions:
    """Mixin of :class:`~app.state.browser.BrowserState`."""

    def drop(self, paths) -> None:
        """A folder opens as the library; a motion file is selected (its folder opened first when it is
        not in the library); a ``.json`` file is loaded as a query. Several paths: each in turn."""
        for raw in paths:
            p = Path(raw).expanduser()
            name = p.name.lower()
            if p.is_dir():
                self.open_library(p)
            elif name.endswith(".json"):
                self.load_query(p)
            elif name.endswith(MOTION_SUFFIXES):
                entry = self._entry_at(p)
                if entry is not None:
                    self.select(entry)
                    self.view_mode = "clip"
                else:  # open its folder, then the file once the index is ready
                    self.open_library(p.parent)
                    if self.indexing:
                        self._pending_path = str(p.resolve())
            elif p.exists():
                self.warn(f"{p}: drop a folder, a .bvh/.amc file or a query .json")
            else:
                self.error(f"{p}: dropped path not found")

    def _entry_at(self, path: Path) -> int | None:
        """The open library's entry that IS this file (same resolved path; a base name is not enough)."""
        if self.index is None or self.data_dir is None:
            return None
        target = path.resolve()
        return next((i for i in range(len(self.index.entries)) if Path(self.entry_abs(i)).resolve() == target), None)

