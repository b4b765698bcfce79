"""Which files below a library folder are motions, and why every other one is not read.

Motion files: ``.bvh`` and ``.amc`` (each also ``.gz``-compressed), extensions matched without
regard to case. ``.asf`` skeletons are read with their ``.amc`` files. Nothing is skipped
silently: every file or folder not read is counted under a reason (``12 .fbx files: format not
supported``, ``1 symlink to a folder: not followed``) that the index summary prints.
"""

from __future__ import annotations

import errno
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

#: name ending (lower case) -> reader format
MOTION_FORMATS = {".bvh": "bvh", ".bvh.gz": "bvh", ".amc": "amc", ".amc.gz": "amc"}
#: skeleton files read with the motions that need them, not on their own
COMPANION_SUFFIXES = (".asf", ".asf.gz")
#: motion formats people keep beside BVH that MocapSphere does not read
KNOWN_UNSUPPORTED = (".fbx", ".c3d", ".npz", ".npy", ".trc", ".htr", ".trc", ".bip", ".glb", ".gltf",
                     ".dae", ".pkl", ".h5", ".hdf5", ".mat", ".v", ".vsk", ".x2d", ".mvnx", ".mb", ".ma",
                     ".blend", ".max", ".tak", ".xcp")


def motion_format(name: str | Path) -> str | None:
    """``"bvh"`` or ``"amc"`` for a motion file name (any case, optionally ``.gz``), else None."""
    low = str(name).lower()
    for suffix, fmt in MOTION_FORMATS.items():
        if low.endswith(suffix):
            return fmt
    return None


def _suffix(name: str) -> str:
    low = name.lower()
    base = low[:-3] if low.endswith(".gz") else low
    ext = os.path.splitext(base)[1]
    return (ext + ".gz") if low.endswith(".gz") and ext else (ext or ("(no extension)" if "." not in low else low))


@dataclass
class Discovery:
    """Result of :func:`find_motion_files`.

    Attributes:
        files: motion files, sorted.
        skipped: ``(what, reason) -> count`` of files and folders not read.
        examples: ``(what, reason) -> first such path`` (relative to the library).
    """

    files: list[Path] = field(default_factory=list)
    skipped: Counter = field(default_factory=Counter)
    examples: dict = field(default_factory=dict)
    other_suffixes: set = field(default_factory=set)

    def skip(self, what: str, reason: str, rel: str) -> None:
        self.skipped[(what, reason)] += 1
        self.examples.setdefault((what, reason), rel)

    def records(self) -> list[dict]:
        """JSON-ready rows ``{"what", "reason", "count", "example"}``, most frequent first."""
        rows = []
        for (w, r), n in sorted(self.skipped.items(), key=lambda kv: (-kv[1], kv[0])):
            example = self.examples[(w, r)]
            if w == "other files":
                r = f"{r} ({', '.join(sorted(self.other_suffixes))})"
            rows.append({"what": w, "reason": r, "count": n, "example": example})
        return rows


def describe_skipped(records: list[dict]) -> list[str]:
    """``["12 .fbx files: format not supported", "1 symlink to a folder: not followed"]``."""
    out = []
    for rec in records:
        what, count = rec["what"], rec["count"]
        noun = what if count != 1 else _singular(what)
        out.append(f"{count} {noun}: {rec['reason']} (e.g. {rec['example']})")
    return out


def _singular(what: str) -> str:
    if what == "symlinks to folders":
        return "symlink to a folder"
    for plural, single in (("files", "file"), ("folders", "folder"), ("symlinks", "symlink")):
        what = what.replace(plural, single)
    return what


def _is_loop(path: Path) -> bool:
    try:
        os.stat(path)
    except OSError as exc:
        return exc.errno == errno.ELOOP
    return False


def find_motion_files(data_dir: str | Path, skip: Path | None = None) -> Discovery:
    """Motion files below ``data_dir`` (recursive, sorted), and the count of everything else.

    ``skip`` (the index folder, when it lies inside) is left out without a count. Symlinks to
    folders are not followed (a loop could never end); symlinks to files are read like files.
    """
    data_dir = Path(data_dir)
    found = Discovery()
    skip = skip.resolve() if skip is not None else None
    for folder, dirs, files in os.walk(data_dir, followlinks=False):
        kept = []
        for d in sorted(dirs):
            full = Path(folder, d)
            rel = full.relative_to(data_dir).as_posix()
            if skip is not None and full.resolve() == skip:
                continue
            if full.is_symlink():
                found.skip("symlinks to folders", "not followed", rel)
            elif d.startswith("."):
                found.skip("hidden folders", "not searched", rel)
            else:
                kept.append(d)
        dirs[:] = kept
        for name in sorted(files):
            full = Path(folder, name)
            rel = full.relative_to(data_dir).as_posix()
            low = name.lower()
            if name.startswith("."):  # also macOS "._x.bvh" AppleDouble files, which are not BVH
                found.skip("hidden files", "not read", rel)
            elif motion_format(name):
                if full.is_symlink() and not full.exists():
                    if _is_loop(full):
                        found.skip("looping symlinks", "the link leads back to itself", rel)
                    else:
                        found.skip("broken symlinks", "target missing", rel)
                else:
                    found.files.append(full)
            elif low.endswith(COMPANION_SUFFIXES):
                continue  # ASF skeletons: read with their AMC files
            elif _suffix(name).removesuffix(".gz") in KNOWN_UNSUPPORTED:
                found.skip(f"{_suffix(name)} files", "format not supported", rel)
            else:
                found.skip("other files", "not motion files", rel)
                found.other_suffixes.add(_suffix(name))
    found.files.sort()
    return found
