"""The browser's UI state: plain Python objects, no GL, testable on their own.

Panels draw this state and call its methods (the *actions*); the window only feeds it time and input.
Everything a user does goes through :class:`BrowserState`, so tests and the scripted mode drive the very
same code paths as clicks do. Errors from the core (bad files, folders, query files) become
:class:`Message` entries and never escape an action. The state calls ``mocapsphere_core`` directly (one
way: no injected adapter); tests run it on real files.

``BrowserState`` (``browser``) composes parts with their own data, sharing one :class:`MessageLog`:
``library`` (background indexing, labels, filter), ``playback`` (the clip view and its clock),
``session`` (the query being edited), ``results`` (rows, cover labels, grid paging), ``evaluation``
(P/R/F1, the delta sweep), ``undo.UndoHistory``; and the action modules whose functions it binds as
methods: ``folders``, ``clips``, ``keyposes``, ``query``, ``persistence`` (query files, autosave),
``undo``, ``exports``, ``dropping``, ``script``. Plus ``suggestions``, ``motion_cache``, ``recent`` (the
remembered libraries), ``outputs``, ``userdirs`` (the cache folder), ``validate``, ``text``.
"""

from app.state.browser import BrowserState
from app.state.evaluation import Evaluation, prf
from app.state.keyposes import KeyPose
from app.state.library import Library, read_labels_csv
from app.state.messages import Message, MessageLog
from app.state.motion_cache import MotionCache
from app.state.playback import Playback
from app.state.results import GRID_TILES, ResultRow, Results
from app.state.session import QuerySession
from app.state.suggestions import (best_f1_delta, cluster_key_poses, suggest_delta_from_poses,
                                   suggest_key_poses)
from app.state.userdirs import cache_dir

__all__ = [
    "GRID_TILES", "BrowserState", "Evaluation", "KeyPose", "Library", "Message", "MessageLog", "MotionCache",
    "Playback", "QuerySession", "ResultRow", "Results", "best_f1_delta", "cache_dir", "cluster_key_poses", "prf",
    "read_labels_csv", "suggest_delta_from_poses", "suggest_key_poses",
]
