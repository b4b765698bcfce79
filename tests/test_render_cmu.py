"""Renders of real CMU data: a golden image and the mocapsphere-render CLI."""

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from app.render.cli import main

CMU = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "cmu" / "bvh"
GOLDEN = Path(__file__).parent / "golden" / "cmu_07_01_f120.png"

pytestmark = [pytest.mark.gl, pytest.mark.shared_data,
              pytest.mark.skipif(not CMU.is_dir(), reason="../shared/data/cmu not present")]


def test_golden_cmu_frame(tmp_path):
    out = tmp_path / "frame.png"
    assert main(["frame", str(CMU / "07_01.bvh"), "--frame", "120", "--size", "320x240", "--no-label",
                 "--out", str(out)]) == 0
    if os.environ.get("MOCAPSPHERE_UPDATE_GOLDEN"):
        GOLDEN.parent.mkdir(exist_ok=True)
        Image.open(out).save(GOLDEN, optimize=True)
    got = np.asarray(Image.open(out).convert("RGB")).astype(int)
    want = np.asarray(Image.open(GOLDEN).convert("RGB")).astype(int)
    assert got.shape == want.shape
    diff = np.abs(got - want).max(-1)
    assert diff.mean() < 2.0 and (diff > 40).mean() < 0.005, (diff.mean(), (diff > 40).mean())


def test_cli_frame_and_strip_write_pngs(tmp_path):
    f, s = tmp_path / "f.png", tmp_path / "s.png"
    assert main(["frame", str(CMU / "02_01.bvh"), "--frame", "50", "--out", str(f), "--size", "200x150"]) == 0
    assert Image.open(f).size == (200, 150)
    assert main(["strip", str(CMU / "02_01.bvh"), "--frames", "100:220:30", "--key", "160",
                 "--out", str(s), "--size", "400x150"]) == 0
    img = np.asarray(Image.open(s))
    assert img.shape == (150, 400, 3) and img.std() > 10


def test_cli_play_writes_animation(tmp_path):
    out = tmp_path / "p.gif"
    assert main(["play", str(CMU / "07_01.bvh") + ":100-140", str(CMU / "02_01.bvh"), "--seconds", "0.3",
                 "--fps", "10", "--size", "240x120", "--samples", "0", "--out", str(out)]) == 0
    im = Image.open(out)
    assert im.n_frames == 3 and im.size == (240, 120)


def test_cli_bad_frame_is_a_clear_error(tmp_path, capsys):
    assert main(["frame", str(CMU / "07_01.bvh"), "--frame", "99999", "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "07_01.bvh" in err and "out of range" in err
    assert not (tmp_path / "x.png").exists()
