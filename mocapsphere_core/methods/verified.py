"""The "verified" method (the default): robust cover retrieval with query-adapted root channels,
then every retrieved motion verified against the query clip over time and ranked by that.

Stage 1, one pass over the memory-mapped frame arrays (``features`` and ``channels``), is the robust
method's cover retrieval (:mod:`.robust`: per-pose radii, minimum durations, cyclic Remark
Sequences, relative coverage) with one change measured on the three shared sets:

* **Direction weights from the query.** The robust method weighs the travel-direction channels
  (``ahead``, ``aside``) by a fixed 6. That is right for a walk, which travels one way (forwards,
  backwards, to a side: the direction is what tells those classes apart), and for a gesture made
  standing (its direction channels are faded to 0, which keeps walking takes away). It is wrong for
  a dance, a dribble or a climb, which moves about in changing directions: there the channels only
  add noise that another take of the same activity does not share. So when the query travels
  (mean ``speed`` over its frame range at least ``TRAVEL_SPEED`` legs/s), the direction weights are
  multiplied by its direction consistency ``(|mean direction| / mean |direction|) ** DIRECTION_POWER``:
  1 for a walk in any one direction, near 0 for a clip whose direction wanders. Taken from the query
  alone; the speed and turn weights are the robust ones.

Stage 2, only on the motions stage 1 retrieves: **verification by subsequence dynamic time
warping** (:mod:`..dtw`) of the query's frame range (or whole clip) against each retrieved motion,
over a descriptor that stage 1 does not see: where the hands are (the ``hands`` frame array,
:mod:`..descriptors`) and the root motion channels, all at about ``VERIFY_HZ`` frames per second.
The matches are ranked by that verified cost (lower = closer), so the files that really move like
the query come first; the threshold-free ranking of every file (average precision) puts the
retrieved files in that order, then the others by their closest frame. Every match is verified, so
a motion's rank key depends on its own rows and the query only (shards merge exactly).

**Heading check** (:mod:`..heading`), for a query that travels in one direction
(``TRAVEL_SPEED``, direction factor at least ``HEADING_CONSISTENCY``) and turns over its frame range
by a change of direction (``heading.turns``: 45-180 degrees, e.g. a walk turning a corner): each
library row's heading change over the query's duration is compared with the query's, as
``mismatch = |change - query change| / max(|query change|, 90 degrees)``; the verified cost of a path
ending there gains ``HEADING_WEIGHT * mismatch``, and a match whose best path is off by more than
``HEADING_TOLERANCE`` is dropped. The body frame removes facing, so without it a walk turning left, one
turning right and a straight walk have the same poses.

The slider scales every stage-1 radius (``radius_scale``), as under robust; a motion's verified cost
does not depend on the slider and is computed once per motion, the first time it is retrieved.
"""

from __future__ import annotations

import numpy as np

from ..channels import CHANNEL_NAMES, weight_vector
from ..cover import check_delta, pose_minimum, row_norms_sq
from ..dtw import subsequence_dtw
from ..errors import MocapError
from ..heading import TURN, heading_change, trailing_change, turns
from ..protocols import IndexLike
from ..radii import auto_radii
from .base import QueryClip, features_row_sq
from .registry import Method, register_method
from .robust import MIN_RELATIVE_COVERAGE, RobustResult, is_cyclic

NAME = "verified"
#: Direction-channel weight factor ``consistency ** DIRECTION_POWER`` (see the module docstring).
DIRECTION_POWER = 2.0
#: A query travels (and its direction consistency counts) from this mean root speed, in leg lengths
#: per second: the shared sets' standing gestures (bow, wave, raise) stay below 0.15, the activities
#: that move about (dance 0.5, climb 0.55, dribble 1.2, walks 1.0-1.6) above.
TRAVEL_SPEED = 0.3
#: Frames per second of the verification (library rows and template are strided to about this).
VERIFY_HZ = 30.0
#: Verification descriptor weights: hands (6 columns) and the channels (speed, ahead, aside, turn).
VERIFY_HANDS = 4.0
VERIFY_CHANNELS = {"speed": 1.0, "ahead": 4.0, "aside": 4.0, "turn": 0.5}
_DIRECTION = [CHANNEL_NAMES.index("ahead"), CHANNEL_NAMES.index("aside")]
#: Heading check (module docstring). Measured on the three sets, LOO, F1 / mAP: bandai2 0.499 / 0.618 ->
#: 0.603 / 0.706 (walk-turn-left and -right F1 0.48 -> 1.00), cmu 0.619 / 0.729 -> 0.616 / 0.728 (walk
#: 0.82 -> 0.81: a CMU walk that drifts 48 degrees), bandai1 unchanged (no clip there turns). Weight 2
#: gave the same, 0.5 bandai2 mAP 0.678; the consistency gate keeps it off CMU's dances, which travel
#: about in changing directions (without it cmu F1 0.600).
HEADING_CONSISTENCY = 0.5
HEADING_WEIGHT = 1.0
HEADING_TOLERANCE = 0.5
HEADING_UNIT = np.radians(90.0)


def query_weights(channels: np.ndarray, frame_range) -> np.ndarray:
    """``(4,)`` float32 channel weights for one query: the robust defaults, with the direction weights
    times ``(|mean direction| / mean |direction|) ** DIRECTION_POWER`` over ``frame_range`` (inclusive)
    of the clip's ``(frames, 4)`` channels when the query travels (mean speed >= ``TRAVEL_SPEED``)."""
    w = weight_vector(None).copy()
    lo, hi = frame_range
    part = np.asarray(channels[lo:hi + 1], np.float64)
    speed = CHANNEL_NAMES.index("speed")
    if len(part) and part[:, speed].mean() >= TRAVEL_SPEED:
        direction = part[:, _DIRECTION]
        spread = float(np.linalg.norm(direction, axis=1).mean())
        consistency = float(np.linalg.norm(direction.mean(axis=0))) / spread if spread > 0 else 1.0
        w[_DIRECTION] *= np.float32(min(1.0, consistency) ** DIRECTION_POWER)
    return w


def verify_weights(stage1: np.ndarray) -> np.ndarray:
    """``(4,)`` float32 channel weights of the verification: :data:`VERIFY_CHANNELS`, with the
    direction weights scaled like stage 1's (``stage1`` = :func:`query_weights`)."""
    cw = np.array([VERIFY_CHANNELS[c] for c in CHANNEL_NAMES], np.float32)
    base = weight_vector(None)
    cw[_DIRECTION] *= stage1[_DIRECTION] / base[_DIRECTION]
    return cw


def _verify_columns(hands: np.ndarray, channels: np.ndarray, cw: np.ndarray) -> np.ndarray:
    """``(n, 10)`` float32 verification descriptor of rows: weighted hands and channels (``cw``)."""
    return np.concatenate([np.asarray(hands, np.float32) * np.float32(VERIFY_HANDS),
                           np.asarray(channels, np.float32) * cw[None, :]], axis=1)


def stride_for(frame_time: float) -> int:
    """Rows to step so that ``frame_time`` data is verified at about ``VERIFY_HZ``."""
    return max(1, int(round(1.0 / (float(frame_time) * VERIFY_HZ))))


class VerifiedResult(RobustResult):
    """Stage 1 (robust cover retrieval) plus per-motion verified costs for the ranking.

    Attributes:
        template: ``(m, 10)`` float32 verification descriptor of the query's frame range.
        verified: ``(motions,)`` float64 verified cost (mean per-frame distance along the best warp
            path), ``nan`` until a motion is first retrieved, ``inf`` when no path fits.
    """

    method = NAME

    def __init__(self, *args, template: np.ndarray, verify_w: np.ndarray, heading=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.template, self.verify_w = template, verify_w
        self.heading = heading  # (query's heading change in radians, its duration in s), or None
        self.verified = np.full(len(self.entries), np.nan)
        self.heading_mismatch = np.zeros(len(self.entries))

    def _verify(self, motions: np.ndarray) -> None:
        """Compute the verified cost of ``motions`` (entry numbers) not yet verified: one vectorised
        DTW over their rows, strided to about ``VERIFY_HZ``."""
        todo = motions[np.isnan(self.verified[motions])]
        if todo.size == 0:
            return
        ft = self.index.frame_times()
        hands, channels = self.index.array("hands"), self.index.array("channels")
        rows = [np.arange(self.starts[i] + self.entries[i].first_frame, self.starts[i + 1], stride_for(ft[i]))
                for i in todo.tolist()]
        motion = np.repeat(todo, [len(r) for r in rows])
        rows = np.concatenate(rows) if rows else np.zeros(0, np.int64)
        if rows.size == 0:
            self.verified[todo] = np.inf
            return
        cost = subsequence_dtw(self.template, _verify_columns(hands[rows], channels[rows], self.verify_w),
                               motion).astype(np.float64)
        mismatch = self._heading_mismatch(channels, rows, motion, ft)
        if mismatch is not None:
            cost += HEADING_WEIGHT * mismatch
        best = np.full(len(self.entries), np.inf)
        np.minimum.at(best, motion, cost)
        self.verified[todo] = best[todo]
        if mismatch is not None:
            # The mismatch of each motion's best path end (the first row of the lowest cost).
            order = np.lexsort((np.arange(len(cost)), cost, motion))
            first = order[np.r_[True, motion[order][1:] != motion[order][:-1]]]
            self.heading_mismatch[motion[first]] = mismatch[first]

    def _heading_mismatch(self, channels, rows, motion, ft) -> np.ndarray | None:
        """``(n,)`` heading mismatch of each verified row (module docstring), or None without a check."""
        if self.heading is None:
            return None
        change, duration = self.heading
        step = ft[motion] * np.array([stride_for(t) for t in ft], np.float64)[motion]  # seconds per row
        span = np.maximum(1, np.round(duration / step)).astype(np.int64)
        lib = trailing_change(channels[rows, TURN], step, motion, span)
        return np.abs(lib - change) / max(abs(change), HEADING_UNIT)

    def filter_matches(self, delta, kinds, segs):
        """Robust's rules, then (with a heading check) drop matches whose best path turns differently."""
        kinds, segs = super().filter_matches(delta, kinds, segs)
        if self.heading is None or not kinds.any():
            return kinds, segs
        self._verify(np.flatnonzero(kinds))
        drop = (kinds > 0) & (self.heading_mismatch > HEADING_TOLERANCE)
        if drop.any():
            kinds = np.where(drop, 0, kinds).astype(np.int8)
            keep = ~drop[segs[0]]
            segs = tuple(x[keep] for x in segs)
        return kinds, segs

    def at_delta(self, delta=None):
        """The matches at ``delta``, every one verified first, ranked by :meth:`sort_key`."""
        self._verify(np.flatnonzero(self.match_kinds(delta)))
        return super().at_delta(delta)

    def sort_key(self, match):
        """Verified cost (lower first), then robust's score, then path: a function of the motion and
        the query only, so shard-by-shard answers merge into the one-process order."""
        return (float(self.verified[match.entry]), -match.score, match.file)

    def json_row(self, match) -> dict:
        """A result row with the match's ``verified`` cost beside robust's fields."""
        return {**super().json_row(match), "verified": round(float(self.verified[match.entry]), 6)}


def run(index: IndexLike, query, clip: QueryClip) -> VerifiedResult:
    """The verified method over ``index`` for ``query`` and its ``clip`` (see the module docstring)."""
    centres = clip.feature_centres(index)
    feats = index.features
    ch = clip.array("channels")
    n_clip = len(ch)
    lo, hi = query.frame_range if query.frame_range is not None else (clip.first_frame, n_clip - 1)
    lo, hi = max(int(lo), int(clip.first_frame)), min(int(hi), n_clip - 1)
    if hi < lo:
        raise MocapError(f"empty frame range {query.frame_range} for a clip of {n_clip} frames", query.source)
    w = query_weights(ch, (lo, hi))
    centres = [np.concatenate([c, ch[np.asarray(f, np.intp)] * w[None, :]], axis=1)
               for c, f in zip(centres, query.key_poses)]
    auto = auto_radii(centres)
    radii = np.full(len(centres), float(query.delta)) if query.delta is not None else \
        auto * float(query.radius_scale or 1.0)
    check_delta(float(radii.mean()))
    valid, _ = index.row_tables()
    lib_channels = index.array("channels")
    row_sq = index.derived(("verified_row_sq", tuple(w.tolist())),
                           lambda: features_row_sq(index) + row_norms_sq(lib_channels * w[None, :]))
    nearest, relative = pose_minimum(feats, centres, scales=radii, extra=((lib_channels, w),), valid=valid,
                                     row_sq=row_sq)
    clip_nearest = clip_relative = None
    if MIN_RELATIVE_COVERAGE > 0:
        clip_rows = np.asarray(clip.features, np.float32)
        clip_valid = np.arange(len(clip_rows)) >= clip.first_frame
        clip_nearest, clip_relative = pose_minimum(clip_rows, centres, scales=radii, extra=((ch, w),),
                                                   valid=clip_valid)
    step = stride_for(clip.frame_time)
    vw = verify_weights(w)
    template = _verify_columns(clip.array("hands")[lo:hi + 1:step], ch[lo:hi + 1:step], vw)
    return VerifiedResult(index, query, centres, radii, float(auto.mean()), nearest, relative,
                          is_cyclic(query.key_poses), w, clip_nearest, clip_relative, clip.frame_time,
                          template=template, verify_w=vw, heading=query_heading(ch, (lo, hi), clip.frame_time, w))


def query_heading(channels: np.ndarray, frame_range, frame_time: float, stage1: np.ndarray):
    """``(heading change in radians, duration in s)`` of the query's ``frame_range`` when the heading
    check applies (it travels, in one direction, and turns: module docstring), else None."""
    lo, hi = frame_range
    travels = float(np.asarray(channels[lo:hi + 1, CHANNEL_NAMES.index("speed")], np.float64).mean()) >= TRAVEL_SPEED
    consistent = stage1[_DIRECTION[0]] / weight_vector(None)[_DIRECTION[0]] >= HEADING_CONSISTENCY
    change = heading_change(channels, frame_time, lo, hi)
    if not (travels and consistent and turns(change)):
        return None
    return change, (hi - lo + 1) * float(frame_time)


METHOD = register_method(Method(
    name=NAME, run=run, arrays=("features", "channels", "hands"), slider="scale", label="verified",
    description="robust cover retrieval with direction weights from the query, ranked by time-warped "
                "verification of hands and root motion"))
