"""Checks over the query's duration that the verified method applies beside its DTW cost.

A time-warped path compares frames; some differences only show over the whole query: how far the
body turns and which way it travels (the body frame removes both, :mod:`..root_checks`), and what
the hands do: which are raised, how often each swings back and forth (:mod:`..hand_activity`). Each
check compares the query's value over its frame range with the same value over the library rows
just before each row a path ends on (a window of the query's duration, never reaching into another
motion), so a motion's result depends on its own rows and the query only (shards merge exactly). A
check returns a penalty added to the path cost (the ranking) and whether the row fails it; a match
whose best path fails is dropped.

Which checks a query gets (:func:`query_checks`):

* it travels in one direction (mean ``speed`` >= ``root_checks.TRAVEL_SPEED``, direction factor >=
  ``CHECK_CONSISTENCY``): :class:`RootChecks` (travel direction within ``DIRECTION_TOLERANCE``; when
  the query turns by 45-180 degrees, the same turn within ``HEADING_TOLERANCE``);
* otherwise (it stands, or moves about in changing directions: a gesture, a dance, a climb):
  :class:`HandCheck` (the same hands raised; each hand's sideways reversals within a factor
  ``exp(OSCILLATION_TOLERANCE)``).

Measured on the three shared sets together, leave-one-out, mean F1 / mAP (cmu / bandai1 / bandai2):

=================================== ============= ============= =============
checks                              cmu           bandai1       bandai2
=================================== ============= ============= =============
none (previous default)             0.619 / 0.729 0.591 / 0.697 0.499 / 0.618
heading                             0.616 / 0.728 0.591 / 0.697 0.603 / 0.726
heading + direction                 0.614 / 0.725 0.619 / 0.712 0.603 / 0.727
+ hand reversals                   0.661 / 0.731 0.613 / 0.711 0.683 / 0.775
+ hands raised (ships)              0.663 / 0.737 0.619 / 0.710 0.748 / 0.789
=================================== ============= ============= =============

Parameters and what else was measured: heading weight 2 gave the same as 1, 0.5 bandai2 mAP 0.678;
the heading check without the travel and consistency gate: cmu F1 0.607 (CMU's dances travel about),
without its 180-degree limit 0.600;
direction tolerance 15 / 20 degrees: bandai1 F1 0.628 / 0.619, cmu 0.610 / 0.614 (dribble, whose
direction differs take to take, loses); direction as a weight only leaves bandai1 F1 at 0.591. Hand
reversals: tolerance factor e^0.69 / e^1.1 / e^1.4 / e^1.6: F1 cmu 0.652 / 0.662 / 0.661 / 0.657,
bandai1 0.558 / 0.603 / 0.613 / 0.615, bandai2 0.579 / 0.678 / 0.683 / 0.680; a penalty weight on top
changed nothing (0.5: 0.661 / 0.615 / 0.676), ``hand_activity.MIN_SPEED`` 0.2 / 0.5 legs/s: 0.657 /
0.607 / 0.671 and 0.674 / 0.611 / 0.649; counting vertical reversals too: 0.655 / 0.601 / 0.679; the
hand check for travelling queries too: 0.648 / 0.589 / 0.647 (a walk's arm swing varies). Hands raised
(``hand_activity.RAISED_HEIGHT`` / ``RAISED_FRACTION``; first values tried 0.2 / 0.1): height 0.15 /
0.3: 0.669 / 0.618 / 0.748 and 0.652 / 0.607 / 0.748; fraction 0.05 / 0.2: 0.672 / 0.619 / 0.748 and
0.652 / 0.623 / 0.748; for travelling queries too: 0.659 / 0.516 / 0.661.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..channels import weight_vector
from ..hand_activity import RAISED_FRACTION, hand_reversals, wrist_raised
from ..root_checks import (AHEAD, ASIDE, SPEED, TURN, angle_between, heading_change, trailing_direction,
                           trailing_heading_change, trailing_window, travel_direction,
                           turns, TRAVEL_SPEED)

CHECK_CONSISTENCY = 0.5
HEADING_WEIGHT = 1.0
HEADING_TOLERANCE = 0.5
HEADING_UNIT = np.radians(90.0)
DIRECTION_WEIGHT = 1.0
DIRECTION_TOLERANCE = np.radians(20.0)
DIRECTION_UNIT = np.radians(45.0)
#: |log((reversals + 1) / (query reversals + 1))| allowed per hand: a factor of about 4.
OSCILLATION_TOLERANCE = 1.4


def _span(duration: float, step: np.ndarray) -> np.ndarray:
    """``(n,)`` rows per trailing window of ``duration`` seconds (``step``: seconds per row)."""
    return np.maximum(1, np.round(duration / step)).astype(np.int64)


@dataclass(frozen=True)
class RootChecks:
    """Travel direction and heading change of the query's frame range.

    Attributes:
        duration: seconds of the query's frame range (the window every library row is compared over).
        direction: its mean travel direction (radians, 0 = straight ahead, +pi/2 = to the left).
        heading: its heading change (radians) when it turns (``root_checks.turns``), else None.
    """

    duration: float
    direction: float
    heading: float | None

    def compare(self, channels: np.ndarray, hands: np.ndarray, motion: np.ndarray, step: np.ndarray) -> tuple:
        """``(penalty (n,), off (n,) bool)`` of library rows (``channels (n, 4)``, motions laid end to
        end, ``step`` seconds per row): the cost a path ending at each row gains, and whether it fails."""
        channels = np.asarray(channels, np.float64)
        span = _span(self.duration, step)
        back, _ = trailing_window(motion, span)  # one window for every sum below
        angle = angle_between(trailing_direction(channels[:, AHEAD], channels[:, ASIDE], motion, span, back),
                              self.direction)
        penalty = DIRECTION_WEIGHT * angle / DIRECTION_UNIT
        off = angle > DIRECTION_TOLERANCE
        if self.heading is not None:
            change = trailing_heading_change(channels[:, TURN], step, motion, span, back)
            mismatch = np.abs(change - self.heading) / max(abs(self.heading), HEADING_UNIT)
            penalty = penalty + HEADING_WEIGHT * mismatch
            off |= mismatch > HEADING_TOLERANCE
        return penalty, off


@dataclass(frozen=True)
class HandCheck:
    """What the hands do over the query's frame range (:mod:`..hand_activity`).

    Attributes:
        duration: seconds of the query's frame range.
        raised: ``(left, right)``: whether each hand is raised in it.
        reversals: ``(left, right)`` sideways reversals of each wrist in it.
    """

    duration: float
    raised: tuple[bool, bool]
    reversals: tuple[float, float]

    def compare(self, channels: np.ndarray, hands: np.ndarray, motion: np.ndarray, step: np.ndarray) -> tuple:
        """``(penalty (n,) zeros, off (n,) bool)``: a row fails when, over the window ending there, a
        different set of hands is raised or either hand's reversals differ from the query's by more
        than the tolerance factor."""
        span = _span(self.duration, step)
        back, count = trailing_window(motion, span)  # one window for both counts
        up = _window_count(wrist_raised(hands), back)
        raised = up >= RAISED_FRACTION * count[:, None]
        counts = _window_count(hand_reversals(hands, motion, step), back)
        # |log((count + 1) / (query's + 1))| > tolerance, per hand, looked up by count (whole numbers
        # up to the window's length: one log per distinct count, not per row).
        grid = np.arange(int(counts.max()) + 1 if counts.size else 1, dtype=np.float64)[:, None]
        far = np.abs(np.log((grid + 1.0) / (np.asarray(self.reversals, np.float64) + 1.0))) > OSCILLATION_TOLERANCE
        off = far[counts[:, 0], 0] | far[counts[:, 1], 1]
        off |= raised[:, 0] != self.raised[0]
        off |= raised[:, 1] != self.raised[1]
        return np.zeros(len(motion)), off


def _window_count(flags: np.ndarray, back: np.ndarray) -> np.ndarray:
    """``(n, k)`` int64: how many of the 0/1 ``flags (n, k)`` are set over each row's trailing window
    (:func:`..root_checks.trailing_window`'s ``back``), counted in integers (the float sums it
    replaces were whole numbers too)."""
    n = len(flags)
    out = np.empty((n, flags.shape[1]), dtype=np.int64)
    total = np.zeros(n + 1, dtype=np.int32 if n < 2 ** 31 else np.int64)
    for k in range(flags.shape[1]):  # a few columns, each 1-D (2x faster than one (n, k) cumsum)
        np.cumsum(flags[:, k] != 0, dtype=total.dtype, out=total[1:])
        np.subtract(total[1:], total[back], out=out[:, k])
    return out


def query_checks(channels: np.ndarray, hands: np.ndarray, frame_range, frame_time: float, stage1: np.ndarray,
                 stride: int) -> tuple:
    """The checks of a query (module docstring) from its clip's ``(frames, 4)`` channels and
    ``(frames, 6)`` hands over ``frame_range`` (inclusive), its stage-1 channel weights ``stage1``
    (``verified.query_weights``) and the verification's row ``stride``."""
    lo, hi = frame_range
    duration = (hi - lo + 1) * float(frame_time)
    travels = float(np.asarray(channels[lo:hi + 1, SPEED], np.float64).mean()) >= TRAVEL_SPEED
    consistent = stage1[AHEAD] / weight_vector(None)[AHEAD] >= CHECK_CONSISTENCY
    if travels and consistent:
        change = heading_change(channels, frame_time, lo, hi)
        return (RootChecks(duration=duration, direction=travel_direction(channels, lo, hi),
                           heading=change if turns(change) else None),)
    rows = np.asarray(hands[lo:hi + 1:stride])
    flips = hand_reversals(rows, np.zeros(len(rows), np.int64), np.full(len(rows), frame_time * stride))
    up = wrist_raised(rows).mean(axis=0) >= RAISED_FRACTION
    return (HandCheck(duration=duration, raised=(bool(up[0]), bool(up[1])),
                      reversals=(float(flips[:, 0].sum()), float(flips[:, 1].sum()))),)
