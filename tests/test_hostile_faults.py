"""Issue 11's red-team findings, one test per item, each reproducing the original failure.

Every command runs as a user runs it: ``python -m mocapsphere_core.cli`` in a subprocess with a
timeout (a hang fails the test instead of blocking it), checked for exit status, ONE stderr line,
no traceback, and for what is on disk afterwards (the previous index intact, no temporaries).
The disk-full and read-only cases mount a small tmpfs (root only) and skip with the reason otherwise.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core.errors import MocapError
from mocapsphere_core.index import MANIFEST, build_index, load_index
from mocapsphere_core.index_folder import MARKER

TIMEOUT = 60
QUERY = {"clip": "a.bvh", "key_poses": [[1], [3], [5]], "method": "paper"}


def humanoid_file(path, frames=8, seed=0, kind="cmu_cgspeed_mb"):
    root = syn.humanoid(kind, all_positions=(kind == "bandai_namco"))
    motion = syn.tpose_motion(root, frames)
    rot = np.array([c.endswith("rotation") for n, _ in syn.flatten(root) for c in n.channels])
    motion[1:, rot] += np.random.default_rng(seed).uniform(-25, 25, (frames - 1, rot.sum()))
    return syn.write_file(path, syn.write_bvh(root, motion))


def cli(*args, cwd=None, env=None, timeout=TIMEOUT, module="mocapsphere_core.cli"):
    """Run the CLI in a fresh process; returns (rc, stdout, stderr)."""
    full_env = dict(os.environ, **(env or {}))
    proc = subprocess.run([sys.executable, "-m", module, *map(str, args)], capture_output=True,
                          cwd=cwd, env=full_env, timeout=timeout)
    return proc.returncode, proc.stdout.decode("utf-8", "replace"), proc.stderr.decode("utf-8", "replace")


def one_line_error(rc, err, *words, status=2):
    """rc is ``status`` and stderr is one ``mocapsphere...: ...`` line containing ``words``."""
    lines = err.strip().splitlines()
    assert rc == status, err
    assert "Traceback" not in err and len(lines) == 1, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def snapshot(folder: Path) -> dict[str, str]:
    """name -> sha256 of every file in an index folder except the lock."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.iterdir()) if p.is_file() and p.name != "index.lock"}


@pytest.fixture
def lib(tmp_path):
    data = tmp_path / "lib"
    for i, name in enumerate(("a.bvh", "b.bvh", "c.bvh")):
        humanoid_file(data / name, seed=i)
    (tmp_path / "q.json").write_text(json.dumps(QUERY))
    return data


@pytest.fixture
def built(lib, tmp_path):
    out = tmp_path / "idx"
    build_index(lib, out, workers=1)
    return lib, out, snapshot(out)


# --- 1. --out at a folder that is not an index -------------------------------------------------

def test_1_out_at_someone_elses_folder_is_refused_and_left_untouched(lib, tmp_path):
    u = tmp_path / "u"
    u.mkdir()
    (u / "manifest.json").write_text('{"mine":1}')
    np.save(u / "features-mywork.npy", np.arange(3))
    before = snapshot(u)
    rc, _, err = cli("index", lib, "--out", u, "--quiet")
    one_line_error(rc, err, "not a MocapSphere index folder", "manifest.json")
    assert snapshot(u) == before and sorted(p.name for p in u.iterdir()) == ["features-mywork.npy", "manifest.json"]


def test_1_new_empty_and_own_folders_are_written(lib, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    for out in (tmp_path / "new" / "deep", empty):
        rc, _, err = cli("index", lib, "--out", out, "--quiet")
        assert rc == 0, err
        assert (out / MARKER).is_file() and len(load_index(out)) == 3
        assert cli("index", lib, "--out", out, "--quiet")[0] == 0  # its own folder: again


# --- 2. invalid --fps; a run where every file fails ---------------------------------------------

@pytest.mark.parametrize("fps", ["-120", "nan", "inf", "0", "1e400", "abc"])
def test_2_invalid_fps_is_refused_before_anything_is_read_or_written(built, fps, tmp_path):
    lib, out, before = built
    rc, _, err = cli("index", lib, "--out", out, f"--fps={fps}", "--quiet")
    one_line_error(rc, err, "--fps")
    assert snapshot(out) == before
    rc, _, err = cli("index", lib, "--out", tmp_path / "fresh", f"--fps={fps}")
    assert rc == 2 and not (tmp_path / "fresh").exists()


def test_2_a_run_where_every_file_fails_keeps_the_previous_index(built):
    lib, out, before = built
    for p in lib.glob("*.bvh"):
        p.write_text("HIERARCHY\nbroken\n")
    rc, _, err = cli("index", lib, "--out", out, "--quiet")
    assert rc == 1 and "Traceback" not in err
    assert err.count("skipped ") == 3 and "previous index of 3 motions is kept" in err
    assert snapshot(out) == before and len(load_index(out)) == 3


# --- 3. FIFOs and devices never block ----------------------------------------------------------

def test_3_fifo_or_device_anywhere_is_refused_without_blocking(built, tmp_path):
    lib, out, _ = built
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    q = tmp_path / "q.json"
    labels = tmp_path / "labels.csv"
    labels.write_text("file,label\na.bvh,x\n")
    cases = [
        (("query", out, fifo), "FIFO"),
        (("query", out, "/dev/zero"), "device"),
        (("eval", out, q, "--labels", fifo), "FIFO"),
        (("eval", out, fifo, "--labels", labels), "FIFO"),
        (("loo", out, "--labels", fifo), "FIFO"),
        (("index", lib, "--out", tmp_path / "i2", "--skeletons", fifo), "FIFO"),
    ]
    for args, word in cases:
        rc, _, err = cli(*args, timeout=20)
        one_line_error(rc, err, word)


def test_3_outputs_into_a_fifo_or_device_are_refused_and_a_good_output_is_whole(built, tmp_path):
    lib, out, _ = built
    labels = tmp_path / "labels.csv"
    labels.write_text("file,label\na.bvh,x\nb.bvh,x\nc.bvh,x\n")
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    rc, _, err = cli("loo", out, "--labels", labels, "--quiet", "--json", fifo, timeout=20)
    one_line_error(rc, err, "cannot write leave-one-out JSON", "FIFO")
    sweeps = tmp_path / "sweeps"
    sweeps.mkdir()
    os.mkfifo(sweeps / "q.sweep.csv")
    rc, _, err = cli("eval", out, tmp_path / "q.json", "--labels", labels, "--out", sweeps, timeout=20)
    one_line_error(rc, err, "cannot write sweep CSV", "FIFO")
    rc, _, err = cli("loo", out, "--labels", labels, "--quiet", "--json", "/dev/full", timeout=20)
    one_line_error(rc, err, "device")
    good = tmp_path / "loo.json"
    good.write_text("old")
    rc, _, err = cli("loo", out, "--labels", labels, "--quiet", "--json", good, timeout=60)
    assert rc == 0, err
    assert len(json.loads(good.read_text())) == 3
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no temporary left


@pytest.mark.parametrize("which", ["manifest", "features"])
def test_3_fifo_in_place_of_index_files(built, tmp_path, which):
    lib, out, _ = built
    victim = out / MANIFEST if which == "manifest" else next(out.glob("features-*.npy"))
    victim.unlink()
    os.mkfifo(victim)
    rc, _, err = cli("query", out, tmp_path / "q.json", timeout=20)
    one_line_error(rc, err, "FIFO", "rebuild")
    rc, _, err = cli("index", lib, "--out", out, "--quiet", timeout=20)  # rebuilds it
    assert rc == 0, err
    assert len(load_index(out)) == 3


def test_3_fifo_in_the_library_is_skipped(lib, tmp_path):
    os.mkfifo(lib / "pipe.bvh")
    rc, _, err = cli("index", lib, "--out", tmp_path / "idx", "--quiet", timeout=20)
    assert rc == 1 and "skipped pipe.bvh" in err and "FIFO" in err


# --- 4. faults of the machine ---------------------------------------------------------------------

@pytest.fixture
def small_tmpfs(tmp_path):
    """A 5 MB tmpfs (needs root and a kernel that allows it; skips with the reason otherwise)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=5m", "tmpfs", str(mnt)],
                          capture_output=True, text=True)
    if proc.returncode:
        pytest.skip(f"cannot mount a small tmpfs here: {proc.stderr.strip() or proc.returncode}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_4_disk_full_is_one_line_and_leaves_no_temporaries(tmp_path, small_tmpfs):
    """The issue's sequence: index 7 files into 5 MB, add 14 (does not fit), remove them: index again."""
    source = tmp_path / "pool"
    for i in range(21):
        humanoid_file(source / f"f{i:02d}.bvh", frames=3000, seed=i)
    lib = tmp_path / "lib"
    lib.mkdir()
    for i in range(7):
        os.symlink(source / f"f{i:02d}.bvh", lib / f"f{i:02d}.bvh")
    out = small_tmpfs / "idx"
    rc, _, err = cli("index", lib, "--out", out, "--quiet")
    assert rc == 0, err
    before = snapshot(out)
    for i in range(7, 21):
        os.symlink(source / f"f{i:02d}.bvh", lib / f"f{i:02d}.bvh")
    rc, _, err = cli("index", lib, "--out", out, "--quiet")
    one_line_error(rc, err, "no space left on", "needed ~", "MB", "previous index is unchanged")
    assert snapshot(out) == before and not list(out.glob("*.tmp"))
    for i in range(7, 21):
        (lib / f"f{i:02d}.bvh").unlink()
    rc, _, err = cli("index", lib, "--out", out, "--quiet")
    assert rc == 0, err
    assert len(load_index(out)) == 7


def test_4_enospc_during_the_write_cleans_up(tmp_path, small_tmpfs, monkeypatch):
    """The free-space check passes (it is fooled), the write itself hits ENOSPC: one MocapError,
    the previous index intact, no temporaries, and the next run is not blocked by leftovers."""
    import mocapsphere_core.index_folder as folder

    lib = tmp_path / "lib"
    for i in range(3):
        humanoid_file(lib / f"f{i}.bvh", frames=5000, seed=i)
    out = small_tmpfs / "idx"
    build_index(lib, out, workers=1)
    before = snapshot(out)
    for i in range(3, 14):
        humanoid_file(lib / f"f{i}.bvh", frames=5000, seed=i)
    monkeypatch.setattr(folder, "ensure_space", lambda out, needed: None)
    with pytest.raises(MocapError, match="no space left on .*needed ~") as err:
        build_index(lib, out, workers=1)
    assert "\n" not in str(err.value)
    assert snapshot(out) == before and not list(out.glob("*.tmp"))
    (small_tmpfs / "junk.npy.tmp").write_bytes(b"x")  # unrelated to our folder: left alone
    for i in range(3, 14):
        (lib / f"f{i}.bvh").unlink()
    humanoid_file(lib / "f0.bvh", frames=5000, seed=99)  # changed: a real rewrite
    assert len(build_index(lib, out, workers=1)) == 3


def test_4_leftover_temporaries_are_removed_at_the_next_run(built):
    lib, out, _ = built
    (out / "features-0123456789ab.npy.tmp").write_bytes(b"\0" * 1000)
    (out / "manifest.json.deadbeef.tmp").write_text("{}")
    humanoid_file(lib / "a.bvh", seed=50)
    build_index(lib, out, workers=1)
    assert not list(out.glob("*.tmp"))


def test_4_read_only_file_system(built, tmp_path, small_tmpfs):
    lib, out, _ = built
    subprocess.run(["cp", "-a", str(out), str(small_tmpfs / "idx")], check=True)
    proc = subprocess.run(["mount", "-o", "remount,ro", str(small_tmpfs)], capture_output=True, text=True)
    if proc.returncode:
        pytest.skip(f"cannot remount read-only: {proc.stderr.strip()}")
    rc, _, err = cli("index", lib, "--out", small_tmpfs / "idx", "--quiet")
    one_line_error(rc, err, "read-only file system")
    rc, _, err = cli("index", lib, "--out", small_tmpfs / "new", "--quiet")
    one_line_error(rc, err, "read-only file system")
    rc, _, err = cli("index", lib, "--quiet", env={"MOCAPSPHERE_CACHE": str(small_tmpfs / "cache")})
    one_line_error(rc, err, "read-only file system")
    rc, out_text, err = cli("query", small_tmpfs / "idx", tmp_path / "q.json")  # reading still works
    assert rc == 0, err


def test_4_out_is_a_file_and_lock_is_a_folder_or_fifo(built, tmp_path):
    lib, out, before = built
    afile = tmp_path / "afile"
    afile.write_text("x")
    rc, _, err = cli("index", lib, "--out", afile, "--quiet")
    one_line_error(rc, err, "not a folder")
    assert afile.read_text() == "x"
    (out / "index.lock").unlink()
    (out / "index.lock").mkdir()
    rc, _, err = cli("index", lib, "--out", out, "--quiet")
    one_line_error(rc, err, "index.lock", "is a folder")
    (out / "index.lock").rmdir()
    os.mkfifo(out / "index.lock")
    rc, _, err = cli("index", lib, "--out", out, "--quiet", timeout=20)
    one_line_error(rc, err, "index.lock", "FIFO")
    assert snapshot(out) == before


# --- 5, 6. deep nesting, huge integers -----------------------------------------------------------

def test_5_deeply_nested_json_everywhere(built, tmp_path):
    lib, out, _ = built
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    one_line_error(*cli("query", out, deep)[::2], "nested 100000 levels deep")
    one_line_error(*cli("index", lib, "--out", tmp_path / "i2", "--skeletons", deep)[::2], "nested")
    toml = tmp_path / "deep.toml"
    toml.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    one_line_error(*cli("index", lib, "--out", tmp_path / "i3", "--skeletons", toml)[::2], "TOML")
    # A corrupt, deeply nested manifest: query reports it, index rebuilds it.
    (out / MANIFEST).write_text("[" * 100_000 + "]" * 100_000)
    one_line_error(*cli("query", out, tmp_path / "q.json")[::2], "nested", "rebuild")
    rc, _, err = cli("index", lib, "--out", out, "--quiet")
    assert rc == 0, err
    assert len(load_index(out)) == 3


def test_6_huge_integer_in_key_poses(built, tmp_path):
    _, out, _ = built
    q = tmp_path / "big.json"
    q.write_text('{"clip": "a.bvh", "key_poses": [[' + "9" * 5000 + "]]}")
    one_line_error(*cli("query", out, q)[::2], "5000 digits")
    q.write_text('{"clip": "a.bvh", "key_poses": [[' + "9" * 30 + "]]}")  # parses; out of range
    one_line_error(*cli("query", out, q)[::2], "out of range")


# --- 7. names too long ------------------------------------------------------------------------------

def test_7_clip_name_longer_than_255(built, tmp_path):
    _, out, _ = built
    q = tmp_path / "long.json"
    q.write_text(json.dumps({"clip": "a" * 300 + ".bvh", "key_poses": [[1]]}))
    one_line_error(*cli("query", out, q)[::2], "file name too long")
    (tmp_path / "l.csv").write_text("file,label\na.bvh,x\n")
    rc, _, err = cli("eval", out, tmp_path / ("q" * 300 + ".json"), "--labels", tmp_path / "l.csv")
    one_line_error(rc, err, "file name too long")


# --- 8. mocapsphere-render --out ---------------------------------------------------------------------

@pytest.mark.parametrize("out, words", [("DIR", "is a folder"), ("f.xyz", "cannot write '.xyz'"),
                                        ("missing/f.png", "does not exist")])
def test_8_render_out_checked_before_rendering(lib, tmp_path, out, words):
    (tmp_path / "DIR").mkdir()
    rc, _, err = cli("frame", lib / "a.bvh", "--frame", "1", "--out", tmp_path / out,
                     module="app.render.cli", cwd=Path(__file__).resolve().parents[1])
    one_line_error(rc, err, words)
    rc, _, err = cli("play", lib / "a.bvh", "--out", tmp_path / "x.jpg", module="app.render.cli",
                     cwd=Path(__file__).resolve().parents[1])
    one_line_error(rc, err, "cannot write '.jpg'")


# --- 9. symlinks ----------------------------------------------------------------------------------

def test_9_broken_and_looping_symlinks_are_named(lib, tmp_path):
    os.symlink("nowhere.bvh", lib / "broken.bvh")
    os.symlink("loop.bvh", lib / "loop.bvh")
    rc, out, err = cli("index", lib, "--out", tmp_path / "idx", "--quiet")
    assert rc == 0 and "Traceback" not in err + out and "Errno" not in err + out
    # Discovery counts them in the summary (issue 10), each under its own reason.
    assert "1 broken symlink: target missing (e.g. broken.bvh)" in out
    assert "1 looping symlink: the link leads back to itself (e.g. loop.bvh)" in out
    # Read directly (a query clip, or a link that breaks between discovery and reading), the
    # reader names them too.
    from mocapsphere_core.clipfeatures import read_clip_features

    with pytest.raises(MocapError, match=r"broken symlink \(points to nowhere.bvh"):
        read_clip_features(lib / "broken.bvh")
    q = tmp_path / "ql.json"
    q.write_text(json.dumps({"clip": "loop.bvh", "key_poses": [[1]]}))
    one_line_error(*cli("query", tmp_path / "idx", q)[::2], "symlink loop")


# --- 10. a manifest with recomputed checksums -------------------------------------------------------

def _reseal(out: Path, edit) -> None:
    """Edit the manifest, then recompute its checksum as the index writer does."""
    manifest = json.loads((out / MANIFEST).read_text())
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    edit(body)
    text = json.dumps(body, indent=1)
    sealed = {"manifest_sha256": hashlib.sha256(text.encode()).hexdigest(), **body}
    (out / MANIFEST).write_text(json.dumps(sealed, indent=1))


EDITS = {
    "negative frames": lambda b: b["motions"][0].update(frames=-5),
    "frames 1e30": lambda b: b["motions"][0].update(frames=10 ** 30),
    "string frames": lambda b: b["motions"][0].update(frames="8"),
    "null frames": lambda b: b["motions"][0].update(frames=None),
    "1-D shape": lambda b: b["arrays"]["features"].update(shape=[24]),
    "channels shape rows": lambda b: b["arrays"]["channels"].update(shape=[3, 4]),
    "arrays a list": lambda b: b.update(arrays=[1]),
    "integer path": lambda b: b["motions"][0].update(path=7),
    "integer data_dir": lambda b: b.update(data_dir=3),
    "path escape": lambda b: b["motions"][0].update(path="../../etc/passwd"),
    "features file elsewhere": lambda b: b["arrays"]["features"].update(file="/etc/passwd"),
    "huge version": lambda b: b["arrays"]["features"].update(version=10 ** 30),
    "motions not a list": lambda b: b.update(motions={"a": 1}),
    "settings a list": lambda b: b.update(settings=[1]),
    "first_frame too big": lambda b: b["motions"][0].update(first_frame=99),
    "unknown motion field": lambda b: b["motions"][0].update(extra=1),
    "skipped a bool": lambda b: b.update(skipped=True),
    "skipped rows of strings": lambda b: b.update(skipped=["x"]),
    "fps_table a bool": lambda b: b["settings"].update(fps_table=True),
    "speeds a list": lambda b: b["motions"][0].update(speeds=[1, 2]),
    "string inode": lambda b: b["motions"][0].update(inode="7"),
    "negative inode": lambda b: b["motions"][0].update(inode=-1),
    "float seen_ns": lambda b: b["motions"][0].update(seen_ns=1.5),
    "rate notes a dict": lambda b: b.update(rate_contradictions={"a": 1}),
    "rate note without fps": lambda b: b.update(rate_contradictions=[{"path": "a.bvh", "likely_fps": 120,
                                                                      "limb_ratio": 4.0, "root_ratio": None}]),
    "rate note fps 0": lambda b: b.update(rate_contradictions=[{"path": "a.bvh", "fps": 0, "likely_fps": 120,
                                                                 "limb_ratio": 4.0, "root_ratio": None}]),
}


@pytest.mark.parametrize("edit", list(EDITS))
def test_10_resealed_manifest_fields_are_validated(built, tmp_path, edit):
    lib, out, _ = built
    _reseal(out, EDITS[edit])
    line = one_line_error(*cli("query", out, tmp_path / "q.json")[::2], "invalid manifest", "rebuild")
    assert "manifest.json" in line
    rc, _, err = cli("index", lib, "--out", out, "--quiet")  # rebuilt from the library
    assert rc == 0, err
    assert len(load_index(out)) == 3


# --- 11. names that are not UTF-8 or hold control characters -------------------------------------

def test_11_odd_names_are_printed_escaped(tmp_path):
    lib = tmp_path / "lib"
    humanoid_file(lib / "a.bvh", seed=1)
    humanoid_file(Path(os.fsdecode(bytes(lib) + b"/bad\xff.bvh")), seed=2)
    evil = os.fsdecode(bytes(lib) + b"/evil\nmocapsphere: fake.bvh")
    Path(evil).write_text("junk")
    env = {"PYTHONIOENCODING": "utf-8:strict"}
    rc, out_text, err = cli("index", lib, "--out", tmp_path / "idx", "--quiet", env=env)
    assert rc == 1 and "Traceback" not in err
    assert err.count("\n") == 1 and "evil\\nmocapsphere: fake.bvh" in err  # one line, escaped
    q = tmp_path / "q.json"
    q.write_text(json.dumps(QUERY))
    for encoding in ("utf-8:strict", "ascii:strict"):
        rc, out_text, err = cli("query", tmp_path / "idx", q, env={"PYTHONIOENCODING": encoding})
        assert rc == 0 and "Traceback" not in err, err
        assert "bad\\xff.bvh" in out_text


# --- 12. deltas beyond float32 ---------------------------------------------------------------------

def test_12_delta_and_radius_scale_beyond_float32(built, tmp_path):
    _, out, _ = built
    one_line_error(*cli("query", out, tmp_path / "q.json", "--delta", "1e39")[::2], "3.4e+38")
    for field, value in (("delta", 1e308), ("delta", 1e-300), ("radius_scale", 1e38)):
        q = tmp_path / "q12.json"
        body = dict(QUERY, **{field: value})
        if field == "radius_scale":
            body["method"] = "robust"
        q.write_text(json.dumps(body))
        one_line_error(*cli("query", out, q)[::2], field, "finite in float32")
    q.write_text(json.dumps(dict(QUERY, delta=3e38)))  # the largest finite deltas still work: all covered
    rc, text, err = cli("query", out, q, "--json")
    assert rc == 0, err
    result = json.loads(text)
    assert all(np.isfinite(r["score"]) for r in result["results"])
    assert all(s[0] >= 1 for r in result["results"] for s in r["segments"])  # frame 0 (T-pose) never


# --- argument errors are one line too ----------------------------------------------------------

@pytest.mark.parametrize("args", [("index",), ("index", "x", "--workers", "0"), ("index", "x", "--workers", "abc"),
                                  ("query", "x"), ("bogus",), ("eval", "i", "q", "--labels", "")])
def test_argument_errors_are_one_line(args):
    rc, _, err = cli(*args)
    one_line_error(rc, err, "error:")


# --- 16. memory at scale -----------------------------------------------------------------------------

def long_file(path: Path, repeats: int) -> Path:
    """A valid BVH whose 100 synthetic frame lines are repeated ``repeats`` times."""
    root = syn.humanoid("cmu_cgspeed_mb")
    head, _, _ = syn.write_bvh(root, syn.tpose_motion(root, 1)).partition("MOTION")
    path.parent.mkdir(parents=True, exist_ok=True)
    motion = syn.tpose_motion(root, 100)
    motion[:, 3:] += np.random.default_rng(0).uniform(-30, 30, (100, motion.shape[1] - 3))
    lines = syn.write_bvh(root, motion).split("Frame Time:")[1].split("\n", 1)[1].strip() + "\n"
    with open(path, "w") as fh:
        fh.write(f"{head}MOTION\nFrames: {100 * repeats}\nFrame Time: 0.008333\n")
        for _ in range(repeats):
            fh.write(lines)
    return path


def test_16_blockwise_features_equal_the_whole_file_path(tmp_path):
    from mocapsphere_core.bvh import parse_bvh
    from mocapsphere_core.clipfeatures import features_from_bytes
    from mocapsphere_core.motion import motion_from_bvh

    raw = long_file(tmp_path / "long.bvh", 20).read_bytes()
    whole = motion_from_bvh(parse_bvh(raw, "long.bvh"), positions=False)
    for block in (4000, 7919, 1 << 30):  # many blocks, an odd size, one block
        clip = features_from_bytes(raw, "long.bvh", block_bytes=block)
        assert np.array_equal(clip.features, whole.features)
        assert (clip.first_frame, clip.skeleton, clip.frame_time) == (whole.first_frame, whole.roles.kind,
                                                                      whole.frame_time)
    from mocapsphere_core.frame_arrays import compute_frame_arrays, source_from_clip, source_from_motion

    expected = compute_frame_arrays(source_from_motion(whole))  # every registered frame array
    got = compute_frame_arrays(source_from_clip(features_from_bytes(raw, "long.bvh", block_bytes=4000)))
    assert expected.keys() == got.keys() and all(np.array_equal(expected[k], got[k]) for k in expected)
    source = source_from_clip(features_from_bytes(raw, "long.bvh", block_bytes=4000))
    all_positions = motion_from_bvh(parse_bvh(raw, "long.bvh")).positions
    assert np.array_equal(source.positions(), all_positions)
    from mocapsphere_core.clipfeatures import read_clip_features  # bytes dropped: read again on demand

    assert np.array_equal(source_from_clip(read_clip_features(tmp_path / "long.bvh")).positions(), all_positions)
    bad = raw[:-40] + b" oops\n"  # a bad last line, many blocks
    with pytest.raises(MocapError) as whole_err:
        parse_bvh(bad, "long.bvh")
    with pytest.raises(MocapError) as block_err:
        features_from_bytes(bad, "long.bvh", block_bytes=4000)
    assert str(block_err.value) == str(whole_err.value)


PEAK = """
import os, sys, resource
from mocapsphere_core.index import build_index
build_index(sys.argv[1], sys.argv[2], workers=1)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def test_16_indexing_peak_memory_is_about_the_file_size(tmp_path):
    """Peak RSS of indexing one long file, minus that of a tiny one: at most 2x the file's size
    (it was 5.9x: float64 motion array, world rotations and positions of every frame at once)."""
    big = long_file(tmp_path / "big" / "long.bvh", 600)  # 60k frames, ~45 MB
    humanoid_file(tmp_path / "tiny" / "t.bvh")
    peaks = {}
    for name in ("tiny", "big"):
        proc = subprocess.run([sys.executable, "-c", PEAK, tmp_path / name, tmp_path / f"idx-{name}"],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        peaks[name] = int(proc.stdout.split()[-1]) * 1024
    size = big.stat().st_size
    growth = peaks["big"] - peaks["tiny"]
    print(f"file {size / 1e6:.0f} MB, peak growth {growth / 1e6:.0f} MB = {growth / size:.2f}x")
    assert growth < 2.0 * size


def test_16_files_that_cannot_fit_are_refused_with_their_size(tmp_path):
    lib = tmp_path / "lib"
    humanoid_file(lib / "a.bvh")
    with open(lib / "huge.bvh", "wb") as fh:  # sparse: no disk used
        fh.truncate(40 << 30)
    with open(lib / "zeros.bvh", "wb") as fh:
        fh.truncate(2 << 30)
    rc, _, err = cli("index", lib, "--out", tmp_path / "idx", "--quiet", timeout=60)
    assert rc == 1 and "Traceback" not in err and "MemoryError" not in err
    huge = next(line for line in err.splitlines() if "huge.bvh" in line)
    assert "42.9 GB" in huge and "of memory" in huge
    zeros = next(line for line in err.splitlines() if "zeros.bvh" in line)
    assert "NUL bytes" in zeros
    q = tmp_path / "q.json"
    q.write_text(json.dumps({"clip": "huge.bvh", "key_poses": [[1]]}))
    one_line_error(*cli("query", tmp_path / "idx", q)[::2], "42.9 GB", "memory")


def test_16_arrays_that_cannot_fit_are_refused_before_allocation(tmp_path, monkeypatch):
    """The memory check also guards what a file's frames need (the motion array, the features),
    naming the sizes: here the memory available is made tiny."""
    import mocapsphere_core.safe_io as safe_io
    from mocapsphere_core.bvh import read_bvh
    from mocapsphere_core.clipfeatures import read_clip_features

    path = humanoid_file(tmp_path / "a.bvh", frames=50)
    monkeypatch.setattr(safe_io, "available_memory", lambda: 4000)
    with pytest.raises(MocapError, match=r"needs ~.* of memory, only 4.0 KB is available") as err:
        read_bvh(path)
    assert str(path) in str(err.value)
    with pytest.raises(MocapError, match="of memory"):
        read_clip_features(path)
    # Compact text ("0 0 0 ..."): 2 bytes per value become 8 in the float64 motion array, so the file
    # fits where its array does not: that check names the frames and channels.
    root = syn.humanoid("cmu_cgspeed_mb")
    compact = syn.write_file(tmp_path / "compact.bvh", syn.write_bvh(root, syn.tpose_motion(root, 2000),
                                                                     number_format="%d"))
    monkeypatch.setattr(safe_io, "available_memory", lambda: compact.stat().st_size * 3)
    with pytest.raises(MocapError, match=r"the motion array \(2000 frames x \d+ channels\) needs"):
        read_bvh(compact)
