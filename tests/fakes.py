"""In-memory stand-ins for a LibraryIndex (the duck-typed interface the query, robust and evaluate
modules read), so their tests need no files: ``entries`` with path / frames / frame_time /
first_frame, ``features (total_frames, d)``, ``starts (motions + 1,)``, optional ``channels``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class FakeEntry:
    path: str
    frames: int
    frame_time: float = 1 / 30
    first_frame: int = 0
    label: str | None = None


@dataclass
class FakeIndex:
    data_dir: Path
    entries: list
    features: np.ndarray
    starts: np.ndarray
    channels: np.ndarray | None = None  # (total_frames, 4) motion channels; None: computed from files
