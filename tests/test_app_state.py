"""The browser's state layer and clocks, on the real core and the bundled sample (tests/app_library.py): no GL."""

from __future__ import annotations

import json

import numpy as np
from mocapsphere_core.methods import DEFAULT_METHOD
import pytest

from app.clock import PlaybackClock, SharedClock, loop_frame
from app.state import (BrowserState, best_f1_delta, cluster_key_poses, prf, suggest_delta_from_poses,
                       suggest_key_poses)
from app_library import WALK, WALK_POSES, counted_state, walk_query


# -- clocks --------------------------------------------------------------------------------------


def test_clock_plays_loops_and_steps():
    c = PlaybackClock()
    c.reset(100, 0.01)
    c.toggle()
    c.advance(0.5)
    assert c.frame == 50
    c.set_range(40, 59)
    c.advance(0.15)  # 50 + 15 = 65 -> wraps inside [40, 59]
    assert 40 <= c.frame <= 59 and c.frame == 45
    c.step(1)
    assert not c.playing and c.frame == 46
    c.step(-100)
    assert c.frame == 0  # stepping is clamped to the clip
    c.loop = False
    c.seek(58)
    c.toggle()
    c.advance(1.0)
    assert c.frame == 59 and not c.playing
    c.speed = 2.0
    c.toggle()  # finished without looping: plays again from the range start
    assert c.frame == 40
    c.advance(0.05)
    assert c.frame == 50


def test_shared_clock_keeps_tiles_in_step():
    s = SharedClock()
    s.advance(0.1)
    assert s.frame_for(10, 19, 0.01) == 10  # 10 frames in: wrapped once
    assert loop_frame(0.055, 0, 99, 0.01) == 5
    assert loop_frame(1.0, 5, 5, 0.01) == 5


# -- suggestions ---------------------------------------------------------------------------------


def test_suggest_key_poses_finds_the_distinct_poses_in_time_order():
    feats = np.zeros((60, 24), np.float32)
    for k, (a, b) in enumerate([(0, 15), (15, 30), (30, 45), (45, 60)]):
        feats[a:b, k] = 1.0
    frames = cluster_key_poses(feats, 0, 59, 4)
    assert len(frames) == 4 and frames == sorted(frames)
    assert [int(np.argmax(feats[f])) for f in frames] == [0, 1, 2, 3]
    poses = suggest_key_poses(feats, 0, 59, 4)  # no frame time: the local rule, one frame per pose
    assert poses == [[f] for f in frames]


def test_suggest_delta_from_pose_spacing():
    c = [np.zeros((1, 24)), np.full((1, 24), 0.0)]
    c[1][0, 0] = 1.0
    assert suggest_delta_from_poses(c) == pytest.approx(0.5)
    assert suggest_delta_from_poses(c[:1]) is None


def test_prf():
    assert prf({"a", "b"}, {"a", "c"}) == (0.5, 0.5, 0.5)
    assert prf(set(), {"a"}) == (0.0, 0.0, 0.0)


# -- the state on a real library -----------------------------------------------------------------


def test_library_indexes_in_background_and_lists_errors(state):
    lib = state.library
    assert lib.index is not None and not lib.indexing and len(lib.index.entries) == 12
    assert lib.progress[0] == lib.progress[1] > 0
    (path, message), = lib.failed_files()
    assert path == "bad.bvh" and "bad.bvh:" in message and "MOTION" in message
    lib.filter_text = "walk"
    assert lib.filtered_entries() == [9, 10, 11]
    lib.filter_text = "run_09_01"
    assert lib.filtered_entries() == [7]
    assert lib.entry_label(7) == "run" and lib.entry_name(7) == "run_09_01.bvh"


def test_unreadable_folder_is_a_message(state, tmp_path):
    state.open_library(tmp_path / "missing")
    assert state.messages[-1].level == "error" and "not a readable folder" in state.messages[-1].text
    assert state.library.index is not None  # nothing already built is lost


def test_mark_poses_run_query_and_live_delta(state):
    state.set_method("paper")  # paper: similar before main similar whatever the core's order
    assert state.select_path(WALK)
    state.set_selection(1, 343)
    for f in WALK_POSES:
        state.playback.seek(f)
        state.mark_new_pose()
    assert [kp.frames for kp in state.session.key_poses] == [[f] for f in WALK_POSES]
    assert state.session.key_frames() == [(f, k) for k, f in enumerate(WALK_POSES, 1)]
    state.set_delta(0.9)
    assert state.run_query() and state.calls["query"] == 1
    rows = state.results.rows
    kinds = [r.match for r in rows]
    assert kinds == sorted(kinds, key=lambda k: k != "similar") and "main_similar" in kinds
    assert {r.file for r in rows} >= {"walk_02_01.bvh.gz", "walk_03_02.bvh.gz", "walk_07_01.bvh.gz"}
    assert state.scores()[1] == 1.0  # every walk found
    assert state.evaluation.pr_curve is not None and 0.9 in np.round(state.evaluation.pr_curve["delta"], 2)
    lab = state.cover_labels(9)
    assert lab.shape == (344,) and set(np.unique(lab)) <= {0, 1, 2, 3, 4} and lab[WALK_POSES[0]] == 1
    # delta moves threshold only: no new distance computation
    state.set_delta(0.01)
    assert state.calls["query"] == 1 and [r.file for r in state.results.rows] == [WALK]  # only its own frames
    state.set_delta(0.9)
    assert state.results.rows == rows


def test_pose_edit_actions(state):
    state.select(0)
    for f in (1, 2, 3):
        state.mark_new_pose(f)
    state.mark_example(0, 4)
    assert state.session.key_poses[0].frames == [1, 4]
    state.move_pose(2, 0)
    assert [kp.frames[0] for kp in state.session.key_poses] == [3, 1, 2]
    state.delete_pose(1)
    assert [kp.frames[0] for kp in state.session.key_poses] == [3, 2]
    state.delete_example(0, 0)
    assert len(state.session.key_poses) == 1
    state.jump_to_pose(0)
    assert state.playback.clock.frame == 2


def test_suggest_poses_and_delta(state):
    assert state.set_method("paper")  # paper's rule; robust's is in test_robust_slider_scales_...
    state.select(11)  # walk_07_01
    state.set_selection(1, 316)
    frames = state.suggest_poses(3)
    assert len(frames) == 3 and frames == sorted(frames)
    d = state.suggest_delta()  # no run yet: from the poses' spacing
    assert d == pytest.approx(suggest_delta_from_poses(state.pose_centres())) and state.session.delta == d
    state.run_query()
    d2 = state.suggest_delta()  # with labels: best F1 on the sweep
    assert d2 == best_f1_delta(state.evaluation.pr_curve)
    assert state.scores()[2] == pytest.approx(float(np.max(state.evaluation.pr_curve["f1"])))


def test_save_load_export_and_autosave(state, tmp_path):
    walk_query(state)
    state.run_query()
    n, rows = len(state.results.rows), [(r.file, r.match, r.segment) for r in state.results.rows]
    assert n > 0 and state.save_query(tmp_path / "q.json")
    assert "frame_range" not in json.loads((tmp_path / "q.json").read_text())  # no range was selected
    state.autosave()
    assert json.loads(state.autosave_path.read_text())["key_poses"] == [[f] for f in WALK_POSES]
    state.clear_poses()
    assert state.load_query(tmp_path / "q.json")
    assert [kp.frames for kp in state.session.key_poses] == [[f] for f in WALK_POSES]
    # the query the file holds, as `mocapsphere query` runs it: no frame range made up around the poses
    assert state.build_query().frame_range is None
    assert [(r.file, r.match, r.segment) for r in state.results.rows] == rows
    assert state.export_results(tmp_path / "r.csv") and state.export_results(tmp_path / "r.json")
    assert (tmp_path / "r.csv").read_text().count("\n") == n + 1
    assert len(json.loads((tmp_path / "r.json").read_text())["results"]) == n
    (tmp_path / "bad.json").write_text("{not json")
    assert not state.load_query(tmp_path / "bad.json")
    assert state.messages[-1].level == "error"
    assert len(state.session.key_poses) == 4  # a malformed file keeps the current query


def test_autosave_restores_on_next_start(state, library):
    state.select(10)
    state.mark_new_pose(7)
    state.mark_new_pose(20)
    state.autosave()
    s2 = counted_state(library, state.autosave_path)
    assert s2.playback.selected == 10 and [kp.frames for kp in s2.session.key_poses] == [[7], [20]]


def test_grid_pages_and_open_result(state):
    walk_query(state)
    state.run_query()
    res = state.results
    n = len(res.rows)
    assert n >= 3
    res.tiles = 2
    assert res.grid_pages() == -(-n // 2) and res.grid_rows() == [0, 1]
    res.page(1)
    assert res.grid_rows() == [2, 3][:n - 2]
    res.page(50)
    assert res.grid_page == res.grid_pages() - 1
    state.open_result(1)
    assert state.playback.selected == res.rows[1].entry and state.playback.clock.playing
    assert (state.playback.clock.range_start, state.playback.clock.range_end) == res.rows[1].segment


def test_scripted_actions_and_bad_action(state):
    state.dispatch({"select": "walk_07_01.bvh.gz"})
    state.dispatch({"mark": 3})
    state.dispatch({"nonsense": 1})
    assert state.playback.selected == 11 and state.session.key_poses[0].frames == [3]
    assert "unknown scripted action" in state.messages[-1].text


def test_selecting_while_indexing_opens_the_motion_when_ready(library, tmp_path, monkeypatch):
    import time as _time

    import app.state.library as library_module

    real = library_module.build_index

    def slow(*a, **k):
        _time.sleep(0.2)
        return real(*a, **k)

    monkeypatch.setattr(library_module, "build_index", slow)
    s = BrowserState(autosave_path=tmp_path / "a.json", workers=1)
    s.open_library(library)
    assert s.library.indexing and s.library.index is None
    assert not s.select_path("run_09_01.bvh.gz")  # not yet: remembered
    s.wait_index()
    assert s.playback.selected == 7 and s.playback.motion is not None
    assert not any(m.level == "error" for m in s.messages)


def test_robust_is_the_default_and_the_slider_scales_the_automatic_radii(state, tmp_path):
    assert state.session.method == DEFAULT_METHOD and BrowserState().session.method == DEFAULT_METHOD
    walk_query(state)
    state.set_delta(0.3)  # before a run: nothing to scale yet
    q = state.build_query()
    assert q.method == DEFAULT_METHOD and q.delta is None and q.radius_scale is None
    assert state.run_query()
    auto = state.session.auto_delta
    assert auto and state.session.delta == pytest.approx(auto)  # the slider starts where the engine put it
    assert state.calls["last"].delta is None and state.results.rows
    state.set_delta(2 * auto)
    assert state.session.radius_scale == pytest.approx(2.0) and state.build_query().radius_scale == pytest.approx(2.0)
    d = state.query_dict()
    assert d["method"] == DEFAULT_METHOD and d["radius_scale"] == pytest.approx(2.0) and "delta" not in d
    assert state.save_query(tmp_path / "q.json")
    saved = json.loads((tmp_path / "q.json").read_text())
    assert saved["method"] == DEFAULT_METHOD and saved["radius_scale"] == pytest.approx(2.0)
    assert saved.get("delta") is None
    assert state.run_query() and state.session.delta == pytest.approx(2 * auto)  # re-run keeps the scale
    assert state.suggest_delta() == pytest.approx(auto)  # back to the automatic radii
    assert state.session.radius_scale == 1.0 and "radius_scale" not in state.query_dict()


def test_changing_the_method_reruns_the_query(state):
    walk_query(state)
    assert state.set_method("paper") and state.calls["query"] == 0  # no query ran yet: nothing to re-run
    from_poses = suggest_delta_from_poses(state.pose_centres())
    assert state.session.delta == pytest.approx(from_poses)
    assert state.set_method("robust")
    state.run_query()
    auto = state.session.auto_delta
    state.set_delta(0.6)
    n = state.calls["query"]
    assert state.set_method("paper")
    assert state.calls["query"] == n + 1 and state.calls["last"].method == "paper"
    assert state.session.delta == pytest.approx(from_poses)  # paper's own delta back
    assert state.calls["last"].delta == pytest.approx(state.session.delta) and state.results.rows
    d = state.query_dict()
    assert d["delta"] == pytest.approx(state.session.delta) and "radius_scale" not in d
    state.set_delta(0.3)
    assert state.set_method("robust") and state.calls["query"] == n + 2
    assert state.calls["last"].radius_scale == pytest.approx(0.6 / auto) and state.session.delta == pytest.approx(0.6)
    assert state.set_method("paper") and state.session.delta == pytest.approx(0.3)
    assert not state.set_method("dtw") and state.session.method == "paper"
    state.dispatch({"method": "robust"})
    assert state.session.method == "robust"


def test_query_files_and_autosave_without_method_are_robust(state, library, tmp_path):
    walk_query(state)
    state.set_method("paper")
    poses = [[f] for f in WALK_POSES]
    (tmp_path / "plain.json").write_text(json.dumps({"clip": WALK, "key_poses": poses}))
    assert state.load_query(tmp_path / "plain.json")
    assert state.session.method == DEFAULT_METHOD and state.calls["last"].delta is None
    auto = state.session.auto_delta
    (tmp_path / "scaled.json").write_text(json.dumps(
        {"clip": WALK, "key_poses": poses, "method": DEFAULT_METHOD, "radius_scale": 0.5}))
    assert state.load_query(tmp_path / "scaled.json")
    assert state.session.radius_scale == 0.5 and state.session.delta == pytest.approx(0.5 * auto)
    (tmp_path / "fixed.json").write_text(json.dumps(
        {"clip": WALK, "key_poses": poses, "method": DEFAULT_METHOD, "delta": 0.7}))
    assert state.load_query(tmp_path / "fixed.json")  # with delta: every radius = delta
    assert state.calls["last"].delta == 0.7 and state.session.radius_scale == 1.0
    state.set_delta(0.9)
    assert state.query_dict()["delta"] == 0.9 and "radius_scale" not in state.query_dict()
    state.autosave_path.parent.mkdir(parents=True, exist_ok=True)
    state.autosave_path.write_text(json.dumps({"clip": "walk_03_02.bvh.gz", "key_poses": [[7], [20]],
                                               "data_dir": str(library.resolve())}))
    s2 = counted_state(library, state.autosave_path, open_it=False)
    s2.session.method = "paper"
    s2.open_library(library, wait=True)
    assert s2.playback.selected == 10 and s2.session.method == DEFAULT_METHOD and s2.build_query().delta is None


def test_motion_cache_wait_idle_blocks_until_the_pending_loads_are_done():
    """A caller that only waits for loads blocks on the loader (no polling between frames: a frame
    loop drawing flat out starved the loader thread of the interpreter lock)."""
    import threading

    from app.state.motion_cache import MotionCache

    release = threading.Event()
    cache = MotionCache(lambda path: (release.wait(10), path)[1])
    assert cache.wait_idle(0.01)  # nothing pending
    assert cache.get("a") is None and cache.busy()
    assert not cache.wait_idle(0.05)  # still loading: returns after the timeout, False
    release.set()
    assert cache.wait_idle(10) and cache.get("a") == "a" and not cache.busy()


def test_a_host_waiting_to_end_blocks_on_the_loads_not_on_frames(monkeypatch):
    """``Host.may_end`` while motions load: it waits on the loader for up to ``WAIT_SLICE_S`` per call
    (so a headless loop does not redraw flat out meanwhile), then ends once they are in, or after
    ``SETTLE_S`` whatever happens."""
    import threading
    import types

    from app.hosts import base
    from app.state.motion_cache import MotionCache

    release = threading.Event()
    cache = MotionCache(lambda path: (release.wait(10), path)[1])
    host = object.__new__(base.Host)
    host.state = types.SimpleNamespace(library=types.SimpleNamespace(motions=cache), query_job=None,
                                       evaluation=types.SimpleNamespace(sweeping=False))
    host._ending_since = None
    cache.get("tile")
    waited = []
    real_wait = cache.wait_idle
    monkeypatch.setattr(cache, "wait_idle", lambda timeout: waited.append(timeout) or real_wait(timeout))
    assert not host.may_end() and waited == [base.WAIT_SLICE_S]
    release.set()
    assert host.may_end()
    release.clear()
    cache.get("stuck")
    host._ending_since -= base.SETTLE_S + 1  # a load that does not finish does not hold the run
    assert host.may_end() and cache.busy()
    release.set()


@pytest.mark.parametrize("method", ["paper", DEFAULT_METHOD])
def test_a_large_librarys_delta_sweep_runs_in_the_background_on_its_own_result(state, monkeypatch, method):
    """Above ``BACKGROUND_SWEEP_FRAMES`` the precision-recall sweep leaves the UI thread: it runs on a
    second result of the same query (``CoverResult.twin``: the same per-row arrays, its own per-delta
    caches; the query does not run again), lands through ``poll`` with the curve the inline sweep
    gives, and is discarded when the curve is reset meanwhile (a new query, an edit)."""
    from app.state import evaluation

    assert state.set_method(method) or method == DEFAULT_METHOD
    walk_query(state)
    assert state.run_query() and state.calls["query"] == 1
    inline = {k: v.copy() for k, v in state.evaluation.pr_curve.items()}
    monkeypatch.setattr(evaluation, "BACKGROUND_SWEEP_FRAMES", 0)
    assert state.run_query()
    assert state.evaluation.pr_curve is None and state.evaluation.sweeping  # not before a poll
    shown = state.results.result
    state.evaluation.wait(60)
    assert state.calls["query"] == 2  # the shown result only: the sweep thresholds its twin
    assert state.results.result is shown and shown._found[0] == state.session.delta  # its caches untouched
    assert not state.evaluation.sweeping and set(state.evaluation.pr_curve) == set(inline)
    for k in inline:
        np.testing.assert_array_equal(state.evaluation.pr_curve[k], inline[k])
    if method == "paper":  # (the default's Suggest goes back to its automatic radii)
        assert state.suggest_delta() == best_f1_delta(inline)  # Suggest delta waits for a running sweep
    state.run_query()
    state.set_delta(state.session.delta * 1.1)  # an undo step recorded while the sweep runs
    state.evaluation.wait(60)
    assert state.undo() and state.evaluation.pr_curve is not None  # undoing the slider keeps the curve
    state.run_query()
    state.evaluation.pr_curve = None  # what an edit of the key poses does while it runs
    state.evaluation.wait(60)
    assert state.evaluation.pr_curve is None and not state.evaluation.sweeping


def test_a_host_waiting_to_end_also_waits_for_a_background_sweep(state, monkeypatch):
    """A run that ends after its frames also lets a running delta sweep land (bounded by SETTLE_S), so
    a headless screenshot shows the curve, not "sweeping over delta..."."""
    import time

    from app.hosts import base
    from app.state import evaluation

    monkeypatch.setattr(evaluation, "BACKGROUND_SWEEP_FRAMES", 0)
    assert state.set_method("paper")
    walk_query(state)
    assert state.run_query() and state.evaluation.sweeping
    host = object.__new__(base.Host)
    host.state, host._ending_since = state, None
    deadline = time.monotonic() + 60  # a bound, so that a bug fails instead of hanging
    while not host.may_end():
        assert time.monotonic() < deadline
    assert state.evaluation.pr_curve is not None and not state.evaluation.sweeping


def test_a_large_librarys_query_runs_on_a_thread_and_lands_through_update(state, monkeypatch):
    """Above ``BACKGROUND_QUERY_FRAMES`` a query the user runs (Enter, the Run button) leaves the UI
    thread: ``run_query_soon`` returns before the engine does, the frame loop's ``update`` shows its
    result (the rows an inline run gives), a second Enter meanwhile starts nothing, and a result whose
    query was edited while it ran is dropped. A smaller library runs it inline."""
    import threading

    from app.state import query

    walk_query(state)
    assert state.run_query_soon() and state.query_job is None  # the test library: inline
    inline = [(r.file, r.match) for r in state.results.rows]
    monkeypatch.setattr(query, "BACKGROUND_QUERY_FRAMES", 0)
    gate, counted = threading.Event(), state.engine
    state.engine = lambda *a, **k: gate.wait(60) and counted(*a, **k)
    state.results.clear()
    assert state.run_query_soon() and state.query_job is not None  # returned with the engine blocked
    assert not state.run_query_soon() and "still running" in state.messages[-1].text
    state.update(0.0)
    assert state.results.result is None  # nothing to show yet
    gate.set()
    assert state.query_job.done.wait(60)
    state.update(0.0)
    assert state.query_job is None and [(r.file, r.match) for r in state.results.rows] == inline
    assert "query ran in" in state.messages[-1].text
    gate.clear()
    state.results.clear()
    assert state.run_query_soon()
    state.mark_new_pose(WALK_POSES[0] + 3)  # an edit while it runs: the result answers another query
    gate.set()
    assert state.query_job.done.wait(60)
    state.update(0.0)
    assert state.results.result is None and "dropped" in state.messages[-1].text


def test_a_loaded_query_file_and_automatic_radii_run_on_a_thread_on_a_large_library(state, monkeypatch, tmp_path):
    """Loading a query file runs it like Enter (on a thread above ``BACKGROUND_QUERY_FRAMES``), and so
    does going back to the automatic radii from a file's fixed delta: both land through ``update`` with
    the rows an inline run gives, and a script's next action waits for them."""
    import threading

    from app.state import query

    walk_query(state)
    assert state.run_query() and state.save_query(tmp_path / "q.json")
    inline = [(r.file, r.match) for r in state.results.rows]
    fixed = json.loads((tmp_path / "q.json").read_text())
    fixed.pop("radius_scale", None)
    fixed["delta"] = 0.9  # a fixed threshold under the scaling method
    (tmp_path / "fixed.json").write_text(json.dumps(fixed))
    monkeypatch.setattr(query, "BACKGROUND_QUERY_FRAMES", 0)
    gate, counted = threading.Event(), state.engine
    state.engine = lambda *a, **k: gate.wait(60) and counted(*a, **k)
    state.results.clear()
    assert state.load_query(tmp_path / "q.json") and state.query_job is not None  # returned, engine blocked
    assert state.results.result is None
    gate.set()
    assert state.query_job.done.wait(60)
    state.update(0.0)
    assert state.query_job is None and [(r.file, r.match) for r in state.results.rows] == inline
    assert state.load_query(tmp_path / "fixed.json")
    assert state.query_job.done.wait(60)
    state.update(0.0)
    assert state.session.robust_delta == 0.9 and state.results.result is not None
    gate.clear()
    assert state.suggest_delta() is None and state.query_job is not None  # back to the automatic radii
    assert "runs again" in state.messages[-1].text and state.session.robust_delta is None
    gate.set()
    assert state.query_job.done.wait(60)
    state.update(0.0)
    assert state.query_job is None and [(r.file, r.match) for r in state.results.rows] == inline
    assert state.session.delta == pytest.approx(state.session.auto_delta)
    gate.clear()
    threading.Timer(0.2, gate.set).start()
    state.dispatch({"load_query": str(tmp_path / "q.json")})  # a script's next action reads the result
    assert state.query_job is None and [(r.file, r.match) for r in state.results.rows] == inline


def test_a_host_waiting_to_end_waits_for_a_background_query(state, monkeypatch):
    """A headless run that ends after its frames lets a query on a thread land first."""
    import time

    from app.hosts import base
    from app.state import query

    monkeypatch.setattr(query, "BACKGROUND_QUERY_FRAMES", 0)
    walk_query(state)
    assert state.run_query_soon() and state.query_job is not None
    host = object.__new__(base.Host)
    host.state, host._ending_since = state, None
    deadline = time.monotonic() + 60
    while not host.may_end():
        state.update(0.0)  # what the frame loop does between two may_end calls
        assert time.monotonic() < deadline
    assert state.query_job is None and state.results.rows


def test_a_method_switch_on_a_large_library_queries_on_a_thread_and_undoes(state, monkeypatch):
    """Switching the method re-runs the query; above ``BACKGROUND_QUERY_FRAMES`` on a thread, replacing
    a query still running for the old method. Undo brings back the old method's result; a script's
    next action sees the new result (``script.dispatch`` lets it land first)."""
    import threading

    from app.state import query

    walk_query(state)
    assert state.run_query() and state.session.method == DEFAULT_METHOD
    before = [(r.file, r.match) for r in state.results.rows]
    assert state.set_method("paper")
    paper = [(r.file, r.match) for r in state.results.rows]  # inline (a small library): the reference
    assert state.undo() and state.session.method == DEFAULT_METHOD
    monkeypatch.setattr(query, "BACKGROUND_QUERY_FRAMES", 0)
    gate, counted = threading.Event(), state.engine
    state.engine = lambda *a, **k: gate.wait(60) and counted(*a, **k)
    assert state.run_query_soon()
    old_job = state.query_job
    assert state.set_method("paper") and state.query_job is not old_job  # the old method's query replaced
    assert state.results.result is None
    gate.set()
    assert state.query_job.done.wait(60) and old_job.done.wait(60)
    state.update(0.0)
    assert state.query_job is None and [(r.file, r.match) for r in state.results.rows] == paper
    assert state.undo() and state.session.method == DEFAULT_METHOD
    assert [(r.file, r.match) for r in state.results.rows] == before  # the step holds the state before
    state.dispatch({"method": "paper"})
    assert state.query_job is None and [(r.file, r.match) for r in state.results.rows] == paper
