"""Browser benchmark: frame time under Xvfb/llvmpipe at 1280x800 with the panels and a 3x3 grid of
playing results (target < 16 ms), and latency from a delta change to updated results (target < 5 ms).

    .venv/bin/python bench/bench_browser.py [DATA_DIR] [--frames 300]

Starts Xvfb itself when DISPLAY is unset. Prints one line per figure and a JSON summary.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

QUERY_ACTIONS = [
    {"select": "bvh/07_01.bvh"}, {"range": [1, 140]},
    {"mark": 26}, {"mark": 68}, {"mark": 88}, {"mark": 129},
    {"delta": 0.6}, {"run_query": None}, {"view": "grid"}, {"frames": 60},
]


def percentile(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q / 100 * (len(xs) - 1))))]


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("data_dir", nargs="?", default=str(ROOT.parent / "shared" / "data" / "cmu"))
    p.add_argument("--frames", type=int, default=300, help="measured frames after warm-up")
    args = p.parse_args(argv)
    os.environ.setdefault("MOCAPSPHERE_CACHE", tempfile.mkdtemp(prefix="mocapsphere-bench-"))
    xvfb = None
    if not os.environ.get("DISPLAY"):
        import window_smoke

        xvfb, os.environ["DISPLAY"] = window_smoke.start_xvfb()
    try:
        from app.state import BrowserState
        from app.window import Script, run_window

        state = BrowserState(workers=2, autosave_path=Path(os.environ["MOCAPSPHERE_CACHE"]) / "autosave.json")
        state._restored = True
        t0 = time.perf_counter()
        state.open_library(args.data_dir, wait=True)
        index_s = time.perf_counter() - t0
        script = Script(list(QUERY_ACTIONS))
        stats: dict = {}
        warm = 80  # script frames plus grid warm-up (motions load in the background)
        run_window(state, script=script, frames=warm + args.frames, vsync=False, stats=stats)
        # the same session again without the per-phase GL syncs: the frame time a user gets
        state.view_mode = "grid"
        free: dict = {"sync_phases": False}
        rc = run_window(state, script=Script([{"view": "grid"}, {"frames": 30}]), frames=30 + args.frames,
                   vsync=False, stats=free)
        assert rc == 0, f"second window run failed ({rc})"
        ft_free = [t * 1000 for t in free["frame_times"][30:]]
        ft = [t * 1000 for t in stats["frame_times"][warm:]]
        ph = stats["phases"][warm:]
        phase_ms = {k: round(statistics.median(p[i] for p in ph) * 1000, 2)
                    for i, k in enumerate(("ui_build", "scene_gl", "imgui_gl"))}
        # the fastest tenth: what the frame costs when other processes leave the CPUs alone
        phase_p10 = {k: round(percentile([p[i] * 1000 for p in ph], 10), 2)
                     for i, k in enumerate(("ui_build", "scene_gl", "imgui_gl"))}
        tiles = len(state.grid_rows())
        # delta latency: a slider move -> thresholded, ranked result rows (what the panel shows)
        deltas = [0.3 + 0.6 * i / 99 for i in range(100)]
        lat = []
        for d in deltas:
            t = time.perf_counter()
            state.set_delta(d)
            for r in state.rows[:10]:  # the visible rows' cover strips
                state.cover_labels(r.entry)
            lat.append((time.perf_counter() - t) * 1000)
        summary = {
            "index_s": round(index_s, 2), "results": len(state.rows), "grid_tiles_playing": tiles,
            "frame_ms_median": round(statistics.median(ft), 2), "frame_ms_p95": round(percentile(ft, 95), 2),
            "frame_ms_p10": round(percentile(ft, 10), 2),
            "unsynced_frame_ms_median": round(statistics.median(ft_free), 2),
            "unsynced_frame_ms_p10": round(percentile(ft_free, 10), 2), "frame_ms_min": round(min(ft), 2),
            "frame_ms_max": round(max(ft), 2), "frames": len(ft), "phase_ms_median": phase_ms,
            "phase_ms_p10": phase_p10,
            "load_average": os.getloadavg()[0], "cpus": os.cpu_count(),
            "delta_ms_median": round(statistics.median(lat), 3), "delta_ms_p95": round(percentile(lat, 95), 3),
        }
        print(f"library indexed/loaded in {index_s:.2f} s; {len(state.rows)} results, {tiles} tiles playing")
        print(f"frame time 1280x800, panels + 3x3 grid: median {summary['frame_ms_median']} ms, "
              f"p95 {summary['frame_ms_p95']} ms, fastest tenth {summary['frame_ms_p10']} ms (target < 16 ms); "
              f"phases median {phase_ms}, fastest tenth {phase_p10}; "
              f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
        print(f"frame time without per-phase GL syncs: median {summary['unsynced_frame_ms_median']} ms, "
              f"fastest tenth {summary['unsynced_frame_ms_p10']} ms")
        print(f"delta change -> updated results: median {summary['delta_ms_median']} ms, "
              f"p95 {summary['delta_ms_p95']} ms (target < 5 ms)")
        print(json.dumps(summary))
    finally:
        if xvfb is not None:
            xvfb.terminate()
    return 0


if __name__ == "__main__":
    sys.exit(main())
