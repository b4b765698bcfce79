"""Synthetic BVH written from code, for tests: arbitrary hierarchies, channel lists and rotations.

Stable API (other test files import it):

- :class:`Joint` / :func:`joint`: a hierarchy node (name, OFFSET, channel list, children, End Site).
- :func:`flatten` -> joints in BVH file order with parent indices; :func:`channel_count`.
- :func:`write_bvh` -> BVH text for roots + a ``(frames, channels)`` motion array, with dialect
  knobs (line ends, indent, number format, declared ``Frames:``, final newline).
- :func:`random_motion`: random angles (and positions) for every channel, ``(frames, channels)``.
- :func:`humanoid`: a T-pose humanoid named like one of the built-in skeleton kinds, standing on
  +Y and facing +Z (its left is +X), plus :func:`tpose_motion` (all rotations zero).
- :func:`write_file`: write text (or bytes) to a path and return the path.

Units are arbitrary; angles are degrees, intrinsic in the listed channel order (BVH convention).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROT_ZYX = ("Zrotation", "Yrotation", "Xrotation")
ROT_ZXY = ("Zrotation", "Xrotation", "Yrotation")
POS = ("Xposition", "Yposition", "Zposition")
ROOT6 = POS + ROT_ZYX


@dataclass
class Joint:
    """One BVH joint.

    Attributes:
        name: written verbatim after ROOT/JOINT (may hold spaces, ``:``, ``.``, ``-``).
        offset: OFFSET (3 numbers).
        channels: channel names in file order; ``()`` writes ``CHANNELS 0``, ``None`` omits the line.
        children: child joints.
        end_site: OFFSET of an End Site block, or ``None`` for none.
    """

    name: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    channels: tuple[str, ...] | None = ROT_ZYX
    children: list["Joint"] = field(default_factory=list)
    end_site: tuple[float, float, float] | None = None


def joint(name: str, offset=(0.0, 0.0, 0.0), channels=ROT_ZYX, children=(), end_site=None) -> Joint:
    """Shorthand constructor for :class:`Joint`."""
    return Joint(name, tuple(float(v) for v in offset), None if channels is None else tuple(channels),
                 list(children), None if end_site is None else tuple(float(v) for v in end_site))


def _roots(roots: Joint | Sequence[Joint]) -> list[Joint]:
    return [roots] if isinstance(roots, Joint) else list(roots)


def flatten(roots: Joint | Sequence[Joint]) -> list[tuple[Joint, int]]:
    """Joints in BVH file order (depth first), each with its parent's index (-1 for a root)."""
    out: list[tuple[Joint, int]] = []

    def visit(node: Joint, parent: int) -> None:
        out.append((node, parent))
        me = len(out) - 1
        for child in node.children:
            visit(child, me)

    for root in _roots(roots):
        visit(root, -1)
    return out


def channel_count(roots: Joint | Sequence[Joint]) -> int:
    """Total channels, i.e. the width of the motion array."""
    return sum(len(j.channels or ()) for j, _ in flatten(roots))


def _number(value: float, fmt: str | Callable[[float], str]) -> str:
    return fmt(value) if callable(fmt) else fmt % value


def write_bvh(roots: Joint | Sequence[Joint], motion: np.ndarray, frame_time: float = 1 / 120, *,
              newline: str = "\n", indent: str = "  ", number_format: str | Callable = "%.10g",
              frames_declared: int | None = None, final_newline: bool = True,
              frame_time_text: str | None = None) -> str:
    """BVH text for a hierarchy and its motion.

    Args:
        roots: one root joint or several (several ROOT blocks).
        motion: ``(frames, channels)`` values in :func:`flatten` channel order.
        frame_time: seconds per frame written to ``Frame Time:``.
        newline: ``"\\n"``, ``"\\r\\n"`` or ``"\\r"``.
        indent: one nesting level (``"\\t"`` for tabs).
        number_format: ``%``-format or callable for every number (``"%.6e"`` for scientific).
        frames_declared: the ``Frames:`` value (default: the true frame count).
        final_newline: end the file with ``newline``.
        frame_time_text: write this instead of ``frame_time`` (for hostile values).
    """
    motion = np.asarray(motion, dtype=np.float64).reshape(len(motion), -1) if len(motion) else \
        np.zeros((0, channel_count(roots)))
    lines = ["HIERARCHY"]

    def emit(node: Joint, depth: int, keyword: str) -> None:
        pad = indent * depth
        lines.append(f"{pad}{keyword} {node.name}")
        lines.append(pad + "{")
        inner = pad + indent
        lines.append(inner + "OFFSET " + " ".join(_number(v, number_format) for v in node.offset))
        if node.channels is not None:
            lines.append(inner + f"CHANNELS {len(node.channels)}" +
                         "".join(" " + c for c in node.channels))
        for child in node.children:
            emit(child, depth + 1, "JOINT")
        if node.end_site is not None:
            lines.append(inner + "End Site")
            lines.append(inner + "{")
            lines.append(inner + indent + "OFFSET " +
                         " ".join(_number(v, number_format) for v in node.end_site))
            lines.append(inner + "}")
        lines.append(pad + "}")

    for root in _roots(roots):
        emit(root, 0, "ROOT")
    lines.append("MOTION")
    lines.append(f"Frames: {len(motion) if frames_declared is None else frames_declared}")
    lines.append("Frame Time: " + (frame_time_text if frame_time_text is not None else repr(float(frame_time))))
    for row in motion:
        lines.append(" ".join(_number(float(v), number_format) for v in row))
    text = newline.join(lines)
    return text + newline if final_newline else text


def write_file(path: str | Path, content: str | bytes) -> Path:
    """Write text (UTF-8, line ends kept as given) or bytes; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(content.encode("utf-8") if isinstance(content, str) else content)
    return path


def random_motion(roots: Joint | Sequence[Joint], frames: int, rng: np.random.Generator, *,
                  angle_range: float = 180.0, position_range: float = 10.0) -> np.ndarray:
    """``(frames, channels)``: uniform angles in ±angle_range degrees, positions in ±position_range."""
    cols = []
    for node, _ in flatten(roots):
        for chan in node.channels or ():
            span = angle_range if chan.endswith("rotation") else position_range
            cols.append(rng.uniform(-span, span, frames))
    return np.stack(cols, axis=1) if cols else np.zeros((frames, 0))


# --- humanoids named like the built-in skeleton kinds -------------------------------------------
# World T-pose positions (Y up, facing +Z, left = +X) of the points a humanoid is made of.
_POINTS = {
    "floor": (0.0, 0.0, 0.0), "root": (0.0, 100.0, 0.0), "spine_top": (0.0, 112.0, 0.0), "chest": (0.0, 128.0, 0.0),
    "neck": (0.0, 145.0, 0.0), "head": (0.0, 160.0, 0.0),
    "hip": (10.0, 95.0, 0.0), "knee": (10.0, 52.0, 0.0), "ankle": (10.0, 8.0, 0.0),
    "toe": (10.0, 0.0, 12.0), "collar": (5.0, 142.0, 0.0), "shoulder": (18.0, 142.0, 0.0),
    "elbow": (45.0, 142.0, 0.0), "wrist": (70.0, 142.0, 0.0), "finger": (80.0, 142.0, 0.0),
}


def _point(key: str, side: int) -> np.ndarray:
    p = np.array(_POINTS[key])
    p[0] *= side if side else 1
    return p


# Per kind: name of each point (per side for limbs: a format with {L}/{R}-style side tokens) and
# the chain layout. Each entry: (name, point key, side, parent name or None).
def _kind_layout(kind: str) -> list[tuple[str, str, int, str | None]]:
    def limbs(fmt: Callable[[str, int], str], pelvis: str, chest: str, hip_joint: Callable | None,
              collar: Callable | None):
        rows = []
        for side in (1, -1):
            up = pelvis
            if hip_joint is not None:
                rows.append((hip_joint(side), "root", side, pelvis))
                up = hip_joint(side)
            rows += [(fmt("hip", side), "hip", side, up), (fmt("knee", side), "knee", side, fmt("hip", side)),
                     (fmt("ankle", side), "ankle", side, fmt("knee", side))]
            top = chest
            if collar is not None:
                rows.append((collar(side), "collar", side, chest))
                top = collar(side)
            rows += [(fmt("shoulder", side), "shoulder", side, top),
                     (fmt("elbow", side), "elbow", side, fmt("shoulder", side)),
                     (fmt("wrist", side), "wrist", side, fmt("elbow", side))]
        return rows

    if kind in ("cmu_cgspeed_mb", "mixamo"):
        pre = "mixamorig:" if kind == "mixamo" else ""
        names = {"hip": "UpLeg", "knee": "Leg", "ankle": "Foot", "shoulder": "Arm", "elbow": "ForeArm",
                 "wrist": "Hand"}
        fmt = lambda k, s: f"{pre}{'Left' if s > 0 else 'Right'}{names[k]}"  # noqa: E731
        hips, spine = f"{pre}Hips", f"{pre}Spine"
        if kind == "cmu_cgspeed_mb":
            rows = [(hips, "root", 0, None), ("LowerBack", "root", 0, hips), (spine, "spine_top", 0, "LowerBack"),
                    ("Spine1", "chest", 0, spine), ("Neck", "neck", 0, "Spine1"), ("Head", "head", 0, "Neck")]
            return rows + limbs(fmt, hips, "Spine1", lambda s: "LHipJoint" if s > 0 else "RHipJoint",
                                lambda s: "LeftShoulder" if s > 0 else "RightShoulder")
        rows = [(hips, "root", 0, None), (spine, "spine_top", 0, hips), (f"{pre}Spine1", "chest", 0, spine),
                (f"{pre}Neck", "neck", 0, f"{pre}Spine1"), (f"{pre}Head", "head", 0, f"{pre}Neck")]
        return rows + limbs(fmt, hips, f"{pre}Spine1", None,
                            lambda s: f"{pre}{'Left' if s > 0 else 'Right'}Shoulder")
    if kind == "bandai_namco":
        names = {"hip": "UpperLeg", "knee": "LowerLeg", "ankle": "Foot", "shoulder": "UpperArm",
                 "elbow": "LowerArm", "wrist": "Hand"}
        fmt = lambda k, s: f"{names[k]}_{'L' if s > 0 else 'R'}"  # noqa: E731
        rows = [("joint_Root", "floor", 0, None), ("Hips", "root", 0, "joint_Root"), ("Spine", "spine_top", 0, "Hips"),
                ("Chest", "chest", 0, "Spine"), ("Neck", "neck", 0, "Chest"), ("Head", "head", 0, "Neck")]
        return rows + limbs(fmt, "Hips", "Chest", None, lambda s: f"Shoulder_{'L' if s > 0 else 'R'}")
    if kind == "cmu_cgspeed_daz":
        names = {"hip": "Thigh", "knee": "Shin", "ankle": "Foot", "shoulder": "Shldr", "elbow": "ForeArm",
                 "wrist": "Hand"}
        fmt = lambda k, s: f"{'l' if s > 0 else 'r'}{names[k]}"  # noqa: E731
        rows = [("hip", "root", 0, None), ("abdomen", "spine_top", 0, "hip"), ("chest", "chest", 0, "abdomen"),
                ("neck", "neck", 0, "chest"), ("head", "head", 0, "neck")]
        # Daz: the role spine_top is "chest"; abdomen sits between.
        return rows + limbs(fmt, "hip", "chest", None, lambda s: f"{'l' if s > 0 else 'r'}Collar")
    if kind == "cmu_amc2bvh":
        names = {"hip": "femur", "knee": "tibia", "ankle": "foot", "shoulder": "humerus", "elbow": "radius",
                 "wrist": "wrist"}
        fmt = lambda k, s: f"{'l' if s > 0 else 'r'}{names[k]}"  # noqa: E731
        rows = [("hip", "root", 0, None), ("lowerback", "spine_top", 0, "hip"), ("upperback", "chest", 0, "lowerback"),
                ("lowerneck", "neck", 0, "upperback"), ("head", "head", 0, "lowerneck")]
        return rows + limbs(fmt, "hip", "upperback", None, lambda s: f"{'l' if s > 0 else 'r'}clavicle")
    raise ValueError(f"unknown synthetic kind {kind!r}")


HUMANOID_KINDS = ("cmu_cgspeed_mb", "bandai_namco", "cmu_cgspeed_daz", "cmu_amc2bvh", "mixamo")


def humanoid(kind: str = "cmu_cgspeed_mb", *, rotation: tuple[str, ...] = ROT_ZYX,
             root_channels: tuple[str, ...] | None = None, all_positions: bool = False,
             scale: float = 1.0, end_sites: bool = True) -> Joint:
    """A T-pose humanoid named like ``kind`` (one of :data:`HUMANOID_KINDS`).

    With zero rotations it stands on +Y, faces +Z, arms along ±X (left = +X), legs straight down.

    Args:
        rotation: rotation channels of every joint (order matters).
        root_channels: the root's channels (default positions + ``rotation``).
        all_positions: every joint gets 6 channels like Bandai Namco files (positions first); use
            :func:`tpose_motion` so the position channels repeat the OFFSETs.
        scale: multiply every length.
        end_sites: add End Sites on the head, wrists and ankles.
    """
    layout = _kind_layout(kind)
    world = {name: _point(key, side) * scale for name, key, side, _ in layout}
    nodes: dict[str, Joint] = {}
    root = None
    for name, key, side, parent in layout:
        offset = world[name] - (world[parent] if parent else 0.0)
        chans = POS + tuple(rotation) if all_positions else tuple(rotation)
        if parent is None:
            chans = root_channels if root_channels is not None else POS + tuple(rotation)
        node = joint(name, offset, chans)
        if end_sites and key in ("head", "wrist", "ankle"):
            node.end_site = (0.0, 5.0 * scale, 0.0) if key == "head" else \
                ((10.0 * scale * (side or 1), 0.0, 0.0) if key == "wrist" else (0.0, -5.0 * scale, 10.0 * scale))
        nodes[name] = node
        if parent is None:
            root = node
        else:
            nodes[parent].children.append(node)
    assert root is not None
    return root


def tpose_motion(roots: Joint | Sequence[Joint], frames: int = 1) -> np.ndarray:
    """``(frames, channels)``: zero rotations; position channels equal the joint's OFFSET."""
    row = []
    for node, _ in flatten(roots):
        for chan in node.channels or ():
            row.append(node.offset["XYZ".index(chan[0])] if chan.endswith("position") else 0.0)
    return np.tile(np.array(row, dtype=np.float64), (frames, 1))


def column(roots: Joint | Sequence[Joint], joint_name: str, channel: str) -> int:
    """Motion column of one joint's channel (for setting a particular angle)."""
    col = 0
    for node, _ in flatten(roots):
        for chan in node.channels or ():
            if node.name == joint_name and chan == channel:
                return col
            col += 1
    raise KeyError(f"{joint_name}.{channel}")


def library_index(motions, *, fps=30.0, first_frames=None, channels=None, hands=None, feet=None, data_dir="."):
    """The real in-memory ``LibraryIndex`` (``index.index_from_features``) of ``{path: (frames, 24)
    features}``, with a ``channels`` frame array (``{path: (frames, 4)}``), a ``hands`` frame array
    (``{path: (frames, 6)}``) and a ``feet`` one (``{path: (frames, 1)}``), zeros where not given."""
    from mocapsphere_core.index import index_from_features

    names = list(motions)
    first_frames = first_frames or {}
    blocks = [(n, np.asarray(motions[n], np.float32), 1.0 / fps, first_frames.get(n, 0)) for n in names]
    given = {"channels": (channels, 4), "hands": (hands, 6), "feet": (feet, 1)}
    arrays = {name: [np.asarray(rows[n], np.float32) if rows and n in rows
                     else np.zeros((len(motions[n]), width), np.float32) for n in names]
              for name, (rows, width) in given.items()}
    return index_from_features(blocks, data_dir=data_dir, arrays=arrays)
