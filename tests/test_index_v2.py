"""Index format v2: every frame array stored and checksummed at index time; queries in new processes
read no library file and leave nothing behind; an old (v1) index is rebuilt with one line."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core import index as index_module
from mocapsphere_core import layout
from mocapsphere_core.errors import MocapError
from mocapsphere_core.frame_arrays import FRAME_ARRAYS, FrameArraySpec, register_frame_array
from mocapsphere_core.index import LOCK, MANIFEST, OldIndexFormat, build_index, load_index
from mocapsphere_core.index_folder import MARKER
from mocapsphere_core.methods import DEFAULT_METHOD, get_method
from mocapsphere_core.motion import load_motion

# A CLI query in a fresh process, recording every file it opens (Python's audit hook sees every
# open() and np.load / memmap goes through open too) below the library folder.
QUERY_SCRIPT = r"""
import json, os, sys
library, index = os.path.realpath(sys.argv[1]), os.path.realpath(sys.argv[2])
opened, seen = [], []
def hook(event, args):
    if event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)):
        path = os.path.realpath(os.fsdecode(args[0]))
        if path.startswith(library + os.sep):
            opened.append(path)
        elif path.startswith(index + os.sep):
            seen.append(os.path.basename(path))
sys.addaudithook(hook)
from mocapsphere_core.cli import main
code = main(["query", sys.argv[2], sys.argv[3], "--json"])
print(json.dumps({"code": code, "opened": opened, "index_files": sorted(set(seen))}), file=sys.stderr)
"""


def humanoid_file(path, frames, seed, kind="cmu_cgspeed_mb"):
    """A smooth periodic motion (a 1 s cycle at 30 Hz, amplitudes and phases from ``seed``)."""
    root = syn.humanoid(kind)
    motion = syn.tpose_motion(root, frames)
    rot = np.array([c.endswith("rotation") for n, _ in syn.flatten(root) for c in n.channels])
    rng = np.random.default_rng(seed)
    t = np.arange(1, frames)[:, None] / 30.0
    motion[1:, rot] += rng.uniform(10, 40, rot.sum()) * np.sin(2 * np.pi * t + rng.uniform(0, 6.3, rot.sum()))
    return syn.write_file(path, syn.write_bvh(root, motion, 1 / 30))


@pytest.fixture
def library(tmp_path):
    data = tmp_path / "lib"
    for i in range(4):
        humanoid_file(data / f"m{i}.bvh", 40 + 5 * i, i)
    return data


def manifest_names(out):
    manifest = json.loads((out / MANIFEST).read_text())
    return {a["file"] for a in manifest["arrays"].values()}, manifest


def test_every_frame_array_is_stored_checksummed_and_equals_the_files(library, tmp_path):
    out = tmp_path / "idx"
    index = build_index(library, out, workers=1)
    names, manifest = manifest_names(out)
    assert manifest["version"] == 2 and set(manifest["arrays"]) == set(FRAME_ARRAYS)
    for name, info in manifest["arrays"].items():
        data = np.load(out / info["file"], allow_pickle=False)
        assert data.dtype == np.float32 and list(data.shape) == info["shape"]
        assert info["columns"] == list(FRAME_ARRAYS[name].columns) and info["version"] == FRAME_ARRAYS[name].version
        # Stored column-major for features and channels (layout.py), row-major for the rest; the
        # checksum is over the rows in row-major order either way.
        single = data.shape[1] == 1  # one column (feet) is both
        assert layout.has_layout(name, data) and (single or data.flags.f_contiguous == (name in layout.COLUMN_MAJOR))
        assert hashlib.sha256(data.tobytes()).hexdigest() == info["sha256"]
        assert isinstance(index.array(name), np.memmap)
    # The stored rows are what the file gives when read on its own.
    from mocapsphere_core.frame_arrays import compute_frame_arrays, source_from_motion

    i = index.find("m2.bvh")
    own = compute_frame_arrays(source_from_motion(load_motion(library / "m2.bvh", positions=False)))
    for name in FRAME_ARRAYS:
        np.testing.assert_array_equal(index.motion_array(name, i), own[name])


def test_a_row_major_index_reads_the_same_and_is_rewritten_column_major(library, tmp_path, monkeypatch):
    """An index written before the column-major layout (every array row-major) loads with the same
    checksums and gives byte-identical answers; `index` then rewrites it column-major, same rows."""
    out = tmp_path / "idx"
    new = build_index(library, out, workers=1)
    q = {"clip": "m1.bvh", "key_poses": [[5], [15], [25]]}
    from mocapsphere_core.query import Query, run_query

    want = {m: run_query(new, Query.from_dict({**q, "method": m})).to_json() for m in ("paper", DEFAULT_METHOD)}
    checksums = {n: a["sha256"] for n, a in manifest_names(out)[1]["arrays"].items()}
    with monkeypatch.context() as patch:  # write it the old way: every array row-major
        patch.setattr(layout, "COLUMN_MAJOR", frozenset())
        index_module.write_index(index_module.LibraryIndex(new.data_dir, out, new.entries, {
            n: np.ascontiguousarray(new.array(n)) for n in new.array_names}, new.starts, new.errors,
            new.settings, new.skipped), out)
    old = load_index(out)
    assert not old.features.flags.f_contiguous and old.features.flags.c_contiguous
    assert {n: a["sha256"] for n, a in manifest_names(out)[1]["arrays"].items()} == checksums
    for m, expected in want.items():
        assert run_query(old, Query.from_dict({**q, "method": m})).to_json() == expected
    again = build_index(library, out, workers=1)  # nothing changed but the layout: rewritten
    assert again.features.flags.f_contiguous and again.array("channels").flags.f_contiguous
    assert not again.array("hands").flags.f_contiguous
    assert {n: a["sha256"] for n, a in manifest_names(out)[1]["arrays"].items()} == checksums
    np.testing.assert_array_equal(again.features, old.features)


def test_three_queries_in_new_processes_read_no_library_file_and_leave_nothing(library, tmp_path):
    out = tmp_path / "idx"
    env = dict(os.environ, MOCAPSPHERE_CACHE=str(tmp_path / "cache"))
    subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "index", str(library), "--out", str(out),
                    "--quiet", "--workers", "1"], check=True, env=env, capture_output=True)
    clip = load_motion(library / "m1.bvh")
    query = tmp_path / "q.json"  # the default method: it reads the motion channels and hands too
    query.write_text(json.dumps({"clip": "m1.bvh", "key_poses": [[5], [15], [25]]}))
    outputs = []
    for _ in range(3):
        run = subprocess.run([sys.executable, "-c", QUERY_SCRIPT, str(library), str(out), str(query)],
                             env=env, capture_output=True, text=True, timeout=120)
        report = json.loads(run.stderr.strip().splitlines()[-1])
        assert report["code"] == 0, run.stderr
        assert report["opened"] == [], report["opened"]  # neither the clip nor any other library file
        # the hook sees opens: the manifest and exactly the arrays the default method reads
        assert sorted(n.split("-")[0] for n in report["index_files"] if n != "manifest.json") == \
            sorted(get_method(DEFAULT_METHOD).arrays) and "manifest.json" in report["index_files"]
        outputs.append(json.loads(run.stdout))
    assert outputs[0] == outputs[1] == outputs[2] and outputs[0]["results"]
    assert outputs[0]["results"][0]["file"] == "m1.bvh" and len(clip.features) == 45
    names, _ = manifest_names(out)
    assert sorted(p.name for p in out.iterdir()) == sorted({MANIFEST, LOCK, MARKER} | names)
    assert not list(tmp_path.glob("cache/**/*.tmp*"))


def test_moving_the_library_away_after_indexing_does_not_stop_a_query(library, tmp_path):
    out = tmp_path / "idx"
    build_index(library, out, workers=1)
    query = tmp_path / "q.json"
    query.write_text(json.dumps({"clip": "m0.bvh", "key_poses": [[4], [12], [20]]}))
    before = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "query", str(out), str(query), "--json"],
                            capture_output=True, text=True, check=True).stdout
    library.rename(tmp_path / "elsewhere")
    run = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "query", str(out), str(query), "--json"],
                         capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout == before  # warns that files vanished, still answers
    assert "vanished" in run.stderr


def _write_v1(library, out):
    """A format-v1 index as the previous release wrote it: features only, and the channel cache's
    leftover temporary file."""
    index = build_index(library, out, workers=1)
    feats = np.ascontiguousarray(index.features)
    for p in out.iterdir():
        if p.name != LOCK:
            p.unlink()
    np.save(out / "features-0123456789ab.npy", feats, allow_pickle=False)
    (out / "channels-0123456789abcdef.npy.01234567.tmp.npy").write_bytes(b"left by v1")
    body = {"format": "mocapsphere-index", "version": 1, "data_dir": str(library.resolve()),
            "settings": {"feature": "paper-limbs-24", "frame_time": None, "include_tpose": False, "skeletons": None},
            "features_file": "features-0123456789ab.npy", "features_shape": list(feats.shape),
            "features_sha256": hashlib.sha256(feats.tobytes()).hexdigest(),
            "motions": [{k: getattr(e, k) for k in ("path", "frames", "frame_time", "skeleton", "first_frame",
                                                      "size", "mtime_ns", "sha1")} for e in index.entries],
            "errors": [], "written": "2026-01-01T00:00:00+0000"}
    text = json.dumps(body, indent=1)
    (out / MANIFEST).write_text(json.dumps({"manifest_sha256": hashlib.sha256(text.encode()).hexdigest(), **body},
                                           indent=1))


def test_a_v1_index_is_recognised_and_rebuilt_with_one_line(library, tmp_path):
    out = tmp_path / "idx"
    _write_v1(library, out)
    with pytest.raises(OldIndexFormat, match="format v1"):
        load_index(out)
    query = tmp_path / "q.json"
    query.write_text(json.dumps({"clip": "m0.bvh", "key_poses": [[4], [12], [20]]}))
    run = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "query", str(out), str(query), "--json"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert [line for line in run.stderr.splitlines() if line] == [
        f"mocapsphere: {out / MANIFEST}: index format v1; rebuilding it as format v2"]
    names, manifest = manifest_names(out)
    assert manifest["version"] == 2
    assert sorted(p.name for p in out.iterdir()) == sorted({MANIFEST, LOCK, MARKER} | names)
    # `mocapsphere index` over a v1 folder says the same, and reads every file again.
    _write_v1(library, out)
    read = []
    messages = []
    build_index(library, out, workers=1, progress=lambda d, t, rel: read.append(rel), notice=messages.append)
    assert len(read) == 4 and len(messages) == 1 and "format v1" in messages[0]


def test_the_build_writes_from_blocks_and_hands_the_freed_heap_back_before_the_reload(library, tmp_path, monkeypatch):
    from mocapsphere_core import heap

    assert heap.release_freed_memory() is (sys.platform.startswith("linux"))  # glibc here: it runs
    events = []
    real_save, real_load = layout.save_blocks, index_module.load_index

    def save(handle, name, blocks, width):
        events.append(("save", name, len(blocks)))
        return real_save(handle, name, blocks, width)

    monkeypatch.setattr(index_module.layout, "save_blocks", save)
    monkeypatch.setattr(heap, "release_freed_memory", lambda: events.append(("trim",)) or True)
    monkeypatch.setattr(index_module, "load_index", lambda *a, **k: events.append(("load",)) or real_load(*a, **k))
    index = build_index(library, tmp_path / "idx", workers=1)
    saves = [e for e in events if e[0] == "save"]
    # one file per frame array, each from one block per motion; trims only after every write: before
    # the frame-rate notes' neighbour search (index._write_files) and before the reload
    assert sorted(e[1] for e in saves) == sorted(FRAME_ARRAYS) and all(e[2] == len(index.entries) for e in saves)
    last_save = max(i for i, e in enumerate(events) if e[0] == "save")
    assert ("trim",) not in events[:last_save] and events[last_save + 1:] == [("trim",), ("trim",), ("load",)]


def test_a_failed_write_leaves_no_temporary_file(library, tmp_path, monkeypatch):
    out = tmp_path / "idx"
    build_index(library, out, workers=1)
    humanoid_file(library / "m9.bvh", 30, 9)
    calls = []
    real_save = index_module.layout.save_blocks

    def failing_save(handle, name, blocks, width):
        calls.append(1)
        if len(calls) == 2:  # the second array file: the first one is already written
            handle.write(b"half")
            raise OSError("disk full")
        return real_save(handle, name, blocks, width)

    monkeypatch.setattr(index_module.layout, "save_blocks", failing_save)
    with pytest.raises(MocapError, match="disk full; the previous index is unchanged"):  # one line
        build_index(library, out, workers=1)
    monkeypatch.undo()
    after = sorted(p.name for p in out.iterdir())
    assert not [n for n in after if n.endswith(".tmp")]
    assert sorted(after) == sorted({MANIFEST, LOCK, MARKER} | manifest_names(out)[0])  # no orphan either
    assert len(load_index(out).entries) == 4  # the previous index, intact
    build_index(library, out, workers=1)  # the next run removes the orphaned array file
    names, _ = manifest_names(out)
    assert sorted(p.name for p in out.iterdir()) == sorted({MANIFEST, LOCK, MARKER} | names)


def test_a_corrupt_secondary_array_is_detected_on_use_and_rebuilt(library, tmp_path):
    out = tmp_path / "idx"
    build_index(library, out, workers=1)
    _, manifest = manifest_names(out)
    path = out / manifest["arrays"]["channels"]["file"]
    raw = bytearray(path.read_bytes())
    raw[-3] ^= 0x10
    path.write_bytes(bytes(raw))
    index = load_index(out)  # features verified at load, channels on first use
    with pytest.raises(MocapError, match="channels.*checksum"):
        index.array("channels")
    read = []
    build_index(library, out, workers=1, progress=lambda d, t, rel: read.append(rel))
    assert len(read) == 4
    load_index(out).array("channels")


def test_a_new_frame_array_spec_rebuilds_old_indexes(library, tmp_path, monkeypatch):
    out = tmp_path / "idx"
    build_index(library, out, workers=1)
    spec = FrameArraySpec("root_height", ("y",), 1, lambda src: src.feature_positions[:, src.feature_roles.root, 1:2])
    register_frame_array(spec)
    try:
        read = []
        index = build_index(library, out, workers=1, progress=lambda d, t, rel: read.append(rel))
        assert len(read) == 4 and index.array("root_height").shape == (index.total_frames, 1)
        with pytest.raises(ValueError, match="twice"):
            register_frame_array(FrameArraySpec("root_height", ("y",), 2, spec.compute))
    finally:
        FRAME_ARRAYS.pop("root_height", None)


def test_opening_an_index_built_without_a_new_array_rebuilds_it_with_one_line(library, tmp_path):
    from mocapsphere_core.index import open_index

    out = tmp_path / "idx"
    build_index(library, out, workers=1)  # built before the spec below existed (as before "feet")
    spec = FrameArraySpec("root_height", ("y",), 1, lambda src: src.feature_positions[:, src.feature_roles.root, 1:2])
    register_frame_array(spec)
    try:
        lines = []
        index = open_index(out, notice=lines.append)
        assert lines == [f"{out}: built without the current frame arrays (root_height); rebuilding them"]
        assert index.array("root_height").shape == (index.total_frames, 1)
        stems = sorted(name if name in (LOCK, MANIFEST, MARKER) else name.split("-")[0] for name in os.listdir(out))
        assert stems == sorted([LOCK, MANIFEST, MARKER, *FRAME_ARRAYS]), stems  # nothing else left behind
        again = []
        open_index(out, notice=again.append)
        assert again == []  # up to date now: the second open rebuilds nothing
    finally:
        FRAME_ARRAYS.pop("root_height", None)
