"""The verified method and its parts: subsequence DTW, the hands descriptor, direction weights, and
retrieval on synthetic humanoids with known answers (left- vs right-arm waves, a time-warped copy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core import dtw
from mocapsphere_core.descriptors import hand_positions
from mocapsphere_core.errors import MocapError
from mocapsphere_core.evaluate import loo_query
from mocapsphere_core.features import limb_features
from mocapsphere_core.index import index_from_motions
from mocapsphere_core.methods import DEFAULT_METHOD, get_method
from mocapsphere_core.methods.verified import query_weights
from mocapsphere_core.motion import motion_from_bvh
from mocapsphere_core.bvh import parse_bvh
from mocapsphere_core.channels import weight_vector
from mocapsphere_core.query import Query, load_query, run_query

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


# -- subsequence DTW -------------------------------------------------------------------------------

def _reference_dtw(q, x):
    """Plain Python DP of the same step pattern over ONE motion (the vectorised one must equal it)."""
    m, n = len(q), len(x)
    q64, x64 = q.astype(np.float64), x.astype(np.float64)
    squares = (q64 ** 2).sum(1)[:, None] + (x64 ** 2).sum(1)[None, :]
    # dtw.ROUNDING: the squared distance less that share of the squared norms (equal rows give 0).
    c = np.sqrt(np.maximum(0.0, ((q64[:, None] - x64[None]) ** 2).sum(-1) - dtw.ROUNDING * squares))
    d = np.full((m, n), np.inf)
    d[0] = c[0]
    for i in range(1, m):
        for j in range(n):
            best = np.inf
            if j >= 1:
                best = min(best, d[i - 1, j - 1])
                if i >= 2:
                    best = min(best, d[i - 2, j - 1] + c[i - 1, j])
            if j >= 2:
                best = min(best, d[i - 1, j - 2])
            d[i, j] = c[i, j] + best
    return d[-1] / m


def test_dtw_equals_the_reference_dp():
    rng = np.random.default_rng(1)
    q, x = rng.normal(size=(7, 3)).astype(np.float32), rng.normal(size=(40, 3)).astype(np.float32)
    got = dtw.subsequence_dtw(q, x, np.zeros(40, int))
    np.testing.assert_allclose(got, _reference_dtw(q, x), rtol=1e-5)


def test_equal_rows_cost_exactly_zero_wherever_they_lie():
    rng = np.random.default_rng(2)
    q = (rng.normal(size=(12, 10)) * 3).astype(np.float32)
    other = (rng.normal(size=(37, 10)) * 3).astype(np.float32)
    # The template itself, after another motion of odd length and alone: its own end row costs 0 in both.
    rows = np.concatenate([other, q])
    together = dtw.subsequence_dtw(q, rows, np.repeat([0, 1], [len(other), len(q)]))
    alone = dtw.subsequence_dtw(q, q, np.zeros(len(q), int))
    assert together[-1] == 0.0 and alone[-1] == 0.0


def _curve(t):
    return np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), t], axis=1).astype(np.float32)


def test_time_warped_copy_matches_and_a_different_motion_does_not():
    template = _curve(np.linspace(0, 1, 20))
    rng = np.random.default_rng(2)
    slow = _curve(np.linspace(0, 1, 34))  # the same motion 1.7x slower
    noise = rng.normal(scale=2.0, size=(25, 3)).astype(np.float32)
    other = _curve(np.linspace(0, 1, 20))[::-1].copy()  # the motion played backwards
    rows = np.concatenate([noise, slow, noise, other])
    motion = np.repeat([0, 1], [len(noise) + len(slow), len(noise) + len(other)])
    cost = dtw.subsequence_dtw(template, rows, motion)
    warped = cost[: len(noise) + len(slow)].min()
    backwards = cost[len(noise) + len(slow):].min()
    assert warped < 0.05
    assert backwards > 10 * warped
    assert int(np.argmin(cost)) == len(noise) + len(slow) - 1  # the best path ends where the copy ends


def test_dtw_paths_never_cross_motions_and_too_short_motions_get_inf():
    template = _curve(np.linspace(0, 1, 20))
    rows = np.concatenate([template[:10], template[10:]])  # the template split over two motions
    split = dtw.subsequence_dtw(template, rows, np.repeat([0, 1], 10))
    assert np.isinf(split).all()  # 10 rows cannot hold a 20-frame template (slope <= 2) ... or cross
    whole = dtw.subsequence_dtw(template, rows, np.zeros(20, int))
    assert whole.min() < 1e-5


def test_dtw_blocks_give_the_same_answer(monkeypatch):
    rng = np.random.default_rng(3)
    q, x = rng.normal(size=(9, 4)).astype(np.float32), rng.normal(size=(500, 4)).astype(np.float32)
    motion = np.repeat(np.arange(5), 100)
    one = dtw.subsequence_dtw(q, x, motion)
    monkeypatch.setattr(dtw, "BLOCK_ROWS", 64)
    np.testing.assert_array_equal(dtw.subsequence_dtw(q, x, motion), one)


@pytest.mark.parametrize("m", [12, 30, 69])
def test_a_motions_dtw_costs_do_not_depend_on_the_motions_beside_it(m):
    """A motion's DTW costs are the same bits alone, after other motions of any length and across block
    cuts (the cost matrix is one float64 product of float32 values, exact per term): shard-by-shard
    answers equal one process's. A float32 product changed them in the last bits with the rows beside."""
    rng = np.random.default_rng(m)
    q = (rng.normal(size=(m, 10)) * 3).astype(np.float32)
    mine = (rng.normal(size=(4 * m, 10)) * 3).astype(np.float32)
    alone = dtw.subsequence_dtw(q, mine, np.zeros(len(mine), int))
    for before in (1, 7, 33, 250, 1001):
        other = (rng.normal(size=(before, 10)) * 3).astype(np.float32)
        rows = np.concatenate([other, mine, other[:before // 2]])
        motion = np.repeat([0, 1, 2], [before, len(mine), before // 2])
        got = dtw.subsequence_dtw(q, rows, motion)[before:before + len(mine)]
        np.testing.assert_array_equal(got, alone)


def test_real_verified_costs_do_not_depend_on_the_motions_verified_with_them(cmu):
    """On the real CMU data (the walk example under the default method): each match's verified cost is
    the same bits when it is verified with every match, or with a random third of them."""
    index, _ = cmu
    q = load_query(EXAMPLES / "cmu" / "walk.json")
    q.method, q.delta = "verified", None
    every = run_query(index, q)
    every.at_delta()
    matched = np.flatnonzero(np.isfinite(every.verified))
    assert matched.size >= 20
    rng = np.random.default_rng(0)
    for _ in range(5):
        some = np.sort(rng.choice(matched, matched.size // 3, replace=False))
        part = run_query(index, q)
        part._verify(some)
        np.testing.assert_array_equal(part.verified[some], every.verified[some])


def test_dtw_rejects_bad_shapes():
    with pytest.raises(MocapError):
        dtw.subsequence_dtw(np.zeros((0, 3)), np.zeros((5, 3)), np.zeros(5))
    with pytest.raises(MocapError):
        dtw.subsequence_dtw(np.zeros((2, 3)), np.zeros((5, 2)), np.zeros(5))
    with pytest.raises(MocapError):
        dtw.subsequence_dtw(np.zeros((2, 3)), np.zeros((5, 3)), np.zeros(4))


# -- the hands descriptor --------------------------------------------------------------------------

def _motion(root, motion, fps=30.0):
    text = syn.write_bvh(root, motion, 1.0 / fps)
    return motion_from_bvh(parse_bvh(text, "synthetic.bvh"))


def test_hands_in_the_body_frame_left_is_positive_x_and_scale_free():
    for scale in (1.0, 3.0):
        root = syn.humanoid("cmu_cgspeed_mb", scale=scale)
        m = _motion(root, syn.tpose_motion(root, 2))
        roles = m.roles
        h = hand_positions(m.positions, roles)
        assert h.shape == (2, 6) and h.dtype == np.float32
        assert h[0, 0] > 0.5 and h[0, 3] < -0.5  # left hand at +X (the body's left), right at -X
        np.testing.assert_allclose(h[0, 0], -h[0, 3], rtol=1e-5)  # a symmetric T-pose
        if scale == 1.0:
            base = h
    np.testing.assert_allclose(h, base, rtol=1e-5, atol=1e-6)


# -- direction weights from the query ---------------------------------------------------------------

def test_direction_weights_follow_how_consistently_the_query_travels():
    walk = np.tile([1.4, 1.0, 0.0, 0.0], (50, 1)).astype(np.float32)  # straight ahead
    wander = walk.copy()
    wander[:, 1] = np.cos(np.linspace(0, 4 * np.pi, 50))
    wander[:, 2] = np.sin(np.linspace(0, 4 * np.pi, 50))
    w_walk, w_wander = query_weights(walk, (0, 49)), query_weights(wander, (0, 49))
    assert w_walk[1] == pytest.approx(6.0) and w_walk[2] == pytest.approx(6.0)
    assert w_walk[0] == pytest.approx(1.5)  # a walk in one direction keeps the robust speed weight
    assert w_wander[1] < 0.1 and w_wander[2] < 0.1
    assert w_wander[0] < 0.1 * w_walk[0]  # how fast a wandering clip moves is as take-specific as where to
    assert w_wander[3] == w_walk[3]  # the turn weight unchanged
    standing = walk * np.float32(0.1)  # 0.14 legs/s: below TRAVEL_SPEED, every weight the robust one
    np.testing.assert_array_equal(query_weights(standing, (0, 49)), weight_vector(None))



def test_a_window_that_turns_without_repeating_moves_about():
    """A travelling query whose window turns by 45-180 degrees keeps its direction weights (and so the
    heading check of a gait turning a corner) when its key poses repeat (cyclic), and drops them (it
    moves about, like a dance's turn step) when they do not; a window that does not turn, or turns
    more than 180 degrees, keeps them either way."""
    from mocapsphere_core.methods.window_checks import MOVES_ABOUT, ONE_WAY, travel_kind

    fps = 30.0
    walk = np.tile([1.4, 1.0, 0.0, 0.0], (60, 1)).astype(np.float32)  # 2 s straight ahead
    corner = walk.copy()
    corner[:, 3] = np.radians(90.0) / 2.0  # the turn channel, rad/s: 90 degrees over the window
    circle = walk.copy()
    circle[:, 3] = np.radians(400.0) / 2.0
    for clip, turning in ((walk, False), (corner, True), (circle, False)):
        plain = query_weights(clip, (0, 59))
        cyclic = query_weights(clip, (0, 59), frame_time=1 / fps, cyclic=True)
        once = query_weights(clip, (0, 59), frame_time=1 / fps, cyclic=False)
        np.testing.assert_array_equal(cyclic, plain)
        assert travel_kind(clip, (0, 59), cyclic) == ONE_WAY
        if turning:
            assert once[1] == once[2] == 0.0 and once[0] == plain[0] and once[3] == plain[3]
            assert travel_kind(clip, (0, 59), once) == MOVES_ABOUT
        else:
            np.testing.assert_array_equal(once, plain)


def test_how_a_query_travels_stands_one_way_or_about():
    """``window_checks.travel_kind``, which picks a query's checks and how its matches are ranked: a
    walk in one direction travels one way, a clip wandering about at the same speed moves about (so
    does hand-led travel: its direction weights are 0), a slow clip stands whatever its weights."""
    from mocapsphere_core.methods.window_checks import MOVES_ABOUT, ONE_WAY, STANDS, travel_kind

    walk = np.tile([1.4, 1.0, 0.0, 0.0], (50, 1)).astype(np.float32)
    wander = walk.copy()
    wander[:, 1] = np.cos(np.linspace(0, 4 * np.pi, 50))
    wander[:, 2] = np.sin(np.linspace(0, 4 * np.pi, 50))
    assert travel_kind(walk, (0, 49), query_weights(walk, (0, 49))) == ONE_WAY
    assert travel_kind(wander, (0, 49), query_weights(wander, (0, 49))) == MOVES_ABOUT
    hand_led = query_weights(walk, (0, 49))
    hand_led[1:3] = 0.0
    assert travel_kind(walk, (0, 49), hand_led) == MOVES_ABOUT
    slow = walk * np.float32(0.1)
    assert travel_kind(slow, (0, 49), query_weights(slow, (0, 49))) == STANDS
    assert travel_kind(wander, (10, 20), np.zeros(4, np.float32)) == MOVES_ABOUT  # over the window only

# -- retrieval on synthetic humanoids ---------------------------------------------------------------

def _wave(root, side: str, frames: int, fps=30.0):
    """Arms down, then the ``side`` arm raised and its forearm waving twice, then down again."""
    m = syn.tpose_motion(root, frames + 1)  # frame 0: the cgspeed T-pose (first_frame 1)
    arm, fore = ("LeftArm", "LeftForeArm") if side == "left" else ("RightArm", "RightForeArm")
    sign = 1.0 if side == "left" else -1.0
    m[1:, syn.column(root, "LeftArm", "Zrotation")] = -80.0  # both arms hang down
    m[1:, syn.column(root, "RightArm", "Zrotation")] = 80.0
    t = np.linspace(0.0, 1.0, frames)
    up = np.clip(np.minimum(t, 1 - t) * 5, 0, 1)  # raise over the first fifth, lower over the last
    m[1:, syn.column(root, arm, "Zrotation")] = sign * (-80.0 + 150.0 * up)
    m[1:, syn.column(root, fore, "Zrotation")] = sign * 35.0 * up * np.sin(4 * np.pi * t)
    return _motion(root, m, fps)


@pytest.fixture(scope="module")
def wave_library():
    root = syn.humanoid("cmu_cgspeed_mb")
    motions = [("left_a.bvh", _wave(root, "left", 90)), ("left_slow.bvh", _wave(root, "left", 140)),
               ("right_a.bvh", _wave(root, "right", 90)), ("right_b.bvh", _wave(root, "right", 110))]
    still = syn.tpose_motion(root, 91)
    still[1:, syn.column(root, "LeftArm", "Zrotation")] = -80.0
    still[1:, syn.column(root, "RightArm", "Zrotation")] = 80.0
    motions.append(("still.bvh", _motion(root, still)))
    return index_from_motions(motions)


def _waves_at(fps: float, wave_library):
    """The 30 Hz ``wave_library``, or at another rate two left waves (one slower) and a right wave."""
    if fps == 30.0:
        return wave_library
    root = syn.humanoid("cmu_cgspeed_mb")
    return index_from_motions([("left.bvh", _wave(root, "left", 360, fps)),
                               ("left_slow.bvh", _wave(root, "left", 500, fps)),
                               ("right.bvh", _wave(root, "right", 360, fps))])


def test_left_wave_finds_left_waves_time_warped_included_and_no_right_wave(wave_library):
    index = wave_library
    q, feats = loo_query(index, 0, "verified")
    result = run_query(index, q, clip_features=feats)
    found = {m.file for m in result.at_delta()}
    assert {"left_a.bvh", "left_slow.bvh"} <= found
    assert not found & {"right_a.bvh", "right_b.bvh", "still.bvh"}
    ranked = [index.entries[i].path for i in result.ranking()]
    assert ranked[:2] == ["left_a.bvh", "left_slow.bvh"]  # the exact copy first, then the slow one
    assert result.verified[0] < 0.01 < result.verified[1]  # the exact copy costs ~0 (float32 rounding)


def test_slider_scale_equals_radius_scale_and_is_recorded(wave_library):
    index = wave_library
    q, feats = loo_query(index, 2, "verified")
    result = run_query(index, q, clip_features=feats)
    scaled = Query.from_dict({**q.to_dict(), "radius_scale": 1.5})
    again = run_query(index, scaled, clip_features=feats)
    a, b = again.to_json(), result.to_json(1.5 * result.auto_delta)
    assert a["results"] == b["results"] and all("verified" in row for row in a["results"])
    assert a["delta"] == pytest.approx(b["delta"]) and a["radii"] == pytest.approx(b["radii"])
    assert again.scale_of() == pytest.approx(1.5)


@pytest.mark.parametrize("method", ["paper", "robust", "verified"])
def test_a_twin_thresholds_on_its_own_and_answers_like_the_result(wave_library, method):
    """``CoverResult.twin``: the same per-row arrays (not copied), its own per-delta caches and (verified)
    its own copy of the costs found so far: thresholding it at other deltas leaves the result as it was,
    and both answer every delta alike."""
    index = wave_library
    q, feats = loo_query(index, 0, method)
    result = run_query(index, q, clip_features=feats)
    shown = result.to_json()
    verified = result.verified.copy() if method == "verified" else None
    twin = result.twin()
    assert type(twin) is type(result) and twin.frame_values() is result.frame_values()
    for scale in (0.5, 4.0, 1.3):
        assert twin.to_json(scale * result.delta) == result.twin().to_json(scale * result.delta)
    assert result._found[0] == result.delta and result.to_json() == shown  # its caches untouched
    if method == "verified":
        assert twin.verified is not result.verified and np.array_equal(result.verified, verified, equal_nan=True)
        assert twin.pose_distance is not result.pose_distance  # written as a moving-about query's deltas retrieve
        twin._verify(np.arange(len(index.entries)))  # every motion, as a wide sweep delta would
        assert not np.isnan(twin.verified).any() and np.array_equal(result.verified, verified, equal_nan=True)
        known = ~np.isnan(verified)
        assert np.array_equal(twin.verified[known], verified[known])  # what it was given
    for scale in (0.5, 4.0):
        assert twin.to_json(scale * result.delta) == result.to_json(scale * result.delta)


@pytest.mark.parametrize("fps", [30.0, 120.0])
def test_files_not_retrieved_rank_by_their_chamfer_distance_to_the_query_window(wave_library, monkeypatch, fps):
    """``VerifiedResult.file_values`` (the tail of ``ranking``): per file the symmetric chamfer distance to
    the query window (the mean over the window's ``RANK_POSES`` poses of the file's closest valid frame
    among every ``RANK_EVERY``-th verified row, those at about ``VERIFY_HZ``: every 16th frame at 120 Hz
    and every 4th at 30 Hz, plus the mean over ``RANK_POSES`` evenly spaced
    valid frames of the file of their closest window pose), in mean radii, rounded to
    ``POSE_DECIMALS``, against a per-file loop in float64; the same in blocks of whole motions as in one."""
    from mocapsphere_core.methods import verified

    index = _waves_at(fps, wave_library)
    q, feats = loo_query(index, 0, "verified")
    result = run_query(index, q, clip_features=feats)
    lo, hi = q.frame_range
    assert len(result.rank_poses) == min(verified.RANK_POSES, hi - lo + 1)
    first = index.starts[index.find(q.clip)]
    np.testing.assert_array_equal(result.rank_poses[0, :24], index.features[first + lo])  # the window's first frame
    rows = np.concatenate([np.asarray(index.features), np.asarray(index.array("channels")) * result.weights], axis=1)
    rows, poses = rows.astype(np.float64), result.rank_poses.astype(np.float64)
    stride = {30.0: 1, 120.0: 4}[fps] * verified.RANK_EVERY
    want = []
    for i, e in enumerate(index.entries):  # loop over files: the reference
        own = rows[int(index.starts[i]) + e.first_frame:int(index.starts[i + 1])]
        d = np.linalg.norm(own[:, None, :] - poses[None, :, :], axis=2)  # (frames, poses)
        sample = np.rint(np.linspace(0, len(own) - 1, verified.RANK_POSES)).astype(int)  # the file's poses
        want.append((float(d[::stride].min(axis=0).mean()) + float(d[sample].min(axis=1).mean())) / result.delta)
    got = result.file_values()
    np.testing.assert_allclose(got, np.round(want, verified.POSE_DECIMALS), rtol=0, atol=1.5e-6)  # a last digit
    matched = [m.entry for m in result.at_delta()]
    rest = result.ranking()[len(matched):]
    assert np.all(np.diff(got[rest]) >= 0)
    monkeypatch.setattr(verified, "RANK_BLOCK_ROWS", 7)  # a block per motion or two
    np.testing.assert_array_equal(result.file_values(), got)


@pytest.mark.parametrize("fps", [30.0, 120.0])
def test_the_dtw_reads_every_other_verified_row_of_template_and_motions(wave_library, fps):
    """The verified cost (checks aside) is the subsequence DTW of the template, the query window's every
    ``DTW_EVERY``-th verified row, against the motion's every ``DTW_EVERY``-th verified row from its
    ``first_frame``: about 15 Hz for 30 Hz and 120 Hz data alike (every 2nd / every 8th frame), so a
    library mixing frame rates is compared at one rate; the checks read every verified row."""
    from mocapsphere_core.methods import verified

    index = _waves_at(fps, wave_library)
    stride = {30.0: 1, 120.0: 4}[fps] * verified.DTW_EVERY
    q, feats = loo_query(index, 0, "verified")
    result = run_query(index, q, clip_features=feats)
    lo, hi = q.frame_range
    assert len(result.template) == len(range(max(lo, index.entries[0].first_frame), hi + 1, stride))
    result.checks = ()  # the DTW alone
    result._verify(np.arange(len(index.entries)))
    hands, channels = np.asarray(index.array("hands")), np.asarray(index.array("channels"))
    for i, e in enumerate(index.entries):  # loop over files: the reference
        rows = np.arange(int(index.starts[i]) + e.first_frame, int(index.starts[i + 1]), stride)
        columns = verified._verify_columns(hands[rows], channels[rows], result.verify_w)
        want = float(dtw.subsequence_dtw(result.template, columns, np.zeros(len(rows), int)).min())
        assert result.verified[i] == pytest.approx(want, rel=1e-5, abs=1e-6)


def test_a_query_that_moves_about_time_warps_every_sixth_verified_row(cmu):
    """On the real CMU data: a dance (05_03, it moves about: ranked by pose distance) time-warps every
    ``MOVING_DTW_EVERY``-th verified row of its window and of each motion (about 5 Hz), a walk (07_01)
    every ``DTW_EVERY``-th; each motion's cost is the subsequence DTW at that stride."""
    from mocapsphere_core.methods import verified

    index, _ = cmu
    for name, moves in (("05_03.bvh", True), ("07_01.bvh", False)):
        i = next(k for k, e in enumerate(index.entries) if str(e.path).endswith(name))
        q, feats = loo_query(index, i, "verified")
        result = run_query(index, q, clip_features=feats)
        every = verified.MOVING_DTW_EVERY if moves else verified.DTW_EVERY
        assert result.by_poses == moves and result.dtw_every == every
        stride = 4 * every  # 120 Hz: every 4th frame is a verified row
        lo, hi = q.frame_range
        assert len(result.template) == len(range(lo, hi + 1, stride))
        result.checks = ()  # the DTW alone
        some = np.array([i, (i + 17) % len(index.entries)])
        result._verify(np.sort(some))
        hands, channels = np.asarray(index.array("hands")), np.asarray(index.array("channels"))
        for m in some.tolist():
            e = index.entries[m]
            rows = np.arange(int(index.starts[m]) + e.first_frame, int(index.starts[m + 1]), stride)
            columns = verified._verify_columns(hands[rows], channels[rows], result.verify_w)
            want = float(dtw.subsequence_dtw(result.template, columns, np.zeros(len(rows), int)).min())
            assert result.verified[m] == pytest.approx(want, rel=1e-5, abs=1e-6)


def test_pose_distances_of_chosen_motions_are_their_file_values(wave_library, monkeypatch):
    """``VerifiedResult.pose_distances`` of any increasing set of motions (consecutive or not, in one
    block or a block per motion or two) equals ``file_values`` at those motions, to the last digit:
    a motion's value does not depend on which others are asked with it (float32 distances near 0,
    the exact copy's, changed with the block)."""
    from mocapsphere_core.methods import verified

    index = wave_library
    q, feats = loo_query(index, 0, "verified")
    result = run_query(index, q, clip_features=feats)
    every = result.file_values()
    assert np.array_equal(result.pose_distance, every)  # kept for the ranking of the matches
    for block in (verified.RANK_BLOCK_ROWS, 7):
        monkeypatch.setattr(verified, "RANK_BLOCK_ROWS", block)
        for motions in ([0], [1, 3], [0, 2, 3, 4], [4], list(range(len(index.entries)))):
            np.testing.assert_array_equal(result.pose_distances(np.array(motions)), every[motions])
    assert result.pose_distances(np.zeros(0, np.int64)).shape == (0,)

def test_verified_is_the_default_and_paper_and_robust_stay():
    assert DEFAULT_METHOD == "verified"
    for name in ("paper", "robust", "verified"):
        assert get_method(name).name == name
    assert "hands" in get_method("verified").arrays


def test_features_unchanged_by_the_new_array(wave_library):
    # the hands array is stored beside the paper's features, which stay the 24-D limb vectors
    index = wave_library
    m = _wave(syn.humanoid("cmu_cgspeed_mb"), "left", 90)
    np.testing.assert_array_equal(index.motion_features(0), limb_features(m.positions, m.roles))


# -- real data: leave-one-out queries with a known outcome ------------------------------------------

def test_real_left_hand_wave_finds_every_left_wave_and_no_right_hand_gesture(bandai2):
    from mocapsphere_core.evaluate import label_of

    index, labels = bandai2
    i = index.find("bvh/dataset-2_wave-left-hand_masculine_017.bvh")
    q, feats = loo_query(index, i, "verified")
    result = run_query(index, q, clip_features=feats)
    found = [label_of(m.file, labels) for m in result.at_delta()]
    assert found.count("wave-left-hand") >= 13  # all but at most one, every style
    assert not any("right-hand" in lab for lab in found)
    top = [label_of(index.entries[j].path, labels) for j in result.ranking()[:5]]
    assert top == ["wave-left-hand"] * 5  # verified ranking; robust's own order has 3 of 5 here
    robust = run_query(index, loo_query(index, i, "robust")[0], clip_features=feats)
    assert [m.file for m in robust.at_delta()] != [m.file for m in result.at_delta()]  # new order
    # robust's set, less the motions whose best path fails a check (window_checks: hand reversals)
    dropped = {m.file for m in robust.at_delta()} - {m.file for m in result.at_delta()}
    assert {m.file for m in result.at_delta()} <= {m.file for m in robust.at_delta()}
    assert all(result.off_course[index.find(f)] for f in dropped)



def test_a_query_that_moves_about_ranks_its_matches_by_pose_distance(cmu):
    """A CMU dance (it travels in changing directions: ``travel_kind`` MOVES_ABOUT) ranks its matches
    by their chamfer distance to its window (``pose_distances``, the values that rank the files it
    does not retrieve), recorded in each JSON row; a straight walk keeps the verified cost's order."""
    index, _ = cmu
    dance = index.find("bvh/05_03.bvh")
    q, feats = loo_query(index, dance, "verified")
    result = run_query(index, q, clip_features=feats)
    assert result.by_poses
    matches = result.at_delta()
    assert len(matches) >= 10 and matches[0].file == "bvh/05_03.bvh"  # the query itself is closest
    entries = [m.entry for m in matches]
    values = result.pose_distance[entries]
    assert np.all(np.diff(values) >= 0) and not np.isnan(values).any()
    assert np.isnan(np.delete(result.pose_distance, entries)).all()  # only the matches were measured
    assert np.any(np.diff(result.verified[entries]) < 0)  # not the verified order
    np.testing.assert_array_equal(values, result.file_values()[entries])
    shown = result.to_json()
    assert shown["ranked_by"] == result.ranked_by == "pose_distance"
    assert [r["pose_distance"] for r in shown["results"]] == [round(float(v), 6) for v in values]
    walk = index.find("bvh/07_01.bvh")
    q, feats = loo_query(index, walk, "verified")
    straight = run_query(index, q, clip_features=feats)
    assert not straight.by_poses
    shown = straight.to_json()
    assert shown["ranked_by"] == straight.ranked_by == "verified"
    assert not any("pose_distance" in r for r in shown["results"])
    costs = [r["verified"] for r in shown["results"]]
    assert costs == sorted(costs)

# -- interchangeable key poses ------------------------------------------------------------------------

def test_interchangeable_patterns_substitute_each_pose_by_its_class():
    from mocapsphere_core.sequence import interchangeable_patterns

    classes = [{1, 3}, {2}, {1, 3}]  # poses 1 and 3 stand for each other
    assert interchangeable_patterns([(1, 2, 3)], classes) == [(1, 2, 1), (1, 2, 3), (3, 2, 1), (3, 2, 3)]
    # (1, 3) would need 1 or 3 next to 1 or 3: only the variants without a pose next to itself remain
    assert interchangeable_patterns([(1, 3)], classes) == [(1, 3), (3, 1)]
    assert interchangeable_patterns([(1, 2, 3)], [{1}, {2}, {3}]) == [(1, 2, 3)]


def test_poses_are_interchangeable_when_each_centre_lies_in_the_others_domain():
    from mocapsphere_core.methods.verified import interchangeable_poses

    down, up, down_again = np.zeros((1, 3)), np.array([[3.0, 0, 0]]), np.array([[0.0, 0.5, 0]])
    assert interchangeable_poses([down, up, down_again], [1.0, 1.0, 1.0]) == [{1, 3}, {2}, {1, 3}]
    # The smaller radius decides: 0.5 apart, radii 1.0 and 0.4 -> not interchangeable.
    assert interchangeable_poses([down, up, down_again], [1.0, 1.0, 0.4]) == [{1}, {2}, {3}]
    # Any pair of centres counts (a pose marked on two frames).
    assert interchangeable_poses([np.array([[9.0, 0, 0], [0, 0, 0]]), up, down_again], [1, 1, 1])[0] == {1, 3}
    # Only the first and the last pose: neighbours as close stay apart (a wave's poses all are).
    near = np.array([[0.2, 0, 0]])
    assert interchangeable_poses([down, near, up], [1.0, 1.0, 1.0]) == [{1}, {2}, {3}]
    assert interchangeable_poses([down, down_again], [1.0, 1.0]) == [{1}, {2}]  # two poses: no order to spare


def test_real_raises_find_more_raises_with_interchangeable_poses(bandai2):
    from mocapsphere_core.evaluate import label_of
    from mocapsphere_core.methods.robust import RobustResult

    index, labels = bandai2
    found = {True: 0, False: 0}
    waves = {True: 0, False: 0}
    for e in index.entries:
        lab = label_of(e.path, labels)
        if not lab.startswith("raise-up"):
            continue
        q, feats = loo_query(index, index.find(e.path), "verified")
        result = run_query(index, q, clip_features=feats)
        for swapped in (True, False):
            if not swapped:  # the same result with the Remark Sequence patterns alone
                result.patterns = lambda r=result: RobustResult.patterns(r)
                result._found = (None, None)
            got = [label_of(m.file, labels) for m in result.at_delta()]
            found[swapped] += got.count(lab)
            waves[swapped] += sum(x.startswith("wave") for x in got)
    # 42 queries: measured 429 -> 477 raises of the query's own hands, while waves (which the hand
    # check mostly drops) go 323 -> 345: the gain is mostly the query's own class.
    assert found[True] >= found[False] + 30, found
    assert found[True] - found[False] >= 2 * (waves[True] - waves[False]), (found, waves)


def test_best_path_end_with_penalties_asked_where_they_can_matter_is_the_exhaustive_one():
    # _best_with_penalty asks the checks' penalty only at rows whose DTW cost alone is below a bound;
    # the motion's lowest dtw + penalty and the first row holding it must be those of every row.
    from mocapsphere_core.methods.verified import _best_with_penalty
    from mocapsphere_core.methods.window_checks import CheckRows, HandCheck, RootChecks, Context

    rng = np.random.default_rng(4)
    pruned = 0
    for trial in range(40):
        runs = rng.integers(1, 60, int(rng.integers(1, 8)))
        n = int(runs.sum())
        motion = np.repeat(np.arange(len(runs)), runs)
        starts = np.concatenate([[0], np.cumsum(runs)[:-1]])
        dtw_cost = rng.uniform(0, 2, n).round(1)  # rounded: ties between rows of a motion
        dtw_cost[motion == 0] = np.inf if trial % 5 == 0 else dtw_cost[motion == 0]  # no path fits
        angle = rng.normal(0, 0.6, n)
        ch = np.stack([np.ones(n), np.cos(angle), np.sin(angle), rng.normal(0, 1, n)], axis=1).astype(np.float32)
        rows = CheckRows(ch, np.zeros((n, 6), np.float32), np.zeros((n, 1), np.float32), motion, np.full(n, 0.1))
        root = RootChecks(duration=0.5, direction=0.0, heading=None, direction_over=Context(1.0))
        hand = HandCheck(duration=0.5, context=Context(0.0), raised=None, reversals=(0.0, 0.0))
        for checks in ((root,), (hand,), (hand, root), ()):
            total = dtw_cost.copy()
            for c in checks:
                p = c.penalty(rows)
                total = total if p is None else total + p
            want = np.array([total[motion == k].min() for k in range(len(runs))])
            want_row = np.array([np.flatnonzero((motion == k) & (total == want[k]))[0] for k in range(len(runs))])
            cost, best = _best_with_penalty(dtw_cost, starts, checks, rows)
            np.testing.assert_array_equal(cost, want)
            np.testing.assert_array_equal(best, want_row)
        pruned += int((dtw_cost > np.repeat(want, runs)).sum())
    assert pruned > 0  # some rows were never candidates: the bound prunes


# -- the verification split over threads -------------------------------------------------------------

def test_thread_groups_split_motions_by_their_verified_rows():
    from mocapsphere_core.methods import verified

    rows = np.array([10, 10, 10, 10, 60_000, 10, 40_000, 40_000])
    assert verified._thread_groups(rows, 1) == [slice(0, 8)]
    assert verified._thread_groups(np.array([10, 20]), 2) == [slice(0, 2)]  # too few rows for a thread
    groups = verified._thread_groups(rows, 2)
    assert [(g.start, g.stop) for g in groups] == [(0, 6), (6, 8)]  # 60,050 rows | 80,000 (not 100,050 | 40,000)
    many = verified._thread_groups(np.full(1000, 1000), 4)
    assert len(many) == 4 and many[0].start == 0 and many[-1].stop == 1000
    assert all(a.stop == b.start for a, b in zip(many[:-1], many[1:]))
    assert {g.stop - g.start for g in many} == {250}


@pytest.mark.parametrize("threads", [2, 3])
def test_verification_on_threads_gives_each_motion_its_one_thread_cost(bandai2, monkeypatch, threads):
    """Split by motions over threads (VERIFY_THREAD_ROWS made small), every motion's verified cost is the
    one-thread cost to float32 rounding (the DTW's blocks then start elsewhere), its checks the same, and
    the matches and their order at several deltas unchanged."""
    from mocapsphere_core.methods import verified

    index, _ = bandai2
    q, feats = loo_query(index, index.find("bvh/dataset-2_wave-left-hand_masculine_017.bvh"), "verified")
    monkeypatch.setattr(verified, "VERIFY_THREAD_ROWS", 10 ** 12)
    one = run_query(index, q, clip_features=feats)
    want = {d: [(m.file, m.match) for m in one.at_delta(d)] for d in (None, 0.8 * one.delta, 1.4 * one.delta)}
    monkeypatch.setattr(verified, "VERIFY_THREAD_ROWS", 500)
    monkeypatch.setattr(verified.os, "cpu_count", lambda: threads)
    pools = []
    real_pool = verified.ThreadPoolExecutor
    monkeypatch.setattr(verified, "ThreadPoolExecutor", lambda n: pools.append(n) or real_pool(n))
    split = run_query(index, q, clip_features=feats)
    got = {d: [(m.file, m.match) for m in split.at_delta(d)] for d in want}
    assert pools and set(pools) == {threads}  # the verification ran on that many threads
    assert got == want
    known = ~np.isnan(one.verified)
    np.testing.assert_array_equal(known, ~np.isnan(split.verified))
    np.testing.assert_allclose(split.verified[known], one.verified[known], rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(split.off_course, one.off_course)


def test_the_checks_gather_only_the_arrays_they_read(bandai2, monkeypatch):
    """A straight walk's checks (RootChecks: channels and feet) get every verified row of those; the hands
    are gathered for the DTW's rows only (every DTW_EVERY-th row, laid out); a wave's (HandCheck) get the
    hands and no feet, and the same matches come out as with every array gathered."""
    from mocapsphere_core.methods import verified

    index, _ = bandai2
    calls = []
    real = verified.take_rows
    monkeypatch.setattr(verified, "take_rows", lambda a, rows: calls.append((a.shape[1], len(rows))) or real(a, rows))
    widths = {"channels": 4, "hands": 6, "feet": index.array("feet").shape[1]}
    for name, reads in (("bvh/dataset-2_walk_masculine_014.bvh", {"channels", "feet"}),
                        ("bvh/dataset-2_wave-left-hand_masculine_017.bvh", {"hands"})):
        q, feats = loo_query(index, index.find(name), "verified")
        calls.clear()
        result = run_query(index, q, clip_features=feats)
        result.at_delta()
        assert {n for c in result.checks for n in c.reads} == reads
        todo = np.flatnonzero(~np.isnan(result.verified))
        total = len(result._verify_rows(todo)[0])
        whole = {w for w, n in calls if n == total}  # the arrays gathered at every verified row
        assert whole == {widths[n] for n in reads}, name
        laid = [n for w, n in calls if w == 6 and n != total]
        assert laid and all(n < total for n in laid)  # the DTW's hands: about half the rows, and pads


def test_a_verified_query_keeps_its_per_index_tables_with_room_for_robust_weights(bandai2):
    """The verified method's per-index tables (row norms, squared channels, first frames, ...) stay in
    the index's derived cache, with room for robust queries' weight tables besides: a second verified
    query computes none of them again."""
    from mocapsphere_core import index as index_module

    index = index_module.load_index(bandai2[0].path)  # a fresh index object: its own derived cache
    q, feats = loo_query(index, index.find("bvh/dataset-2_wave-left-hand_masculine_017.bvh"), "verified")
    run_query(index, q, clip_features=feats).at_delta()
    kept = dict(index._derived)
    assert "channel_squares" in kept and kept["channel_squares"].shape == (4, index.total_frames)
    assert len(kept) + 2 <= index_module.DERIVED_ENTRIES  # two robust weight vectors fit beside them
    computed = []
    real = index.derived
    index.derived = lambda key, compute: real(key, lambda: computed.append(key) or compute())
    try:
        run_query(index, q, clip_features=feats).at_delta()
    finally:
        del index.derived
    assert computed == []


def test_a_query_reads_its_hand_lead_and_travel_kind_once(cmu, monkeypatch):
    """On the real CMU data: a hand-led dribble (06_04, its window travels while the left hand bounces
    the ball) gets the lead check and ranks by pose distance, and one query computes the window's hand
    lead and travel kind once each (the weights and the checks read the same values)."""
    from mocapsphere_core.hand_activity import hand_lead
    from mocapsphere_core.methods import verified, window_checks

    calls = {"lead": 0, "kind": 0}
    travel_kind = window_checks.travel_kind

    def counted_lead(hands):
        calls["lead"] += 1
        return hand_lead(hands)

    def counted_kind(*args):
        calls["kind"] += 1
        return travel_kind(*args)

    index, _ = cmu
    q, feats = loo_query(index, index.find("bvh/06_04.bvh"), "verified")
    for module in (verified, window_checks):
        monkeypatch.setattr(module, "hand_lead", counted_lead)
        monkeypatch.setattr(module, "travel_kind", counted_kind)
    result = run_query(index, q, clip_features=feats)
    assert calls == {"lead": 1, "kind": 1}
    assert result.by_poses and any(isinstance(c, window_checks.HandLeadCheck) for c in result.checks)
    lead = next(c.lead for c in result.checks if isinstance(c, window_checks.HandLeadCheck))
    lo, hi = q.frame_range
    assert lead == hand_lead(np.asarray(index.motion_array("hands", index.find("bvh/06_04.bvh")))[lo:hi + 1])


def test_a_long_window_that_does_not_repeat_matches_its_key_poses_in_any_order(cmu):
    """On the real CMU data: a dance's whole-clip window (05_04, 10.0 s, its three key poses not
    repeated) searches every order of its poses (and of any two for "main similar"), and finds more
    of the other dances than in its own order; a cyclic walk's window keeps its rotations only."""
    from itertools import permutations

    from mocapsphere_core.evaluate import label_of
    from mocapsphere_core.methods import verified

    index, labels = cmu
    q, feats = loo_query(index, index.find("bvh/05_04.bvh"), "verified")
    lo, hi = q.frame_range
    assert (hi - lo + 1) * index.entries[index.find("bvh/05_04.bvh")].frame_time >= verified.ANY_ORDER_SECONDS
    result = run_query(index, q, clip_features=feats)
    full, parts = result.patterns()
    assert result.any_order and set(permutations((1, 2, 3))) <= set(full) and result.to_json()["any_order"] is True
    assert set(permutations((1, 2), 2)) | set(permutations((1, 3), 2)) | set(permutations((2, 3), 2)) <= set(parts)
    dances = lambda r: sum(label_of(m.file, labels) == "dance" for m in r.at_delta())  # noqa: E731
    in_order = run_query(index, q, clip_features=feats)
    in_order.any_order = False
    assert dances(result) > dances(in_order)
    walk, walk_feats = loo_query(index, index.find("bvh/02_01.bvh"), "verified")
    cyclic = run_query(index, walk, clip_features=walk_feats)
    assert not cyclic.any_order and (3, 2, 1) not in cyclic.patterns()[0] and cyclic.to_json()["any_order"] is False
