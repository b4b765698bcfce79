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


def test_cli_sheet_for_a_walk_query_has_one_tile_per_result(tmp_path):
    from mocapsphere_core.index import build_index
    from mocapsphere_core.query import load_query, run_query

    from app.render.viewports import grid_rects

    examples = Path(__file__).resolve().parents[1] / "examples" / "cmu" / "walk.json"
    if not examples.is_file():
        pytest.skip("examples/cmu/walk.json not present")
    index_dir = tmp_path / "idx"
    build_index(CMU.parent, index_dir, workers=2)
    matches = run_query(__import__("mocapsphere_core.index", fromlist=["load_index"]).load_index(index_dir),
                        load_query(examples)).at_delta()
    out = tmp_path / "sheet.png"
    assert main(["sheet", str(index_dir), str(examples), "--out", str(out), "--limit", "5",
                 "--tile", "200x110", "--cols", "3", "--samples", "0"]) == 0
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    n = 1 + min(5, len(matches))               # the query's tile, then the results
    rects = grid_rects(n, (img.shape[1], img.shape[0]), cols=3, gap=4, top=34)
    assert img.shape[0] == 34 + 2 * 110 + 4
    for i, (x, y, w, h) in enumerate(rects):
        tile = img[img.shape[0] - y - h: img.shape[0] - y, x: x + w]
        assert tile.std() > 10                  # not blank
        if i == 0:                              # the query, in dark slate
            assert (tile.sum(-1) < 250).sum() > 50
        else:                                   # a coloured result figure
            chroma = np.abs(tile - tile.mean(-1, keepdims=True)).sum(-1)
            assert (chroma > 40).sum() > 50
