"""Query latency over the real CMU index (~100k frames), and the delta re-threshold.

    .venv/bin/python bench/bench_query.py [--data ../shared/data/cmu] [--index DIR] [--repeat 50]

Builds (or reuses) an index of ``--data`` under /tmp, loads it memory-mapped, and times real
queries whose key poses come from real clips: the example walk, run and jump queries of
``examples/cmu`` (4 key poses, 1 centre each, spread over 0.5-1.3 s of 02_01, 09_01, 02_04) and a
walk with 2 centres per pose. Per query, over ``--repeat`` runs (median and 95th percentile):

- distances: ``cover.nearest_pose_distances`` over the whole feature matrix (the cover pass);
- query: ``run_query`` with the clip's features given (distances + nearest pose + per-row state)
  plus the first ``at_delta`` (ranked matches at the query's delta), i.e. what a "Run" click costs
  once the clip is loaded; target < 20 ms;
- re-threshold: ``result.at_delta(d)`` at a delta not seen before (the slider), target < 2 ms.

Loading the clip (BVH parse + FK + features) is timed separately: the app has it loaded already.
Every query runs under the paper method and under the registry's default method
(``methods.DEFAULT_METHOD``), each in its own table rows.

Whole process (``--linked N``, default 10): the CMU sample linked N times under distinct names
(``/tmp/bench_query_linked<N>/copyNN/bvh/*.bvh``, symlinks, ~964k frames for N = 10) is indexed
once, then ``mocapsphere query INDEX Q.json --json`` runs as a fresh process for the walk query
under each method, interleaved, ``--cli-repeat`` times: the wall clock of what a user of the CLI
waits for (start-up, index load with checksums, query, JSON). Printed: medians and the ratio
default / paper (target <= 1.5x).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_index import machine_lines, mocapsphere_command  # noqa: E402
from mocapsphere_core.methods import DEFAULT_METHOD  # noqa: E402
from mocapsphere_core.cover import nearest_pose_distances  # noqa: E402
from mocapsphere_core.index import build_index, load_index  # noqa: E402
from mocapsphere_core.motion import load_motion  # noqa: E402
from mocapsphere_core.query import Query, load_query, query_centres, run_query  # noqa: E402

DEFAULT_DATA = ROOT.parent / "shared" / "data" / "cmu"
EXAMPLES = ROOT / "examples" / "cmu"


def percentiles(samples: list[float]) -> tuple[float, float]:
    """(median, 95th percentile) in milliseconds."""
    a = np.asarray(samples) * 1e3
    return float(np.median(a)), float(np.percentile(a, 95))


def real_queries() -> list[Query]:
    queries = [load_query(p) for p in sorted(EXAMPLES.glob("*.json"))]
    # 4 key poses over ~0.8 s of the 02_01 walk, each marked on two neighbouring frames (8 centres).
    queries.append(Query(clip="bvh/02_01.bvh", key_poses=[[141, 145], [173, 177], [206, 210], [238, 242]],
                         method="paper", name="cmu-walk-2-centres"))
    return queries


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA))
    ap.add_argument("--index", default=None, help="an index folder to use (default: build one under /tmp)")
    ap.add_argument("--repeat", type=int, default=50)
    ap.add_argument("--linked", type=int, default=10,
                    help="whole-process CLI comparison on the CMU sample linked N times (0: skip)")
    ap.add_argument("--cli-repeat", type=int, default=5, help="fresh CLI processes per method")
    args = ap.parse_args(argv)

    for line in machine_lines():
        print(line)
    out = Path(args.index) if args.index else Path(tempfile.gettempdir()) / "bench_query_index"
    t = time.perf_counter()
    build_index(args.data, out)  # reuses every unchanged file when the folder exists already
    build_s = time.perf_counter() - t
    t = time.perf_counter()
    index = load_index(out)  # memory-mapped, checksum verified
    load_s = time.perf_counter() - t
    n = index.total_frames
    print(f"index: {out} ({len(index.entries)} motions, {n} frames; build/update {build_s:.2f} s, "
          f"load {load_s * 1e3:.0f} ms, features {index.features.dtype} {type(index.features).__name__})")
    print(f"repeat {args.repeat}; times in ms (median / 95th percentile)")
    print()
    methods = list(dict.fromkeys(["paper", DEFAULT_METHOD]))
    print("| query | method | poses | centres | clip load | distances | query + first at_delta | re-threshold | "
          "retrieved |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    worst_query, worst_delta = 0.0, 0.0
    rng = np.random.default_rng(0)
    for q0 in real_queries():
        clip = q0.resolve_clip(index.data_dir)
        t = time.perf_counter()
        clip_features = load_motion(clip).features
        clip_ms = (time.perf_counter() - t) * 1e3
        centres = query_centres(q0, clip_features)
        nearest_pose_distances(index.features, centres)  # page the memory map in once
        for method in methods:
            q = copy.copy(q0)
            q.method = method
            if method != "paper":
                q.delta, q.radius_scale = None, None  # the default method at its automatic setting
            run_query(index, q, clip_features=clip_features)  # per-index tables built once
            dist, full, rethresh = [], [], []
            retrieved = 0
            for _ in range(args.repeat):
                t = time.perf_counter()
                nearest_pose_distances(index.features, centres)
                dist.append(time.perf_counter() - t)
                t = time.perf_counter()
                result = run_query(index, q, clip_features=clip_features)
                matches = result.at_delta()
                full.append(time.perf_counter() - t)
                retrieved = len(matches)
                for d in rng.uniform(0.5, 1.5, size=5) * result.delta:  # fresh deltas: no cached pass
                    t = time.perf_counter()
                    result.at_delta(float(d))
                    rethresh.append(time.perf_counter() - t)
            dm, dp = percentiles(dist)
            fm, fp = percentiles(full)
            rm, rp = percentiles(rethresh)
            worst_query, worst_delta = max(worst_query, fm), max(worst_delta, rm)
            print(f"| {q.name or q.clip} | {method} | {q.poses} | {sum(len(k) for k in q.key_poses)} | {clip_ms:.0f} | "
                  f"{dm:.2f} / {dp:.2f} | {fm:.2f} / {fp:.2f} | {rm:.3f} / {rp:.3f} | {retrieved} |")
    print()
    print(f"query (median, worst query) {worst_query:.2f} ms; target < 20 ms: "
          f"{'MET' if worst_query < 20 else 'MISSED'}")
    print(f"re-threshold (median, worst query) {worst_delta:.3f} ms; target < 2 ms: "
          f"{'MET' if worst_delta < 2 else 'MISSED'}")
    if args.linked > 0:
        whole_process(Path(args.data), args.linked, args.cli_repeat, methods)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


def linked_library(data: Path, copies: int) -> Path:
    """``copies`` copies of ``data``'s BVH files as symlinks under distinct names (nothing copied)."""
    lib = Path(tempfile.gettempdir()) / f"bench_query_linked{copies}"
    files = sorted((data / "bvh").glob("*.bvh"))
    for c in range(copies):
        for f in files:
            link = lib / f"copy{c:02d}" / "bvh" / f.name
            if not link.is_symlink():
                link.parent.mkdir(parents=True, exist_ok=True)
                os.symlink(f.resolve(), link)
    return lib


def whole_process(data: Path, copies: int, repeat: int, methods: list[str]) -> None:
    """The CLI query as a user runs it, one fresh process per run, methods interleaved."""
    lib = linked_library(data, copies)
    out = lib.parent / f"{lib.name}_index"
    t = time.perf_counter()
    index = build_index(lib, out)
    print(f"\n## Whole process: `mocapsphere query` on the CMU sample linked {copies} times\n")
    print(f"library {lib}: {len(index.entries)} files, {index.total_frames:,} frames "
          f"(index build/update {time.perf_counter() - t:.1f} s)")
    walk = next(q for q in real_queries() if q.name == "cmu-walk")
    files = {}
    for method in methods:
        d = {"clip": "copy00/" + walk.clip, "key_poses": walk.key_poses, "method": method, "name": walk.name}
        if method == "paper" and walk.delta is not None:
            d["delta"] = walk.delta
        files[method] = out.parent / f"{lib.name}_{method}.json"
        files[method].write_text(json.dumps(d))
    cmd = mocapsphere_command() + ["query", str(out)]
    walls = {m: [] for m in methods}
    counts = {}
    for _ in range(repeat):
        for method in methods:  # interleaved: both methods see the same load
            t = time.perf_counter()
            run = subprocess.run(cmd + [str(files[method]), "--json"], capture_output=True, text=True, check=True)
            walls[method].append(time.perf_counter() - t)
            counts[method] = len(json.loads(run.stdout)["results"])
    med = {m: float(np.median(walls[m])) for m in methods}
    print(f"fresh processes per method: {repeat}; wall clock s (median, min-max)\n")
    print("| method | wall s | min | max | retrieved |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for m in methods:
        print(f"| {m} | {med[m]:.3f} | {min(walls[m]):.3f} | {max(walls[m]):.3f} | {counts[m]} |")
    if len(methods) > 1:
        ratio = med[methods[-1]] / med["paper"]
        print(f"\nwhole-process CLI query, {methods[-1]} / paper = {med[methods[-1]]:.3f} / {med['paper']:.3f} s "
              f"= {ratio:.2f}x (target <= 1.5x: {'MET' if ratio <= 1.5 else 'MISSED'})")


if __name__ == "__main__":
    sys.exit(main())
