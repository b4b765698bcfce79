"""robust (the default method): each rule on a synthetic motion built to show it; the paper method pinned."""

import json
from pathlib import Path

import numpy as np
import pytest
from same_results import assert_same_results

from mocapsphere_core.methods import QueryClip
from mocapsphere_core.methods import robust
from mocapsphere_core.index import index_from_features, index_from_motions
from mocapsphere_core.query import DEFAULT_METHOD, Query, QueryResult, run_query
from mocapsphere_core.methods.robust import RobustResult, is_cyclic, patterns, run_robust
from synthetic import library_index

GOLDEN = Path(__file__).parent / "golden" / "paper_results.json"
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
NO_CHANNELS = {"speed": 0.0, "ahead": 0.0, "aside": 0.0, "turn": 0.0}

POSES = np.zeros((5, 24), np.float32)
for _k in range(1, 5):
    POSES[_k, _k] = 3.0
FAR = np.zeros(24, np.float32)
FAR[20] = -3.0


def runs(*pairs):
    """(frames,) labels from (pose, frames) pairs; pose 0 = far from every pose."""
    return np.concatenate([np.full(n, p, np.intp) for p, n in pairs])


def make(motions, fps=30, channels=None):
    """Index from {path: labels}; optional {path: (frames, 4) channels} (default 0)."""
    feats = {n: np.where(np.asarray(m)[:, None] > 0, POSES[m], FAR).astype(np.float32) for n, m in motions.items()}
    return library_index(feats, fps=fps, channels=channels)


def query(clip, key_poses, delta=None, method="robust"):
    d = {"clip": clip, "key_poses": key_poses, "method": method}
    if delta is not None:
        d["delta"] = delta
    return Query.from_dict(d)


def retrieved(res, delta=None):
    return {m.file: m.match for m in res.at_delta(delta)}


def robust_run(index, q, weights=NO_CHANNELS):
    clip = index.features[index.starts[0]:index.starts[1]]
    return run_robust(index, q, QueryClip(index, q, clip), weights=weights)


def test_robust_and_paper_stay_available():
    assert DEFAULT_METHOD == "verified"  # the default since issue 9; robust stays selectable
    idx = make({"q.bvh": runs((1, 5), (2, 5), (3, 5))})
    q = Query.from_dict({"clip": "q.bvh", "key_poses": [[2], [7], [12]], "method": "robust"})
    assert q.method == "robust" and isinstance(run_query(idx, q, clip_features=idx.features), RobustResult)
    paper = run_query(idx, query("q.bvh", [[2], [7], [12]], 0.5, "paper"), clip_features=idx.features)
    assert isinstance(paper, QueryResult)


def test_short_runs_are_noise_in_seconds_not_frames():
    # Between poses 1 and 2, a 2-frame blip of pose 3 (17 ms at 120 Hz): the paper's simplified sequence
    # becomes [1, 3, 2, 3], so the Remark Sequence [1, 2, 3] is not in it; robust drops the blip.
    idx = make({"q.bvh": runs((1, 24), (2, 24), (3, 24)),
                "blip.bvh": runs((1, 24), (3, 2), (2, 24), (3, 24)),
                "slow.bvh": runs((1, 24), (3, 12), (2, 24), (3, 24))}, fps=120)
    q = query("q.bvh", [[5], [30], [60]], delta=0.5)
    paper = run_query(idx, query("q.bvh", [[5], [30], [60]], 0.5, "paper"), clip_features=idx.features)
    assert "blip.bvh" not in {f for f, m in retrieved(paper).items() if m == "similar"}
    got = retrieved(robust_run(idx, q))
    assert got["blip.bvh"] == "similar"
    # 12 frames at 120 Hz = 0.1 s = MIN_RUN_S: a real visit to pose 3, kept, so no full match there.
    assert got["slow.bvh"] != "similar"
    assert robust.MIN_RUN_S == pytest.approx(0.1)


def test_a_radius_per_pose_labels_by_relative_distance(monkeypatch):
    from mocapsphere_core import radii
    # The rule's shape, not the fitted constants: radius = half the distance to the nearest other pose.
    monkeypatch.setattr(radii, "RADIUS_SEPARATION", 0.5)
    monkeypatch.setattr(radii, "RADIUS_MIN", 0.1)
    monkeypatch.setattr(radii, "RADIUS_MAX", 10.0)
    # Poses 1 and 2 are close to each other (distance 1), pose 3 is far. The query's own frames are
    # wobbly versions of the poses; a frame 0.45 from pose 1 and 0.6 from pose 2 goes to pose 1 under
    # both rules, but a frame between pose 3 and anything goes to 3 only if pose 3's ball is large.
    a, b, c = np.zeros(24, np.float32), np.zeros(24, np.float32), np.zeros(24, np.float32)
    b[0] = 1.0
    c[1] = 6.0
    off3 = c.copy()
    off3[2] = 2.0  # 2 from pose 3, more than 0.5 (the uniform delta) but inside a radius of 3
    clip = np.stack([a, b, c])
    target = np.stack([a, b, off3])
    idx = library_index({"q.bvh": clip, "t.bvh": target}, fps=1.0)
    q = Query.from_dict({"clip": "q.bvh", "key_poses": [[0], [1], [2]]})
    res = robust_run(idx, q)
    assert res.radii[0] < res.radii[2]  # the isolated pose gets the larger ball
    assert retrieved(res)["t.bvh"] == "similar"
    paper = run_query(idx, query("q.bvh", [[0], [1], [2]], 0.5, "paper"), clip_features=clip)
    assert retrieved(paper).get("t.bvh") != "similar"
    # One delta in the query sets every radius (the paper's rule); at_delta scales the radii.
    fixed = robust_run(idx, query("q.bvh", [[0], [1], [2]], 0.5))
    assert fixed.radii.tolist() == [0.5] * 3 and fixed.radii_at(1.0).tolist() == [1.0] * 3


def test_cyclic_queries_match_any_rotation():
    q_frames = [[2, 32], [12, 42], [22, 52], [27]]  # pose 1 marked again after pose 4: cyclic
    assert is_cyclic(q_frames) and not is_cyclic([[2], [12], [22], [27]])
    full, _ = patterns(4, True)
    assert (3, 4, 1, 2) in full and len(full) == 4
    idx = make({"q.bvh": runs((1, 10), (2, 10), (3, 5), (4, 5), (1, 10), (2, 10), (3, 10)),
                "mid.bvh": runs((3, 10), (4, 10), (1, 10), (2, 10))})  # starts mid-cycle
    cyc = robust_run(idx, query("q.bvh", q_frames, 0.5))
    flat = robust_run(idx, query("q.bvh", [[2], [12], [22], [27]], 0.5))
    assert retrieved(cyc)["mid.bvh"] == "similar"
    assert "mid.bvh" not in retrieved(flat)  # no rotation, and no part sequence of [1..4] in [3,4,1,2]


def test_channels_tell_forwards_from_backwards():
    # Same limb poses, opposite travel directions: the paper's body frame cannot tell them apart.
    n = 30
    fwd = np.tile([1.4, 1.0, 0.0, 0.0], (n, 1)).astype(np.float32)
    back = np.tile([1.4, -1.0, 0.0, 0.0], (n, 1)).astype(np.float32)
    labels = runs((1, 10), (2, 10), (3, 10))
    idx = make({"q.bvh": labels, "walk.bvh": labels, "back.bvh": labels},
               channels={"q.bvh": fwd, "walk.bvh": fwd, "back.bvh": back})
    q = query("q.bvh", [[5], [15], [25]])
    got = retrieved(robust_run(idx, q, weights=None))  # the default weights
    assert "walk.bvh" in got and "back.bvh" not in got
    paper = run_query(idx, query("q.bvh", [[5], [15], [25]], 0.5, "paper"), clip_features=idx.features[:n])
    assert {"walk.bvh", "back.bvh"} <= set(retrieved(paper))


def test_ranking_by_completeness_then_closeness():
    rng = np.random.default_rng(0)
    idx = make({"q.bvh": runs((1, 10), (2, 10), (3, 10)), "exact.bvh": runs((1, 10), (2, 10), (3, 10)),
                "noisy.bvh": runs((1, 10), (2, 10), (3, 10)), "part.bvh": runs((1, 10), (3, 10))})
    lo, hi = idx.starts[2], idx.starts[3]
    idx.features[lo:hi] += 0.02 * rng.standard_normal((hi - lo, 24)).astype(np.float32)
    res = robust_run(idx, query("q.bvh", [[5], [15], [25]], 1.0))
    order = [m.file for m in res.at_delta()]
    assert order.index("exact.bvh") < order.index("noisy.bvh") < order.index("part.bvh")
    assert retrieved(res)["part.bvh"] == "main_similar"
    scores = {m.file: m.score for m in res.at_delta()}
    assert scores["exact.bvh"] == pytest.approx(1.0) and scores["part.bvh"] < 2 / 3 + 1e-9
    js = res.to_json()
    assert len(js["radii"]) == 3 and js["results"][0]["file"] in ("exact.bvh", "q.bvh")


def test_first_frame_is_never_covered():
    idx = make({"q.bvh": runs((1, 10), (2, 10), (3, 10)), "t.bvh": runs((1, 10), (2, 10), (3, 10))})
    idx.entries[1].first_frame = 12  # pose 1's run lies before first_frame
    res = robust_run(idx, query("q.bvh", [[5], [15], [25]], 0.5))
    assert res.labels_for(1)[:12].sum() == 0 and retrieved(res)["t.bvh"] == "main_similar"


# -- the paper method, exactly as before this method was added (tests/golden/paper_results.json was
# written by the code of commit 600cf89 and is identical to what the current code writes) -----------

def _synthetic_library():
    rng = np.random.default_rng(7)
    poses = rng.standard_normal((4, 24)).astype(np.float32)
    blocks = []
    for i in range(12):
        order = rng.integers(0, 5, size=40)
        f = np.where(order[:, None] > 0, poses[np.maximum(order - 1, 0)], 3.0)
        f = f + 0.3 * rng.standard_normal(f.shape)
        blocks.append((f"m{i:02d}.bvh", f.astype(np.float32), 1 / 30, 0))
    return index_from_features(blocks), poses


def test_paper_results_pinned_on_a_synthetic_index():
    golden = json.loads(GOLDEN.read_text())
    idx, poses = _synthetic_library()
    q = Query.from_dict({"clip": "clip.bvh", "key_poses": [[0, 4], [1], [2, 6], [3]], "method": "paper"})
    res = run_query(idx, q, clip_features=np.concatenate([poses, poses]))
    assert res.delta == golden["synthetic_delta"]
    for d, want in golden["synthetic"].items():
        assert res.to_json(None if d == "None" else float(d)) == want


@pytest.mark.skipif(not (SHARED / "cmu" / "bvh" / "02_01.bvh").is_file(), reason="shared data not present")
def test_paper_results_pinned_on_a_real_cmu_query():
    from mocapsphere_core.motion import load_motion

    golden = json.loads(GOLDEN.read_text())
    data = SHARED / "cmu" / "bvh"
    files = ["02_01.bvh", "07_01.bvh", "07_02.bvh", "01_02.bvh", "02_03.bvh", "09_01.bvh", "05_01.bvh",
             "06_02.bvh"]
    ms = [load_motion(data / f) for f in files]
    idx = index_from_features([(f"bvh/{f}", m.features, m.frame_time, m.first_frame) for f, m in zip(files, ms)],
                              data_dir=data.parent)
    q = Query.from_dict({"clip": "bvh/02_01.bvh", "key_poses": [[200], [230], [260], [290]], "method": "paper"})
    res = run_query(idx, q)
    assert res.delta == golden["cmu_delta"]
    for d, want in golden["cmu"].items():  # bytes on the BLAS kernel that pinned it (same_results.py)
        assert_same_results(res.to_json(None if d == "None" else float(d)), want, where=d)


@pytest.mark.skipif(not (SHARED / "cmu" / "bvh" / "07_02.bvh").is_file(), reason="shared data not present")
def test_real_clip_outside_the_index_with_suggested_poses():
    # Channels of the library come from its files, the clip's from the clip file (not in the index).
    from mocapsphere_core.motion import load_motion
    from mocapsphere_core.suggest import suggest_key_poses

    data = SHARED / "cmu" / "bvh"
    files = ["07_01.bvh", "02_01.bvh", "09_01.bvh", "01_02.bvh"]
    idx = index_from_motions([(f"bvh/{f}", load_motion(data / f)) for f in files], data_dir=data.parent)
    clip = load_motion(data / "07_02.bvh")
    s = suggest_key_poses(clip.features, clip.frame_time, first_frame=clip.first_frame)
    assert s.cyclic and 0.9 < s.period * clip.frame_time < 1.4  # a walk cycle, in seconds
    q = Query.from_dict({"clip": str(data / "07_02.bvh"), "key_poses": s.key_poses})
    res = run_query(idx, q)
    assert isinstance(res, RobustResult) and res.cyclic
    got = res.at_delta()
    assert "bvh/07_01.bvh" in {m.file for m in got} and "bvh/09_01.bvh" not in {m.file for m in got}
    assert [m.score for m in got] == sorted((m.score for m in got), reverse=True)


def test_relative_coverage_drops_takes_that_only_pass_through_the_motion(monkeypatch):
    # The query clip is its motion throughout (coverage 1). "passing" shows the whole Remark Sequence
    # once inside a long take of something else (coverage 0.2 < 0.4 x 1): not retrieved.
    # "mostly" is the motion 80% of the time: retrieved. Rule off: both are.
    cycle = [(1, 10), (2, 10), (3, 10)]
    idx = make({"q.bvh": runs(*cycle * 3), "passing.bvh": runs(*cycle, (0, 120)),
                "mostly.bvh": runs(*cycle * 2, (0, 15))})
    q = query("q.bvh", [[5], [15], [25]], 0.5)
    res = robust_run(idx, q)
    assert res.clip_coverage() == pytest.approx(1.0)
    np.testing.assert_allclose(res.coverage()[1:], [0.2, 0.8])
    got = retrieved(res)
    assert "mostly.bvh" in got and "passing.bvh" not in got
    assert res.match_kinds()[1] == 0  # the evaluation sees the same rule
    monkeypatch.setattr(robust, "MIN_RELATIVE_COVERAGE", 0.0)
    assert {"mostly.bvh", "passing.bvh"} <= set(retrieved(robust_run(idx, q)))


def test_relative_coverage_bar_follows_the_clip_own_stillness():
    # A gesture clip half standing still (coverage 0.5) sets the bar at 0.2: a take covered 0.25 passes.
    gesture = [(1, 10), (2, 10), (3, 10)]
    idx = make({"q.bvh": runs(*gesture, (0, 30)), "take.bvh": runs(*gesture, (0, 90))})
    res = robust_run(idx, query("q.bvh", [[5], [15], [25]], 0.5))
    assert res.clip_coverage() == pytest.approx(0.5)
    assert "take.bvh" in retrieved(res)


def test_radius_scale_multiplies_the_automatic_radii():
    # radius_scale s in the query gives exactly the slider's matches: at_delta(s x the automatic delta).
    idx = make({"q.bvh": runs((1, 8), (2, 8), (3, 8), (0, 4)),
                "near.bvh": runs((0, 3), (1, 6), (2, 6), (3, 6)),
                "part.bvh": runs((1, 8), (0, 8), (3, 8)),
                "other.bvh": runs((0, 20))})
    poses = [[2], [10], [18]]
    auto = robust_run(idx, query("q.bvh", poses))
    for s in (0.3, 0.7, 1.0, 1.6, 4.0):
        q = Query.from_dict({"clip": "q.bvh", "key_poses": poses, "radius_scale": s})
        assert q.radius_scale == s and Query.from_dict(q.to_dict()) == q
        scaled = robust_run(idx, q)
        assert scaled.radii == pytest.approx(auto.radii * s)
        assert scaled.delta == pytest.approx(s * auto.delta)
        want = auto.at_delta(s * auto.delta)
        got = scaled.at_delta()
        assert [(m.file, m.match, m.segments) for m in got] == [(m.file, m.match, m.segments) for m in want]
        assert [m.score for m in got] == pytest.approx([m.score for m in want])
    # through run_query (the CLI's path) too
    q = Query.from_dict({"clip": "q.bvh", "key_poses": poses, "radius_scale": 0.7})
    res = run_query(idx, q, clip_features=idx.features[:28])
    assert isinstance(res, RobustResult) and res.delta == pytest.approx(0.7 * auto.delta)


@pytest.mark.parametrize("block,skip", [(7, 3), (1 << 16, 16), (1 << 16, 128)])
def test_minimum_duration_on_whole_index_masks_equals_the_rule_on_covered_rows(monkeypatch, block, skip):
    # The per-delta pass finds runs on masks, block by block (a run may cross a block), and the later
    # passes read only the blocks of `skip` rows their limit reaches; the rule's plain statement
    # (drop_short_runs over the covered rows) must give the same rows, labels and motions on any input,
    # at several limits in turn on one result.
    from mocapsphere_core.methods import robust, value_changes
    from mocapsphere_core.methods.base import motion_parity
    from mocapsphere_core.methods.robust import drop_short_runs

    monkeypatch.setattr(value_changes, "CHANGE_BLOCK", block)
    monkeypatch.setattr(value_changes, "SKIP_MAX_FRACTION", 1.0)  # skip whenever a block can be skipped
    monkeypatch.setattr(robust, "SKIP_ROWS", skip)
    rng = np.random.default_rng(0)
    for _ in range(60):
        n = int(rng.integers(1, 300))
        res = object.__new__(RobustResult)
        res.relative = (rng.random(n) * 2).astype(np.float32)
        res.relative[rng.random(n) < 0.1] = np.inf
        res.nearest = np.repeat(rng.integers(1, 4, n // 3 + 1), 3)[:n].astype(np.int16)
        res._row_motion = np.sort(rng.integers(0, 5, n)).astype(np.int32)
        res._min_run = rng.integers(1, 6, 5)
        res._motion_parity = motion_parity(res._row_motion)
        res._block_min = None
        res.delta = 1.0
        for limit in rng.random(4) * 1.5:
            got = res.covered(float(limit))
            rows = np.flatnonzero(res.relative <= np.float32(limit))
            want = drop_short_runs(rows, res.nearest[rows], res._row_motion[rows], res._min_run)
            for a, b in zip(got, want):
                np.testing.assert_array_equal(a, b)
            assert res._block_min is not None and res._block_min.size == -(-n // skip)  # kept by the first


def test_motion_parity_flips_at_every_motion_change_even_across_empty_motions():
    from mocapsphere_core.methods.base import motion_parity

    row_motion = np.array([0, 0, 2, 2, 2, 3, 5, 5, 6], np.int32)  # motions 1 and 4 empty
    par = motion_parity(row_motion)
    assert par.dtype == np.uint8 and par.tolist() == [0, 0, 1, 1, 1, 0, 1, 1, 0]
    many = np.repeat(np.arange(0, 1200, 2, dtype=np.int32), 3)  # 600 motions: past the uint8 wrap
    par = motion_parity(many)
    changes = np.flatnonzero(many[1:] != many[:-1]) + 1
    np.testing.assert_array_equal(np.flatnonzero(par[1:] != par[:-1]) + 1, changes)
    assert motion_parity(np.zeros(0, np.int32)).size == 0


def test_the_result_comparison_tolerates_rounding_only():
    want = {"delta": 0.5, "results": [{"file": "a.bvh", "match": "similar", "score": 0.5645, "segments": [[1, 9]]}]}
    near = json.loads(json.dumps(want))
    near["results"][0]["score"] += 1e-5  # BLAS-kernel rounding
    assert_same_results(near, want)
    for change in (("score", 0.5655), ("segments", [[1, 10]]), ("match", "main_similar"), ("file", "b.bvh")):
        other = json.loads(json.dumps(want))
        other["results"][0][change[0]] = change[1]
        with pytest.raises(AssertionError):
            assert_same_results(other, want)
    with pytest.raises(AssertionError):
        assert_same_results({"delta": 0.5, "results": []}, want)


def test_value_changes_in_blocks_is_the_row_by_row_answer(monkeypatch):
    """``value_changes`` (where ``(relative <= limit) * key`` changes from the row before), in
    blocks of 97 rows (block boundaries inside covered runs, on changes and off the cover), against
    ``np.diff`` over the whole array."""
    from mocapsphere_core.methods import value_changes as vc

    monkeypatch.setattr(vc, "CHANGE_BLOCK", 97)
    rng = np.random.default_rng(7)
    n = 5000
    relative = rng.uniform(0, 2, n).astype(np.float32)
    relative[1000:3000] = 0.5  # long covered runs across block boundaries
    key = np.repeat(rng.integers(1, 9, n // 50).astype(np.uint8), 50)
    value = (relative <= np.float32(1.0)) * key
    want = np.flatnonzero(np.diff(value, prepend=np.uint8(0)) != 0)
    rows, values = vc.value_changes(relative, np.float32(1.0), key)
    np.testing.assert_array_equal(rows, want)
    np.testing.assert_array_equal(values, value[want])
    assert rows.dtype == np.int64 and values.dtype == key.dtype


@pytest.mark.parametrize("skip", [1, 5, 64, 128])
def test_skipping_value_changes_reads_only_the_reached_blocks_for_the_same_answer(monkeypatch, skip):
    """The re-threshold pass that reads only the blocks whose minimum is within the limit gives exactly
    the whole pass's changes: runs ending on a block's last row, a read block after skipped ones, a
    covered run up to the last row, a last block shorter than the others; the first pass's block
    minimums are those of the rows; above ``SKIP_MAX_FRACTION`` of the blocks it declines (None)."""
    from mocapsphere_core.methods import value_changes as vc

    rng = np.random.default_rng(skip)
    for n in (1, skip, 3 * skip + 1, 997, 4096):
        relative = np.repeat(rng.uniform(0, 3, n // 4 + 1).astype(np.float32), 4)[:n]
        relative[rng.random(n) < 0.05] = np.inf
        relative[-min(n, 3):] = 0.1  # covered to the last row
        key = np.repeat(rng.integers(1, 9, n // 6 + 1).astype(np.uint8), 6)[:n]
        block_min = np.empty(-(-n // skip), np.float32)
        first = vc.value_changes(relative, np.float32(1.0), key, block_min, skip)
        assert all(np.array_equal(a, b) for a, b in zip(first, vc.value_changes(relative, np.float32(1.0), key)))
        np.testing.assert_array_equal(block_min, [relative[a:a + skip].min() for a in range(0, n, skip)])
        monkeypatch.setattr(vc, "SKIP_MAX_FRACTION", 1.0)
        for limit in np.float32([0.0, 0.3, 0.9, 1.7, 3.5]):
            want = vc.value_changes(relative, limit, key)
            got = vc.skipping_value_changes(relative, limit, key, block_min, skip)
            assert got is not None and all(np.array_equal(a, b) and a.dtype == b.dtype for a, b in zip(got, want))
        monkeypatch.setattr(vc, "SKIP_MAX_FRACTION", 0.3)
        reached = (block_min <= np.float32(3.5)).mean()
        assert (vc.skipping_value_changes(relative, np.float32(3.5), key, block_min, skip) is None) == (reached > 0.3)
