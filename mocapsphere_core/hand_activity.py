"""What each hand does over a window, from the ``hands`` frame array (``descriptors.py``: wrists
relative to the root, in the body frame, in leg lengths), no file read: whether it is raised, and how
often it swings back and forth.

Why: a style (elderly, exhausted, active) moves the whole pose more than the gesture does, and a
cover ball of radius 2.2 accepts any position of one arm, so raising the left hand, raising both and
waving the left hand can all match one another. Two relational facts in the spirit of Muller and
Roder's relational features tell them apart whatever the style:

* **raised**: the wrist is above ``RAISED_HEIGHT`` (leg lengths above the root, along the spine) on
  at least ``RAISED_FRACTION`` of the window. Measured over the LOO query windows (90th percentile of
  wrist height): bandai2's raised hands 0.35-1.04, lowered ones -0.14..0.07; bandai1's bye/guide
  raised hands 0.22-1.06;
* **reversals**: the wrist's sideways velocity (body-frame OX) changes sign between two rows moving
  faster than ``MIN_SPEED``, so the tremble of a hand held still does not count. bandai2's left-hand
  waves reverse 3-9 times in their windows, raises 0-3;
* **lead**: how much farther one wrist travels than the other, ``log2`` of the ratio of their paths
  (:func:`hand_lead`): a motion moved about while one hand works (dribbling a ball: 8 of CMU's ten
  dribbles at |lead| 0.82-1.34 over the whole take, the active hand moving up and down as much as
  forwards and back) against walks and runs, whose arms swing alike (|lead| below 0.5 in 176 of the
  191 walks, runs and dashes of the three sets; 3 of them are hand-led by the rule, bandai1's
  "musical" style; a walking arm swings forwards and back, which ``LEAD_VERTICAL`` keeps out).
"""

from __future__ import annotations

import numpy as np

#: Sideways wrist speed (leg lengths per second) below which a row has no direction (held still).
MIN_SPEED = 0.3
#: A wrist this high above the root (leg lengths, body-frame OY) is raised...
RAISED_HEIGHT = 0.2
#: ...and a hand is raised in a window when its wrist is that high on at least this fraction of rows.
RAISED_FRACTION = 0.1
#: The ``hands`` columns of each wrist's height (left.y, right.y).
HEIGHT = (1, 4)
#: The body frame's axis of "sideways" in the ``hands`` columns (x of each wrist).
SIDEWAYS = 0
#: A window is hand-led when one wrist's path is at least 2 ** LEAD = 1.27x the other's... Twelfth pass
#: (0.8 before). Over the LOO query windows of the three sets that travel with the leading wrist moving
#: up and down (``LEAD_VERTICAL``), |lead| reaches 0.312 for any non-dribble (a bandai1 dash; then
#: bandai2 0.299, walks 0.293 and below) and starts at 0.377 for CMU's dribbles (06_02 0.377, 06_05
#: 0.513, the other eight 0.82-1.34; three "musical" bandai1 walks and dashes 1.25-1.71, as before):
#: 0.35 is the middle of that gap. LOO F1 / mAP cmu (with ``window_checks.LEAD_MATCH_VERTICAL``, before
#: the turning rule of ``verified.query_weights``) at 0.3 / 0.35 / 0.4-0.5 / 0.6-0.8: 0.785 / 0.872,
#: 0.785 / 0.872, 0.775 / 0.863, 0.762 / 0.851 (dribble 0.676 -> 0.739 from 0.5, -> 0.790 from 0.35);
#: bandai1 F1 0.689 at 0.3 (the dash comes in), 0.694 from 0.35; bandai2 the same at every value.
#: With the turning rule: 0.45: 0.792 / 0.881, 0.345: 0.802 / 0.890. The gap is narrow (0.065): a take
#: whose window falls in it is classed by a margin of 0.03.
LEAD = 0.35
#: ...and that wrist moves up and down (OY) at least this much of what it moves forwards and back (OZ):
#: a walking arm swings forwards and back (0.2-0.7 in the walks of the three sets), a bouncing ball's
#: hand up and down (CMU's dribbles 0.91-1.41). Without this gate bandai1 F1 0.695 -> 0.678.
LEAD_VERTICAL = 0.9
#: The ``hands`` columns of each wrist's forwards-and-back axis (left.z, right.z).
FACING = (2, 5)


def hand_reversals(hands: np.ndarray, motion: np.ndarray, step: np.ndarray) -> np.ndarray:
    """``(n, 2)`` bool: True on the rows where the left (column 0) or right (1) wrist's sideways
    velocity reverses.

    Args:
        hands: ``(n, 6)`` rows of the ``hands`` array, motions laid end to end (in time order).
        motion: ``(n,)`` motion of each row; a velocity or reversal never spans two motions.
        step: ``(n,)`` seconds between a row and the previous one of its motion.
    """
    hands = np.asarray(hands)
    n = len(hands)
    step = np.asarray(step, np.float64)
    starts = _motion_starts(motion)  # rows whose velocity would span two motions
    # Bools, not 0/1 floats: the counts over windows read them as they are (a 228k-row verification:
    # the float64 (n, 2) output and its product with the raised rows were 1.3 of its 5.3 ms).
    out = np.zeros((n, 2), dtype=bool)
    for hand in range(2):  # two columns, each vectorised over rows (1-D and contiguous: 3x faster)
        v = _column_change(hands, 3 * hand + SIDEWAYS, starts)
        v[1:] /= step[1:]
        v[starts] = 0.0  # whatever a motion's first step holds
        sign = (v > MIN_SPEED).view(np.int8) - (v < -MIN_SPEED).view(np.int8)
        moving = np.flatnonzero(sign)
        if moving.size > 1:
            flip = (sign[moving[1:]] != sign[moving[:-1]]) & (motion[moving[1:]] == motion[moving[:-1]])
            out[moving[1:][flip], hand] = True
    return out


def wrist_raised(hands: np.ndarray) -> np.ndarray:
    """``(n, 2)`` bool: True on the rows where the left (column 0) / right (1) wrist is above
    ``RAISED_HEIGHT`` (``hands``: ``(n, 6)`` rows of the ``hands`` array)."""
    hands = np.asarray(hands)
    out = np.empty((len(hands), 2), dtype=bool)
    for k, column in enumerate(HEIGHT):  # the two heights, compared as they are stored (no copy)
        _above(hands[:, column], RAISED_HEIGHT, out[:, k])
    return out


def _above(values: np.ndarray, threshold: float, out: np.ndarray) -> np.ndarray:
    """``values > threshold`` into ``out`` (bool), the threshold taken as the float64 it is. float32
    ``values`` are compared in float32 with the float32 next to it that gives the same answer (the
    float64 copy of a 1.25M-row verification's heights was 20 MB): ``x > 0.2`` for a float32 ``x`` is
    ``x >= float32(0.2)`` when that rounds up, ``x > float32(0.2)`` when it rounds down."""
    if values.dtype != np.float32:
        return np.greater(values, threshold, out=out)
    near = np.float32(threshold)
    return (np.greater_equal if float(near) > threshold else np.greater)(values, near, out=out)


def column_changes(hands: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """``(n, 6)`` float64 change of each ``hands`` column from the previous row of its motion (0 on a
    motion's first row): what :func:`wrist_paths` and :func:`column_steps` sum over windows.

    Args:
        hands: ``(n, 6)`` rows of the ``hands`` array, motions laid end to end (in time order).
        motion: ``(n,)`` motion of each row.
    """
    h = np.asarray(hands)
    starts = _motion_starts(motion)
    out = np.empty((len(h), h.shape[1]))
    for column in range(h.shape[1]):  # six columns, each vectorised over rows
        out[:, column] = _column_change(h, column, starts)
    return out


def _motion_starts(motion: np.ndarray) -> np.ndarray:
    """``(k,)`` the rows, after row 0, that start a motion (``motion``: ``(n,)``, each motion's rows
    adjacent): where a change from the previous row would span two motions."""
    motion = np.asarray(motion)
    return np.flatnonzero(motion[1:] != motion[:-1]) + 1


def _column_change(hands: np.ndarray, column: int, starts: np.ndarray) -> np.ndarray:
    """``(n,)`` float64 change of one ``hands`` column from the previous row (0 on row 0 and on the
    rows ``starts``, :func:`_motion_starts`), subtracted in float64 as it is read (no float64 copy)."""
    out = np.zeros(len(hands))
    np.subtract(hands[1:, column], hands[:-1, column], out=out[1:], dtype=np.float64)
    out[starts] = 0.0
    return out


def wrist_paths(hands: np.ndarray, motion: np.ndarray, changes: np.ndarray | None = None) -> np.ndarray:
    """``(n, 2)`` float64: how far the left (column 0) / right (1) wrist moved from the previous row
    of its motion (leg lengths; 0 on a motion's first row). ``changes``: :func:`column_changes` of the
    same rows, when the caller has it."""
    ch = column_changes(hands, motion) if changes is None else changes
    out = np.empty((len(ch), 2))
    for hand in range(2):  # two wrists, (n,) temporaries only: ((x^2 + y^2) + z^2), norm's own order
        x, y, z = (ch[:, 3 * hand + j] for j in range(3))
        total = np.multiply(x, x)
        total += y * y
        total += z * z
        np.sqrt(total, out=out[:, hand])
    return out


def column_steps(hands: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """``(n, 6)`` float64 ``|change|`` of each ``hands`` column from the previous row of its motion (0
    on a motion's first row): summed over a window, how far each wrist moved along each body axis."""
    return np.abs(column_changes(hands, motion))


def window_wrist_sums(hands: np.ndarray, motion: np.ndarray, lo: np.ndarray, hi: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``(paths (k, 2), steps (k, 6))`` float64: over rows ``lo..hi - 1`` of each of ``k`` windows, the sums
    of :func:`wrist_paths` and of :func:`column_steps` of the ``(n, 6)`` ``hands`` rows (``motion``: the
    motion of each row), bit for bit ``root_checks.window_sum`` of those two arrays, one ``(n,)`` column
    at a time: their ``(n, 6)`` changes, ``(n, 2)`` paths and the prefix sums of both were 16 float64 per
    row at once, which a 4M-frame dribble query's lead check held for 1.25M rows (160 MB; this: 4)."""
    h = np.asarray(hands)
    n = len(h)
    starts = _motion_starts(motion)
    csum = np.zeros(n + 1)

    def summed(values: np.ndarray) -> np.ndarray:  # window_sum of one column (one sequential prefix sum)
        np.cumsum(values, out=csum[1:])
        return csum[hi] - csum[lo]

    paths, steps = np.empty((len(lo), 2)), np.empty((len(lo), 6))
    for hand in range(2):  # two wrists, three columns each
        total = np.zeros(n)
        for j in range(3):  # x, y, z: ((x^2 + y^2) + z^2), wrist_paths' (and np.linalg.norm's) order
            change = _column_change(h, 3 * hand + j, starts)
            steps[:, 3 * hand + j] = summed(np.abs(change, out=change))
            total += np.multiply(change, change, out=change)  # |x|^2 is x^2 to the bit; 0 + x^2 is x^2
        paths[:, hand] = summed(np.sqrt(total, out=total))
    return paths, steps


def window_lead(paths: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lead (k,), vertical (k,))`` of ``k`` windows from their sums of :func:`wrist_paths` ``(k, 2)``
    and of :func:`column_steps` ``(k, 6)``: ``log2(left path / right path)``, and how far the leading
    wrist (left where the lead is > 0) moved up and down over how far it moved forwards and back. The
    query's hand-led test (:func:`hand_lead`) and the match's (``window_checks.HandLeadCheck``) read
    these two numbers, each with its own thresholds."""
    lead = np.log2(np.maximum(paths[:, 0], 1e-12) / np.maximum(paths[:, 1], 1e-12))
    left = lead > 0
    up = np.where(left, steps[:, HEIGHT[0]], steps[:, HEIGHT[1]])
    ahead = np.where(left, steps[:, FACING[0]], steps[:, FACING[1]])
    return lead, up / np.maximum(ahead, 1e-12)


def hand_lead(hands: np.ndarray) -> float:
    """The lead of one window (module docstring): ``log2(left wrist's path / right wrist's path)`` over
    the ``(n, 6)`` ``hands`` rows of one motion, when it is hand-led (``|lead| >= LEAD`` and the leading
    wrist moves up and down at least ``LEAD_VERTICAL`` of its forwards and back), else 0.0."""
    h = np.asarray(hands)
    if len(h) < 3:
        return 0.0
    # one window over the rows of one motion: the sums the match's HandLeadCheck reads, from one function
    whole = np.array([0]), np.array([len(h)])
    lead, vertical = window_lead(*window_wrist_sums(h, np.zeros(len(h), np.int64), *whole))
    if abs(float(lead[0])) < LEAD or float(vertical[0]) < LEAD_VERTICAL:
        return 0.0
    return float(lead[0])
