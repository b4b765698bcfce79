"""The browser's file handling without GL: Tab completion, never-overwriting output names, the user's
output folder, the remembered libraries (one file, migrated from the old two, read by a second
process), and what a drop on the window does (real core, the bundled sample)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from app.panels.dialogs import complete_path, native_available
from app.state.outputs import next_free, output_dir
from app.state.recent import last_folder, recent_folders, remember_library, remembered_options
from app_library import WALK, sample_library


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
    remember_library(a, {}), remember_library(b, {"frame_time": 0.01}), remember_library(a, {})
    assert recent_folders() == [a.resolve(), b.resolve()] and last_folder() == a.resolve()
    assert remembered_options(b) == {"frame_time": 0.01}
    a.rmdir()
    assert last_folder() == b.resolve()  # a folder that is gone is skipped
    assert sorted(p.name for p in tmp_cache.iterdir()) == ["libraries.json"]  # one file holds it all
    (tmp_cache / "libraries.json").write_text("[" * 50_000)
    assert recent_folders() == []


def test_the_two_old_files_are_migrated_into_one_once(tmp_path, tmp_cache):
    a, b, c = (tmp_path / n for n in "abc")
    for d in (a, b, c):
        d.mkdir()
    (tmp_cache / "libraries.json").write_text(json.dumps(
        {"last": str(b), "libraries": {str(b): {"frame_time": 0.02}, str(a): {}}}))
    (tmp_cache / "recent-folders.json").write_text(json.dumps([str(a), str(c)]))
    assert recent_folders() == [b, a, c] and remembered_options(b) == {"frame_time": 0.02}
    assert sorted(p.name for p in tmp_cache.iterdir()) == ["libraries.json"]
    data = json.loads((tmp_cache / "libraries.json").read_text())
    assert data == {"recent": [str(b), str(a), str(c)], "options": {str(b): {"frame_time": 0.02}, str(a): {}}}


def test_a_second_process_without_a_folder_reopens_the_last_one(tmp_path, tmp_cache):
    """Start headless on folder A, quit; a new process with no DATA_DIR opens A again."""
    import subprocess
    import sys

    lib = sample_library(tmp_path / "A")
    env = {**os.environ, "MOCAPSPHERE_CACHE": str(tmp_cache)}

    def browser(actions, *args):
        script = tmp_path / "s.json"
        script.write_text(json.dumps(actions))
        r = subprocess.run([sys.executable, "-m", "app", "--headless", "--frames", "2", "--no-restore",
                            "--script", str(script), *args],
                           capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]

    browser([{"select": WALK}], str(lib))
    assert json.loads((tmp_cache / "libraries.json").read_text())["recent"] == [str(lib.resolve())]
    files = {p.name for p in tmp_cache.iterdir() if p.is_file()}  # (indexes/ is the index cache)
    assert files == {"libraries.json"}  # the one file that remembers folders
    saved = tmp_path / "q.json"
    browser([{"select": "walk_03_02.bvh.gz"}, {"mark": 18}, {"save_query": str(saved)}])  # no DATA_DIR
    assert json.loads(saved.read_text())["clip"] == "walk_03_02.bvh.gz"  # a file of A: A was opened
    # beside it only the query autosaved as the host closed (a pose was marked)
    assert {p.name for p in tmp_cache.iterdir() if p.is_file()} == {"libraries.json", "autosave-query.json"}
    assert json.loads((tmp_cache / "autosave-query.json").read_text())["key_poses"] == [[18]]


def test_drops_open_folders_select_motions_and_load_queries(state, library, tmp_path):
    state.drop([str(library / "walk_03_02.bvh.gz")])
    assert state.playback.selected == 10 and state.results.view_mode == "clip"
    q = tmp_path / "q.json"
    q.write_text(json.dumps({"clip": WALK, "key_poses": [[18], [52]], "method": "paper", "delta": 0.9}))
    state.drop([str(q)])
    assert state.session.query_clip == WALK and [kp.frames for kp in state.session.key_poses] == [[18], [52]]
    assert state.results.rows and state.calls["query"] == 1
    other = tmp_path / "other"
    other.mkdir()
    state.drop([str(other)])
    state.wait_index()
    assert state.library.data_dir == other.resolve() and state.session.key_poses == []
    state.drop([str(library / "run_09_01.bvh.gz")])  # a motion outside the open library: its folder, then it
    state.wait_index()
    assert state.library.data_dir == library.resolve() and state.playback.selected == 7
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
