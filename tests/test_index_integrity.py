"""Index integrity: atomic writes survive kills at random points and at every write step, two runs
at once take turns through the lock file, corruption is detected and rebuilt, changed and deleted
files are noticed."""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core.errors import MocapError
from mocapsphere_core.frame_arrays import FRAME_ARRAYS
from mocapsphere_core.index import LOCK, MANIFEST, build_index, load_index, stale_entries

BUILD = """
import sys
from mocapsphere_core.index import build_index
build_index(sys.argv[1], sys.argv[2], workers=1)
"""

# Kill the process itself at the n-th call of one write step, before or after the real call.
INJECT = """
import os, signal, sys
import numpy as np
import mocapsphere_core.index as index
step, nth, when = sys.argv[3], int(sys.argv[4]), sys.argv[5]
calls = [0]
def wrap(real):
    def inner(*args, **kwargs):
        calls[0] += 1
        if calls[0] == nth and when == "before":
            os.kill(os.getpid(), signal.SIGKILL)
        out = real(*args, **kwargs)
        if calls[0] == nth and when == "after":
            os.kill(os.getpid(), signal.SIGKILL)
        return out
    return inner
if step == "half_write":  # a file written half-way, then death
    real_write = index._fsync_write
    def half(path, write):
        calls[0] += 1
        if calls[0] == nth:
            import io
            buffer = io.BytesIO(); write(buffer)
            with open(path, "wb") as handle:
                handle.write(buffer.getvalue()[: len(buffer.getvalue()) // 2])
            os.kill(os.getpid(), signal.SIGKILL)
        real_write(path, write)
    index._fsync_write = half
else:
    setattr(os, step, wrap(getattr(os, step)))
index.build_index(sys.argv[1], sys.argv[2], workers=1)
"""


def humanoid_file(path, frames, seed):
    root = syn.humanoid("cmu_cgspeed_mb")
    motion = syn.tpose_motion(root, frames)
    motion[1:, 3:] += np.random.default_rng(seed).uniform(-20, 20, (frames - 1, motion.shape[1] - 3))
    return syn.write_file(path, syn.write_bvh(root, motion, number_format="%.4f"))


def snapshot(index):
    """What identifies an index's content: its rows and a hash of its feature matrix."""
    rows = tuple((e.path, e.sha1, e.frames) for e in index.entries)
    return rows, hashlib.sha256(np.ascontiguousarray(index.features).tobytes()).hexdigest()


@pytest.fixture
def states(tmp_path):
    """A library, its complete index A in ``idx``, then the library changed; B = its complete index
    (built elsewhere as the reference). Returns data dir, index dir, {A, B} snapshots."""
    data = tmp_path / "lib"
    for i in range(12):
        humanoid_file(data / f"m{i:02d}.bvh", 100 + 10 * i, i)
    out = tmp_path / "idx"
    state_a = snapshot(build_index(data, out, workers=1))
    for i in range(0, 12, 3):
        humanoid_file(data / f"m{i:02d}.bvh", 150 + i, 100 + i)  # changed
    humanoid_file(data / "new.bvh", 180, 999)                      # added
    (data / "m01.bvh").unlink()                                     # deleted
    state_b = snapshot(build_index(data, tmp_path / "reference", workers=1))
    assert state_a != state_b
    return data, out, {"A": state_a, "B": state_b}


def run(script, *args):
    return subprocess.Popen([sys.executable, "-c", script, *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def loaded_state(out, known):
    index = load_index(out)  # must never raise: the previous index survives any kill
    state = snapshot(index)
    for name, value in known.items():
        if state == value:
            return name
    raise AssertionError(f"index is neither the previous nor the new complete index: {state[0][:3]}")


def test_sigkill_at_random_points_leaves_a_complete_index(states, tmp_path):
    """Each attempt starts from the complete index A of the old library and is killed after a
    random delay spread over the run (start-up, reading, writing): A or B, never a broken index."""
    data, out, known = states
    backup = tmp_path / "backup"
    shutil.copytree(out, backup)

    def restore():
        shutil.rmtree(out)
        shutil.copytree(backup, out)

    restore()
    start = time.perf_counter()
    probe = run(BUILD, data, out)
    assert probe.wait(60) == 0, probe.stderr.read().decode()
    duration = time.perf_counter() - start
    rng = random.Random(1234)
    seen = []
    for attempt in range(8):
        restore()
        proc = run(BUILD, data, out)
        time.sleep(rng.uniform(0.1, 1.0) * duration)
        proc.send_signal(signal.SIGKILL)
        rc = proc.wait(60)
        state = loaded_state(out, known)
        assert state == "B" if rc == 0 else state in ("A", "B")
        seen.append(state)
    print(f"run takes {duration:.2f} s; index after each kill: {seen}")
    final = run(BUILD, data, out)
    assert final.wait(60) == 0, final.stderr.read().decode()
    assert loaded_state(out, known) == "B"
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]


# (step, n-th call, before/after) -> the index a death there must leave. A run writes one file per
# frame array (fsync + rename each), then the manifest (fsync + rename: the commit point), then fsyncs
# the folder.
ARRAYS = len(FRAME_ARRAYS)
INJECTIONS = {
    **{("fsync", n, w): "A" for n in range(1, ARRAYS + 2) for w in ("before", "after")},
    ("fsync", ARRAYS + 2, "before"): "B", ("fsync", ARRAYS + 2, "after"): "B",
    **{("replace", n, w): "A" for n in range(1, ARRAYS + 1) for w in ("before", "after")},
    ("replace", ARRAYS + 1, "before"): "A", ("replace", ARRAYS + 1, "after"): "B",
    **{("half_write", n, "-"): "A" for n in range(1, ARRAYS + 2)},
}


def test_death_at_every_write_step(states, tmp_path):
    """Death before/after each fsync and rename of a run, or half-way through writing a file."""
    data, out, known = states
    backup = tmp_path / "backup"
    shutil.copytree(out, backup)
    for (step, nth, when), expected in INJECTIONS.items():
        shutil.rmtree(out)
        shutil.copytree(backup, out)
        proc = run(INJECT, data, out, step, nth, when)
        rc = proc.wait(60)
        assert rc == -signal.SIGKILL, (step, nth, when, rc, proc.stderr.read().decode()[-2000:])
        assert loaded_state(out, known) == expected, (step, nth, when)
        # The next run cleans whatever the dead one left and completes.
        assert snapshot(build_index(data, out, workers=1)) == known["B"]
        assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
        assert sorted(p.name.split("-")[0] for p in out.glob("*.npy*")) == sorted(FRAME_ARRAYS)


def test_two_runs_at_once_take_turns(states):
    data, out, known = states
    procs = [run(BUILD, data, out) for _ in range(3)]
    for proc in procs:
        assert proc.wait(120) == 0, proc.stderr.read().decode()
    assert loaded_state(out, known) == "B"
    assert (out / LOCK).exists()
    assert len(list(out.glob("features-*.npy"))) == 1


def test_lock_held_by_another_run_is_waited_for_then_reported(tmp_path):
    data = tmp_path / "lib"
    humanoid_file(data / "a.bvh", 20, 0)
    out = tmp_path / "idx"
    out.mkdir()
    with open(out / LOCK, "a+") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        t0 = time.perf_counter()
        with pytest.raises(MocapError, match="lock"):
            build_index(data, out, workers=1, lock_timeout=0.3)
        assert time.perf_counter() - t0 >= 0.3
    assert len(build_index(data, out, workers=1)) == 1  # released: the run goes ahead


@pytest.mark.parametrize("damage", ["truncate_features", "flip_byte", "truncate_manifest", "delete_features"])
def test_corrupt_index_detected_then_rebuilt(states, damage):
    data, out, known = states
    manifest = json.loads((out / MANIFEST).read_text())
    features = out / manifest["arrays"]["features"]["file"]
    if damage == "truncate_features":
        features.write_bytes(features.read_bytes()[:-100])
    elif damage == "flip_byte":
        raw = bytearray(features.read_bytes())
        raw[len(raw) // 2] ^= 0x01
        features.write_bytes(bytes(raw))
    elif damage == "truncate_manifest":
        text = (out / MANIFEST).read_text()
        (out / MANIFEST).write_text(text[: len(text) - 40])
    else:
        features.unlink()
    with pytest.raises(MocapError):
        load_index(out)
    read = []
    index = build_index(data, out, workers=1, progress=lambda done, total, rel: read.append(rel))
    assert len(read) == len(index.entries) == 12  # nothing half-used: every file read again
    assert snapshot(index) == known["B"]


def test_changed_and_deleted_files_detected(tmp_path):
    data = tmp_path / "lib"
    for i in range(4):
        humanoid_file(data / f"m{i}.bvh", 30, i)
    out = tmp_path / "idx"
    index = build_index(data, out, workers=1)
    paths = {e.path: data / e.path for e in index.entries}
    # m0: size changes; m1: only mtime changes; m2: same size and mtime, new content; m3: deleted.
    humanoid_file(paths["m0.bvh"], 31, 0)
    os.utime(paths["m1.bvh"], ns=(time.time_ns(), paths["m1.bvh"].stat().st_mtime_ns + 10**9))
    info = paths["m2.bvh"].stat()
    raw = bytearray(paths["m2.bvh"].read_bytes())
    at = raw.rindex(b"0.")  # a digit in the last frame line
    raw[at + 2] = ord("7") if raw[at + 2] != ord("7") else ord("3")
    paths["m2.bvh"].write_bytes(bytes(raw))
    os.utime(paths["m2.bvh"], ns=(info.st_atime_ns, info.st_mtime_ns))
    paths["m3.bvh"].unlink()
    assert sorted(stale_entries(index)) == ["m0.bvh", "m1.bvh", "m3.bvh"]  # size/mtime checks only
    read = []
    new = build_index(data, out, workers=1, progress=lambda done, total, rel: read.append(rel))
    assert sorted(read) == ["m0.bvh", "m1.bvh", "m2.bvh"]
    assert [e.path for e in new.entries] == ["m0.bvh", "m1.bvh", "m2.bvh"]
    assert new.entries[0].frames == 31
    assert new.entries[2].sha1 == hashlib.sha1(paths["m2.bvh"].read_bytes()).hexdigest()
