"""Browser start-up: the bundled sample on a first start, the last folder later, options remembered
per library; the sample itself (package data, labels, `mocapsphere sample`)."""

from __future__ import annotations

import csv
import gzip
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import synthetic as syn
from app.startup import motion_options, options_from_args, startup_library
from app.state.recent import remember_library
from mocapsphere_core.index import build_index
from mocapsphere_core.sample import copy_sample, sample_dir

ROOT = Path(__file__).resolve().parents[1]


def test_first_start_sample_then_last_folder_with_its_options(tmp_path, tmp_cache):
    folder, options, why = startup_library(None, {})
    assert folder == sample_dir() and options == {} and "first start" in why
    lib = tmp_path / "lib"
    lib.mkdir()
    given = options_from_args(SimpleNamespace(fps=60.0, fps_table=None, skeletons=None, asf=None))
    assert given == {"frame_time": pytest.approx(1 / 60)}
    folder, options, _ = startup_library(str(lib), given)
    remember_library(folder, options)
    state = json.loads((tmp_cache / "libraries.json").read_text())
    assert state["recent"] == [str(lib.resolve())]
    # a later start without arguments reopens it, with the remembered --fps
    folder, options, why = startup_library(None, {})
    assert folder == lib.resolve() and options == {"frame_time": pytest.approx(1 / 60)}
    assert why == "the library opened last"
    # ... and naming it again without flags keeps them too
    assert startup_library(str(lib), {})[1] == {"frame_time": pytest.approx(1 / 60)}
    lib.rmdir()
    folder, _, why = startup_library(None, {})
    assert folder == sample_dir() and "is gone" in why


def test_motion_options_per_file(tmp_path):
    table = syn.write_file(tmp_path / "fps.csv", "file,fps\nsub/a.bvh,60\n")
    opts = {"frame_time": 1 / 100, "fps_table": str(table)}
    assert motion_options(opts, tmp_path, tmp_path / "sub" / "a.bvh") == {"frame_time": pytest.approx(1 / 60)}
    assert motion_options(opts, tmp_path, tmp_path / "b.bvh") == {"frame_time": pytest.approx(1 / 100)}


def test_sample_is_small_labelled_and_indexes(tmp_path):
    folder = sample_dir()
    clips = sorted(folder.glob("*.bvh.gz"))
    assert len(clips) == 12 and sum(p.stat().st_size for p in clips) < 1.2 * 2**20
    rows = list(csv.DictReader(open(folder / "labels.csv", newline="", encoding="utf-8")))
    assert sorted(r["file"] for r in rows) == [p.name for p in clips]
    assert {r["label"] for r in rows} == {"walk", "run", "jump", "dribble", "dance", "climb"}
    readme = (folder / "README.md").read_text()
    assert "mocap.cs.cmu.edu" in readme and "NSF EIA-0196217" in readme
    for clip in clips:  # every file is real gzip-compressed BVH
        assert gzip.decompress(clip.read_bytes()).startswith(b"HIERARCHY")
    index = build_index(folder, tmp_path / "idx", workers=1)
    assert len(index.entries) == 12 and not index.errors
    assert {e.skeleton for e in index.entries} == {"cmu_cgspeed_mb"}
    assert not list(folder.glob("*.npy")) and not (folder / "manifest.json").exists()  # nothing written into it
    out = copy_sample(tmp_path / "copy")
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in folder.iterdir() if p.is_file())


def test_sample_cli(tmp_path):
    out = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "sample"], capture_output=True, text=True)
    assert out.returncode == 0 and Path(out.stdout.strip()) == sample_dir()
    out = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "sample", "--copy", str(tmp_path / "s")],
                         capture_output=True, text=True)
    assert out.returncode == 0 and (tmp_path / "s" / "walk_02_01.bvh.gz").is_file()


@pytest.mark.gl
def test_browser_first_start_opens_the_sample_and_queries_it(tmp_path, tmp_cache):
    """`mocapsphere-browser` with no folder, headless: the sample opens, a walk query finds walks."""
    script = syn.write_file(tmp_path / "s.json", json.dumps([
        {"select": "walk_02_01.bvh.gz"}, {"suggest_poses": 4}, {"run_query": None},
        {"export": str(tmp_path / "r.json")}, {"view": "grid"}]))
    env = {**__import__("os").environ, "MOCAPSPHERE_CACHE": str(tmp_cache)}
    out = subprocess.run([sys.executable, "-m", "app", "--headless", "--script", str(script), "--screenshot",
                          str(tmp_path / "shot.png"), "--frames", "10", "--no-restore"],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    results = {r["file"]: r["match"] for r in json.loads((tmp_path / "r.json").read_text())["results"]}
    assert results.get("walk_07_01.bvh.gz") == "similar" and "run_09_01.bvh.gz" not in results
    state = json.loads((tmp_cache / "libraries.json").read_text())
    assert state["recent"][0] == str(sample_dir().resolve())
    from PIL import Image
    img = np.asarray(Image.open(tmp_path / "shot.png").convert("RGB")).astype(int)
    centre = img[60:540, 310:910]
    assert (np.abs(centre - [31, 100, 170]).sum(-1) < 120).sum() > 500  # blue figures in the 3D view


@pytest.mark.gl
def test_a_query_file_given_with_a_script_runs_before_it_and_answers_like_the_cli(tmp_path, tmp_cache):
    """`--query Q.json --script S.json`: the query is loaded and run first (the script's export reads its
    result; it ran after the script before), and a query file without ``frame_range`` gives the rows
    `mocapsphere query` gives for it (no range made up around its poses)."""
    lib = tmp_path / "lib"
    out = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "sample", "--copy", str(lib)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    q = syn.write_file(lib / "walk.json", json.dumps({"clip": "walk_02_01.bvh.gz",
                                                      "key_poses": [[141], [173], [206], [238]]}))
    cli_cmd = [sys.executable, "-m", "mocapsphere_core.cli"]
    out = subprocess.run(cli_cmd + ["index", str(lib), "--out", str(tmp_path / "idx"), "--quiet"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    out = subprocess.run(cli_cmd + ["query", str(tmp_path / "idx"), str(q), "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    cli = [(r["file"], r["match"], r["segments"]) for r in json.loads(out.stdout)["results"]]
    script = syn.write_file(tmp_path / "s.json", json.dumps([{"export": str(tmp_path / "r.json")}]))
    env = {**__import__("os").environ, "MOCAPSPHERE_CACHE": str(tmp_cache)}
    out = subprocess.run([sys.executable, "-m", "app", str(lib), "--headless", "--query", str(q), "--script",
                          str(script), "--frames", "1", "--no-restore"],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    app = [(r["file"], r["match"], r["segments"]) for r in json.loads((tmp_path / "r.json").read_text())["results"]]
    assert app == cli and len(app) >= 3


@pytest.mark.gl
def test_headless_browser_autosaves_on_quit_and_the_next_start_restores_it(tmp_path, tmp_cache):
    """Key poses marked just before a headless run ends (inside the periodic autosave's interval) are in
    the autosave the host writes as it closes, and a second process starts with them."""
    env = {**__import__("os").environ, "MOCAPSPHERE_CACHE": str(tmp_cache)}
    mark = syn.write_file(tmp_path / "mark.json", json.dumps([
        {"select": "walk_02_01.bvh.gz"}, {"frames": 2}, {"suggest_poses": 4}]))
    out = subprocess.run([sys.executable, "-m", "app", "--headless", "--script", str(mark), "--frames", "1",
                          "--no-restore"], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    saved = json.loads((tmp_cache / "autosave-query.json").read_text())
    assert saved["clip"].endswith("walk_02_01.bvh.gz") and len(saved["key_poses"]) == 4
    save = syn.write_file(tmp_path / "save.json", json.dumps([{"save_query": str(tmp_path / "q.json")}]))
    out = subprocess.run([sys.executable, "-m", "app", "--headless", "--script", str(save), "--frames", "1"],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    restored = json.loads((tmp_path / "q.json").read_text())
    assert restored["clip"] == saved["clip"] and restored["key_poses"] == saved["key_poses"]


@pytest.mark.gl
@pytest.mark.shared_data
def test_a_headless_screenshot_waits_for_the_grid_tiles_to_load(tmp_path, tmp_cache, cmu_dir):
    """`--frames 1 --screenshot` right after a query: the run ends only when the retrieved motions
    have loaded (bounded by ``SETTLE_S``), so each of the grid's nine tiles shows a figure, not
    "loading..." (eight of nine did before)."""
    script = syn.write_file(tmp_path / "s.json", json.dumps([
        {"select": "bvh/07_01.bvh"}, {"suggest_poses": 4}, {"run_query": None}, {"view": "grid"}]))
    env = {**__import__("os").environ, "MOCAPSPHERE_CACHE": str(tmp_cache)}
    out = subprocess.run([sys.executable, "-m", "app", str(cmu_dir), "--headless", "--no-restore", "--script",
                          str(script), "--screenshot", str(tmp_path / "shot.png"), "--frames", "1"],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    from PIL import Image
    img = np.asarray(Image.open(tmp_path / "shot.png").convert("RGB")).astype(int)
    grid = img[50:555, 305:915]  # the viewport of the 1280x800 layout: a 3 x 3 grid of tiles
    h, w = grid.shape[0] // 3, grid.shape[1] // 3
    figures = [int((np.abs(grid[r * h:(r + 1) * h, c * w:(c + 1) * w] - [31, 100, 170]).sum(-1) < 120).sum())
               for r in range(3) for c in range(3)]
    assert min(figures) > 50, figures  # a dark-blue figure in every tile


@pytest.mark.gl
@pytest.mark.shared_data
def test_quitting_while_a_folder_indexes_remembers_it_and_leaves_no_temporary(tmp_path, tmp_cache, cmu_dir):
    """A headless run that ends after one frame quits while CMU indexes (1-2 s of work, the frame at
    ~0.7 s): the build is cancelled (nothing half-written: before, ``features-*.npy.tmp`` stayed in the
    index folder), the folder is remembered all the same, and the next start without DATA_DIR opens it."""
    env = {**__import__("os").environ, "MOCAPSPHERE_CACHE": str(tmp_cache)}
    out = subprocess.run([sys.executable, "-m", "app", str(cmu_dir), "--headless", "--no-restore", "--frames", "1"],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert out.returncode == 0 and "Traceback" not in out.stderr, out.stderr[-2000:]
    assert json.loads((tmp_cache / "libraries.json").read_text())["recent"] == [str(cmu_dir.resolve())]
    assert not [p for p in tmp_cache.rglob("*") if ".tmp" in p.name]
    (folder,) = (tmp_cache / "indexes").iterdir()
    names = {p.name for p in folder.iterdir()}
    assert names == {"MOCAPSPHERE-INDEX", "index.lock"} or "manifest.json" in names  # cancelled, or done
    script = syn.write_file(tmp_path / "s.json", json.dumps([
        {"select": "bvh/07_01.bvh"}, {"mark": 10}, {"save_query": str(tmp_path / "q.json")}]))
    out = subprocess.run([sys.executable, "-m", "app", "--headless", "--no-restore", "--script", str(script),
                          "--frames", "1"], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads((tmp_path / "q.json").read_text())["clip"] == "bvh/07_01.bvh"  # CMU was opened again
