"""Frame rates: the per-file table (``--fps-table``), and files whose motion contradicts their rate.

A file's rate is, first to last: its row in the fps table (``file,fps``; ``file`` is the path
relative to the library or a bare file name), the library's ``--fps``, the file's own (BVH
``Frame Time``; AMC: 120 Hz).

Contradictions: a wrong rate scales every speed by the same factor (raw amc2bvh output claims
30 Hz for 120 Hz data, so its limbs turn 4x slower per second). Speeds also differ by activity
(a dash is 4x a walk), so a file is compared with its nearest neighbours in pose space (mean and
spread of its 24-D features, which do not depend on the rate), not with the whole library: when
both its limb angular speed (rad/s) and its root travel (body heights/s) sit 1.8-6x off its
neighbours', by the same factor within 12 %, and that factor turns its rate into a common one
(24, 25, 30, 50, 60, 100, 120, 240 fps, within 25 %: the clip may also be a slow or quick mover),
it is reported with that rate. Clips that stand still (root under 0.05 body heights/s) are never judged.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from typing import cast

import numpy as np

from .errors import MocapError

COMMON_RATES = (24.0, 25.0, 30.0, 48.0, 50.0, 60.0, 100.0, 120.0, 240.0)
NEIGHBOURS = 5
RATIO_RANGE = (1.8, 6.0)
AGREEMENT = 1.12  # a wrong clock scales limb and root speeds alike: they must agree within 12 %
SNAP = 0.25
MIN_ROOT_SPEED = 0.05  # body heights per second: below it a clip stands still and says nothing


def read_fps_table(path: str | Path) -> dict[str, float]:
    """``file -> fps`` from a CSV with columns ``file,fps`` (other columns ignored)."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            if not reader.fieldnames or not {"file", "fps"} <= {f.strip() for f in reader.fieldnames}:
                raise MocapError("fps table needs the columns file,fps", path, 1)
            table = {}
            for row in reader:
                row = {k.strip(): (v or "").strip() for k, v in row.items() if k}
                try:
                    fps = float(row["fps"])
                except ValueError:
                    raise MocapError(f"fps {row['fps'][:20]!r} is not a number", path, reader.line_num) from None
                if not (np.isfinite(fps) and 0 < fps <= 10000):
                    raise MocapError(f"fps must be a positive number, got {row['fps'][:20]!r}", path, reader.line_num)
                if not row["file"]:
                    raise MocapError("empty file name", path, reader.line_num)
                table[PurePosixPath(row["file"].replace("\\", "/")).as_posix()] = fps
    except OSError as exc:
        raise MocapError(f"cannot read fps table: {exc.strerror or exc}", path) from None
    except UnicodeDecodeError:
        raise MocapError("fps table is not UTF-8 text", path) from None
    return table


def frame_time_for(rel: str, settings: dict) -> float | None:
    """Seconds per frame for the file at ``rel`` (library-relative POSIX path) under an index's
    settings (``fps_table``, ``frame_time``); ``None``: the file's own rate."""
    table = settings.get("fps_table") or {}
    fps = table.get(rel) or table.get(PurePosixPath(rel).name)
    if fps:
        return 1.0 / fps
    return settings.get("frame_time")


def motion_speeds(features: np.ndarray, root: np.ndarray, leg_length: float, frame_time: float) -> dict:
    """``{"limb": rad/s, "root": body heights/s}`` of one clip.

    Args:
        features: ``(frames, 24)`` unit limb vectors.
        root: ``(frames, 3)`` root positions.
        leg_length: median hip-to-ankle length; a body height is taken as twice it.
    """
    f = np.asarray(features, np.float64).reshape(len(features), 8, 3)
    if len(f) < 2 or leg_length <= 0:
        return {"limb": 0.0, "root": 0.0}
    # angle between unit vectors as 2 asin(chord / 2): exact for small angles, where arccos of a
    # float32 dot product near 1 would report noise as motion
    chord = np.linalg.norm(f[1:] - f[:-1], axis=-1)
    turn = (2 * np.arcsin(np.clip(chord / 2, 0.0, 1.0))).mean()
    travel = np.linalg.norm(np.diff(root, axis=0), axis=1).mean() / (2 * leg_length)
    return {"limb": float(turn / frame_time), "root": float(travel / frame_time)}


def pose_descriptor(features: np.ndarray) -> np.ndarray:
    """``(48,)`` mean and standard deviation of a clip's features: what it does, not how fast."""
    f = np.asarray(features, np.float64)
    return np.concatenate([f.mean(axis=0), f.std(axis=0)])


def snap_rate(fps: float) -> float:
    """The nearest common rate when within :data:`SNAP`, else ``fps`` rounded."""
    best = min(COMMON_RATES, key=lambda r: abs(r - fps) / r)
    return best if abs(best - fps) <= SNAP * best else float(round(fps))


#: Candidates per file kept from the fast pass of :func:`pose_neighbours`, beyond the ``k`` it returns.
NEIGHBOUR_MARGIN = 16


def pose_neighbours(desc: np.ndarray, k: int) -> np.ndarray:
    """``(files, k)`` int: each row's ``k`` nearest other rows of ``desc`` ``(files, d)`` float64 by
    Euclidean distance (the same set as sorting each row's exact distances; ties in any order).

    Why two passes: the exact ``(block, files, d)`` difference arrays cost O(files^2 d) element
    operations, 9.2 s at 7,840 files (a 4M-frame library), after every index run. Candidates come
    from squared distances ``|a|^2 + |b|^2 - 2 a.b`` by blocks (one BLAS product each, 0.3 s), and
    only those are ranked by their exact distances: the rounding of the fast pass (~1e-12 here)
    could only swap rows whose distances tie to that precision, far inside the margin.
    """
    n = len(desc)
    near = np.empty((n, k), dtype=np.intp)
    if k <= 0:
        return near
    take = min(n - 1, k + NEIGHBOUR_MARGIN)
    sq = np.einsum("ij,ij->i", desc, desc)
    step = max(1, (1 << 22) // max(1, n))  # rows per block: a (step, files) float64 block of 32 MB
    for a in range(0, n, step):  # loop over blocks of files
        rows = np.arange(a, min(n, a + step))
        approx = sq[rows, None] + sq[None, :] - 2.0 * (desc[rows] @ desc.T)
        approx[np.arange(rows.size), rows] = np.inf  # never a file's own neighbour
        cand = np.argpartition(approx, take - 1, axis=1)[:, :take]
        exact = np.linalg.norm(desc[rows, None] - desc[cand], axis=-1)  # (block, take, d) only
        exact[cand == rows[:, None]] = np.inf
        near[rows] = np.take_along_axis(cand, np.argsort(exact, axis=1)[:, :k], axis=1)
    return near


def rate_contradictions(paths: list[str], speeds: list[dict | None], descriptors: np.ndarray,
                        fps: list[float]) -> list[dict]:
    """Files whose speeds sit 1.8-6x off their pose neighbours' (see the module docstring).

    Args:
        paths, speeds, fps: per file; ``speeds`` from :func:`motion_speeds` (``None``: unknown).
        descriptors: ``(files, 48)`` from :func:`pose_descriptor`.
    Returns:
        ``[{"path", "fps", "likely_fps", "limb_ratio", "root_ratio"}]``.
    """
    known = [i for i, s in enumerate(speeds) if s and s["limb"] > 0]
    if len(known) < 4:
        return []
    desc = np.asarray(descriptors, np.float64)[known]
    k = min(NEIGHBOURS, len(known) - 1)
    near = pose_neighbours(desc, k)
    have = cast(list[dict], speeds)  # read at the known files only, none of them None
    limb = np.array([have[i]["limb"] for i in known])
    root = np.array([have[i]["root"] for i in known])
    out = []
    lo, hi = RATIO_RANGE
    ratios = limb / np.median(limb[near], axis=1)  # per file, against its neighbours' median
    off = ((lo <= ratios) & (ratios <= hi)) | ((lo <= 1 / ratios) & (1 / ratios <= hi))
    for row in np.flatnonzero(off).tolist():  # loop over the few files off their neighbours
        i, ratio = known[row], ratios[row]
        their_root = np.median(root[near[row]])
        if root[row] <= MIN_ROOT_SPEED or their_root <= MIN_ROOT_SPEED:
            continue  # a clip standing still cannot tell a slow clock from a calm mover
        root_ratio = root[row] / their_root
        if abs(np.log(root_ratio / ratio)) > np.log(AGREEMENT):
            continue  # limbs and root disagree: another way of moving, not another clock
        likely = fps[i] / np.sqrt(ratio * root_ratio)
        if min(abs(likely - r) / r for r in COMMON_RATES) > SNAP:
            continue  # a wrong clock is off by the ratio of two rates people record at
        out.append({"path": paths[i], "fps": fps[i], "likely_fps": snap_rate(likely),
                    "limb_ratio": round(float(ratio), 2),
                    "root_ratio": None if root_ratio is None else round(float(root_ratio), 2)})
    return out


def describe_contradiction(c: dict) -> str:
    """One line for the index summary and ``mocapsphere skeleton``."""
    how = "faster" if c["limb_ratio"] > 1 else "slower"
    factor = c["limb_ratio"] if c["limb_ratio"] > 1 else 1 / c["limb_ratio"]
    root = "" if c["root_ratio"] is None else f", root travel {c['root_ratio']:.2f}x"
    return (f"{c['path']}: moves {factor:.1f}x {how} than similar clips at {c['fps']:g} fps "
            f"(limb turning {c['limb_ratio']:.2f}x{root}); likely {c['likely_fps']:g} fps: "
            f"add it to --fps-table")


def library_rate_contradictions(index) -> list[dict]:
    """:func:`rate_contradictions` over a :class:`~.index.LibraryIndex`: the list its manifest
    records (``index.rate_notes``, found when the index was written), else computed from its entries'
    speeds and its feature matrix (2.1 s at 7,840 files, which every open of a 4M-frame library paid)."""
    if index.rate_notes is not None:
        return list(index.rate_notes)
    return entries_rate_contradictions(index.entries, (index.motion_features(i) for i in range(len(index.entries))))


def entries_rate_contradictions(entries, features) -> list[dict]:
    """:func:`rate_contradictions` of index entries (``path``, ``speeds``, ``frame_time``,
    ``first_frame``, ``frames``) and an iterable of their ``(frames, 24)`` features, in order."""
    return entries_rate_check(entries, features)()


def entries_rate_check(entries, features) -> Callable[[], list[dict]]:
    """:func:`entries_rate_contradictions` in two steps: the pose descriptors now (``(files, 48)``,
    from ``features``), the neighbour search when the returned function is called. The indexer calls
    it once the frame arrays are written and their blocks' pages handed back, so the search's 32 MB
    blocks do not add to the build's peak (4M frames: build tree PSS 742 MiB searched before the write,
    738 after it without the trim, 681 with it; 671 when the notes were computed after the reload)."""
    entries = list(entries)
    if sum(1 for e in entries if e.speeds) < 4:
        return lambda: []  # too few clips with speeds to compare (indexes written before speeds existed)
    descriptors = np.stack([pose_descriptor(f[e.first_frame:] if e.frames > e.first_frame else f)
                            for e, f in zip(entries, features)])
    return lambda: rate_contradictions([e.path for e in entries], [e.speeds for e in entries],
                                       descriptors, [1.0 / e.frame_time for e in entries])
