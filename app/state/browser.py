"""``BrowserState``: the browser's whole UI state, composed of parts with their own data that share one
message log, plus the table of user actions that coordinate them.

Parts (each built alone in tests/test_app_parts.py): ``messages`` (:class:`MessageLog`), ``library``
(:class:`Library`), ``playback`` (:class:`Playback`), ``session`` (:class:`QuerySession`, the query
being edited), ``results`` (:class:`Results`), ``evaluation`` (:class:`Evaluation`), ``history``
(:class:`UndoHistory`). Actions are functions of the state in the action modules (``folders``,
``clips``, ``keyposes``, ``query``, ``persistence``, ``undo``, ``exports``, ``dropping``, ``script``),
bound below as methods so that a click, a test and a script call the same code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from app.state import clips, dropping, exports, folders, keyposes, persistence, query, script
from app.state import undo as undoing
from app.state.evaluation import Evaluation
from app.state.library import Library
from app.state.messages import MessageLog
from app.state.playback import Playback
from app.state.results import Results
from app.state.session import QuerySession
from app.state.undo import UndoHistory
from app.state.userdirs import cache_dir
from mocapsphere_core.protocols import ResultLike
from mocapsphere_core.query import run_query as core_run_query


class BrowserState:
    """Everything the browser shows: its parts, the autosave's bookkeeping, and every user action."""

    def __init__(self, *, autosave_path: Path | None = None, workers: int | None = None):
        self.messages = MessageLog()
        self.library = Library(self.messages, workers=workers)
        self.playback = Playback(self.library, self.messages)
        self.session = QuerySession()
        self.results = Results(self.library, self.messages)
        self.evaluation = Evaluation(self.library, self.results, self.messages)
        # the query engine: the core's run_query, or the --ray cluster's (app.window); the one core
        # function that is chosen at run time, every other core call is a plain import
        self.engine: Callable[..., ResultLike] = core_run_query
        self.history = UndoHistory()
        self.query_job: query.QueryJob | None = None  # a query computing on a thread (query.run_soon)
        # autosave and query files
        self.autosave_path = autosave_path if autosave_path is not None else cache_dir() / "autosave-query.json"
        self.dirty = False  # the query changed since the last autosave
        self.restored = False  # the open folder's autosaved query was looked at
        self.no_restore = False  # --no-restore: never bring back an autosaved query
        self.last_query_file: str | None = None  # offered by File > Load and Save

    def update(self, dt: float) -> None:
        """Advance clocks and pick up finished background work; called once per UI frame."""
        if self.library.poll() is not None:
            folders.index_ready(self)
        query.poll(self)
        self.evaluation.poll()
        self.playback.clock.advance(dt)
        self.results.grid_clock.advance(dt)

    # -- actions (functions of the state in the action modules) -------------------------------
    open_library = folders.open_library
    wait_index = folders.wait_index
    select = clips.select
    select_path = clips.select_path
    set_selection = clips.set_selection
    query_frame_range = clips.query_frame_range
    open_result = clips.open_result
    mark_new_pose = keyposes.mark_new_pose
    mark_example = keyposes.mark_example
    delete_pose = keyposes.delete_pose
    delete_example = keyposes.delete_example
    move_pose = keyposes.move_pose
    jump_to_pose = keyposes.jump_to_pose
    clear_poses = keyposes.clear_poses
    suggest_poses = keyposes.suggest_poses
    pose_centres = keyposes.pose_centres
    set_delta = query.set_delta
    set_threshold = query.set_threshold
    set_method = query.set_method
    suggest_delta = query.suggest_delta
    build_query = query.build_query
    run_query = query.run
    run_query_soon = query.run_soon
    query_dict = persistence.query_dict
    save_query = persistence.save_query
    load_query = persistence.load_query
    autosave = persistence.autosave
    restore_autosave = persistence.restore_autosave
    change = undoing.change
    snapshot = undoing.snapshot
    undo = undoing.undo
    redo = undoing.redo
    export_results = exports.export_results
    export_segments = exports.export_segments
    drop = dropping.drop
    dispatch = script.dispatch

    # -- read-outs that combine parts --------------------------------------------------------

    def cover_labels(self, entry: int):
        """Per-frame cover labels of ``entry`` at the session's delta (:meth:`Results.cover_labels`)."""
        return self.results.cover_labels(entry, self.session.delta)

    def scores(self) -> tuple[float, float, float] | None:
        """(precision, recall, F1) of the rows shown against the query clip's label."""
        return self.evaluation.scores(self.session.query_entry)
