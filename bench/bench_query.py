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
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_index import machine_lines  # noqa: E402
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
    print("| query | poses | centres | clip load | distances | query + first at_delta | re-threshold | "
          "retrieved |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    worst_query, worst_delta = 0.0, 0.0
    rng = np.random.default_rng(0)
    for q in real_queries():
        clip = q.resolve_clip(index.data_dir)
        t = time.perf_counter()
        clip_features = load_motion(clip).features
        clip_ms = (time.perf_counter() - t) * 1e3
        centres = query_centres(q, clip_features)
        nearest_pose_distances(index.features, centres)  # page the memory map in once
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
        print(f"| {q.name or q.clip} | {q.poses} | {sum(len(k) for k in q.key_poses)} | {clip_ms:.0f} | "
              f"{dm:.2f} / {dp:.2f} | {fm:.2f} / {fp:.2f} | {rm:.3f} / {rp:.3f} | {retrieved} |")
    print()
    print(f"query (median, worst query) {worst_query:.2f} ms; target < 20 ms: "
          f"{'MET' if worst_query < 20 else 'MISSED'}")
    print(f"re-threshold (median, worst query) {worst_delta:.3f} ms; target < 2 ms: "
          f"{'MET' if worst_delta < 2 else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
