"""BVH text -> joint hierarchy + channel table + ``(frames, channels)`` motion array.

The HIERARCHY block is small and parsed line by line; the MOTION block is parsed in bulk by
numpy's C ``loadtxt`` reader (which checks every row's length) and then checked (row count, finite
values), so a file of any length costs a few numpy passes. Every problem raises :class:`MocapError` with file and line.

Dialects handled: any channel subset per joint (positions on any joint), per-joint rotation
order, ``End Site``, joint names with spaces or punctuation, tabs, CRLF / lone CR line ends,
scientific notation, no final newline, several ROOTs (each becomes a root with parent -1).
"""

from __future__ import annotations

import io
import re
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .errors import MocapError
from .safe_io import check_memory, read_bytes

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_LOOKUP = {name.lower(): name for name in CHANNEL_NAMES}
_NUMBER = re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)", re.IGNORECASE)
_TEXT_BYTES = b"\t\n" + bytes(range(32, 127))  # what frame data may hold
_ASCII_SPACE = re.compile(r"\s+", re.ASCII)
# Hostile input guards: far beyond any real skeleton, small enough to never exhaust memory.
MAX_JOINTS = 4096
MAX_DEPTH = 512
BINARY_REASON = "binary data (NUL bytes), not a BVH text file"
BLOCK_BYTES = 4 << 20  # frame lines parsed per block: bounded temporaries, whatever the file's length
PARSE_MEMORY_FACTOR = 2.5  # read_bvh's peak memory in multiples of the file's size (text + float64 array)
_CR = re.compile(rb"\r\n?")


@dataclass(frozen=True)
class Hierarchy:
    """The skeleton of a BVH file.

    Attributes:
        names: joint names, in file order (``joints`` of them).
        parents: ``(joints,)`` int32, parent index of each joint, -1 for a ROOT; parents come first.
        offsets: ``(joints, 3)`` float64 OFFSET of each joint in its parent's frame.
        channels: per joint, the tuple of its channel names in file order (for example
            ``("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")``).
        end_sites: ``(joints, 3)`` float64 OFFSET of the joint's End Site, NaN where it has none.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    end_sites: np.ndarray

    @property
    def num_joints(self) -> int:
        return len(self.names)

    @property
    def channel_starts(self) -> np.ndarray:
        """``(joints,)`` int64 column of each joint's first channel in the motion array."""
        counts = np.array([len(c) for c in self.channels], dtype=np.int64)
        return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)

    @property
    def num_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    def index(self, name: str) -> int:
        return self.names.index(name)


@dataclass(frozen=True)
class BvhMotion:
    """A parsed BVH file.

    Attributes:
        path: where it was read from (``"<string>"`` for text).
        hierarchy: the skeleton.
        frame_time: seconds per frame, from the file unless overridden.
        motion: ``(frames, channels)`` float64, columns in hierarchy channel order.
    """

    path: str
    hierarchy: Hierarchy
    frame_time: float
    motion: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])


def read_bvh(path: str | Path, *, frame_time: float | None = None,
             allow_truncated: bool = False) -> BvhMotion:
    """Read a BVH file.

    Args:
        path: the file.
        frame_time: seconds per frame to use instead of the file's ``Frame Time`` (for libraries
            whose converter wrote a wrong rate, for example raw amc2bvh files that claim 30 fps).
        allow_truncated: keep the complete frames of a file with fewer frame lines than
            ``Frames:`` (with a warning) instead of raising. Missing frames are never filled in.
    """
    # safe_io: a FIFO or device is refused without blocking; a file that cannot fit in memory is
    # refused before it is read; NUL bytes stop the read at the first block holding one.
    raw, _ = read_bytes(path, "BVH file", memory_factor=PARSE_MEMORY_FACTOR, reject_nul=BINARY_REASON)
    return parse_bvh(raw, path, frame_time=frame_time, allow_truncated=allow_truncated)


def parse_bvh(data: str | bytes | bytearray, path: str | Path = "<string>", *, frame_time: float | None = None,
              allow_truncated: bool = False) -> BvhMotion:
    """Parse BVH text (or bytes). See :func:`read_bvh` for the options."""
    header = parse_header(data, path, frame_time=frame_time)
    check_memory(header.rows * header.hierarchy.num_channels * 8, header.path,
                 f"the motion array ({header.rows} frames x {header.hierarchy.num_channels} channels)")
    motion = np.empty((header.rows, header.hierarchy.num_channels))
    for first, block in iter_motion_blocks(header):
        motion[first:first + len(block)] = block
    check_frame_count(header, allow_truncated)
    return BvhMotion(path=header.path, hierarchy=header.hierarchy, frame_time=header.frame_time,
                     motion=motion)


@dataclass(frozen=True)
class BvhHeader:
    """A BVH file split into what is parsed at once and what is parsed in frame blocks.

    Attributes:
        raw: the file's bytes (line ends normalised to LF); frame lines are ``raw[start:end]``.
        rows: frame lines in ``raw[start:end]`` (0 when there are none).
        declared: the ``Frames:`` value.
        first_line: 1-based line number of the first frame line.
    """

    path: str
    raw: bytes | bytearray
    hierarchy: Hierarchy
    frame_time: float
    declared: int
    declared_line: int
    start: int
    end: int
    rows: int
    first_line: int


def parse_header(data: str | bytes | bytearray, path: str | Path = "<string>", *,
                 frame_time: float | None = None) -> BvhHeader:
    """The HIERARCHY, ``Frames:`` and ``Frame Time:`` of BVH text, and where its frame lines are.

    No copy of the frame lines is made (LF files): blocks are parsed later by :func:`iter_motion_blocks`."""
    path = str(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    if not isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw)
    if raw.startswith(b"\xef\xbb\xbf"):  # UTF-8 byte-order mark written by some Windows tools
        raw = raw[3:]
    if b"\x00" in raw:
        raise MocapError(BINARY_REASON, path)
    if b"\r" in raw:
        raw = _CR.sub(b"\n", raw)
    match = re.search(rb"^[ \t]*MOTION[ \t]*$", raw, flags=re.MULTILINE)
    if match is None:
        if not raw.strip():
            raise MocapError("empty file", path)
        raise MocapError("no MOTION section", path, raw.count(b"\n") + 1)
    # Only the header is decoded as text; the MOTION block stays bytes for the bulk parser.
    try:
        text = raw[:match.start()].decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise MocapError(f"invalid UTF-8 (byte 0x{raw[exc.start]:02x})", path, line) from None
    header_lines = text.split("\n")
    hierarchy = _parse_hierarchy(header_lines, path)
    motion_line = len(header_lines)  # 1-based line number of "MOTION"
    header = _motion_header(raw, match.end(), motion_line, hierarchy, path)
    if frame_time is not None:
        if not (np.isfinite(frame_time) and frame_time > 0):
            raise MocapError(f"frame time override must be a positive number, got {frame_time!r}", path)
        header = replace(header, frame_time=float(frame_time))
    return header


def _motion_header(raw, pos: int, motion_line: int, hierarchy: Hierarchy, path: str) -> BvhHeader:
    """Parse ``Frames:`` and ``Frame Time:`` after the MOTION keyword (at ``raw[pos]``, line
    ``motion_line``) and locate the frame lines."""
    line = motion_line
    fields = {}
    for label in ("frames", "frame time"):
        text = ""
        while not text:  # the rest of the MOTION line, then blank lines, are skipped
            end = raw.find(b"\n", pos)
            if end < 0:
                if pos >= len(raw):
                    raise MocapError(f"missing '{label.title()}:' line", path, line)
                end = len(raw)
            text = bytes(raw[pos:min(end, pos + 4096)]).decode("utf-8", "replace").strip()
            if not text:
                pos, line = end + 1, line + 1
        key, _, value = text.partition(":")
        if key.strip().lower() != label:
            raise MocapError(f"expected '{label.title()}:', found {text[:40]!r}", path, line)
        fields[label] = (value.strip(), line)
        pos, line = end + 1, line + 1

    frames_text, frames_line = fields["frames"]
    if not re.fullmatch(r"\d{1,18}", frames_text):
        raise MocapError(f"Frames: {frames_text[:40]!r} is not a whole number", path, frames_line)
    declared = int(frames_text)
    time_text, time_line = fields["frame time"]
    frame_time = _parse_float(time_text, path, time_line, "Frame Time")
    if frame_time <= 0:
        raise MocapError(f"Frame Time must be positive, got {time_text!r}", path, time_line)

    # Frame lines: trailing whitespace dropped; leading blank lines skipped and counted, so errors
    # name the right line. Offsets only: the frame data is never copied whole.
    end = _rstrip_end(raw, pos)
    first_line = line
    while True:
        at = pos
        while at < end and raw[at] in b" \t":
            at += 1
        if at < end and raw[at] == 10:  # a blank line
            pos, first_line = at + 1, first_line + 1
            continue
        break
    if hierarchy.num_channels == 0:
        raise MocapError("the skeleton has no channels", path, motion_line)
    rows = raw.count(b"\n", pos, end) + 1 if end > pos else 0
    return BvhHeader(path, raw, hierarchy, frame_time, declared, frames_line, pos, end, rows, first_line)


def _rstrip_end(raw, start: int) -> int:
    """The end of ``raw[start:]`` once trailing whitespace is dropped (looked at in small pieces)."""
    end = len(raw)
    while end > start:
        piece = raw[max(start, end - 4096):end]
        kept = len(piece.rstrip())
        end -= len(piece) - kept
        if kept:
            break
    return end


def iter_motion_blocks(header: BvhHeader, block_bytes: int = BLOCK_BYTES):
    """Parse the frame lines in blocks of about ``block_bytes``: yields ``(first_row, (n, channels)
    float64)`` in order. Every block is checked like the whole (only text bytes, row lengths, finite
    values), with errors naming the file's line."""
    raw, path, channels = header.raw, header.path, header.hierarchy.num_channels
    pos, line, row = header.start, header.first_line, 0
    while pos < header.end:
        cut = raw.find(b"\n", min(pos + block_bytes, header.end), header.end)
        cut = header.end if cut < 0 else cut
        block = _parse_rows(bytes(raw[pos:cut]), line, channels, path)
        yield row, block
        row += len(block)
        line += len(block)
        pos = cut + 1


def check_frame_count(header: BvhHeader, allow_truncated: bool = False) -> None:
    """Compare the frame lines with ``Frames:`` (more: error; fewer: error, or a warning when
    ``allow_truncated``; missing frames are never filled in)."""
    rows, declared, path = header.rows, header.declared, header.path
    if rows > declared:
        raise MocapError(f"{rows - declared} frame lines beyond Frames: {declared}", path,
                         header.first_line + declared)
    if rows < declared:
        if not allow_truncated:
            raise MocapError(f"truncated: Frames: {declared} but only {rows} frame lines", path,
                             header.first_line + rows)
        warnings.warn(f"{path}: truncated, keeping {rows} of {declared} frames", stacklevel=3)


def check_frame_bytes(data: bytes, allowed: bytes, path: str, first_line: int) -> None:
    """Raise a located :class:`MocapError` at the first byte of frame data ``data`` (starting on line
    ``first_line`` of ``path``) that is not in ``allowed``; one C-speed ``translate`` when there is none.
    The BVH and AMC readers' one check of their frame bytes."""
    junk = data.translate(None, allowed)  # what is left once the allowed bytes are deleted
    if junk:
        at = data.find(junk[:1])
        raise MocapError(f"byte 0x{junk[0]:02x} in frame data (not a number or space)", path,
                         first_line + data.count(b"\n", 0, at))


def _parse_rows(data: bytes, first_line: int, num_channels: int, path: str) -> np.ndarray:
    """``(rows, channels)`` float64 of frame lines ``data`` (no trailing newline; line ``first_line``)."""
    rows = data.count(b"\n") + 1
    # loadtxt decodes as Latin-1 and takes bytes such as 0xA0, 0x85 or 0x1C for spaces, so
    # binary junk or invalid UTF-8 could pass as separators: frame data must be plain text.
    check_frame_bytes(data, _TEXT_BYTES, path, first_line)
    # loadtxt's C reader parses and checks every row's length in one pass (about 1.7x faster
    # than fromstring alone, bit-identical values). It skips blank lines, so the shape check
    # against the newline count also catches those; any failure is located by _find_bad_row.
    try:
        motion = np.loadtxt(io.BytesIO(data), dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        motion = None
    if motion is None or motion.shape != (rows, num_channels):
        bad, reason = _find_bad_row(data.decode("utf-8", "replace"), num_channels)
        raise MocapError(reason, path, first_line + bad)
    finite = np.isfinite(motion).all(axis=1)
    if not finite.all():
        bad = int(np.argmin(finite))
        raise MocapError("frame has a NaN or infinite value", path, first_line + bad)
    return motion


def _parse_float(token: str, path: str, line: int, what: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise MocapError(f"{what}: {token[:40]!r} is not a number", path, line) from None
    if not np.isfinite(value):
        raise MocapError(f"{what}: {token[:40]!r} is not a finite number", path, line)
    return value


def _parse_hierarchy(lines: list[str], path: str) -> Hierarchy:
    """Parse the HIERARCHY block, one line at a time (lines are 0-based here, 1-based in errors)."""
    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple[float, ...] | None] = []  # 3 numbers each (checked)
    channels: list[tuple[str, ...] | None] = []
    end_sites: dict[int, tuple[float, ...]] = {}
    # Stack of open blocks: joint index, or -2 for an End Site whose parent is the joint below it.
    stack: list[int] = []
    pending: int | None = None  # joint/end site declared, its "{" not yet seen
    seen_hierarchy = False
    end_site_offset: tuple[float, ...] | None = None

    for number, raw in enumerate(lines, start=1):
        tokens = raw.split()
        if not tokens:
            continue
        key = tokens[0]
        upper = key.upper()
        if not seen_hierarchy:
            if upper != "HIERARCHY":
                raise MocapError(f"expected HIERARCHY, found {raw.strip()[:40]!r}", path, number)
            seen_hierarchy = True
            continue
        opens = tokens[-1] == "{" and upper not in ("{",)
        if opens:
            tokens = tokens[:-1]
        if upper in ("ROOT", "JOINT"):
            if pending is not None:
                raise MocapError("expected '{' after the previous joint", path, number)
            name = raw.strip()[len(key):].strip()
            if name.endswith("{"):
                name = name[:-1].strip()
            if not name:
                raise MocapError(f"{key} without a name", path, number)
            if upper == "ROOT" and stack:
                raise MocapError("ROOT inside another joint", path, number)
            if upper == "JOINT" and (not stack or stack[-1] < 0):
                raise MocapError("JOINT outside a joint block", path, number)
            if len(names) >= MAX_JOINTS:
                raise MocapError(f"more than {MAX_JOINTS} joints", path, number)
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append(None)
            channels.append(None)
            pending = len(names) - 1
            if opens:
                stack.append(pending)
                pending = None
        elif upper == "END":
            if len(tokens) < 2 or tokens[1].upper() != "SITE":
                raise MocapError(f"expected 'End Site', found {raw.strip()[:40]!r}", path, number)
            if not stack or stack[-1] < 0 or pending is not None:
                raise MocapError("End Site outside a joint block", path, number)
            pending = -2
            end_site_offset = None
            if opens:
                stack.append(-2)
                pending = None
        elif upper == "{":
            if pending is None:
                raise MocapError("unexpected '{'", path, number)
            stack.append(pending)
            pending = None
        elif upper == "}":
            if pending is not None or not stack:
                raise MocapError("unexpected '}'", path, number)
            closed = stack.pop()
            if closed == -2:
                if end_site_offset is None:
                    raise MocapError("End Site without OFFSET", path, number)
                # A second End Site on one joint is legal but rare; the first one is kept.
                end_sites.setdefault(stack[-1], end_site_offset)
            else:
                if offsets[closed] is None:
                    raise MocapError(f"joint {names[closed]!r} has no OFFSET", path, number)
                if channels[closed] is None:
                    channels[closed] = ()
        elif upper == "OFFSET":
            if pending is not None or not stack:
                raise MocapError("OFFSET outside a joint block", path, number)
            if len(tokens) != 4:
                raise MocapError(f"OFFSET needs 3 numbers, found {len(tokens) - 1}", path, number)
            value = tuple(_parse_float(t, path, number, "OFFSET") for t in tokens[1:])
            if stack[-1] == -2:
                end_site_offset = value
            else:
                if offsets[stack[-1]] is not None:
                    raise MocapError("second OFFSET in one joint", path, number)
                offsets[stack[-1]] = value
        elif upper == "CHANNELS":
            if pending is not None or not stack or stack[-1] < 0:
                raise MocapError("CHANNELS outside a joint block", path, number)
            if channels[stack[-1]] is not None:
                raise MocapError("second CHANNELS in one joint", path, number)
            try:
                count = int(tokens[1])
            except (IndexError, ValueError):
                raise MocapError("CHANNELS needs a count", path, number) from None
            listed = tokens[2:]
            if count != len(listed):
                raise MocapError(f"CHANNELS says {count} but lists {len(listed)}", path, number)
            chans = []
            for token in listed:
                canonical = _CHANNEL_LOOKUP.get(token.lower())
                if canonical is None:
                    raise MocapError(f"unknown channel {token[:40]!r}", path, number)
                if canonical in chans:
                    raise MocapError(f"channel {canonical} listed twice", path, number)
                chans.append(canonical)
            channels[stack[-1]] = tuple(chans)
        else:
            raise MocapError(f"unexpected {raw.strip()[:40]!r} in HIERARCHY", path, number)
        if len(stack) > MAX_DEPTH:
            raise MocapError(f"joints nested deeper than {MAX_DEPTH}", path, number)

    last = len(lines)
    if not seen_hierarchy:
        raise MocapError("no HIERARCHY section", path, last)
    if stack or pending is not None:
        raise MocapError("HIERARCHY ends inside an open joint block (missing '}')", path, last)
    if not names:
        raise MocapError("HIERARCHY has no joints", path, last)
    ends = np.full((len(names), 3), np.nan)
    for joint, value in end_sites.items():
        ends[joint] = value
    return Hierarchy(
        names=tuple(names),
        parents=np.asarray(parents, dtype=np.int32),
        offsets=np.asarray(offsets, dtype=np.float64).reshape(-1, 3),
        channels=tuple(c if c is not None else () for c in channels),
        end_sites=ends,
    )


def _find_bad_row(data: str, num_channels: int) -> tuple[int, str]:
    """Locate the first malformed frame line (error path only: runs per line, but only once)."""
    for index, text in enumerate(data.split("\n")):
        # ASCII whitespace only: str.split() would also split on U+00A0 and the like, which the
        # bulk reader rejects, and then no line would be blamed (or the wrong one).
        tokens = _ASCII_SPACE.split(text.strip(" \t\v\f"))
        tokens = [t for t in tokens if t]
        if len(tokens) != num_channels:
            return index, f"frame line has {len(tokens)} values, expected {num_channels}"
        for token in tokens:
            if not _NUMBER.fullmatch(token):
                return index, f"{token[:40]!r} is not a number"
    return 0, "frame data could not be parsed"
