"""Automatic thresholds from the query alone: the paper method's delta and the robust per-pose radii.

Both look only at the key-pose centres (never at labels or the library), so the CLI and the app
compute the same value from the same query.
"""

from __future__ import annotations

import math

import numpy as np

# default_delta: this fraction of the median distance between centres of different poses, so that
# typical balls of two different poses do not overlap. With one pose (no pair) or coincident poses the
# query carries no scale, and FALLBACK_DELTA (a radius in the 24-D unit-bone-vector space) is used.
DEFAULT_DELTA_FRACTION = 0.5
FALLBACK_DELTA = 0.6


def default_delta(centres) -> float:
    """The paper method's delta when a query gives none, from the query alone.

    ``DEFAULT_DELTA_FRACTION`` x the median Euclidean distance over all pairs of centres belonging to
    DIFFERENT poses; ``FALLBACK_DELTA`` when there is no such pair (one pose) or that median is 0.

    Args:
        centres: list of ``(m_k, 24)`` arrays, one per pose.
    """
    dists = []
    for a in range(len(centres)):
        for b in range(a + 1, len(centres)):
            ca, cb = np.asarray(centres[a], np.float64), np.asarray(centres[b], np.float64)
            dists.append(np.sqrt(((ca[:, None, :] - cb[None, :, :]) ** 2).sum(-1)).ravel())
    if not dists:
        return FALLBACK_DELTA
    med = float(np.median(np.concatenate(dists)))
    return DEFAULT_DELTA_FRACTION * med if med > 0 and math.isfinite(med) else FALLBACK_DELTA


# auto_radii: a pose's radius is RADIUS_SEPARATION x the distance to the nearest other pose's centre,
# at least RADIUS_SPREAD x the pose's own spread (the largest distance between its centres), within
# [RADIUS_MIN, RADIUS_MAX] (units of the matcher's space: 24-D unit bone vectors plus weighted channels).
# The balls of neighbouring poses overlap on purpose: the robust matcher labels a frame by the pose
# with the smallest RELATIVE distance d/r, so overlap no longer makes labels flicker, and the other
# styles of a motion lie 1-3x farther from the query's centres than its own neighbouring poses do, so a
# radius of a few separations is what finds them. Fitted on the CMU and Bandai-1 sets together.
# RADIUS_SPREAD 1.5: a pose's centres are the same phase in the clip's other cycles, so their spread is
# the clip's own within-motion variation; another take of the motion varies more than one take does.
# 1.0 -> 1.5 lifts the leave-one-out mean on both datasets (CMU 0.667 -> 0.677, Bandai 0.518 -> 0.529).
# RADIUS_MIN 2.2: the robust matcher's relative-coverage rule removes the takes that only pass through a
# motion, so the floor no longer has to guard precision; gestures whose poses lie close together (a wave:
# separations 0.3-0.6) need balls about as large as a walk's to reach other performers' versions. Two
# unrelated poses lie ~3-5 apart. 1.2 -> 2.2 with rule 6: CMU 0.681 -> 0.684, Bandai 0.551 -> 0.593.
RADIUS_SEPARATION = 3.0
RADIUS_SPREAD = 1.5
RADIUS_MIN = 2.2
RADIUS_MAX = 2.5


def auto_radii(centres, *, separation: float | None = None, spread: float | None = None,
               lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """``(p,)`` float64 cover radius per pose from the centres alone (see the constants above).

    Args:
        centres: list of ``(m_k, d)`` arrays, one per pose.
    """
    separation = RADIUS_SEPARATION if separation is None else separation
    spread = RADIUS_SPREAD if spread is None else spread
    lo = RADIUS_MIN if lo is None else lo
    hi = RADIUS_MAX if hi is None else hi
    cs = [np.atleast_2d(np.asarray(c, np.float64)) for c in centres]
    p = len(cs)
    out = np.empty(p)
    for k in range(p):
        sep = np.inf
        for j in range(p):
            if j != k:
                sep = min(sep, float(np.sqrt(((cs[k][:, None] - cs[j][None]) ** 2).sum(-1)).min()))
        own = float(np.sqrt(((cs[k][:, None] - cs[k][None]) ** 2).sum(-1)).max()) if len(cs[k]) > 1 else 0.0
        r = separation * sep if np.isfinite(sep) else hi
        out[k] = min(max(r, spread * own, lo), hi)
    return out
