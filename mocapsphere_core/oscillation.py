"""How often the hands swing back and forth: reversals of each wrist's sideways velocity, from the
``hands`` frame array (``descriptors.py``: wrists relative to the root, in the body frame, in leg
lengths), no file read.

Why: waving a hand and raising it (or pointing with it) put the hand in the same place, and a style
(elderly, exhausted, active) moves the whole pose more than the gesture does, so neither a pose nor a
time-warped path tells them apart; a wave swings the hand from side to side several times, a raise
does not. Counting reversals is robust to style: measured over the LOO query windows of ``bandai2``,
left-hand waves reverse 3-9 times, raises 0-3. A reversal is counted when the sideways velocity
(body-frame OX) changes sign between two rows moving faster than ``MIN_SPEED``, so the tremble of a
hand held still does not count.
"""

from __future__ import annotations

import numpy as np

#: Sideways wrist speed (leg lengths per second) below which a row has no direction (held still).
MIN_SPEED = 0.3
#: The body frame's axis of "sideways" in the ``hands`` columns (x of each wrist).
SIDEWAYS = 0


def hand_reversals(hands: np.ndarray, motion: np.ndarray, step: np.ndarray) -> np.ndarray:
    """``(n, 2)`` float64: 1 on the rows where the left (column 0) or right (1) wrist's sideways
    velocity reverses, else 0.

    Args:
        hands: ``(n, 6)`` rows of the ``hands`` array, motions laid end to end (in time order).
        motion: ``(n,)`` motion of each row; a velocity or reversal never spans two motions.
        step: ``(n,)`` seconds between a row and the previous one of its motion.
    """
    h = np.asarray(hands, np.float64).reshape(len(hands), 2, 3)[:, :, SIDEWAYS]  # (n, 2)
    n = len(h)
    v = np.zeros((n, 2))
    same = np.zeros(n, dtype=bool)
    same[1:] = motion[1:] == motion[:-1]
    v[1:] = (h[1:] - h[:-1]) / np.asarray(step, np.float64)[1:, None]
    v[~same] = 0.0
    sign = np.where(v > MIN_SPEED, 1, np.where(v < -MIN_SPEED, -1, 0))
    out = np.zeros((n, 2))
    for hand in range(2):  # two columns, each vectorised over rows
        moving = np.flatnonzero(sign[:, hand])
        if moving.size > 1:
            flip = (sign[moving[1:], hand] != sign[moving[:-1], hand]) & (motion[moving[1:]] == motion[moving[:-1]])
            out[moving[1:][flip], hand] = 1.0
    return out
