"""bvh: dialects (channel lists, rotation orders, End Sites, names, line ends, number formats, ROOTs,
Frame Time) and errors that name file, line and reason."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core.bvh import parse_bvh, read_bvh
from mocapsphere_core.errors import MocapError


def small_skeleton(names=("root", "mid", "tip")):
    """root (6 channels) -> mid (ZXY) -> tip (2 channels incl. a position) with an End Site."""
    tip = syn.joint(names[2], (0, 3, 0), ("Yposition", "Xrotation"), end_site=(0, 1.5, 0))
    mid = syn.joint(names[1], (1, 2, 0), syn.ROT_ZXY, [tip])
    return syn.joint(names[0], (0, 0, 0), syn.ROOT6, [mid])


def motion_for(root, frames=4, seed=0):
    return syn.random_motion(root, frames, np.random.default_rng(seed))


def line_of(text: str, needle: str, nth: int = 0) -> int:
    """1-based number of the nth line that equals ``needle`` after stripping."""
    hits = [i + 1 for i, line in enumerate(text.split("\n")) if line.strip() == needle]
    return hits[nth]


def error_of(text, path="x.bvh", **kwargs) -> MocapError:
    with pytest.raises(MocapError) as info:
        parse_bvh(text, path, **kwargs)
    err = info.value
    assert err.path == path and err.reason and str(err).startswith(path)
    return err


# --- dialects ----------------------------------------------------------------------------------

def test_channel_lists_orders_and_values_round_trip():
    root = small_skeleton()
    motion = motion_for(root)
    bvh = parse_bvh(syn.write_bvh(root, motion, number_format="%r"))
    hier = bvh.hierarchy
    assert hier.names == ("root", "mid", "tip")
    assert hier.parents.tolist() == [-1, 0, 1] and hier.parents.dtype == np.int32
    assert hier.channels == (syn.ROOT6, syn.ROT_ZXY, ("Yposition", "Xrotation"))
    assert hier.num_channels == 11 and hier.channel_starts.tolist() == [0, 6, 9]
    np.testing.assert_array_equal(hier.offsets, [[0, 0, 0], [1, 2, 0], [0, 3, 0]])
    assert bvh.motion.shape == (4, 11) and bvh.motion.dtype == np.float64
    np.testing.assert_array_equal(bvh.motion, motion)  # %r round-trips exactly


def test_end_sites_nan_where_none():
    ends = parse_bvh(syn.write_bvh(small_skeleton(), motion_for(small_skeleton()))).hierarchy.end_sites
    assert ends.shape == (3, 3)
    assert np.isnan(ends[:2]).all()
    np.testing.assert_array_equal(ends[2], [0, 1.5, 0])


def test_joint_with_zero_channels_and_missing_channels_line():
    leaf = syn.joint("leaf", (0, 1, 0), channels=None, end_site=(0, 1, 0))
    mid = syn.joint("mid", (0, 1, 0), channels=(), children=[leaf])
    root = syn.joint("root", (0, 0, 0), ("Xrotation",), [mid])
    bvh = parse_bvh(syn.write_bvh(root, np.array([[10.0], [20.0]])))
    assert bvh.hierarchy.channels == (("Xrotation",), (), ())
    assert bvh.motion.shape == (2, 1)


@pytest.mark.parametrize("name", ["mixamorig:Hips", "Bip01 L Thigh", "left.arm-01", "a b:c.d-e"])
def test_names_with_punctuation_and_spaces(name):
    root = small_skeleton((name, name + " child", "x"))
    bvh = parse_bvh(syn.write_bvh(root, motion_for(root)))
    assert bvh.hierarchy.names == (name, name + " child", "x")


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"])
@pytest.mark.parametrize("indent", ["  ", "\t"])
@pytest.mark.parametrize("final_newline", [True, False])
def test_line_ends_tabs_and_final_newline(newline, indent, final_newline):
    root = small_skeleton()
    motion = motion_for(root)
    text = syn.write_bvh(root, motion, newline=newline, indent=indent, final_newline=final_newline,
                         number_format="%r")
    bvh = parse_bvh(text)
    np.testing.assert_array_equal(bvh.motion, motion)
    assert bvh.hierarchy.names == ("root", "mid", "tip")


@pytest.mark.parametrize("fmt, rtol", [("%.6e", 1e-6), ("%.8E", 1e-8), ("%+.3e", 1e-3), ("%.17g", 1e-15)])
def test_scientific_notation(fmt, rtol):
    root = small_skeleton()
    motion = motion_for(root) * 1e-3
    bvh = parse_bvh(syn.write_bvh(root, motion, number_format=fmt))
    np.testing.assert_allclose(bvh.motion, motion, rtol=rtol)


def test_braces_on_the_keyword_line_and_utf8_bom():
    text = ("HIERARCHY\nROOT a {\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n JOINT b {\n  OFFSET 0 1 0\n"
            "  End Site {\n   OFFSET 0 1 0\n  }\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n5\n")
    for data in (text, b"\xef\xbb\xbf" + text.encode()):
        bvh = parse_bvh(data)
        assert bvh.hierarchy.names == ("a", "b") and bvh.motion.tolist() == [[5.0]]
        np.testing.assert_array_equal(bvh.hierarchy.end_sites[1], [0, 1, 0])


def test_several_roots_each_a_root():
    a, b = small_skeleton(("a", "a1", "a2")), small_skeleton(("b", "b1", "b2"))
    motion = np.concatenate([motion_for(a, seed=1), motion_for(b, seed=2)], axis=1)
    bvh = parse_bvh(syn.write_bvh([a, b], motion, number_format="%r"))
    assert bvh.hierarchy.parents.tolist() == [-1, 0, 1, -1, 3, 4]
    np.testing.assert_array_equal(bvh.motion, motion)


@pytest.mark.parametrize("frame_time", [1 / 120, 1 / 30, 0.04, 0.0333333, 1 / 60])
def test_frame_time_read_from_the_file(frame_time):
    root = small_skeleton()
    assert parse_bvh(syn.write_bvh(root, motion_for(root), frame_time)).frame_time == pytest.approx(frame_time)


def test_frame_time_override_and_bad_override():
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root), 1 / 30)
    assert parse_bvh(text, frame_time=1 / 120).frame_time == pytest.approx(1 / 120)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        error_of(text, frame_time=bad)


def test_read_bvh_reads_a_file_and_names_it_in_errors(tmp_path):
    root = small_skeleton()
    good = syn.write_file(tmp_path / "good.bvh", syn.write_bvh(root, motion_for(root), 1 / 30))
    bvh = read_bvh(good)
    assert bvh.num_frames == 4 and bvh.frame_time == pytest.approx(1 / 30) and bvh.path == str(good)
    bad = syn.write_file(tmp_path / "bad.bvh", syn.write_bvh(root, motion_for(root), frames_declared=9))
    with pytest.raises(MocapError) as info:
        read_bvh(bad)
    assert info.value.path == str(bad) and "truncated" in info.value.reason


def test_read_bvh_directory_missing_file_and_fifo(tmp_path):
    import os

    for target, words in ((tmp_path, "directory"), (tmp_path / "missing.bvh", "cannot read")):
        with pytest.raises(MocapError, match=words):
            read_bvh(target)
    fifo = tmp_path / "pipe.bvh"
    os.mkfifo(fifo)
    with pytest.raises(MocapError, match="not a regular file"):
        read_bvh(fifo)  # must not block waiting for a writer


# --- errors with the right line ----------------------------------------------------------------

@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"])
def test_truncated_is_an_error_never_zero_filled(newline):
    root = small_skeleton()
    motion = motion_for(root)
    text = syn.write_bvh(root, motion, frames_declared=7, newline=newline)
    err = error_of(text)
    assert "truncated" in err.reason and "7" in err.reason
    last_frame_line = len(text.replace(newline, "\n").rstrip("\n").split("\n"))
    assert err.line == last_frame_line + 1
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        kept = parse_bvh(text, allow_truncated=True)
    assert kept.num_frames == 4 and any("truncated" in str(w.message) for w in caught)
    np.testing.assert_allclose(kept.motion, motion, rtol=1e-9)


def test_extra_frame_lines_are_an_error():
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root, frames=5), frames_declared=3)
    err = error_of(text)
    first = line_of(text, "Frame Time: " + repr(1 / 120)) + 1
    assert err.line == first + 3 and "beyond" in err.reason


@pytest.mark.parametrize("token", ["nan", "NaN", "inf", "-inf", "1e400", "-1E999"])
def test_non_finite_values_name_their_line(token):
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root))
    lines = text.split("\n")
    target = line_of(text, "Frame Time: " + repr(1 / 120)) + 3  # third frame line (1-based)
    values = lines[target - 1].split()
    values[4] = token
    lines[target - 1] = " ".join(values)
    err = error_of("\n".join(lines))
    assert err.line == target and "NaN or infinite" in err.reason


@pytest.mark.parametrize("change", ["short", "long", "garbage", "blank", "comma"])
def test_bad_frame_lines_name_their_line(change):
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root))
    lines = text.split("\n")
    target = line_of(text, "Frame Time: " + repr(1 / 120)) + 2
    values = lines[target - 1].split()
    lines[target - 1] = {"short": " ".join(values[:-1]), "long": " ".join(values + ["1.0"]),
                         "garbage": " ".join(values[:3] + ["abc"] + values[4:]), "blank": "",
                         "comma": " ".join(values[:2]) + "," + " ".join(values[2:])}[change]
    err = error_of("\n".join(lines))
    assert err.line == target, str(err)


@pytest.mark.parametrize("separator", ["\u00a0", "\u2003", "\u3000", "\x1c", "\x0b", "\x85"])
def test_odd_space_in_a_frame_line_blames_that_line(separator):
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root))
    lines = text.split("\n")
    target = line_of(text, "Frame Time: " + repr(1 / 120)) + 3
    lines[target - 1] = lines[target - 1].replace(" ", separator, 1)
    err = error_of("\n".join(lines))
    assert err.line == target, str(err)


def test_short_row_beside_long_row_is_caught():
    """Same total value count, wrong per-row lengths: must not be silently reshaped."""
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root))
    lines = text.split("\n")
    target = line_of(text, "Frame Time: " + repr(1 / 120)) + 1
    moved = lines[target - 1].split()
    lines[target - 1] = " ".join(moved[:-1])
    lines[target] = lines[target] + " " + moved[-1]
    err = error_of("\n".join(lines))
    assert err.line == target and "values" in err.reason


@pytest.mark.parametrize("needle, replacement, words", [
    ("OFFSET 1 2 0", "OFFSET 1 2", "OFFSET needs 3"),
    ("OFFSET 1 2 0", "OFFSET 1 two 0", "not a number"),
    ("OFFSET 1 2 0", "OFFSET 1 nan 0", "not a finite"),
    ("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation", "lists 2"),
    ("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation Wrotation", "unknown channel"),
    ("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Zrotation Yrotation", "twice"),
    ("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS x Zrotation", "count"),
    ("JOINT mid", "JOINT", "without a name"),
    ("JOINT mid", "BONE mid", "unexpected"),
    ("End Site", "End Zone", "End Site"),
])
def test_header_errors_name_their_line(needle, replacement, words):
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root), number_format="%g")
    target = line_of(text, needle)
    lines = text.split("\n")
    lines[target - 1] = lines[target - 1].replace(needle, replacement)
    err = error_of("\n".join(lines))
    assert err.line == target and words in err.reason, str(err)


def test_missing_brace_and_structure_errors():
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root))
    lines = text.split("\n")
    closing = max(i for i, line in enumerate(lines) if line.strip() == "}")
    err = error_of("\n".join(lines[:closing] + lines[closing + 1:]))
    assert "missing '}'" in err.reason
    assert "HIERARCHY" in error_of("ROOT a\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 0\nFrame Time: 1\n").reason
    assert error_of("HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 1\n").reason == "HIERARCHY has no joints"


@pytest.mark.parametrize("text, words, line", [
    ("", "empty", None),
    ("   \n\n\t\n", "empty", None),
    ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\n", "no MOTION", 7),
    ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\n", "Frames", 8),
    ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\n1\n", "Frame Time", 9),
    ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: -1\nFrame Time: 1\n",
     "whole number", 8),
    ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0\n1\n",
     "positive", 9),
    ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: x\n1\n",
     "not a number", 9),
    ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n}\nMOTION\nFrames: 1\nFrame Time: 1\n\n", "no channels", 6),
    ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 1\n\x00\n",
     "binary", None),
])
def test_small_broken_files(text, words, line):
    err = error_of(text)
    assert words in err.reason and err.line == line, str(err)


def test_frames_far_larger_than_data_does_not_allocate():
    root = small_skeleton()
    err = error_of(syn.write_bvh(root, motion_for(root), frames_declared=10**12))
    assert "truncated" in err.reason
    error_of(syn.write_bvh(root, motion_for(root), frames_declared=10**30))  # not even a sane integer


@pytest.mark.parametrize("junk", [b"\xa0", b"\x85", b"\xff", b"\x1c", b"\x07"])
def test_junk_bytes_in_frame_data_are_errors_not_spaces(junk):
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root))
    target = line_of(text, "Frame Time: " + repr(1 / 120)) + 2
    lines = text.encode().split(b"\n")
    lines[target - 1] = lines[target - 1].replace(b" ", junk, 1)
    err = error_of(b"\n".join(lines))
    assert err.line == target and f"0x{junk[0]:02x}" in err.reason


def test_invalid_utf8_in_header_names_its_line():
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root))
    target = line_of(text, "JOINT mid")
    raw = text.encode().replace(b"JOINT mid", b"JOINT m\xff\xfeid")
    err = error_of(raw)
    assert err.line == target and "UTF-8" in err.reason


def test_leading_blank_lines_before_frames_keep_line_numbers():
    root = small_skeleton()
    text = syn.write_bvh(root, motion_for(root))
    marker = "Frame Time: " + repr(1 / 120)
    text = text.replace(marker, marker + "\n\n  \n")
    lines = text.split("\n")
    target = line_of(text, marker) + 4  # two blank lines, one blank-ish, then frame line 2
    values = lines[target - 1].split()
    lines[target - 1] = " ".join(values[:-1])
    assert error_of("\n".join(lines)).line == target


def test_many_frames_parse_without_python_loops_over_frames():
    root = small_skeleton()
    motion = motion_for(root, frames=20000)
    bvh = parse_bvh(syn.write_bvh(root, motion, number_format="%.6f"))
    assert bvh.motion.shape == (20000, 11)
    np.testing.assert_allclose(bvh.motion, motion, atol=1e-6)
