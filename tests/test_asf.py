"""ASF/AMC: units, root settings, axis frames, dof orders, pairing, the shared CMU pair, and the
same trial written out as BVH giving the same features; mixed folders; hostile AMC."""

from __future__ import annotations

import gzip
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core.asf import parse_amc, parse_asf, read_asf_amc, reference_positions, zyx_euler, _rotation
from mocapsphere_core.bvh import parse_bvh
from mocapsphere_core.errors import MocapError
from mocapsphere_core.index import build_index
from mocapsphere_core.kinematics import world_positions
from mocapsphere_core.motion import load_motion, motion_from_bvh
from mocapsphere_core.readers import find_asf, read_motion_file

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "asf-amc"
ROOT = Path(__file__).resolve().parents[1]

ASF = """# a tiny two-bone arm on a root
:version 1.10
:units
  mass 1.0
  length 0.5
  angle {angle}
:root
   order TX TY TZ RZ RY RX
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name upper
     direction 1 0 0
     length 2
     axis 0 0 {axis}  XYZ
    dof rz
    limits (-180 180)
  end
  begin
     id 2
     name lower
     direction 1 0 0
     length 1
     axis 0 0 0 XYZ
    dof ry rx
  end
:hierarchy
  begin
    root upper
    upper lower
  end
"""


def _amc(rows, angle_header=":DEGREES"):
    text = [":FULLY-SPECIFIED", angle_header]
    for i, (root, upper, lower) in enumerate(rows, start=1):
        text += [str(i), "root " + " ".join(map(str, root)), "upper " + " ".join(map(str, upper)),
                 "lower " + " ".join(map(str, lower))]
    return "\r\n".join(text) + "\r\n"


def test_units_axis_and_dof_order_known_answer():
    asf = parse_asf(ASF.format(angle="deg", axis=0))
    # root at (1, 2, 3) file units -> (2, 4, 6) after the 0.5 length unit; upper turns 90 deg about z
    values, frames = parse_amc(_amc([((1, 2, 3, 0, 0, 0), (90,), (0, 0))]), asf)
    bvh = read_asf_amc(_amc([((1, 2, 3, 0, 0, 0), (90,), (0, 0))]).encode(), asf, "t.amc")
    pos = world_positions(bvh)[0]
    assert bvh.hierarchy.names == ("root", "upper", "lower") and frames == 1
    assert np.allclose(pos[0], [2, 4, 6]) and np.allclose(pos[1], [2, 4, 6])
    assert np.allclose(pos[2], [2, 4 + 4, 6])  # upper (length 2 / 0.5 = 4) points up after 90 deg about z
    assert np.allclose(bvh.hierarchy.end_sites[2], [2, 0, 0])
    assert bvh.frame_time == pytest.approx(1 / 120)


def test_axis_frame_conjugates_the_rotation():
    """With axis z=90, a dof rotation about the bone's local x is a rotation about global y."""
    asf = parse_asf(ASF.format(angle="deg", axis=90))
    amc = _amc([((0, 0, 0, 0, 0, 0), (0,), (0, 0))])
    rest = world_positions(read_asf_amc(amc.encode(), asf, "a.amc"))[0]
    amc = _amc([((0, 0, 0, 0, 0, 0), (0,), (0, 90))])  # lower: ry=0, rx=90 about its local x
    bent = read_asf_amc(amc.encode(), asf, "a.amc")
    pos = world_positions(bent)[0]
    # lower starts at (4, 0, 0) and its end site would rotate: check via the reference path
    values, _ = parse_amc(amc, asf)
    ref = reference_positions(asf, values)
    assert np.allclose(pos[2], ref["lower"][0]) and np.allclose(rest[2], [4, 0, 0])
    c = _rotation(np.array([0, 0, 90.0]), "XYZ")
    m = _rotation(np.array([0, 90.0]), "YX")
    local = c @ m @ c.T
    assert np.allclose(local @ [0, 1, 0], [0, 1, 0], atol=1e-12)  # local x is global y: y stays


def test_radians_give_the_same_motion():
    deg = parse_asf(ASF.format(angle="deg", axis=30))
    rad = parse_asf(ASF.format(angle="rad", axis=np.radians(30)))
    rows_deg = [((0, 1, 0, 10, 20, 30), (40,), (50, 60))]
    rows_rad = [((0, 1, 0, *np.radians([10, 20, 30])), (np.radians(40),), tuple(np.radians([50, 60])))]
    a = world_positions(read_asf_amc(_amc(rows_deg).encode(), deg, "d.amc"))
    b = world_positions(read_asf_amc(_amc(rows_rad, ":RADIANS").encode(), rad, "r.amc"))
    assert np.allclose(a, b, atol=1e-9)


def test_euler_round_trip_including_gimbal_lock():
    rng = np.random.default_rng(0)
    angles = rng.uniform(-180, 180, (200, 3))
    angles[:5, 1] = 90.0
    r = _rotation(angles[:, ::-1], "XYZ")  # x, then y, then z = Rz Ry Rx
    back = zyx_euler(r)
    assert np.allclose(_rotation(back[:, ::-1], "XYZ"), r, atol=1e-9)


@pytest.mark.parametrize("amc, words", [
    ("1\nroot 0 0 0 0 0 0\nupper 1\n", "no values for bones lower"),
    ("1\nroot 0 0 0 0 0 0\nupper 1 2\nlower 0 0\n", "upper has 2 values"),
    ("1\nroot 0 0 0 0 0 0\nupper 1\nlower 0 0\n2\nroot 0 0 0 0 0 0\nlower 0 0\nupper 1\n", "where frame 1 has"),
    ("1\nroot 0 0 0 0 0 0\nupper x\nlower 0 0\n", "'x' is not a number"),
    ("1\nroot 0 0 0 0 0 0\nupper nan\nlower 0 0\n", "NaN"),
    ("1\nroot 0 0 0 0 0 0\nupper 1\nlower 0 0\n3\nroot 0 0 0 0 0 0\nupper 1\nlower 0 0\n", "out of sequence"),
    ("1\nroot 0 0 0 0 0 0\nupper 1\nlower 0 0\nhand 3\n", "not in the skeleton"),
    (":FULLY-SPECIFIED\n", "no frames"),
    ("1\nroot 0 0 0 0 0 0\nupper " + "1" * 5000 + "\nlower 0 0\n", "line of 5006 bytes"),
    ("99999999999999999999\nroot 0 0 0 0 0 0\nupper 1\nlower 0 0\n", "frame number too large"),
    ("1\nroot 0 0 0 0 0 0\nupper 1\nlower 0 0\n\n# note\n2\nroot 0 0 0 0 0 0\nupper 1\nlower 0 0 0\n",
     "lower has 3 values"),
    ("1\nroot 0 0 0 0 0 0\nupper 1\nlower 0 0\n2\nroot 0 0 0 0 0 0\nupper 1\n",
     "frame 2 has 2 bone lines, frame 1 has 3"),
])
def test_bad_amc_is_a_located_error(amc, words):
    asf = parse_asf(ASF.format(angle="deg", axis=0))
    with pytest.raises(MocapError, match=words) as info:
        read_asf_amc(amc.encode(), asf, "bad.amc")
    assert info.value.path == "bad.amc"


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace("angle deg", "angle grad"), "angle unit"),
    (lambda t: t.replace("    dof rz", "    dof tx"), "not supported"),
    (lambda t: t.replace("upper lower", "upper lower hand"), "does not define"),
    (lambda t: t.replace("    upper lower\n", ""), "not reached"),
    (lambda t: t.replace("  end\n:hierarchy", ":hierarchy", 1), "'begin' inside a bone|ends inside"),
    (lambda t: t.split(":hierarchy")[0], "not an ASF"),
])
def test_bad_asf(edit, words):
    with pytest.raises(MocapError, match=words):
        parse_asf(edit(ASF.format(angle="deg", axis=0)), "bad.asf")


def test_pairing_rules(tmp_path):
    asf_text = ASF.format(angle="deg", axis=0)
    amc_text = _amc([((0, 0, 0, 0, 0, 0), (10,), (0, 0))] * 3)
    one = tmp_path / "one"
    syn.write_file(one / "07_02.amc", amc_text)
    syn.write_file(one / "whatever.ASF", asf_text)
    assert find_asf(one / "07_02.amc").name == "whatever.ASF"  # the only .asf there
    syn.write_file(one / "07.asf", asf_text)
    assert find_asf(one / "07_02.amc").name == "07.asf"  # SS.asf for SS_TT.amc
    two = tmp_path / "two"
    syn.write_file(two / "x_01.amc", amc_text)
    syn.write_file(two / "a.asf", asf_text)
    syn.write_file(two / "b.asf", asf_text)
    with pytest.raises(MocapError, match="pass --asf"):
        find_asf(two / "x_01.amc")
    assert find_asf(two / "x_01.amc", tmp_path / "one" / "07.asf").name == "07.asf"
    assert read_motion_file(two / "x_01.amc", asf=one / "07.asf")[1].num_frames == 3


@pytest.mark.shared_data
def test_shared_pair_matches_the_direct_formula_and_a_written_bvh(tmp_path):
    if not SHARED.is_dir():
        pytest.skip("no ../shared/data/asf-amc")
    motion = load_motion(SHARED / "11_01.amc")
    assert motion.roles.kind == "cmu_asf" and motion.num_frames == 597
    assert motion.frame_time == pytest.approx(1 / 120) and np.isfinite(motion.features).all()
    asf = parse_asf((SHARED / "11.asf").read_bytes(), SHARED / "11.asf")
    values, _ = parse_amc((SHARED / "11_01.amc").read_bytes(), asf)
    ref = reference_positions(asf, values)
    for j, name in enumerate(motion.names):
        assert np.allclose(motion.positions[:, j], ref[name], atol=1e-9), name
    # The same trial as a BVH file (written from the AMC), read by the BVH reader.
    text = _bvh_text(motion.bvh)
    bvh = parse_bvh(text, "11_01.bvh")
    again = motion_from_bvh(bvh)
    assert again.roles.kind == "cmu_asf"
    assert np.abs(again.features - motion.features).max() < 1e-5
    # The soccer kick: the kicking (right) lower leg swings through a wide arc, the figure stands ~1.6 m.
    height = motion.positions[0, :, 1].max() - motion.positions[0, :, 1].min()
    assert 55 < height < 75  # inches (length unit 0.45 undone): a ~1.55 m person
    rk = motion.features[:, 9:12]
    assert np.degrees(np.arccos(np.clip(rk @ rk.mean(0) / np.linalg.norm(rk.mean(0)), -1, 1))).max() > 60


def _bvh_text(bvh) -> str:
    h = bvh.hierarchy
    nodes = []
    for j, name in enumerate(h.names):
        node = syn.joint(name, h.offsets[j], h.channels[j] if h.channels[j] else ())
        if not np.isnan(h.end_sites[j, 0]):
            node.end_site = tuple(h.end_sites[j])
        nodes.append(node)
        if h.parents[j] >= 0:
            nodes[h.parents[j]].children.append(node)
    return syn.write_bvh(nodes[0], bvh.motion, bvh.frame_time, number_format="%.9f")


@pytest.mark.shared_data
def test_mixed_folder_with_gzip_indexes_both_and_queries_an_amc_clip(tmp_path):
    if not SHARED.is_dir():
        pytest.skip("no ../shared/data/asf-amc")
    lib = tmp_path / "lib"
    (lib / "amc").mkdir(parents=True)
    shutil.copy(SHARED / "11.asf", lib / "amc" / "11.asf")
    (lib / "amc" / "11_01.AMC.gz").write_bytes(gzip.compress((SHARED / "11_01.amc").read_bytes()))
    shutil.copy(SHARED / "11_01.amc", lib / "amc" / "11_02.amc")
    motion = load_motion(SHARED / "11_01.amc")
    syn.write_file(lib / "bvh" / "kick.bvh", _bvh_text(motion.bvh))
    (lib / "bvh" / "kick2.bvh.gz").write_bytes(gzip.compress(_bvh_text(motion.bvh).encode()))
    syn.write_file(lib / "other" / "take.fbx", "x")
    syn.write_file(lib / "other" / "take2.FBX", "x")
    syn.write_file(lib / "other" / "markers.c3d", "x")
    (lib / "link").symlink_to(lib / "other")
    index = build_index(lib, tmp_path / "idx", workers=1)
    assert [e.path for e in index.entries] == ["amc/11_01.AMC.gz", "amc/11_02.amc", "bvh/kick.bvh", "bvh/kick2.bvh.gz"]
    assert not index.errors
    feats = [index.motion_features(i) for i in range(4)]
    assert np.abs(feats[0] - feats[2]).max() < 1e-5 and np.array_equal(feats[0], feats[1])
    skipped = {(r["what"], r["reason"]): r["count"] for r in index.skipped}
    assert skipped == {(".fbx files", "format not supported"): 2, (".c3d files", "format not supported"): 1,
                       ("symlinks to folders", "not followed"): 1}
    # the CLI prints them, and a query whose clip is an .amc runs
    query = syn.write_file(tmp_path / "q.json", '{"clip": "amc/11_02.amc", "key_poses": [[100], [200], [300]]}')
    env_py = [sys.executable, "-m", "mocapsphere_core.cli"]
    out = subprocess.run([*env_py, "index", str(lib), "--out", str(tmp_path / "idx"), "--quiet"],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "not read: 2 .fbx files: format not supported" in out.stdout
    assert "not read: 1 symlink to a folder: not followed" in out.stdout
    out = subprocess.run([*env_py, "query", str(tmp_path / "idx"), str(query), "--json"],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    import json
    results = {r["file"]: r["match"] for r in json.loads(out.stdout)["results"]}
    assert results.get("amc/11_02.amc") == "similar" and results.get("bvh/kick.bvh") == "similar"


def test_gzip_hostile(tmp_path):
    root = syn.humanoid("mixamo")
    text = syn.write_bvh(root, syn.tpose_motion(root, 3))
    good = tmp_path / "a.bvh.gz"
    good.write_bytes(gzip.compress(text.encode()))
    assert read_motion_file(good)[1].num_frames == 3
    for name, data, words in (("b.bvh.gz", text.encode(), "not gzip"),
                              ("c.bvh.gz", gzip.compress(text.encode())[:-20], "truncated|corrupt"),
                              ("d.bvh.gz", gzip.compress(b"\x00" * 1000), "binary")):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(MocapError, match=words):
            read_motion_file(tmp_path / name)


@pytest.mark.parametrize("byte", [b"\x0b", b"\x0c", b"\x01", b"\x7f"])
def test_a_control_byte_in_amc_frame_data_is_named_with_its_line(byte):
    """A vertical tab or form feed inside a number passed the per-line value count (spaces) and then
    split the number in two, so the values no longer filled the table (a ValueError from numpy, found
    by fuzzing the shared ASF/AMC pair); every control byte is now a located MocapError."""
    asf = parse_asf(ASF.format(angle="deg", axis=0))
    amc = ":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 0 0 0 0\nupper 1\nlower 0 0\n2\nroot 0 0 0 0 0 0\nupper 1" + \
        byte.decode("latin-1") + "5\nlower 0 0\n"
    with pytest.raises(MocapError, match=f"byte 0x{byte[0]:02x} in frame data") as info:
        read_asf_amc(amc.encode("latin-1"), asf, "bad.amc")
    assert (info.value.path, info.value.line) == ("bad.amc", 9)  # the second frame's upper line


def test_mutated_amc_only_ever_raises_mocap_error():
    """Random byte edits, deletions and truncations of an AMC: parsed, or a MocapError; nothing else."""
    asf = parse_asf(ASF.format(angle="deg", axis=10))
    rng = np.random.default_rng(11)
    base = _amc([((i, 1, 2, 3, 4, 5), (i,), (1, 2)) for i in range(40)]).encode()
    alphabet = b"0123456789 .-e\n\r\tx#:\x00\xff\x0b\x0c"
    outcomes = {"ok": 0, "error": 0}
    for _ in range(400):
        data = bytearray(base)
        for _ in range(int(rng.integers(1, 6))):
            op, at = rng.integers(0, 3), int(rng.integers(0, max(len(data), 1)))
            if op == 0:
                data[at] = alphabet[int(rng.integers(0, len(alphabet)))]
            elif op == 1:
                del data[at:at + int(rng.integers(1, 20))]
            else:
                data = data[:at]
        try:
            bvh = read_asf_amc(bytes(data), asf, "m.amc")
            assert np.isfinite(bvh.motion).all()
            outcomes["ok"] += 1
        except MocapError as exc:
            assert exc.path == "m.amc" and exc.reason
            outcomes["error"] += 1
    assert outcomes["ok"] > 0 and outcomes["error"] > 0


@pytest.mark.shared_data
def test_the_shared_asf_amc_pair_mutated_only_ever_raises_mocap_error():
    """The real CMU pair (``../shared/data/asf-amc``: 62 values per frame, 29 bones), its ASF or its
    first 40 AMC frames mutated (byte edits including control bytes, keyword and bad-number insertions,
    deletions, truncations, one to three stacked): parsed into finite features, or a MocapError with the
    path; nothing else, and no numpy overflow warning on the way. ``MOCAPSPHERE_FUZZ_CASES`` / 6 cases
    (500 by default). Found by it: a vertical tab in a number raised numpy's ValueError (3 of 14,882
    cases), and a bone direction of (1e200, 0, 0) overflowed its norm and became (0, 0, 0)."""
    import os
    import random

    folder = Path(__file__).resolve().parents[2] / "shared" / "data" / "asf-amc"
    if not (folder / "11.asf").is_file():
        pytest.skip("../shared/data/asf-amc not present")
    asf_text = (folder / "11.asf").read_bytes()
    amc_lines = (folder / "11_01.amc").read_bytes().split(b"\n")
    first = next(i for i, line in enumerate(amc_lines) if line.strip() == b"1")
    amc_text = b"\n".join(amc_lines[:first + 40 * 30]) + b"\n"  # the header and 40 frames of 29 bones + 1
    rng = random.Random(int(os.environ.get("MOCAPSPHERE_FUZZ_SEED", "0")))
    tokens = [b"nan", b"inf", b"1e400", b"", b":", b"begin", b"end", b"\x00", b"\xff", b"\x0b", b"\x0c", b"root",
              b"lfemur", b"dof rx", b"limits (-inf inf)", b"length 0", b"axis 0 0 0 XYZ", b"1" * 300, b":DEGREES"]

    def mutate(data: bytes) -> bytes:
        out = bytearray(data)
        for _ in range(rng.randint(1, 3)):
            if not out:
                break
            at, op = rng.randrange(len(out)), rng.randrange(4)
            if op == 0:
                out[at] = rng.randrange(256)
            elif op == 1:
                del out[at:at + rng.randint(1, 100)]
            elif op == 2:
                out[at:at] = rng.choice(tokens)
            else:
                del out[at:]
        return bytes(out)

    outcomes = {"ok": 0, "error": 0}
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # an overflow is a silent wrong answer, not a result
        for _ in range(max(60, int(os.environ.get("MOCAPSPHERE_FUZZ_CASES", "3000")) // 6)):
            asf_bytes, amc_bytes = (mutate(asf_text), amc_text) if rng.random() < 0.5 else (asf_text, mutate(amc_text))
            try:
                bvh = read_asf_amc(amc_bytes, parse_asf(asf_bytes, "11.asf"), "11_01.amc")
                assert np.isfinite(bvh.motion).all()
                assert np.isfinite(motion_from_bvh(bvh).features).all()
                outcomes["ok"] += 1
            except MocapError as exc:
                assert exc.path in ("11.asf", "11_01.amc") and exc.reason
                outcomes["error"] += 1
    assert outcomes["ok"] > 0 and outcomes["error"] > 0


@pytest.mark.gl
@pytest.mark.shared_data
def test_render_an_amc_frame(tmp_path):
    """`mocapsphere-render frame CLIP.amc` draws the figure (the AMC's skeleton found beside it)."""
    if not SHARED.is_dir():
        pytest.skip("no ../shared/data/asf-amc")
    png = tmp_path / "kick.png"
    out = subprocess.run([sys.executable, "-m", "app.render.cli", "frame", str(SHARED / "11_01.amc"), "--frame", "300",
                          "--out", str(png), "--size", "320x240"], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    from PIL import Image
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert (np.abs(img - [31, 100, 170]).sum(-1) < 120).sum() > 100


def test_gzip_bomb_is_capped(tmp_path, monkeypatch):
    import mocapsphere_core.readers as readers

    monkeypatch.setattr(readers, "MAX_DECOMPRESSED", 1 << 20)
    bomb = tmp_path / "bomb.bvh.gz"
    bomb.write_bytes(gzip.compress(b"HIERARCHY\n" + b" " * (4 << 20)))
    with pytest.raises(MocapError, match="decompresses to more than 1 MiB"):
        read_motion_file(bomb)


def test_an_edited_asf_re_reads_its_amc_files_and_an_unchanged_one_does_not(tmp_path, monkeypatch):
    if not SHARED.is_dir():
        pytest.skip("no ../shared/data/asf-amc")
    import mocapsphere_core.index as index_module

    lib = tmp_path / "lib"
    lib.mkdir()
    shutil.copy(SHARED / "11.asf", lib / "11.asf")
    shutil.copy(SHARED / "11_01.amc", lib / "11_01.amc")
    read: list[str] = []
    real = index_module._extract
    monkeypatch.setattr(index_module, "_extract", lambda task: (read.append(task[1]), real(task))[1])
    first = build_index(lib, tmp_path / "idx", workers=1)
    companion = first.entries[0].companion
    assert read == ["11_01.amc"] and companion["path"] == str((lib / "11.asf").resolve())
    build_index(lib, tmp_path / "idx", workers=1)  # nothing changed: reused
    assert read == ["11_01.amc"]
    # Turn one thigh bone's direction in the skeleton: the motion's features change, so it is re-read.
    text = (lib / "11.asf").read_text()
    start = text.index("name lfemur")
    at = text.index("direction", start)
    end = text.index("\n", at)
    (lib / "11.asf").write_text(text[:at] + "direction 0.3 -0.9 0.3" + text[end:])
    again = build_index(lib, tmp_path / "idx", workers=1)
    assert read == ["11_01.amc", "11_01.amc"]
    assert again.entries[0].companion["sha1"] != companion["sha1"]
    assert not np.array_equal(again.motion_features(0), first.motion_features(0))
