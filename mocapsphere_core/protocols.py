"""Typed interfaces between the index, the methods and their callers (the app, the CLI, evaluate).

Nothing here has behaviour: these are the attributes the code relies on, so a type checker (and a
reader) sees what an index and a result must provide. ``index.LibraryIndex`` and
``methods.base.CoverResult`` are the implementations; tests use the real in-memory index
(``index.index_from_features``), not stand-ins.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np


class EntryLike(Protocol):
    path: str
    frames: int
    frame_time: float
    first_frame: int


@runtime_checkable
class IndexLike(Protocol):
    """What a method reads from a library index."""

    data_dir: Path
    path: Path | None
    entries: list
    starts: np.ndarray  # (motions + 1,) int64

    @property
    def features(self) -> np.ndarray: ...  # (total_frames, 24) float32

    def array(self, name: str) -> np.ndarray: ...  # (total_frames, k) float32 frame array

    def has_array(self, name: str) -> bool: ...

    def motion_array(self, name: str, i: int) -> np.ndarray: ...

    def row_tables(self) -> tuple[np.ndarray, np.ndarray]: ...  # (valid bool, motion int32), (total_frames,)

    def frame_times(self) -> np.ndarray: ...  # (motions,) float64

    def find(self, path) -> int | None: ...

    def derived(self, key, compute) -> Any: ...  # compute() once per index object and key, then kept


@runtime_checkable
class ResultLike(Protocol):
    """What the app, the CLI and evaluate read from a method's result.

    ``delta`` is the threshold value ``at_delta(None)`` uses (what the app's slider shows);
    ``auto_delta`` the method's automatic value (scale 1), so ``delta / auto_delta`` is the slider's
    scale, recorded in a query file as ``radius_scale`` by methods whose slider scales.
    """

    method: str
    delta: float
    auto_delta: float
    entries: list
    files: list[str]
    poses: int
    ranked_by: str  # what orders the matches: "score", "verified", "pose_distance"
    any_order: bool  # the key poses match in any order (a long window that does not repeat)

    def at_delta(self, delta=None) -> list: ...

    def match_kinds(self, delta=None) -> np.ndarray: ...

    def ranking(self, delta=None) -> np.ndarray: ...

    def labels(self, delta=None) -> np.ndarray: ...

    def labels_for(self, entry_index: int, delta=None) -> np.ndarray: ...

    def to_json(self, delta=None) -> dict: ...
