"""The browser's UI state: plain Python objects, no GL, testable on their own.

Panels draw this state and call its methods (the *actions*); the window only feeds it time and input.
Everything a user does goes through :class:`BrowserState`, so tests and the scripted mode drive the very
same code paths as clicks do.  Errors from the core (bad files, folders, query files) become
:class:`Message` entries and never escape an action.

Core functions are injected (:class:`Core`) so the state can be unit-tested with small fakes.

One module per concept; ``BrowserState`` (``browser``) composes their action mixins:
``library`` (background indexing, labels), ``playback`` (selection and clock), ``keyposes``, ``query``
(delta, running), ``results`` (rows, cover labels, grid paging), ``evaluation``, ``persistence`` (query
files, autosave), ``exports``, ``script``; plus ``suggestions``, ``motion_cache``, ``messages``, ``core``
and ``userdirs`` (the cache folder).
"""

from app.state.browser import BrowserState
from app.state.core import Core
from app.state.evaluation import prf
from app.state.keyposes import KeyPose
from app.state.library import read_labels_csv
from app.state.messages import Message
from app.state.motion_cache import MotionCache
from app.state.results import GRID_TILES, ResultRow
from app.state.suggestions import (best_f1_delta, cluster_key_poses, suggest_delta_from_poses,
                                   suggest_key_poses)
from app.state.userdirs import cache_dir

__all__ = [
    "GRID_TILES", "BrowserState", "Core", "KeyPose", "Message", "MotionCache", "ResultRow", "best_f1_delta",
    "cache_dir", "cluster_key_poses", "prf", "read_labels_csv", "suggest_delta_from_poses", "suggest_key_poses",
]
