"""Headless panel tests: the browser's ImGui UI rendered through EGL into an offscreen framebuffer,
driven by simulated mouse and keyboard input, on the CMU sample; results checked against the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from mocapsphere_core.methods import DEFAULT_METHOD
import pytest

CMU = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "cmu"
pytestmark = [pytest.mark.gl, pytest.mark.shared_data,
              pytest.mark.skipif(not (CMU / "bvh").is_dir(), reason="CMU sample not present")]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    d = tmp_path_factory.mktemp("cache")
    old = os.environ.get("MOCAPSPHERE_CACHE")
    os.environ["MOCAPSPHERE_CACHE"] = str(d)
    yield d
    if old is None:
        os.environ.pop("MOCAPSPHERE_CACHE", None)
    else:
        os.environ["MOCAPSPHERE_CACHE"] = old


@pytest.fixture(scope="module")
def browser(cache):
    from app.state import BrowserState
    from app.window import HeadlessBrowser

    state = BrowserState(autosave_path=cache / "autosave.json", workers=2)
    host = HeadlessBrowser(state, (1280, 800))
    host.frame()
    state.open_library(CMU)
    frames = 0
    while state.library.indexing and frames < 3000:  # the UI keeps drawing while the index builds
        host.frame()
        frames += 1
    assert state.library.index is not None and len(state.library.index.entries) == 71
    yield host
    host.close()


@pytest.fixture
def queried(browser, tmp_path):
    """The browser with a query result: the one the first test builds by hand (07_01, frames 1-140, four
    poses), loaded from a query file when that test did not run first (``-k``, a different order)."""
    state = browser.state
    if state.results.result is None:
        q = tmp_path / "walk.json"
        q.write_text(json.dumps({"clip": "bvh/07_01.bvh", "key_poses": [[26], [68], [88], [129]],
                                 "frame_range": [1, 140]}))
        assert state.load_query(q)
        browser.frame()
    assert state.results.result is not None and state.results.rows
    return browser


def _frame_x(host, frame):
    x, y, w, h = host.ui.hits["timeline"]
    n = host.state.playback.clock.frames - 1
    return x + w * frame / n, y + h / 2


def test_open_select_scrub_mark_and_query_matches_cli(browser, cache, tmp_path):
    from imgui_bundle import imgui

    host, state = browser, browser.state
    # filter the library by typing, then click the motion
    host.click(*host.ui.hit_center("filter"))
    imgui.get_io().add_input_characters_utf8("07_01")
    host.frame()
    host.frame()
    assert state.library.filtered_entries() == [state.library.find_entry("bvh/07_01.bvh")]
    host.click(*host.ui.hit_center("viewport"))  # leave the text box so shortcuts reach the browser
    row = f"library_row_{state.library.find_entry('bvh/07_01.bvh')}"
    x, y, _w, h = host.ui.hits[row]
    host.click(x + 20, y + h / 2)  # on the name (the row's centre may be a column's resize border)
    assert state.playback.selected == state.library.find_entry("bvh/07_01.bvh") and state.playback.motion is not None

    # shift+drag on the timeline selects the query clip range
    io = imgui.get_io()
    io.add_key_event(imgui.Key.mod_shift, True)
    host.drag(*_frame_x(host, 1), *_frame_x(host, 140))
    io.add_key_event(imgui.Key.mod_shift, False)
    host.frame()
    a, b = state.playback.selection
    assert abs(a - 1) <= 1 and abs(b - 140) <= 1

    # scrub to four frames and mark each with K
    wanted = [26, 68, 88, 129]
    for f in wanted:
        host.drag(*_frame_x(host, f - 20), *_frame_x(host, f))
        assert abs(state.playback.clock.frame - f) <= 1
        host.key(imgui.Key.k)
    assert len(state.session.key_poses) == 4
    marked = [kp.frames[0] for kp in state.session.key_poses]
    assert all(abs(m - f) <= 1 for m, f in zip(marked, wanted))

    # a thumbnail per pose is on screen: the key-poses panel is not blank
    img = host.image()
    assert img.std() > 10

    # the default's slider is the scale of the automatic radii: move it before the first run
    from app.panels.results import RANGES

    assert state.session.method == DEFAULT_METHOD  # the default, as in the CLI
    assert state.session.threshold_kind() == "scale"
    x, y, w, h = host.ui.hits["delta"]
    host.drag(x + w * 0.5, y + h / 2, x + w * 0.62, y + h / 2)
    scale = state.session.radius_scale
    assert RANGES["scale"][0] < scale < RANGES["scale"][1] and scale != 1.0
    assert state.session.threshold_value() == scale
    host.click(*host.ui.hit_center("run_query"))
    assert state.results.result is not None and state.results.rows
    assert state.session.threshold_value() == pytest.approx(scale)  # the same value after the run (it was 0.6 -> 2.5)
    host.frame()
    assert host.ui.view_mode == "grid"  # a new result shows the retrieved motions side by side
    radii = state.results.pose_radii(state.session.delta)
    assert len(radii) == 4 and np.mean(radii) == pytest.approx(state.session.delta)  # the radii it scales

    # live threshold: the slider thresholds the kept distances, no new query runs
    result, mean = state.results.result, state.session.delta
    host.drag(*_delta_xy(host, scale), *_delta_xy(host, scale * 0.85))
    assert state.results.result is result and 0.7 * mean < state.session.delta < mean
    assert state.session.radius_scale == pytest.approx(state.session.threshold_value())
    assert state.session.radius_scale < scale
    assert state.results.last_delta_ms < 50

    # the panel's results agree with `mocapsphere query` for the same query JSON
    q = tmp_path / "q.json"
    assert state.save_query(q)
    saved = json.loads(q.read_text())
    assert saved["key_poses"] == [[m] for m in marked] and saved["clip"] == "bvh/07_01.bvh"
    out = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "query", str(state.library.index.path), str(q),
                          "--json"],
                         capture_output=True, text=True, env=dict(os.environ), timeout=300)
    assert out.returncode == 0, out.stderr
    cli = json.loads(out.stdout)
    assert saved["method"] == DEFAULT_METHOD and "delta" not in saved
    assert saved["radius_scale"] == pytest.approx(state.session.radius_scale)
    _assert_matches_cli(state, q, cli)

    # open a result: the clip view shows it looping its matched segment
    host.ui.view_mode = "clip"
    host.frame()
    r = min(1, len(state.results.rows) - 1)
    assert f"result_row_{r}" in host.ui.hits, (len(state.results.rows), state.session.delta, sorted(host.ui.hits))
    host.click(*host.ui.hit_center(f"result_row_{r}"))
    row = state.results.rows[r]
    assert state.playback.selected == row.entry and state.playback.clock.range_start == row.segment[0]
    assert state.playback.clock.playing


def _delta_xy(host, d):
    """Screen point of threshold value ``d`` (delta or radius scale) on the logarithmic slider."""
    from app.panels.results import RANGES

    x, y, w, h = host.ui.hits["delta"]
    lo, hi = RANGES[host.state.session.threshold_kind()]
    return x + w * float(np.log(d / lo) / np.log(hi / lo)), y + h / 2


def _assert_matches_cli(state, q, cli=None):
    if cli is None:
        out = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "query", str(state.library.index.path),
                              str(q), "--json"], capture_output=True, text=True, env=dict(os.environ), timeout=300)
        assert out.returncode == 0, out.stderr
        cli = json.loads(out.stdout)
    assert cli["delta"] == pytest.approx(state.session.delta)
    shown = [(r.file, r.match, [list(s) for s in r.segments]) for r in state.results.rows]
    assert shown == [(r["file"], r["match"], r["segments"]) for r in cli["results"]]
    assert len(shown) > 0


def test_paper_method_from_the_combo_matches_cli(queried, tmp_path):
    host, state = queried, queried.state
    assert state.session.method == DEFAULT_METHOD and state.results.result is not None
    scale = state.session.radius_scale
    host.frame()
    assert "method" in host.ui.hits
    assert state.set_method("paper")  # what the combo calls; a query ran, so it runs again
    host.frame()
    assert state.session.method == "paper" and state.results.result.method == "paper" and state.results.rows
    d0 = state.session.delta
    host.drag(*_delta_xy(host, d0), *_delta_xy(host, d0 * 1.1))  # the slider is paper's delta now
    assert d0 < state.session.delta < 1.3 * d0
    assert state.results.result is not None
    q = tmp_path / "paper.json"
    assert state.save_query(q)
    saved = json.loads(q.read_text())
    assert saved["method"] == "paper" and saved["delta"] == state.session.delta and "radius_scale" not in saved
    _assert_matches_cli(state, q)
    # back to the default: runs again with the scale the slider had
    assert state.set_method(DEFAULT_METHOD)
    host.frame()
    assert state.session.radius_scale == scale and state.results.result.method == DEFAULT_METHOD and state.results.rows
    assert state.save_query(q)
    _assert_matches_cli(state, q)


def test_grid_plays_results_on_one_clock(queried):
    host, state = queried, queried.state
    assert state.results.rows
    host.ui.view_mode = "grid"
    for _ in range(30):  # let the loader thread fill the tiles
        host.frame(1 / 60)
        if not state.library.motions.busy():
            break
    host.frame()
    img = host.image()
    x, y, w, h = (int(v) for v in host.ui.hits["viewport"])
    tile = img[y + 30:y + h // 3, x + 10:x + w // 3 - 10]
    # a light viewport background with a dark-blue figure in it
    assert tile.mean() > 150
    assert (np.abs(tile.astype(int) - [31, 100, 170]).sum(-1) < 120).sum() > 50
    t0 = state.results.grid_clock.time
    host.frame(0.1)
    assert state.results.grid_clock.time == pytest.approx(t0 + 0.1)


def test_keyboard_play_step_and_errors_never_crash(queried, tmp_path):
    from imgui_bundle import imgui

    host, state = queried, queried.state
    state.playback.clock.playing = False
    f = state.playback.clock.frame
    host.key(imgui.Key.right_arrow)
    assert state.playback.clock.frame == f + 1
    host.key(imgui.Key.left_arrow)
    assert state.playback.clock.frame == f
    host.key(imgui.Key.space)
    assert state.playback.clock.playing
    host.key(imgui.Key.space)
    assert not state.playback.clock.playing
    bad = tmp_path / "bad.json"
    bad.write_text('{"clip": "bvh/07_01.bvh", "key_poses": [[1], "x"]}')
    n = len(state.session.key_poses)
    assert not state.load_query(bad)
    host.frame()
    assert state.messages[-1].level == "error" and "bad.json" in state.messages[-1].text
    assert len(state.session.key_poses) == n
    state.open_library(tmp_path / "nope")
    host.frame()
    assert "not a readable folder" in state.messages[-1].text


def test_contact_sheet_screenshot_and_exports_from_the_ui(queried, tmp_path):
    host, state = queried, queried.state
    assert state.results.rows
    host.ui.request_contact_sheet = str(tmp_path / "sheet.png")
    host.ui.request_screenshot = str(tmp_path / "shot.png")
    host.frame()
    assert state.messages[-1].text.startswith("rendering the contact sheet of")  # one frame says so first
    host.frame()
    assert "contact sheet saved to" in state.messages[-1].text and f"({len(state.results.rows)} results)" in \
        state.messages[-1].text
    from PIL import Image

    sheet = np.asarray(Image.open(tmp_path / "sheet.png").convert("RGB")).astype(int)
    assert sheet.shape[1] == 4 * 300 and sheet.std() > 10
    shot = np.asarray(Image.open(tmp_path / "shot.png").convert("RGB"))
    assert shot.shape == (800, 1280, 3) and shot.std() > 10
    assert state.export_results(tmp_path / "r.json") and state.export_results(tmp_path / "r.csv")
    assert json.loads((tmp_path / "r.json").read_text())["results"][0]["file"] == state.results.rows[0].file
    assert (tmp_path / "r.csv").read_text().splitlines()[0].startswith("rank,file,match")


def test_a_bad_file_is_listed_with_its_error_and_the_rest_loads(browser, tmp_path):
    import synthetic

    host, state = browser, browser.state
    root = synthetic.humanoid("cmu_cgspeed_mb")
    synthetic.write_file(tmp_path / "good.bvh", synthetic.write_bvh(root, synthetic.tpose_motion(root, 40)))
    synthetic.write_file(tmp_path / "broken.bvh", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    state.open_library(tmp_path)
    for _ in range(600):
        host.frame()
        if not state.library.indexing:
            break
    assert [e.path for e in state.library.index.entries] == ["good.bvh"]
    errors = state.library.failed_files()
    assert len(errors) == 1 and errors[0][0] == "broken.bvh" and "broken.bvh" in errors[0][1]
    assert state.select(0)
    host.frame()
    assert host.image().std() > 10
    state.open_library(CMU, wait=True)  # leave the module's browser as it was
    host.frame()


def _until_text_box(host, frames: int = 10) -> None:
    """Frames until the prompt's path box has the keyboard (the modal opens, then takes focus)."""
    from imgui_bundle import imgui

    for _ in range(frames):
        host.frame()
        if imgui.get_io().want_text_input:
            return
    raise AssertionError("the path prompt never took the keyboard")


def test_path_prompt_saves_and_loads_a_query(browser, tmp_path):
    from imgui_bundle import imgui

    host, state = browser, browser.state
    if not state.session.key_poses:
        state.dispatch({"select": "bvh/07_01.bvh"})
        state.mark_new_pose(30)
    path = tmp_path / "from-prompt.json"
    host.ui.prompt("Save query", str(path), state.save_query)
    _until_text_box(host)
    host.key(imgui.Key.enter)  # the path box has the focus: Enter confirms
    host.frame()
    assert path.exists(), ([m.text for m in state.messages[-3:]], host.ui.dialogs.prompt_state)
    assert json.loads(path.read_text())["clip"] == state.session.query_clip
    bad = tmp_path / "broken.json"
    bad.write_text("{")
    host.ui.prompt("Load query", str(bad), state.load_query)
    _until_text_box(host)
    host.key(imgui.Key.enter)
    host.frame()
    assert state.messages[-1].level == "error" and "malformed JSON" in state.messages[-1].text


def test_example_query_without_delta_matches_the_cli(browser):
    host, state = browser, browser.state
    q = Path(__file__).resolve().parents[1] / "examples" / "cmu" / "run.json"
    if not q.is_file():
        pytest.skip("examples/cmu/run.json not present")
    assert state.load_query(q)
    host.frame()
    out = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "query", str(state.library.index.path), str(q),
                          "--json"], capture_output=True, text=True, env=dict(os.environ), timeout=300)
    assert out.returncode == 0, out.stderr
    cli = json.loads(out.stdout)
    assert state.session.delta == pytest.approx(cli["delta"])  # the schema's default delta, from the poses
    assert [(r.file, r.match) for r in state.results.rows] == [(r["file"], r["match"]) for r in cli["results"]]


def test_keyboard_help_window_opens_without_errors(browser):
    """F1's shortcut list is drawn centred in the window; drawing it raises nothing."""
    host = browser
    host.ui.show_help = True
    host.frame()
    host.frame()
    assert host.ui.show_help
    host.ui.show_help = False
    host.frame()
