"""The browser's state layer and clocks against small fakes of the core: no GL, no files."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mocapsphere_core.methods import DEFAULT_METHOD
import pytest

from app.clock import PlaybackClock, SharedClock, loop_frame
from app.state import BrowserState, Core, cluster_key_poses, prf, suggest_delta_from_poses, suggest_key_poses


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


# -- fakes of the core ---------------------------------------------------------------------------


@dataclass
class FakeEntry:
    path: str
    frames: int
    frame_time: float
    label: str | None = None


@dataclass
class FakeIndex:
    entries: list
    features: np.ndarray
    starts: np.ndarray
    errors: list = field(default_factory=list)


@dataclass
class FakeMotion:
    positions: np.ndarray
    features: np.ndarray
    frame_time: float = 0.01
    first_frame: int = 0


@dataclass
class FakeMatch:
    file: str
    match: str
    score: float
    segments: list


class FakeResult:
    """Distances from each motion's frames to each pose, thresholded per delta."""

    def __init__(self, index, centres, delta=None):
        if delta is not None:  # robust: the result's mean radius, as RobustResult.delta
            self.delta = delta
        self.index = index
        self.dist = np.stack(
            [np.linalg.norm(index.features[:, None] - c[None], axis=2).min(axis=1) for c in centres], axis=1
        )

    def labels_for(self, e, delta):
        d = self.dist[self.index.starts[e] : self.index.starts[e + 1]]
        lab = np.argmin(d, axis=1) + 1
        lab[d.min(axis=1) > delta] = 0
        return lab.astype(np.int16)

    def at_delta(self, delta):
        out = []
        for e, ent in enumerate(self.index.entries):
            lab = self.labels_for(e, delta)
            seq = [int(v) for i, v in enumerate(lab) if v and (i == 0 or lab[i - 1] != v)]
            p = self.dist.shape[1]
            s = "".join(map(str, seq))
            if "".join(map(str, range(1, p + 1))) in s:
                out.append(FakeMatch(ent.path, "similar", 1.0, [(0, ent.frames - 1)]))
            elif len(seq) >= p - 1 and p > 1:
                out.append(FakeMatch(ent.path, "main_similar", 0.5, [(0, ent.frames - 1)]))
        return out[::-1]  # deliberately unsorted by kind: the state orders similar first

    def to_json(self, delta):
        return {"delta": delta, "results": [m.file for m in self.at_delta(delta)]}


FAKE_AUTO_RADIUS = 0.4


def make_fake_core(tmp_path: Path):
    rng = np.random.default_rng(0)
    feats, entries, motions = [], [], {}
    for i in range(5):
        n = 40
        f = np.zeros((n, 24), np.float32)
        if i < 3:  # three "walks": poses 0,1,2 in order
            for k in range(3):
                f[k * 13 : (k + 1) * 13 + (k == 2), k] = 1.0
        else:
            f[:] = rng.normal(0, 0.01, (n, 24))
            f[:, 5] = 1.0
        path = f"m{i}.bvh"
        (tmp_path / path).write_text("x")
        entries.append(FakeEntry(path, n, 0.01, "walk" if i < 3 else "other"))
        motions[str(tmp_path / path)] = FakeMotion(np.zeros((n, 3, 3)), f)
        feats.append(f)
    starts = np.cumsum([0] + [len(f) for f in feats])
    index = FakeIndex(entries, np.concatenate(feats), starts, errors=[("bad.bvh", "bad.bvh:3: no HIERARCHY")])
    calls = {"build": 0, "query": 0}

    def build_index(d, out, workers=None, progress=None):
        calls["build"] += 1
        for i in range(5):
            progress(i + 1, 5)
        return index

    def load_motion(path):
        if path not in motions:
            raise FileNotFoundError(path)
        return motions[path]

    @dataclass
    class Q:
        clip: str
        key_poses: list
        delta: float | None = None
        method: str = DEFAULT_METHOD
        frame_range: tuple | None = None
        radius_scale: float | None = None

    def run_query(idx, q, clip_features=None):
        calls["query"] += 1
        calls["last"] = q
        mean = None
        if q.method != "paper":  # fake automatic radii (the scale-slider methods): mean 0.4, times radius_scale
            mean = q.delta if q.delta is not None else FAKE_AUTO_RADIUS * (q.radius_scale or 1.0)
        return FakeResult(idx, [np.asarray(clip_features)[k] for k in q.key_poses], mean)

    def save_query(q, path):
        Path(path).write_text(json.dumps(dict(q.__dict__, frame_range=None)))

    def load_query(path):
        d = json.loads(Path(path).read_text())
        if "clip" not in d:
            raise ValueError("no clip")
        return Q(**d)

    core = Core(build_index, load_motion, run_query, Q, load_query, save_query)
    return core, calls


@pytest.fixture
def state(tmp_path):
    core, calls = make_fake_core(tmp_path)
    s = BrowserState(core, autosave_path=tmp_path / "cache" / "autosave.json")
    s.calls = calls
    s.open_library(tmp_path, wait=True)
    return s


def test_library_indexes_in_background_and_lists_errors(state):
    assert state.index is not None and not state.indexing
    assert state.progress == (5, 5)
    assert state.library_errors() == [("bad.bvh", "bad.bvh:3: no HIERARCHY")]
    state.filter_text = "walk"
    assert state.filtered_entries() == [0, 1, 2]
    state.filter_text = "m4"
    assert state.filtered_entries() == [4]


def test_unreadable_folder_is_a_message(state, tmp_path):
    state.open_library(tmp_path / "missing")
    assert state.messages[-1].level == "error" and "not a readable folder" in state.messages[-1].text
    assert state.index is not None  # nothing already built is lost


def test_mark_poses_run_query_and_live_delta(state):
    state.set_method("paper")  # paper: similar before main similar whatever the core's order
    assert state.select(0)
    state.set_selection(0, 39)
    for f in (5, 18, 31):
        state.seek(f)
        state.mark_new_pose()
    assert [kp.frames for kp in state.key_poses] == [[5], [18], [31]]
    assert state.key_frames() == [(5, 1), (18, 2), (31, 3)]
    state.set_delta(0.3)
    assert state.run_query()
    assert [r.file for r in state.rows if r.match == "similar"] == ["m0.bvh", "m1.bvh", "m2.bvh"][::-1] or \
        {r.file for r in state.rows if r.match == "similar"} == {"m0.bvh", "m1.bvh", "m2.bvh"}
    kinds = [r.match for r in state.rows]
    assert kinds == sorted(kinds, key=lambda k: k != "similar")
    assert state.evaluation() == (1.0, 1.0, 1.0)
    assert state.pr_curve is not None and len(state.pr_curve["delta"]) == 40
    lab = state.cover_labels(0)
    assert set(np.unique(lab)) <= {0, 1, 2, 3}
    # delta moves threshold only: no new distance computation
    q_before = state.calls["query"]
    state.set_delta(0.01)
    assert state.calls["query"] == q_before
    state.set_delta(0.3)
    assert len(state.rows) == 3


def test_pose_edit_actions(state):
    state.select(0)
    for f in (1, 2, 3):
        state.mark_new_pose(f)
    state.mark_example(0, 4)
    assert state.key_poses[0].frames == [1, 4]
    state.move_pose(2, 0)
    assert [kp.frames[0] for kp in state.key_poses] == [3, 1, 2]
    state.delete_pose(1)
    assert [kp.frames[0] for kp in state.key_poses] == [3, 2]
    state.delete_example(0, 0)
    assert len(state.key_poses) == 1
    state.jump_to_pose(0)
    assert state.clock.frame == 2


def test_suggest_poses_and_delta(state):
    assert state.set_method("paper")  # paper's rule; robust's is in test_robust_slider_scales_...
    state.select(1)
    state.set_selection(0, 39)
    frames = state.suggest_poses(3)
    assert len(frames) == 3
    d = state.suggest_delta()
    assert d == pytest.approx(0.5 * np.sqrt(2), abs=1e-3)
    state.run_query()
    d2 = state.suggest_delta()  # with labels: best F1 on the sweep
    assert d2 is not None and state.evaluation()[2] == 1.0


def test_save_load_export_and_autosave(state, tmp_path):
    state.select(0)
    for f in (5, 18, 31):
        state.mark_new_pose(f)
    state.set_delta(0.3)
    assert state.save_query(tmp_path / "q.json")
    state.autosave()
    assert json.loads(state.autosave_path.read_text())["key_poses"] == [[5], [18], [31]]
    state.clear_poses()
    assert state.load_query(tmp_path / "q.json")
    assert [kp.frames for kp in state.key_poses] == [[5], [18], [31]] and len(state.rows) == 3
    assert state.export_results(tmp_path / "r.csv") and state.export_results(tmp_path / "r.json")
    assert (tmp_path / "r.csv").read_text().count("\n") == 4
    (tmp_path / "bad.json").write_text("{not json")
    assert not state.load_query(tmp_path / "bad.json")
    assert state.messages[-1].level == "error"
    assert len(state.key_poses) == 3  # a malformed file keeps the current query


def test_autosave_restores_on_next_start(state, tmp_path):
    state.select(2)
    state.mark_new_pose(7)
    state.mark_new_pose(20)
    state.autosave()
    core, _ = make_fake_core(tmp_path)
    s2 = BrowserState(core, autosave_path=state.autosave_path)
    s2.open_library(tmp_path, wait=True)
    assert s2.selected == 2 and [kp.frames for kp in s2.key_poses] == [[7], [20]]


def test_grid_pages_and_open_result(state):
    state.select(0)
    for f in (5, 18, 31):
        state.mark_new_pose(f)
    state.set_delta(0.3)
    state.run_query()
    state.tiles = 2
    assert state.grid_pages() == 2 and state.grid_rows() == [0, 1]
    state.page(1)
    assert state.grid_rows() == [2]
    state.page(5)
    assert state.grid_page == 1
    state.open_result(1)
    assert state.selected == state.rows[1].entry and state.clock.playing


def test_scripted_actions_and_bad_action(state):
    state.dispatch({"select": "m1.bvh"})
    state.dispatch({"mark": 3})
    state.dispatch({"nonsense": 1})
    assert state.selected == 1 and state.key_poses[0].frames == [3]
    assert "unknown scripted action" in state.messages[-1].text


def test_selecting_while_indexing_opens_the_motion_when_ready(tmp_path):
    import time as _time

    core, _ = make_fake_core(tmp_path)
    slow = core.build_index

    def build(*a, **k):
        _time.sleep(0.2)
        return slow(*a, **k)

    core.build_index = build
    s = BrowserState(core, autosave_path=tmp_path / "a.json")
    s.open_library(tmp_path)
    assert s.indexing and s.index is None
    assert not s.select_path("m1.bvh")  # not yet: remembered
    s.wait_index()
    assert s.selected == 1 and s.motion is not None
    assert not any(m.level == "error" for m in s.messages)


def _three_poses(state):
    state.select(0)
    for f in (5, 18, 31):
        state.mark_new_pose(f)


def test_robust_is_the_default_and_the_slider_scales_the_automatic_radii(state, tmp_path):
    assert state.method == DEFAULT_METHOD and BrowserState(Core()).method == DEFAULT_METHOD
    _three_poses(state)
    state.set_delta(0.3)  # before a run: nothing to scale yet
    q = state.build_query()
    assert q.method == DEFAULT_METHOD and q.delta is None and q.radius_scale is None
    assert state.run_query()
    assert state.delta == pytest.approx(FAKE_AUTO_RADIUS)  # the slider starts where the engine put it
    assert state.calls["last"].delta is None and len(state.rows) == 3
    state.set_delta(0.8)
    assert state.radius_scale == pytest.approx(2.0) and state.build_query().radius_scale == pytest.approx(2.0)
    d = state.query_dict()
    assert d["method"] == DEFAULT_METHOD and d["radius_scale"] == pytest.approx(2.0) and "delta" not in d
    assert state.save_query(tmp_path / "q.json")
    saved = json.loads((tmp_path / "q.json").read_text())
    assert saved["method"] == DEFAULT_METHOD and saved["radius_scale"] == pytest.approx(2.0) and saved["delta"] is None
    assert state.run_query() and state.delta == pytest.approx(0.8)  # re-run keeps the scale
    assert state.suggest_delta() == pytest.approx(FAKE_AUTO_RADIUS)  # robust: back to the automatic radii
    assert state.radius_scale == 1.0 and "radius_scale" not in state.query_dict()


def test_changing_the_method_reruns_the_query(state):
    _three_poses(state)
    assert state.set_method("paper") and state.calls["query"] == 0  # no query ran yet: nothing to re-run
    assert state.set_method("robust")
    state.run_query()
    state.set_delta(0.6)
    n = state.calls["query"]
    assert state.set_method("paper")
    assert state.calls["query"] == n + 1 and state.calls["last"].method == "paper"
    assert state.delta == pytest.approx(0.5 * np.sqrt(2), abs=1e-3)  # paper's default from the poses
    assert state.calls["last"].delta == pytest.approx(state.delta) and state.rows
    assert state.query_dict()["delta"] == pytest.approx(state.delta) and "radius_scale" not in state.query_dict()
    state.set_delta(0.3)
    assert state.set_method("robust") and state.calls["query"] == n + 2
    assert state.calls["last"].radius_scale == pytest.approx(1.5) and state.delta == pytest.approx(0.6)
    assert state.set_method("paper") and state.delta == pytest.approx(0.3)  # paper's own delta back
    assert not state.set_method("dtw") and state.method == "paper"
    state.dispatch({"method": "robust"})
    assert state.method == "robust"


def test_query_files_and_autosave_without_method_are_robust(state, tmp_path):
    _three_poses(state)
    state.set_method("paper")
    (tmp_path / "plain.json").write_text(json.dumps({"clip": "m0.bvh", "key_poses": [[5], [18], [31]]}))
    assert state.load_query(tmp_path / "plain.json")
    assert state.method == DEFAULT_METHOD and state.calls["last"].delta is None
    (tmp_path / "scaled.json").write_text(json.dumps(
        {"clip": "m0.bvh", "key_poses": [[5], [18], [31]], "method": "robust", "radius_scale": 0.5}))
    assert state.load_query(tmp_path / "scaled.json")
    assert state.radius_scale == 0.5 and state.delta == pytest.approx(0.5 * FAKE_AUTO_RADIUS)
    (tmp_path / "fixed.json").write_text(json.dumps(
        {"clip": "m0.bvh", "key_poses": [[5], [18], [31]], "method": "robust", "delta": 0.7}))
    assert state.load_query(tmp_path / "fixed.json")  # robust with delta: every radius = delta
    assert state.calls["last"].delta == 0.7 and state.radius_scale == 1.0
    state.set_delta(0.9)
    assert state.query_dict()["delta"] == 0.9 and "radius_scale" not in state.query_dict()
    state.autosave_path.parent.mkdir(parents=True, exist_ok=True)
    state.autosave_path.write_text(json.dumps({"clip": "m2.bvh", "key_poses": [[7], [20]],
                                               "data_dir": str(tmp_path)}))
    core, _ = make_fake_core(tmp_path)
    s2 = BrowserState(core, autosave_path=state.autosave_path)
    s2.method = "paper"
    s2.open_library(tmp_path, wait=True)
    assert s2.selected == 2 and s2.method == DEFAULT_METHOD and s2.build_query().delta is None
