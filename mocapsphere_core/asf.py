"""Acclaim ASF (skeleton) + AMC (motion), CMU's native format, read into a :class:`~.bvh.BvhMotion`.

The ASF gives ``:units`` (``length`` scale, ``angle deg|rad``), the ``:root`` (``order`` of the
AMC root values, ``axis`` order and ``orientation`` of its frame, ``position``), per bone a unit
``direction`` (global, rest pose), a ``length``, an ``axis a b c ORDER`` frame and ``dof`` list,
and the ``:hierarchy``. The AMC gives per frame one line per bone with its dof values.

Kinematics (the Acclaim / CMU convention): a bone's world rotation is
``W = W_parent @ C @ M @ C^-1``, with ``C`` its axis frame and ``M`` its dof rotations, both
applied in the order they are listed (``axis 0 0 20 XYZ`` and ``dof rx ry rz`` both give
``Rz @ Ry @ Rx``). A bone starts where its parent ends and ends at ``start + W @ direction * length``.

The result is an equivalent BVH: one joint per bone at the bone's start, OFFSET = the parent's
``direction * length``, channels ``Zrotation Yrotation Xrotation`` holding ``C M C^-1`` as Euler
angles (computed for all frames at once), End Sites on leaf bones. Lengths are divided by the
``length`` scale (CMU: inches). Frame rate: not in the files; CMU captured at 120 Hz.

The AMC body is parsed in bulk: whitespace normalised and every number converted by numpy in one
call, bone names checked as one array per frame slot; only error messages walk lines.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .bvh import BvhMotion, Hierarchy, check_frame_bytes
from .errors import MocapError

#: Every byte but the ASCII control bytes other than tab and newline (what ``parse_amc`` accepts in
#: frame data: bone names may hold any other byte, unlike BVH numbers).
_NOT_CONTROL = bytes(b for b in range(256) if not (b < 32 and b not in (9, 10) or b == 127))

#: CMU's capture rate; AMC files do not state one.
DEFAULT_AMC_FPS = 120.0
_AXES = {"x": 0, "y": 1, "z": 2}
_ROT_DOFS = ("rx", "ry", "rz")
MAX_BONES = 1024
MAX_LINE = 4096


@dataclass(frozen=True)
class AsfBone:
    """One ASF bone (lengths already divided by the unit scale, angles in degrees)."""

    name: str
    direction: np.ndarray  # (3,) unit, global rest frame
    length: float
    axis: np.ndarray  # (3,) degrees
    axis_order: str  # "XYZ": the order the axis rotations apply
    dofs: tuple[str, ...]  # lower case: "rx", "ry", "rz"


@dataclass(frozen=True)
class AsfSkeleton:
    """A parsed ASF file: the root's settings, bones by name, children per bone, angle unit."""

    path: str
    root_order: tuple[str, ...]  # AMC root value order, e.g. ("tx", "ty", "tz", "rx", "ry", "rz")
    root_axis_order: str
    root_position: np.ndarray
    root_orientation: np.ndarray  # degrees
    bones: dict[str, AsfBone]
    children: dict[str, list[str]]
    degrees: bool
    length_scale: float


def _rotation(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Rotations applying the axes of ``order`` one after another (first listed first), for
    ``angles_deg`` ``(..., len(order))`` degrees. Returns ``(..., 3, 3)``."""
    angles = np.radians(np.asarray(angles_deg, float))
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for k, letter in enumerate(order.lower()):
        axis = _AXES[letter]
        c, s = np.cos(angles[..., k]), np.sin(angles[..., k])
        r = np.zeros(angles.shape[:-1] + (3, 3))
        i, j = ((1, 2), (2, 0), (0, 1))[axis]
        r[..., axis, axis] = 1.0
        r[..., i, i] = c
        r[..., j, j] = c
        r[..., i, j] = -s
        r[..., j, i] = s
        out = r @ out  # a later axis applies after (to the left of) the earlier ones
    return out


def zyx_euler(r: np.ndarray) -> np.ndarray:
    """Degrees ``(..., 3)`` (z, y, x) with ``r = Rz(z) @ Ry(y) @ Rx(x)`` for ``r`` ``(..., 3, 3)``
    (BVH channels ``Zrotation Yrotation Xrotation``); exact at gimbal lock too."""
    sy = np.clip(-r[..., 2, 0], -1.0, 1.0)
    y = np.arcsin(sy)
    lock = np.abs(sy) > 1 - 1e-12
    x = np.where(lock, 0.0, np.arctan2(r[..., 2, 1], r[..., 2, 2]))
    z = np.where(lock, np.arctan2(-r[..., 0, 1], r[..., 1, 1]), np.arctan2(r[..., 1, 0], r[..., 0, 0]))
    return np.degrees(np.stack([z, y, x], axis=-1))


def _floats(tokens: list[str], count: int, path: str, line: int, what: str) -> np.ndarray:
    if len(tokens) < count:
        raise MocapError(f"{what} needs {count} numbers, found {len(tokens)}", path, line)
    try:
        values = np.array([float(t) for t in tokens[:count]])
    except ValueError:
        raise MocapError(f"{what}: not a number in {' '.join(tokens[:count])[:40]!r}", path, line) from None
    if not np.isfinite(values).all():
        raise MocapError(f"{what}: not a finite number", path, line)
    return values


def _order(token: str, path: str, line: int) -> str:
    if len(token) != 3 or sorted(token.lower()) != ["x", "y", "z"]:
        raise MocapError(f"axis order {token[:10]!r} is not a permutation of XYZ", path, line)
    return token.upper()


def _text(data: str | bytes, path: str) -> list[str]:
    if isinstance(data, bytes):
        if b"\x00" in data:
            raise MocapError("binary data (NUL bytes), not a text file", path)
        raw = data  # the bytes, for the error's line number
        try:
            data = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise MocapError(f"invalid UTF-8 (byte 0x{raw[exc.start]:02x})", path,
                             raw.count(b"\n", 0, exc.start) + 1) from None
    return data.replace("\r\n", "\n").replace("\r", "\n").split("\n")


def parse_asf(data: str | bytes, path: str | Path = "<string>") -> AsfSkeleton:
    """Parse ASF text (sections ``:units``, ``:root``, ``:bonedata``, ``:hierarchy``)."""
    path = str(path)
    lines = _text(data, path)
    section = None
    scale, degrees = 1.0, True
    root: dict[str, Any] = {"order": ("tx", "ty", "tz", "rx", "ry", "rz"), "axis": "XYZ",
                            "position": np.zeros(3), "orientation": np.zeros(3)}
    raw_bones: list[dict] = []
    bone: dict | None = None
    children: dict[str, list[str]] = {}
    in_hierarchy = False
    seen_sections = set()
    for number, raw in enumerate(lines, start=1):
        tokens = raw.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        key = tokens[0].lower()
        if key.startswith(":"):
            section = key[1:]
            seen_sections.add(section)
            if section in ("version", "name", "units", "documentation", "root", "bonedata", "hierarchy",
                           "skin"):
                continue
            raise MocapError(f"unknown ASF section {tokens[0][:30]!r}", path, number)
        if section == "units":
            if key == "length":
                scale = float(_floats(tokens[1:], 1, path, number, "length")[0])
                if scale <= 0:
                    raise MocapError("length unit must be positive", path, number)
            elif key == "angle":
                unit = tokens[1].lower() if len(tokens) > 1 else ""
                if unit not in ("deg", "rad"):
                    raise MocapError(f"angle unit must be deg or rad, not {unit[:10]!r}", path, number)
                degrees = unit == "deg"
        elif section == "root":
            if key == "order":
                order = tuple(t.lower() for t in tokens[1:])
                if sorted(order) != sorted(("tx", "ty", "tz", "rx", "ry", "rz")):
                    raise MocapError(f"root order must list TX TY TZ RX RY RZ, found {' '.join(tokens[1:])[:40]!r}",
                                     path, number)
                root["order"] = order
            elif key == "axis":
                root["axis"] = _order(tokens[1] if len(tokens) > 1 else "", path, number)
            elif key in ("position", "orientation"):
                root[key] = _floats(tokens[1:], 3, path, number, key)
        elif section == "bonedata":
            if key == "begin":
                if bone is not None:
                    raise MocapError("'begin' inside a bone (missing 'end')", path, number)
                bone = {"line": number, "dofs": ()}
            elif key == "end":
                if bone is None:
                    raise MocapError("'end' without 'begin'", path, number)
                for need in ("name", "direction", "length"):
                    if need not in bone:
                        raise MocapError(f"bone without {need}", path, bone["line"])
                raw_bones.append(bone)
                if len(raw_bones) > MAX_BONES:
                    raise MocapError(f"more than {MAX_BONES} bones", path, number)
                bone = None
            elif bone is None:
                raise MocapError(f"{tokens[0][:30]!r} outside a bone's begin/end", path, number)
            elif key == "name":
                if len(tokens) < 2:
                    raise MocapError("name without a value", path, number)
                bone["name"] = tokens[1]
            elif key == "direction":
                bone["direction"] = _floats(tokens[1:], 3, path, number, "direction")
            elif key == "length":
                bone["length"] = float(_floats(tokens[1:], 1, path, number, "length")[0])
            elif key == "axis":
                bone["axis"] = _floats(tokens[1:], 3, path, number, "axis")
                bone["axis_order"] = _order(tokens[4] if len(tokens) > 4 else "", path, number)
            elif key == "dof":
                dofs = tuple(t.lower() for t in tokens[1:])
                bad = [d for d in dofs if d not in _ROT_DOFS]
                if bad:
                    raise MocapError(f"dof {bad[0][:10]!r} not supported (only rx ry rz)", path, number)
                if len(set(dofs)) != len(dofs):
                    raise MocapError("a dof is listed twice", path, number)
                bone["dofs"] = dofs
            # id, limits (and their continuation lines), bodymass, cofmass: not needed
        elif section == "hierarchy":
            if key == "begin":
                in_hierarchy = True
            elif key == "end":
                in_hierarchy = False
            elif in_hierarchy:
                children.setdefault(tokens[0], []).extend(tokens[1:])
    if bone is not None:
        raise MocapError("file ends inside a bone (missing 'end')", path, len(lines))
    if "bonedata" not in seen_sections or "hierarchy" not in seen_sections:
        raise MocapError("not an ASF file (no :bonedata or :hierarchy section)", path)
    bones = {}
    for b in raw_bones:
        if b["name"] in bones or b["name"] == "root":
            raise MocapError(f"bone {b['name']!r} defined twice", path, b["line"])
        direction = b["direction"]
        # Scaled by its largest component first: the norm of a finite (1e200, 0, 0) overflowed to inf,
        # and the bone's direction became (0, 0, 0) without a word (found by fuzzing).
        peak = float(np.abs(direction).max())
        if peak < 1e-12 and b["length"] != 0:
            raise MocapError(f"bone {b['name']!r} has a zero direction", path, b["line"])
        if peak > 0:  # (a zero direction of a zero-length bone stays as it is)
            scaled = direction / peak
            direction = scaled / float(np.linalg.norm(scaled))
        to_deg = 1.0 if degrees else 180.0 / np.pi
        bones[b["name"]] = AsfBone(b["name"], direction, b["length"] / scale,
                                   b.get("axis", np.zeros(3)) * to_deg, b.get("axis_order", "XYZ"),
                                   b["dofs"])
    for parent, kids in children.items():
        for name in (parent, *kids):
            if name != "root" and name not in bones:
                raise MocapError(f":hierarchy names bone {name!r}, which :bonedata does not define", path)
    to_deg = 1.0 if degrees else 180.0 / np.pi
    skeleton = AsfSkeleton(path, root["order"], root["axis"], root["position"] / scale,
                           root["orientation"] * to_deg, bones, children, degrees, scale)
    _bone_order(skeleton)  # every bone reached once from the root
    return skeleton


def _bone_order(asf: AsfSkeleton) -> tuple[list[str], list[int]]:
    """Bones depth first from the root (BVH order: parents first), with parent indices."""
    names, parents = ["root"], [-1]
    stack = [(child, 0) for child in reversed(asf.children.get("root", []))]
    seen = {"root"}
    while stack:
        name, parent = stack.pop()
        if name in seen:
            raise MocapError(f":hierarchy reaches bone {name!r} twice (a cycle or two parents)", asf.path)
        seen.add(name)
        names.append(name)
        parents.append(parent)
        me = len(names) - 1
        stack.extend((child, me) for child in reversed(asf.children.get(name, [])))
    unreached = sorted(set(asf.bones) - seen)
    if unreached:
        raise MocapError(f"bones not reached from the root by :hierarchy: {', '.join(unreached[:5])}", asf.path)
    return names, parents


def parse_amc(data: str | bytes, asf: AsfSkeleton, path: str | Path = "<string>") -> tuple[dict[str, np.ndarray], int]:
    """Parse AMC text against its skeleton.

    Returns:
        per bone (and ``"root"``) its values ``(frames, dofs)`` float64 in the ASF's dof order
        (root: ``asf.root_order``), angles in degrees; and the frame count.
    """
    path = str(path)
    raw = data if isinstance(data, bytes) else data.encode("utf-8")
    if b"\x00" in raw:
        raise MocapError("binary data (NUL bytes), not an AMC text file", path)
    raw = raw.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    # Header: comments and ':' keywords before the first frame number.
    body_start = re.search(rb"^[ \t]*\d+[ \t]*$", raw, flags=re.MULTILINE)
    if body_start is None:
        raise MocapError("no frames (no frame-number line)", path)
    header = raw[:body_start.start()]
    degrees = asf.degrees
    if re.search(rb"^\s*:RADIANS", header, flags=re.MULTILINE | re.IGNORECASE):
        degrees = False
    elif re.search(rb"^\s*:DEGREES", header, flags=re.MULTILINE | re.IGNORECASE):
        degrees = True
    first_line = header.count(b"\n") + 1
    body = raw[body_start.start():]
    # Control bytes: a vertical tab or form feed inside a number split it into two tokens for the
    # parse below after the per-line value counts (spaces) had passed it (found by fuzzing); others
    # are junk too. Rejected here, where the line numbers are still the file's.
    check_frame_bytes(body, _NOT_CONTROL, path, first_line)
    # Normalise: one space between tokens, no blank lines, no comment lines.
    body = body.replace(b"\t", b" ")
    if b"  " in body:  # the regexes cost more than the rest of the parse: only when needed
        body = re.sub(rb" +", b" ", body)
    if b"\n " in body or b" \n" in body or body.startswith(b" ") or body.endswith(b" "):
        body = re.sub(rb"^ | $", b"", body, flags=re.MULTILINE)
    if re.search(rb"^#", body, flags=re.MULTILINE) or re.search(rb"\n\n", body.strip(b"\n")):
        line_map = True  # rare: comments or blank lines between frames; drop them, lines shift
        body = re.sub(rb"^#[^\n]*\n?", b"", body, flags=re.MULTILINE)
        body = re.sub(rb"\n+", b"\n", body)
    else:
        line_map = False
    body = body.strip(b"\n")
    split = body.split(b"\n")
    longest = max(map(len, split))
    if longest > MAX_LINE:  # the array below is lines x longest bytes: junk must not size it
        at = next(i for i, ln in enumerate(split) if len(ln) == longest)
        raise MocapError(f"line of {longest} bytes (an AMC line holds one bone's few numbers)", path,
                         None if line_map else first_line + at)
    lines = np.array(split)  # (lines,) fixed-width bytes: numpy's C string ops below
    starts = np.flatnonzero(np.char.isdigit(lines))
    frames = len(starts)
    per_frame = int(starts[1] - starts[0] - 1) if frames > 1 else len(lines) - 1

    def where(i: int) -> int | None:
        return None if line_map else first_line + i

    if frames * (per_frame + 1) != len(lines) or (frames and not np.array_equal(
            starts, np.arange(frames) * (per_frame + 1))):
        gaps = np.diff(np.append(starts, len(lines)))
        bad = int(np.flatnonzero(gaps != per_frame + 1)[0])
        raise MocapError(f"frame {bad + 1} has {int(gaps[bad]) - 1} bone lines, frame 1 has {per_frame}",
                         path, where(int(starts[bad])))
    if per_frame == 0:
        raise MocapError("frame 1 has no bone lines", path, where(0))
    grid = lines.reshape(frames, per_frame + 1)
    if np.char.str_len(grid[:, 0]).max() > 15:
        raise MocapError("frame number too large", path, where(int(np.argmax(np.char.str_len(grid[:, 0])))
                                                              * (per_frame + 1)))
    numbers = grid[:, 0].astype(np.int64)
    if not np.array_equal(numbers, numbers[0] + np.arange(frames)):
        bad = int(np.flatnonzero(numbers != numbers[0] + np.arange(frames))[0])
        raise MocapError(f"frame number {numbers[bad]} out of sequence (expected {numbers[0] + bad})",
                         path, where(bad * (per_frame + 1)))
    bone_lines = grid[:, 1:]  # (frames, bones) of b"name v1 v2 ..."
    parts = np.char.partition(bone_lines, b" ")  # (frames, bones, 3): name, " ", values
    names = parts[..., 0]
    slot_names = [n.decode("utf-8", "replace") for n in names[0]]
    mismatch = names != names[0]
    if mismatch.any():
        f, k = np.argwhere(mismatch)[0]
        raise MocapError(f"bone line {names[f, k].decode('utf-8', 'replace')[:30]!r} where frame 1 has "
                         f"{slot_names[k]!r} (bones must come in the same order every frame)",
                         path, where(int(f) * (per_frame + 1) + 1 + int(k)))
    counts = np.char.count(bone_lines, b" ")  # values per line (one space each after normalising)
    expected = []
    for k, name in enumerate(slot_names):
        if name == "root":
            expected.append(len(asf.root_order))
        elif name in asf.bones:
            expected.append(len(asf.bones[name].dofs))
        else:
            raise MocapError(f"bone {name[:30]!r} is not in the skeleton {Path(asf.path).name}", path, where(1 + k))
    bad = counts != np.array(expected)
    if bad.any():
        f, k = np.argwhere(bad)[0]
        raise MocapError(f"{slot_names[k]} has {counts[f, k]} values, the skeleton gives it {expected[k]} dofs",
                         path, where(int(f) * (per_frame + 1) + 1 + int(k)))
    if len(set(slot_names)) != len(slot_names):
        raise MocapError("a bone appears twice in one frame", path, where(1))
    needed = {"root"} | {n for n, b in asf.bones.items() if b.dofs}
    absent = sorted(needed - set(slot_names))
    if absent:
        raise MocapError(f"no values for bones {', '.join(absent[:5])} (never filled in)", path, where(0))
    values_text = parts[..., 2]
    try:
        flat = np.array(b" ".join(values_text.ravel().tolist()).split(), dtype=np.float64)
    except ValueError:
        for f, k in np.ndindex(values_text.shape):  # error path only: find the token
            for token in values_text[f, k].split():
                try:
                    float(token)
                except ValueError:
                    raise MocapError(f"{token[:30].decode('utf-8', 'replace')!r} is not a number", path,
                                     where(f * (per_frame + 1) + 1 + k)) from None
        raise MocapError("frame data could not be parsed", path)
    width = int(sum(expected))
    table = flat.reshape(frames, width)
    finite = np.isfinite(table).all(axis=1)
    if not finite.all():
        f = int(np.argmin(finite))
        raise MocapError("frame has a NaN or infinite value", path, where(f * (per_frame + 1)))
    out, col = {}, 0
    to_deg = 1.0 if degrees else 180.0 / np.pi
    for name, count in zip(slot_names, expected):
        block = table[:, col:col + count].copy()
        col += count
        if name == "root":
            rot = [i for i, d in enumerate(asf.root_order) if d.startswith("r")]
            block[:, rot] *= to_deg
        else:
            block *= to_deg
        out[name] = block
    return out, frames


def amc_to_bvh(asf: AsfSkeleton, values: dict[str, np.ndarray], frames: int, *, path: str,
               frame_time: float) -> BvhMotion:
    """The equivalent :class:`BvhMotion` (see the module docstring)."""
    names, parents = _bone_order(asf)
    count = len(names)
    offsets = np.zeros((count, 3))
    ends = np.full((count, 3), np.nan)
    has_child = np.zeros(count, dtype=bool)
    for j, p in enumerate(parents):
        if p >= 0:
            has_child[p] = True
            if p > 0:
                parent = asf.bones[names[p]]
                offsets[j] = parent.direction * parent.length
    offsets[0] = asf.root_position
    channels: list[tuple[str, ...]] = []
    columns = []
    rot_channels = ("Zrotation", "Yrotation", "Xrotation")
    for j, name in enumerate(names):
        if name == "root":
            order = asf.root_order
            v = values["root"]
            trans = np.stack([v[:, order.index(a)] for a in ("tx", "ty", "tz")], axis=1) / asf.length_scale
            rot_order = "".join(d[1] for d in order if d.startswith("r"))
            m = _rotation(v[:, [order.index("r" + a) for a in rot_order]], rot_order)
            c = _rotation(asf.root_orientation, asf.root_axis_order)
            local = c @ m @ c.T
            channels.append(("Xposition", "Yposition", "Zposition", *rot_channels))
            columns.append(trans + asf.root_position)
            columns.append(zyx_euler(local))
            continue
        bone = asf.bones[name]
        if not has_child[j]:
            ends[j] = bone.direction * bone.length
        if not bone.dofs:
            channels.append(())
            continue
        dof_order = "".join(d[1] for d in bone.dofs)
        m = _rotation(values[name], dof_order)
        c = _rotation(bone.axis, bone.axis_order)
        channels.append(rot_channels)
        columns.append(zyx_euler(c @ m @ c.T))
    motion = np.ascontiguousarray(np.concatenate(columns, axis=1))
    hierarchy = Hierarchy(tuple(names), np.asarray(parents, dtype=np.int32), offsets, tuple(channels), ends)
    return BvhMotion(path=path, hierarchy=hierarchy, frame_time=frame_time, motion=motion)


def reference_positions(asf: AsfSkeleton, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """World start position of every bone, ``name -> (frames, 3)``, by the Acclaim formula
    directly (matrices, no Euler angles): an independent path the tests compare against."""
    names, parents = _bone_order(asf)
    v = values["root"]
    order = asf.root_order
    rot_order = "".join(d[1] for d in order if d.startswith("r"))
    c = _rotation(asf.root_orientation, asf.root_axis_order)
    world = {"root": c @ _rotation(v[:, [order.index("r" + a) for a in rot_order]], rot_order) @ c.T}
    start = {"root": np.stack([v[:, order.index(a)] for a in ("tx", "ty", "tz")], 1) / asf.length_scale
             + asf.root_position}
    end = {"root": start["root"]}
    for j, name in enumerate(names[1:], start=1):
        parent = names[parents[j]]
        bone = asf.bones[name]
        c = _rotation(bone.axis, bone.axis_order)
        m = _rotation(values[name], "".join(d[1] for d in bone.dofs)) if bone.dofs else np.eye(3)
        world[name] = world[parent] @ c @ m @ c.T
        start[name] = end[parent]
        end[name] = start[name] + world[name] @ (bone.direction * bone.length)
    return start


def read_asf_amc(amc: bytes, asf: AsfSkeleton, path: str, *, frame_time: float | None = None) -> BvhMotion:
    """AMC bytes + a parsed skeleton -> :class:`BvhMotion` (``frame_time`` default 1/120 s)."""
    if frame_time is not None and not (np.isfinite(frame_time) and frame_time > 0):
        raise MocapError(f"frame time override must be a positive number, got {frame_time!r}", path)
    values, frames = parse_amc(amc, asf, path)
    return amc_to_bvh(asf, values, frames, path=path,
                      frame_time=float(frame_time) if frame_time else 1.0 / DEFAULT_AMC_FPS)
