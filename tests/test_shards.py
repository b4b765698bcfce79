"""Sharded indexes without Ray: assignment, incremental builds, atomic writes, checksums, splitting,
loading in one process, and the single-process path never importing Ray."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mocapsphere_core.cli import main
from mocapsphere_core.distributed import shards as shards_mod
from mocapsphere_core.distributed.shards import (CATALOGUE, assign_shards, build_sharded_index, is_sharded,
                                                 load_catalogue, load_sharded, split_index)
from mocapsphere_core.errors import MocapError
from mocapsphere_core.index import build_index
from mocapsphere_core.methods import METHODS
from mocapsphere_core.query import load_query, run_query

REPO = Path(__file__).resolve().parents[1]
WALK = REPO / "examples" / "cmu" / "walk.json"


def test_assign_shards_known_answer():
    frames = {"a": 5, "b": 5, "c": 12, "d": 1, "e": 4}
    assert assign_shards(frames, {}, 10, []) == {"s00000": ["a", "b"], "s00001": ["c"], "s00002": ["d", "e"]}
    # Files keep their shard; a new file tops up the last shard, then opens a new one; names go on.
    previous = {"a": "s00000", "b": "s00000", "c": "s00001"}
    got = assign_shards({"a": 5, "b": 5, "c": 6, "x": 3, "y": 2}, previous, 10, ["s00000", "s00001", "s00002"])
    assert got == {"s00000": ["a", "b"], "s00001": ["c", "x"], "s00003": ["y"]}
    with pytest.raises(MocapError, match="positive"):
        assign_shards(frames, {}, 0, [])


@pytest.fixture
def small_library(tmp_path, cmu_files):
    """Eight real CMU clips: seven symlinked, one copied (so the tests can change it)."""
    lib = tmp_path / "lib"
    (lib / "bvh").mkdir(parents=True)
    chosen = [f for f in cmu_files if f.name.startswith(("02_", "07_", "09_"))][:8]
    for f in chosen[:-1]:
        (lib / "bvh" / f.name).symlink_to(f)
    shutil.copy2(chosen[-1], lib / "bvh" / chosen[-1].name)
    return lib, chosen


class _CountingEngine(shards_mod.LocalEngine):
    """The local engine, recording which files each run reads and which shards it writes."""

    def __init__(self, calls, written=None):
        super().__init__(workers=1)
        self.calls, self.written = calls, written if written is not None else []

    def extract(self, tasks, progress, done, total):
        self.calls.append(sorted(rel for _, rel, _ in tasks))
        return super().extract(tasks, progress, done, total)

    def write_shards(self, jobs):
        self.written.append(sorted(job[1] for job in jobs))
        return super().write_shards(jobs)


def _query_json(index, path=WALK, method=None):
    q = load_query(path)
    if method is not None:
        q.method = method
    return json.dumps(run_query(index, q).to_json())


def test_sharded_build_equals_single_process(tmp_path, small_library):
    lib, chosen = small_library
    single = build_index(lib, tmp_path / "single", workers=1)
    catalogue = build_sharded_index(lib, tmp_path / "sharded", shard_frames=3000, workers=1)
    assert len(catalogue.shards) >= 3 and catalogue.motions == len(chosen)
    assert all(s.frames <= 3000 or s.motions == 1 for s in catalogue.shards)
    together = load_sharded(tmp_path / "sharded")
    assert [e.path for e in together.entries] == [e.path for e in single.entries]
    assert np.array_equal(together.features, single.features)
    for method in sorted(METHODS):  # every registered method: the paper's and the default included
        assert _query_json(together, method=method) == _query_json(single, method=method)


def test_incremental_rereads_only_the_changed_file_and_rewrites_its_shard(tmp_path, small_library):
    lib, chosen = small_library
    out = tmp_path / "sharded"
    calls, written = [], []
    first = build_sharded_index(lib, out, shard_frames=3000, engine=_CountingEngine(calls, written))
    assert calls == [sorted(f"bvh/{f.name}" for f in chosen)]
    again = build_sharded_index(lib, out, shard_frames=3000, engine=_CountingEngine(calls, written))
    assert calls[-1] == [] and written[-1] == [] and again.shards == first.shards  # nothing read or written

    changed = f"bvh/{chosen[-1].name}"
    stat = (lib / changed).stat()
    os.utime(lib / changed, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    third = build_sharded_index(lib, out, shard_frames=3000, engine=_CountingEngine(calls, written))
    assert calls[-1] == [changed]
    owner = next(s.name for s in third.shards
                 if changed in [e.path for e in shards_mod.load_shard(third, s).entries])
    assert written[-1] == [owner]
    for old, new in zip(first.shards, third.shards):
        assert (old.folder == new.folder) == (old.name != owner), old.name
    # Only the folders the catalogue names remain (the replaced shard's old folder is gone).
    assert sorted(p.name for p in (out / "shards").iterdir()) == sorted(Path(s.folder).name for s in third.shards)

    (lib / "bvh" / chosen[0].name).unlink()  # a deleted file drops out of its shard
    fourth = build_sharded_index(lib, out, shard_frames=3000, engine=_CountingEngine(calls, written))
    assert calls[-1] == [] and fourth.motions == len(chosen) - 1
    assert [e.path for e in load_sharded(out).entries] == sorted(f"bvh/{f.name}" for f in chosen[1:])


def test_a_file_hashed_unchanged_gets_its_status_recorded_by_rewriting_its_shard(tmp_path, small_library,
                                                                                   monkeypatch):
    """The reuse test of ``file_identity`` in a sharded index: a chmod moves a file's ctime, so the next
    run hashes it (not parsed: the same bytes) and writes its shard again with the new status (from the
    arrays the shard holds); the run after that hashes nothing and writes nothing."""
    from mocapsphere_core import file_identity

    lib, chosen = small_library
    out = tmp_path / "sharded"
    monkeypatch.setattr(file_identity, "RACY_NS", 0)  # no wait for the margin in a test
    hashed = []
    real = file_identity.sha1_file
    monkeypatch.setattr(file_identity, "sha1_file", lambda p: hashed.append(p.name) or real(p))
    calls, written = [], []
    first = build_sharded_index(lib, out, shard_frames=3000, engine=_CountingEngine(calls, written))
    build_sharded_index(lib, out, shard_frames=3000, engine=_CountingEngine(calls, written))
    assert hashed == [] and calls[-1] == [] and written[-1] == []  # status trusted: nothing hashed
    copied = lib / "bvh" / chosen[-1].name
    os.chmod(copied, 0o600)
    second = build_sharded_index(lib, out, shard_frames=3000, engine=_CountingEngine(calls, written))
    owner = next(s.name for s in second.shards
                 if copied.name in [Path(e.path).name for e in shards_mod.load_shard(second, s).entries])
    assert hashed == [copied.name] and calls[-1] == [] and written[-1] == [owner]
    entry = next(e for e in load_sharded(out).entries if e.path.endswith(copied.name))
    assert entry.ctime_ns == copied.stat().st_ctime_ns
    assert [s.name for s in second.shards] == [s.name for s in first.shards]
    hashed.clear()
    build_sharded_index(lib, out, shard_frames=3000, engine=_CountingEngine(calls, written))
    assert hashed == [] and calls[-1] == [] and written[-1] == []


def test_crash_before_the_catalogue_leaves_the_previous_index(tmp_path, small_library, monkeypatch):
    lib, chosen = small_library
    out = tmp_path / "sharded"
    build_sharded_index(lib, out, shard_frames=3000, workers=1)
    before = (out / CATALOGUE).read_bytes()
    changed = lib / "bvh" / chosen[-1].name
    stat = changed.stat()
    os.utime(changed, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))

    def crash(*args, **kwargs):
        raise KeyboardInterrupt("killed between the shards and the catalogue")
    monkeypatch.setattr(shards_mod, "write_catalogue", crash)
    with pytest.raises(KeyboardInterrupt):
        build_sharded_index(lib, out, shard_frames=3000, workers=1)
    assert (out / CATALOGUE).read_bytes() == before
    assert load_sharded(out).total_frames == sum(s.frames for s in load_catalogue(out).shards)
    monkeypatch.undo()
    build_sharded_index(lib, out, shard_frames=3000, workers=1)  # the next run cleans the orphan up
    named = {Path(s.folder).name for s in load_catalogue(out).shards}
    assert {p.name for p in (out / "shards").iterdir()} == named


def test_damaged_shard_is_reported_by_name(tmp_path, small_library):
    lib, _ = small_library
    out = tmp_path / "sharded"
    catalogue = build_sharded_index(lib, out, shard_frames=3000, workers=1)
    victim = catalogue.shards[1]
    manifest = out / victim.folder / "manifest.json"
    manifest.write_bytes(manifest.read_bytes().replace(b'"frames": ', b'"frames":  ', 1))
    with pytest.raises(MocapError, match=f"shard {victim.name}: checksum mismatch"):
        load_sharded(out)
    # A matrix damaged behind an intact manifest is named too.
    catalogue = build_sharded_index(lib, out, shard_frames=3000, workers=1)  # rebuilds the bad shard
    victim = catalogue.shards[0]
    matrix = next((out / victim.folder).glob("features-*.npy"))  # index format v2: one file per array
    data = bytearray(matrix.read_bytes())
    data[-5] ^= 0xFF
    matrix.write_bytes(bytes(data))
    with pytest.raises(MocapError, match=f"shard {victim.name}: frame array 'features' checksum mismatch"):
        load_sharded(out)


def test_split_then_query_in_one_process_via_cli(tmp_path, small_library, capsys):
    lib, chosen = small_library
    assert main(["index", str(lib), "--out", str(tmp_path / "single"), "--workers", "1", "--quiet"]) == 0
    assert main(["shard", str(tmp_path / "single"), "--shard-frames", "2500", "--out", str(tmp_path / "sh")]) == 0
    assert is_sharded(tmp_path / "sh") and len(load_catalogue(tmp_path / "sh").shards) >= 3
    capsys.readouterr()
    outputs = []
    for index in ("single", "sh"):
        assert main(["query", str(tmp_path / index), str(WALK), "--json"]) == 0
        outputs.append(capsys.readouterr().out)
    assert outputs[0] == outputs[1] and json.loads(outputs[0])["results"]
    calls, written = [], []  # indexing the library into the split index continues it: nothing read
    before = load_catalogue(tmp_path / "sh").shards
    again = build_sharded_index(lib, tmp_path / "sh", shard_frames=2500, engine=_CountingEngine(calls, written))
    assert calls == [[]] and written == [[]] and again.shards == before
    with pytest.raises(MocapError, match="folder of its own"):
        split_index(tmp_path / "single", tmp_path / "single")


def test_single_process_path_never_imports_ray_and_ray_engine_says_how_to_install(tmp_path, small_library):
    lib, _ = small_library
    script = f"""
import sys
from mocapsphere_core.cli import main
assert main(["index", {str(lib)!r}, "--out", {str(tmp_path / 'i')!r}, "--workers", "1", "--quiet"]) == 0
assert main(["index", {str(lib)!r}, "--out", {str(tmp_path / 's')!r}, "--shard-frames", "3000", "--quiet"]) == 0
assert main(["query", {str(tmp_path / 's')!r}, {str(WALK)!r}, "--json"]) == 0
assert "ray" not in sys.modules, "the single-process path imported ray"
sys.modules["ray"] = None  # as if Ray were not installed
sys.exit(main(["query", {str(tmp_path / 's')!r}, {str(WALK)!r}, "--engine", "ray"]))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("mocapsphere:")]
    assert errors == ["mocapsphere: the Ray engine needs Ray: pip install 'mocapsphere[ray]'"], proc.stderr


def test_a_motions_score_depends_on_its_own_rows_only(tmp_path, small_library):
    """The same file at the start and at the end of a library scores exactly the same (what lets a
    shard answer for its motions exactly as the whole library does)."""
    lib, chosen = small_library
    walk = next(f for f in chosen if f.name == "02_01.bvh")
    (lib / "bvh" / "00_first.bvh").symlink_to(walk)
    (lib / "bvh" / "zz_last.bvh").symlink_to(walk)
    index = build_index(lib, tmp_path / "single", workers=1)
    for method in ("paper", "robust"):
        q = load_query(WALK)
        q.method = method
        result = run_query(index, q)
        for delta in (None, 0.8 * result.delta, 1.3 * result.delta):
            rows = {m.file: m for m in result.at_delta(delta)}
            first, last = rows["bvh/00_first.bvh"], rows["bvh/zz_last.bvh"]
            assert (first.score, first.segments, first.match) == (last.score, last.segments, last.match)


@pytest.mark.parametrize("fps", [None, 60.0])
def test_shard_by_shard_answers_equal_one_process(tmp_path, small_library, cmu_files, fps):
    """Each shard answering alone, merged: byte-identical JSON to one process, for both methods, at
    several deltas, with the library's frame-rate override (the clip's frame time then comes from
    the shard holding it, not from its file), and for a clip from outside the library."""
    from mocapsphere_core.distributed.shard_query import LocalShards

    lib, chosen = small_library
    frame_time = None if fps is None else 1.0 / fps
    single = build_index(lib, tmp_path / "single", workers=1, frame_time=frame_time)
    catalogue = build_sharded_index(lib, tmp_path / "sharded", shard_frames=3000, workers=1, frame_time=frame_time)
    assert len(catalogue.shards) >= 3
    shards = LocalShards(tmp_path / "sharded")
    outside = next(f for f in cmu_files if f.name == "07_05.bvh")  # a walk not in the library
    for clip in ("bvh/02_01.bvh", str(outside)):
        for method in sorted(METHODS):
            q = load_query(WALK)
            q.clip, q.method = clip, method
            local = run_query(single, q)
            shards.query(q)
            for scale in (None, 0.6, 1.0, 1.7):
                delta = None if scale is None else scale * local.delta
                assert json.dumps(shards.to_json(delta)) == json.dumps(local.to_json(delta)), (clip, method, scale)



def test_shard_answers_of_a_query_that_moves_about_equal_one_process(tmp_path, cmu_files):
    """A dance (the verified method ranks its matches by their pose distance, computed for each
    shard's own matches only) merged from shards is byte-identical to one process, at several
    deltas, pose distances in the rows included."""
    from mocapsphere_core.distributed.shard_query import LocalShards
    from mocapsphere_core.evaluate import loo_query

    lib = tmp_path / "lib"
    (lib / "bvh").mkdir(parents=True)
    names = ("05_02.bvh", "05_03.bvh", "05_05.bvh", "05_06.bvh", "05_07.bvh", "07_01.bvh", "01_01.bvh")
    for f in cmu_files:
        if f.name in names:
            (lib / "bvh" / f.name).symlink_to(f)
    single = build_index(lib, tmp_path / "single", workers=1)
    catalogue = build_sharded_index(lib, tmp_path / "sharded", shard_frames=2500, workers=1)
    assert len(catalogue.shards) >= 3
    q, _ = loo_query(single, single.find("bvh/05_03.bvh"), "verified")
    local = run_query(single, q)
    assert local.by_poses and len(local.at_delta()) >= 3
    shards = LocalShards(tmp_path / "sharded")
    shards.query(q)
    for scale in (None, 0.8, 1.0, 1.5):
        delta = None if scale is None else scale * local.delta
        want = local.to_json(delta)
        assert want["ranked_by"] == "pose_distance" and all("pose_distance" in r for r in want["results"])
        assert json.dumps(shards.to_json(delta)) == json.dumps(want), scale

def test_browser_ray_flag_without_ray_says_how_to_install(cmu_dir):
    script = f"""
import sys
sys.modules["ray"] = None  # as if Ray were not installed
from app.window import main
sys.exit(main([{str(cmu_dir)!r}, "--ray", "local", "--headless", "--frames", "1"]))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == \
        "mocapsphere-browser: the Ray engine needs Ray: pip install 'mocapsphere[ray]'"
