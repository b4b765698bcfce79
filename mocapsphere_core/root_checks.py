"""What the body frame removes, compared over a query's duration: how far the body turns (heading
change) and which way it travels (direction in the body's own floor frame). From the root channels
(``channels.py``: ``speed``, ``ahead``, ``aside``, ``turn``), no file read.

The paper's body frame removes position and facing by design, so a walk that turns a corner, a
straight walk and a walk that drifts diagonally to the left have the same limb poses. The channels
put that back per frame, but per frame they are noisy (the gait sways the pelvis, so ``aside`` and
``turn`` oscillate within every step); over the query's whole duration they are not. The verified
method (``methods/verified.py``) compares these window totals of the query with the same totals over
the library rows a verified path ends on.

Measured on the shared sets (over each whole file): straight walks of ``bandai2`` turn -4 to +14
degrees, its turning walks +73 to +103 (left) and -83 to -106 (right); CMU's dances and climbs spin by
100-1,400 degrees in either sense, take to take, which is why a spin (more than ``TURN_MAX``) is not
treated as a change of direction. ``bandai1``'s walks travel within 5 degrees of straight ahead (median
``aside`` -0.05..0.10), its walk-left and walk-right 12-35 degrees to the side (``aside`` +0.20..0.62,
-0.54..-0.23), 10-90 % of the files per class.
"""

from __future__ import annotations

import numpy as np

from .channels import CHANNEL_NAMES

SPEED, AHEAD, ASIDE, TURN = (CHANNEL_NAMES.index(c) for c in ("speed", "ahead", "aside", "turn"))
#: A query travels (and its direction consistency counts) from this mean root speed, in leg lengths
#: per second: the shared sets' standing gestures (bow, wave, raise) stay below 0.15, the activities
#: that move about (dance 0.5, climb 0.55, dribble 1.2, walks 1.0-1.6) above.
TRAVEL_SPEED = 0.3
#: A clip turns (changes direction) when its heading changes by at least this much (radians)...
TURN_MIN = np.radians(45.0)
#: ...and at most this much: beyond a half turn it spins (dances, climbs), and how far differs take to take.
TURN_MAX = np.radians(180.0)


def heading_change(channels: np.ndarray, frame_time: float, lo: int = 0, hi: int | None = None) -> float:
    """Total heading change (radians, positive = to the left) over rows ``lo..hi`` (inclusive) of one
    motion's ``(frames, 4)`` channels: the integral of the ``turn`` channel."""
    hi = len(channels) - 1 if hi is None else hi
    if hi < lo:
        return 0.0
    return float(np.asarray(channels[lo:hi + 1, TURN], np.float64).sum() * float(frame_time))


def turns(change: float) -> bool:
    """Whether a heading change of ``change`` radians is a change of direction (see ``TURN_MIN/MAX``)."""
    return bool(TURN_MIN <= abs(change) <= TURN_MAX)


def travel_direction(channels: np.ndarray, lo: int = 0, hi: int | None = None) -> float:
    """Mean travel direction over rows ``lo..hi`` of one motion's channels, as an angle in the body's
    floor frame (radians: 0 straight ahead, +pi/2 to the left, pi backwards)."""
    hi = len(channels) - 1 if hi is None else hi
    part = np.asarray(channels[lo:hi + 1], np.float64)
    return float(np.arctan2(part[:, ASIDE].mean(), part[:, AHEAD].mean())) if len(part) else 0.0


def motion_bounds(motion: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(start, stop)`` per row: the first row of its motion and one past the last (``motion``:
    ``(n,)``, each motion's rows adjacent). Computed once per set of rows, shared by every window."""
    n = len(motion)
    j = np.arange(n)
    first = np.ones(n, dtype=bool)
    first[1:] = motion[1:] != motion[:-1]
    start = np.maximum.accumulate(np.where(first, j, 0))
    last = np.ones(n, dtype=bool)
    last[:-1] = first[1:]
    stop = np.minimum.accumulate(np.where(last, j, n - 1)[::-1])[::-1] + 1
    return start, stop


def trailing_window(motion: np.ndarray, span: np.ndarray, bounds=None, at=None) -> tuple[np.ndarray, np.ndarray]:
    """``(back, count)`` per row: the first row of its trailing window of ``span`` rows (clipped at its
    motion's first row) and how many rows the window holds (``bounds``: :func:`motion_bounds`, when
    the caller has it; ``at``: :func:`window_around`'s)."""
    start = (motion_bounds(motion) if bounds is None else bounds)[0]
    j = np.arange(len(motion)) if at is None else np.asarray(at, np.int64)
    back = np.maximum(j + 1 - np.asarray(span, np.int64), start if at is None else start[j])
    return back, j + 1 - back


def window_around(motion: np.ndarray, before: np.ndarray, after: np.ndarray,
                  bounds=None, at=None) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` per row ``j``: the rows ``lo..hi - 1`` = ``j - before .. j + after`` clipped to
    ``j``'s motion (``before``, ``after``: int >= 0 per row; :func:`trailing_window` is ``after = 0``;
    ``bounds``: :func:`motion_bounds`, when the caller has it). ``at``: only these rows ``j`` (``(k,)``
    int; ``before`` and ``after`` then per row of ``at``): a check that fails or passes a motion by its
    best path's end row looks at one row per motion, not at every row."""
    start, stop = motion_bounds(motion) if bounds is None else bounds
    j = np.arange(len(motion)) if at is None else np.asarray(at, np.int64)
    if at is not None:
        start, stop = start[j], stop[j]
    return (np.maximum(j - np.asarray(before, np.int64), start),
            np.minimum(j + 1 + np.asarray(after, np.int64), stop))


class PrefixSum:
    """The prefix sum of ``(m,)`` or ``(m, k)`` values, taken once: :func:`window_sum` (and the trailing
    sums built on it) of the same rows over any windows read it instead of summing again (a walk
    query's checks asked each sum three times: ~2.4 ms per sum at 471k rows). ``csum[j]`` =
    ``sum(values[:j])`` in float64."""

    def __init__(self, values: np.ndarray):
        v = np.asarray(values, np.float64)
        self.csum = np.zeros((len(v) + 1,) + v.shape[1:])
        np.cumsum(v, axis=0, out=self.csum[1:])


def window_sum(values: np.ndarray | PrefixSum, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(n,)`` or ``(n, k)`` float64: the sum of ``values`` (``(m,)`` or ``(m, k)`` rows, or their
    :class:`PrefixSum`) over rows ``lo..hi - 1`` of each of the ``n`` windows (:func:`window_around`),
    from one prefix sum."""
    csum = (values if isinstance(values, PrefixSum) else PrefixSum(values)).csum
    return csum[hi] - csum[lo]


def trailing_sum(values: np.ndarray | PrefixSum, motion: np.ndarray, span: np.ndarray,
                 back: np.ndarray | None = None, at=None) -> np.ndarray:
    """Sum of ``values`` over the ``span`` rows ending at each row, never reaching into another motion.

    Args:
        values: ``(n,)`` per-row values, motions laid end to end (rows of one motion adjacent), or
            their :class:`PrefixSum` (several sums of one column).
        motion: ``(n,)`` motion of each row.
        span: ``(n,)`` int rows to look back per row (``>= 1``), e.g. the query's duration in rows.
        back: :func:`trailing_window`'s ``back`` of ``(motion, span)`` when the caller has it (several
            sums over one window).
        at: only these rows (``(k,)`` int; ``span`` and ``back`` then per row of ``at``), as
            :func:`window_around`.
    Returns:
        ``(n,)`` (or ``(k,)``) float64 (fewer rows are summed at a motion's start).
    """
    if back is None:
        back, _ = trailing_window(motion, span, at=at)
    end = np.arange(1, len(motion) + 1) if at is None else np.asarray(at, np.int64) + 1
    return window_sum(values, back, end)


def trailing_heading_change(turn: np.ndarray, step: np.ndarray, motion: np.ndarray, span: np.ndarray,
                            back: np.ndarray | None = None, at=None) -> np.ndarray:
    """``(n,)`` radians: heading change over the ``span`` rows ending at each row (``turn`` in rad/s,
    ``step`` the seconds each row stands for: frame time x stride; ``back``, ``at`` as
    :func:`trailing_sum`)."""
    return trailing_sum(np.asarray(turn, np.float64) * np.asarray(step, np.float64), motion, span, back, at)


def trailing_direction(ahead: np.ndarray | PrefixSum, aside: np.ndarray | PrefixSum, motion: np.ndarray,
                       span: np.ndarray, back: np.ndarray | None = None, at=None) -> np.ndarray:
    """``(n,)`` radians: mean travel direction (:func:`travel_direction`) over the ``span`` rows ending
    at each row (``back``, ``at`` as :func:`trailing_sum`)."""
    if back is None:
        back, _ = trailing_window(motion, span, at=at)
    return np.arctan2(trailing_sum(aside, motion, span, back, at), trailing_sum(ahead, motion, span, back, at))


def angle_between(a: np.ndarray, b: float) -> np.ndarray:
    """``|a - b|`` wrapped to ``[0, pi]`` (radians). A remainder, not ``angle(exp(1j (a - b)))``: the
    complex exponential took 20 ms per call over the 665k rows a 4M-frame walk query verifies."""
    d = np.remainder(np.asarray(a, np.float64) - float(b), 2 * np.pi)
    return np.minimum(d, 2 * np.pi - d)
