"""The one validation layer: values that passed parsing (and checksums) checked for type and range.

A checksum proves a manifest is the one written, not that what was written is sane; a query file can
be valid JSON and still carry ``1e308`` for a radius. Every check here raises a one-line
:class:`MocapError` that names the field, what was expected (with the valid range) and what came.

- numbers: :func:`positive_float32` (delta, radius_scale: finite in float32, where the distances
  live), :func:`integer`, :func:`number`;
- command-line arguments: argparse ``type=`` functions (:func:`fps_arg`, :func:`delta_arg`,
  :func:`workers_arg`, :func:`text_arg`), so a bad value stops the run before anything is read;
- records: :func:`check_record` against a table of field checkers; :func:`manifest` checks an
  index manifest (extend :data:`MOTION_FIELDS` / :data:`SETTINGS_FIELDS` for new fields).
"""

from __future__ import annotations

import argparse
import math
import numbers
import re
from collections.abc import Callable, Mapping
from typing import Any, TypeGuard

import numpy as np

from .errors import MocapError

FLOAT32_MAX = float(np.finfo(np.float32).max)     # 3.4028235e+38
FLOAT32_TINY = float(np.finfo(np.float32).tiny)   # 1.1754944e-38, smallest normal float32
MAX_FRAMES = 1 << 40        # per motion and per index: far beyond any library (2M frames = 1.4 GB of text)
FPS_RANGE = (1e-3, 1e6)
MAX_WORKERS = 256

Fail = Callable[[str], Exception]


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_int(value) -> TypeGuard[int | np.integer[Any]]:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return isinstance(value, (numbers.Real, np.floating, np.integer)) and not isinstance(value, bool)


def positive_float32(value, what: str, fail: Fail = MocapError, hi: float = FLOAT32_MAX) -> float:
    """``value`` as a float: a number from the smallest normal float32 to ``hi`` (default the largest
    float32). Larger values overflow the float32 distances (every score NaN, every frame covered)."""
    if not _is_real(value):
        raise fail(f"{what} must be a number, got {_short(value)}")
    value = float(value)
    if not (math.isfinite(value) and FLOAT32_TINY <= value <= hi):
        raise fail(f"{what} must be a positive number from {FLOAT32_TINY:.3g} to {hi:.3g} "
                   f"(finite in float32), got {_short(value)}")
    return value


def number(value, what: str, lo: float, hi: float, fail: Fail = MocapError) -> float:
    """``value`` as a float in ``[lo, hi]`` (finite)."""
    if not _is_real(value) or not math.isfinite(float(value)) or not lo <= float(value) <= hi:
        raise fail(f"{what} must be a number from {lo:g} to {hi:g}, got {_short(value)}")
    return float(value)


def integer(value, what: str, lo: int, hi: int, fail: Fail = MocapError) -> int:
    """``value`` as an int in ``[lo, hi]`` (bools are not integers here)."""
    if not _is_int(value) or not lo <= int(value) <= hi:
        raise fail(f"{what} must be an integer from {lo} to {hi}, got {_short(value)}")
    return int(value)


# --- command-line arguments ----------------------------------------------------------------------

def _arg_number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text[:40]!r} is not a number") from None


def _arg_fail(reason: str) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(reason)


def fps_arg(text: str) -> float:
    """``--fps``: frames per second in :data:`FPS_RANGE` (0, negative, nan and inf refused)."""
    return number(_arg_number(text), "frames per second", *FPS_RANGE, fail=_arg_fail)


def delta_arg(text: str) -> float:
    """``--delta``: see :func:`positive_float32`."""
    return positive_float32(_arg_number(text), "delta", fail=_arg_fail)


def workers_arg(text: str) -> int:
    """``--workers``: 1 to :data:`MAX_WORKERS` processes."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text[:40]!r} is not a whole number") from None
    return integer(value, "workers", 1, MAX_WORKERS, fail=_arg_fail)


def text_arg(text: str) -> str:
    """A non-empty argument without NUL bytes (a file name or column name)."""
    if not text or "\x00" in text:
        raise argparse.ArgumentTypeError(f"must be a non-empty name without NUL bytes, got {text[:40]!r}")
    return text


# --- records ---------------------------------------------------------------------------------------

Check = Callable[[object], str | None]   # value -> what is wrong, or None


def is_int(lo: int, hi: int) -> Check:
    return lambda v: None if _is_int(v) and lo <= v <= hi else f"must be an integer from {lo} to {hi}"


def is_positive_finite(v) -> str | None:
    return None if _is_real(v) and math.isfinite(v) and v > 0 else "must be a finite positive number"


def is_str(v) -> str | None:
    return None if isinstance(v, str) and "\x00" not in v else "must be a string"


def is_nonempty_str(v) -> str | None:
    return None if isinstance(v, str) and v and "\x00" not in v else "must be a non-empty string"


def is_optional(check: Check) -> Check:
    return lambda v: None if v is None else check(v)


def is_bool(v) -> str | None:
    return None if isinstance(v, bool) else "must be true or false"


def is_hex(length: int) -> Check:
    pattern = re.compile(f"[0-9a-f]{{{length}}}")
    return lambda v: None if isinstance(v, str) and pattern.fullmatch(v) else f"must be {length} hex digits"


def is_matching(pattern: str, meaning: str) -> Check:
    compiled = re.compile(pattern)
    return lambda v: None if isinstance(v, str) and compiled.fullmatch(v) else f"must be {meaning}"


def is_relative_path(v) -> str | None:
    """A POSIX path below a folder: not absolute, no ``..``, no empty or NUL parts."""
    if not isinstance(v, str) or not v or "\x00" in v:
        return "must be a non-empty path string"
    parts = v.split("/")
    if v.startswith("/") or any(p in ("", "..") for p in parts):
        return "must be a relative path inside the library (no leading '/', no '..')"
    return None


def is_absolute_path(v) -> str | None:
    if not isinstance(v, str) or not v.startswith("/") or "\x00" in v:
        return "must be an absolute path string"
    return None


def is_shape(columns: int) -> Check:
    def check(v):
        if (isinstance(v, list) and len(v) == 2 and all(_is_int(x) for x in v)
                and 0 <= v[0] <= MAX_FRAMES and v[1] == columns):
            return None
        return f"must be [rows, {columns}] with 0 <= rows <= {MAX_FRAMES}"
    return check


def is_json_scalar(v) -> str | None:
    return None if v is None or isinstance(v, (str, bool, int, float)) else "must be a plain value"


def check_record(record, fields: Mapping[str, Check], where: str, fail: Fail, *,
                 optional: tuple[str, ...] = (), extra: Check | None = None) -> dict:
    """Check a JSON object against ``fields`` (name -> checker): missing and unknown keys and every
    failing value are reported as ``where.name: reason, got value``. ``extra`` checks unknown keys'
    values instead of refusing them."""
    if not isinstance(record, dict):
        raise fail(f"{where} must be a JSON object, got {_short(record)}")
    for name in fields:
        if name not in record and name not in optional:
            raise fail(f"{where}: missing field {name!r}")
    for name, value in record.items():
        check = fields.get(name, extra)
        if check is None:
            raise fail(f"{where}: unknown field {_short(name)}")
        problem = check(value)
        if problem:
            raise fail(f"{where}.{name} {problem}, got {_short(value)}")
    return record


# --- the index manifest ------------------------------------------------------------------------------

MOTION_FIELDS: dict[str, Check] = {
    "path": is_relative_path,
    "frames": is_int(1, MAX_FRAMES),
    "frame_time": is_positive_finite,
    "skeleton": is_nonempty_str,
    "first_frame": is_int(0, MAX_FRAMES),
    "size": is_int(0, (1 << 63) - 1),
    "mtime_ns": is_int(-(1 << 63), (1 << 63) - 1),
    "sha1": is_hex(40),
    "speeds": is_optional(lambda v: None if isinstance(v, dict) and all(
        isinstance(k, str) and _is_real(x) and math.isfinite(x) for k, x in v.items())
        else "must be an object of finite numbers"),
    "companion": is_optional(lambda v: None if isinstance(v, dict) and set(v) == {"path", "size", "mtime_ns", "sha1"}
                             and isinstance(v["path"], str) and v["path"]
                             and is_int(0, (1 << 63) - 1)(v["size"]) is None
                             and is_int(-(1 << 63), (1 << 63) - 1)(v["mtime_ns"]) is None
                             and is_hex(40)(v["sha1"]) is None
                             else "must be an object {path, size, mtime_ns, sha1}"),
}
MOTION_FIELDS.update({"ctime_ns": is_optional(is_int(-(1 << 63), (1 << 63) - 1)),
                      "inode": is_optional(is_int(0, (1 << 64) - 1)),
                      "seen_ns": is_optional(is_int(-(1 << 63), (1 << 63) - 1))})
#: Motion fields an older manifest of the same version may lack (added since; absent = unknown).
OPTIONAL_MOTION_FIELDS = ("companion", "ctime_ns", "inode", "seen_ns")
ERROR_FIELDS: dict[str, Check] = {"path": is_str, "error": is_str}
SETTINGS_FIELDS: dict[str, Check] = {
    "feature": is_nonempty_str,
    "frame_time": is_optional(is_positive_finite),
    "include_tpose": is_bool,
    "skeletons": is_optional(is_nonempty_str),
    "fps_table": is_optional(lambda v: None if isinstance(v, dict) and all(
        isinstance(k, str) and _is_real(x) and math.isfinite(x) and 0 < x <= FPS_RANGE[1] for k, x in v.items())
        else "must be an object of file -> frames per second"),
    "asf": is_optional(is_nonempty_str),
}
#: One frame-rate note of the manifest (``framerate.rate_contradictions``).
RATE_NOTE_FIELDS: dict[str, Check] = {"path": is_str, "fps": is_positive_finite, "likely_fps": is_positive_finite,
                                      "limb_ratio": is_positive_finite, "root_ratio": is_optional(is_positive_finite)}
SKIPPED_FIELDS: dict[str, Check] = {"what": is_str, "reason": is_str, "count": is_int(0, 1 << 62), "example": is_str}


def is_json(v, depth: int = 0) -> str | None:
    """Any JSON value (fields this build does not interpret: checked for shape only)."""
    if depth > 16:
        return "is nested too deep"
    if v is None or isinstance(v, (str, bool, int)):
        return None
    if isinstance(v, float):
        return None if math.isfinite(v) else "must be finite"
    if isinstance(v, list):
        return next((p for p in (is_json(x, depth + 1) for x in v) if p), None)
    if isinstance(v, dict):
        return next((p for p in (is_json(x, depth + 1) for x in v.values()) if p), None)
    return "must be a JSON value"


def _list_of(check_item: Callable[[object, int], None]) -> Check:
    def check(v):
        if not isinstance(v, list):
            return "must be a list"
        for i, item in enumerate(v):
            check_item(item, i)
        return None
    return check


def short(value) -> str:
    """A value's repr cut to one short line, for messages."""
    return _short(value)


def manifest(body: dict, path, *, motion_fields: tuple[str, ...], error_fields: tuple[str, ...],
             feature_dim: int, array_file: str) -> dict:
    """Check every field of an index manifest whose checksum has passed; returns it.

    ``motion_fields`` / ``error_fields``: the fields of the entry records this build reads
    (``IndexEntry``, ``IndexError_``); those in :data:`MOTION_FIELDS` / :data:`ERROR_FIELDS` are
    checked for type and range, the others for being JSON, and any other key is refused.
    Top-level and settings keys this build does not know are accepted as JSON values.

    Raises:
        MocapError: ``invalid manifest: motions[3].frames must be an integer from 1 to ..., got -5:
            rebuild the index`` (naming the manifest file).
    """
    def fail(reason: str) -> MocapError:
        return MocapError(f"invalid manifest: {reason}: rebuild the index", path)

    motion_checks = {k: MOTION_FIELDS.get(k, is_json) for k in motion_fields}
    error_checks = {k: ERROR_FIELDS.get(k, is_json) for k in error_fields}
    motion_optional = tuple(k for k in motion_fields if k not in MOTION_FIELDS or k in OPTIONAL_MOTION_FIELDS)

    def motion(item, i):
        check_record(item, motion_checks, f"motions[{i}]", fail, optional=motion_optional)
        if item["first_frame"] >= item["frames"]:
            raise fail(f"motions[{i}].first_frame {item['first_frame']} is not below frames {item['frames']}")

    def error(item, i):
        check_record(item, error_checks, f"errors[{i}]", fail)

    def records_of(fields: dict[str, Check], where: str) -> Check:
        """A check of a list of records with ``fields`` (``skipped``, ``rate_contradictions``)."""
        def item(record, i: int) -> None:
            check_record(record, fields, f"{where}[{i}]", fail)
        return _list_of(item)

    def settings(v):
        check_record(v, SETTINGS_FIELDS, "settings", fail, optional=tuple(SETTINGS_FIELDS), extra=is_json)
        return None

    array_checks: dict[str, Check] = {
        "file": is_matching(array_file, "an <array>-<hex>.npy file name in the index folder"),
        "shape": lambda v: (None if isinstance(v, list) and len(v) == 2 and all(_is_int(x) for x in v)
                            and 0 <= v[0] <= MAX_FRAMES and 1 <= v[1] <= 1 << 16
                            else f"must be [rows, columns] with 0 <= rows <= {MAX_FRAMES}"),
        "sha256": is_hex(64),
        "version": is_optional(is_int(0, 1 << 31)),
        "columns": is_optional(lambda v: None if isinstance(v, list) and all(isinstance(c, str) for c in v)
                               else "must be a list of column names"),
    }

    def arrays(v):
        if not isinstance(v, dict) or "features" not in v:
            return "must be an object naming at least the 'features' array"
        for name, spec in v.items():
            check_record(spec, array_checks, f"arrays.{name}", fail)
        if v["features"]["shape"][1] != feature_dim:
            return f"must give 'features' {feature_dim} columns"
        return None

    fields: dict[str, Check] = {
        "rate_contradictions": records_of(RATE_NOTE_FIELDS, "rate_contradictions"),
        "manifest_sha256": is_hex(64),
        "format": is_nonempty_str,
        "version": is_int(0, 1 << 31),
        "data_dir": is_absolute_path,
        "settings": settings,
        "arrays": arrays,
        "motions": _list_of(motion),
        "errors": _list_of(error),
        "written": is_str,
        "skipped": records_of(SKIPPED_FIELDS, "skipped"),
    }
    check_record(body, fields, "manifest", fail, optional=("written", "skipped", "rate_contradictions"),
                 extra=is_json)
    total = sum(m["frames"] for m in body["motions"])
    if total > MAX_FRAMES:
        raise fail(f"{total} frames in all (at most {MAX_FRAMES})")
    for name, spec in body["arrays"].items():
        if spec["shape"][0] != total:
            raise fail(f"arrays.{name}.shape has {spec['shape'][0]} rows, the motions {total} frames")
    return body
