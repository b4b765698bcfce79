"""discover (what is read, what is counted), --fps-table, and frame-rate contradictions."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core.discover import describe_skipped, find_motion_files, motion_format
from mocapsphere_core.errors import MocapError
from mocapsphere_core.framerate import (describe_contradiction, entries_rate_contradictions, frame_time_for,
                                        library_rate_contradictions,
                                        pose_neighbours, read_fps_table, snap_rate)
from mocapsphere_core.index import build_index, load_index

ROOT = Path(__file__).resolve().parents[1]
CMU = ROOT / ".." / "shared" / "data" / "cmu" / "bvh"


def test_formats_case_insensitive():
    assert motion_format("A.BVH") == "bvh" and motion_format("x.Bvh.GZ") == "bvh"
    assert motion_format("11_01.AMC") == "amc" and motion_format("t.amc.gz") == "amc"
    assert motion_format("a.fbx") is None and motion_format("a.bvh.bak") is None


def test_discovery_counts_every_file_not_read(tmp_path):
    for name in ("a.bvh", "B.BVH", "c.bvh.gz", "s/d.amc", "s/11.asf", "x.fbx", "y.FBX", "z.c3d", "n.npz",
                 "notes.txt", ".hidden.bvh", ".git/config", "deep/e.bvh"):
        syn.write_file(tmp_path / name, "x")
    (tmp_path / "loop").symlink_to(tmp_path)
    (tmp_path / "gone.bvh").symlink_to(tmp_path / "missing.bvh")
    found = find_motion_files(tmp_path)
    assert [p.relative_to(tmp_path).as_posix() for p in found.files] == \
        ["B.BVH", "a.bvh", "c.bvh.gz", "deep/e.bvh", "s/d.amc"]
    lines = describe_skipped(found.records())
    assert "2 .fbx files: format not supported (e.g. x.fbx)" in lines
    assert any(line.startswith("1 symlink to a folder: not followed") for line in lines)
    assert any(line.startswith("1 broken symlink: target missing") for line in lines)
    assert any(line.startswith("1 hidden folder: not searched") for line in lines)
    assert any(line.startswith("1 .c3d file: format not supported") for line in lines)
    assert any(line.startswith("1 other file: not motion files (.txt)") for line in lines)
    assert sum(r["count"] for r in found.records()) == 9  # .asf files are read with their .amc


def test_fps_table(tmp_path):
    table = syn.write_file(tmp_path / "fps.csv", "file,fps,note\nsub/a.bvh,60,x\nb.bvh, 30 ,\n")
    got = read_fps_table(table)
    assert got == {"sub/a.bvh": 60.0, "b.bvh": 30.0}
    settings = {"fps_table": got, "frame_time": 1 / 100}
    assert frame_time_for("sub/a.bvh", settings) == pytest.approx(1 / 60)
    assert frame_time_for("other/b.bvh", settings) == pytest.approx(1 / 30)  # bare name matches anywhere
    assert frame_time_for("c.bvh", settings) == pytest.approx(1 / 100)
    for text, words in (("name,fps\n", "columns file,fps"), ("file,fps\na.bvh,fast\n", "not a number"),
                        ("file,fps\na.bvh,-3\n", "positive")):
        with pytest.raises(MocapError, match=words) as info:
            read_fps_table(syn.write_file(tmp_path / "bad.csv", text))
        assert info.value.path.endswith("bad.csv")


def test_fps_table_in_the_index_and_reused(tmp_path):
    root = syn.humanoid("mixamo")
    rng = np.random.default_rng(1)
    for name in ("a.bvh", "b.bvh"):
        syn.write_file(tmp_path / "lib" / name, syn.write_bvh(root, syn.random_motion(root, 5, rng), 1 / 120))
    table = syn.write_file(tmp_path / "fps.csv", "file,fps\nb.bvh,30\n")
    index = build_index(tmp_path / "lib", tmp_path / "idx", workers=1, frame_time=1 / 100, fps_table=table)
    times = {e.path: e.frame_time for e in index.entries}
    assert times == {"a.bvh": pytest.approx(1 / 100), "b.bvh": pytest.approx(1 / 30)}
    again = load_index(tmp_path / "idx")
    assert again.settings["fps_table"] == {"b.bvh": 30.0}
    # a second process reuses the index and sees the same rates
    code = ("from mocapsphere_core.index import load_index; i = load_index(%r); "
            "print(sorted((e.path, round(1 / e.frame_time)) for e in i.entries))" % str(tmp_path / "idx"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert out.stdout.strip() == "[('a.bvh', 100), ('b.bvh', 30)]"


def test_snap_rate():
    assert snap_rate(118.0) == 120 and snap_rate(29.0) == 30 and snap_rate(61.5) == 60


@pytest.mark.parametrize("files,k", [(300, 5), (6, 5), (2, 1), (40, 5)])
def test_pose_neighbours_are_the_exact_nearest_rows(files, k):
    rng = np.random.default_rng(files)
    desc = rng.normal(size=(files, 48))
    desc[files // 2:files // 2 + min(3, files // 2)] = desc[0]  # exact duplicates of row 0 (distance 0)
    dist = np.linalg.norm(desc[:, None] - desc[None], axis=-1)
    np.fill_diagonal(dist, np.inf)
    got = pose_neighbours(desc, k)
    assert got.shape == (files, k) and not (got == np.arange(files)[:, None]).any()  # never itself
    # the same distances as the exact sort (a tie may pick either row, never a farther one)
    want = np.sort(dist, axis=1)[:, :k]
    np.testing.assert_array_equal(np.sort(np.take_along_axis(dist, got, axis=1), axis=1), want)


@pytest.mark.shared_data
def test_wrong_rates_in_the_cmu_library_are_caught(tmp_path):
    """Two CMU clips with a wrong Frame Time among the 69 others: a walk claiming 30 fps (as raw
    amc2bvh writes) and a run claiming 240. Both are named with the likely true rate (120), and
    the untouched library gets no warning at all."""
    if not CMU.is_dir():
        pytest.skip("no ../shared/data/cmu")
    lib = tmp_path / "lib"
    lib.mkdir()
    for f in sorted(CMU.glob("*.bvh")):
        if f.name not in ("07_03.bvh", "09_04.bvh"):
            os.symlink(f, lib / f.name)
    for name, new, time_text in (("07_03.bvh", "07_03_amc2bvh.bvh", "0.0333333"),
                                 ("09_04.bvh", "09_04_x.bvh", "0.004166667")):
        text = (CMU / name).read_text()
        start = text.index("Frame Time:")
        end = text.index("\n", start)
        (lib / new).write_text(text[:start] + "Frame Time: " + time_text + text[end:])
    index = build_index(lib, tmp_path / "idx")
    found = {c["path"]: c for c in library_rate_contradictions(index)}
    assert set(found) == {"07_03_amc2bvh.bvh", "09_04_x.bvh"}
    # Found once, as the index was written, and recorded in its manifest: a later open reads them.
    recorded = json.loads((tmp_path / "idx" / "manifest.json").read_text())["rate_contradictions"]
    assert recorded == list(found.values()) == entries_rate_contradictions(
        index.entries, (index.motion_features(i) for i in range(len(index.entries))))
    assert found["07_03_amc2bvh.bvh"]["likely_fps"] == 120 and found["09_04_x.bvh"]["likely_fps"] == 120
    assert "likely 120 fps" in describe_contradiction(found["07_03_amc2bvh.bvh"])
    clean = build_index(CMU, tmp_path / "clean")
    assert library_rate_contradictions(clean) == []
    out = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "skeleton", str(lib)],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "frame rates: 2 of 71 files contradict their rate" in out.stdout
    assert "07_03_amc2bvh.bvh: moves" in out.stdout


def test_frame_rate_notes_are_recorded_and_an_open_does_not_compute_them(tmp_path, monkeypatch):
    """The notes are found when the index is written; loading it and printing its notes compares no
    poses (2.1 s at 7,840 files). An index written before they were recorded gets them on its next
    run, in a new manifest over the same array files."""
    from mocapsphere_core import framerate
    from mocapsphere_core.index_notes import index_notes

    lib = tmp_path / "lib"
    for i in range(6):
        syn.write_file(lib / f"m{i}.bvh", syn.write_bvh(syn.humanoid("cmu_cgspeed_mb"), _moving(8 + i, i), 1 / 30))
    out = tmp_path / "idx"
    build_index(lib, out, workers=1)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["rate_contradictions"] == []

    def no_poses(*args, **kwargs):
        raise AssertionError("pose neighbours compared on open")

    monkeypatch.setattr(framerate, "pose_neighbours", no_poses)
    assert index_notes(load_index(out)) == [] and build_index(lib, out, workers=1).rate_notes == []
    monkeypatch.undo()
    del manifest["rate_contradictions"]  # as an older build wrote it
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    manifest["manifest_sha256"] = hashlib.sha256(json.dumps(body, indent=1).encode()).hexdigest()
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    arrays = {p.name: p.stat().st_mtime_ns for p in out.glob("*.npy")}
    assert load_index(out).rate_notes is None
    assert build_index(lib, out, workers=1).rate_notes == []
    assert json.loads((out / "manifest.json").read_text())["rate_contradictions"] == []
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.npy")} == arrays


def _moving(frames, seed):
    root = syn.humanoid("cmu_cgspeed_mb")
    motion = syn.tpose_motion(root, frames)
    rot = np.array([c.endswith("rotation") for n, _ in syn.flatten(root) for c in n.channels])
    motion[1:, rot] += np.random.default_rng(seed).uniform(-25, 25, (frames - 1, rot.sum()))
    return motion
