"""Matched segments as BVH files: the source's hierarchy (joint names, offsets, channel order, End
Sites) and frame time, and the source's channel values for the segment's frames only.

A source whose frame 0 is a converter's synthetic T-pose (``Motion.first_frame == 1``) keeps that frame
as frame 0 of every export, so the file reads back the same way (MocapSphere skips it as it skips it in
the source) and other tools see the dialect they expect. Frame numbers are 0-based into the source's
MOTION block, inclusive, as everywhere in MocapSphere.
"""

from __future__ import annotations

import csv
import io
import os
import re
from pathlib import Path

import numpy as np

from .bvh import BvhMotion, Hierarchy
from .errors import MocapError

NUMBER_FORMAT = "%.12g"  # float64 channel values to 12 significant digits (sources carry at most ~7)


def hierarchy_text(h: Hierarchy) -> str:
    """The HIERARCHY block of ``h``, joints in file order (parents come first)."""
    children: list[list[int]] = [[] for _ in range(h.num_joints)]
    roots: list[int] = []
    for j, p in enumerate(np.asarray(h.parents).tolist()):
        (roots if p < 0 else children[p]).append(j)
    out = ["HIERARCHY"]

    def vec(v) -> str:
        return " ".join(NUMBER_FORMAT % float(x) for x in v)

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        out.append(f"{pad}{'ROOT' if h.parents[j] < 0 else 'JOINT'} {h.names[j]}")
        out.append(pad + "{")
        out.append(f"{pad}\tOFFSET {vec(h.offsets[j])}")
        if h.channels[j]:
            out.append(f"{pad}\tCHANNELS {len(h.channels[j])} {' '.join(h.channels[j])}")
        for c in children[j]:
            joint(c, depth + 1)
        if not np.isnan(h.end_sites[j]).any():
            out.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {vec(h.end_sites[j])}", f"{pad}\t}}"])
        out.append(pad + "}")

    for r in roots:
        joint(r, 0)
    return "\n".join(out) + "\n"


def segment_frames(frames: int, start: int, end: int, first_frame: int = 0) -> np.ndarray:
    """Rows of the source's MOTION block an export holds: ``[0]`` (a synthetic T-pose) when
    ``first_frame``, then ``start..end`` inclusive. Raises a MocapError when the range is outside."""
    if not 0 <= start <= end < frames:
        raise MocapError(f"segment {start}-{end} is outside the motion's frames 0..{frames - 1}")
    rows = np.arange(start, end + 1)
    return np.r_[0, rows[rows != 0]] if first_frame else rows


def bvh_text(bvh: BvhMotion, rows: np.ndarray) -> str:
    """A complete BVH file of ``bvh``'s hierarchy and frame time with the MOTION rows ``rows``."""
    buf = io.StringIO()
    buf.write(hierarchy_text(bvh.hierarchy))
    buf.write(f"MOTION\nFrames: {len(rows)}\nFrame Time: {bvh.frame_time:.10g}\n")
    np.savetxt(buf, bvh.motion[np.asarray(rows, dtype=np.intp)], fmt=NUMBER_FORMAT, delimiter=" ")
    return buf.getvalue()


def write_new(path: Path, text: str) -> None:
    """Write ``text`` to a file that must not exist yet (an export never overwrites anything)."""
    try:
        with open(path, "x", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
    except FileExistsError:
        raise MocapError("exists already; exports never overwrite a file", path=path) from None
    except OSError as exc:
        raise MocapError(f"cannot write: {exc.strerror or exc}", path=path) from None


def _safe_stem(name: str) -> str:
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", Path(name).stem)[:80]
    return stem or "motion"


def export_segments(matches, load, out_dir: str | Path, *, all_segments: bool = True) -> list[Path]:
    """Write every matched segment of ``matches`` (ranked results with ``file``, ``match``, ``score``,
    ``segments``) as ``out_dir/RANK_STEM_START-END.bvh`` plus ``segments.csv`` listing them.

    ``load(file) -> (BvhMotion, first_frame)`` reads a result's source. ``out_dir`` is created; it must
    be new or empty. Returns the BVH paths in rank order.
    """
    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise MocapError("must be a new or empty folder (exports never overwrite)", path=out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MocapError(f"cannot create the folder: {exc.strerror or exc}", path=out) from None
    written, table = [], []
    for rank, m in enumerate(matches, 1):
        segs = list(getattr(m, "segments", None) or [])
        if not segs:
            continue
        bvh, first = load(m.file)
        for a, b in (segs if all_segments else segs[:1]):
            a, b = int(a), int(b)
            path = out / f"{rank:03d}_{_safe_stem(m.file)}_{a}-{b}.bvh"
            write_new(path, bvh_text(bvh, segment_frames(bvh.num_frames, a, b, first)))
            written.append(path)
            table.append([rank, m.file, m.match, f"{float(m.score):.6g}", a, b, int(bool(first)), path.name])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["rank", "file", "match", "score", "start", "end", "tpose_frame_kept", "bvh"])
    w.writerows(table)
    write_new(out / "segments.csv", buf.getvalue())
    return written


def library_loader(data_dir, *, frame_time=None, skeletons=(), include_tpose=False):
    """``load(file)`` for :func:`export_segments` over an index's library: ``(BvhMotion, first_frame)``,
    read with the index's settings (``skeletons`` a role-table path or loaded kinds)."""
    from .motion import load_motion
    from .skeletons import load_role_table

    kinds = load_role_table(skeletons) if isinstance(skeletons, (str, Path)) and skeletons else (skeletons or ())

    def load(file):
        m = load_motion(os.path.join(str(data_dir), str(file)), frame_time=frame_time, skeletons=kinds,
                        include_tpose=include_tpose, positions=False)
        return m.bvh, int(m.first_frame)

    return load
