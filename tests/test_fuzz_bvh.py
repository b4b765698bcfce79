"""Hostile-input fuzz suite for the BVH reader (deterministic, seeded mutation engine).

Every case must end, within a bounded time and memory, in either a valid motion or the reader's own
:class:`MocapError` naming file, line and reason: never a bare IndexError/ValueError, never a hang,
never invented (zero-filled) frames. Each case goes through ``parse_bvh`` and, when that succeeds,
through ``motion_from_bvh`` (finite features or a MocapError).

Seeds are small: a real file's header plus a few frame lines from ``../shared/data`` (CMU and
Bandai; those cases are marked ``shared_data``) and synthetic humanoids of every built-in kind, so
thousands of cases run in seconds. Mutations: truncation anywhere, deleted / duplicated / swapped
lines, garbage tokens, NaN / inf / 1e400, wrong channel counts, ``Frames:`` far beyond the data
(10^12, 10^18), extra or short frame lines, binary junk, invalid UTF-8, changed line ends, one to
three of them stacked. Dedicated tests add ten thousand nested joints, empty files, a directory
and a FIFO, and an index run over a folder of fuzzed files.

Size: ``MOCAPSPHERE_FUZZ_CASES`` (default 3000, split between the seed sources; CI uses the
default). ``MOCAPSPHERE_FUZZ_SEED`` changes the mutation stream. A longer run::

    MOCAPSPHERE_FUZZ_CASES=200000 MOCAPSPHERE_FUZZ_SEED=7 .venv/bin/pytest tests/test_fuzz_bvh.py -s

A failure prints the case's source, number and mutations; the case is rebuilt from those alone.
"""

from __future__ import annotations

import collections
import os
import random
import re
import resource
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import synthetic as syn
from alarm import Hang, deadline
from mocapsphere_core.bvh import parse_bvh, read_bvh
from mocapsphere_core.errors import MocapError
from mocapsphere_core.motion import motion_from_bvh

CASES = int(os.environ.get("MOCAPSPHERE_FUZZ_CASES", "3000"))
SEED = int(os.environ.get("MOCAPSPHERE_FUZZ_SEED", "0"))
CASE_SECONDS = 5.0          # a case slower than this counts as a hang
MEMORY_GROWTH_MB = 400      # peak RSS growth allowed over a whole fuzz run
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
PATH = "fuzz.bvh"


# --- seeds -------------------------------------------------------------------------------------

def _real_seed(path: Path, frames: int = 3) -> bytes:
    """A real file's HIERARCHY plus its first frame lines, with Frames: fixed to match."""
    lines = path.read_bytes().replace(b"\r\n", b"\n").split(b"\n")
    motion = next(i for i, line in enumerate(lines) if line.strip() == b"MOTION")
    head = lines[: motion + 1] + [b"Frames: %d" % frames, lines[motion + 2]]
    return b"\n".join(head + lines[motion + 3: motion + 3 + frames]) + b"\n"


def real_seeds() -> list[bytes]:
    seeds = []
    for folder in ("cmu", "bandai1"):
        files = sorted((SHARED_DATA / folder / "bvh").glob("*.bvh"))
        seeds += [_real_seed(f) for f in files[:2]]
    return seeds


def synthetic_seeds() -> list[bytes]:
    rng = np.random.default_rng(5)
    seeds = []
    for kind in syn.HUMANOID_KINDS:
        root = syn.humanoid(kind, all_positions=(kind == "bandai_namco"))
        motion = syn.tpose_motion(root, 3)
        rot = np.array([c.endswith("rotation") for n, _ in syn.flatten(root) for c in n.channels])
        motion[:, rot] += rng.uniform(-30, 30, (3, rot.sum()))
        fmt = "%.6e" if kind == "cmu_cgspeed_daz" else "%.6f"
        seeds.append(syn.write_bvh(root, motion, number_format=fmt,
                                   indent="\t" if kind == "mixamo" else "  ").encode())
    tip = syn.joint("a tip", (0, 1, 0), ("Yposition", "Xrotation"), end_site=(0, 1, 0))
    odd = [syn.joint("r:1", (0, 0, 0), syn.ROOT6, [tip]), syn.joint("r-2", (1, 0, 0), ("Zrotation",))]
    seeds.append(syn.write_bvh(odd, syn.random_motion(odd, 3, rng), frame_time=0.04).encode())
    return seeds


# --- the mutation engine -----------------------------------------------------------------------

GARBAGE = [b"nan", b"NaN", b"inf", b"-inf", b"1e400", b"-1e400", b"1e-400", b"abc", b"", b"{", b"}",
           b"1.2.3", b"0x1F", b"--1", b"1e", b"+", b".", b"ROOT", b"JOINT", b"MOTION", b"End", b"Site",
           b"CHANNELS", b"OFFSET", b"Frames:", b"99999999999999999999", b"-0", b"1_0", b"\xff\xfe",
           b"\xc3\x28", b"\x00", b"\x01\x02", b"\x0b", b"\x1c", b"\xa0", b"1,5", b"1e308", b"-1.7e308",
           b"Xposition", b"Wrotation", b"12 13", b"\t\t", b"\r", b"infinity"]
FRAMES = [b"0", b"1", b"2", b"4", b"1000000000000", b"1000000000000000000", b"10000000000000000000",
          b"-1", b"abc", b"3.0", b"", b"1e3", b"3 3"]


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def _pick_line(rng, lines, pattern=None):
    hits = [i for i, line in enumerate(lines) if pattern is None or re.search(pattern, line)]
    return rng.choice(hits) if hits else None


def m_truncate(rng, data):
    return data[: rng.randrange(len(data) + 1)]


def m_delete_lines(rng, data):
    lines = _lines(data)
    i = rng.randrange(len(lines))
    del lines[i: i + rng.choice([1, 1, 1, 2, 5])]
    return b"\n".join(lines)


def m_duplicate_line(rng, data):
    lines = _lines(data)
    i = rng.randrange(len(lines))
    lines[i:i] = [lines[i]] * rng.choice([1, 1, 2, 10])
    return b"\n".join(lines)


def m_swap_lines(rng, data):
    lines = _lines(data)
    i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
    lines[i], lines[j] = lines[j], lines[i]
    return b"\n".join(lines)


def m_garbage_token(rng, data):
    lines = _lines(data)
    i = _pick_line(rng, lines, rb"\S")
    if i is None:
        return data + rng.choice(GARBAGE)
    tokens = lines[i].split()
    k = rng.randrange(len(tokens))
    op = rng.random()
    if op < 0.6:
        tokens[k] = rng.choice(GARBAGE)
    elif op < 0.8:
        tokens.insert(k, rng.choice(GARBAGE))
    else:
        del tokens[k]
    lines[i] = b" ".join(tokens)
    return b"\n".join(lines)


def m_non_finite_frame(rng, data):
    lines = _lines(data)
    i = _pick_line(rng, lines[-4:], rb"\d")
    if i is None:
        return data
    i += len(lines) - 4 if len(lines) >= 4 else 0
    tokens = lines[i].split()
    tokens[rng.randrange(len(tokens))] = rng.choice([b"nan", b"inf", b"-inf", b"1e400", b"-1E999", b"1e308"])
    lines[i] = b" ".join(tokens)
    return b"\n".join(lines)


def m_frames_value(rng, data):
    return re.sub(rb"Frames:[^\n]*", b"Frames: " + rng.choice(FRAMES), data, count=1)


def m_channel_count(rng, data):
    lines = _lines(data)
    i = _pick_line(rng, lines, rb"CHANNELS")
    if i is None:
        return data
    tokens = lines[i].split()
    if rng.random() < 0.5 and len(tokens) > 1:
        tokens[1] = str(rng.choice([0, 1, 2, 3, 4, 6, 7, 10**6, -3])).encode()
    elif len(tokens) > 2:
        del tokens[rng.randrange(2, len(tokens))]
    lines[i] = b" ".join(tokens)
    return b"\n".join(lines)


def m_frame_line_length(rng, data):
    lines = [line for line in _lines(data)]
    i = _pick_line(rng, lines[-3:], rb"\d")
    if i is None:
        return data
    i += len(lines) - 3 if len(lines) >= 3 else 0
    tokens = lines[i].split()
    if rng.random() < 0.5 and tokens:
        tokens = tokens[:-rng.choice([1, 2])]
    else:
        tokens += [b"0.5"] * rng.choice([1, 3])
    lines[i] = b" ".join(tokens)
    return b"\n".join(lines)


def m_extra_frames(rng, data):
    lines = [line for line in _lines(data) if line.strip()]
    if not lines:
        return data
    return b"\n".join(lines + [lines[-1]] * rng.choice([1, 2, 50])) + b"\n"


def m_binary_junk(rng, data):
    at = rng.randrange(len(data) + 1)
    junk = bytes(rng.randrange(256) for _ in range(rng.choice([1, 4, 64])))
    return data[:at] + junk + data[at:]


def m_invalid_utf8(rng, data):
    at = rng.randrange(len(data) + 1)
    return data[:at] + rng.choice([b"\xff", b"\xc3", b"\xe2\x82", b"\xed\xa0\x80", b"\xf8\x88\x80\x80\x80"]) + data[at:]


def m_line_ends(rng, data):
    return data.replace(b"\n", rng.choice([b"\r\n", b"\r", b"\n\n", b" \n", b"\n\r"]))


def m_blank_frame_lines(rng, data):
    lines = _lines(data)
    lines.insert(rng.randrange(len(lines) + 1), rng.choice([b"", b"   ", b"\t"]))
    return b"\n".join(lines)


MUTATIONS = [m_truncate, m_delete_lines, m_duplicate_line, m_swap_lines, m_garbage_token,
             m_non_finite_frame, m_frames_value, m_channel_count, m_frame_line_length, m_extra_frames,
             m_binary_junk, m_invalid_utf8, m_line_ends, m_blank_frame_lines]


def make_case(seeds: list[bytes], source: str, number: int) -> tuple[bytes, list[str]]:
    rng = random.Random(f"{SEED}-{source}-{number}")
    data = rng.choice(seeds)
    applied = []
    for _ in range(rng.choice([1, 1, 1, 2, 3])):
        mutate = rng.choice(MUTATIONS)
        data = mutate(rng, data)
        applied.append(mutate.__name__)
    return data, applied


# --- checking one case -------------------------------------------------------------------------

def frame_lines(data: bytes) -> list[list[float]] | None:
    """Independent count of a file's frame lines (None when there is no MOTION/Frame Time part)."""
    lines = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n").split(b"\n")
    try:
        i = next(k for k, line in enumerate(lines) if line.strip() == b"MOTION") + 1
    except StopIteration:
        return None
    for label in (b"frames", b"frame time"):
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines) or not lines[i].strip().lower().startswith(label):
            return None
        i += 1
    return [[float(t) for t in line.decode("latin-1").split()] for line in lines[i:] if line.strip()]


def check_error(err: MocapError, data: bytes) -> str | None:
    """What is wrong with an error (None when it names file, line and reason properly)."""
    if err.path != PATH or not isinstance(err.reason, str) or not err.reason:
        return f"error without path/reason: {err!r}"
    if not str(err).startswith(PATH):
        return f"str() does not start with the path: {err}"
    if err.line is not None:
        lines = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n").split(b"\n")
        if not 1 <= err.line <= len(lines) + 1:
            return f"line {err.line} outside the file's {len(lines)} lines: {err}"
        named = lines[err.line - 1] if err.line <= len(lines) else b""
        return _blames_the_right_line(err, named)
    return None


def _blames_the_right_line(err: MocapError, named: bytes) -> str | None:
    """For frame-line errors, the named line must show the fault the reason describes."""
    tokens = [t for t in re.split(rb"[ \t\v\f]+", named) if t]
    count = re.match(r"frame line has (\d+) values", err.reason)
    if count and len(tokens) != int(count.group(1)):
        return f"line {err.line} has {len(tokens)} values, not the {count.group(1)} the error says: {err}"
    if err.reason.startswith("frame has a NaN or infinite value"):
        def finite(token):
            try:
                return np.isfinite(float(token))
            except ValueError:
                return True
        if all(finite(t) for t in tokens):
            return f"line {err.line} holds no NaN or infinite value: {err}"
    return None


def run_case(data: bytes) -> tuple[str, str | None]:
    """(outcome, problem): outcome 'valid' or 'error: <reason kind>'; problem None when all is well."""
    try:
        bvh = parse_bvh(data, PATH)
    except MocapError as err:
        return "error: " + _kind(err.reason), check_error(err, data)
    motion = bvh.motion
    if motion.dtype != np.float64 or motion.ndim != 2 or motion.shape[1] != bvh.hierarchy.num_channels:
        return "valid", f"bad motion array {motion.dtype} {motion.shape}"
    if not np.isfinite(motion).all():
        return "valid", "non-finite values in a parsed motion"
    rows = frame_lines(data)
    if rows is None or len(rows) != bvh.num_frames:
        return "valid", f"{bvh.num_frames} frames parsed but {None if rows is None else len(rows)} frame lines"
    if rows and not np.array_equal(np.array(rows, dtype=np.float64), motion):
        return "valid", "parsed values differ from the frame lines (invented or shifted data)"
    try:
        m = motion_from_bvh(bvh)
    except MocapError as err:
        return "parsed, motion error: " + _kind(err.reason), check_error(err, data)
    if m.features.shape != (bvh.num_frames, 24) or m.features.dtype != np.float32:
        return "valid", f"features {m.features.shape} {m.features.dtype}"
    if not np.isfinite(m.features).all():
        return "valid", "non-finite features"
    return "valid", None


def _kind(reason: str) -> str:
    """A short class of an error reason for the summary (numbers and quoted bits dropped)."""
    text = re.sub(r"'[^']*'|\"[^\"]*\"|\([^)]*\)|(?<![\w-])-?\d[\w.+-]*", "#", reason)
    return " ".join(text.split()[:5])


def fuzz(seeds: list[bytes], source: str, count: int, capsys) -> None:
    outcomes: collections.Counter = collections.Counter()
    problems = []
    slowest = 0.0
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # overflow in FK is reported as an error
        for number in range(count):
            data, applied = make_case(seeds, source, number)
            t0 = time.perf_counter()
            try:
                with deadline(CASE_SECONDS):
                    outcome, problem = run_case(data)
            except Hang as exc:
                outcome, problem = "hang", str(exc)
            except Exception as exc:  # noqa: BLE001 - exactly what the suite hunts for
                outcome, problem = "bare " + type(exc).__name__, f"{type(exc).__name__}: {exc}"
            slowest = max(slowest, time.perf_counter() - t0)
            outcomes[outcome] += 1
            if problem is not None:
                problems.append(f"{source} case {number} {applied}: {problem}\n    data[:300]={data[:300]!r}")
    elapsed = time.perf_counter() - started
    growth_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_before) / 1024
    with capsys.disabled():
        print(f"\nfuzz {source}: {count} cases in {elapsed:.1f} s (slowest {slowest * 1000:.0f} ms, "
              f"peak RSS growth {growth_mb:.0f} MiB)")
        for outcome, n in outcomes.most_common():
            print(f"  {n:6d}  {outcome}")
    assert not problems, f"{len(problems)} bad outcomes:\n" + "\n".join(problems[:20])
    assert outcomes["valid"] > 0 and sum(n for o, n in outcomes.items() if o.startswith("error")) > 0
    assert growth_mb < MEMORY_GROWTH_MB


def test_fuzz_synthetic_seeds(capsys):
    fuzz(synthetic_seeds(), "synthetic", CASES // 2, capsys)


@pytest.mark.shared_data
def test_fuzz_real_file_seeds(capsys):
    seeds = real_seeds()
    if not seeds:
        pytest.skip(f"real data not found at {SHARED_DATA}")
    fuzz(seeds, "real", CASES - CASES // 2, capsys)


def test_seeds_themselves_are_valid():
    *humanoids, odd = synthetic_seeds()
    for data in humanoids + (real_seeds() if SHARED_DATA.is_dir() else []):
        assert run_case(data) == ("valid", None)
    assert run_case(odd) == ("parsed, motion error: not a human skeleton: names", None)


def test_engine_is_deterministic():
    seeds = synthetic_seeds()
    assert [make_case(seeds, "x", n) for n in range(50)] == [make_case(seeds, "x", n) for n in range(50)]


# --- dedicated hostile cases -------------------------------------------------------------------

def _nested(depth: int) -> bytes:
    head = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Yrotation Xrotation"]
    for i in range(1, depth):
        head += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Yrotation Xrotation"]
    head += ["}"] * depth
    frame = " ".join(["1"] * (3 * depth))
    return ("\n".join(head + ["MOTION", "Frames: 1", "Frame Time: 0.01", frame]) + "\n").encode()


def _siblings(count: int) -> bytes:
    head = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 1 Xrotation"]
    for i in range(count):
        head += [f"JOINT s{i}", "{", "OFFSET 0 1 0", "CHANNELS 1 Xrotation", "}"]
    head += ["}"]
    return ("\n".join(head + ["MOTION", "Frames: 1", "Frame Time: 0.01", " ".join(["0"] * (count + 1))])).encode()


@pytest.mark.parametrize("data, words", [
    (_nested(10_000), "nested deeper"),
    (_siblings(10_000), "more than"),
    (b"", "empty"),
    (b" \n\t\r\n", "empty"),
    (bytes(range(256)) * 4000, "binary"),
    (b"\xff\xfe" * 50000 + b"\nMOTION\n", "UTF-8"),
    (b"HIERARCHY\n" + b"{\n" * 100000 + b"MOTION\n", "unexpected"),
    (b"MOTION\n" * 1000, "HIERARCHY"),
])
def test_hostile_files_end_in_an_error(data, words):
    with deadline(CASE_SECONDS * 4):
        with pytest.raises(MocapError, match=words) as info:
            parse_bvh(data, PATH)
    assert check_error(info.value, data) is None


def test_nesting_within_the_limit_is_fine():
    with deadline(CASE_SECONDS * 4):
        bvh = parse_bvh(_nested(400), PATH)
    assert bvh.hierarchy.num_joints == 400 and bvh.hierarchy.parents[-1] == 398


def test_frames_far_beyond_the_data_do_not_allocate(capsys):
    seed = synthetic_seeds()[0]
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for frames in (b"1000000000000", b"999999999999999999"):
        data = re.sub(rb"Frames:[^\n]*", b"Frames: " + frames, seed)
        with deadline(CASE_SECONDS), pytest.raises(MocapError, match="truncated"):
            parse_bvh(data, PATH)
    assert (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_before) / 1024 < 100


def test_directory_and_fifo_passed_as_a_file(tmp_path):
    with deadline(CASE_SECONDS), pytest.raises(MocapError, match="directory") as info:
        read_bvh(tmp_path)
    assert info.value.path == str(tmp_path)
    fifo = tmp_path / "pipe.bvh"
    os.mkfifo(fifo)
    with deadline(CASE_SECONDS), pytest.raises(MocapError, match="regular file") as info:
        read_bvh(fifo)  # nobody ever writes to it: opening it blocking would hang
    assert info.value.path == str(fifo)


def test_index_of_fuzzed_folder_keeps_every_good_file_and_reports_every_broken(tmp_path):
    """Index a folder of fuzzed files: each good one is indexed, each broken one listed with the
    same reason the reader gives for it alone."""
    from mocapsphere_core.index import build_index

    seeds = synthetic_seeds()
    data_dir = tmp_path / "lib"
    expected_good, expected_bad = set(), {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for number in range(60):
            data, _ = make_case(seeds, "index", number)
            rel = f"case{number:03d}.bvh"
            path = syn.write_file(data_dir / rel, data)
            try:
                motion_from_bvh(parse_bvh(data, str(path)))
                expected_good.add(rel)
            except MocapError as err:
                expected_bad[rel] = err.reason
        for i, seed in enumerate(seeds[:5]):
            syn.write_file(data_dir / f"good{i}.bvh", seed)
            expected_good.add(f"good{i}.bvh")
        index = build_index(data_dir, tmp_path / "idx", workers=2)
    assert {e.path for e in index.entries} == expected_good
    errors = {e.path: e.error for e in index.errors}
    assert set(errors) == set(expected_bad) and expected_bad
    for rel, reason in expected_bad.items():
        assert reason in errors[rel] and rel in errors[rel]
