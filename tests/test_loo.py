"""Leave-one-out evaluation: the protocol on a synthetic library, the table, and `mocapsphere loo` on real CMU files."""

import json
from pathlib import Path

import numpy as np
import pytest

from mocapsphere_core.evaluate import leave_one_out, loo_queries, loo_query, loo_table
from mocapsphere_core.query import run_query
from synthetic import library_index

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def loop(kind, seconds, seed):
    """(frames, 24): a cyclic motion of one of three kinds (different loops in feature space), noisy."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * 30)) / 30
    ph = 2 * np.pi * t / (0.9 + 0.1 * rng.random())
    f = np.zeros((len(t), 24))
    f[:, 3 * kind], f[:, 3 * kind + 1] = 3.0 * np.cos(ph), 3.0 * np.sin(ph)  # real poses differ by 2-4
    return (f + 0.05 * rng.standard_normal(f.shape)).astype(np.float32)


def library():
    files, labels = {}, {}
    for kind, name in enumerate(("walk", "run", "wave")):
        for j in range(3):
            files[f"{name}{j}.bvh"] = loop(kind, 4, 10 * kind + j)
            labels[f"{name}{j}.bvh"] = name
    files["odd0.bvh"], files["odd1.bvh"] = loop(5, 4, 90), loop(6, 4, 91)
    labels.update({"odd0.bvh": "odd", "odd1.bvh": "odd"})  # a class of 2: never a query
    return library_index(files), labels


def test_loo_queries_every_member_of_classes_with_three_files():
    index, labels = library()
    got = loo_queries(index, labels)
    assert len(got) == 9 and {lab for _, lab in got} == {"walk", "run", "wave"}
    q, feats = loo_query(index, 0, "robust")
    assert q.clip == "walk0.bvh" and q.delta is None and q.frame_range is not None
    assert len(q.key_poses) == 3 and len(feats) == index.entries[0].frames


def test_leave_one_out_records_and_table():
    index, labels = library()
    recs = leave_one_out(index, labels)
    assert len(recs) == 9
    for r in recs:
        for k in ("paper_auto", "paper_best", "robust_auto", "robust_best"):
            assert 0.0 <= r[k] <= 1.0
        assert r["paper_best"] >= r["paper_auto"]  # the sweep includes the automatic delta
    # Three cleanly different loops: the default method finds each class exactly.
    assert all(r["robust_auto"] == 1.0 for r in recs)
    table = loo_table(recs)
    assert "| walk | 3 |" in table and "**mean over classes**" in table and "odd" not in table
    recs[0]["label"] = "other"
    assert "mean without other" in loo_table(recs)


@pytest.mark.skipif(not (SHARED / "cmu" / "labels.csv").is_file(), reason="shared data not present")
def test_cli_loo_on_real_cmu_files(tmp_path, capsys, monkeypatch):
    from mocapsphere_core.cli import main

    files = ["02_01.bvh", "07_01.bvh", "07_02.bvh", "09_01.bvh", "09_02.bvh", "02_03.bvh", "01_02.bvh"]
    (tmp_path / "lib" / "bvh").mkdir(parents=True)
    for f in files:  # links, not copies, of the shared data
        (tmp_path / "lib" / "bvh" / f).symlink_to(SHARED / "cmu" / "bvh" / f)
    rows = [line for line in (SHARED / "cmu" / "labels.csv").read_text().splitlines()
            if line.split(",")[0] in files or line.startswith("file,")]
    (tmp_path / "labels.csv").write_text("\n".join(rows) + "\n")
    monkeypatch.setenv("MOCAPSPHERE_CACHE", str(tmp_path / "cache"))
    assert main(["index", str(tmp_path / "lib"), "--quiet", "--workers", "1"]) == 0
    capsys.readouterr()
    assert main(["loo", str(tmp_path / "lib"), "--labels", str(tmp_path / "labels.csv"), "--quiet",
                 "--json", str(tmp_path / "loo.json")]) == 0
    out = capsys.readouterr().out
    assert "| walk | 3 |" in out and "| run | 3 |" in out and "robust @ auto" in out and "robust AP" in out
    assert "paper @ best delta" in out and (tmp_path / "loo.json").is_file()
    records = json.loads((tmp_path / "loo.json").read_text())
    assert records and all({"label", "paper_best", "default_auto", "default_ap", "paper_ap"} <= set(r) for r in records)
    assert all(0.0 <= r[k] <= 1.0 for r in records for k in ("paper_best", "default_auto", "default_ap", "paper_ap"))
    assert all(r["default_auto"] == r["robust_auto"] and r["default_method"] == "robust" for r in records)
    assert main(["loo", str(tmp_path / "lib"), "--labels", str(tmp_path / "labels.csv"), "--quiet",
                 "--method", "paper"]) == 0
    assert "robust" not in capsys.readouterr().out


def test_average_precision_over_the_full_ranking():
    from mocapsphere_core.evaluate import average_precision

    relevant = np.array([True, False, True, False, True])
    assert average_precision([0, 2, 4, 1, 3], relevant) == 1.0
    # relevant at ranks 1, 3, 5: (1/1 + 2/3 + 3/5) / 3
    assert average_precision([0, 1, 2, 3, 4], relevant) == pytest.approx((1 + 2 / 3 + 3 / 5) / 3)
    assert average_precision([1, 3, 0, 2, 4], np.zeros(5, bool)) == 0.0
    # A file no threshold retrieves still counts, at its rank by closest frame.
    index, labels = library()
    q, feats = loo_query(index, 0, "robust")
    res = run_query(index, q, clip_features=feats)
    order = res.ranking()
    assert sorted(order.tolist()) == list(range(len(index.entries)))
    matched = [m.entry for m in res.at_delta()]
    assert order[:len(matched)].tolist() == matched
    rest = order[len(matched):]
    assert np.all(np.diff(res.file_values()[rest]) >= 0)
