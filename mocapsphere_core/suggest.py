"""Key-pose suggestion and the automatic cover radius, from the query clip alone (never from labels).

A careful user marks poses that are distinct, in temporal order, and cover the motion's phases, and for a
repeated motion (a walk) marks each pose in every cycle. :func:`suggest_key_poses` does the same:

1. **Cycle.** The clip's self-distance ``D(L) = mean_t ||f[t] - f[t+L]||`` over lags ``L`` from
   ``MIN_PERIOD_S`` to ``MAX_PERIOD_S`` seconds, relative to the mean distance between frames far apart,
   tells whether the clip repeats (``D(L)/D_ref <= CYCLIC_RATIO``) and its period (the first lag near the
   best). Lags in seconds make this frame-rate independent.
2. **Window.** Cyclic: the one-period window ``[s, s+L)`` whose frames best repeat one period later (the
   steadiest cycle, away from starts and stops). Otherwise the whole range. A cyclic clip whose heading
   changes by a quarter turn or so over the range (``root_checks.turns``: a walk that turns a corner; needs
   the clip's ``channels``) keeps its poses from the steadiest cycle but reports the whole range as its
   window: the body frame removes facing, so the steadiest cycle of a turning walk is a straight one and
   the turn, which is what the clip is about, would be left out of the query.
3. **Poses.** The window is cut into ``p`` parts of equal pose change (arc length of the feature
   curve, so a still start or end counts little) and each part gives its medoid, the frame nearest the
   part's mean pose: representative poses, in temporal order, covering the motion's phases. Poses closer
   than ``MIN_POSE_DISTANCE`` to the previous pick are not taken.
4. **Centres.** Each pose is also marked at the same phase of every other steady cycle (refined to the
   nearest frame within a sixth of a period), and at its neighbours ``+-NEIGHBOUR_S`` seconds. The centres'
   spread then measures how much the pose varies in the clip itself.

:func:`suggest_delta` gives the app's "suggest delta" from the centres (``radii.py`` holds the rules).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import MocapError
from .root_checks import heading_change, turns
from .radii import auto_radii, default_delta  # noqa: F401  (auto_radii: re-exported, the app and tests use it here)

MIN_PERIOD_S = 0.4
MAX_PERIOD_S = 2.0
CYCLIC_RATIO = 0.5
DEFAULT_POSES = 3
ARC_STEP_S = 0.05
MIN_POSE_DISTANCE = 0.15
NEIGHBOUR_S = 0.04


@dataclass
class Suggestion:
    """Suggested key poses of one clip.

    ``key_poses[k]``: the clip frames marked as pose k+1 (its first frame is the pose's frame in the
    window; the others are the same pose in other cycles and its neighbours); ``window``: ``(start, end)``
    inclusive frames of the query (the steadiest cycle the poses were picked from, or the whole range of
    a clip that turns); ``period``: frames per cycle, or None when not cyclic.
    """

    key_poses: list[list[int]]
    window: tuple[int, int]
    period: int | None

    @property
    def cyclic(self) -> bool:
        return self.period is not None


def _self_distance(f: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """``(len(lags),)`` mean ``||f[t] - f[t+L]||`` for each lag (a loop over lags, vectorised over t)."""
    return np.array([np.linalg.norm(f[lag:] - f[:-lag], axis=1).mean() for lag in lags])


def detect_period(features: np.ndarray, frame_time: float) -> int | None:
    """Frames per cycle of ``(frames, d)`` features, or None when the clip does not repeat."""
    n = len(features)
    lo = max(1, int(round(MIN_PERIOD_S / frame_time)))
    hi = min(int(round(MAX_PERIOD_S / frame_time)), n - max(lo, n // 4))
    if hi < lo:
        return None
    f = np.asarray(features, np.float64)
    step = max(1, int(round(0.008 / frame_time)))  # 120 Hz -> every frame, finer data subsampled
    lags = np.arange(lo, hi + 1, step)
    d = _self_distance(f, lags)
    # Reference: distance between frames half the clip apart (unrelated phases), at least 1e-6.
    ref = float(np.linalg.norm(f[: n - n // 2] - f[n // 2: n // 2 + n - n // 2], axis=1).mean())
    ref = max(ref, float(np.linalg.norm(f - f.mean(0), axis=1).mean()) * np.sqrt(2), 1e-6)
    ratio = d / ref
    # A cycle is a DIP: the self-distance falls back, after rising, to a fraction of its peak so far
    # (a still clip with one gesture rises and never falls back, so it is not called cyclic).
    peak = np.maximum.accumulate(d)
    dip = d / np.maximum(peak, 1e-9)
    interior = np.r_[False, d[1:] <= d[:-1]] & np.r_[d[:-1] <= d[1:], True]
    ok = interior & (dip <= CYCLIC_RATIO) & (ratio <= CYCLIC_RATIO)
    if not ok.any():
        return None
    best = float(d[ok].min())
    # The first dip close to the best: the period, not a multiple of it.
    good = np.flatnonzero(ok & (d <= best * 1.25 + 1e-9))
    return int(lags[good[0]])


def _steady_start(f: np.ndarray, period: int) -> tuple[int, np.ndarray]:
    """The start of the steadiest cycle and the per-frame repeat error ``||f[t] - f[t+period]||``."""
    err = np.linalg.norm(f[period:] - f[:-period], axis=1)  # (n - period,)
    if err.size < period:
        return 0, err
    csum = np.concatenate([[0.0], np.cumsum(err)])
    window_err = csum[period:] - csum[:-period]  # mean error of each one-period window
    return int(np.argmin(window_err)), err


def _phase_medoids(f: np.ndarray, p: int, frame_time: float) -> list[int]:
    """``p`` row indices of ``f``: split it into ``p`` parts of equal pose change (arc length in feature
    space, measured over ``ARC_STEP_S`` steps so sensor noise in still parts adds little) and take each
    part's medoid (the frame nearest the part's mean pose). Consecutive picks closer than
    ``MIN_POSE_DISTANCE`` are merged (the later one is dropped)."""
    n = len(f)
    if n <= p:
        return list(range(n))
    step = max(1, int(round(ARC_STEP_S / frame_time)))
    move = np.linalg.norm(f[np.minimum(np.arange(n) + step, n - 1)] - f, axis=1) / step
    arc = np.r_[0.0, np.cumsum(move[:-1])]
    if arc[-1] <= 0:
        return [n // 2]
    edges = np.searchsorted(arc, arc[-1] * np.arange(1, p) / p)
    bounds = np.r_[0, edges, n]
    picks: list[int] = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b <= a:
            continue
        part = f[a:b]
        c = a + int(np.argmin(np.linalg.norm(part - part.mean(0), axis=1)))
        if not picks or np.linalg.norm(f[c] - f[picks[-1]]) >= MIN_POSE_DISTANCE:
            picks.append(c)
    return picks


def suggest_key_poses(features, frame_time: float, *, poses: int = DEFAULT_POSES, frame_range=None,
                      first_frame: int = 0, channels=None) -> Suggestion:
    """Suggest ``poses`` key poses of a clip (see the module docstring for the rule).

    Args:
        features: ``(frames, 24)`` limb features of the clip.
        frame_time: seconds per frame.
        poses: how many key poses (fewer come back when the range holds fewer distinct poses).
        frame_range: ``(start, end)`` inclusive frames to pick from (default: the whole clip).
        first_frame: frames before it are never used (a synthetic T-pose).
        channels: optional ``(frames, 4)`` root channels of the clip (``channels.py``); with them a
            cyclic clip that turns reports the whole range as its window (module docstring, rule 2).
    """
    features = np.asarray(features, np.float64)
    if features.ndim != 2 or len(features) == 0:
        raise MocapError(f"features must be (frames, dims) with frames >= 1, got {features.shape}")
    if poses < 1:
        raise MocapError(f"poses must be >= 1, got {poses}")
    lo, hi = (first_frame, len(features) - 1) if frame_range is None else frame_range
    lo = max(int(lo), int(first_frame))
    hi = min(int(hi), len(features) - 1)
    if hi < lo:
        raise MocapError(f"empty frame range {frame_range} (clip has {len(features)} frames)")
    f = features[lo:hi + 1]
    period = detect_period(f, frame_time)
    if period is not None:
        start, err = _steady_start(f, period)
        window = (start, min(start + period - 1, len(f) - 1))
    else:
        err = None
        window = (0, len(f) - 1)
    w = f[window[0]:window[1] + 1]
    picks = [window[0] + i for i in _phase_medoids(w, poses, frame_time)]
    picked = f[picks]
    # The distance to the nearest OTHER pose bounds how far a same-phase frame of another cycle may lie.
    others = np.linalg.norm(picked[:, None] - picked[None, :], axis=-1)
    np.fill_diagonal(others, np.inf)
    bound = 0.5 * others.min(1) if len(picks) > 1 else np.full(1, np.inf)
    nb = max(1, int(round(NEIGHBOUR_S / frame_time)))
    if period is not None and channels is not None and turns(heading_change(channels, frame_time, lo, hi)):
        window = (0, len(f) - 1)
    key_poses = []
    for k, t0 in enumerate(picks):
        frames = [t0]
        if period is not None:
            assert err is not None  # set with the period above
            steady = np.flatnonzero(err <= np.median(err) * 2.0) if err.size else np.zeros(0, int)
            reach = max(1, period // 6)
            for c in range(-len(f) // period - 1, len(f) // period + 2):
                if c == 0:
                    continue
                centre = t0 + c * period
                a, b = max(0, centre - reach), min(len(f) - 1, centre + reach)
                if b < a:
                    continue
                cand = a + int(np.argmin(np.linalg.norm(f[a:b + 1] - f[t0], axis=1)))
                near_steady = steady.size and np.min(np.abs(steady - cand)) <= period
                if near_steady and np.linalg.norm(f[cand] - f[t0]) <= bound[k]:
                    frames.append(cand)
        for t in list(frames):
            frames.extend(x for x in (t - nb, t + nb) if 0 <= x < len(f))
        key_poses.append([lo + t0] + sorted({lo + int(x) for x in frames} - {lo + t0}))
    # A frame may not belong to two poses (the query schema forbids it): keep it for the earlier pose.
    seen: set[int] = set()
    for k in range(len(key_poses)):
        key_poses[k] = [x for x in key_poses[k] if x not in seen] or [lo + picks[k]]
        seen.update(key_poses[k])
    return Suggestion(key_poses, (lo + window[0], lo + window[1]), period)


def suggest_delta(centres, method: str = "robust") -> tuple[float, np.ndarray]:
    """The app's "suggest delta": ``(delta, radii (p,))`` from the centres alone.

    ``"robust"``: the per-pose :func:`auto_radii` and their mean (the robust result's ``delta``, which its
    ``at_delta`` scales). ``"paper"``: the paper method's ``query.default_delta`` for every pose.
    """
    if method == "paper":
        d = default_delta(centres)
        return d, np.full(len(centres), d)
    radii = auto_radii(centres)
    return float(radii.mean()), radii


def cluster_key_poses(features: np.ndarray, start: int, end: int, p: int = 4) -> list[int]:
    """``p`` key-pose frames in ``[start, end]`` of ``(frames, 24)`` features, for clips without a
    known frame time or period: k-means on the range's feature trajectory.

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
