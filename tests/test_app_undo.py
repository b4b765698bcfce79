"""Undo/redo over every query change, and query files / autosaves applied all or nothing (issue 11
item 14), against the small fake core of test_app_state (no GL)."""

from __future__ import annotations

import json

import pytest

from test_app_state import make_fake_core
from app.state import BrowserState


@pytest.fixture
def state(tmp_path):
    core, calls = make_fake_core(tmp_path)
    s = BrowserState(core, autosave_path=tmp_path / "cache" / "autosave.json")
    s.open_library(tmp_path, wait=True)
    return s


def poses(s):
    return [kp.frames for kp in s.key_poses]


def test_undo_and_redo_every_pose_edit_with_a_message(state):
    state.select(0)
    for f in (5, 18, 31):
        state.mark_new_pose(f)
    state.mark_example(0, 7)
    state.move_pose(2, 0)
    assert poses(state) == [[31], [5, 7], [18]]
    state.delete_pose(1)
    state.delete_example(0, 0)
    assert poses(state) == [[18]]
    state.clear_poses()
    assert poses(state) == []
    expect = [[[18]], [[31], [18]], [[31], [5, 7], [18]], [[5, 7], [18], [31]], [[5], [18], [31]],
              [[5], [18]], [[5]], []]
    for want in expect:
        assert state.undo()
        assert poses(state) == want
        assert state.messages[-1].text.startswith("undid: ")
    assert not state.undo() and state.messages[-1].text == "nothing to undo"
    for want in reversed(expect[:-1]):
        assert state.redo()
        assert poses(state) == want
    assert state.redo() and poses(state) == []
    assert not state.redo()
    assert "undid: clear 1 key poses" in [m.text.split(" (")[0] for m in state.messages]


def test_undo_brings_back_the_results_of_a_deleted_pose_without_a_rerun(state):
    state.select(0)
    for f in (5, 18, 31):
        state.mark_new_pose(f)
    state.set_method("paper")
    state.set_delta(0.3)
    state.run_query()
    rows, result = list(state.rows), state.result
    assert len(rows) == 3
    state.delete_pose(2)
    assert state.result is None and state.rows == []
    state.undo()
    assert state.result is result and [r.file for r in state.rows] == [r.file for r in rows]
    assert "3 results" in state.messages[-1].text


def test_k_on_another_clip_starts_a_new_query_that_undo_takes_back(state):
    state.select(0)
    for f in (5, 18, 31):
        state.mark_new_pose(f)
    state.set_delta(0.3)
    state.run_query()
    n = len(state.rows)
    state.open_result(1)  # viewing a result (another clip), then K
    assert state.selected != 0
    state.mark_new_pose(10)
    assert poses(state) == [[10]] and state.query_entry == state.selected
    assert "Ctrl+Z" in state.messages[-1].text or any("Ctrl+Z" in m.text for m in state.messages[-2:])
    state.undo()  # the new pose
    state.undo()  # the new query: the old one and its results are back
    assert poses(state) == [[5], [18], [31]] and state.query_entry == 0 and len(state.rows) == n


def test_suggest_delta_method_and_range_are_undoable_and_a_drag_is_one_step(state):
    state.set_method("paper")
    state.select(1)
    state.set_selection(0, 39)
    state.mark_new_pose(5)
    state.suggest_poses(3)
    suggested = poses(state)
    assert suggested != [[5]] and all(a[0] < b[0] for a, b in zip(suggested, suggested[1:]))  # time order
    for d in (0.5, 0.45, 0.4, 0.35):  # one slider drag
        state.set_delta(d)
    state.set_selection(2, 30)
    state.set_method("robust")
    state.undo()
    assert state.method == "paper"
    state.undo()
    assert state.selection == (0, 39) and state.clock.range_start == 0
    state.undo()
    assert state.delta != 0.35 and state.delta not in (0.5, 0.45, 0.4)  # the whole drag at once
    state.undo()
    assert poses(state) == [[5]]
    state.redo()
    assert poses(state) == suggested


def test_saved_query_keeps_its_range_while_a_result_is_open(state, tmp_path):
    state.set_method("paper")
    state.select(0)
    state.set_selection(3, 35)
    for f in (5, 18, 31):
        state.mark_new_pose(f)
    state.set_delta(0.3)
    state.run_query()
    state.open_result(1)  # another clip in the clip view
    assert state.query_frame_range() == (3, 35)
    state.autosave(force=True)
    assert json.loads(state.autosave_path.read_text())["frame_range"] == [3, 35]
    assert state.build_query().frame_range == (3, 35)
    state.select(0)
    assert state.selection == (3, 35)  # back on the query clip: its range is back


BAD_FILES = {
    "out of range": {"clip": "m0.bvh", "key_poses": [[5], [400]]},
    "not an integer": {"clip": "m0.bvh", "key_poses": [[5], ["12"]]},
    "negative": {"clip": "m0.bvh", "key_poses": [[-3]]},
    "range beyond the clip": {"clip": "m0.bvh", "key_poses": [[5]], "frame_range": [0, 99]},
    "unknown field": {"clip": "m0.bvh", "key_poses": [[5]], "typo": 1},
}


@pytest.mark.parametrize("what", sorted(BAD_FILES))
def test_a_bad_query_file_changes_nothing(state, tmp_path, what):
    state.select(2)
    state.mark_new_pose(7)
    before = state.snapshot()
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(BAD_FILES[what]))
    assert not state.load_query(path)
    assert state.snapshot() == before and state.selected == 2
    assert state.messages[-1].level == "error" and "bad.json" in state.messages[-1].text


def test_a_bad_autosave_is_refused_whole_and_the_panels_state_stays_empty(state, tmp_path):
    state.autosave_path.parent.mkdir(parents=True, exist_ok=True)
    state.autosave_path.write_text(json.dumps({"clip": "m0.bvh", "key_poses": [[5], [400]],
                                               "data_dir": str(state.data_dir)}))
    core, _ = make_fake_core(tmp_path)
    s2 = BrowserState(core, autosave_path=state.autosave_path)
    s2.open_library(tmp_path, wait=True)
    assert s2.key_poses == [] and s2.query_entry is None and s2.selected is None
    texts = [m.text for m in s2.messages]
    assert any("frame 400 is out of range" in t for t in texts)
    assert texts[-1].startswith("autosave not restored")
    s2.autosave_path.write_text("[" * 100_000)  # hostile nesting: a message, no RecursionError
    s3 = BrowserState(core, autosave_path=state.autosave_path)
    s3.open_library(tmp_path, wait=True)
    assert s3.messages[-1].text.startswith("autosave not restored")


def test_opening_another_folder_forgets_the_old_one(state, tmp_path):
    state.select(0)
    for f in (5, 18, 31):
        state.mark_new_pose(f)
    state.run_query()
    assert state.rows
    other = tmp_path / "other"
    other.mkdir()
    state.open_library(other, wait=True)
    assert (state.selected, state.motion, state.key_poses, state.result, state.rows, state.query_entry,
            state.selection, state.query_range) == (None, None, [], None, [], None, None, None)
    assert not state.undo()  # the old library's history is gone with it
    saved = json.loads(state.autosave_path.read_text())  # but its query is autosaved for next time
    assert saved["data_dir"] == str(tmp_path.resolve()) and saved["key_poses"] == [[5], [18], [31]]
    state.open_library(tmp_path, wait=True)  # reopening the first folder brings its query back
    assert poses(state) == [[5], [18], [31]]


def test_the_threshold_control_shows_the_same_scale_before_and_after_the_first_run(state):
    from test_app_state import FAKE_AUTO_RADIUS

    state.select(0)
    for f in (5, 18, 31):
        state.mark_new_pose(f)
    assert state.threshold_kind() == "scale" and state.threshold_value() == 1.0
    state.set_threshold(1.5)  # before any run: only the scale
    assert state.radius_scale == 1.5 and state.result is None
    state.run_query()
    assert state.threshold_value() == pytest.approx(1.5)
    assert state.delta == pytest.approx(FAKE_AUTO_RADIUS * 1.5)
    for v in (1.2, 0.9, 0.5):  # one drag
        state.set_threshold(v)
    assert state.delta == pytest.approx(FAKE_AUTO_RADIUS * 0.5) and state.radius_scale == pytest.approx(0.5)
    state.undo()  # the whole slider move at once
    assert state.threshold_value() == pytest.approx(1.5) and state.rows
    state.set_method("paper")
    assert state.threshold_kind() == "delta" and state.threshold_value() == state.delta
