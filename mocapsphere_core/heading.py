"""Heading change: how far a motion turns (rotation of its facing about the vertical), from the
``turn`` channel (yaw rate, rad/s, positive to the left; ``channels.py``).

The paper's body frame removes facing by design, so nothing in the 24-D feature tells a walk that
turns a corner from a straight walk: both have the same limb poses. A clip whose facing changes by a
quarter turn overall is *about* that change of direction, and a match has to make the same turn. These
helpers measure it; ``suggest.py`` (the window of a turning clip) and the verified method (its heading
check) apply it.

Measured on the shared sets (total heading change over each file): straight walks of ``bandai2``
turn -4 to +14 degrees, its turning walks +73 to +103 (left) and -83 to -106 (right); CMU's dances and
climbs spin by 100-1,400 degrees in either sense, take to take, which is why a spin (more than
``TURN_MAX``) is not treated as a change of direction.
"""

from __future__ import annotations

import numpy as np

from .channels import CHANNEL_NAMES

TURN = CHANNEL_NAMES.index("turn")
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


def trailing_change(turn: np.ndarray, step: np.ndarray, motion: np.ndarray, span: np.ndarray) -> np.ndarray:
    """Heading change over the ``span`` rows ending at each row, never reaching into another motion.

    Args:
        turn: ``(n,)`` yaw rate (rad/s) of rows, motions laid end to end (rows of one motion adjacent).
        step: ``(n,)`` seconds each row stands for (frame time x stride).
        motion: ``(n,)`` motion of each row.
        span: ``(n,)`` int rows to look back per row (``>= 1``), e.g. the query's duration in rows.
    Returns:
        ``(n,)`` float64 radians: the summed ``turn * step`` of the last ``span`` rows of the same
        motion up to and including each row (fewer at a motion's start).
    """
    x = np.asarray(turn, np.float64) * np.asarray(step, np.float64)
    csum = np.concatenate([[0.0], np.cumsum(x)])  # csum[j + 1] = sum of x[:j + 1]
    n = len(x)
    first = np.ones(n, dtype=bool)
    first[1:] = motion[1:] != motion[:-1]
    start = np.maximum.accumulate(np.where(first, np.arange(n), 0))  # first row of each row's motion
    j = np.arange(n)
    back = np.maximum(j + 1 - np.asarray(span, np.int64), start)
    return csum[j + 1] - csum[back]
