"""Suggestions for key poses and delta, from the core's rules (``mocapsphere_core.suggest``,
``mocapsphere_core.query.default_delta``) plus the best-F1 delta of the app's own sweep."""

from __future__ import annotations

import numpy as np

from mocapsphere_core.errors import MocapError
from mocapsphere_core.query import default_delta
from mocapsphere_core.suggest import cluster_key_poses
from mocapsphere_core.suggest import suggest_key_poses as core_suggest


def suggest_key_poses(features: np.ndarray, start: int, end: int, p: int = 4, *,
                      frame_time: float | None = None, first_frame: int = 0) -> list[list[int]]:
    """Propose ``p`` key poses in ``[start, end]`` of a clip's ``(frames, 24)`` features.

    Returns per pose its example frames (Remark-Sequence order).  Delegates to
    ``mocapsphere_core.suggest.suggest_key_poses`` (cycle-aware, marks each pose in every steady cycle)
    when the clip's frame time is known; otherwise (or if it finds nothing) the core's
    :func:`~mocapsphere_core.suggest.cluster_key_poses`, one frame per pose.
    """
    if frame_time:
        try:
            sug = core_suggest(features, frame_time, poses=int(p), frame_range=(int(start), int(end)),
                               first_frame=int(first_frame))
            poses = [sorted({int(f) for f in fs}) for fs in sug.key_poses if len(fs)]
            if poses:  # time order of their first examples (a rotation of a cycle's phase order)
                return sorted(poses, key=lambda fs: fs[0])
        except MocapError:  # a clip the periodic rule cannot read (too short, no steady cycle)
            pass
    return [[f] for f in cluster_key_poses(features, start, end, p)]


def suggest_delta_from_poses(centres: list[np.ndarray]) -> float | None:
    """A delta from the query's own poses: the core's ``default_delta`` (half the median distance between
    centres of different poses, so typical cover domains do not overlap).

    ``centres``: per pose an ``(m_k, 24)`` array.  ``None`` with fewer than two poses.
    """
    if len(centres) < 2:
        return None
    return float(default_delta(centres))


def best_f1_delta(curve: dict[str, np.ndarray]) -> float | None:
    """The delta of the best F1 on a precision-recall sweep (``delta``, ``f1`` arrays)."""
    if not curve or len(curve.get("delta", ())) == 0:
        return None
    f1 = np.asarray(curve["f1"], dtype=float)
    if not np.any(f1 > 0):
        return None
    return float(np.asarray(curve["delta"])[int(np.argmax(f1))])
