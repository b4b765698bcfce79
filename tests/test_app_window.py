"""The real browser window under Xvfb, in a subprocess (a GLX window after an EGL context in this
pytest process would abort it): start on the CMU sample, run a scripted session, check the screenshot."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import window_smoke

CMU = Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu"
pytestmark = [pytest.mark.window, pytest.mark.shared_data,
              pytest.mark.skipif(not (CMU / "bvh").is_dir(), reason="CMU sample not present"),
              pytest.mark.skipif(not shutil.which("Xvfb"), reason="Xvfb not installed")]


def test_browser_window_opens_on_cmu_and_shows_viewport_and_panels(tmp_path, tmp_cache):
    out = tmp_path / "window.png"
    r = window_smoke.run(str(CMU), str(out), cache=str(tmp_cache))
    assert r.returncode == 0, r.stderr[-3000:]
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert img.shape == (800, 1280, 3)
    assert img.std() > 20  # not blank
    # panels: ImGui's dark theme on the left (library) and right (query) columns
    assert img[100:400, 10:290].mean() < 90
    assert img[100:400, 930:1270].mean() < 110
    # viewport: the light 3D scene in the centre with dark-blue figures in it
    centre = img[60:540, 310:910]
    assert centre.mean() > 150
    assert (np.abs(centre - [31, 100, 170]).sum(-1) < 120).sum() > 500
    # the coloured cover strips of the results list (pose colours) are drawn
    strips = img[90:480, 930:1270]
    orange = (np.abs(strips - [227, 102, 25]).sum(-1) < 60).sum()
    assert orange > 100


@pytest.mark.skipif(not shutil.which("xdotool"), reason="xdotool not installed")
def test_keyboard_input_through_x_reaches_the_window(tmp_path, tmp_cache):
    out = tmp_path / "window.png"
    code, err = window_smoke.run_with_xdotool(str(CMU), str(out), cache=str(tmp_cache))
    assert out.exists(), err[-3000:]
    assert code == 0, err[-3000:]  # only Ctrl+Q pressed through X ends the scripted session
    saved = json.loads((tmp_cache / "autosave-query.json").read_text())
    assert saved["clip"] == "bvh/07_01.bvh" and len(saved["key_poses"]) == 4  # autosaved on close


def test_a_folder_dropped_on_the_window_opens_through_the_drop_callback(tmp_path, tmp_cache):
    """The script's {"drop": ...} calls the very callback registered with glfw.set_drop_callback."""
    import os

    lib = tmp_path / "dropped"
    lib.mkdir()
    for n in ("07_01.bvh", "02_01.bvh"):
        os.symlink(CMU / "bvh" / n, lib / n)
    out = tmp_path / "after-drop.png"
    script = [{"drop": str(lib)}, {"wait_index": None}, {"frames": 5}, {"select": "07_01.bvh"}, {"frames": 10}]
    r = window_smoke.run_script(str(CMU), script, str(out), cache=str(tmp_cache))
    assert r.returncode == 0, r.stderr[-3000:]
    recent = json.loads((tmp_cache / "libraries.json").read_text())["recent"]
    assert recent[0] == str(lib.resolve()) and recent[1] == str(CMU.resolve())  # the drop opened it
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert (np.abs(img[60:540, 310:910] - [31, 100, 170]).sum(-1) < 120).sum() > 200  # 07_01 drawn
