"""The whole daily workflow in the headless browser (real files, real core): open a folder, mark a
query and run it, undo a deletion and a Suggest, redo, save, reload, export the matched segments as
BVH, switch to another folder and come back to the last one with its query."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

CMU = Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu" / "bvh"
BANDAI = Path(__file__).resolve().parents[2] / "shared" / "data" / "bandai1" / "bvh"
pytestmark = [pytest.mark.gl, pytest.mark.shared_data,
              pytest.mark.skipif(not CMU.is_dir() or not BANDAI.is_dir(), reason="CMU/Bandai samples not present")]


def linked(folder: Path, files) -> Path:
    folder.mkdir()
    for f in files:
        os.symlink(f, folder / f.name)
    return folder


def test_daily_workflow(tmp_path, tmp_cache):
    from imgui_bundle import imgui

    from app.state import BrowserState
    from app.state.outputs import output_dir
    from app.state.recent import recent_folders
    from app.window import HeadlessBrowser

    names = ("02_01.bvh", "02_02.bvh", "07_01.bvh", "07_02.bvh", "01_01.bvh")
    walks = linked(tmp_path / "walks", [CMU / n for n in names])
    other = linked(tmp_path / "other", sorted(BANDAI.glob("*.bvh"))[:2])
    s = BrowserState(autosave_path=tmp_cache / "autosave.json", workers=1)
    host = HeadlessBrowser(s, (1280, 800))
    try:
        s.open_library(walks, wait=True)
        host.frame()
        s.select_path("02_01.bvh")
        s.set_selection(130, 250)
        for f in (141, 173, 206, 238):
            s.mark_new_pose(f)
        host.key(imgui.Key.enter)  # run through the keyboard shortcut
        assert s.results.result is not None and s.results.rows
        found = [r.file for r in s.results.rows]
        s.delete_pose(1)
        assert len(s.session.key_poses) == 3 and s.results.result is None
        host.key(imgui.Key.z, ctrl=True)  # Ctrl+Z
        assert [kp.frames for kp in s.session.key_poses] == [[141], [173], [206], [238]]
        assert [r.file for r in s.results.rows] == found
        assert s.messages[-1].text.startswith("undid: delete pose 2")
        s.suggest_poses(3)
        suggested = [kp.frames for kp in s.session.key_poses]
        assert len(suggested) == 3
        s.undo()
        assert [kp.frames for kp in s.session.key_poses] == [[141], [173], [206], [238]]
        host.key(imgui.Key.z, ctrl=True, shift=True)  # Ctrl+Shift+Z: the Suggest again
        assert [kp.frames for kp in s.session.key_poses] == suggested
        s.undo()
        s.run_query()
        # save (default name in the user's output folder), reload into a cleared query
        q = output_dir() / "walk-query.json"
        assert s.save_query(q) and str(q.resolve()) in s.messages[-1].text
        saved = json.loads(q.read_text())
        assert saved["frame_range"] == [130, 250] and saved["key_poses"] == [[141], [173], [206], [238]]
        s.clear_poses()
        s.select_path("07_01.bvh")
        assert s.load_query(q)
        assert s.playback.selection == (130, 250) and s.results.rows and [r.file for r in s.results.rows] == found
        # export the matched segments
        seg = output_dir() / "segments-0001"
        paths = s.export_segments(seg)
        rows = list(csv.DictReader(open(seg / "segments.csv")))
        assert paths and len(rows) == len(paths) == sum(len(r.segments) for r in s.results.rows)
        assert all(p.is_file() and p.read_text().startswith("HIERARCHY") for p in paths)
        one = s.export_segments(output_dir() / "segments-0002", [1])  # one result (its context menu)
        assert len(one) == len(s.results.rows[1].segments) and all(p.name.startswith("001_") for p in one)
        assert not s.export_segments(seg) and "new or empty folder" in s.messages[-1].text  # never overwrites
        # another folder: nothing of the first one is left
        s.open_library(other, wait=True)
        for _ in range(3):
            host.frame()
        assert s.session.key_poses == [] and s.results.rows == [] and len(s.library.index.entries) == 2
        assert host.ui.panel_errors == {}
        # back to the last folder (File > Recent folders): its query comes back from the autosave
        assert recent_folders()[:2] == [other.resolve(), walks.resolve()]
        s.open_library(recent_folders()[1], wait=True)
        host.frame()
        assert [kp.frames for kp in s.session.key_poses] == [[141], [173], [206], [238]]
        assert s.playback.selection == (130, 250)
        errors = [m.text for m in s.messages if m.level == "error" and "never overwrite" not in m.text]
        assert not errors, errors
    finally:
        host.close()


def test_grid_video_from_the_browser(tmp_path, tmp_cache):
    from app.state import BrowserState
    from app.window import HeadlessBrowser

    lib = linked(tmp_path / "lib", [CMU / n for n in ("02_01.bvh", "02_02.bvh", "07_01.bvh")])
    s = BrowserState(autosave_path=tmp_cache / "autosave.json", workers=1)
    host = HeadlessBrowser(s, (1280, 800))
    try:
        s.open_library(lib, wait=True)
        s.select_path("02_01.bvh")
        for f in (141, 173, 206, 238):
            s.mark_new_pose(f)
        assert s.run_query() and s.results.rows
        out = tmp_path / "grid.gif"
        host.ui.request_grid_video = str(out)
        host.frame()
        assert s.messages[-1].text.startswith("rendering the grid video")
        host.frame()
        assert "grid video saved to" in s.messages[-1].text, s.messages[-1].text
        from PIL import Image

        im = Image.open(out)
        assert im.n_frames == 60 and im.size == (960, 600)
        first, later = np.asarray(im.convert("RGB")).astype(int), None
        im.seek(30)
        later = np.asarray(im.convert("RGB")).astype(int)
        assert first.std() > 10 and np.abs(first - later).mean() > 0.5  # the figures move
    finally:
        host.close()
