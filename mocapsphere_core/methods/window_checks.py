"""Checks over the query's duration that the verified method applies beside its DTW cost.

A time-warped path compares frames; some differences only show over the whole query: how far the
body turns and which way it travels (the body frame removes both, :mod:`..root_checks`), and what
the hands do: which are raised, how often each swings back and forth (:mod:`..hand_activity`). Each
check compares a value of the query with the same value over library rows around each row a path
ends on (never reaching into another motion), so a motion's result depends on its own rows and the
query only (shards merge exactly). A check returns a penalty added to the path cost (the ranking)
and whether the row fails it; a match whose best path fails is dropped.

Two spans of the query are used. Its **window** (the frame range: the steadiest cycle the suggestion
picks, or what the user marked) is what the path matches; the library window of the same duration
ends on the path's end row. Its **context** is the window extended by up to ``CONTEXT_SECONDS`` on
each side within the clip: what the user's clip does around the marked cycle. A straight walk's
cycle and a cycle of a walk that turns a corner a few steps later are the same; their contexts are
not. The library context is the library window extended by as much, half on each side.

Which checks a query gets (:func:`query_checks`):

* it travels in one direction (mean ``speed`` >= ``root_checks.TRAVEL_SPEED``, direction factor >=
  ``CHECK_CONSISTENCY``; neither hand-led nor a window that turns without repeating, whose direction
  weights are 0: ``verified.query_weights``): :class:`RootChecks`: travel direction within
  ``DIRECTION_TOLERANCE`` and on the same side of ``STRAIGHT_AHEAD`` (straight ahead, or not), over the
  context; when the query (a gait turning a corner) turns by 45-180 degrees, over the window, with the
  same turn within ``HEADING_TOLERANCE``; when neither the
  window nor the context turns (``root_checks.TURN_MIN``), no turn over the library context either;
* otherwise (it stands, or moves about in changing directions: a gesture, a dance, a climb):
  :class:`HandCheck`, over the context: each hand's sideways reversals while raised within a factor
  ``exp(OSCILLATION_TOLERANCE)``, and, for a query that stands (mean speed below ``TRAVEL_SPEED``), no
  hand clearly raised where the query's is lowered or clearly lowered where it is clearly raised; for a query
  that travels hand-led (``hand_activity.hand_lead``: its direction weights are 0, ``verified.py``),
  also :class:`HandLeadCheck`: one hand (either) leads over the window, moving up and down.

Measured on the three shared sets together, leave-one-out, mean F1 / mAP (cmu / bandai1 / bandai2):

====================================== ============= ============= =============
checks                                 cmu           bandai1       bandai2
====================================== ============= ============= =============
none (default two rounds ago)          0.619 / 0.729 0.591 / 0.697 0.499 / 0.618
heading                                0.616 / 0.728 0.591 / 0.697 0.603 / 0.726
heading + direction                    0.614 / 0.725 0.619 / 0.712 0.603 / 0.727
+ hand reversals                       0.661 / 0.731 0.613 / 0.711 0.683 / 0.775
+ hands raised (last round)            0.663 / 0.737 0.619 / 0.710 0.748 / 0.789
+ no turn over the context             0.658 / 0.735 0.619 / 0.710 0.796 / 0.835
+ straight ahead or not (10 degrees)   0.653 / 0.734 0.653 / 0.730 0.796 / 0.835
+ reversals counted while raised       0.654 / 0.736 0.662 / 0.735 0.798 / 0.838
+ hand check over the context         0.654 / 0.736 0.662 / 0.735 0.814 / 0.848
+ flight check (``gait.py``)           0.656 / 0.741 0.688 / 0.751 0.822 / 0.854
+ hands raised, standing only         0.666 / 0.743 0.688 / 0.751 0.822 / 0.854
+ interchangeable key poses (stage 1) 0.668 / 0.744 0.689 / 0.752 0.836 / 0.867
+ "clearly" raised / lowered          0.672 / 0.745 0.691 / 0.754 0.836 / 0.867
+ speed weight by consistency         0.676 / 0.748 0.691 / 0.754 0.836 / 0.867
+ direction over the context         0.677 / 0.747 0.701 / 0.759 0.835 / 0.866
+ direction tolerance 30 deg          0.680 / 0.747 0.705 / 0.763 0.835 / 0.866
+ hand-led travel, no direction       0.704 / 0.813 0.697 / 0.755 0.835 / 0.866
+ the same hand leads                 0.749 / 0.812 0.695 / 0.755 0.835 / 0.866
passes 5-11 (ranking, DTW rate)        0.746 / 0.839 0.694 / 0.781 0.837 / 0.874
+ either hand, up and down            0.762 / 0.851 0.694 / 0.781 0.837 / 0.873
+ hand-led from |lead| 0.45           0.775 / 0.863 0.694 / 0.781 0.837 / 0.873
+ turning, not cyclic: moves about    0.792 / 0.881 0.694 / 0.781 0.837 / 0.873
+ hand-led from |lead| 0.35           0.802 / 0.890 0.694 / 0.781 0.837 / 0.873
+ moving: DTW at 5 Hz                 0.804 / 0.890 0.694 / 0.781 0.837 / 0.873
+ DTW at 10 Hz (``verified``)          0.803 / 0.890 0.694 / 0.781 0.837 / 0.874
+ query hands judged if clear         0.803 / 0.890 0.699 / 0.783 0.837 / 0.874
+ long windows in any order (ships)    0.809 / 0.892 0.699 / 0.783 0.837 / 0.874
====================================== ============= ============= =============

Parameters and what else was measured: heading weight 2 gave the same as 1, 0.5 bandai2 mAP 0.678;
the heading check without the travel and consistency gate: cmu F1 0.607 (CMU's dances travel about),
without its 180-degree limit 0.600; ``CHECK_CONSISTENCY`` 0.3 / 0.7 with this round's checks: cmu F1
0.661 (climb 0.85 -> 0.76: climbs get the root checks) / 0.681, the Bandai sets unchanged: 0.5 stays;
direction tolerance 15 / 20 degrees: bandai1 F1 0.628 / 0.619, cmu 0.610 / 0.614 (dribble, whose
direction differs take to take, loses); direction as a weight only leaves bandai1 F1 at 0.591. With the
straight-ahead rule and the direction over the context the tolerance can widen (the rule keeps walks
and diagonal walks apart, the context steadies the estimate): 15 / 20 / 25 / 30 / 35 degrees: F1 0.677 /
0.677 / 0.677 / 0.680 / 0.680 (cmu), 0.691 / 0.701 / 0.704 / 0.705 / 0.704 (bandai1), bandai2 0.835
throughout; 30 ships.
``STRAIGHT_AHEAD`` 7.5 / 10 / 12.5 degrees: 0.649 / 0.654 / 0.636 (bandai1), cmu 0.649 / 0.653 / 0.654
(bandai1's walks travel within -5..+9 degrees of ahead, its walk-left and walk-right 8-43 degrees to
the side); applied to turning queries too it cost bandai2's walk-turn-right 1.00 -> 0.82; re-measured
with the direction over the context, 7.5 / 12.5 degrees: 0.673 / 0.702 / 0.835 and 0.678 / 0.677 / 0.835. The no-turn
check costs CMU walk 0.806 -> 0.781 (two of its 21 takes walk in circles, 217 and 880 degrees) and
lifts bandai2 walk 0.473 -> 0.902. Hand reversals: tolerance factor e^0.69 / e^1.1 / e^1.4 / e^1.6
(last round, window counts): F1 cmu 0.652 / 0.662 / 0.661 / 0.657, bandai1 0.558 / 0.603 / 0.613 /
0.615, bandai2 0.579 / 0.678 / 0.683 / 0.680; over the context 1.0 / 0.7 are worse on every set
(bandai2 0.759 / 0.727), while raised only 1.1 gives 0.645 / 0.654 / 0.785. A penalty weight on top
changed nothing (0.5: 0.661 / 0.615 / 0.676), ``hand_activity.MIN_SPEED`` 0.2 / 0.5 legs/s: 0.657 /
0.607 / 0.671 and 0.674 / 0.611 / 0.649; counting vertical reversals too: 0.655 / 0.601 / 0.679; the
hand check for travelling queries too: 0.648 / 0.589 / 0.647 (a walk's arm swing varies). Hands raised
(``hand_activity.RAISED_HEIGHT`` / ``RAISED_FRACTION``; first values tried 0.2 / 0.1): height 0.15 /
0.3: 0.669 / 0.618 / 0.748 and 0.652 / 0.607 / 0.748; fraction 0.05 / 0.2: 0.672 / 0.619 / 0.748 and
0.652 / 0.623 / 0.748; for travelling queries too: 0.659 / 0.516 / 0.661. A knee-bend check for
travelling queries (either knee beyond 80 degrees on a share of rows within 0.1 / 0.2 / 0.3 of the
query's): bandai2 run 0.69 -> 0.88 but CMU walk 0.81 -> 0.67 (CMU subject 3 walks over uneven
terrain, bending the knees like a run): F1 0.646 / 0.617 / 0.764 at 0.1; as a ranking penalty only
(weight 1 / 3): mAP +0.002 / +0.004 / +0.003 and +0.001 / +0.006 / +0.006 with F1 -0.002..-0.004.
Each half of the hand check, dropped (before "standing only"): without hands raised 0.670 / 0.686 /
0.762 (cmu dance 0.41 -> 0.48, bandai2's raises -0.14..-0.27); without reversals 0.647 / 0.696 / 0.773
(bandai1 bye 0.56 -> 0.60 and byebye 0.53 -> 0.62, but guide, cmu climb and every bandai2 gesture
lose). Reversals checked one way only (a match with far fewer / far more than the query fails):
0.664 / 0.692 / 0.804 and 0.605 / 0.693 / 0.791; a tighter limit on "far more" (1.0 / 0.7, "far
fewer" 1.4): 0.663 / 0.679 / 0.805 and 0.657 / 0.677 / 0.790. "Clearly" (``CLEARLY_RAISED`` =
``RAISED_FRACTION`` + m, ``CLEARLY_LOWERED`` = ``RAISED_FRACTION`` - min(m, 0.05)) for m = 0.05 / 0.1 /
0.15 / 0.2: 0.672 / 0.690 / 0.836, 0.672 / 0.691 / 0.836, 0.672 / 0.689 / 0.836, 0.672 / 0.687 / 0.836;
one cut at 0.2 for both sides instead: 0.660 / 0.699 / 0.836 (bandai1 bow 0.55 -> 0.62 but cmu dance
0.46 -> 0.42). Thirteenth pass: a query hand raised on a share of its context between
``RAISED_FRACTION`` and a cut c is not judged (the match may raise it or not): c = 0.15 / 0.2 / 0.25 /
0.3 / 0.4 / 0.5 / 0.7: bandai1 0.6964 / 0.7820, 0.6993 / 0.7833, 0.6982 / 0.7826, 0.6968 / 0.7820,
0.6962 / 0.7814, 0.6966 / 0.7826, 0.7012 / 0.7843 (from 0.6938 / 0.7805; bow 0.573 -> 0.600, guide
0.566 -> 0.596 at 0.2), cmu and bandai2 unchanged to 0.5 (their raised query hands are on 0.54-0.94
of the context, lowered ones on 0; at 0.7 bandai2 0.837 -> 0.830): c is ``CLEARLY_RAISED``, the
match's own cut.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..channels import weight_vector
from ..gait import FLIGHT_FRACTION, in_flight
from ..hand_activity import (RAISED_FRACTION, hand_lead, hand_reversals, window_lead, window_wrist_sums,
                             wrist_raised)
from ..root_checks import (AHEAD, ASIDE, SPEED, TRAVEL_SPEED, TURN, TURN_MIN, PrefixSum, angle_between,
                           heading_change, motion_bounds, trailing_direction, trailing_sum, trailing_window,
                           travel_direction, turns, window_around, window_sum)

CHECK_CONSISTENCY = 0.5
HEADING_WEIGHT = 1.0
HEADING_TOLERANCE = 0.5
HEADING_UNIT = np.radians(90.0)
DIRECTION_WEIGHT = 1.0
DIRECTION_TOLERANCE = np.radians(30.0)
DIRECTION_UNIT = np.radians(45.0)
#: A window travels straight ahead when its direction is within this angle of the facing; a query and
#: a match must agree on it (a straight walk is not a diagonal one, however close the two angles).
STRAIGHT_AHEAD = np.radians(10.0)
#: A query's hand is lowered when raised on less than ``hand_activity.RAISED_FRACTION`` (10 %) of its
#: context, raised from ``CLEARLY_RAISED``, not judged in between (thirteenth pass); a match's hand
#: differs only when clearly so: raised on at least ``CLEARLY_RAISED`` of its context against a lowered
#: query hand, on less than ``CLEARLY_LOWERED`` against a raised one. One cut for both sides flipped on
#: takes near it (a deep bow's hands reach 0.2 legs along the spine).
CLEARLY_RAISED = 0.2
CLEARLY_LOWERED = 0.05
#: |log((reversals + 1) / (query reversals + 1))| allowed per hand: a factor of about 4.
OSCILLATION_TOLERANCE = 1.4
#: A hand-led query's match must be hand-led over the window too: one wrist's path at least
#: 2 ** LEAD_MATCH = 1.3x the other's (0.2 / 0.6 / 0.8: cmu F1 0.736 / 0.742 / 0.735 against 0.749
#: (fourth pass, the same hand then), the Bandai sets unchanged within 0.001)...
LEAD_MATCH = 0.4
#: ...and that wrist moving up and down at least LEAD_MATCH_VERTICAL of what it moves forwards and back
#: (the query's own gate is ``hand_activity.LEAD_VERTICAL`` = 0.9; a window of the query's duration,
#: often one or two bounces, is a noisier measure than the query's). Either hand may lead: CMU's
#: 06_04 dribbles with the left hand, the other nine with the right. Twelfth pass, LOO F1 / mAP cmu:
#: the same hand, no vertical gate (the rule before) 0.746 / 0.839; either hand, gate 0.3 0.742 / 0.838;
#: 0.45 / 0.6 / 0.7 / 0.75 / 0.8 / 0.9: 0.752 / 0.843, 0.758 / 0.848, 0.761 / 0.851,
#: 0.762 / 0.851, 0.762 / 0.850, 0.755 / 0.850 (dribble 0.597 -> 0.676 at 0.75); the same hand with the
#: gate 0.6 / 0.9: 0.748 / 0.841, 0.740 / 0.840. The Bandai sets within 0.0001 at every value (3 of
#: their 304 queries are hand-led). A walk that swings one arm more swings it forwards and back, which
#: the gate keeps out; without it, either hand let them in.
LEAD_MATCH_VERTICAL = 0.75
#: The query's context: its window extended by up to this much on each side, within the clip. Long
#: enough to hold a whole gesture or a corner a few steps away (3 s: bandai2 F1 0.811; 5 s and 10 s:
#: 0.814, the same as the whole clip), short enough that a long take holding several activities is
#: not summarised as one.
CONTEXT_SECONDS = 5.0


@dataclass(frozen=True)
class CheckRows:
    """The library rows a check compares: the rows verified for some motions, motions laid end to
    end in time order (strided to the verification rate, no pad rows).

    Attributes:
        channels: ``(n, 4)`` the ``channels`` rows; hands: ``(n, 6)`` the ``hands`` rows; feet:
            ``(n, 1)`` the ``feet`` rows (``gait.py``); each None when no check reads it
            (:attr:`Check.reads`: the verification gathers only those).
        motion: ``(n,)`` motion of each row; step: ``(n,)`` float64 seconds per row.
    """

    channels: np.ndarray | None
    hands: np.ndarray | None
    feet: np.ndarray | None
    motion: np.ndarray
    step: np.ndarray

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(start, stop)`` of each row's motion (:func:`..root_checks.motion_bounds`), once for every
        window of every check (three recomputations were 20 ms at 665k rows)."""
        return motion_bounds(self.motion)

    def step_at(self, at) -> np.ndarray:
        """``step`` of rows ``at`` (None: every row)."""
        return self.step if at is None else self.step[at]

    @cached_property
    def _sums(self) -> dict[str, PrefixSum]:
        return {}

    def prefix(self, name: str) -> PrefixSum:
        """The :class:`..root_checks.PrefixSum` of ``"ahead"``, ``"aside"`` (channel columns) or ``"turn"``
        (the heading turned per row: turn rad/s x ``step`` s), once for every window of every check."""
        if name not in self._sums:
            column = {"ahead": AHEAD, "aside": ASIDE, "turn": TURN}[name]
            assert self.channels is not None, "a check that reads channels says so (Check.reads)"
            values = np.asarray(self.channels[:, column], np.float64)
            self._sums[name] = PrefixSum(values * np.asarray(self.step, np.float64) if name == "turn" else values)
        return self._sums[name]


@dataclass(frozen=True)
class Context:
    """How far the query's context reaches beyond its window (seconds, both sides together). The
    library context of a path end row is the library window extended by half of it on each side:
    the query's own context may be lopsided (a window at the clip's start), a match's surroundings
    on either side count alike."""

    reach: float

    def rows(self, window: float, rows: CheckRows, at=None) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` of the context of each library row, or of rows ``at`` only
        (:func:`..root_checks.window_around`)."""
        half, step = self.reach / 2, rows.step_at(at)
        return window_around(rows.motion, _rows(window + half, step) - 1, _rows(half, step, 0), rows.bounds, at)


def _rows(seconds: float, step: np.ndarray, least: int = 1) -> np.ndarray:
    """``(n,)`` rows that ``seconds`` span at ``step`` seconds per row (at least ``least``)."""
    return np.maximum(least, np.round(seconds / step)).astype(np.int64)


class Check:
    """What every check does: a penalty added to the cost of a path ending at a library row (which
    can move a motion's best path end) and whether such a path fails. Both are asked for given rows
    (``at``) and give, row for row, what asking every row gives: each window sum is read from one
    prefix sum over all rows. The verified method asks :meth:`fails` only at each motion's best path
    end and :meth:`penalty` only where a row can still be it (``verified._best_with_penalty``): at
    4M frames a walk query's checks took 120 ms over every one of its 475k rows.

    Attributes:
        reads: the :class:`CheckRows` arrays besides ``motion`` and ``step`` the check reads (the
            verification gathers ``feet`` only for a check that does).
    """

    reads: tuple[str, ...] = ()

    def penalty(self, rows: CheckRows, at=None) -> np.ndarray | None:
        """``(k,)`` float64 added to the path cost of each of rows ``at`` (every row when None); None:
        nothing added."""
        return None

    def fails(self, rows: CheckRows, at=None) -> np.ndarray:
        """``(k,)`` bool: whether a path ending at each of rows ``at`` (``(k,)`` int) fails; every row
        when ``at`` is None."""
        raise NotImplementedError

    def compare(self, rows: CheckRows) -> tuple[np.ndarray, np.ndarray]:
        """``(penalty (n,), off (n,) bool)`` over every row (zeros where no penalty)."""
        penalty = self.penalty(rows)
        return (np.zeros(len(rows.motion)) if penalty is None else penalty), self.fails(rows)


@dataclass(frozen=True)
class RootChecks(Check):
    """Travel direction and heading change of the query's window, and whether its context turns.

    Attributes:
        duration: seconds of the query's window (the library window ends on the path's end row).
        direction: its mean travel direction (radians, 0 = straight ahead, +pi/2 = to the left), over
            ``direction_over`` when given, else over the window.
        heading: its heading change (radians) when it turns (``root_checks.turns``), else None.
        direction_over: the context the direction is compared over, for a query that keeps its heading
            (over a few steps more than one cycle the sway of the gait averages out: bandai1 F1 0.691 ->
            0.701, walk 0.81 -> 0.86, walk-right 0.93 -> 0.96; cmu +0.001, bandai2 -0.001); None: the
            window (a turning query has no one direction over its context).
        straight: the context when neither it nor the window turns (a match's context must not turn
            by ``TURN_MIN`` either), else None.
        runs: whether the window runs (``gait.FLIGHT_FRACTION`` of its rows in flight): a match's
            window must agree; None: not checked.
    """

    duration: float
    direction: float
    heading: float | None
    straight: Context | None = None
    runs: bool | None = None
    direction_over: Context | None = None

    reads = ("channels", "feet")

    def _measures(self, rows: CheckRows, at) -> tuple:
        """``(angle, mismatch, direction, span, count)`` at rows ``at`` (None: all): the angle between the
        library's travel direction and the query's, the relative heading mismatch (None unless the
        query turns), the trailing window's rows wanted and held. Every sum is taken from one prefix
        sum over all rows (kept by ``rows``: :meth:`CheckRows.prefix`), so a row's values do not depend
        on which other rows are asked."""
        motion = rows.motion
        span = _rows(self.duration, rows.step_at(at))
        back, count = trailing_window(motion, span, rows.bounds, at)  # one window for every sum below
        if self.direction_over is None:
            direction = trailing_direction(rows.prefix("ahead"), rows.prefix("aside"), motion, span, back, at)
        else:
            lo, hi = self.direction_over.rows(self.duration, rows, at)
            direction = np.arctan2(window_sum(rows.prefix("aside"), lo, hi), window_sum(rows.prefix("ahead"), lo, hi))
        angle = angle_between(direction, self.direction)
        mismatch = None
        if self.heading is not None:  # root_checks.trailing_heading_change, from the kept prefix sum
            change = trailing_sum(rows.prefix("turn"), motion, span, back, at)
            mismatch = np.abs(change - self.heading) / max(abs(self.heading), HEADING_UNIT)
        return angle, mismatch, direction, span, count

    def penalty(self, rows: CheckRows, at=None) -> np.ndarray:
        """``(k,)``: the direction's angle, and the heading mismatch when the query turns, weighted."""
        angle, mismatch, _, _, _ = self._measures(rows, at)
        penalty = DIRECTION_WEIGHT * angle / DIRECTION_UNIT
        return penalty if mismatch is None else penalty + HEADING_WEIGHT * mismatch

    def fails(self, rows: CheckRows, at=None) -> np.ndarray:
        """A row fails when its direction is off by more than the tolerance, its turn differs (or, for
        a query that keeps its heading, it is not on the same side of straight ahead), its context
        turns where the query's does not, or it runs where the query does not (or the other way)."""
        angle, mismatch, direction, span, count = self._measures(rows, at)
        motion = rows.motion
        off = angle > DIRECTION_TOLERANCE
        if mismatch is not None:
            off |= mismatch > HEADING_TOLERANCE
        else:  # the side of STRAIGHT_AHEAD is only meaningful for a window that keeps its heading
            off |= (angle_between(direction, 0.0) < STRAIGHT_AHEAD) != (abs(self.direction) < STRAIGHT_AHEAD)
        if self.straight is not None:
            lo, hi = self.straight.rows(self.duration, rows, at)
            off |= np.abs(window_sum(rows.prefix("turn"), lo, hi)) >= TURN_MIN
        if self.runs is not None:
            # Over a full window even at a motion's start (a share of 3 rows is noise): the rows the
            # trailing window lacks are taken after the row instead.
            lo, hi = window_around(motion, span - 1, span - count, rows.bounds, at)
            assert rows.feet is not None, "RootChecks reads feet (Check.reads)"
            flight = _window_count(in_flight(rows.feet)[:, None], lo, hi)[:, 0]
            off |= (flight >= FLIGHT_FRACTION * (hi - lo)) != self.runs
        return off


@dataclass(frozen=True)
class HandCheck(Check):
    """What the hands do over the query's context (:mod:`..hand_activity`).

    Attributes:
        duration: seconds of the query's window; context: where its context lies around it.
        raised: ``(left, right)``: whether each hand is raised in the context, each None (not checked)
            when raised on a share of it between ``RAISED_FRACTION`` and ``CLEARLY_RAISED`` (neither
            clearly); None for a query that moves about (a dance raises its hands at other times take
            to take).
        reversals: ``(left, right)`` sideways reversals of each wrist while raised, in the context.
    """

    duration: float
    context: Context
    raised: tuple[bool | None, bool | None] | None
    reversals: tuple[float, float]

    reads = ("hands",)

    def fails(self, rows: CheckRows, at=None) -> np.ndarray:
        """A row fails when, over the library context of a path ending there, either hand is clearly
        raised where the query's is not or clearly lowered where the query's is raised
        (``CLEARLY_RAISED`` / ``CLEARLY_LOWERED``), or either hand's reversals differ from the query's
        by more than the tolerance factor."""
        hands, motion, step = rows.hands, rows.motion, rows.step
        assert hands is not None, "HandCheck reads hands (Check.reads)"
        lo, hi = self.context.rows(self.duration, rows, at)  # one context for both counts
        lifted = wrist_raised(hands)
        share = _window_count(lifted, lo, hi) / (hi - lo)[:, None]  # (k, 2) of the context's rows
        counts = _window_count(raised_reversals(hands, motion, step, lifted), lo, hi)
        # |log((count + 1) / (query's + 1))| > tolerance, per hand, looked up by count (whole numbers
        # up to the window's length: one log per distinct count, not per row).
        grid = np.arange(int(counts.max()) + 1 if counts.size else 1, dtype=np.float64)[:, None]
        far = np.abs(np.log((grid + 1.0) / (np.asarray(self.reversals, np.float64) + 1.0))) > OSCILLATION_TOLERANCE
        off = far[counts[:, 0], 0] | far[counts[:, 1], 1]
        if self.raised is not None:  # a hand fails only when the match clearly does the other
            for k in range(2):
                if self.raised[k] is None:
                    continue
                off |= share[:, k] < CLEARLY_LOWERED if self.raised[k] else share[:, k] >= CLEARLY_RAISED
        return off


@dataclass(frozen=True)
class HandLeadCheck(Check):
    """A hand-led query's match is hand-led too (:func:`..hand_activity.hand_lead`: a dribble).

    Attributes:
        duration: seconds of the query's window; lead: its lead (> 0: the left hand leads; either
            hand may lead the match).
    """

    duration: float
    lead: float

    reads = ("hands",)

    def fails(self, rows: CheckRows, at=None) -> np.ndarray:
        """A row fails unless, over the library window ending there, one wrist travels at least
        ``2 ** LEAD_MATCH`` times the other's path and moves up and down at least
        ``LEAD_MATCH_VERTICAL`` of what it moves forwards and back (a walk swings both arms alike, or
        one more, forwards and back; a dribble with either hand bounces it)."""
        span = _rows(self.duration, rows.step_at(at))
        lo, hi = window_around(rows.motion, span - 1, np.zeros(len(span), np.int64), rows.bounds, at)
        assert rows.hands is not None, "HandLeadCheck reads hands (Check.reads)"
        lead, vertical = window_lead(*window_wrist_sums(rows.hands, rows.motion, lo, hi))
        return (np.abs(lead) < LEAD_MATCH) | (vertical < LEAD_MATCH_VERTICAL)


def raised_reversals(hands: np.ndarray, motion: np.ndarray, step: np.ndarray, lifted: np.ndarray) -> np.ndarray:
    """``(n, 2)`` bool: :func:`..hand_activity.hand_reversals` on the rows where that wrist is raised
    (``lifted``: :func:`..hand_activity.wrist_raised`). A raised hand held still while the other
    waves, or a hand swinging low at the side, does not count; a wave does (bandai1 bye / guide and
    bandai2's raises / waves: F1 +0.009 / +0.002)."""
    return hand_reversals(hands, motion, step) & lifted


def _window_count(flags: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(k, c)`` int64: how many of the 0/1 ``flags (n, c)`` are set over rows ``lo..hi - 1`` of each
    of ``k`` windows (:func:`..root_checks.window_around`), counted in integers."""
    n = len(flags)
    out = np.empty((len(lo), flags.shape[1]), dtype=np.int64)
    total = np.zeros(n + 1, dtype=np.int32 if n < 2 ** 31 else np.int64)
    for k in range(flags.shape[1]):  # a few columns, each 1-D (2x faster than one (n, k) cumsum)
        np.cumsum(flags[:, k] != 0, dtype=total.dtype, out=total[1:])
        np.subtract(total[hi], total[lo], out=out[:, k])
    return out


def query_context(frame_range, clip_range, frame_time: float) -> Context:
    """The query's :class:`Context`: ``CONTEXT_SECONDS`` around its window ``frame_range`` within
    ``clip_range`` (both inclusive frame numbers of the clip)."""
    a, b = context_range(frame_range, clip_range, frame_time)
    return Context(reach=((b - a) - (frame_range[1] - frame_range[0])) * float(frame_time))


def context_range(frame_range, clip_range, frame_time: float) -> tuple[int, int]:
    """The query's context as inclusive clip frame numbers: ``frame_range`` extended by up to
    ``CONTEXT_SECONDS`` each side, within ``clip_range``."""
    (lo, hi), (first, last) = frame_range, clip_range
    reach = int(round(CONTEXT_SECONDS / float(frame_time)))
    return max(first, lo - reach), min(last, hi + reach)


#: How a query's window travels (:func:`travel_kind`).
ONE_WAY, MOVES_ABOUT, STANDS = "one way", "moves about", "stands"


def travel_kind(channels: np.ndarray, frame_range, stage1: np.ndarray) -> str:
    """How the query travels over its window ``frame_range`` (inclusive) of its clip's ``(frames, 4)``
    channels, given its stage-1 channel weights ``stage1`` (``verified.query_weights``): ``STANDS``
    (mean ``speed`` below ``root_checks.TRAVEL_SPEED``), ``ONE_WAY`` (it travels, direction factor >=
    ``CHECK_CONSISTENCY``: a walk, a run) or ``MOVES_ABOUT`` (it travels in changing directions, or
    hand-led, whose direction weights are 0: a dance, a climb, a dribble). It decides the checks
    (:func:`query_checks`) and how the verified method ranks its matches."""
    lo, hi = frame_range
    if float(np.asarray(channels[lo:hi + 1, SPEED], np.float64).mean()) < TRAVEL_SPEED:
        return STANDS
    return ONE_WAY if stage1[AHEAD] / weight_vector(None)[AHEAD] >= CHECK_CONSISTENCY else MOVES_ABOUT


def query_checks(channels: np.ndarray, hands: np.ndarray, feet: np.ndarray, frame_range, clip_range,
                 frame_time: float, stage1: np.ndarray, stride: int, *, how: str | None = None,
                 lead: float | None = None) -> tuple:
    """The checks of a query (module docstring) from its clip's ``(frames, 4)`` channels,
    ``(frames, 6)`` hands and ``(frames, 1)`` feet, its window ``frame_range`` within ``clip_range``
    (inclusive frame numbers), its stage-1 channel weights ``stage1`` (``verified.query_weights``) and
    the verification's row ``stride``. ``how`` (:func:`travel_kind`) and ``lead`` (the window's
    :func:`..hand_activity.hand_lead`): when the caller has them (not computed again)."""
    lo, hi = frame_range
    duration = (hi - lo + 1) * float(frame_time)
    context = query_context(frame_range, clip_range, frame_time)
    a, b = context_range(frame_range, clip_range, frame_time)
    how = travel_kind(channels, frame_range, stage1) if how is None else how
    travels = how != STANDS
    if how == ONE_WAY:
        change = heading_change(channels, frame_time, lo, hi)
        keeps = not turns(change)  # its direction is judged over the context, else over the window
        straight = keeps and abs(heading_change(channels, frame_time, a, b)) < TURN_MIN
        runs = bool(in_flight(feet[lo:hi + 1:stride]).mean() >= FLIGHT_FRACTION)
        return (RootChecks(duration=duration,
                           direction=travel_direction(channels, a, b) if keeps else travel_direction(channels, lo, hi),
                           heading=None if keeps else change, straight=context if straight else None, runs=runs,
                           direction_over=context if keeps else None),)
    rows = np.asarray(hands[a:b + 1:stride])
    motion, step = np.zeros(len(rows), np.int64), np.full(len(rows), frame_time * stride)
    lifted = wrist_raised(rows)
    flips = raised_reversals(rows, motion, step, lifted)
    # A query hand raised on a share between RAISED_FRACTION and CLEARLY_RAISED is not judged (None): a
    # match is held to what the query clearly does (thirteenth pass: bandai1 bow 0.573 -> 0.600, guide
    # 0.566 -> 0.596; docs/quality.md)
    up = [None if RAISED_FRACTION <= x < CLEARLY_RAISED else bool(x >= RAISED_FRACTION) for x in lifted.mean(axis=0)]
    checks = (HandCheck(duration=duration, context=context, raised=None if travels else (up[0], up[1]),
                        reversals=(float(flips[:, 0].sum()), float(flips[:, 1].sum()))),)
    lead = (hand_lead(hands[lo:hi + 1]) if lead is None else lead) if travels else 0.0
    return checks + ((HandLeadCheck(duration=duration, lead=lead),) if lead else ())
