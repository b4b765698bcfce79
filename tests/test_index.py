"""index: build on synthetic libraries, incremental re-runs, broken files reported, safe loading."""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core.errors import MocapError
from mocapsphere_core.index import (INDEX_VERSION, MANIFEST, build_index, cache_root, default_index_dir,
                                    load_index, stale_entries)
from mocapsphere_core.motion import load_motion


def humanoid_file(path, kind="cmu_cgspeed_mb", frames=6, seed=0, frame_time=1 / 120):
    root = syn.humanoid(kind, all_positions=(kind == "bandai_namco"))
    motion = syn.tpose_motion(root, frames)
    rot = np.array([c.endswith("rotation") for n, _ in syn.flatten(root) for c in n.channels])
    motion[1:, rot] += np.random.default_rng(seed).uniform(-25, 25, (frames - 1, rot.sum()))
    return syn.write_file(path, syn.write_bvh(root, motion, frame_time))


@pytest.fixture
def library(tmp_path):
    data = tmp_path / "lib"
    humanoid_file(data / "a.bvh", frames=6, seed=1)
    humanoid_file(data / "b.bvh", "bandai_namco", frames=4, seed=2, frame_time=1 / 30)
    humanoid_file(data / "sub" / "c.BVH", "mixamo", frames=9, seed=3)
    syn.write_file(data / "notes.txt", "not a motion")
    return data


class Recorder:
    def __init__(self):
        self.calls = []

    def __call__(self, done, total, rel):
        self.calls.append((done, total, rel))

    @property
    def read(self):
        return sorted(rel for _, _, rel in self.calls)


def test_build_entries_features_and_offsets(library, tmp_path):
    out = tmp_path / "idx"
    index = build_index(library, out, workers=1)
    assert [e.path for e in index.entries] == ["a.bvh", "b.bvh", "sub/c.BVH"]
    assert [e.frames for e in index.entries] == [6, 4, 9]
    assert [e.skeleton for e in index.entries] == ["cmu_cgspeed_mb", "bandai_namco", "mixamo"]
    assert [e.first_frame for e in index.entries] == [1, 0, 0]
    assert index.entries[1].frame_time == pytest.approx(1 / 30)
    assert index.starts.tolist() == [0, 6, 10, 19] and index.starts.dtype == np.int64
    assert index.features.shape == (19, 24) and index.features.dtype == np.float32
    assert index.total_frames == 19 and len(index) == 3 and index.errors == []
    assert index.data_dir == library.resolve()
    for i, entry in enumerate(index.entries):
        path = library / entry.path
        raw = path.read_bytes()
        assert entry.sha1 == hashlib.sha1(raw).hexdigest() and entry.size == len(raw)
        assert entry.mtime_ns == path.stat().st_mtime_ns
        np.testing.assert_array_equal(index.motion_features(i), load_motion(path).features)
    assert index.find("sub/c.BVH") == 2 and index.find(library / "b.bvh") == 1 and index.find("zz.bvh") is None
    assert index.retrieval_mask().tolist() == [False] + [True] * 18
    again = load_index(out)
    np.testing.assert_array_equal(again.features, index.features)
    assert [e.path for e in again.entries] == [e.path for e in index.entries]


def test_default_index_goes_to_the_cache(library, tmp_cache):
    index = build_index(library, workers=1)
    assert cache_root() == tmp_cache
    assert index.path == default_index_dir(library) and str(index.path).startswith(str(tmp_cache))
    assert not (library / MANIFEST).exists()
    assert len(load_index(library)) == 3  # a library folder means its default index


def test_parallel_build_matches_serial(library, tmp_path):
    serial = build_index(library, tmp_path / "one", workers=1)
    parallel = build_index(library, tmp_path / "two", workers=2)
    np.testing.assert_array_equal(serial.features, parallel.features)
    assert [e.path for e in serial.entries] == [e.path for e in parallel.entries]


def test_incremental_rerun_reads_only_changed_and_new(library, tmp_path):
    out = tmp_path / "idx"
    first = Recorder()
    build_index(library, out, workers=1, progress=first)
    assert first.read == ["a.bvh", "b.bvh", "sub/c.BVH"]
    second = Recorder()
    index = build_index(library, out, workers=1, progress=second)
    assert second.read == [] and len(index) == 3
    humanoid_file(library / "a.bvh", frames=8, seed=9)          # changed (size and content)
    humanoid_file(library / "new.bvh", "cmu_amc2bvh", frames=3)  # new
    (library / "b.bvh").unlink()                                 # deleted
    third = Recorder()
    index = build_index(library, out, workers=1, progress=third)
    assert third.read == ["a.bvh", "new.bvh"]
    assert [e.path for e in index.entries] == ["a.bvh", "new.bvh", "sub/c.BVH"]
    assert [e.frames for e in index.entries] == [8, 3, 9]
    np.testing.assert_array_equal(index.motion_features(0), load_motion(library / "a.bvh").features)
    np.testing.assert_array_equal(index.motion_features(2), load_motion(library / "sub/c.BVH").features)


def test_the_index_command_says_how_many_files_it_read(library, tmp_path, capsys):
    """``mocapsphere index``'s summary line counts the files the run read (parsed) and those it kept:
    all three, then none, then the one changed."""
    from mocapsphere_core.cli import main

    out = tmp_path / "idx"
    args = ["index", str(library), "--out", str(out), "--quiet", "--workers", "1"]
    said = []
    for change in (None, None, "a.bvh"):
        if change:
            humanoid_file(library / change, frames=8, seed=9)
        assert main(args) == 0
        said.append(capsys.readouterr().out.splitlines()[0])
    assert "(3 files read, 0 unchanged)" in said[0]
    assert "(0 files read, 3 unchanged)" in said[1]
    assert "(1 file read, 2 unchanged)" in said[2]


def test_same_size_and_mtime_but_new_content_is_reread(library, tmp_path):
    out = tmp_path / "idx"
    build_index(library, out, workers=1)
    path = library / "a.bvh"
    info = path.stat()
    text = path.read_text()
    last = text.rstrip("\n").rsplit("\n", 1)[1]
    changed = last.replace("1", "2", 1) if "1" in last else last.replace("0", "3", 1)
    path.write_text(text[: len(text) - len(last) - 1] + changed + "\n")
    os.utime(path, ns=(info.st_atime_ns, info.st_mtime_ns))  # mtime put back, size unchanged
    assert path.stat().st_size == info.st_size
    rec = Recorder()
    index = build_index(library, out, workers=1, progress=rec)
    assert rec.read == ["a.bvh"]
    assert index.entries[0].sha1 == hashlib.sha1(path.read_bytes()).hexdigest()


def test_settings_change_rereads_everything(library, tmp_path):
    out = tmp_path / "idx"
    build_index(library, out, workers=1)
    rec = Recorder()
    index = build_index(library, out, workers=1, progress=rec, frame_time=0.01)
    assert len(rec.read) == 3 and {e.frame_time for e in index.entries} == {0.01}
    rec = Recorder()
    index = build_index(library, out, workers=1, progress=rec, include_tpose=True)
    assert len(rec.read) == 3 and index.entries[0].first_frame == 0


BROKEN = {
    "truncated.bvh": lambda t: t.replace("Frames: 6", "Frames: 60"),
    "nan.bvh": lambda t: t.rsplit("\n", 2)[0] + "\n" + " ".join(["nan"] * 69) + "\n",
    "garbage.bvh": lambda t: t.replace("OFFSET", "OFFSTE", 1),
    "empty.bvh": lambda t: "",
    "binary.bvh": lambda t: "\x00\x01\x02",
}


def test_mixed_folder_indexes_good_and_reports_every_broken(library, tmp_path):
    good_text = (library / "a.bvh").read_text()
    for name, mutate in BROKEN.items():
        syn.write_file(library / "bad" / name, mutate(good_text))
    syn.write_file(library / "bad" / "unknown.bvh",
                   syn.write_bvh(syn.joint("x", (0, 0, 0), syn.ROOT6), np.zeros((2, 6))))
    os.mkfifo(library / "bad" / "fifo.bvh")  # must be reported, not block the run
    (library / "bad" / "folder.bvh").mkdir()  # a folder named like a file is not a motion
    index = build_index(library, tmp_path / "idx", workers=2)
    assert [e.path for e in index.entries] == ["a.bvh", "b.bvh", "sub/c.BVH"]
    errors = {e.path: e.error for e in index.errors}
    assert set(errors) == {f"bad/{n}" for n in [*BROKEN, "unknown.bvh", "fifo.bvh"]}
    assert "truncated" in errors["bad/truncated.bvh"] and "NaN" in errors["bad/nan.bvh"]
    assert "empty" in errors["bad/empty.bvh"] and "binary" in errors["bad/binary.bvh"]
    assert "not a human skeleton" in errors["bad/unknown.bvh"] and "regular file" in errors["bad/fifo.bvh"]
    assert ":3:" in errors["bad/garbage.bvh"] or ":4:" in errors["bad/garbage.bvh"]  # the OFFSET line
    loaded = load_index(tmp_path / "idx")
    assert {e.path for e in loaded.errors} == set(errors)
    # A later fix of a broken file is picked up.
    syn.write_file(library / "bad" / "empty.bvh", good_text)
    index = build_index(library, tmp_path / "idx", workers=1)
    assert "bad/empty.bvh" in [e.path for e in index.entries]


def test_a_reader_bug_on_one_file_does_not_stop_the_run(library, tmp_path, monkeypatch):
    import mocapsphere_core.index as index_module

    real = index_module.read_motion_clip

    def buggy(path, **kwargs):
        if str(path).endswith("b.bvh"):
            raise IndexError("list index out of range")
        return real(path, **kwargs)

    monkeypatch.setattr(index_module, "read_motion_clip", buggy)
    index = build_index(library, tmp_path / "idx", workers=1)
    assert [e.path for e in index.entries] == ["a.bvh", "sub/c.BVH"]
    assert [e.path for e in index.errors] == ["b.bvh"] and "IndexError" in index.errors[0].error


def test_not_a_folder(tmp_path):
    with pytest.raises(MocapError, match="not a folder"):
        build_index(tmp_path / "missing", tmp_path / "idx")


def test_empty_library(tmp_path):
    (tmp_path / "lib").mkdir()
    index = build_index(tmp_path / "lib", tmp_path / "idx")
    assert len(index) == 0 and index.features.shape == (0, 24) and index.starts.tolist() == [0]


# --- loading: never unpickle, detect corruption and versions -----------------------------------

@pytest.fixture
def built(library, tmp_path):
    out = tmp_path / "idx"
    build_index(library, out, workers=1)
    manifest = json.loads((out / MANIFEST).read_text())
    return out, out / manifest["arrays"]["features"]["file"], manifest


def test_no_index_is_an_error(tmp_path):
    with pytest.raises(MocapError, match="no index"):
        load_index(tmp_path)


def test_corrupt_feature_bytes_detected(built):
    out, features, _ = built
    raw = bytearray(features.read_bytes())
    raw[-7] ^= 0x40
    features.write_bytes(bytes(raw))
    with pytest.raises(MocapError, match="checksum"):
        load_index(out)


def test_truncated_feature_file_detected(built):
    out, features, _ = built
    raw = features.read_bytes()
    for keep in (len(raw) - 4, 200, 10, 0):
        features.write_bytes(raw[:keep])
        with pytest.raises(MocapError):
            load_index(out)


def test_pickled_feature_file_is_never_unpickled(built):
    out, features, _ = built

    class Boom:
        def __reduce__(self):
            return (os.system, ("touch " + str(out / "PWNED"),))

    np.save(features, np.array([Boom()], dtype=object), allow_pickle=True)
    with pytest.raises(MocapError):
        load_index(out)
    assert not (out / "PWNED").exists()


@pytest.mark.parametrize("damage", ["truncate", "edit", "garbage", "not_object", "missing_key", "other_format"])
def test_corrupt_manifest_detected(built, damage):
    out, _, manifest = built
    path = out / MANIFEST
    text = path.read_text()
    if damage == "truncate":
        path.write_text(text[: len(text) // 2])
    elif damage == "edit":
        manifest["motions"][0]["frames"] += 1  # checksum no longer matches
        path.write_text(json.dumps(manifest, indent=1))
    elif damage == "garbage":
        path.write_bytes(b"\xff\xfe\x00garbage")
    elif damage == "not_object":
        path.write_text("[1, 2, 3]")
    elif damage == "missing_key":
        del manifest["manifest_sha256"]
        path.write_text(json.dumps(manifest))
    else:
        manifest["format"] = "something-else"
        path.write_text(json.dumps(manifest))
    with pytest.raises(MocapError) as info:
        load_index(out)
    assert info.value.path is not None


def test_version_mismatch_detected(built):
    out, _, manifest = built
    manifest["version"] = INDEX_VERSION + 1
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1))
    with pytest.raises(MocapError, match="version"):
        load_index(out)


def test_corrupt_index_is_rebuilt(built, library):
    out, features, _ = built
    features.write_bytes(b"junk")
    rec = Recorder()
    index = build_index(library, out, workers=1, progress=rec)
    assert len(rec.read) == 3 and len(index) == 3
    assert not features.exists() or features.read_bytes() != b"junk"


def test_stale_entries(library, tmp_path):
    index = build_index(library, tmp_path / "idx", workers=1)
    assert stale_entries(index) == []
    humanoid_file(library / "a.bvh", frames=7)
    (library / "b.bvh").unlink()
    assert sorted(stale_entries(index)) == ["a.bvh", "b.bvh"]


def test_old_feature_files_and_temp_files_are_cleaned(library, tmp_path):
    out = tmp_path / "idx"
    build_index(library, out, workers=1)
    (out / "manifest.json.deadbeef.tmp").write_text("{")     # left by a killed run
    (out / "features-000000000000.npy.tmp").write_bytes(b"x")
    humanoid_file(library / "a.bvh", frames=10)
    build_index(library, out, workers=1)
    names = sorted(p.name for p in out.iterdir())
    assert len([n for n in names if n.startswith("features-")]) == 1
    assert not [n for n in names if n.endswith(".tmp")]


def _logged_extract(task):
    """``index._extract`` that first appends the file it reads to ``$READ_LOG`` (worker processes too)."""
    with open(os.environ["READ_LOG"], "a") as log:
        log.write(task[1] + "\n")
    return _EXTRACT(task)


from mocapsphere_core import index as _index_module  # noqa: E402

_EXTRACT = _index_module._extract


@pytest.mark.parametrize("workers", [1, 2])
def test_a_cancelled_build_stops_early_and_writes_nothing(tmp_path, workers, monkeypatch):
    """``cancel`` set during a build: the files not yet started are never read (in worker processes
    too), ``IndexCancelled`` is raised, and the index folder is as it was: the previous index intact,
    no temporary file."""
    import threading

    from mocapsphere_core.index import IndexCancelled, load_index

    data = tmp_path / "lib"
    for k in range(40):
        humanoid_file(data / f"m{k:02d}.bvh", frames=30, seed=k)
    out = tmp_path / "idx"
    build_index(data, out, workers=1, progress=None)  # a previous index ...
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    for k in range(40):  # ... whose every file then changes
        humanoid_file(data / f"m{k:02d}.bvh", frames=31, seed=100 + k)
    log = tmp_path / "read.log"
    log.write_text("")
    monkeypatch.setenv("READ_LOG", str(log))
    monkeypatch.setattr(_index_module, "_extract", _logged_extract)
    cancel = threading.Event()
    calls = []

    def progress(done, total, rel):
        calls.append(rel)
        cancel.set()  # the first file read cancels the run

    with pytest.raises(IndexCancelled):
        build_index(data, out, workers=workers, progress=progress, cancel=cancel)
    read = log.read_text().split()
    assert len(calls) >= 1 and len(read) < 20  # most files were never read (40 without the cancel)
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before  # nothing written
    assert [e.frames for e in load_index(out).entries] == [30] * 40  # the previous index, intact
    log.write_text("")
    with pytest.raises(IndexCancelled):  # set before the run: not a file read, not even hashed
        build_index(data, out, workers=workers, cancel=cancel)
    assert log.read_text() == ""


def _mapped(folder) -> set[str]:
    """Names of the files below ``folder`` this process has mapped (``/proc/self/maps``)."""
    prefix = str(folder.resolve()) + os.sep
    with open("/proc/self/maps") as maps:
        return {os.path.basename(line.split(None, 5)[5].strip()) for line in maps
                if len(line.split(None, 5)) == 6 and line.split(None, 5)[5].startswith(prefix)}


@pytest.mark.skipif(not os.path.exists("/proc/self/maps"), reason="needs /proc/self/maps (Linux)")
def test_a_run_that_reuses_nothing_unmaps_the_old_index_before_reading(library, tmp_path, monkeypatch):
    """Every file changed: while the files are read, no array of the old index is mapped any more (its
    verification had read every page into this process: +551 MiB of a 4M-frame rebuild). A run that
    reuses some files keeps them mapped (it copies their rows)."""
    out = tmp_path / "idx"
    build_index(library, out, workers=1)
    old_arrays = {p.name for p in out.glob("*.npy")}
    seen = []
    real = _index_module._run_tasks

    def spy(tasks, *args, **kwargs):
        seen.append(_mapped(out) & old_arrays)
        return real(tasks, *args, **kwargs)

    monkeypatch.setattr(_index_module, "_run_tasks", spy)
    humanoid_file(library / "a.bvh", frames=7, seed=5)  # one changed, two reused
    build_index(library, out, workers=1)
    assert seen[-1] == old_arrays
    old_arrays = {p.name for p in out.glob("*.npy")}
    for name, kind, frames in (("a.bvh", "cmu_cgspeed_mb", 8), ("b.bvh", "bandai_namco", 5),
                               ("sub/c.BVH", "mixamo", 10)):
        humanoid_file(library / name, kind, frames=frames, seed=7)  # every file changed
    build_index(library, out, workers=1)
    assert seen[-1] == set()
