"""Undo/redo over every query change, and query files / autosaves applied all or nothing (issue 11
item 14), on the real core and the bundled sample (tests/app_library.py; no GL)."""

from __future__ import annotations

import json

import pytest

from app_library import WALK, WALK_POSES, counted_state, walk_query


def other_clip_result(state) -> int:
    """The first result that is not the query clip itself."""
    return next(i for i, r in enumerate(state.results.rows) if r.entry != state.session.query_entry)


def poses(s):
    return [kp.frames for kp in s.session.key_poses]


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
    walk_query(state)
    state.set_method("paper")
    state.set_delta(0.9)
    state.run_query()
    rows, result = list(state.results.rows), state.results.result
    assert len(rows) >= 3
    runs = state.calls["query"]
    state.delete_pose(2)
    assert state.results.result is None and state.results.rows == []
    state.undo()
    assert state.results.result is result and [r.file for r in state.results.rows] == [r.file for r in rows]
    assert f"{len(rows)} results" in state.messages[-1].text and state.calls["query"] == runs


def test_k_on_another_clip_starts_a_new_query_that_undo_takes_back(state):
    walk_query(state)
    state.run_query()
    n = len(state.results.rows)
    state.open_result(other_clip_result(state))  # viewing a result (another clip), then K
    assert state.playback.selected != 9
    state.mark_new_pose(10)
    assert poses(state) == [[10]] and state.session.query_entry == state.playback.selected
    assert "Ctrl+Z" in state.messages[-1].text or any("Ctrl+Z" in m.text for m in state.messages[-2:])
    state.undo()  # the new pose
    state.undo()  # the new query: the old one and its results are back
    assert poses(state) == [[f] for f in WALK_POSES] and state.session.query_entry == 9 and len(state.results.rows) == n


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
    assert state.session.method == "paper"
    state.undo()
    assert state.playback.selection == (0, 39) and state.playback.clock.range_start == 0
    state.undo()
    assert state.session.delta != 0.35 and state.session.delta not in (0.5, 0.45, 0.4)  # the whole drag at once
    state.undo()
    assert poses(state) == [[5]]
    state.redo()
    assert poses(state) == suggested


def test_saved_query_keeps_its_range_while_a_result_is_open(state, tmp_path):
    state.set_method("paper")
    state.select_path(WALK)
    state.set_selection(3, 135)
    for f in WALK_POSES:
        state.mark_new_pose(f)
    state.set_delta(0.9)
    state.run_query()
    state.open_result(other_clip_result(state))  # another clip in the clip view
    assert state.query_frame_range() == (3, 135)
    state.autosave(force=True)
    assert json.loads(state.autosave_path.read_text())["frame_range"] == [3, 135]
    assert state.build_query().frame_range == (3, 135)
    state.select(9)
    assert state.playback.selection == (3, 135)  # back on the query clip: its range is back


BAD_FILES = {
    "out of range": {"clip": WALK, "key_poses": [[5], [400]]},
    "not an integer": {"clip": WALK, "key_poses": [[5], ["12"]]},
    "negative": {"clip": WALK, "key_poses": [[-3]]},
    "range beyond the clip": {"clip": WALK, "key_poses": [[5]], "frame_range": [0, 999]},
    "unknown field": {"clip": WALK, "key_poses": [[5]], "typo": 1},
}


@pytest.mark.parametrize("what", sorted(BAD_FILES))
def test_a_bad_query_file_changes_nothing(state, tmp_path, what):
    state.select(2)
    state.mark_new_pose(7)
    before = state.snapshot()
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(BAD_FILES[what]))
    assert not state.load_query(path)
    assert state.snapshot() == before and state.playback.selected == 2
    assert state.messages[-1].level == "error" and "bad.json" in state.messages[-1].text


def test_a_bad_autosave_is_refused_whole_and_the_panels_state_stays_empty(state, library):
    state.autosave_path.parent.mkdir(parents=True, exist_ok=True)
    state.autosave_path.write_text(json.dumps({"clip": WALK, "key_poses": [[5], [400]],
                                               "data_dir": str(state.library.data_dir)}))
    s2 = counted_state(library, state.autosave_path)
    assert s2.session.key_poses == [] and s2.session.query_entry is None and s2.playback.selected is None
    texts = [m.text for m in s2.messages]
    assert any("frame 400 is out of range" in t for t in texts)
    assert texts[-1].startswith("autosave not restored")
    s2.autosave_path.write_text("[" * 100_000)  # hostile nesting: a message, no RecursionError
    s3 = counted_state(library, state.autosave_path)
    assert s3.messages[-1].text.startswith("autosave not restored")


def test_opening_another_folder_forgets_the_old_one(state, library, tmp_path):
    walk_query(state)
    state.run_query()
    assert state.results.rows
    other = tmp_path / "other"
    other.mkdir()
    state.open_library(other, wait=True)
    pb, ss, res = state.playback, state.session, state.results
    assert (pb.selected, pb.motion, ss.key_poses, res.result, res.rows, ss.query_entry,
            pb.selection, ss.query_range) == (None, None, [], None, [], None, None, None)
    assert not state.undo()  # the old library's history is gone with it
    saved = json.loads(state.autosave_path.read_text())  # but its query is autosaved for next time
    assert saved["data_dir"] == str(library.resolve()) and saved["key_poses"] == [[f] for f in WALK_POSES]
    state.open_library(library, wait=True)  # reopening the first folder brings its query back
    assert poses(state) == [[f] for f in WALK_POSES]


def test_the_threshold_control_shows_the_same_scale_before_and_after_the_first_run(state):
    walk_query(state)
    assert state.session.threshold_kind() == "scale" and state.session.threshold_value() == 1.0
    state.set_threshold(1.5)  # before any run: only the scale
    assert state.session.radius_scale == 1.5 and state.results.result is None
    state.run_query()
    auto = state.session.auto_delta
    assert state.session.threshold_value() == pytest.approx(1.5)
    assert auto and state.session.delta == pytest.approx(auto * 1.5)
    for v in (1.2, 0.9, 0.5):  # one drag
        state.set_threshold(v)
    assert state.session.delta == pytest.approx(auto * 0.5) and state.session.radius_scale == pytest.approx(0.5)
    state.undo()  # the whole slider move at once
    assert state.session.threshold_value() == pytest.approx(1.5) and state.results.rows
    state.set_method("paper")
    assert state.session.threshold_kind() == "delta" and state.session.threshold_value() == state.session.delta
