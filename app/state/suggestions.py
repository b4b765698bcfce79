"""Suggestions for key poses and delta: the core's when it offers them, else local fallbacks."""

from __future__ import annotations

import numpy as np


def suggest_key_poses(features: np.ndarray, start: int, end: int, p: int = 4, *,
                      frame_time: float | None = None, first_frame: int = 0) -> list[list[int]]:
    """Propose ``p`` key poses in ``[start, end]`` of a clip's ``(frames, 24)`` features.

    Returns per pose its example frames (Remark-Sequence order).  Delegates to
    ``mocapsphere_core.suggest.suggest_key_poses`` (cycle-aware, marks each pose in every steady cycle)
    when the core has it; otherwise :func:`cluster_key_poses`, one frame per pose.
    """
    try:
        from mocapsphere_core.suggest import suggest_key_poses as core_suggest
    except ImportError:
        core_suggest = None
    if core_suggest is not None and frame_time:
        try:
            sug = core_suggest(features, frame_time, poses=int(p), frame_range=(int(start), int(end)),
                               first_frame=int(first_frame))
            poses = [sorted({int(f) for f in fs}) for fs in sug.key_poses if len(fs)]
            if poses:
                return poses
        except Exception:  # a core change or an odd clip: the local rule still answers
            pass
    return [[f] for f in cluster_key_poses(features, start, end, p)]


def cluster_key_poses(features: np.ndarray, start: int, end: int, p: int = 4) -> list[int]:
    """``p`` key-pose frames in ``[start, end]``: k-means on the range's feature trajectory.

    Farthest-point seeding (deterministic) puts the seeds at the trajectory's extremes; each cluster is
    represented by its frame nearest the centre, returned in time order (the Remark Sequence's order).
    """
    start, end = sorted((int(start), int(end)))
    x = np.asarray(features[start : end + 1], dtype=np.float64)
    n = len(x)
    if n == 0:
        return []
    p = max(1, min(int(p), n))
    # farthest-point seeds from the range's first frame: spread over the trajectory's extremes
    seeds = [0]
    d = np.linalg.norm(x - x[0], axis=1)
    for _ in range(1, p):
        i = int(np.argmax(d))
        seeds.append(i)
        d = np.minimum(d, np.linalg.norm(x - x[i], axis=1))
    centres = x[seeds].copy()
    for _ in range(20):  # Lloyd iterations, vectorised over frames
        dist = np.linalg.norm(x[:, None, :] - centres[None, :, :], axis=2)
        lab = np.argmin(dist, axis=1)
        new = np.array([x[lab == k].mean(axis=0) if np.any(lab == k) else centres[k] for k in range(p)])
        if np.allclose(new, centres):
            break
        centres = new
    dist = np.linalg.norm(x[:, None, :] - centres[None, :, :], axis=2)
    reps = sorted({int(np.argmin(dist[:, k])) for k in range(p)})
    return [start + r for r in reps]


def suggest_delta_from_poses(centres: list[np.ndarray]) -> float | None:
    """A delta from the query's own poses: the core's ``default_delta`` (half the median distance between
    centres of different poses, so typical cover domains do not overlap); half the smallest such
    distance when the core is not importable.

    ``centres``: per pose an ``(m_k, 24)`` array.  ``None`` with fewer than two poses.
    """
    if len(centres) < 2:
        return None
    try:  # the core's own default (half the median distance between different poses' centres)
        from mocapsphere_core.query import default_delta

        return float(default_delta(centres))
    except ImportError:  # pragma: no cover - core not importable
        pass
    best = np.inf
    for a in range(len(centres)):
        for b in range(a + 1, len(centres)):
            d = np.linalg.norm(centres[a][:, None, :] - centres[b][None, :, :], axis=2)
            best = min(best, float(d.min()))
    if not np.isfinite(best) or best <= 0:
        return None
    return round(0.5 * best, 3)


def best_f1_delta(curve: dict[str, np.ndarray]) -> float | None:
    """The delta of the best F1 on a precision-recall sweep (``delta``, ``f1`` arrays)."""
    if not curve or len(curve.get("delta", ())) == 0:
        return None
    f1 = np.asarray(curve["f1"], dtype=float)
    if not np.any(f1 > 0):
        return None
    return float(np.asarray(curve["delta"])[int(np.argmax(f1))])
