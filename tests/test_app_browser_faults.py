"""The browser's UI under faults (issue 11 items 13 and 15), headless through EGL: a file name that is
not UTF-8, switching folders with a query loaded, and a panel that raises inside its ImGui scopes."""

from __future__ import annotations

import dataclasses

import os
from pathlib import Path

import pytest

CMU = Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu" / "bvh"
BANDAI = Path(__file__).resolve().parents[2] / "shared" / "data" / "bandai1" / "bvh"
pytestmark = [pytest.mark.gl, pytest.mark.shared_data,
              pytest.mark.skipif(not CMU.is_dir() or not BANDAI.is_dir(), reason="CMU/Bandai samples not present")]


@pytest.fixture
def host(tmp_path):
    from app.state import BrowserState
    from app.window import HeadlessBrowser

    h = HeadlessBrowser(BrowserState(autosave_path=tmp_path / "autosave.json", workers=1), (1280, 800))
    yield h
    h.close()


def frames(host, n=3):
    for _ in range(n):
        host.frame()


def link_folder(folder: Path, files) -> Path:
    folder.mkdir()
    for f in files:  # symlinks: the shared data is read in place, never copied
        name = f if isinstance(f, bytes) else f.name
        src = f if not isinstance(f, bytes) else CMU / "02_02.bvh"
        os.symlink(src, os.path.join(os.fsencode(folder), name if isinstance(name, bytes) else os.fsencode(name)))
    return folder


def test_a_non_utf8_file_name_is_listed_with_every_other_row(host, tmp_path):
    lib = link_folder(tmp_path / "lib", [CMU / "01_01.bvh", b"caf\xe9_walk.bvh", CMU / "07_01.bvh", CMU / "02_01.bvh"])
    s = host.state
    s.open_library(lib, wait=True)
    frames(host)
    assert len(s.library.index.entries) == 4
    rows = [k for k in host.ui.hits if k.startswith("library_row_")]
    assert len(rows) == 4, rows  # before: imgui.selectable raised TypeError and rows 2..4 were missing
    assert host.ui.panel_errors == {}
    bad = next(i for i, e in enumerate(s.library.index.entries) if "caf" in e.path)
    assert "\\xe9" in s.library.entry_name(bad)
    assert s.select(bad)  # the raw name still opens the file
    frames(host)
    assert host.ui.panel_errors == {} and not [m for m in s.messages if m.level == "error"]


def test_switching_folders_with_a_query_loaded_resets_everything(host, tmp_path):
    s = host.state
    cmu = link_folder(tmp_path / "cmu", [CMU / n for n in ("02_01.bvh", "02_02.bvh", "07_01.bvh")])
    bandai = link_folder(tmp_path / "bandai", sorted(BANDAI.glob("*.bvh"))[:3])
    empty = tmp_path / "empty"
    empty.mkdir()
    s.open_library(cmu, wait=True)
    s.select_path("02_01.bvh")
    for f in (141, 173, 206, 238):
        s.mark_new_pose(f)
    assert s.run_query()
    frames(host, 5)
    s.open_library(bandai, wait=True)
    assert s.session.key_poses == [] and s.session.query_clip is None
    assert s.results.result is None and s.playback.selected is None
    frames(host, 3)
    s.select(1)
    s.mark_new_pose(40)
    s.mark_example(0, 60)  # E: before, this ended the app with all state lost
    s.run_query()
    frames(host, 5)
    s.open_library(empty, wait=True)
    frames(host, 5)
    assert s.library.index is not None and len(s.library.index.entries) == 0
    assert s.session.key_poses == [] and s.playback.motion is None
    assert host.ui.panel_errors == {}
    assert not [m for m in s.messages if m.level == "error"], [m.text for m in s.messages]
    assert any("no motion files found" in m.text for m in s.messages[-3:]), [m.text for m in s.messages[-3:]]


def test_a_failing_panel_ends_its_scopes_and_shows_its_error_while_the_rest_works(host, tmp_path, monkeypatch):
    from imgui_bundle import imgui

    from app.panels import keyposes

    s = host.state
    s.open_library(link_folder(tmp_path / "lib", [CMU / "07_01.bvh"]), wait=True)
    s.select(0)

    def broken(ui, state):  # opens a window, a child, a tab bar, an ID and a group, then fails
        ui.begin("Key poses")
        imgui.begin_child("poses")
        imgui.begin_tab_bar("tabs")
        imgui.push_id("x")
        imgui.begin_group()
        raise IndexError("list index out of range")

    monkeypatch.setattr(keyposes, "draw", broken)
    frames(host, 4)
    assert host.ui.panel_errors["Key poses"] == "IndexError: list index out of range"
    errors = [m.text for m in s.messages if m.level == "error"]
    assert errors == ["Key poses panel: IndexError: list index out of range"]  # once, not every frame
    assert "timeline" in host.ui.hits and "run_query" in host.ui.hits  # later panels still drew
    assert len(imgui.get_current_context().current_window_stack) == 0
    s.mark_new_pose(30)  # and the actions still work
    assert len(s.session.key_poses) == 1
    monkeypatch.undo()
    frames(host, 2)
    assert host.ui.panel_errors == {}


def test_tracks_keep_their_own_colour_and_segment_per_call(host, tmp_path):
    """track(motion, 1) used to return the colour-0 track once the motion was cached, and a segment set
    on one tile's track showed on every other use of that motion."""
    from app.render.skeleton import skeleton_color

    s = host.state
    s.open_library(link_folder(tmp_path / "lib", [CMU / "07_01.bvh"]), wait=True)
    s.select(0)
    scene = host.scene
    a = scene.track(s.playback.motion, segment=(10, 20))
    assert a.segment == (10, 20)
    with pytest.raises(dataclasses.FrozenInstanceError):  # no caller changes a track in place
        a.segment = (0, 5)
    b = scene.track(s.playback.motion, color_index=1)
    assert (b.color == skeleton_color(1)).all() and not (b.color == a.color).all()
    assert b.segment is None and b.positions is a.positions  # converted once, shared
    c = scene.track(s.playback.motion)
    assert (c.color == skeleton_color(0)).all() and c.segment is None


def test_the_typed_prompt_completes_a_path_with_tab(host, tmp_path):
    from imgui_bundle import imgui

    (tmp_path / "queries").mkdir()
    (tmp_path / "queries" / "walk-normal.json").write_text("{}")
    got = []
    host.ui.dialogs.open_file("Load query", str(tmp_path / "que"), ["*.json"], got.append)  # no dialog tool
    for _ in range(10):
        host.frame()
        if imgui.get_io().want_text_input:
            break
    host.key(imgui.Key.tab)
    assert host.ui.dialogs.prompt_state[1] == str(tmp_path / "queries") + "/"
    host.key(imgui.Key.tab)
    assert host.ui.dialogs.prompt_state[1] == str(tmp_path / "queries" / "walk-normal.json")
    host.key(imgui.Key.enter)
    host.frame()
    assert got == [str(tmp_path / "queries" / "walk-normal.json")] and host.ui.dialogs.prompt_state is None
    host.ui.dialogs.prompt("Save query", str(tmp_path / "x.json"), got.append)
    host.frame()
    host.frame()
    host.key(imgui.Key.escape)  # Escape cancels: nothing is called
    host.frame()
    assert host.ui.dialogs.prompt_state is None and len(got) == 1


def test_escape_closes_an_open_menu_and_f1_toggles_the_help(host):
    from imgui_bundle import imgui

    frames(host, 2)
    host.click(58, 10)  # the Edit menu
    frames(host, 1)
    ctx = imgui.get_current_context()
    assert len(ctx.open_popup_stack) == 1
    host.key(imgui.Key.escape)
    frames(host, 1)
    assert len(ctx.open_popup_stack) == 0
    host.key(imgui.Key.f1)
    assert host.ui.show_help
    host.key(imgui.Key.f1)
    assert not host.ui.show_help
    host.key(imgui.Key.f1)
    host.key(imgui.Key.escape)
    assert not host.ui.show_help
