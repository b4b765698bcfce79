"""file_identity: an index run over a current library reads no library file (its status settles it),
and every way a file can change under the same size and mtime is still caught."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import types

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core import file_identity
from mocapsphere_core.index import MANIFEST, build_index

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# `mocapsphere index` in a fresh process, recording every file it opens below the library (Python's
# audit hook sees open() and os.open). argv: library, index, racy margin in ns ("default": unchanged).
INDEX_SCRIPT = r"""
import json, os, sys
library = os.path.realpath(sys.argv[1])
opened = []
def hook(event, args):
    if event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)):
        path = os.path.realpath(os.fsdecode(args[0]))
        if path.startswith(library + os.sep):
            opened.append(os.path.relpath(path, library))
sys.addaudithook(hook)
from mocapsphere_core import file_identity
if sys.argv[3] != "default":
    file_identity.RACY_NS = int(sys.argv[3])
from mocapsphere_core.cli import main
code = main(["index", sys.argv[1], "--out", sys.argv[2], "--workers", "1", "--quiet"] + sys.argv[4:])
print(json.dumps({"code": code, "opened": sorted(set(opened))}), file=sys.stderr)
"""


def humanoid_file(path, frames=6, seed=0):
    root = syn.humanoid("cmu_cgspeed_mb")
    motion = syn.tpose_motion(root, frames)
    rot = np.array([c.endswith("rotation") for n, _ in syn.flatten(root) for c in n.channels])
    motion[1:, rot] += np.random.default_rng(seed).uniform(-25, 25, (frames - 1, rot.sum()))
    return syn.write_file(path, syn.write_bvh(root, motion, 1 / 120))


@pytest.fixture
def library(tmp_path):
    data = tmp_path / "lib"
    for i in range(3):
        humanoid_file(data / f"m{i}.bvh", frames=6 + i, seed=i)
    return data


def run_index(library, out, racy="default", *extra):
    proc = subprocess.run([sys.executable, "-c", INDEX_SCRIPT, str(library), str(out), str(racy), *extra],
                          capture_output=True, text=True, timeout=120, cwd=ROOT,
                          env=dict(os.environ, PYTHONPATH=ROOT))
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stderr.strip().splitlines()[-1])


def folder_state(out):
    """``{name: (size, mtime_ns)}`` of the index folder's files."""
    return {p.name: (p.stat().st_size, p.stat().st_mtime_ns) for p in out.iterdir()}


def test_a_second_run_in_a_new_process_opens_no_library_file(library, tmp_path):
    out = tmp_path / "idx"
    first = run_index(library, out, 0)
    assert first["code"] == 0 and first["opened"] == ["m0.bvh", "m1.bvh", "m2.bvh"]  # read once each
    entries = json.loads((out / MANIFEST).read_text())["motions"]
    for e in entries:
        info = (library / e["path"]).stat()
        assert (e["ctime_ns"], e["inode"]) == (info.st_ctime_ns, info.st_ino) and e["seen_ns"] > info.st_ctime_ns
    before = folder_state(out)
    second = run_index(library, out, 0)
    assert second == {"code": 0, "opened": []}  # status trusted: nothing hashed, nothing parsed
    assert folder_state(out) == before  # and nothing written


def test_files_modified_moments_before_the_run_are_hashed_not_trusted(library, tmp_path):
    """Just written (within ``RACY_NS`` of the run that read them): each is hashed by the next run,
    which finds the same bytes and reads nothing else; nothing is rewritten, since even the status
    of that run would not be trusted yet."""
    out = tmp_path / "idx"
    run_index(library, out)
    before = folder_state(out)
    again = run_index(library, out)
    assert again["opened"] == ["m0.bvh", "m1.bvh", "m2.bvh"]  # hashed (file_identity.sha1_file)
    assert folder_state(out) == before


@pytest.mark.parametrize("change", ["mtime put back", "renamed over", "mode changed"])
def test_a_change_under_the_same_size_and_mtime_is_caught(library, tmp_path, change, monkeypatch):
    """Status trusted (margin 0), then the file changes in a way that keeps size and mtime: a content
    rewrite with the mtime put back (ctime moves), another file renamed over it (a new inode), a
    chmod (ctime moves: hashed, found unchanged, not parsed). The entry then records the new status."""
    out = tmp_path / "idx"
    run_index(library, out, 0)
    path = library / "m1.bvh"
    info = path.stat()
    if change == "mtime put back":
        text = path.read_text()
        last = text.rstrip("\n").rsplit("\n", 1)[1]
        path.write_text(text[: len(text) - len(last) - 1] + last.replace("1", "2", 1).replace("0", "3", 1) + "\n")
    elif change == "renamed over":
        other = library / "copy.tmpfile"
        other.write_bytes(path.read_bytes().replace(b"1", b"2", 1))
        os.replace(other, path)
    else:
        os.chmod(path, 0o600)
    os.utime(path, ns=(info.st_atime_ns, info.st_mtime_ns))
    assert (path.stat().st_size, path.stat().st_mtime_ns) == (info.st_size, info.st_mtime_ns)
    parsed = []
    monkeypatch.setattr(file_identity, "RACY_NS", 0)
    index = build_index(library, out, workers=1, progress=lambda done, total, rel: parsed.append(rel))
    assert parsed == ([] if change == "mode changed" else ["m1.bvh"])
    entry = index.entries[1]
    assert (entry.ctime_ns, entry.inode) == (path.stat().st_ctime_ns, path.stat().st_ino)


def test_an_index_without_status_fields_is_hashed_once_then_trusted(library, tmp_path, monkeypatch):
    """An index written before the status fields existed: the next run hashes every file, reads none,
    and writes only a new manifest naming the same array files; the run after that hashes nothing."""
    out = tmp_path / "idx"
    build_index(library, out, workers=1)
    manifest = json.loads((out / MANIFEST).read_text())
    for e in manifest["motions"]:
        for name in ("ctime_ns", "inode", "seen_ns"):
            del e[name]
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    manifest["manifest_sha256"] = hashlib.sha256(json.dumps(body, indent=1).encode()).hexdigest()
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1))
    arrays = {p.name: p.stat().st_mtime_ns for p in out.glob("*.npy")}
    monkeypatch.setattr(file_identity, "RACY_NS", 0)
    hashed = []
    real = file_identity.sha1_file
    monkeypatch.setattr(file_identity, "sha1_file", lambda p: hashed.append(p.name) or real(p))
    parsed = []
    index = build_index(library, out, workers=1, progress=lambda done, total, rel: parsed.append(rel))
    assert sorted(hashed) == ["m0.bvh", "m1.bvh", "m2.bvh"] and parsed == []
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.npy")} == arrays  # arrays not rewritten
    assert all(e.seen_ns is not None and e.inode is not None for e in index.entries)
    assert json.loads((out / MANIFEST).read_text())["motions"][0]["seen_ns"] == index.entries[0].seen_ns
    hashed.clear()
    build_index(library, out, workers=1, progress=lambda done, total, rel: parsed.append(rel))
    assert hashed == [] and parsed == []


def test_rehash_hashes_every_file(library, tmp_path):
    """``--rehash`` hashes every file, and writes nothing when every status was already trusted."""
    out = tmp_path / "idx"
    run_index(library, out, 0)
    assert run_index(library, out, 0)["opened"] == []
    before = folder_state(out)
    assert run_index(library, out, 0, "--rehash")["opened"] == ["m0.bvh", "m1.bvh", "m2.bvh"]
    assert folder_state(out) == before


def _stat(size=10, mtime=100, ctime=100, ino=7):
    return types.SimpleNamespace(st_size=size, st_mtime_ns=mtime, st_ctime_ns=ctime, st_ino=ino)


def _entry(seen, size=10, mtime=100, ctime=100, ino=7):
    return types.SimpleNamespace(size=size, mtime_ns=mtime, sha1="0" * 40, ctime_ns=ctime, inode=ino, seen_ns=seen)


def test_trusted_needs_every_field_and_the_margin():
    margin = file_identity.RACY_NS
    assert file_identity.trusted(_entry(100 + margin + 1), _stat())
    assert not file_identity.trusted(_entry(100 + margin), _stat())  # modified within the margin of the read
    assert not file_identity.trusted(_entry(100 + margin + 1, ctime=None), _stat())  # an older index
    assert not file_identity.trusted(_entry(None), _stat())
    for changed in (dict(size=11), dict(mtime=101), dict(ctime=101), dict(ino=8)):
        assert not file_identity.trusted(_entry(100 + margin + 1), _stat(**changed)), changed
    # ctime later than mtime (a chmod after the write) counts: the later of the two is what must be old
    assert not file_identity.trusted(_entry(100 + margin + 1, ctime=200), _stat(ctime=200))
