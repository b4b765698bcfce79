"""The paper's method (Wei, Xiao, Zhang, Liu), exactly: one radius ``delta`` for every key pose's
balls, a frame labelled with its nearest pose when that lies within ``delta``, "similar" when the
simplified Cover Sequence contains ``[1..p]``, "main similar" when it contains a part sequence.
Pinned by tests/golden/paper_results.json.
"""

from __future__ import annotations

import numpy as np

from ..cover import nearest_pose_distances, pose_minimum
from ..radii import default_delta
from ..protocols import IndexLike
from .base import CoverResult, QueryClip, features_row_sq, invalid_rows
from .registry import Method, register_method

NAME = "paper"


class PaperResult(CoverResult):
    """The paper's method over one index: per-row nearest pose kept, matches for any delta on demand.

    Attributes:
        nearest: ``(total_frames,)`` int16 1-based nearest pose (ties: lower pose number).
        min_distance: ``(total_frames,)`` float32, its distance; ``inf`` on rows before ``first_frame``.
        delta: the query's delta, or :func:`radii.default_delta` when it gave none.
        centres: the key poses' centres, per pose ``(m_k, 24)``.
    """

    method = NAME

    def __init__(self, index, query, centres, nearest: np.ndarray, min_distance: np.ndarray, delta: float,
                 auto_delta: float):
        super().__init__(index, query, len(centres), delta, auto_delta)
        self.centres = centres
        self.nearest = nearest
        self.min_distance = min_distance

    def covered(self, delta):
        rows = np.flatnonzero(self.min_distance <= np.float32(delta))
        return rows, self.nearest[rows]

    def closeness(self, delta, rows, labels):
        return 1.0 - self.min_distance[rows].astype(np.float64) / delta

    def frame_values(self):
        return self.min_distance

    def _all_distances(self):
        return nearest_pose_distances(self.index.features, self.centres)


def run(index: IndexLike, query, clip: QueryClip) -> PaperResult:
    """The paper's hyper-sphere cover matcher (it needs only the centres, not the whole clip)."""
    centres = clip.feature_centres(index)
    features = index.features
    nearest, min_distance = pose_minimum(features, centres, row_sq=features_row_sq(index),
                                         invalid=invalid_rows(index))
    auto = default_delta(centres)
    delta = query.delta if query.delta is not None else auto
    return PaperResult(index, query, centres, nearest, min_distance, delta, auto)


METHOD = register_method(Method(
    name=NAME, run=run, arrays=("features",), slider="delta", label="paper (exact)",
    description="the paper's hyper-sphere cover: one radius delta, Remark / part sequences"))
