"""The motion library: background indexing, labels, entry names and the filtered list.

Indexing runs on a thread; :meth:`~app.state.browser.BrowserState.update` picks up its result.
"""

from __future__ import annotations

import os
import threading
import time
import traceback
from pathlib import Path

from app.state.messages import USER_ERRORS, describe
from mocapsphere_core.errors import MocapError
from mocapsphere_core.evaluate import read_labels
from app.state.recent import remember_folder
from app.state.text import shown


def read_labels_csv(path: Path) -> dict[str, str]:
    """``file -> label`` from a labels CSV: the core's reader (``label`` column, else Bandai's ``content``)."""
    try:
        return read_labels(path, "label")
    except MocapError:  # no 'label' column: Bandai's 'content'
        return read_labels(path, "content")


class LibraryActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``data_dir``, ``index``, ``indexing``,
    ``progress``, ``labels``, ``filter_text``."""

    def open_library(self, data_dir: str | Path, *, wait: bool = False, options: dict | None = None) -> None:
        """Index ``data_dir`` in the background (cached, incremental); the UI keeps running.

        ``options``: ``build_index`` options (``frame_time``, ``fps_table``, ``skeletons``, ``asf``);
        ``None`` takes the ones remembered for this folder (:mod:`app.startup`).
        """
        from app.startup import remember_library, remembered_options

        d = Path(data_dir).expanduser()
        if not d.is_dir():
            self.error(f"{d}: not a readable folder")
            return
        if self.indexing:
            self.warn("indexing already running; wait for it to finish")
            return
        self._forget_library()
        self.index_options = dict(remembered_options(d) if options is None else options)
        remember_library(d, self.index_options)
        self.data_dir = d.resolve()
        for cand in (d / "labels.csv", d.parent / "labels.csv"):
            if cand.is_file():
                try:
                    self.labels = read_labels_csv(cand)
                except USER_ERRORS as exc:
                    self.warn(f"{cand}: labels not read: {describe(exc)}")
                break
        self.indexing = True
        self.progress = (0, 0)
        def run():
            try:  # the core caches the index per folder and re-reads only new or changed files
                idx = self.core.build_index(self.data_dir, None, workers=self.workers, progress=self._on_progress,
                                            **self.index_options)
                self._index_done.put(("ok", idx))
            except Exception as exc:  # noqa: BLE001 - the worker thread reports every failure, never dies silently
                self._index_done.put(("error", f"{d}: indexing failed: {describe(exc)}"))
                traceback.print_exc()

        self._index_thread = threading.Thread(target=run, name="indexer", daemon=True)
        self._index_thread.start()
        if wait:
            self.wait_index()

    def _forget_library(self) -> None:
        """Drop everything that belonged to the open folder: its index, clip, query, results, history."""
        if self.key_poses:
            self.autosave(force=True)  # the old folder's query stays restorable when it is opened again
        self.index, self.data_dir, self.labels = None, None, {}
        self._entry_labels = self._entry_names = self._filtered = None
        self._pending_select = self._pending_path = None
        self.selected, self.motion, self.selection, self.query_range = None, None, None, None
        self.clock.reset(0, self.clock.frame_time)
        self.key_poses, self.query_entry, self.query_clip = [], None, None
        self.result, self.rows, self.pr_curve, self.result_selected = None, [], None, None
        self.robust_delta = self._auto_delta = self._paper_delta = None
        self.radius_scale = 1.0
        self._labels_cache.clear()
        self.grid_page, self.view_mode = 0, "clip"
        self.history.clear()
        self._dirty = False
        self._restored = self._no_restore  # a folder opened again gets its autosaved query back

    def _on_progress(self, *args, **kwargs) -> None:
        """Progress callback of ``build_index``: accepts (done, total[, path]) or a progress object."""
        try:
            if len(args) >= 2:
                done, total = int(args[0]), int(args[1])
                self.progress_file = str(args[2]) if len(args) > 2 else ""
            elif len(args) == 1:
                p = args[0]
                done, total = int(getattr(p, "done", 0)), int(getattr(p, "total", 0))
                self.progress_file = str(getattr(p, "path", "") or "")
            else:
                done, total = int(kwargs.get("done", 0)), int(kwargs.get("total", 0))
            self.progress = (done, total)
        except (TypeError, ValueError, AttributeError):  # an odd progress call is not worth a message
            pass

    def wait_index(self, timeout: float = 600.0) -> None:
        t0 = time.time()
        while self.indexing and time.time() - t0 < timeout:
            if self._index_thread is not None:
                self._index_thread.join(0.05)
            self.update(0.0)

    def _index_ready(self, idx) -> None:
        self.index = idx
        self._labels_cache.clear()
        n_err = len(getattr(idx, "errors", []) or [])
        if not idx.entries and not n_err:
            self.warn(f"{self.data_dir}: no motion files found in this folder or below it "
                      "(MocapSphere reads .bvh, .amc and their .gz; open another folder with File > Open folder)")
        elif not idx.entries:
            self.error(f"{self.data_dir}: none of its {n_err} files could be read; the Library lists why")
        else:
            failed = f", {n_err} failed (the Library lists why)" if n_err else ""
            self.info(f"indexed {len(idx.entries)} motions from {self.data_dir}{failed}")
        try:  # files not read (by reason) and frame-rate contradictions, as `mocapsphere index` prints them
            from mocapsphere_core.index_notes import index_notes

            for level, text in index_notes(idx):
                (self.warn if level == "warning" else self.info)(text)
        except Exception as exc:  # noqa: BLE001 - a fake or older index object: the notes are optional
            self.warn(f"index notes unavailable: {describe(exc)}")
        remember_folder(self.data_dir)
        if not self._restored:
            self._restored = True
            self.restore_autosave()
        # then what the user asked for while indexing ran (it wins over the autosave's clip)
        if self._pending_select is not None:
            e, f = self._pending_select
            self._pending_select = None
            self.select(e, frame=f)
        if self._pending_path is not None:
            path, self._pending_path = self._pending_path, None
            self.select_path(path)

    def entry_label(self, i: int) -> str | None:
        """The label of entry ``i`` (index entry's own, else the labels CSV by path or base name)."""
        cache = self._entry_labels
        if cache is None or cache[0] is not self.index:
            labs = []
            for e in self.index.entries:
                lab = getattr(e, "label", None)
                labs.append(lab or self.labels.get(e.path) or self.labels.get(Path(e.path).name))
            cache = self._entry_labels = (self.index, labs)
        return cache[1][i]

    def entry_name(self, i: int) -> str:
        """A short display name: the file stem without the prefix every file shares ("dataset-1_")."""
        cache = self._entry_names
        if cache is None or cache[0] is not self.index:
            stems = [Path(e.path).stem for e in self.index.entries]
            prefix = os.path.commonprefix(stems) if len(stems) > 1 else ""
            cut = max(prefix.rfind("_"), prefix.rfind("-"))
            prefix = prefix[:cut + 1] if cut >= 3 else ""
            cache = self._entry_names = (self.index, [shown(st[len(prefix):] or st) for st in stems])
        return cache[1][i]

    def entry_abs(self, i: int) -> str:
        return str(Path(self.data_dir) / self.index.entries[i].path)

    def find_entry(self, path: str | Path) -> int | None:
        """The entry whose relative path, absolute path or base name is ``path``."""
        if self.index is None:
            return None
        p = str(path)
        base = Path(p).name
        for i, e in enumerate(self.index.entries):
            if e.path == p or self.entry_abs(i) == p or str(Path(self.entry_abs(i)).resolve()) == p:
                return i
        hits = [i for i, e in enumerate(self.index.entries) if Path(e.path).name == base]
        return hits[0] if len(hits) == 1 else None

    def filtered_entries(self) -> list[int]:
        """Entries whose path or label contains the filter text (case-insensitive)."""
        if self.index is None:
            return []
        f = self.filter_text.strip().lower()
        key = (self.index, f)
        if self._filtered is not None and self._filtered[0] == key:
            return self._filtered[1]
        out = []
        for i, e in enumerate(self.index.entries):
            if not f or f in e.path.lower() or f in (self.entry_label(i) or "").lower():
                out.append(i)
        self._filtered = (key, out)
        return out

    def library_errors(self) -> list[tuple[str, str]]:
        """Files that failed to index, as (path, message)."""
        if self.index is None:
            return []
        out = []
        for err in getattr(self.index, "errors", []) or []:
            if isinstance(err, (tuple, list)) and len(err) >= 2:
                out.append((str(err[0]), str(err[1])))
            elif isinstance(err, dict):
                out.append((str(err.get("path", "")), str(err.get("message", err.get("error", "")))))
            else:
                msg = getattr(err, "error", None) or getattr(err, "message", None) or err
                out.append((str(getattr(err, "path", "") or ""), str(msg)))
        return out

    def _load_motion_abs(self, path: str):
        options = getattr(self, "index_options", None)
        if not options:
            return self.core.load_motion(path)
        from app.startup import motion_options

        return self.core.load_motion(path, **motion_options(options, self.data_dir, path))
