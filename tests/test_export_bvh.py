"""Matched segments exported as BVH: same hierarchy and frame time, the source's rows for the segment
(plus a synthetic T-pose frame 0 where the source has one); read back by MocapSphere and by the
independent PyPI reader ``bvh``; the CLI ``mocapsphere export`` on the CMU sample."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import synthetic
from mocapsphere_core.bvh import parse_bvh, read_bvh
from mocapsphere_core.errors import MocapError
from mocapsphere_core.export_bvh import bvh_text, export_segments, segment_frames
from mocapsphere_core.motion import load_motion

CMU = Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu"


@dataclass
class M:
    file: str
    match: str
    score: float
    segments: list


def source(tmp_path, frames=30, kind="cmu_cgspeed_mb"):
    root = synthetic.humanoid(kind)
    motion = synthetic.random_motion(root, frames, np.random.default_rng(3))
    path = synthetic.write_file(tmp_path / "src.bvh", synthetic.write_bvh(root, motion, 1 / 60))
    return read_bvh(path)


def same_hierarchy(a, b):
    assert a.names == b.names and a.channels == b.channels
    np.testing.assert_array_equal(a.parents, b.parents)
    np.testing.assert_allclose(a.offsets, b.offsets, rtol=1e-11)
    np.testing.assert_array_equal(np.isnan(a.end_sites), np.isnan(b.end_sites))
    np.testing.assert_allclose(np.nan_to_num(a.end_sites), np.nan_to_num(b.end_sites), rtol=1e-11)


def test_segment_rows_keep_a_synthetic_tpose_and_refuse_out_of_range():
    assert segment_frames(100, 5, 8).tolist() == [5, 6, 7, 8]
    assert segment_frames(100, 5, 8, first_frame=1).tolist() == [0, 5, 6, 7, 8]
    assert segment_frames(100, 0, 2, first_frame=1).tolist() == [0, 1, 2]
    with pytest.raises(MocapError, match="outside"):
        segment_frames(100, 90, 100)


def test_exported_text_reads_back_with_the_same_hierarchy_rows_and_frame_time(tmp_path):
    src = source(tmp_path)
    back = parse_bvh(bvh_text(src, np.arange(10, 21)), "x.bvh")
    same_hierarchy(src.hierarchy, back.hierarchy)
    assert back.frame_time == pytest.approx(src.frame_time, rel=1e-9)
    np.testing.assert_allclose(back.motion, src.motion[10:21], rtol=1e-11, atol=1e-9)


def test_export_segments_writes_one_file_per_segment_and_never_overwrites(tmp_path):
    src = source(tmp_path)
    matches = [M("a/src.bvh", "similar", 0.9, [(3, 9), (15, 20)]), M("src.bvh", "main_similar", 0.5, [(0, 4)]),
               M("none.bvh", "similar", 0.1, [])]
    out = tmp_path / "out"
    paths = export_segments(matches, lambda f: (src, 0), out)
    assert [p.name for p in paths] == ["001_src_3-9.bvh", "001_src_15-20.bvh", "002_src_0-4.bvh"]
    rows = list(csv.DictReader(open(out / "segments.csv")))
    assert [(r["rank"], r["start"], r["end"], r["bvh"]) for r in rows] == [
        ("1", "3", "9", "001_src_3-9.bvh"), ("1", "15", "20", "001_src_15-20.bvh"), ("2", "0", "4", "002_src_0-4.bvh")]
    np.testing.assert_allclose(read_bvh(paths[1]).motion, src.motion[15:21], rtol=1e-11, atol=1e-9)
    before = {p: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(MocapError, match="new or empty folder"):
        export_segments(matches, lambda f: (src, 0), out)
    assert {p: p.read_bytes() for p in out.iterdir()} == before


def test_another_reader_sees_the_same_frames(tmp_path):
    bvh_pkg = pytest.importorskip("bvh", reason="the independent reader 'bvh' (test extra) is not installed")
    src = source(tmp_path)
    text = bvh_text(src, segment_frames(src.num_frames, 7, 19, first_frame=1))
    other = bvh_pkg.Bvh(text)
    assert other.nframes == 14 and other.frame_time == pytest.approx(src.frame_time)
    assert other.get_joints_names() == list(src.hierarchy.names)
    assert [tuple(other.joint_channels(n)) for n in other.get_joints_names()] == list(src.hierarchy.channels)
    np.testing.assert_allclose([other.joint_offset(n) for n in other.get_joints_names()], src.hierarchy.offsets,
                               rtol=1e-11)
    frames = np.array(other.frames, dtype=float)
    np.testing.assert_allclose(frames, src.motion[[0, *range(7, 20)]], rtol=1e-11, atol=1e-9)


@pytest.mark.shared_data
@pytest.mark.skipif(not (CMU / "bvh").is_dir(), reason="CMU sample not present")
def test_cli_export_on_cmu_matches_the_sources_frames(tmp_path):
    lib = tmp_path / "lib" / "bvh"
    lib.mkdir(parents=True)
    for n in ("02_01.bvh", "02_02.bvh", "07_01.bvh", "01_01.bvh"):
        os.symlink(CMU / "bvh" / n, lib / n)
    q = tmp_path / "walk.json"
    q.write_text(json.dumps({"clip": "bvh/02_01.bvh", "key_poses": [[141], [173], [206], [238]], "method": "paper"}))
    env = dict(os.environ)

    def ms(*args):
        return subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", *args], capture_output=True,
                              text=True, env=env, timeout=300)

    r = ms("index", str(tmp_path / "lib"), "--out", str(tmp_path / "idx"), "--quiet", "--workers", "1")
    assert r.returncode == 0, r.stderr
    r = ms("export", str(tmp_path / "idx"), str(q), "--bvh", str(tmp_path / "seg"))
    assert r.returncode == 0, r.stderr
    assert "segments written to" in r.stdout
    rows = list(csv.DictReader(open(tmp_path / "seg" / "segments.csv")))
    assert rows and {r["file"] for r in rows} >= {"bvh/02_01.bvh"}
    for row in rows:
        out = tmp_path / "seg" / row["bvh"]
        src = load_motion(tmp_path / "lib" / row["file"])
        got = load_motion(out)
        a, b = int(row["start"]), int(row["end"])
        assert got.first_frame == 1 and got.positions.shape[0] == b - a + 2  # T-pose frame + segment
        np.testing.assert_allclose(got.positions[1:], src.positions[a:b + 1], atol=1e-6)
        assert got.frame_time == pytest.approx(src.frame_time)
        assert got.bvh.hierarchy.names == src.bvh.hierarchy.names
    r2 = ms("export", str(tmp_path / "idx"), str(q), "--bvh", str(tmp_path / "seg"))
    assert r2.returncode == 2 and "never overwrite" in r2.stderr and "Traceback" not in r2.stderr
