"""Peak memory of indexing, and of querying with, one very long BVH file (issue 11, item 16).

    .venv/bin/python bench/bench_memory.py [--frames 2000000] [--work /tmp/bench_memory]
        [--code DIR]   # measure another checkout's mocapsphere_core (e.g. `git archive` of an old commit)

The file is generated once under ``--work`` (never in the repository): the header and frame lines of
the shared CMU file 02_01.bvh, its frame lines repeated until ``--frames`` frames. Each measurement
runs in a fresh subprocess and reports its peak RSS (``ru_maxrss`` from ``os.wait4``) beside the file's size:

- index: ``build_index(LIB, OUT, workers=1)`` (one worker, so the peak is the one file's);
- query clip: what a query reads of a clip outside the index: ``frame_arrays.file_frame_arrays``
  (every frame array), or on code before it ``load_motion(...).features``.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT.parent / "shared" / "data" / "cmu" / "bvh" / "02_01.bvh"


def make_file(path: Path, frames: int) -> None:
    """A valid BVH of ``frames`` frames: SOURCE's header, its frame lines repeated (written in blocks)."""
    if path.exists() and path.stat().st_size > 0:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = SOURCE.read_bytes().replace(b"\r\n", b"\n").split(b"\n")
    motion = next(i for i, line in enumerate(lines) if line.strip() == b"MOTION")
    header = b"\n".join(lines[:motion + 1] + [b"Frames: %d" % frames, lines[motion + 2]]) + b"\n"
    body = [line for line in lines[motion + 3:] if line.strip()]
    block = b"\n".join(body) + b"\n"
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as out:
        out.write(header)
        left = frames
        while left >= len(body):
            out.write(block)
            left -= len(body)
        if left:
            out.write(b"\n".join(body[:left]) + b"\n")
    os.replace(tmp, path)


def peak_rss(code: str, path_dir: str) -> tuple[float, float, int]:
    """Run ``code`` in a fresh interpreter with ``path_dir`` first on sys.path: (peak RSS MiB, s, rc).
    ``os.wait4`` gives that one child's own ``ru_maxrss`` (KiB on Linux)."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", f"import sys; sys.path.insert(0, {path_dir!r})\n" + code],
                            stderr=subprocess.PIPE, text=True)
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    seconds = time.perf_counter() - start
    if proc.returncode:
        print(err.strip().splitlines()[-1] if err.strip() else "(no stderr)")
    return usage.ru_maxrss / 1024.0, seconds, proc.returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2_000_000)
    ap.add_argument("--work", default="/tmp/bench_memory")
    ap.add_argument("--code", default=str(ROOT), help="checkout whose mocapsphere_core is measured")
    ap.add_argument("--only", choices=("index", "query"), default=None)
    args = ap.parse_args()
    work = Path(args.work)
    lib = work / f"lib-{args.frames}"
    big = lib / "long.bvh"
    make_file(big, args.frames)
    size_mib = big.stat().st_size / 2**20
    print(f"{platform.node()} python {platform.python_version()} load {os.getloadavg()}")
    print(f"file: {big} {args.frames} frames, {size_mib:.0f} MiB; code: {args.code}")
    out = work / "index"
    index_code = textwrap.dedent(f"""
        from mocapsphere_core.index import build_index
        i = build_index({str(lib)!r}, {str(out)!r}, workers=1)
        assert len(i.entries) == 1, i.errors
    """)
    query_code = textwrap.dedent(f"""
        try:  # what a query does with a clip outside the index: every frame array of the clip
            from mocapsphere_core.frame_arrays import file_frame_arrays
            feats = file_frame_arrays({str(big)!r})[1]["features"]
        except ImportError:  # older code: features only
            from mocapsphere_core.motion import load_motion
            feats = load_motion({str(big)!r}).features
        assert len(feats) == {args.frames}
    """)
    for name, code in (("index", index_code), ("query clip", query_code)):
        if args.only and not name.startswith(args.only):
            continue
        shutil.rmtree(out, ignore_errors=True)
        mib, seconds, rc = peak_rss(code, args.code)
        print(f"{name:>10}: peak RSS {mib:8.0f} MiB = {mib / size_mib:4.2f} x file size, {seconds:6.1f} s, rc {rc}")
    print(f"load after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
