"""``mocapsphere skeleton FILE...``: per file, the skeleton found and why, or what was missing.

For a table skeleton it names the entry; for a detected one every role joint with its reason
(matched name, topology, geometry). With four or more files (a folder counts as its motion
files) it also checks each file's rate against similar clips (:mod:`.framerate`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .discover import find_motion_files
from .errors import MocapError
from .framerate import describe_contradiction, motion_speeds, pose_descriptor, rate_contradictions
from .motion import motion_from_bvh
from .readers import read_motion_file
from .skeletons import BUILTIN_KINDS, DETECTED_KIND, JOINT_ROLES


def expand(paths: list[str]) -> list[Path]:
    """Files as given; a folder becomes its motion files (recursive)."""
    out: list[Path] = []
    for p in map(Path, paths):
        out.extend(find_motion_files(p).files if p.is_dir() else [p])
    return out


def describe_file(path: Path, *, frame_time=None, skeletons=(), asf=None) -> tuple[list[str], dict | None]:
    """Report lines for one file and, when it loaded, its rate-check record."""
    try:
        _, bvh = read_motion_file(path, frame_time=frame_time, asf=asf)
        motion = motion_from_bvh(bvh, skeletons=skeletons, positions=False)
    except MocapError as exc:
        return [f"{path}: refused: {exc.reason}" + (f" (line {exc.line})" if exc.line else "")], None
    roles, names = motion.roles, bvh.hierarchy.names
    fps = 1.0 / motion.frame_time
    head = f"{path}: {motion.num_frames} frames at {fps:g} fps, {len(names)} joints, skeleton "
    if roles.kind == DETECTED_KIND:
        lines = [head + "detected (no role-table entry matches; roles from names and topology):"]
        for role in JOINT_ROLES:
            j = roles.joints[role]
            lines.append(f"  {role:<15} {names[j]:<28} {(roles.reasons or {}).get(role, '')}")
    else:
        table = {k.name: k for k in (*skeletons, *BUILTIN_KINDS)}
        desc = table[roles.kind].description if roles.kind in table else ""
        lines = [head + f"{roles.kind} (role table{': ' + desc if desc else ''})"]
        lines.append("  " + ", ".join(f"{r}={names[roles.joints[r]]}" for r in JOINT_ROLES))
    sub = roles.subset(roles.feature_joints())
    pos = motion.positions[motion.first_frame:]
    fj = sub.joints  # feature joints by role
    leg = np.median(np.linalg.norm(pos[:, fj["hip_left"]] - pos[:, fj["knee_left"]], axis=1)
                    + np.linalg.norm(pos[:, fj["knee_left"]] - pos[:, fj["ankle_left"]], axis=1))
    feats = motion.features[motion.first_frame:]
    speeds = motion_speeds(feats, pos[:, fj["root"]], float(leg), motion.frame_time)
    lines.append(f"  speeds: limbs {speeds['limb']:.2f} rad/s, root {speeds['root']:.2f} body heights/s")
    return lines, {"path": str(path), "speeds": speeds, "descriptor": pose_descriptor(feats), "fps": fps}


def report(paths: list[str], *, frame_time=None, skeletons=(), asf=None) -> tuple[str, int]:
    """The whole report and the exit status (1 when some file was refused)."""
    out, records, refused = [], [], 0
    for path in expand(paths):
        lines, record = describe_file(path, frame_time=frame_time, skeletons=skeletons, asf=asf)
        out.extend(lines)
        if record is None:
            refused += 1
        else:
            records.append(record)
    if len(records) >= 4:
        found = rate_contradictions([r["path"] for r in records], [r["speeds"] for r in records],
                                    np.stack([r["descriptor"] for r in records]), [r["fps"] for r in records])
        out.append(f"frame rates: {len(found)} of {len(records)} files contradict their rate")
        out.extend("  " + describe_contradiction(c) for c in found)
    else:
        out.append("frame rates: not checked (give four or more files, or a folder)")
    return "\n".join(out), 1 if refused else 0
