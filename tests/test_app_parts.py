"""Each part of the browser state built alone (no BrowserState, no GL): the message log, the library,
the playback, the results, the evaluation and the undo history, on the real core and the bundled sample.
(The query session alone: test_app_session.py.)"""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.state.evaluation import Evaluation
from app.state.library import Library
from app.state.messages import MessageLog
from app.state.playback import Playback
from app.state.results import Results
from app.state.session import QuerySession
from app.state.undo import QuerySnapshot, UndoHistory
from app_library import WALK, WALK_POSES, sample_library
from mocapsphere_core.query import Query, run_query


def opened(folder, log: MessageLog) -> Library:
    lib = Library(log, workers=1)
    assert lib.can_open(folder)
    lib.open(folder, {})
    t0 = time.time()
    while lib.poll() is None:
        assert time.time() - t0 < 120, "indexing never finished"
        lib.join(0.05)
    return lib


@pytest.fixture
def folder(tmp_path):
    return sample_library(tmp_path / "lib")


def test_the_message_log_is_a_list_of_messages_with_levels():
    log = MessageLog()
    log.info("a")
    log.warn("b\nc")
    log.error("d")
    assert [(m.level, m.text) for m in log] == [("info", "a"), ("warning", "b\\nc"), ("error", "d")]


def test_the_library_alone_indexes_lists_filters_and_loads(folder, tmp_path):
    log = MessageLog()
    lib = Library(log, workers=1)
    assert not lib.can_open(tmp_path / "missing") and log[-1].level == "error"
    lib = opened(folder, log)
    assert not lib.indexing and len(lib.entries()) == 12 and lib.data_dir == folder.resolve()
    assert any(m.text.startswith("indexed 12 motions") and "1 failed" in m.text for m in log)
    assert [p for p, _ in lib.failed_files()] == ["bad.bvh"]
    assert lib.find_entry(WALK) == 9 and lib.entry_at(folder / WALK) == 9 and lib.entry_at(tmp_path / WALK) is None
    assert lib.entry_label(9) == "walk" and lib.entry_name(9) == "walk_02_01.bvh"
    lib.filter_text = "walk"
    assert lib.filtered_entries() == [9, 10, 11]
    m = lib.load_motion(lib.entry_abs(9))
    assert m.positions.shape[0] == lib.entries()[9].frames == 344
    lib.forget()
    assert lib.index is None and lib.entries() == [] and lib.entry_label(0) is None and lib.filtered_entries() == []


def test_the_playback_alone_opens_clips_and_clamps_its_range(folder):
    log = MessageLog()
    pb = Playback(opened(folder, log), log)
    assert pb.open(9, frame=20) and pb.selected == 9 and pb.clock.frame == 20 and pb.selection is None
    assert pb.whole_clip() == (1, 343)  # frame 0 is the converter's T-pose
    pb.set_range(400, 5)
    assert pb.selection == (5, 343) and (pb.clock.range_start, pb.clock.range_end) == (5, 343)
    assert pb.features().shape == (344, 24)
    assert not pb.open(99) and log[-1].text == "no motion #99" and pb.selected == 9
    assert pb.open(11, segment=(10, 30)) and pb.clock.playing and pb.clock.frame == 10
    assert pb.open(9, selection=(40, 60)) and (pb.clock.range_start, pb.clock.range_end) == (40, 60)
    pb.forget()
    assert (pb.selected, pb.motion, pb.selection) == (None, None, None)


def test_the_results_and_the_evaluation_alone(folder):
    log = MessageLog()
    lib = opened(folder, log)
    res = Results(lib, log)
    ev = Evaluation(lib, res, log)
    assert res.rows_at(0.9, "paper") == [] and res.cover_labels(9, 0.9) is None and ev.scores(9) is None
    q = Query(clip=WALK, key_poses=[[f] for f in WALK_POSES], delta=0.9, method="paper")
    res.show(run_query(lib.index, q), 0.9, "paper")
    kinds = [r.match for r in res.rows]
    assert kinds == sorted(kinds, key=lambda k: k != "similar") and res.rows[0].file == WALK
    assert res.rows[0].label == "walk" and res.rows[0].entry == 9
    assert res.cover_labels(9, 0.9)[WALK_POSES[0]] == 1
    res.tiles = 2
    assert res.grid_pages() == -(-len(res.rows) // 2) and res.grid_rows() == [0, 1]
    res.refresh(0.01, "paper")
    assert [r.file for r in res.rows] == [WALK]
    res.refresh(0.9, "paper")
    assert ev.query_label(9) == "walk" and ev.relevant_files(9) == {WALK, "walk_03_02.bvh.gz", "walk_07_01.bvh.gz"}
    p, r, f = ev.scores(9)
    assert r == 1.0 and p == pytest.approx(3 / len(res.rows))
    ev.sweep(9, "paper")
    curve = ev.pr_curve
    assert curve is not None and set(curve) == {"delta", "precision", "recall", "f1"}
    i = int(np.argmin(np.abs(curve["delta"] - 0.9)))
    assert curve["recall"][i] == 1.0 and curve["precision"][i] == pytest.approx(p)  # the sweep agrees with the rows
    assert res.ranking_note() == "similar first, then ranked by score"
    q = Query(clip=WALK, key_poses=[[f] for f in WALK_POSES])  # the default method: its own ranking
    res.show(run_query(lib.index, q), run_query(lib.index, q).delta, q.method)
    assert res.ranking_note() == "ranked by verified cost (time-warped check)"
    res.result.any_order = True  # as a long window that does not repeat sets it
    assert res.ranking_note() == "ranked by verified cost (time-warped check); any order"
    res.clear()
    assert res.result is None and res.rows == [] and ev.scores(9) is None and res.ranking_note() == ""


def test_the_undo_history_alone_merges_a_drag_and_seals_after_a_run():
    h = UndoHistory(limit=3)
    snap = QuerySnapshot(QuerySession(), None, None)
    h.push("change delta", snap, merge="delta")
    h.push("change delta", snap, merge="delta")  # the same drag: one step
    assert len(h.undo) == 1
    h.seal()
    h.push("change delta", snap, merge="delta")
    assert len(h.undo) == 2
    for i in range(5):
        h.push(f"step {i}", snap)
    assert [s.label for s in h.undo] == ["step 2", "step 3", "step 4"] and h.undo_label() == "step 4"
