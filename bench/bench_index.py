"""Cold index build of a BVH library, side by side with the parsing floor and upc-pymotion.

    .venv/bin/python bench/bench_index.py [--data ../shared/data/cmu] [--repeat 3]
        [--pymotion-python /tmp/benchvenv/bin/python] [--workers N]

Every column is one whole subprocess, timed by wall clock (start to exit, imports included), run
``--repeat`` times; the table shows the median, min and max, plus the process tree's CPU seconds and
peak RSS (from ``os.wait4``). Columns:

- floor: a bare read plus ``np.fromstring(sep=" ")`` of every MOTION block, one process (the
  issue's "parsing floor"); "floor x2" is the same split over 2 forked processes, for reference.
- mocapsphere index (cold): ``mocapsphere index DATA --out <fresh dir> --quiet``.
- mocapsphere index (warm): the same command again on that folder (every file reused).
- upc-pymotion: ``pymotion.io.bvh.BVH().load`` + ``get_data`` + ``pymotion.ops.skeleton.fk`` of
  every file, in the interpreter given by ``--pymotion-python`` (a separate venv, see bench/README.md);
  skipped with a note when that interpreter or the package is missing.

Targets (issue): index at most 1.5x the floor and at least 10x faster than upc-pymotion.
The machine is shared: load average is printed before and after so noisy runs can be spotted.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = ROOT.parent / "shared" / "data" / "cmu"

FLOOR_CODE = r"""
import sys, os, warnings, numpy as np
from multiprocessing import get_context
warnings.simplefilter("ignore")
files = sorted(os.path.join(d, f) for d, _, fs in os.walk(sys.argv[1]) for f in fs if f.lower().endswith(".bvh"))
def parse(path):
    raw = open(path, "rb").read()
    start = raw.index(b"\n", raw.index(b"Frame Time")) + 1
    return np.fromstring(raw[start:], dtype=np.float64, sep=" ").size
procs = int(sys.argv[2])
if procs == 1:
    values = sum(map(parse, files))
else:
    with get_context("fork").Pool(procs) as pool:
        values = sum(pool.map(parse, files, chunksize=1))
print(len(files), values)
"""

PYMOTION_CODE = r"""
import sys, os
from pymotion.io.bvh import BVH
from pymotion.ops.skeleton import fk
files = sorted(os.path.join(d, f) for d, _, fs in os.walk(sys.argv[1]) for f in fs if f.lower().endswith(".bvh"))
frames = 0
for path in files:
    bvh = BVH()
    bvh.load(path)
    rots, pos, parents, offsets, _, _ = bvh.get_data()
    positions, rotmats = fk(rots, pos[:, 0, :], offsets, parents)
    frames += positions.shape[0]
print(len(files), frames)
"""


def machine_lines(extra_python: str | None = None) -> list[str]:
    """Machine, OS and library versions, so figures can be compared across runs."""
    import numpy
    import scipy

    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        mem = next(int(line.split()[1]) for line in Path("/proc/meminfo").read_text().splitlines()
                   if line.startswith("MemTotal")) / 2**20
    except (OSError, StopIteration):
        mem = float("nan")
    lines = [f"machine: {cpu}, {os.cpu_count()} cores, {mem:.1f} GiB RAM, {platform.system()} {platform.release()}",
             f"python {platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}",
             f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}"]
    if extra_python:
        lines.append(f"benchmark venv {extra_python}: {extra_versions(extra_python)}")
    return lines


def extra_versions(python: str) -> str:
    code = ("import importlib.metadata as m\n"
            "for p in ('upc-pymotion', 'bvhio', 'numpy', 'scipy', 'faiss-cpu'):\n"
            "    try: print(p, m.version(p), end='; ')\n"
            "    except m.PackageNotFoundError: print(p, 'absent', end='; ')\n")
    try:
        return subprocess.run([python, "-c", code], capture_output=True, text=True, timeout=60).stdout.strip()
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"not runnable ({exc})"


def run_reaped(cmd: list[str]) -> tuple[float, float, float, str]:
    """Run ``cmd`` to completion, reaped by ``os.wait4`` for exact per-run usage of its process tree:
    (wall s, CPU s, peak RSS MiB of the largest process, stdout)."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(map(str, cmd))[:120]} exited {proc.returncode}: "
                               f"{err.read().decode(errors='replace')[-800:]}")
        return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, out.read().decode().strip()


def mocapsphere_command() -> list[str]:
    script = Path(sys.executable).parent / "mocapsphere"
    return [str(script)] if script.exists() else [sys.executable, "-m", "mocapsphere_core.cli"]


def summarize(name: str, runs: list[tuple[float, float, float, str]]) -> dict:
    walls = [r[0] for r in runs]
    return {"name": name, "median": statistics.median(walls), "min": min(walls), "max": max(walls),
            "cpu": statistics.median(r[1] for r in runs), "rss": max(r[2] for r in runs), "out": runs[-1][3]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA), help="BVH library folder (default ../shared/data/cmu)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, default=None, help="passed to mocapsphere index --workers")
    ap.add_argument("--pymotion-python", default="/tmp/benchvenv/bin/python",
                    help="python of a venv with upc-pymotion (skipped with a note if missing)")
    ap.add_argument("--scratch", default=None, help="folder for the fresh index folders (default: a /tmp dir)")
    args = ap.parse_args(argv)

    data = Path(args.data).resolve()
    if not data.is_dir():
        print(f"no data folder {data}", file=sys.stderr)
        return 2
    pymotion = args.pymotion_python
    pymotion_note = None
    if not (pymotion and Path(pymotion).exists()):
        pymotion_note = f"upc-pymotion column skipped: {pymotion} not found (see bench/README.md)"
        pymotion = None
    else:
        probe = subprocess.run([pymotion, "-c", "import pymotion.io.bvh, pymotion.ops.skeleton"],
                               capture_output=True, text=True)
        if probe.returncode != 0:
            pymotion_note = f"upc-pymotion column skipped: {pymotion} cannot import pymotion"
            pymotion = None

    files = sorted(p for p in data.rglob("*") if p.suffix.lower() == ".bvh")
    size = sum(p.stat().st_size for p in files)
    for line in machine_lines(pymotion):
        print(line)
    print(f"data: {data} ({len(files)} files, {size / 2**20:.1f} MiB), repeat {args.repeat}, median wall clock")
    for path in files:  # warm the page cache so every column reads from memory alike
        path.read_bytes()

    scratch = Path(args.scratch or tempfile.mkdtemp(prefix="bench_index_", dir="/tmp"))
    scratch.mkdir(parents=True, exist_ok=True)
    index_cmd = mocapsphere_command() + ["index", str(data), "--quiet"]
    if args.workers:
        index_cmd += ["--workers", str(args.workers)]
    env_root = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    os.environ.update(env_root)

    runs: dict[str, list] = {"floor": [], "floor x2": [], "cold": [], "warm": [], "pymotion": []}
    for r in range(args.repeat):  # interleaved, so a burst of load hits every column alike
        runs["floor"].append(run_reaped([sys.executable, "-c", FLOOR_CODE, str(data), "1"]))
        runs["floor x2"].append(run_reaped([sys.executable, "-c", FLOOR_CODE, str(data), "2"]))
        out = scratch / f"index-{r}"
        shutil.rmtree(out, ignore_errors=True)
        runs["cold"].append(run_reaped(index_cmd + ["--out", str(out)]))
        runs["warm"].append(run_reaped(index_cmd + ["--out", str(out)]))
        if pymotion:
            runs["pymotion"].append(run_reaped([pymotion, "-c", PYMOTION_CODE, str(data)]))
    labels = {"floor": "floor: read + np.fromstring, 1 process", "floor x2": "floor, 2 processes",
              "cold": "mocapsphere index (cold)", "warm": "mocapsphere index (warm, all reused)",
              "pymotion": "upc-pymotion load + FK, 1 process"}
    rows = [summarize(labels[k], v) for k, v in runs.items() if v]
    print()
    print(f"| {'case':<38} | median s | min s | max s | CPU s | peak RSS MiB |")
    print(f"| {'-' * 38} | ---: | ---: | ---: | ---: | ---: |")
    for row in rows:
        print(f"| {row['name']:<38} | {row['median']:.2f} | {row['min']:.2f} | {row['max']:.2f} | "
              f"{row['cpu']:.2f} | {row['rss']:.0f} |")
    by = {k: summarize(labels[k], v) for k, v in runs.items() if v}
    cold = by["cold"]["median"]
    print()
    ratio_floor = cold / by["floor"]["median"]
    print(f"index cold / floor (1 process):  {ratio_floor:.2f}x   target <= 1.5x  "
          f"{'MET' if ratio_floor <= 1.5 else 'MISSED'}")
    print(f"index cold / floor (2 processes): {cold / by['floor x2']['median']:.2f}x   (reference)")
    print(f"index cold: {by['cold']['out'].splitlines()[-1] if by['cold']['out'] else ''}")
    if "pymotion" in by:
        speedup = by["pymotion"]["median"] / cold
        print(f"upc-pymotion / index cold:       {speedup:.1f}x   target >= 10x  "
              f"{'MET' if speedup >= 10 else 'MISSED'}  (pymotion printed: {by['pymotion']['out']})")
    else:
        print(pymotion_note)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if not args.scratch:
        shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
