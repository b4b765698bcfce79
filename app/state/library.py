"""The motion library part: background indexing, labels, entry names, the filtered list and the motion
cache. It owns its data and writes to the shared message log; it knows nothing of the query, the clip
view or the results (testable alone: tests/test_app_parts.py).
"""

from __future__ import annotations

import os
import posixpath
import queue
import threading
import traceback
from pathlib import Path
from typing import Any

from app.state.messages import USER_ERRORS, MessageLog, describe
from app.state.motion_cache import MotionCache
from app.state.text import shown
from mocapsphere_core.errors import MocapError
from mocapsphere_core.evaluate import read_labels
from mocapsphere_core.index import IndexCancelled, LibraryIndex, build_index
from mocapsphere_core.index_notes import index_notes
from mocapsphere_core.motion import Motion, load_motion


def read_labels_csv(path: Path) -> dict[str, str]:
    """``file -> label`` from a labels CSV: the core's reader (``label`` column, else Bandai's ``content``)."""
    try:
        return read_labels(path, "label")
    except MocapError:  # no 'label' column: Bandai's 'content'
        return read_labels(path, "content")


class Library:
    """The open library: ``data_dir``, ``index`` (a ``LibraryIndex`` or ``None``), ``indexing``, ``progress``
    (done, total) and ``progress_file``, ``labels`` (file -> label from a labels CSV), ``filter_text``,
    ``index_options`` (the ``build_index`` options it was opened with) and ``motions`` (a
    :class:`MotionCache` of its files).

    :meth:`open` starts indexing on a worker thread; :meth:`poll` (once per frame) picks up the finished
    index and reports it to the message log; :meth:`stop` (as the browser quits) cancels a run.
    """

    def __init__(self, messages: MessageLog, *, workers: int | None = None):
        self.messages = messages
        self.workers = workers
        self.data_dir: Path | None = None
        self.index_options: dict = {}
        self.index: LibraryIndex | None = None
        self.indexing = False
        self.progress: tuple[int, int] = (0, 0)
        self.progress_file = ""
        self.labels: dict[str, str] = {}
        self.filter_text = ""
        self.motions = MotionCache(self.load_motion)
        self._thread: threading.Thread | None = None
        self._cancel = threading.Event()  # set by stop(): the indexing run ends without writing
        self._done: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._entry_labels: tuple[LibraryIndex, list[str | None]] | None = None
        self._entry_names: tuple[LibraryIndex, list[str]] | None = None
        self._filtered: tuple[tuple[LibraryIndex, str], list[int]] | None = None

    # -- opening -----------------------------------------------------------------------------

    def can_open(self, folder: Path) -> bool:
        """True when ``folder`` can be opened now (a message says why not)."""
        if not folder.is_dir():
            self.messages.error(f"{folder}: not a readable folder")
            return False
        if self.indexing:
            self.messages.warn("indexing already running; wait for it to finish")
            return False
        return True

    def open(self, folder: Path, options: dict) -> None:
        """Forget the open folder and index ``folder`` in the background (cached, incremental) with the
        ``build_index`` ``options`` (``frame_time``, ``fps_table``, ``skeletons``, ``asf``)."""
        self.forget()
        self.index_options = dict(options)
        self.data_dir = folder.resolve()
        for cand in (folder / "labels.csv", folder.parent / "labels.csv"):
            if cand.is_file():
                try:
                    self.labels = read_labels_csv(cand)
                except USER_ERRORS as exc:
                    self.messages.warn(f"{cand}: labels not read: {describe(exc)}")
                break
        self.indexing = True
        self.progress = (0, 0)
        data_dir, opts = self.data_dir, dict(self.index_options)
        cancel = self._cancel = threading.Event()

        def run():
            try:  # the core caches the index per folder and re-reads only new or changed files
                idx = build_index(data_dir, None, workers=self.workers, progress=self._on_progress,
                                  cancel=cancel, **opts)
                self._done.put(("ok", idx))
            except IndexCancelled:
                self._done.put(("cancelled", ""))
            except Exception as exc:  # noqa: BLE001 - the worker thread reports every failure, never dies silently
                self._done.put(("error", f"{folder}: indexing failed: {describe(exc)}"))
                traceback.print_exc()

        self._thread = threading.Thread(target=run, name="indexer", daemon=True)
        self._thread.start()

    def forget(self) -> None:
        """No folder open."""
        self.index, self.data_dir, self.labels = None, None, {}
        self._entry_labels = self._entry_names = self._filtered = None

    def _on_progress(self, done: int, total: int, path: str = "") -> None:
        """``build_index``'s progress callback (done, total, path)."""
        self.progress_file = str(path)
        self.progress = (int(done), int(total))

    def join(self, timeout: float) -> None:
        """Wait up to ``timeout`` seconds for the indexing thread."""
        if self._thread is not None:
            self._thread.join(timeout)

    def stop(self, timeout: float) -> None:
        """Cancel a running index build and wait up to ``timeout`` seconds for it to end (as the
        browser quits): the files being read finish, nothing is written, no temporary file stays.
        Before this, a quit mid-index left ``features-*.npy.tmp`` in the index folder (the daemon
        thread died inside the write) and waited for every file of the build to be read first."""
        self._cancel.set()
        self.join(timeout)

    def poll(self) -> LibraryIndex | None:
        """The index when it has just been built (reported to the log), else ``None``."""
        try:
            status, value = self._done.get_nowait()
        except queue.Empty:
            return None
        self.indexing = False
        if status == "cancelled":
            return None
        if status != "ok":
            self.messages.error(value)
            return None
        idx: LibraryIndex = value
        self.index = idx
        n_err = len(idx.errors)
        if not idx.entries and not n_err:
            self.messages.warn(f"{self.data_dir}: no motion files found in this folder or below it (MocapSphere "
                               "reads .bvh, .amc and their .gz; open another folder with File > Open folder)")
        elif not idx.entries:
            self.messages.error(f"{self.data_dir}: none of its {n_err} files could be read; the Library lists why")
        else:
            failed = f", {n_err} failed (the Library lists why)" if n_err else ""
            self.messages.info(f"indexed {len(idx.entries)} motions from {self.data_dir}{failed}")
        for level, text in index_notes(idx):  # files not read and frame-rate contradictions, as the CLI prints
            (self.messages.warn if level == "warning" else self.messages.info)(text)
        return idx

    # -- entries -----------------------------------------------------------------------------

    def entries(self) -> list:
        """The open index's entries (``[]`` while none is open)."""
        return [] if self.index is None else self.index.entries

    def entry_path(self, i: int) -> str:
        """Entry ``i``'s path relative to the folder."""
        return self.entries()[i].path

    def entry_label(self, i: int) -> str | None:
        """The label of entry ``i`` from the labels CSV (by relative path or base name)."""
        if self.index is None:
            return None
        cache = self._entry_labels
        if cache is None or cache[0] is not self.index:
            # posixpath, not Path: entry paths are POSIX strings, and 7,840 Path objects took ~0.1 s
            labs = [self.labels.get(e.path) or self.labels.get(posixpath.basename(e.path))
                    for e in self.index.entries]
            cache = self._entry_labels = (self.index, labs)
        return cache[1][i]

    def entry_name(self, i: int) -> str:
        """A short display name: the file stem without the prefix every file shares ("dataset-1_")."""
        if self.index is None:
            return ""
        cache = self._entry_names
        if cache is None or cache[0] is not self.index:
            stems = [posixpath.splitext(posixpath.basename(e.path))[0] for e in self.index.entries]
            prefix = os.path.commonprefix(stems) if len(stems) > 1 else ""
            cut = max(prefix.rfind("_"), prefix.rfind("-"))
            prefix = prefix[:cut + 1] if cut >= 3 else ""
            cache = self._entry_names = (self.index, [shown(st[len(prefix):] or st) for st in stems])
        return cache[1][i]

    def entry_abs(self, i: int) -> str:
        return str(Path(self.data_dir or ".") / self.entry_path(i))

    def find_entry(self, path: str | Path) -> int | None:
        """The entry whose relative path, absolute path or base name is ``path``."""
        p = str(path)
        base = Path(p).name
        entries = self.entries()
        for i, e in enumerate(entries):
            if e.path == p or self.entry_abs(i) == p or str(Path(self.entry_abs(i)).resolve()) == p:
                return i
        hits = [i for i, e in enumerate(entries) if Path(e.path).name == base]
        return hits[0] if len(hits) == 1 else None

    def entry_at(self, path: Path) -> int | None:
        """The entry that IS this file (same resolved path; a base name is not enough)."""
        if self.data_dir is None:
            return None
        target = path.resolve()
        return next((i for i in range(len(self.entries())) if Path(self.entry_abs(i)).resolve() == target), None)

    def filtered_entries(self) -> list[int]:
        """Entries whose path or label contains the filter text (case-insensitive)."""
        if self.index is None:
            return []
        f = self.filter_text.strip().lower()
        key = (self.index, f)
        if self._filtered is not None and self._filtered[0] == key:
            return self._filtered[1]
        out = [i for i, e in enumerate(self.index.entries)
               if not f or f in e.path.lower() or f in (self.entry_label(i) or "").lower()]
        self._filtered = (key, out)
        return out

    def failed_files(self) -> list[tuple[str, str]]:
        """Files that failed to index, as (path, message)."""
        return [] if self.index is None else [(str(e.path), str(e.error)) for e in self.index.errors]

    def load_motion(self, path: str) -> Motion:
        """One of the library's files, read with the options it was indexed with."""
        if not self.index_options:
            return load_motion(path)
        from app.startup import motion_options

        return load_motion(path, **motion_options(self.index_options, self.data_dir, path))
