"""``BrowserState``: the browser's whole UI state, composed of one mixin per concept.

``__init__`` lists every attribute in one place; the mixins in the sibling modules hold the actions.
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path

import numpy as np

from app.clock import PlaybackClock, SharedClock
from app.state.core import Core
from app.state.dropping import DropActions
from app.state.evaluation import EvaluationActions
from app.state.exports import ExportActions
from app.state.keyposes import KeyPoseActions
from app.state.library import LibraryActions
from app.state.messages import Message, MessageLog
from app.state.motion_cache import MotionCache
from app.state.persistence import PersistenceActions
from app.state.playback import PlaybackActions
from app.state.query import QueryActions
from app.state.results import GRID_TILES, ResultActions, ResultRow
from app.state.script import ScriptActions
from app.state.session import QuerySession, SessionField
from app.state.undo import UndoActions, UndoHistory
from app.state.userdirs import cache_dir


class BrowserState(MessageLog, LibraryActions, PlaybackActions, KeyPoseActions, QueryActions, ResultActions,
                   EvaluationActions, PersistenceActions, ExportActions, ScriptActions, UndoActions,
                   DropActions):
    """Everything the browser shows; every user action is a method here.

    Library: ``data_dir``, ``index`` (a ``LibraryIndex`` or ``None``), ``indexing``, ``progress``
    (done, total), ``labels`` (base file name -> label), ``filter_text``.
    Clip view: ``selected`` (entry index), ``motion`` (a ``Motion``), ``clock`` (:class:`PlaybackClock`),
    ``selection`` (inclusive frame range of the query clip or ``None``).
    Query: ``key_poses`` (list of :class:`KeyPose` in Remark-Sequence order), ``delta``, ``method``
    ("robust" or "paper"), ``radius_scale`` (robust), ``result`` (the core ``QueryResult`` or
    ``RobustResult``), ``rows`` (ranked :class:`ResultRow` at the current delta).
    Grid: ``grid_clock`` (:class:`SharedClock`), ``grid_page``.
    """

    # the query session's fields under their old names (see app.state.session)
    key_poses = SessionField()
    query_entry = SessionField()
    query_clip = SessionField()
    query_range = SessionField()
    delta = SessionField()
    method = SessionField()
    radius_scale = SessionField()
    robust_delta = SessionField()
    _auto_delta = SessionField("auto_delta")
    _paper_delta = SessionField("paper_delta")

    def __init__(self, core: Core | None = None, *, autosave_path: Path | None = None, workers: int | None = None):
        self.core = core or Core.real()
        self.messages: list[Message] = []
        self.workers = workers
        # library
        self.data_dir: Path | None = None
        self.index_options: dict = {}  # build_index options of the open library (app.startup)
        self.index = None
        self.indexing = False
        self.progress: tuple[int, int] = (0, 0)
        self.progress_file: str = ""
        self.labels: dict[str, str] = {}
        self.filter_text = ""
        self._index_thread: threading.Thread | None = None
        self._entry_labels = None  # (index, labels per entry)
        self._entry_names = None  # (index, display names per entry)
        self._filtered = None  # ((index, filter), entries)
        self._index_done: queue.Queue = queue.Queue()
        self.motions = MotionCache(self._load_motion_abs)
        # clip view
        self.selected: int | None = None
        self.motion = None
        self.clock = PlaybackClock()
        self.selection: tuple[int, int] | None = None
        self._pending_select: tuple[int, int | None] | None = None
        self._pending_path: str | None = None
        # the query being edited: a part with its own data (app.state.session); its fields keep their names here
        self.session = QuerySession()
        self.result = None
        self.rows: list[ResultRow] = []
        self.last_delta_ms = 0.0
        self.last_query_ms = 0.0
        self.pr_curve: dict[str, np.ndarray] | None = None
        self.result_selected: int | None = None
        self._labels_cache: dict[tuple[int, float], np.ndarray] = {}
        # undo / redo of every query change
        self.history = UndoHistory()
        self._changing = False
        # grid
        self.view_mode = "clip"  # what the 3D viewport shows: "clip" or "grid" (side by side)
        self.grid_clock = SharedClock()
        self.grid_page = 0
        self.tiles = GRID_TILES
        # autosave
        self.autosave_path = autosave_path if autosave_path is not None else cache_dir() / "autosave-query.json"
        self._dirty = False
        self._restored = False
        self.last_query_file: str | None = None  # offered by File > Load and Save
        self._no_restore = False  # --no-restore: never bring back an autosaved query

    # -- per frame ---------------------------------------------------------------------------

    def update(self, dt: float) -> None:
        """Advance clocks and pick up finished background work; called once per UI frame."""
        try:
            status, value = self._index_done.get_nowait()
        except queue.Empty:
            pass
        else:
            self.indexing = False
            if status == "ok":
                self._index_ready(value)
            else:
                self.error(value)
        self.clock.advance(dt)
        self.grid_clock.advance(dt)
