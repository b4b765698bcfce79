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
  1 for a walk in any one direction, near 0 for a clip whose direction wanders. Since this round the
  speed weight too (how fast a dance or a climb moves about is as take-specific as where to: cmu F1
  0.672 -> 0.676, climb 0.84 -> 0.85, walk 0.79 -> 0.80; the Bandai sets unchanged;
  the speed weight scaled by consistency^4 instead: 0.675 / 0.690 / 0.836, a cut at consistency 0.5 to
  0 or 0.5x: 0.676 / 0.691 / 0.836 and 0.675 / 0.691 / 0.836). Taken from the query alone; the turn
  weight is the robust one.
* **Hand-led travel ignores the direction.** A query that travels while one hand does much more than
  the other, up and down (:func:`..hand_activity.hand_lead`: dribbling a ball), is about the hand:
  CMU's dribbles go forwards, backwards, sideways and about, take by take, and one of them should
  find the others. Its direction weights are 0 (so it gets the hand checks of a query that moves
  about, plus :class:`.window_checks.HandLeadCheck`). Measured with that check: F1 / mAP cmu 0.680 /
  0.747 -> 0.749 / 0.812 (dribble 0.261 / 0.353 -> 0.607 / 0.677), bandai1 0.705 / 0.763 -> 0.695 /
  0.755 (its two "musical" side walks swing one arm up and down: walk-left 0.82 -> 0.78, walk-right
  0.97 -> 0.91), bandai2 unchanged; the direction weights x 0.25 instead: cmu 0.727 / 0.785. The
  check then asked for the same leading hand; since the twelfth pass either hand may lead, moving up
  and down (``window_checks.LEAD_MATCH_VERTICAL``): cmu 0.746 / 0.839 -> 0.762 / 0.851 (dribble 0.597
  -> 0.676: 06_04 dribbles with the left hand), the Bandai sets unchanged.
* **A window that turns without repeating ignores the direction** too (:func:`query_weights`: it travels,
  its key poses are not cyclic and it turns by 45-180 degrees): the heading check is for a gait turning
  a corner; a dance's turn step is take-specific. Twelfth pass: cmu 0.775 / 0.863 -> 0.792 / 0.881
  (dance 0.485 -> 0.561), the Bandai sets unchanged.

Stage 1 also lets **interchangeable key poses** stand for each other in the Remark and part
sequences (:func:`interchangeable_poses`: each pose's centre inside the other's cover domain, so a
frame near either gets one of the two labels by chance; judged at the automatic radii, whatever the
slider): a gesture that ends where it began ("hands down, up, down") matches a take whose frames come
out "down (3), up, down (1)". And a window of at least ``ANY_ORDER_SECONDS`` whose key poses do not
repeat matches them **in any order** (every order of the p poses, and of any p - 1 for "main
similar"): a long window that does not repeat is a sequence of moves that another take of the activity
makes in its own order (thirteenth pass: cmu F1 0.803 -> 0.809, dance 0.559 -> 0.584).

Stage 2, only on the motions stage 1 retrieves: **verification by subsequence dynamic time
warping** (:mod:`..dtw`) of the query's frame range (or whole clip) against each retrieved motion,
over a descriptor that stage 1 does not see: where the hands are (the ``hands`` frame array,
:mod:`..descriptors`) and the root motion channels, on every ``DTW_EVERY``-th row of rows strided to about
``VERIFY_HZ`` frames per second (``MOVING_DTW_EVERY``-th for a query that moves about; the checks read
every such row).
The matches are ranked by that verified cost (lower = closer), so the files that really move like
the query come first; a query that moves about (:func:`.window_checks.travel_kind`: a dance, a climb,
a dribble) ranks them by their chamfer distance to the query window's poses instead
(:meth:`VerifiedResult.pose_distances`, :meth:`VerifiedResult.rank_keys`). The threshold-free ranking
of every file (average precision) puts the retrieved files in that order, then the others by that
chamfer distance (:meth:`VerifiedResult.file_values`). Every match is verified (and measured), so a
motion's rank key depends on its own rows and the query only (shards merge exactly).

**Checks over the query's duration** (:mod:`.window_checks`), beside the DTW cost, at every
library row a path ends on: for a query that travels in one direction, which way it travels and how
far it turns (a walk, a walk diagonally to the left, a walk turning a corner have the same poses);
for any other query, how often each hand swings back and forth (a wave and a raise of the same hand
reach the same places), and for hand-led travel which hand leads (a dribble). A match whose best path
fails a check is dropped.

The slider scales every stage-1 radius (``radius_scale``), as under robust; a motion's verified cost
does not depend on the slider and is computed once per motion, the first time it is retrieved.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import cast

import numpy as np

from ..channels import CHANNEL_NAMES, weight_vector
from ..cover import check_delta, pose_minimum, zero_negatives
from ..dtw import laid_out_dtw, motion_layout
from ..errors import MocapError
from ..hand_activity import hand_lead
from ..layout import take_rows
from ..protocols import IndexLike
from ..radii import auto_radii
from .base import QueryClip, channel_squares, features_row_sq, first_frames, invalid_rows
from .registry import Method, register_method
from .robust import MIN_RELATIVE_COVERAGE, RobustResult, is_cyclic
from .window_checks import MOVES_ABOUT, CheckRows, query_checks, travel_kind
from ..root_checks import TRAVEL_SPEED, heading_change, turns
from ..sequence import any_order_sequences, interchangeable_patterns

NAME = "verified"
#: Direction-channel weight factor ``consistency ** DIRECTION_POWER`` (see the module docstring).
DIRECTION_POWER = 2.0
#: Frames per second of the verification's rows (library rows and template are strided to about this:
#: CMU's 120 Hz every 4th frame, Bandai's 30 Hz every frame): what the checks and the pose distances read.
VERIFY_HZ = 30.0
#: The DTW reads every this many of those rows (template and library alike: about 10 Hz for all data).
#: Tenth pass, LOO F1 / mAP cmu, bandai1, bandai2 with 1: 0.749 / 0.840, 0.695 / 0.782, 0.835 / 0.872;
#: with 2: 0.746 / 0.839, 0.694 / 0.781, 0.837 / 0.874, for 4x fewer DTW cells. The checks at 15 Hz too
#: cost cmu F1 0.027 (climbs 0.848 -> 0.764); DTW and checks at 19 Hz (CMU every 6th frame, Bandai every
#: 2nd) were as good but verify 120 Hz and 30 Hz files at different rates (docs/quality.md, tenth pass).
#: Thirteenth pass (the checks still read every row), 2 / 3 / 4: 0.8036 / 0.8904, 0.6937 / 0.7808, 0.8368 /
#: 0.8735; 0.8030 / 0.8904, 0.6938 / 0.7805, 0.8370 / 0.8738; 0.8030 / 0.8903, 0.6933 / 0.7805, 0.8368 /
#: 0.8743 (per class within 0.01): 3 for 2.25x fewer DTW cells; at 4M frames, in one process, the bench's
#: 11 queries' median 106 -> 101 ms, their re-threshold's mean 19.5 -> 16.5 ms (4: 97 ms, 16.3 ms).
DTW_EVERY = 3
#: The DTW of a query that moves about (``window_checks.travel_kind``) reads every MOVING_DTW_EVERY-th
#: verified row (about 5 Hz), template and motions alike: its matches rank by pose distance, so its
#: DTW only places the checks (each motion's best path end) and breaks ties. Twelfth pass, LOO F1 /
#: mAP cmu at 2 / 4 / 6 / 8 rows: 0.802 / 0.890, 0.801 / 0.888, 0.804 / 0.890, 0.800 / 0.888 (the
#: Bandai sets within 0.0001: 3 of their queries move about); at 4M frames, alternating in fresh
#: processes, 2 against 6: dance 05_14 421-482 -> 294-350 ms, dribble 06_02 666-781 -> 415-576 ms,
#: dance 05_03 722-1,456 -> 607-972 ms, dribbles 06_04 / 06_06 524-663 / 409-486 -> 459-616 /
#: 374-412 ms (9x fewer DTW cells).
MOVING_DTW_EVERY = 6
#: Verified rows per thread at least (the verification of more is split by motions over threads). Measured
#: at 4M frames, 1 thread / 2 threads (ms): 38k rows (a jump) 8.0 / 10.4, 45k 6.8 / 7.9, 86k 9.7 / 7.3-10.7,
#: 97k 10.9 / 8.3, 155k 26.8 / 22.0, 228k 55.5 / 28.1, 471k (a walk) 81-123 / 57-80.
VERIFY_THREAD_ROWS = 50_000
#: Poses of the query window, and frames of each file (evenly spaced), of the chamfer distance that
#: ranks the files not retrieved, and the matches of a query that moves about
#: (:meth:`VerifiedResult.pose_distances`). LOO mAP cmu / bandai1 / bandai2 (eighth pass: the tail
#: only), the window's direction alone, with 8: 0.818 / 0.765 / 0.872, 16: 0.821 / 0.765 / 0.872, 32
#: and 64: 0.822 / 0.766 / 0.872; both directions at 32: 0.827 / 0.782 / 0.872. Ninth pass, with the
#: matches of a query that moves about ranked by it, window poses x file frames 16 x 32 / 32 x 32 /
#: 64 x 64 / 128 x 128 / 32 x every frame: cmu 0.843 / 0.840 / 0.843 / 0.843 / 0.842 (the Bandai sets
#: within 0.001): flat, 32 stays.
RANK_POSES = 32
#: Decimals the pose distances keep (``VerifiedResult.pose_distances``): those of the JSON rows.
POSE_DECIMALS = 6
#: Of a motion's verified rows, the first direction of that distance reads every RANK_EVERY-th (from its
#: first: about 7.5 Hz; the other direction, RANK_POSES of its frames). For speed: a CMU dance at 4M frames
#: measures 1.0M rows, 520-550 ms of a 820-860 ms query, at every verified row. LOO mAP cmu / bandai1 /
#: bandai2 at 1 / 2 / 4 / 8: 0.8392 / 0.7806 / 0.8737, 0.8391 / 0.7807 / 0.8737, 0.8390 / 0.7807 /
#: 0.8735, 0.8346 / 0.7809 / 0.8729 (F1 does not move): a pose held for a fraction of a second is met
#: at 7.5 Hz as closely as at 30 Hz, to within 0.0002 of mAP.
RANK_EVERY = 4
#: A window of at least this many seconds whose key poses do not repeat (not cyclic) matches them in any
#: order (:meth:`VerifiedResult.patterns`): a long window that does not repeat is a sequence of moves,
#: and another take of the activity makes them in its own order (CMU's 14 dances are 14 choreographies).
#: Thirteenth pass, LOO F1 / mAP with the gate at 0 (every non-cyclic window) / 3 / 4.5 / 5 / 6 / 7 / 8 /
#: 10 s: cmu 0.8087 / 0.8918 up to 6 s, 0.8074 / 0.8914 at 7-8 s, 0.8036 / 0.8904 at 10 s (from 0.8030
#: / 0.8904; dance 0.559 -> 0.584, AP 0.751 -> 0.758); bandai1 0.6985 / 0.7822 at 0-3 s, 0.6992 / 0.7833
#: at 4.5-5.5 s, 0.6993 / 0.7833 (unchanged) from 6 s (bow 0.600 -> 0.592 at 0 s); bandai2 0.8397 /
#: 0.8744 at 0 s (raise-up-both-hands 0.667 -> 0.694), unchanged from 3 s. The windows' durations
#: overlap across classes (bandai2's waves 5.6-8.5 s, bandai1's gestures 0.7-10.9 s, CMU's dances 3.6-11.3
#: s), so the gate is where no set loses, not a boundary between activities.
ANY_ORDER_SECONDS = 6.0
#: ... for at most this many key poses (the orders are enumerated as patterns: 6! = 720).
ANY_ORDER_POSES = 6
#: Library rows per block of that ranking (whole motions; (rows, RANK_POSES) float64 squares, 8 MiB).
RANK_BLOCK_ROWS = 1 << 15
#: Verification descriptor weights: hands (6 columns) and the channels (speed, ahead, aside, turn).
VERIFY_HANDS = 4.0
VERIFY_CHANNELS = {"speed": 1.0, "ahead": 4.0, "aside": 4.0, "turn": 0.5}
_DIRECTION = [CHANNEL_NAMES.index("ahead"), CHANNEL_NAMES.index("aside")]
#: The channels of how the root travels: scaled by the query's direction consistency (module docstring).
_TRAVEL = [CHANNEL_NAMES.index("speed")] + _DIRECTION


def query_weights(channels: np.ndarray, frame_range, hands: np.ndarray | None = None, *,
                  frame_time: float | None = None, cyclic: bool = True, lead: float | None = None) -> np.ndarray:
    """``(4,)`` float32 channel weights for one query: the robust defaults, with the speed and direction
    weights times ``(|mean direction| / mean |direction|) ** DIRECTION_POWER`` over ``frame_range``
    (inclusive) of the clip's ``(frames, 4)`` channels when the query travels (mean speed >=
    ``TRAVEL_SPEED``), and the direction weights 0 when it travels hand-led (the clip's ``(frames, 6)``
    ``hands`` over the range: :func:`..hand_activity.hand_lead`) or, given its ``frame_time``, when it
    is not ``cyclic`` (its key poses do not repeat: :func:`.robust.is_cyclic`) and its window turns
    (``root_checks.turns``: 45-180 degrees). ``lead``: the window's :func:`..hand_activity.hand_lead`
    when the caller has it (it is not computed again).

    Why the last: a window that turns is compared by its turn (``window_checks.RootChecks``'s heading
    check), which fits a gait turning a corner, a repeated motion (bandai2's turning walks); a window
    that turns without repeating is an activity whose turns are take-specific (CMU's dances 05_14 and
    05_15 turn 119 and 136 degrees over their whole-clip windows and found 1-2 of 13 dances), so it moves
    about, like hand-led travel. Twelfth pass, LOO F1 / mAP cmu 0.775 / 0.863 -> 0.792 / 0.881 (dance
    0.485 -> 0.561: 05_14 0.18 -> 0.72, 05_15 0.12 -> 0.71; climb 0.848 -> 0.859), the Bandai sets
    unchanged; for the queries that travel one way only: 0.791 / 0.878; every non-cyclic travelling
    query, turning or not: 0.794 / 0.886 but bandai1 0.694 / 0.781 -> 0.680 / 0.763 (its styled walks
    that the suggestion finds no cycle in)."""
    w = weight_vector(None).copy()
    lo, hi = frame_range
    part = np.asarray(channels[lo:hi + 1], np.float64)
    speed = CHANNEL_NAMES.index("speed")
    if len(part) and part[:, speed].mean() >= TRAVEL_SPEED:
        direction = part[:, _DIRECTION]
        spread = float(np.linalg.norm(direction, axis=1).mean())
        consistency = float(np.linalg.norm(direction.mean(axis=0))) / spread if spread > 0 else 1.0
        w[_TRAVEL] *= np.float32(min(1.0, consistency) ** DIRECTION_POWER)
        if lead is None and hands is not None:
            lead = hand_lead(hands[lo:hi + 1])
        if lead:
            w[_DIRECTION] = 0.0
        if frame_time is not None and not cyclic and turns(heading_change(channels, frame_time, lo, hi)):
            w[_DIRECTION] = 0.0
    return w


def verify_weights(stage1: np.ndarray) -> np.ndarray:
    """``(4,)`` float32 channel weights of the verification: :data:`VERIFY_CHANNELS`, with the
    direction weights scaled like stage 1's (``stage1`` = :func:`query_weights`)."""
    cw = np.array([VERIFY_CHANNELS[c] for c in CHANNEL_NAMES], np.float32)
    base = weight_vector(None)
    cw[_DIRECTION] *= stage1[_DIRECTION] / base[_DIRECTION]
    return cw


def _verify_columns(hands: np.ndarray, channels: np.ndarray, cw: np.ndarray) -> np.ndarray:
    """``(n, 10)`` float32 verification descriptor of rows: weighted hands and channels (``cw``),
    written straight into one array (no concatenated temporaries)."""
    hands, channels = np.asarray(hands), np.asarray(channels)
    out = np.empty((len(hands), hands.shape[1] + channels.shape[1]), dtype=np.float32)
    np.multiply(hands, np.float32(VERIFY_HANDS), out=out[:, :hands.shape[1]], casting="same_kind")
    np.multiply(channels, cw[None, :], out=out[:, hands.shape[1]:], casting="same_kind")
    return out


def interchangeable_poses(centres, radii) -> list[set[int]]:
    """Per pose (index ``k - 1``), the 1-based poses it is interchangeable with, itself included: the
    first and the last of three or more key poses are when some centre of each lies inside the other's
    cover domain (closer than the smaller radius): a gesture that ends where it began ("hands down, up,
    down"; bandai2's raises: the closest pair is the first and last pose in 37 of 42 queries), whose
    frames near either get one of the two labels by chance. Only that pair, and only for a query that
    is not cyclic (:meth:`VerifiedResult.patterns`): with every close pair interchangeable (a wave's
    three poses all lie within a radius) the patterns accept nearly any order, for the same F1
    (bandai2 0.836 either way) and more matches to verify.

    Args:
        centres: per pose a ``(k_j, D)`` array of its centres; radii: ``(p,)`` per-pose radii.
    """
    p = len(centres)
    classes = [{k + 1} for k in range(p)]
    if p < 3:
        return classes
    gap = np.linalg.norm(np.asarray(centres[0])[:, None] - np.asarray(centres[-1])[None], axis=-1).min()
    if gap < min(float(radii[0]), float(radii[-1])):
        classes[0].add(p)
        classes[-1].add(1)
    return classes


def _lowest(values: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(lowest (g,), first (g,))`` of ``(n,)`` ``values`` in ``g`` runs beginning at ``starts``
    (increasing, the first 0): each run's minimum and the first row holding it (one pass, no sort)."""
    low = np.minimum.reduceat(values, starts)
    hits = np.flatnonzero(values == np.repeat(low, np.diff(np.append(starts, len(values)))))
    return low, hits[np.searchsorted(hits, starts)]


def _best_with_penalty(dtw: np.ndarray, starts: np.ndarray, checks, rows) -> tuple[np.ndarray, np.ndarray]:
    """Each motion's verified cost, the lowest ``dtw + penalties`` over its rows (motion ``k`` holds
    rows ``starts[k]..starts[k + 1] - 1`` of ``(n,)`` ``dtw``), and the first row holding it.

    Penalties are >= 0 and asked only where they can matter: the row of a motion's lowest DTW cost
    bounds its verified cost from above (``U`` = that row's DTW cost + its penalty), so only rows whose
    DTW cost alone is at most ``U`` can hold the lowest sum. Exactly the result of penalising every
    row (a row's penalty does not depend on which rows are asked). Measured on a 4M-frame library's walk
    queries (471k and 435k rows): 28.3 -> 19.7 ms and 26.9 -> 17.4 ms; the prefix sums over every
    row that each window needs are taken once for all three askings (``CheckRows.prefix``)."""
    def penalised(at: np.ndarray) -> np.ndarray | None:  # dtw[at] plus each check's penalty, in turn
        cost = None
        for check in checks:
            extra = check.penalty(rows, at)
            if extra is not None:
                cost = (dtw[at] if cost is None else cost) + extra
        return cost

    low, first = _lowest(dtw, starts)
    bound = penalised(first)
    if bound is None:
        return low, first
    runs = np.diff(np.append(starts, len(dtw)))
    candidates = np.flatnonzero(dtw <= np.repeat(bound, runs))  # every motion keeps its ``first``
    summed = penalised(candidates)
    assert summed is not None  # the same checks that gave the bound
    cost, best = _lowest(summed, np.searchsorted(candidates, starts))
    return cost, candidates[best]


def chamfer_squares(rows: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """``(n, k)`` float64 ``||a||^2 - 2 a.b`` of ``(n, D)`` ``rows`` against ``(k, D)`` float64 ``poses``:
    the squared distance less ``||b||^2`` (the same down a column: added after a minimum over rows).
    One float64 BLAS product; the squared distance rounds by ~1e-15 (:meth:`VerifiedResult.pose_distances`)."""
    x = np.asarray(rows, np.float64)
    out = x @ (-2.0 * poses.T)
    out += np.einsum("ij,ij->i", x, x)[:, None]
    return out


def _strided_rows(lo: np.ndarray, step: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(rows (count.sum(),) int64, offset (count.sum(),) int64)``: for each of ``k`` motions in turn,
    its ``count`` rows ``lo + j * step``, and ``j`` (``0 .. count - 1``)."""
    count = np.asarray(count, np.int64)
    offset = np.arange(int(count.sum()), dtype=np.int64) - np.repeat(np.cumsum(count) - count, count)
    return np.repeat(lo, count) + offset * np.repeat(step, count), offset


def _thread_groups(rows: np.ndarray, cpus: int) -> list[slice]:
    """Contiguous groups of motions with about as many of ``rows`` (``(k,)`` verified rows per motion)
    each, one per thread: ``min(cpus, total // VERIFY_THREAD_ROWS)`` of them (one for a few rows)."""
    total = int(rows.sum())
    threads = max(1, min(cpus, total // VERIFY_THREAD_ROWS, len(rows)))
    if threads == 1:
        return [slice(0, len(rows))]
    before = np.concatenate([[0], np.cumsum(rows)])  # rows of the motions before each cut
    targets = total * np.arange(1, threads) / threads
    cut = np.searchsorted(before, targets)  # the first cut at or past each target, or the one before it
    cut -= (targets - before[cut - 1]) <= (before[cut] - targets)
    bounds = [0] + np.clip(cut, 1, len(rows) - 1).tolist() + [len(rows)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def stride_for(frame_time: float) -> int:
    """Rows to step so that ``frame_time`` data is verified at about ``VERIFY_HZ``."""
    return int(strides_for(np.array([frame_time]))[0])


def strides_for(frame_times: np.ndarray) -> np.ndarray:
    """``(k,)`` int64 :func:`stride_for` of each of ``(k,)`` frame times (ties round to even, as
    Python's ``round``)."""
    return np.maximum(1, np.rint(1.0 / (np.asarray(frame_times, np.float64) * VERIFY_HZ))).astype(np.int64)


class VerifiedResult(RobustResult):
    """Stage 1 (robust cover retrieval) plus per-motion verified costs for the ranking.

    Attributes:
        template: ``(m, 10)`` float32 verification descriptor of the query's frame range (every
            :attr:`dtw_every`-th verified row: ``DTW_EVERY``, or ``MOVING_DTW_EVERY`` for a query that
            moves about).
        verified: ``(motions,)`` float64 verified cost (mean per-frame distance along the best warp
            path), ``nan`` until a motion is first retrieved, ``inf`` when no path fits.
        by_poses: the query moves about (``window_checks.travel_kind``): its matches rank by
            ``pose_distance``, ``(motions,)`` float64 (:meth:`pose_distances`), ``nan`` until a motion
            is first retrieved (or :meth:`file_values` measures every motion).
    """

    method = NAME

    def __init__(self, *args, template: np.ndarray, verify_w: np.ndarray, checks: tuple = (),
                 rank_poses: np.ndarray, auto_radii: np.ndarray | None = None, by_poses: bool = False,
                 dtw_every: int = DTW_EVERY, any_order: bool = False, **kwargs):
        super().__init__(*args, **kwargs)
        self.template, self.verify_w = template, verify_w
        # (k, D) poses of the query window, in the stage-1 space: the threshold-free ranking's yardstick
        self.rank_poses = np.asarray(rank_poses, np.float32)
        # The automatic radii (scale 1) decide which key poses are interchangeable: not the slider, so
        # a result re-thresholded in the app and the same query run at that scale by the CLI agree.
        self.auto_radii = self.radii if auto_radii is None else np.asarray(auto_radii, np.float64)
        self.checks = tuple(checks)  # window_checks.query_checks: what a verified path must also satisfy
        self.verified = np.full(len(self.entries), np.nan)
        self.off_course = np.zeros(len(self.entries), dtype=bool)  # best path fails a check
        # A query that moves about ranks its matches by pose_distances (rank_keys), nan until known.
        self.by_poses = bool(by_poses)
        self.ranked_by = "pose_distance" if self.by_poses else "verified"
        self.pose_distance = np.full(len(self.entries), np.nan)
        self._patterns: tuple | None = None
        # Rows the DTW steps (DTW_EVERY; MOVING_DTW_EVERY for a query that moves about), as the template.
        self.dtw_every = int(dtw_every)
        # A long window that does not repeat matches its key poses in any order (ANY_ORDER_SECONDS).
        self.any_order = bool(any_order)

    def twin(self) -> VerifiedResult:
        """:meth:`CoverResult.twin`, with copies of the verified costs and checks found so far (they
        are written as deltas retrieve new motions)."""
        other = cast(VerifiedResult, super().twin())
        other.verified, other.off_course = self.verified.copy(), self.off_course.copy()
        other.pose_distance = self.pose_distance.copy()
        return other

    def file_values(self) -> np.ndarray:
        """``(motions,)`` float64, threshold-free: how :meth:`ranking` orders the files the threshold does
        not retrieve: every motion's :meth:`pose_distances` (kept for :meth:`rank_keys`). A file that
        comes near the query's poses throughout, and holds little else, ranks above one that holds a
        single pose closely (the base's rule: the closest frame to any key pose). mAP cmu / bandai1 /
        bandai2 0.812 / 0.755 / 0.866 -> 0.827 / 0.782 / 0.872 (docs/quality.md, eighth pass). For
        evaluation (``mocapsphere loo``), not for a query: a pass over the whole library."""
        every = self.pose_distances(np.arange(len(self.entries)))
        unknown = np.isnan(self.pose_distance)
        self.pose_distance[unknown] = every[unknown]  # the same values: pose_distances is exact
        return every

    def pose_distances(self, motions: np.ndarray) -> np.ndarray:
        """``(len(motions),)`` float64 for increasing motion numbers ``motions``: the symmetric chamfer
        distance between each motion and the query window, in mean radii: the mean over the window's
        :data:`RANK_POSES` poses (:attr:`rank_poses`) of the motion's closest valid frame to each (every
        :data:`RANK_EVERY`-th of its verified rows, those at about ``VERIFY_HZ``), plus the mean over
        :data:`RANK_POSES` evenly spaced valid frames of the motion of their closest window pose (``inf``
        for a motion with no valid frame), rounded to :data:`POSE_DECIMALS`.

        A function of the motion's own rows and the query only, to the last digit kept: the squared
        distances are float64 (:func:`chamfer_squares`), whose rounding (~1e-8 near 0, where float32's
        expanded form errs by ~1e-3 and changed with the rows beside a motion in a block) is far below
        the digits kept, so shard-by-shard answers and any subset of motions agree with one pass over
        all. Whole motions in blocks of about :data:`RANK_BLOCK_ROWS` rows, so the ``(rows, RANK_POSES)``
        products stay a few MiB at any library size."""
        motions = np.asarray(motions, np.int64)
        out = np.full(motions.size, np.inf)
        if motions.size == 0:
            return out
        poses = np.asarray(self.rank_poses, np.float64)
        poses_sq = np.einsum("ij,ij->i", poses, poses)
        lo, step, count, _ = self._verify_counts(motions)  # valid rows, strided to about VERIFY_HZ ...
        count = -(-count // RANK_EVERY)  # ... of which every RANK_EVERY-th, from the first
        rows, _ = _strided_rows(lo, step * RANK_EVERY, count)
        if rows.size:
            group = np.repeat(np.arange(motions.size), count)  # position in ``motions`` of each row's motion
            bounds = (np.cumsum(count) - count)[count > 0]  # first row of each motion held
            cuts = np.unique(np.append(bounds[np.searchsorted(bounds, np.arange(0, rows.size, RANK_BLOCK_ROWS),
                                                              side="right") - 1], rows.size))
            for a, b in zip(cuts[:-1].tolist(), cuts[1:].tolist()):  # loop over blocks of whole motions
                firsts = bounds[(bounds >= a) & (bounds < b)]
                squares = chamfer_squares(self.stage1_rows(rows[a:b]), poses)  # (b - a, RANK_POSES)
                closest = np.minimum.reduceat(squares, firsts - a, axis=0)  # (motions, RANK_POSES)
                out[group[firsts]] = np.sqrt(zero_negatives(closest + poses_sq[None, :])).mean(axis=1)
        # The other direction: RANK_POSES frames of each motion (repeats in one of fewer valid frames).
        lo, hi = self.starts[motions], self.starts[motions + 1]
        first = lo + first_frames(self.index)[motions]
        valid = np.flatnonzero(first < hi)
        if valid.size:
            span = (hi - 1 - first)[valid]
            steps = np.rint(np.linspace(0.0, 1.0, RANK_POSES)[None, :] * span[:, None]).astype(np.int64)
            picked = first[valid, None] + steps  # (motions, RANK_POSES) rows
            squares = chamfer_squares(self.stage1_rows(picked.ravel()), poses) + poses_sq[None, :]
            out[valid] += np.sqrt(zero_negatives(squares.min(axis=1))).reshape(len(valid), RANK_POSES).mean(axis=1)
        return np.round(out / self.delta, POSE_DECIMALS)

    def patterns(self):
        """Robust's patterns, with interchangeable key poses (:func:`interchangeable_poses`) standing
        for each other: a raise marked "down, up, down" matches a take whose frames come out
        "down(3), up, down(1)" (F1 bandai2 0.822 -> 0.836, raises +0.02-0.05; cmu, bandai1 +0.002).
        The same at every delta: computed once. A long window that does not repeat (:attr:`any_order`,
        ``ANY_ORDER_SECONDS``) also takes every order of its key poses, and of any ``p - 1`` of them for
        "main similar"."""
        if self._patterns is None:
            full, parts = super().patterns()
            classes = interchangeable_poses(self.centres, self.auto_radii)
            # A cycle's last pose leads into its first: neighbours, not one pose twice.
            if not self.cyclic and any(len(c) > 1 for c in classes):
                full = interchangeable_patterns(full, classes)
                parts = [x for x in interchangeable_patterns(parts, classes) if x not in set(full)]
            if self.any_order:
                every, some = any_order_sequences(self.poses)
                full = sorted(set(full) | set(every))
                parts = sorted((set(parts) | set(some)) - set(full))
            self._patterns = (full, parts)
        return self._patterns

    def _verify(self, motions: np.ndarray) -> None:
        """Compute the verified cost of ``motions`` (entry numbers) not yet verified: one vectorised
        DTW over every :attr:`dtw_every`-th of their rows strided to about ``VERIFY_HZ``, plus the checks'
        penalties (read on every such row). Many rows are split by motions over threads
        (:data:`VERIFY_THREAD_ROWS`): each motion's cost comes from its own rows (to float32 rounding,
        which follows where they fall in the DTW's blocks, as in any batch of motions)."""
        todo = motions[np.isnan(self.verified[motions])]
        if todo.size == 0:
            return
        counts = self._verify_counts(todo)
        groups = _thread_groups(counts[2], os.cpu_count() or 1)
        if len(groups) == 1:
            self._verify_group(todo, counts)
            return
        with ThreadPoolExecutor(len(groups)) as pool:  # numpy releases the GIL in the gathers, products, ufuncs
            for _ in pool.map(lambda part: self._verify_group(todo[part], tuple(c[part] for c in counts), 1),
                              groups):
                pass  # re-raises a worker's error

    def _verify_group(self, todo: np.ndarray, counts: tuple, dtw_threads: int | None = None) -> None:
        """:meth:`_verify` of ``todo`` (increasing, none verified yet; ``counts``: their
        :meth:`_verify_counts`) on the calling thread (the DTW on at most ``dtw_threads``)."""
        rows, motion, seconds, offset = self._verify_rows(todo, counts)
        if rows.size == 0:
            self.verified[todo] = np.inf
            return
        # The DTW reads every dtw_every-th row of each motion, laid out (pad rows before each motion),
        # gathered from the maps in that order; a row it skips costs inf. The checks read every row of
        # the arrays they name (Check.reads), gathered once: a walk's checks never read the hands.
        first_rows = np.flatnonzero(offset == 0)  # each motion's first row
        sub = np.flatnonzero(offset % self.dtw_every == 0)
        layout = motion_layout(motion[sub])
        laid = rows[sub][layout.source]
        columns = _verify_columns(take_rows(self.index.array("hands"), laid),
                                  take_rows(self.index.array("channels"), laid), self.verify_w)
        dtw = np.full(len(rows), np.inf)
        dtw[sub] = laid_out_dtw(self.template, columns, layout.pad_rows, threads=dtw_threads)[layout.position]
        check_rows = None
        if self.checks:
            read = {name for check in self.checks for name in check.reads}
            arrays = {name: take_rows(self.index.array(name), rows) if name in read else None
                      for name in ("channels", "hands", "feet")}
            check_rows = CheckRows(**arrays, motion=motion, step=seconds)
        cost, best = _best_with_penalty(dtw, first_rows, self.checks, check_rows)
        self.verified[todo] = np.inf  # motions with no row to verify
        self.verified[motion[first_rows]] = cost
        if check_rows is not None:  # a check is asked at the best path end only: nothing else decides
            off = np.zeros(len(best), dtype=bool)
            for check in self.checks:
                off |= check.fails(check_rows, best)
            self.off_course[motion[best]] = off

    def _verify_counts(self, motions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(first row (k,), step (k,), rows (k,), frame time (k,))`` of each of ``motions``' verified
        rows: from its ``first_frame``, every ``step``-th row (about ``VERIFY_HZ``)."""
        ft = self.index.frame_times()[motions]
        lo = self.starts[motions] + first_frames(self.index)[motions]
        step = strides_for(ft)
        count = np.maximum(0, -(-(self.starts[motions + 1] - lo) // step))  # ceil((hi - lo) / step)
        return lo, step, count, ft

    def _verify_rows(self, motions: np.ndarray, counts: tuple | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(rows (n,) int64, motion (n,), seconds (n,) float64, offset (n,) int64)``: the library rows
        verified for ``motions`` (from each one's ``first_frame``, strided to about ``VERIFY_HZ``), motion
        by motion, the motion of each, the seconds between it and the next, and its number within its
        motion's rows (0 on each motion's first). ``counts``: :meth:`_verify_counts` of ``motions``
        when the caller has it."""
        lo, step, count, ft = self._verify_counts(motions) if counts is None else counts
        rows, offset = _strided_rows(lo, step, count)
        return rows, np.repeat(motions, count), np.repeat(ft * step, count), offset

    def filter_matches(self, delta, kinds, segs):
        """Robust's rules, then drop the matches whose best path fails a check (:mod:`.window_checks`)."""
        kinds, segs = super().filter_matches(delta, kinds, segs)
        if not self.checks or not kinds.any():
            return kinds, segs
        self._verify(np.flatnonzero(kinds))
        drop = (kinds > 0) & self.off_course
        if drop.any():
            kinds = np.where(drop, 0, kinds).astype(np.int8)
            keep = ~drop[segs[0]]
            segs = tuple(x[keep] for x in segs)
        return kinds, segs

    def at_delta(self, delta=None):
        """The matches at ``delta``, every one verified first, ranked by :meth:`rank_keys`."""
        matched = np.flatnonzero(self.match_kinds(delta))
        self._verify(matched)
        if self.by_poses:
            todo = matched[np.isnan(self.pose_distance[matched])]
            self.pose_distance[todo] = self.pose_distances(todo)
        return super().at_delta(delta)

    def rank_keys(self, entries, kinds, scores):
        """Verified cost (lower first), then robust's score (then the path); for a query that moves about
        (:attr:`by_poses`) its pose distance (:meth:`pose_distances`) first. A function of the motion
        and the query only, so shard-by-shard answers merge into the one-process order.

        Why a query that moves about ranks by poses: the verification compares where the hands are
        and how the root travels, frame by frame; a dance, a climb or a dribble moves its hands and
        travels take by take differently (the reason its direction weights fade), while another take
        of the activity keeps to its poses. LOO mAP cmu 0.827 -> 0.840 (dance 0.610 -> 0.675, walk
        0.919 -> 0.933, climb 0.855 -> 0.840), the Bandai sets unchanged (0.782 / 0.872: 3 of
        bandai1's 165 queries move about, none of bandai2's); every query ranked so: bandai2 0.872
        -> 0.853 (its raises, which stand, lose 0.05-0.07); F1 does not change (docs/quality.md,
        ninth pass)."""
        keys = (self.verified[entries], -scores)
        return (self.pose_distance[entries],) + keys if self.by_poses else keys

    # The base's is a staticmethod; both are called on instances only, with (match)
    def json_row(self, match) -> dict:  # type: ignore[override]
        """A result row with the match's ``verified`` cost beside robust's fields (and its
        ``pose_distance`` when the matches are ranked by it)."""
        row = {**super().json_row(match), "verified": round(float(self.verified[match.entry]), 6)}
        if self.by_poses:
            row["pose_distance"] = round(float(self.pose_distance[match.entry]), 6)
        return row

    def json_extra(self, delta):
        """Robust's header, with what ranks the matches: ``"ranked_by"``: ``"verified"`` or
        ``"pose_distance"``, and ``"any_order"``: whether the key poses matched in any order."""
        return {**super().json_extra(delta), "ranked_by": self.ranked_by, "any_order": self.any_order}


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
    cyclic = is_cyclic(query.key_poses)
    lead = hand_lead(clip.array("hands")[lo:hi + 1])  # once, for the weights and the checks
    w = query_weights(ch, (lo, hi), frame_time=clip.frame_time, cyclic=cyclic, lead=lead)
    centres = [np.concatenate([c, ch[np.asarray(f, np.intp)] * w[None, :]], axis=1)
               for c, f in zip(centres, query.key_poses)]
    auto = auto_radii(centres)
    radii = np.full(len(centres), float(query.delta)) if query.delta is not None else \
        auto * float(query.radius_scale or 1.0)
    check_delta(float(radii.mean()))
    # The weights change with every query: the channels' part of ||row||^2 is summed per block
    # (a (total_frames,) table per weight vector was 16 MB and 75 ms each at 4M frames), as one thin
    # product of w^2 with the per-index table of squared channels (64 MB at 4M frames): 58 -> 48 ms
    # at 4M frames against four elementwise passes per block (values within a few float32 ulps, no
    # nearest pose changed; LOO JSON byte-identical).
    nearest, relative = pose_minimum(feats, centres, scales=radii, extra=((index.array("channels"), w),),
                                     invalid=invalid_rows(index), feature_sq=features_row_sq(index),
                                     extra_squares=(channel_squares(index),))
    clip_nearest = clip_relative = None
    if MIN_RELATIVE_COVERAGE > 0:
        clip_rows = np.asarray(clip.features, np.float32)
        clip_valid = np.arange(len(clip_rows)) >= clip.first_frame
        clip_nearest, clip_relative = pose_minimum(clip_rows, centres, scales=radii, extra=((ch, w),),
                                                   valid=clip_valid)
    step = stride_for(clip.frame_time)
    vw = verify_weights(w)
    how = travel_kind(ch, (lo, hi), w)
    moves = how == MOVES_ABOUT
    every = MOVING_DTW_EVERY if moves else DTW_EVERY
    template = _verify_columns(clip.array("hands")[lo:hi + 1:step * every], ch[lo:hi + 1:step * every], vw)
    window = np.unique(np.linspace(lo, hi, RANK_POSES).round().astype(np.intp))
    any_order = (not cyclic and 3 <= len(query.key_poses) <= ANY_ORDER_POSES
                 and (hi - lo + 1) * float(clip.frame_time) >= ANY_ORDER_SECONDS)
    rank_poses = np.concatenate([np.asarray(clip.features, np.float32)[window], ch[window] * w[None, :]], axis=1)
    return VerifiedResult(index, query, centres, radii, float(auto.mean()), nearest, relative,
                          cyclic, w, clip_nearest, clip_relative, clip.frame_time,
                          template=template, verify_w=vw, auto_radii=auto, rank_poses=rank_poses,
                          by_poses=moves, dtw_every=every, any_order=any_order,
                          checks=query_checks(ch, clip.array("hands"), clip.array("feet"), (lo, hi),
                                              (int(clip.first_frame), n_clip - 1), clip.frame_time, w, step,
                                              how=how, lead=lead))


METHOD = register_method(Method(
    name=NAME, run=run, arrays=("features", "channels", "hands", "feet"), slider="scale", label="verified",
    description="robust cover retrieval with direction weights from the query, ranked by time-warped "
                "verification of hands and root motion"))
