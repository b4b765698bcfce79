"""evaluate: labels CSVs, precision/recall/F1 over files on a hand-made library, delta sweeps."""

import csv
from pathlib import Path

import numpy as np
import pytest

from mocapsphere_core.errors import MocapError
from mocapsphere_core.evaluate import (best_delta, clip_label, evaluate_query, evaluation_report, read_labels,
                                       sweep_delta, write_sweep_csv)
from mocapsphere_core.query import Query, run_query
from synthetic import library_index

POSES = np.zeros((5, 24), dtype=np.float32)
for _k in range(1, 5):
    POSES[_k, _k] = 3.0
FAR = np.zeros(24, dtype=np.float32)
FAR[20] = -3.0
CLIP = np.stack([FAR, POSES[1], POSES[2], POSES[3], FAR])  # frames 1..3 = poses 1..3


def feats(labels):
    labels = np.asarray(labels)
    return np.where(labels[:, None] > 0, POSES[labels], FAR[None, :]).astype(np.float32)


LIBRARY = {  # path: (cover labels at delta 0.5, match for the 3-pose query)
    "bvh/a1.bvh": [1, 2, 3],        # walk, similar
    "bvh/a2.bvh": [1, 0, 3, 0],     # walk, main similar (1,3)
    "bvh/a3.bvh": [3, 2, 1],        # walk, not retrieved
    "bvh/b1.bvh": [0, 1, 2, 3, 3],  # run, similar
    "bvh/b2.bvh": [2, 2],           # run, not retrieved
    "bvh/c.bvh": [1, 2, 3],         # no label: retrieved, counts as a false positive
}
LABELS = {"a1.bvh": "walk", "a2.bvh": "walk", "a3.bvh": "walk", "b1.bvh": "run", "b2.bvh": "run"}


@pytest.fixture
def result():
    index = library_index({p: feats(v) for p, v in LIBRARY.items()}, data_dir="/nonexistent")
    query = Query.from_dict({"clip": "bvh/a1.bvh", "key_poses": [[1], [2], [3]], "delta": 0.5, "method": "paper"})
    return run_query(index, query, clip_features=CLIP)


def test_hand_made_example(result):
    assert clip_label(result, LABELS) == "walk"
    stats = evaluate_query(result, LABELS, "walk", 0.5)
    assert stats["retrieved"] == ["bvh/a1.bvh", "bvh/a2.bvh", "bvh/b1.bvh", "bvh/c.bvh"]
    assert stats["relevant"] == ["bvh/a1.bvh", "bvh/a2.bvh", "bvh/a3.bvh"]
    assert (stats["tp"], stats["fp"], stats["fn"]) == (2, 2, 1)
    assert stats["precision"] == pytest.approx(0.5)
    assert stats["recall"] == pytest.approx(2 / 3)
    assert stats["f1"] == pytest.approx(2 * 0.5 * (2 / 3) / (0.5 + 2 / 3))
    assert "precision 0.500" in evaluation_report("q", stats)


def test_nothing_retrieved_is_zero_not_nan(result):
    stats = evaluate_query(result, LABELS, "jump", 0.5)
    assert (stats["precision"], stats["recall"], stats["f1"]) == (0.0, 0.0, 0.0)


def test_sweep_matches_single_evaluations(result, tmp_path):
    deltas = [0.1, 0.5, 1.0, 5.0]
    rows = sweep_delta(result, LABELS, "walk", deltas)
    assert rows.dtype.names[:4] == ("delta", "precision", "recall", "f1")
    for r, d in zip(rows, deltas):
        s = evaluate_query(result, LABELS, "walk", d)
        assert (r["precision"], r["recall"], r["f1"]) == pytest.approx((s["precision"], s["recall"], s["f1"]))
    best = best_delta(rows)
    assert best["f1"] == rows["f1"].max() and best["delta"] == min(rows["delta"][rows["f1"] == rows["f1"].max()])
    write_sweep_csv(rows, tmp_path / "sweep.csv")
    with open(tmp_path / "sweep.csv", newline="") as fh:
        back = list(csv.DictReader(fh))
    assert [float(b["delta"]) for b in back] == deltas
    assert [float(b["f1"]) for b in back] == pytest.approx(rows["f1"].tolist(), abs=1e-6)
    assert "best delta" in evaluation_report("q", evaluate_query(result, LABELS, "walk"), rows)


def test_best_delta_tie_goes_to_smaller_delta():
    rows = np.zeros(3, dtype=[("delta", float), ("precision", float), ("recall", float), ("f1", float)])
    rows["delta"], rows["f1"] = [0.9, 0.3, 0.6], [0.5, 0.5, 0.4]
    assert best_delta(rows)["delta"] == 0.3
    with pytest.raises(MocapError):
        best_delta(rows[:0])


def test_read_labels_cmu_and_bandai_layouts(tmp_path):
    cmu = tmp_path / "cmu.csv"
    cmu.write_text('file,subject,trial,description,label\n01_01.bvh,1,1,"jumps, turn",jump\n01_02.bvh,1,2,climb,\n')
    assert read_labels(cmu) == {"01_01.bvh": "jump"}  # the empty label is skipped
    bandai = tmp_path / "bandai.csv"
    bandai.write_text("file,content,style,take\ndataset-1_bow_active_001.bvh,bow,active,001\n")
    assert read_labels(bandai, column="content") == {"dataset-1_bow_active_001.bvh": "bow"}
    with pytest.raises(MocapError, match="no 'label' column"):
        read_labels(bandai)
    with pytest.raises(MocapError):
        read_labels(tmp_path / "missing.csv")


def test_labels_by_relative_path_win_over_basename(result):
    labels = dict(LABELS, **{"bvh/c.bvh": "walk"})
    assert evaluate_query(result, labels, "walk", 0.5)["tp"] == 3


SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.mark.skipif(not (SHARED / "cmu" / "labels.csv").is_file(), reason="shared data not present")
def test_real_label_files_read():
    cmu = read_labels(SHARED / "cmu" / "labels.csv")
    assert len(cmu) == 71 and cmu["01_01.bvh"] == "jump"
    bandai = read_labels(SHARED / "bandai1" / "labels.csv", column="content")
    assert len(bandai) == 174 and sum(v == "walk" for v in bandai.values()) == 30


def test_default_deltas_include_the_query_delta(result):
    from mocapsphere_core.evaluate import default_deltas

    from mocapsphere_core.evaluate import SWEEP_GRID

    d = default_deltas(result)
    assert np.any(np.isclose(d, result.delta)) and d.min() > 0
    assert np.all(np.diff(d) > 0)  # sorted, no repeats
    assert np.all(np.isin(SWEEP_GRID, d)) and d.max() >= 3.0  # the absolute grid is always swept


CMU_FILES = ["02_01.bvh", "07_01.bvh", "07_02.bvh", "08_01.bvh", "01_02.bvh", "02_03.bvh", "09_01.bvh"]


@pytest.mark.skipif(not (SHARED / "cmu" / "labels.csv").is_file(), reason="shared data not present")
def test_real_cmu_walk_query(tmp_path):
    load_motion = pytest.importorskip("mocapsphere_core.motion").load_motion
    data = SHARED / "cmu"
    files = [f for f in CMU_FILES if (data / "bvh" / f).is_file()]
    motions = [load_motion(data / "bvh" / f) for f in files]
    index = library_index({f"bvh/{f}": m.features for f, m in zip(files, motions)},
                          first_frames={f"bvh/{f}": m.first_frame for f, m in zip(files, motions)}, data_dir=data)
    qpath = tmp_path / "walk.json"
    qpath.write_text('{"clip": "bvh/02_01.bvh", "key_poses": [[200], [230], [260], [290]], "method": "paper"}')
    from mocapsphere_core.query import load_query

    res = run_query(index, load_query(qpath))  # loads the clip through motion.load_motion
    own = [m for m in res.at_delta() if m.file == "bvh/02_01.bvh"]
    assert own and own[0].match == "similar"
    assert any(s <= 200 and 290 <= e for s, e in own[0].segments)
    assert all(res.labels_for(i)[: e.first_frame].sum() == 0 for i, e in enumerate(index.entries))
    labels = read_labels(data / "labels.csv")
    assert clip_label(res, labels) == "walk"
    rows = sweep_delta(res, labels, "walk", np.linspace(0.2, 2.0, 10))
    assert np.all((rows["precision"] >= 0) & (rows["precision"] <= 1)) and best_delta(rows)["f1"] > 0


def test_evaluate_query_file(tmp_path):
    from mocapsphere_core.evaluate import evaluate_query_file

    (tmp_path / "bvh").mkdir()
    (tmp_path / "bvh" / "a1.bvh").write_text("not read: the clip is indexed, its rows are the index's")
    index = library_index({p: feats(v) for p, v in LIBRARY.items()}, data_dir=tmp_path)
    qpath = tmp_path / "walk.json"
    qpath.write_text('{"clip": "bvh/a1.bvh", "key_poses": [[0], [1], [2]], "delta": 0.5, "method": "paper"}')
    out = evaluate_query_file(index, qpath, LABELS, sweep_csv=tmp_path / "walk.csv")
    assert out["label"] == "walk" and (out["tp"], out["fp"], out["fn"]) == (2, 2, 1)
    assert (tmp_path / "walk.csv").is_file() and "best delta" in out["report"]
    with pytest.raises(MocapError, match="no label"):
        evaluate_query_file(index, qpath, {})
