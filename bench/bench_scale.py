"""Scale benchmark: libraries of ~1M and ~4M frames, built, loaded and queried like a real library.

    .venv/bin/python bench/bench_scale.py            # 1M and 4M frames (a few minutes)
    .venv/bin/python bench/bench_scale.py --quick    # 1M only, no 4M (under ~2 minutes)
        [--work /tmp/bench_scale] [--crossover-python /tmp/benchvenv/bin/python] [--repeat 10]

Library: ``--work``/lib-<N>/copyNNN/{cmu,bandai1}/<file>.bvh, symlinks to the shared CMU and Bandai
files (128,326 frames per copy), so every copy is a distinct file to the indexer and nothing is copied.

Per size it reports:
- build: ``mocapsphere index LIB --out <fresh> --quiet`` as a subprocess (BVH parse + FK + features
  in parallel processes across files, then the float32 matrix written and reloaded): wall clock,
  CPU, peak RSS of the largest process (``os.wait4``) and peak PSS of the whole process tree (polled
  from /proc/*/smaps_rollup every 50 ms; PSS splits pages the forked workers share);
- size on disk of the index folder;
- load: ``load_index`` in a fresh process, with the checksum (``verify=True``, reads all data) and
  without, memory-mapped;
- query, in a fresh process on the memory-mapped index: ``run_query`` with the clip features given
  (distances + per-row state) and the first ``at_delta``, median and 95th percentile over real
  queries x ``--repeat``; the distances pass alone; the delta re-threshold ``at_delta(d)`` at fresh
  deltas; and that process's peak RSS.

Cover crossover: on the built feature matrix, brute force (``cover.nearest_pose_distances``) against
scipy's cKDTree over the centres (exact, one tree per pose), cKDTree over the library (ball queries of
radius delta: only frames inside the balls, so not a drop-in replacement; tree build timed apart) and
faiss-cpu (IndexFlatL2 over the library with range_search, and an HNSW k-NN, when importable), for
growing numbers of centres. It runs under ``--crossover-python`` (a venv with faiss-cpu, see
bench/README.md), falling back to this interpreter without faiss.

Targets (issue): 4M frames indexed in < 60 s, query < 300 ms, re-threshold < 30 ms, peak memory < 1 GB.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(BENCH))

SHARED = ROOT.parent / "shared" / "data"
SOURCES = {"cmu": SHARED / "cmu" / "bvh", "bandai1": SHARED / "bandai1" / "bvh"}
TARGETS = {"build_s": 60.0, "query_ms": 300.0, "delta_ms": 30.0, "memory_mib": 1024.0}


# ----------------------------------------------------------------------------------------------
# measuring subprocesses


def _tree(pid: int) -> list[int]:
    """``pid`` and all its descendants (from /proc/<pid>/task/*/children)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as fh:
                    todo.extend(int(c) for c in fh.read().split())
        except OSError:
            pass
    return out


def _pss_kib(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/smaps_rollup") as fh:
            for line in fh:
                if line.startswith("Pss:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def measure(cmd: list[str], env: dict | None = None) -> dict:
    """Run ``cmd``; wall s, CPU s, peak RSS MiB of its largest process, peak PSS MiB of its tree."""
    peak = [0]
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, env=env)
        done = threading.Event()

        def poll():
            while not done.is_set():
                peak[0] = max(peak[0], sum(_pss_kib(p) for p in _tree(proc.pid)))
                done.wait(0.05)

        poller = threading.Thread(target=poll, daemon=True)
        poller.start()
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        done.set()
        poller.join()
        code = os.waitstatus_to_exitcode(status)
        proc.returncode = code
        out.seek(0)
        err.seek(0)
        text, errors = out.read().decode(errors="replace"), err.read().decode(errors="replace")
    if code != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))[:160]} exited {code}:\n{errors[-2000:]}")
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime, "rss": usage.ru_maxrss / 1024,
            "pss": peak[0] / 1024, "stdout": text.strip(), "stderr": errors.strip()}


def _du(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


# ----------------------------------------------------------------------------------------------
# library of symlinks


def source_files() -> list[tuple[str, Path]]:
    files = []
    for name, folder in SOURCES.items():
        if folder.is_dir():
            files.extend((name, p) for p in sorted(folder.glob("*.bvh")))
    return files


def frames_per_copy() -> int:
    """Frames of one copy of the sources: from the CMU/Bandai READMEs' counts, checked by header."""
    total = 0
    for _, path in source_files():
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
        start = head.find(b"Frames:")
        total += int(head[start + 7:head.find(b"\n", start)].strip()) if start >= 0 else 0
    return total


def files_read(stdout: str) -> int | None:
    """How many files an index run read, from ``mocapsphere index``'s summary line ("... (N files read,
    M unchanged) ..."); None when the line says nothing of it."""
    found = re.search(r"\((\d+) files? read, \d+ unchanged\)", stdout or "")
    return int(found.group(1)) if found else None


def make_library(work: Path, target_frames: int) -> tuple[Path, int, int]:
    """A folder of symlinks holding at least ``target_frames`` frames: (folder, copies, files)."""
    per_copy = frames_per_copy()
    copies = max(1, math.ceil(target_frames / per_copy))
    lib = work / f"lib-{copies}x"
    if not lib.is_dir():
        tmp = work / f".lib-{copies}x.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        for c in range(copies):
            for name, path in source_files():
                link = tmp / f"copy{c:03d}" / name / path.name
                link.parent.mkdir(parents=True, exist_ok=True)
                os.symlink(path, link)
        tmp.rename(lib)
    return lib, copies, copies * len(source_files())


# ----------------------------------------------------------------------------------------------
# phases run in fresh processes (so each one's memory is its own)

LOAD_CODE = r"""
import sys, time, json
from mocapsphere_core.index import load_index
t = time.perf_counter(); index = load_index(sys.argv[1], verify=(sys.argv[2] == "1")); s = time.perf_counter() - t
print(json.dumps({"seconds": s, "frames": index.total_frames, "motions": len(index.entries)}))
"""


def real_queries():
    """Real key poses of real clips: (name, clip path, Query) for CMU walk/run/jump and Bandai."""
    from mocapsphere_core.query import Query, load_query

    out = []
    for folder, source in (("cmu", SHARED / "cmu"), ("bandai", SHARED / "bandai1")):
        for path in sorted((ROOT / "examples" / folder).glob("*.json")):
            q = load_query(path)
            out.append((q.name or path.stem, source / q.clip, q))
    walk = Query(clip="bvh/02_01.bvh", key_poses=[[141, 145], [173, 177], [206, 210], [238, 242]],
                 method="paper", name="cmu-walk-2-centres")
    out.append((walk.name, SHARED / "cmu" / walk.clip, walk))
    return [(n, c, q) for n, c, q in out if c.is_file()]


def _indexed_query(index, q, clip):
    """``q`` with its clip renamed to the index's first copy of that file (so a timed query reads
    its clip's rows from the index, as the app does), and the clip's ``(frames, 24)`` features."""
    from mocapsphere_core.motion import load_motion

    suffix = "/" + clip.parent.parent.name + "/" + clip.name
    for e in index.entries:
        if e.path.endswith(suffix) or e.path.endswith("/" + clip.name):
            q.clip = e.path
            return q, np.asarray(index.motion_features(index.find(e.path)))
    return q, load_motion(clip).features


def methods_timed() -> list[str]:
    """The methods every query is timed with: the paper's and the registry's default."""
    from mocapsphere_core.methods import DEFAULT_METHOD

    return list(dict.fromkeys(["paper", DEFAULT_METHOD]))


def query_phase(index_dir: str, repeat: int) -> dict:
    """Time real queries on the memory-mapped index under the paper method and the default method,
    interleaved with one plain pass over the feature matrix (this runs in its own process)."""
    import copy
    import resource

    from mocapsphere_core.index import load_index
    from mocapsphere_core.query import run_query

    index = load_index(index_dir, verify=False)
    features = index.features
    rng = np.random.default_rng(0)
    methods = methods_timed()
    floor, per_query = [], []
    full = {m: [] for m in methods}
    delta = {m: [] for m in methods}
    for name, clip, q0 in real_queries():
        q0, clip_features = _indexed_query(index, q0, clip)
        runs = {}
        for m in methods:
            q = copy.copy(q0)
            q.method, q.delta, q.radius_scale = m, (q0.delta if m == "paper" else None), None
            run_query(index, q, clip_features=clip_features).at_delta()  # page the maps in, build per-index tables
            runs[m] = q
        qf = {m: [] for m in methods}
        qt = {m: [] for m in methods}
        matches = {}
        for _ in range(repeat):
            t = time.perf_counter()
            features.sum()
            floor.append(time.perf_counter() - t)
            for m in methods:  # interleaved, so every method sees the same machine load
                t = time.perf_counter()
                result = run_query(index, runs[m], clip_features=clip_features)
                found = result.at_delta()
                qf[m].append(time.perf_counter() - t)
                matches[m] = len(found)
                for d in rng.uniform(0.5, 1.5, size=3) * result.delta:
                    t = time.perf_counter()
                    result.at_delta(float(d))
                    qt[m].append(time.perf_counter() - t)
                del result, found
        row = {"name": name, "centres": sum(len(k) for k in q0.key_poses)}
        for m in methods:
            row[m] = {"matches": matches[m], "query_ms": 1e3 * float(np.median(qf[m])),
                      "delta_ms": 1e3 * float(np.median(qt[m]))}
            full[m] += qf[m]
            delta[m] += qt[m]
        per_query.append(row)
    stats = lambda a: (1e3 * float(np.median(a)), 1e3 * float(np.percentile(a, 95)))  # noqa: E731
    return {"frames": index.total_frames, "queries": len(per_query), "repeat": repeat, "methods": methods,
            "sum": stats(floor), "query": {m: stats(full[m]) for m in methods},
            "delta": {m: stats(delta[m]) for m in methods}, "per_query": per_query,
            "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def memory_phase(index_dir: str, method: str) -> dict:
    """Peak RSS of a process that loads the index and runs every real query once with ``method``
    (memory-mapped pages it touches count, as they do for the app)."""
    import resource

    from mocapsphere_core.index import load_index
    from mocapsphere_core.query import run_query

    index = load_index(index_dir)
    for _, clip, q in real_queries():
        q, clip_features = _indexed_query(index, q, clip)
        q.method, q.radius_scale = method, None
        if method != "paper":
            q.delta = None
        run_query(index, q, clip_features=clip_features).at_delta()
    return {"method": method, "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


# ----------------------------------------------------------------------------------------------
# cover crossover (numpy + scipy, faiss where importable; runs under --crossover-python)


def crossover_phase(features_path: str, sizes: list[int], centre_counts: list[int], tree_sizes: list[int]) -> dict:
    from scipy.spatial import cKDTree

    from mocapsphere_core.cover import nearest_pose_distances

    try:
        import faiss  # noqa: F401
        faiss_version = faiss.__version__
    except ImportError:
        faiss = None
        faiss_version = None
    full = np.load(features_path, mmap_mode="r")
    rng = np.random.default_rng(1)
    rows = []

    def best_of(fn, n=3):
        times = []
        for _ in range(n):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return 1e3 * min(times)

    for n in sizes:
        feats = np.ascontiguousarray(full[:n])
        for m in centre_counts:
            if n * m > 3e8:  # seconds per pass for every method: past any interactive use
                continue
            poses = 4
            picks = feats[rng.integers(0, n, size=m)]
            centres = np.array_split(picks, poses) if m >= poses else [picks]
            brute = best_of(lambda: nearest_pose_distances(feats, centres))
            reps = 1 if n * m > 1e8 else 3

            def kd_centres():
                return [cKDTree(c).query(feats, k=1, workers=-1)[0] for c in centres]

            kd_c = best_of(kd_centres, reps)
            ref = nearest_pose_distances(feats, centres)
            check = float(np.abs(np.stack(kd_centres(), 1) - ref).max())
            row = {"frames": n, "centres": m, "brute_ms": brute, "kd_centres_ms": kd_c, "kd_vs_brute_maxdiff": check}
            if faiss is not None:
                # One flat index per pose over its centres, 1-NN of every frame: the exact cover pass.
                per_pose = []
                for c in centres:
                    ci = faiss.IndexFlatL2(feats.shape[1])
                    ci.add(np.ascontiguousarray(c, dtype=np.float32))
                    per_pose.append(ci)
                row["faiss_flat_knn_ms"] = best_of(lambda: [ci.search(feats, 1) for ci in per_pose], reps)
            rows.append(row)
    tree_rows = []
    if tree_sizes:
        for n in tree_sizes:
            feats = np.ascontiguousarray(full[:n])
            t = time.perf_counter()
            tree = cKDTree(feats)
            build = time.perf_counter() - t
            picks = feats[rng.integers(0, n, size=8)]
            for radius in (0.1, 0.3, 0.6):
                t = time.perf_counter()
                hits = tree.query_ball_point(picks, r=radius, workers=-1, return_sorted=False)
                ms = 1e3 * (time.perf_counter() - t)
                found = int(sum(len(h) for h in hits))
                brute = best_of(lambda: nearest_pose_distances(feats, [picks[:2], picks[2:4], picks[4:6], picks[6:]]))
                row = {"frames": n, "radius": radius, "tree_build_s": build, "ball_ms": ms,
                       "hits_per_centre": found / len(picks), "brute_ms": brute}
                if faiss is not None:
                    flat = faiss.IndexFlatL2(feats.shape[1])
                    flat.add(feats)
                    row["faiss_range_ms"] = best_of(lambda: flat.range_search(picks, radius * radius), 1)
                tree_rows.append(row)
            del tree
    return {"faiss": faiss_version, "rows": rows, "tree_rows": tree_rows}


# ----------------------------------------------------------------------------------------------


def fmt_mib(x: float) -> str:
    return f"{x:.0f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="1M frames only (under ~2 minutes)")
    ap.add_argument("--sizes", default=None, help="target frame counts, comma separated (default 1e6,4e6)")
    ap.add_argument("--work", default="/tmp/bench_scale", help="symlink libraries and indexes go here")
    ap.add_argument("--repeat", type=int, default=None, help="runs per query (default 10, --quick 3)")
    ap.add_argument("--crossover-python", default="/tmp/benchvenv/bin/python")
    ap.add_argument("--no-crossover", action="store_true")
    ap.add_argument("--workers", type=int, default=None, help="mocapsphere index --workers")
    ap.add_argument("--reuse-index", action="store_true",
                    help="keep an existing index folder (the build column then times an incremental run)")
    # internal: the phases that run in their own processes
    ap.add_argument("--query-phase", metavar="INDEX", help=argparse.SUPPRESS)
    ap.add_argument("--memory-phase", metavar="INDEX", help=argparse.SUPPRESS)
    ap.add_argument("--method", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--crossover-phase", metavar="NPY", help=argparse.SUPPRESS)
    ap.add_argument("--crossover-sizes", default="", help=argparse.SUPPRESS)
    ap.add_argument("--crossover-centres", default="", help=argparse.SUPPRESS)
    ap.add_argument("--tree-sizes", default="", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.repeat is None:
        args.repeat = 3 if args.quick else 10
    if args.query_phase:
        print(json.dumps(query_phase(args.query_phase, args.repeat)))
        return 0
    if args.memory_phase:
        print(json.dumps(memory_phase(args.memory_phase, args.method)))
        return 0
    if args.crossover_phase:
        print(json.dumps(crossover_phase(args.crossover_phase, [int(x) for x in args.crossover_sizes.split(",")],
                                         [int(x) for x in args.crossover_centres.split(",")],
                                         [int(x) for x in args.tree_sizes.split(",") if x])))
        return 0

    from bench_index import extra_versions, machine_lines, mocapsphere_command

    sizes = [int(float(s)) for s in (args.sizes or ("1e6" if args.quick else "1e6,4e6")).split(",")]
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    cross_py = args.crossover_python if Path(args.crossover_python).exists() else sys.executable
    for line in machine_lines():
        print(line)
    if cross_py != sys.executable:
        print(f"crossover venv {cross_py}: {extra_versions(cross_py)}")
    per_copy = frames_per_copy()
    print(f"sources: {len(source_files())} files, {per_copy} frames per copy (CMU + Bandai), "
          f"work folder {work}")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))

    results = []
    for target in sizes:
        lib, copies, nfiles = make_library(work, target)
        out = work / f"index-{copies}x"
        if not args.reuse_index:
            shutil.rmtree(out, ignore_errors=True)
        for p in lib.rglob("*.bvh"):  # page cache warm, as on a second run over a local disk
            with open(p, "rb") as fh:
                while fh.read(1 << 24):
                    pass
        cmd = mocapsphere_command() + ["index", str(lib), "--out", str(out), "--quiet"]
        if args.workers:
            cmd += ["--workers", str(args.workers)]
        print(f"\n[{target:,} frames] building {copies} copies = {nfiles} files ...", flush=True)
        build = measure(cmd, env)
        print(f"  {build['stdout'].splitlines()[-1] if build['stdout'] else ''}")
        size = _du(out)
        load_v = measure([sys.executable, "-c", LOAD_CODE, str(out), "1"], env)
        load_n = measure([sys.executable, "-c", LOAD_CODE, str(out), "0"], env)
        frames = json.loads(load_n["stdout"])["frames"]
        print(f"  {frames:,} frames indexed; querying ...", flush=True)
        query = measure([sys.executable, str(Path(__file__).resolve()), "--query-phase", str(out),
                         "--repeat", str(args.repeat)], env)
        q = json.loads(query["stdout"])
        default = methods_timed()[-1]
        memory = measure([sys.executable, str(Path(__file__).resolve()), "--memory-phase", str(out),
                          "--method", default], env)
        results.append({"target": target, "copies": copies, "files": nfiles, "frames": frames, "build": build,
                        "size": size, "load_verify": json.loads(load_v["stdout"])["seconds"],
                        "load_noverify": json.loads(load_n["stdout"])["seconds"], "load_rss": load_n["rss"],
                        "query": q, "query_rss": q["rss"], "index": out,
                        "default_rss": json.loads(memory["stdout"])["rss"], "default": default})

    methods = results[0]["query"]["methods"]
    default = methods[-1]
    print("\n## Scale results\n")
    print("| frames | files | build s | build CPU s | peak RSS MiB (largest process) | peak PSS MiB (tree) | "
          "index MiB | load s (verify) | load s (mmap, no verify) | features.sum() ms | "
          + " | ".join(f"{m} query ms median / p95 | {m} re-threshold ms" for m in methods)
          + f" | {default} query process peak RSS MiB |")
    print("| ---: " * (10 + 2 * len(methods) + 1) + "|")
    for r in results:
        b, q = r["build"], r["query"]
        cells = [f"{q['query'][m][0]:.1f} / {q['query'][m][1]:.1f} | {q['delta'][m][0]:.2f}" for m in methods]
        print(f"| {r['frames']:,} | {r['files']} | {b['wall']:.1f} | {b['cpu']:.1f} | {b['rss']:.0f} | "
              f"{b['pss']:.0f} | {r['size'] / 2**20:.0f} | {r['load_verify']:.2f} | "
              f"{r['load_noverify'] * 1e3:.0f} ms | "
              f"{q['sum'][0]:.1f} | " + " | ".join(cells) + f" | {r['default_rss']:.0f} |")
    print(f"\nqueries: {results[0]['query']['queries']} real queries x {args.repeat} runs, methods interleaved "
          f"with a features.sum() pass (re-threshold: 3 fresh deltas per run); default method: {default}")
    print("\n| frames | query | centres | " + " | ".join(f"{m} matches | {m} query ms | {m} re-threshold ms"
                                                     for m in methods) + " |")
    print("| ---: | --- | ---: |" + " ---: | ---: | ---: |" * len(methods))
    for r in results:
        for pq in r["query"]["per_query"]:
            print(f"| {r['frames']:,} | {pq['name']} | {pq['centres']} | " + " | ".join(
                f"{pq[m]['matches']} | {pq[m]['query_ms']:.1f} | {pq[m]['delta_ms']:.2f}" for m in methods) + " |")

    print("\n## Ratios (each measured within one process, medians)\n")
    for r in results:
        q = r["query"]
        floor = q["sum"][0]
        for m in methods:
            ratio = q["query"][m][0] / floor
            print(f"- {r['frames']:,} frames: {m} query / features.sum() = {q['query'][m][0]:.1f} / {floor:.1f} ms "
                  f"= {ratio:.2f}x (target <= 3x: {'MET' if ratio <= 3 else 'MISSED'})")
        for m in methods:
            ratio = q["delta"][m][0] / q["query"][m][0]
            print(f"- {r['frames']:,} frames: {m} re-threshold / query = {q['delta'][m][0]:.2f} / "
                  f"{q['query'][m][0]:.1f} ms = {ratio:.3f} (target < 0.1: {'MET' if ratio < 0.1 else 'MISSED'})")
    big = results[-1]
    print(f"- {big['frames']:,} frames: peak RSS of a {default} query process {big['default_rss']:.0f} MiB "
          f"(target < 1024 MiB: {'MET' if big['default_rss'] < 1024 else 'MISSED'})")

    print("\n## Targets (largest library)\n")
    checks = [("build (BVH -> index)", big["build"]["wall"], TARGETS["build_s"], "s"),
              ("peak memory, build tree PSS", big["build"]["pss"], TARGETS["memory_mib"], "MiB"),
              ("peak memory, query process RSS (both methods)", big["query_rss"], TARGETS["memory_mib"], "MiB")]
    read = files_read(big["build"]["stdout"])
    for name, value, limit, unit in checks:
        verdict = "MET" if value < limit else f"MISSED by {value / limit:.2f}x"
        if args.reuse_index and name.startswith("build") and read != big["files"]:
            # an index run over the kept index that did not read every file is no build
            verdict = (f"not a build (--reuse-index: the index run read {read} of {big['files']} files); "
                       "no verdict")
        print(f"- {big['frames']:,} frames, {name}: {value:.1f} {unit} (target < {limit:.0f} {unit}) {verdict}")

    if not args.no_crossover:
        index_dir = results[-1]["index"]
        manifest = json.loads((index_dir / "manifest.json").read_text())
        npy = str(index_dir / manifest["arrays"]["features"]["file"])
        frames = results[-1]["frames"]
        cross_sizes = [100_000] if args.quick else sorted({min(frames, s) for s in (100_000, 1_000_000)})
        tree_sizes = sorted({min(frames, s) for s in (100_000, 1_000_000)})
        centres = "4,16,64,256" if args.quick else "4,16,64,256,1024"
        print(f"\n## Cover crossover ({Path(cross_py).parent.parent.name} python), best of 3, ms\n", flush=True)
        cross = measure([cross_py, str(Path(__file__).resolve()), "--crossover-phase", npy,
                         "--crossover-sizes", ",".join(map(str, cross_sizes)), "--crossover-centres", centres,
                         "--tree-sizes", ",".join(map(str, tree_sizes))], env)
        c = json.loads(cross["stdout"])
        has_faiss = c["faiss"] is not None
        print(f"faiss-cpu: {c['faiss'] or 'not importable (columns left out)'}\n")
        print("Exact cover pass (every frame's distance to each of 4 poses' nearest centre):\n")
        print("| frames | centres | brute force | cKDTree over centres | max abs diff |"
              + (" faiss IndexFlatL2 1-NN over centres |" if has_faiss else ""))
        print("| ---: | ---: | ---: | ---: | ---: |" + (" ---: |" if has_faiss else ""))
        for row in c["rows"]:
            print(f"| {row['frames']:,} | {row['centres']} | {row['brute_ms']:.1f} | {row['kd_centres_ms']:.1f} | "
                  f"{row['kd_vs_brute_maxdiff']:.1e} |" + (f" {row['faiss_flat_knn_ms']:.1f} |" if has_faiss else ""))
        print("\nBall queries over a library tree (8 centres; only frames within the radius come back, so a "
              "delta slider beyond the radius needs a new query):\n")
        print("| frames | radius | tree build s | ball query ms | frames found per centre | brute force ms |"
              + (" faiss range_search ms |" if has_faiss else ""))
        print("| ---: | ---: | ---: | ---: | ---: | ---: |" + (" ---: |" if has_faiss else ""))
        for row in c["tree_rows"]:
            print(f"| {row['frames']:,} | {row['radius']} | {row['tree_build_s']:.1f} | {row['ball_ms']:.1f} | "
                  f"{row['hits_per_centre']:.0f} | {row['brute_ms']:.1f} |"
                  + (f" {row['faiss_range_ms']:.1f} |" if has_faiss else ""))
        print("\ncrossover (fastest exact cover pass per size):")
        for row in c["rows"]:
            times = {"brute force": row["brute_ms"], "cKDTree over centres": row["kd_centres_ms"]}
            if has_faiss:
                times["faiss flat"] = row["faiss_flat_knn_ms"]
            best = min(times, key=times.get)
            print(f"- {row['frames']:,} frames, {row['centres']} centres: {best} "
                  f"({times[best]:.1f} ms; brute force {row['brute_ms']:.1f} ms)")
        for row in c["tree_rows"]:
            if row["ball_ms"] < row["brute_ms"]:
                print(f"- ball query over a library cKDTree beats brute force at {row['frames']:,} frames, "
                      f"radius {row['radius']} ({row['ball_ms']:.1f} vs {row['brute_ms']:.1f} ms; "
                      f"tree build {row['tree_build_s']:.1f} s, inexact beyond the radius)")
    print(f"\nload average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
