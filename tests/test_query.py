"""query: schema validation, clip resolution, the paper's matching, ranking, re-thresholding, JSON."""

import json
import types
from pathlib import Path

import numpy as np
import pytest

from mocapsphere_core.methods import DEFAULT_METHOD
from mocapsphere_core.errors import MocapError
from mocapsphere_core.query import (FALLBACK_DELTA, Query, default_delta, format_results_table,
                                    load_query, run_query, save_query)
from synthetic import library_index

# Four well-separated poses and a frame far from all of them (pairwise distances 3*sqrt(2)).
POSES = np.zeros((5, 24), dtype=np.float32)
for _k in range(1, 5):
    POSES[_k, _k] = 3.0
FAR = np.zeros(24, dtype=np.float32)
FAR[20] = -3.0
CLIP = np.stack([FAR, POSES[1], POSES[2], POSES[3], POSES[4], FAR])  # clip frame k = pose k (1..4)
QUERY4 = {"clip": "clip.bvh", "key_poses": [[1], [2], [3], [4]], "delta": 0.5, "method": "paper"}


def motion_from_labels(labels, noise=0.0, seed=0):
    """(frames, 24) features whose cover labels at delta 0.5 are exactly ``labels`` (0 = far)."""
    rng = np.random.default_rng(seed)
    labels = np.asarray(labels, dtype=np.intp)
    feats = np.where(labels[:, None] > 0, POSES[labels], FAR[None, :])
    return (feats + noise * rng.standard_normal(feats.shape) / np.sqrt(24)).astype(np.float32)


def make_index(motions, data_dir=Path("."), first_frames=None):
    """The in-memory index of ``{path: (frames, 24) features}``."""
    return library_index(motions, first_frames=first_frames, data_dir=data_dir)


def q(**over):
    d = dict(QUERY4)
    d.update(over)
    return Query.from_dict({k: v for k, v in d.items() if v is not None})


def test_paper_example_is_similar_with_its_frame_span():
    index = make_index({"a.bvh": motion_from_labels([0, 0, 1, 1, 0, 2, 2, 0, 3, 4, 4])})
    res = run_query(index, q(), clip_features=CLIP)
    assert res.distances.shape == (11, 4) and res.distances.dtype == np.float32
    assert res.labels_for(0).tolist() == [0, 0, 1, 1, 0, 2, 2, 0, 3, 4, 4]
    [m] = res.at_delta()
    assert (m.file, m.entry, m.match, m.segments) == ("a.bvh", 0, "similar", [[2, 10]])
    assert m.score == pytest.approx(1.0, abs=1e-3)  # every covered frame sits on a centre


def test_main_similar_and_no_match():
    index = make_index({
        "part.bvh": motion_from_labels([1, 2, 0, 4, 0, 0, 1, 3, 4]),  # (1,2,4) and (1,3,4)
        "none.bvh": motion_from_labels([4, 3, 2, 1]),
        "far.bvh": motion_from_labels([0, 0, 0]),
    })
    res = run_query(index, q(), clip_features=CLIP)
    [m] = res.at_delta()
    assert m.file == "part.bvh" and m.match == "main_similar"
    assert m.segments == [[0, 3], [6, 8]]
    assert res.match_kinds().tolist() == [2, 0, 0]


def test_two_poses_have_no_part_sequences():
    index = make_index({"one.bvh": motion_from_labels([1, 1, 0]), "two.bvh": motion_from_labels([2, 0, 1, 2])})
    res = run_query(index, q(key_poses=[[1], [2]]), clip_features=CLIP)
    assert [(m.file, m.match, m.segments) for m in res.at_delta()] == [("two.bvh", "similar", [[2, 3]])]


def test_similar_runs_do_not_cross_motion_boundaries():
    index = make_index({"a.bvh": motion_from_labels([0, 1, 2]), "b.bvh": motion_from_labels([3, 4, 0])})
    assert run_query(index, q(), clip_features=CLIP).at_delta() == []


def test_every_occurrence_is_a_segment():
    index = make_index({"a.bvh": motion_from_labels([1, 2, 3, 4, 0, 1, 2, 3, 4, 4])})
    [m] = run_query(index, q(), clip_features=CLIP).at_delta()
    assert m.segments == [[0, 3], [5, 9]]


def test_ranking_similar_then_main_then_score_then_file():
    index = make_index({
        "z_close.bvh": motion_from_labels([1, 2, 3, 4], noise=0.05),
        "b_loose.bvh": motion_from_labels([1, 2, 3, 4], noise=0.3, seed=1),
        "a_main.bvh": motion_from_labels([1, 2, 4]),  # exact: score 1, but only main similar
        "d_same.bvh": motion_from_labels([1, 2, 3, 4]),
        "c_same.bvh": motion_from_labels([1, 2, 3, 4]),
    })
    matches = run_query(index, q(), clip_features=CLIP).at_delta()
    assert [m.file for m in matches] == ["c_same.bvh", "d_same.bvh", "z_close.bvh", "b_loose.bvh", "a_main.bvh"]
    scores = [m.score for m in matches]
    assert scores[1] >= scores[2] > scores[3] and all(0 <= s <= 1 for s in scores)


def test_rethreshold_equals_fresh_computation():
    rng = np.random.default_rng(5)
    motions = {f"m{i:02d}.bvh": (POSES[rng.integers(0, 5, size=60)] + 0.8 * rng.standard_normal((60, 24)))
               .astype(np.float32) for i in range(12)}
    index = make_index(motions, first_frames={"m03.bvh": 1})
    base = run_query(index, q(delta=1.0), clip_features=CLIP)
    for d in (0.6, 1.2, 2.0, 2.5, 3.5):
        fresh = run_query(index, q(delta=d), clip_features=CLIP)
        assert base.at_delta(d) == fresh.at_delta()
        assert base.to_json(d) == fresh.to_json()
        assert np.array_equal(base.labels(d), fresh.labels())
    assert any(base.at_delta(d) for d in (2.0, 2.5, 3.5))  # the check is not vacuous


def test_frames_before_first_frame_are_never_covered():
    feats = motion_from_labels([1, 2, 3, 4, 0])
    index = make_index({"t.bvh": feats, "u.bvh": feats}, first_frames={"t.bvh": 1})
    res = run_query(index, q(), clip_features=CLIP)
    assert res.labels_for(0).tolist() == [0, 2, 3, 4, 0]
    assert res.labels_for(1).tolist() == [1, 2, 3, 4, 0]
    assert [(m.file, m.match) for m in res.at_delta()] == [("u.bvh", "similar"), ("t.bvh", "main_similar")]
    assert res.labels_for(0, 100.0)[0] == 0  # even at a huge delta


def test_to_json_schema_exact():
    index = make_index({"a.bvh": motion_from_labels([1, 2, 3, 4]), "b.bvh": motion_from_labels([1, 3, 4])})
    out = run_query(index, q(), clip_features=CLIP).to_json(0.5)
    assert set(out) == {"delta", "results"} and out["delta"] == 0.5
    assert [set(r) for r in out["results"]] == [{"file", "match", "score", "segments"}] * 2
    assert [(r["file"], r["match"], r["segments"]) for r in out["results"]] == [
        ("a.bvh", "similar", [[0, 3]]), ("b.bvh", "main_similar", [[0, 2]])]
    json.dumps(out)  # plain JSON types only
    assert isinstance(out["results"][0]["segments"][0][0], int)


def test_table_mentions_matches():
    index = make_index({"a.bvh": motion_from_labels([1, 2, 3, 4])})
    table = format_results_table(run_query(index, q(), clip_features=CLIP))
    assert "a.bvh" in table and "similar" in table


def test_default_delta_rule():
    centres = [CLIP[[1]], CLIP[[2]], CLIP[[3]]]
    assert default_delta(centres) == pytest.approx(0.5 * 3 * np.sqrt(2), rel=1e-6)
    assert default_delta([CLIP[[1, 2]]]) == FALLBACK_DELTA
    index = make_index({"a.bvh": motion_from_labels([1, 2])})
    assert run_query(index, q(delta=None), clip_features=CLIP).delta == pytest.approx(0.5 * 3 * np.sqrt(2), rel=1e-6)


def test_save_load_roundtrip(tmp_path):
    query = Query.from_dict({"clip": "x.bvh", "key_poses": [[1, 5], [9]], "name": "walk", "frame_range": [0, 20]})
    save_query(query, tmp_path / "q.json")
    back = load_query(tmp_path / "q.json")
    assert back == query and back.method == DEFAULT_METHOD and back.delta is None  # the default method
    assert back.source == str(tmp_path / "q.json")


def test_clip_resolution_and_loading(tmp_path, monkeypatch):
    """An indexed clip's arrays are the index's rows (no file is read); any other clip is read once."""
    from mocapsphere_core import frame_arrays

    data, qdir = tmp_path / "data", tmp_path / "queries"
    (data / "bvh").mkdir(parents=True)
    qdir.mkdir()
    (data / "bvh" / "in_data.bvh").write_text("x")
    (qdir / "beside.bvh").write_text("x")
    loaded = []

    def fake(path, **kwargs):
        loaded.append(Path(path))
        return types.SimpleNamespace(frame_time=1 / 30, first_frame=0), {"features": CLIP}

    monkeypatch.setattr(frame_arrays, "file_frame_arrays", fake)
    index = make_index({"bvh/in_data.bvh": motion_from_labels([0, 1, 2, 3, 4])}, data_dir=data)
    for clip, where in (("bvh/in_data.bvh", None), ("beside.bvh", qdir / "beside.bvh"),
                        (str(data / "bvh" / "in_data.bvh"), None)):
        path = qdir / "q.json"
        path.write_text(json.dumps(dict(QUERY4, clip=clip)))
        before = len(loaded)
        assert [m.file for m in run_query(index, load_query(path)).at_delta()] == ["bvh/in_data.bvh"]
        assert loaded[before:] == ([] if where is None else [where])
    path.write_text(json.dumps(dict(QUERY4, clip="missing.bvh")))
    with pytest.raises(MocapError, match="missing.bvh.*not found") as err:
        run_query(index, load_query(path))
    assert str(path) in str(err.value)


BAD_QUERIES = {
    "malformed": '{"clip": "a.bvh", "key_poses": [[1]',
    "not_object": "[1, 2]",
    "missing_clip": {"key_poses": [[1]]},
    "missing_poses": {"clip": "a.bvh"},
    "unknown_field": dict(QUERY4, colour="red"),
    "clip_type": dict(QUERY4, clip=3),
    "poses_type": dict(QUERY4, key_poses={"1": [1]}),
    "pose_type": dict(QUERY4, key_poses=[1, 2]),
    "frame_type": dict(QUERY4, key_poses=[[1.5]]),
    "frame_bool": dict(QUERY4, key_poses=[[True]]),
    "negative_frame": dict(QUERY4, key_poses=[[-1]]),
    "empty_list": dict(QUERY4, key_poses=[]),
    "empty_pose": dict(QUERY4, key_poses=[[1], []]),
    "frame_in_two_poses": dict(QUERY4, key_poses=[[1], [1]]),
    "delta_zero": dict(QUERY4, delta=0),
    "delta_negative": dict(QUERY4, delta=-0.5),
    "delta_string": dict(QUERY4, delta="0.5"),
    "delta_nan": '{"clip": "a.bvh", "key_poses": [[1]], "delta": NaN}',
    "delta_inf": '{"clip": "a.bvh", "key_poses": [[1]], "delta": Infinity}',
    "unknown_method": dict(QUERY4, method="dtw"),
    "frame_range": dict(QUERY4, frame_range=[5, 2]),
    "name_type": dict(QUERY4, name=7),
    "scale_with_paper": dict(QUERY4, radius_scale=1.5, delta=None),
    "scale_with_delta": dict(QUERY4, radius_scale=1.5, method="robust"),
    "scale_zero": {"clip": "a.bvh", "key_poses": [[1]], "radius_scale": 0},
    "scale_negative": {"clip": "a.bvh", "key_poses": [[1]], "radius_scale": -1},
    "scale_string": {"clip": "a.bvh", "key_poses": [[1]], "radius_scale": "2"},
    "scale_bool": {"clip": "a.bvh", "key_poses": [[1]], "radius_scale": True},
    "scale_nan": '{"clip": "a.bvh", "key_poses": [[1]], "radius_scale": NaN}',
    "scale_inf": '{"clip": "a.bvh", "key_poses": [[1]], "radius_scale": Infinity}',
}


@pytest.mark.parametrize("case", sorted(BAD_QUERIES))
def test_bad_query_files(tmp_path, case):
    body = BAD_QUERIES[case]
    path = tmp_path / f"{case}.json"
    path.write_text(body if isinstance(body, str) else json.dumps(body))
    with pytest.raises(MocapError) as err:
        load_query(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and err.value.path == str(path)
    if case.startswith("scale_"):
        assert "radius_scale" in msg


def test_radius_scale_checked_when_a_query_is_built_in_code():
    index = types.SimpleNamespace(entries=[], features=np.zeros((0, 24), np.float32), starts=np.zeros(1, np.int64))
    for kw in ({"method": "paper"}, {"method": "robust", "delta": 0.5}, {"method": "robust"}):
        scale = -1.0 if kw == {"method": "robust"} else 2.0
        q = Query(clip="a.bvh", key_poses=[[0]], radius_scale=scale, **kw)
        with pytest.raises(MocapError, match="radius_scale"):
            run_query(index, q, clip_features=np.zeros((2, 24), np.float32))


def test_malformed_json_names_the_line(tmp_path):
    path = tmp_path / "q.json"
    path.write_text('{\n"clip": "a.bvh",\n"key_poses": [[1]\n}')
    with pytest.raises(MocapError, match="malformed JSON") as err:
        load_query(path)
    assert err.value.line == 4


def test_unreadable_query_file(tmp_path):
    with pytest.raises(MocapError):
        load_query(tmp_path / "nope.json")


@pytest.mark.parametrize("poses,frame_range", [([[1], [6]], None), ([[1]], [0, 6])])
def test_frames_out_of_range_for_clip(tmp_path, poses, frame_range):
    path = tmp_path / "q.json"
    path.write_text(json.dumps({k: v for k, v in dict(QUERY4, key_poses=poses, frame_range=frame_range).items()
                                if v is not None}))
    index = make_index({"a.bvh": motion_from_labels([1])})
    with pytest.raises(MocapError, match="out of range") as err:
        run_query(index, load_query(path), clip_features=CLIP)  # CLIP has 6 frames: 0..5
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def _naive_matches(label_lists, p):
    """Per-motion Python reference of the paper's rule: (file index, kind, segments)."""
    from mocapsphere_core.sequence import part_sequences

    out = []
    for i, labels in enumerate(label_lists):
        vals, spans = [], []
        for f, lab in enumerate(labels):
            if lab == 0:
                continue
            if vals and vals[-1] == lab:
                spans[-1][1] = f
            else:
                vals.append(lab)
                spans.append([f, f])

        def occ(pattern):
            L = len(pattern)
            return [[spans[j][0], spans[j + L - 1][1]] for j in range(len(vals) - L + 1)
                    if vals[j:j + L] == list(pattern)]

        full = occ(range(1, p + 1))
        if full:
            out.append((i, "similar", full))
            continue
        parts = sorted({tuple(s) for part in part_sequences(p) for s in occ(part)})
        if parts:
            out.append((i, "main_similar", [list(s) for s in parts]))
    return out


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.lists(st.lists(st.integers(0, 4), min_size=0, max_size=25), min_size=1, max_size=6))
def test_vectorised_search_equals_per_motion_reference(p, label_lists):
    label_lists = [[lab if lab <= p else 0 for lab in labels] for labels in label_lists]
    motions = {f"m{i}.bvh": motion_from_labels(labels).reshape(-1, 24) for i, labels in enumerate(label_lists)}
    index = make_index(motions)
    res = run_query(index, q(key_poses=[[k] for k in range(1, p + 1)]), clip_features=CLIP)
    got = sorted((m.entry, m.match, m.segments) for m in res.at_delta())
    assert got == sorted(_naive_matches(label_lists, p))
    for i, labels in enumerate(label_lists):
        assert res.labels_for(i).tolist() == labels


def test_numpy_delta_and_tuples_accepted():
    query = Query.from_dict({"clip": "a.bvh", "key_poses": ((1,), (np.int64(2),)), "delta": np.float32(0.5)})
    assert query.key_poses == [[1], [2]] and query.delta == 0.5


def test_the_real_index_and_every_method_result_satisfy_the_typed_protocols():
    from mocapsphere_core.methods import METHODS
    from mocapsphere_core.protocols import IndexLike, ResultLike

    index = library_index({"a.bvh": motion_from_labels([0, 1, 2, 3, 4, 0])})
    assert isinstance(index, IndexLike)
    for name in METHODS:
        d = dict(QUERY4, clip="a.bvh", method=name)
        if name != "paper":
            d.pop("delta")
        res = run_query(index, Query.from_dict(d))
        assert isinstance(res, ResultLike) and res.method == name
        assert res.auto_delta > 0 and sorted(res.ranking().tolist()) == [0]


def test_a_query_of_suggested_numpy_frames_writes_plain_json():
    """``Query.to_dict`` of a query whose frames are numpy integers (``suggest.suggest_key_poses`` gives
    them) is JSON with Python ints, and reads back as the same query."""
    q = Query(clip="a.bvh", key_poses=[[np.int64(3), np.int64(9)], [np.intp(20)]],
              frame_range=(np.int64(1), np.int64(30)))
    text = json.dumps(q.to_dict())
    assert json.loads(text)["key_poses"] == [[3, 9], [20]] and json.loads(text)["frame_range"] == [1, 30]
    assert Query.from_dict(json.loads(text)) == q


@pytest.mark.parametrize("method", ["paper", "robust", "verified"])
def test_the_ranked_matches_are_sorted_by_each_ones_sort_key(cmu, method):
    """On the real CMU data, for each method: ``at_delta``'s order (one lexsort of the methods'
    ``rank_keys`` and the paths' ranks) is the order of a Python sort by ``sort_key`` (the key shard
    answers merge by), for a walk ranked by verified cost or score and a dribble that moves about (ranked
    by pose distance), at three scales; copies of one key (none here) would fall back to the path."""
    from mocapsphere_core.evaluate import loo_query

    index, _ = cmu
    walk = load_query(Path(__file__).resolve().parents[1] / "examples" / "cmu" / "walk.json")
    walk.method = method
    dribble, feats = loo_query(index, index.find("bvh/06_02.bvh"), method)
    for q, clip in ((walk, None), (dribble, feats)):
        result = run_query(index, q, clip_features=clip)
        for scale in (0.7, 1.0, 1.4):
            matches = result.at_delta(scale * result.delta)
            assert len(matches) >= 2
            assert [m.file for m in matches] == [m.file for m in sorted(matches, key=result.sort_key)]
