"""Single process vs the Ray engine on one machine: the CMU sample linked N times (default 40, ~3.9M frames).

    .venv/bin/python bench/bench_distributed.py [--copies 40] [--shard-frames 1000000] [--repeat 5]
        [--work /tmp/bench_distributed] [--cpus 2]

Library: ``--work``/lib-<N>/{bvh,copyNNN}/<file>.bvh, symlinks to ../shared/data/cmu/bvh (nothing copied;
every copy is a distinct file to the indexer). Reports, within one run:

- index: ``mocapsphere index LIB --workers CPUS`` vs ``mocapsphere index LIB --engine ray
  --shard-frames N`` (a local Ray cluster of ``--cpus`` CPUs started by the command), each a fresh
  subprocess into a fresh folder: wall clock, CPU seconds of the whole process tree;
- query, both methods, the CMU example queries: ``run_query`` + ``to_json`` in this process on the
  memory-mapped single index, vs ``RayLibrary.query`` + ``to_json`` (one actor per shard); then
  re-thresholds at fresh deltas; median over queries x ``--repeat``. The Ray figures are split into
  the slowest actor's own work (timed inside the actor) and the rest, the cluster's overhead
  (scheduling, serialisation, the merge), per query and per re-threshold. Every Ray answer is
  compared with the single-process JSON, byte for byte;
- peak resident memory of each actor process and of this driver.

Prints the load average before and after: the machine is shared, compare ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
CMU = ROOT.parent / "shared" / "data" / "cmu" / "bvh"
QUERIES = sorted((ROOT / "examples" / "cmu").glob("*.json"))
MOCAPSPHERE = Path(sys.executable).with_name("mocapsphere")


def make_library(work: Path, copies: int) -> Path:
    lib = work / f"lib-{copies}"
    files = sorted(CMU.glob("*.bvh"))
    if not files:
        sys.exit(f"no CMU files in {CMU}")
    for c in range(copies):
        folder = lib / ("bvh" if c == 0 else f"copy{c:03d}")  # copy 0 where the example queries' clips are
        folder.mkdir(parents=True, exist_ok=True)
        for f in files:
            link = folder / f.name
            if not link.is_symlink():
                link.symlink_to(f)
    return lib


def timed_subprocess(argv: list[str]) -> dict:
    """Run a command; its wall seconds, and from ``os.wait4`` the CPU seconds and peak RSS of it and
    the children it reaped (for the Ray command: the driver, not Ray's workers, which raylet reaps)."""
    import tempfile

    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        start = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=out, stderr=err, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if proc.returncode not in (0, 1):
        sys.exit(f"{' '.join(argv)} failed:\n{stderr[-2000:]}")
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "rss_mib": usage.ru_maxrss / 1024.0,
            "out": stdout.strip().splitlines()[-1]}


def median_ms(values) -> float:
    return 1000.0 * statistics.median(values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=40)
    parser.add_argument("--shard-frames", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--cpus", type=int, default=2)
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench_distributed"))
    args = parser.parse_args()

    from mocapsphere_core.distributed.ray_engine import RayCluster, RayLibrary
    from mocapsphere_core.index import load_index
    from mocapsphere_core.methods import DEFAULT_METHOD
    from mocapsphere_core.query import load_query, run_query

    print(f"load average before: {os.getloadavg()}; {os.cpu_count()} CPUs; python {sys.version.split()[0]}")
    import numpy
    import ray
    print(f"numpy {numpy.__version__}, ray {ray.__version__}")
    lib = make_library(args.work, args.copies)
    single_dir, sharded_dir = args.work / "single", args.work / "sharded"
    for folder in (single_dir, sharded_dir):
        shutil.rmtree(folder, ignore_errors=True)

    # -- indexing -------------------------------------------------------------------------------
    single_build = timed_subprocess([str(MOCAPSPHERE), "index", str(lib), "--out", str(single_dir), "--quiet",
                                     "--workers", str(args.cpus)])
    ray_build = timed_subprocess([str(MOCAPSPHERE), "index", str(lib), "--engine", "ray",
                                             "--shard-frames", str(args.shard_frames), "--out", str(sharded_dir),
                                             "--quiet"])
    print(f"\nindex, single process ({args.cpus} workers): {single_build['wall_s']:.1f} s wall, "
          f"{single_build['cpu_s']:.1f} CPU-s, peak RSS {single_build['rss_mib']:.0f} MiB (largest process)   "
          f"[{single_build['out']}]")
    print(f"index, Ray (local cluster on all {os.cpu_count()} CPUs): {ray_build['wall_s']:.1f} s wall "
          f"(Ray's workers' CPU not counted: raylet reaps them), driver peak RSS {ray_build['rss_mib']:.0f} MiB   "
          f"[{ray_build['out']}]")

    # -- queries --------------------------------------------------------------------------------
    single = load_index(single_dir)
    frames = single.total_frames
    rows = []
    with RayCluster(num_cpus=args.cpus):
        began = time.perf_counter()
        library = RayLibrary(sharded_dir)
        library.pids()  # every actor up, its shard loaded and verified
        startup = time.perf_counter() - began
        ping = []
        for _ in range(20):
            t = time.perf_counter()
            library.pids()
            ping.append(time.perf_counter() - t)
        identical = True
        for method in ("paper", DEFAULT_METHOD):
            t_single, t_single_re, t_ray, t_ray_re, own, own_re = [], [], [], [], [], []
            for path in QUERIES:
                q = load_query(path)
                q.method = method
                run_query(single, q).to_json()  # warm the page cache and per-index tables
                library.query(q).to_json()
                for r in range(args.repeat):
                    t = time.perf_counter()
                    local = run_query(single, q)
                    want = json.dumps(local.to_json())
                    t_single.append(time.perf_counter() - t)
                    t = time.perf_counter()
                    remote = library.query(q)
                    got = json.dumps(remote.to_json())
                    t_ray.append(time.perf_counter() - t)
                    secs = library.last_seconds()
                    own.append(max(s["start"] + s["answer"] for s in secs))
                    identical &= got == want
                    for k in range(3):
                        delta = local.delta * (0.7 + 0.2 * k + 0.01 * r)
                        t = time.perf_counter()
                        want = json.dumps(local.to_json(delta))
                        t_single_re.append(time.perf_counter() - t)
                        t = time.perf_counter()
                        got = json.dumps(remote.to_json(delta))
                        t_ray_re.append(time.perf_counter() - t)
                        own_re.append(max(s["answer"] for s in library.last_seconds()))
                        identical &= got == want
            rows.append((method, t_single, t_ray, own, t_single_re, t_ray_re, own_re))
        actor_rss = library.peak_rss_mb()
        library.close()
    # One shard alone in this process, shard after shard (no actor shares a core with another):
    # the per-frame cost of one shard's work, for the scaling model.
    from mocapsphere_core.distributed.shard_query import (LocalShards, clip_owner, clip_payload, ranked_rows,
                                                          run_on_shard)
    local_shards = LocalShards(sharded_dir)
    alone = {}
    for method in ("paper", DEFAULT_METHOD):
        q = load_query(QUERIES[-1])
        q.method = method
        owner = clip_owner(local_shards.shards, q)
        payload = clip_payload(local_shards.shards[owner or 0], q)
        t_q, t_r = [], []
        for shard in local_shards.shards:
            run_on_shard(shard, q, payload)  # warm
            t = time.perf_counter()
            res = run_on_shard(shard, q, payload)
            ranked_rows(res)
            t_q.append(time.perf_counter() - t)
            t = time.perf_counter()
            ranked_rows(res, res.delta * 1.1)
            t_r.append(time.perf_counter() - t)
        alone[method] = (sum(t_q), sum(t_r))
    del local_shards
    driver_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    shards = len(library.names)

    print(f"\nlibrary: {frames} frames, {len(single.entries)} motions; Ray: {shards} shards of <= "
          f"{args.shard_frames} frames, {shards} actors on {args.cpus} CPUs")
    print(f"actors started and shards loaded + verified in {startup:.2f} s; empty round trip to all actors "
          f"{median_ms(ping):.1f} ms (median)")
    print(f"\n{'method':<7} {'':<13} {'single ms':>10} {'Ray ms':>8} {'actor work ms':>14} {'overhead ms':>12}")
    for method, ts, tr, own, tsr, trr, ownr in rows:
        over = [a - b for a, b in zip(tr, own)]
        over_re = [a - b for a, b in zip(trr, ownr)]
        print(f"{method:<7} {'query':<13} {median_ms(ts):>10.1f} {median_ms(tr):>8.1f} {median_ms(own):>14.1f} "
              f"{median_ms(over):>12.1f}")
        print(f"{'':<7} {'re-threshold':<13} {median_ms(tsr):>10.1f} {median_ms(trr):>8.1f} "
              f"{median_ms(ownr):>14.1f} {median_ms(over_re):>12.1f}")
    print(f"\nevery Ray answer byte-identical to the single-process JSON: {'yes' if identical else 'NO'}")
    print(f"peak RSS per actor (MiB): {', '.join(f'{m:.0f}' for m in actor_rss)}; driver (also holding the "
          f"single-process results): {driver_rss:.0f} MiB")
    per_m = 1e6 / frames
    print(f"\nper million frames: index {single_build['cpu_s'] * per_m:.1f} CPU-s (single process, all workers)")
    shard_frames = frames / shards
    for method, ts, tr, own, tsr, trr, ownr in rows:
        print(f"  {method}: one actor's work per million frames of its shard: query "
              f"{median_ms(own) * 1e6 / shard_frames:.0f} ms, "
              f"re-threshold {median_ms(ownr) * 1e6 / shard_frames:.0f} ms; "
              f"single process: query {median_ms(ts) * per_m:.0f} ms, re-threshold {median_ms(tsr) * per_m:.0f} ms")
    for method, (tq, tr) in alone.items():
        print(f"  {method}: every shard alone in one process, one after another (walk query): query "
              f"{1000 * tq:.0f} ms = {1000 * tq * per_m:.0f} ms per million frames, re-threshold {1000 * tr:.1f} ms "
              f"= {1000 * tr * per_m:.1f} ms per million frames")
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
