"""The retrieval browser's command line: ``mocapsphere-browser [DATA_DIR]`` and ``python -m app``.

Two hosts run the same UI (:class:`app.panels.layout.BrowserUI` over :class:`app.state.BrowserState`)
through one shared frame (:class:`app.hosts.base.Host`): :func:`run_window` (GLFW, ``app.hosts.glfw_host``)
and :class:`HeadlessBrowser` (EGL offscreen, ``app.hosts.headless``).

Scripted mode (both hosts): ``--script actions.json`` (a list of actions, see ``BrowserState.dispatch``,
plus ``{"frames": n}`` to let n frames pass, ``{"view": "grid"}``, ``{"screenshot": path}``), then
``--screenshot out.png`` after ``--frames N`` frames, then exit.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.hosts.glfw_host import run_window
from app.hosts.headless import HeadlessBrowser, run_headless
from app.hosts.script import Script, load_script
from app.state import BrowserState
from mocapsphere_core.errors import MocapError

__all__ = ["HeadlessBrowser", "Script", "load_script", "main", "parse_args", "run_headless", "run_window"]


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mocapsphere-browser",
                                description="Retrieval browser: mark key poses on a clip, tune delta, "
                                            "watch the retrieved motions side by side.")
    p.add_argument("data_dir", nargs="?",
                   help="folder of motion files (labels.csv beside it is read); default: the folder opened "
                        "last, on a first start the bundled CMU sample")
    p.add_argument("--query", help="load this query JSON after indexing (and run it)")
    p.add_argument("--script", help="JSON list of scripted actions (tests, screenshots)")
    p.add_argument("--screenshot", help="save a screenshot to this PNG at the end, then exit")
    p.add_argument("--frames", type=int, help="run this many frames (after the script), then exit once "
                                              "the motions being loaded are in (at most 10 s more)")
    p.add_argument("--size", default="1280x800", help="window size WxH (default 1280x800)")
    p.add_argument("--headless", action="store_true", help="render offscreen through EGL (no display)")
    p.add_argument("--no-vsync", action="store_true", help="do not wait for vsync (benchmarks)")
    p.add_argument("--no-restore", action="store_true", help="do not restore the autosaved query")
    p.add_argument("--workers", type=int, help="indexing processes (default: all cores)")
    p.add_argument("--ui-scale", type=float, default=1.0,
                   help="UI size factor, times the monitor's content scale (default 1; View > UI scale)")
    p.add_argument("--fps", type=float, help="frame rate of every file, overriding the files' (remembered per library)")
    p.add_argument("--fps-table", help="CSV file,fps of per-file rates (remembered per library)")
    p.add_argument("--skeletons", help="JSON or TOML role table for further skeletons (remembered per library)")
    p.add_argument("--asf", help="ASF skeleton for .amc files (remembered per library)")
    p.add_argument("--ray", metavar="ADDR", help="run queries on the Ray cluster at ADDR ('local': start one) over "
                   "DATA_DIR's sharded index (`mocapsphere index DATA_DIR --engine ray`); needs mocapsphere[ray]")
    p.add_argument("--ray-index", metavar="DIR", help="with --ray: the sharded index folder (default: DATA_DIR's)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        size = tuple(int(v) for v in args.size.lower().split("x"))
        assert len(size) == 2
    except (ValueError, AssertionError):
        print(f"mocapsphere-browser: --size must be WxH, not {args.size!r}", file=sys.stderr)
        return 2
    if not (0.5 <= args.ui_scale <= 4):
        print(f"mocapsphere-browser: --ui-scale must be between 0.5 and 4, not {args.ui_scale}", file=sys.stderr)
        return 2
    state = BrowserState(workers=args.workers)
    if args.ray:
        from mocapsphere_core.distributed.ray_engine import browser_query_function, import_ray
        from mocapsphere_core.distributed.shards import resolve_sharded

        try:
            import_ray()
            sharded = args.ray_index or resolve_sharded(args.data_dir or ".")
        except MocapError as exc:
            print(f"mocapsphere-browser: {exc}", file=sys.stderr)
            return 2
        state.engine = browser_query_function(args.ray, sharded)
    if args.no_restore:
        state.restored = state.no_restore = True
    actions = []
    if args.script:
        try:
            actions = load_script(args.script)
        except (OSError, ValueError, MocapError) as exc:
            print(f"mocapsphere-browser: {exc}", file=sys.stderr)
            return 2
    from app.startup import options_from_args, startup_library

    folder, options, why = startup_library(args.data_dir, options_from_args(args))
    if folder is not None:
        if args.data_dir and not Path(folder).is_dir():  # said in the terminal too, not only in the window
            print(f"mocapsphere-browser: {args.data_dir}: not a readable folder", file=sys.stderr)
        state.messages.info(f"opening {folder}: {why}")
        state.open_library(folder, options=options)
        if args.script:
            actions.insert(0, {"wait_index": None})
    if args.query:  # before the script's own actions, which may read its result (an export, a screenshot)
        actions[:0] = [{"wait_index": None}, {"load_query": args.query}]
    script = Script(actions) if actions else None
    frames = args.frames if args.frames is not None else (30 if (args.screenshot or args.script) else None)
    if args.headless:
        return run_headless(state, size=size, script=script, screenshot=args.screenshot, frames=frames or 60,
                            ui_scale=args.ui_scale)
    return run_window(state, size=size, script=script, screenshot=args.screenshot, frames=frames,
                      vsync=not args.no_vsync, ui_scale=args.ui_scale)


if __name__ == "__main__":
    sys.exit(main())
