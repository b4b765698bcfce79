"""The real libraries in ../shared/data (read in place): every file loads, rates come from the files,
skeletons are detected, and the CMU index has every motion and frame."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from mocapsphere_core.index import build_index, load_index
from mocapsphere_core.motion import load_motion

pytestmark = pytest.mark.shared_data

SETS = {  # folder: (files, frames, skeleton, frame time written in the files, first_frame)
    "cmu": (71, 96412, "cmu_cgspeed_mb", 0.0083333, 1),
    "bandai1": (174, 31914, "bandai_namco", 0.0333333, 0),
}


@pytest.fixture(scope="module")
def loaded(shared_data):
    out = {}
    for name in SETS:
        files = sorted((shared_data / name / "bvh").glob("*.bvh"))
        if not files:
            pytest.skip(f"no BVH files in {shared_data / name / 'bvh'}")
        out[name] = [(path, load_motion(path)) for path in files]
    return out


@pytest.mark.parametrize("name", SETS)
def test_every_file_loads(loaded, name):
    count, frames, skeleton, frame_time, first = SETS[name]
    motions = loaded[name]
    assert len(motions) == count
    assert sum(m.num_frames for _, m in motions) == frames
    for path, m in motions:
        joints = m.bvh.hierarchy.num_joints
        assert m.roles.kind == skeleton, path
        assert m.frame_time == frame_time, path  # read from the file, never assumed
        assert m.first_frame == first, path
        assert m.positions.shape == (m.num_frames, joints, 3)
        assert m.features.shape == (m.num_frames, 24) and m.features.dtype == np.float32
        assert np.isfinite(m.features).all(), path
        np.testing.assert_allclose(np.linalg.norm(m.features.reshape(-1, 8, 3), axis=2), 1.0, atol=1e-5)


def test_frame_rates(loaded):
    assert {round(1 / m.frame_time) for _, m in loaded["cmu"]} == {120}
    assert {round(1 / m.frame_time) for _, m in loaded["bandai1"]} == {30}


def test_skeleton_shapes(loaded):
    cmu = loaded["cmu"][0][1].bvh.hierarchy
    assert cmu.num_joints == 31 and cmu.num_channels == 96
    bandai = loaded["bandai1"][0][1].bvh.hierarchy
    assert bandai.num_joints == 22 and all(len(c) == 6 for c in bandai.channels)
    assert all(c[3:] == ("Zrotation", "Xrotation", "Yrotation") for c in bandai.channels)


def test_cmu_tpose_frame_zero(loaded):
    """Frame 0 is cgspeed's synthetic T-pose: arms nearly level in the body frame."""
    for _, m in loaded["cmu"][:10]:
        upper_left = m.features[0, 12:15]
        assert upper_left[0] > 0.9, m.path  # left upper arm along +OX


@pytest.mark.parametrize("name", SETS)
def test_labels_cover_every_file(shared_data, loaded, name):
    with open(shared_data / name / "labels.csv", newline="") as handle:
        labelled = {row["file"] for row in csv.DictReader(handle)}
    assert {p.name for p, _ in loaded[name]} <= labelled


def test_cmu_index(cmu_dir, tmp_path):
    index = build_index(cmu_dir, tmp_path / "idx", workers=2)
    assert index.errors == []
    assert len(index) == 71 and index.total_frames == 96412
    assert index.features.shape == (96412, 24)
    assert {e.skeleton for e in index.entries} == {"cmu_cgspeed_mb"}
    assert {e.first_frame for e in index.entries} == {1}
    assert all(e.path.startswith("bvh/") for e in index.entries)
    assert np.isfinite(index.features).all()
    again = load_index(tmp_path / "idx")
    assert again.total_frames == 96412 and len(again.errors) == 0
