"""The browser's file handling without GL: Tab completion, never-overwriting output names, the user's
output folder, recent folders, and what a drop on the window does (fake core of test_app_state)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from test_app_state import make_fake_core
from app.panels.dialogs import complete_path, native_available
from app.state import BrowserState
from app.state.outputs import next_free, output_dir
from app.state.recent import last_folder, recent_folders, remember_folder


def test_tab_completion_extends_to_the_common_prefix_and_marks_folders(tmp_path):
    (tmp_path / "walks").mkdir()
    (tmp_path / "walk-query.json").write_text("{}")
    (tmp_path / "run.json").write_text("{}")
    (tmp_path / ".hidden").write_text("")
    base = str(tmp_path) + os.sep
    assert complete_path(base + "wa") == base + "walk"  # two matches: their common prefix
    assert complete_path(base + "walks") == base + "walks" + os.sep  # one folder: enter it
    assert complete_path(base + "r") == base + "run.json"
    assert complete_path(base + "zzz") == base + "zzz"  # nothing matches: unchanged
    assert complete_path(base + ".h") == base + ".hidden"  # dot files only when asked for
    assert complete_path(str(tmp_path / "nope" / "x")) == str(tmp_path / "nope" / "x")


def test_no_dialog_tool_means_the_typed_prompt(monkeypatch):
    assert not native_available()  # the test environment forces it (conftest)
    monkeypatch.delenv("MOCAPSPHERE_DIALOGS")
    monkeypatch.setenv("PATH", "/nonexistent")
    assert not native_available()


def test_outputs_go_to_the_user_folder_under_names_never_reused(tmp_path, monkeypatch):
    assert output_dir() == Path(os.environ["MOCAPSPHERE_OUTPUT"]) and output_dir().is_dir()  # conftest's
    monkeypatch.setenv("MOCAPSPHERE_OUTPUT", str(tmp_path / "out"))
    assert output_dir() == tmp_path / "out" and (tmp_path / "out").is_dir()
    first = next_free("screenshot", ".png")
    assert first.name == "screenshot-0001.png"
    first.write_bytes(b"x")
    (tmp_path / "out" / "screenshot-0003.png").write_bytes(b"x")
    assert next_free("screenshot", ".png").name == "screenshot-0002.png"
    monkeypatch.delenv("MOCAPSPHERE_OUTPUT")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "cfg"))
    (tmp_path / "cfg").mkdir()
    (tmp_path / "home" / "Docs").mkdir(parents=True)
    (tmp_path / "cfg" / "user-dirs.dirs").write_text('XDG_DOCUMENTS_DIR="$HOME/Docs"\n')
    assert output_dir() == tmp_path / "home" / "Docs" / "MocapSphere"
    (tmp_path / "cfg" / "user-dirs.dirs").write_text("")
    assert output_dir() == tmp_path / "home" / "MocapSphere"


def test_recent_folders_newest_first_and_a_broken_file_is_no_list(tmp_path, tmp_cache):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    remember_folder(a), remember_folder(b), remember_folder(a)
    assert recent_folders() == [a.resolve(), b.resolve()] and last_folder() == a.resolve()
    a.rmdir()
    assert last_folder() == b.resolve()  # a folder that is gone is skipped
    (tmp_cache / "recent-folders.json").write_text("[" * 50_000)
    assert recent_folders() == []


@pytest.fixture
def state(tmp_path):
    core, _ = make_fake_core(tmp_path)
    s = BrowserState(core, autosave_path=tmp_path / "cache" / "autosave.json")
    s.open_library(tmp_path, wait=True)
    return s


def test_drops_open_folders_select_motions_and_load_queries(state, tmp_path):
    state.drop([str(tmp_path / "m2.bvh")])
    assert state.selected == 2 and state.view_mode == "clip"
    q = tmp_path / "q.json"
    q.write_text(json.dumps({"clip": "m1.bvh", "key_poses": [[5], [18]], "method": "paper", "delta": 0.3}))
    state.drop([str(q)])
    assert state.query_clip == "m1.bvh" and [kp.frames for kp in state.key_poses] == [[5], [18]] and state.rows
    other = tmp_path / "other"
    other.mkdir()
    state.drop([str(other)])
    state.wait_index()
    assert state.data_dir == other.resolve() and state.key_poses == []
    state.drop([str(tmp_path / "m3.bvh")])  # a motion outside the open library: its folder, then it
    state.wait_index()
    assert state.data_dir == tmp_path.resolve() and state.selected == 3
    (tmp_path / "notes.txt").write_text("x")
    state.drop([str(tmp_path / "notes.txt"), str(tmp_path / "gone")])
    assert [m.level for m in state.messages[-2:]] == ["warning", "error"]
    assert "drop a folder" in state.messages[-2].text and "not found" in state.messages[-1].text


def test_a_fifo_as_script_or_autosave_never_hangs(tmp_path, state):
    import subprocess
    import sys

    from mocapsphere_core.errors import MocapError
    from app.state.validate import read_json

    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    with pytest.raises(MocapError, match="not a regular file"):
        read_json(fifo)
    state.autosave_path = fifo
    assert not state.restore_autosave()  # returns at once: a FIFO is no autosave
    r = subprocess.run([sys.executable, "-m", "app", "--headless", "--script", str(fifo)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "not a regular file" in r.stderr and "Traceback" not in r.stderr
