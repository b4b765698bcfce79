"""``mocapsphere index|query|eval|loo|skeleton|sample``: the command line over the core package.

Exit status: 0 success, 1 some input failed (for ``index``: some files were skipped, the index
of the good ones is still written), 2 a bad request (unreadable query, missing index...). Errors
print as one line ``mocapsphere: path:line: reason``, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .errors import MocapError


def _progress_printer(stream=sys.stderr):
    """A progress bar on a terminal, sparse lines otherwise (CI logs)."""
    tty = stream.isatty()
    state = {"last": -1}

    def show(done: int, total: int, rel: str) -> None:
        if tty:
            width = 30
            filled = int(width * done / max(total, 1))
            stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {rel[-40:]:<40}")
            if done == total:
                stream.write("\n")
            stream.flush()
        else:
            step = int(10 * done / max(total, 1))
            if step != state["last"]:
                state["last"] = step
                stream.write(f"indexed {done}/{total}\n")

    return show


def cmd_index(args) -> int:
    from .distributed.commands import cmd_index_sharded, wants_shards
    from .index import build_index
    from .index_notes import index_notes

    if wants_shards(args):
        return cmd_index_sharded(args, None if args.quiet else _progress_printer())
    start = time.perf_counter()
    index = build_index(args.data_dir, args.out, workers=args.workers,
                        progress=None if args.quiet else _progress_printer(), notice=_notice,
                        frame_time=(1.0 / args.fps) if args.fps else None,
                        include_tpose=args.include_tpose, skeletons=args.skeletons,
                        fps_table=args.fps_table, asf=args.asf)
    seconds = time.perf_counter() - start
    for error in index.errors:
        print(f"skipped {error.path}: {error.error}", file=sys.stderr)
    print(f"{len(index.entries)} motions, {index.total_frames} frames indexed in {seconds:.2f} s "
          f"-> {index.path}" + (f" ({len(index.errors)} files failed)" if index.errors else ""))
    for _, line in index_notes(index):
        print(line)
    return 1 if index.errors else 0


def cmd_skeleton(args) -> int:
    from .skeleton_report import report
    from .skeletons import load_role_table

    text, status = report(args.files, frame_time=(1.0 / args.fps) if args.fps else None,
                          skeletons=load_role_table(args.skeletons) if args.skeletons else (), asf=args.asf)
    print(text)
    return status


def cmd_sample(args) -> int:
    from .sample import copy_sample, sample_dir

    if args.copy:
        print(copy_sample(args.copy))
    else:
        print(sample_dir())
    return 0


def _notice(message: str) -> None:
    print(f"mocapsphere: {message}", file=sys.stderr)


def _load(args):
    from .index import open_index, stale_entries
    from .query import load_query

    index = open_index(args.index, notice=_notice)  # an old-format index is rebuilt, with one line
    stale = stale_entries(index)
    if stale:
        print(f"warning: {len(stale)} indexed files changed or vanished since indexing "
              f"(first: {stale[0]}); re-run `mocapsphere index`", file=sys.stderr)
    return index, load_query


def cmd_query(args) -> int:
    from .cover import check_delta
    from .query import format_results_table, run_query

    if args.engine == "ray":
        from .distributed.commands import cmd_query_ray

        return cmd_query_ray(args)
    index, load_query = _load(args)
    query = load_query(args.query)
    delta = None if args.delta is None else check_delta(args.delta)
    result = run_query(index, query)
    if args.json:
        json.dump(result.to_json(delta), sys.stdout)
        sys.stdout.write("\n")
    else:
        print(format_results_table(result, delta))
    return 0


def cmd_eval(args) -> int:
    from .cover import check_delta
    from .evaluate import evaluate_query_file, read_labels

    index, _ = _load(args)
    labels = read_labels(args.labels, args.label_column)
    delta = None if args.delta is None else check_delta(args.delta)
    out_dir = Path(args.out) if args.out else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    for query_path in args.queries:
        sweep_csv = out_dir / f"{Path(query_path).stem}.sweep.csv" if out_dir else None
        out = evaluate_query_file(index, query_path, labels, delta=delta, sweep_csv=sweep_csv)
        print(out["report"])
    return 0


def cmd_loo(args) -> int:
    from .evaluate import leave_one_out, loo_columns, loo_table, read_labels
    from .methods import DEFAULT_METHOD

    index, _ = _load(args)
    labels = read_labels(args.labels, args.label_column)
    methods = ("paper", DEFAULT_METHOD) if not args.method else tuple(dict.fromkeys(args.method))
    start = time.perf_counter()
    records = leave_one_out(index, labels, methods=methods,
                            progress=None if args.quiet else _progress_printer())
    print(loo_table(records, columns=loo_columns(methods)))
    print(f"\n{len(records)} leave-one-out queries in {time.perf_counter() - start:.1f} s "
          f"(classes with >= 3 files; F1 over files at each method's automatic threshold, and at the paper's "
          f"best delta; AP = average precision of the ranking of every file: matches in rank order, then the "
          f"rest by their closest frame)")
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1) + "\n", encoding="utf-8")
    return 0


def cmd_export(args) -> int:
    from .cover import check_delta
    from .export_bvh import export_segments, library_loader
    from .query import run_query

    index, load_query = _load(args)
    query = load_query(args.query)
    delta = None if args.delta is None else check_delta(args.delta)
    result = run_query(index, query)
    settings = getattr(index, "settings", {}) or {}
    load = library_loader(index.data_dir, frame_time=settings.get("frame_time"),
                          skeletons=settings.get("skeletons") or (), include_tpose=bool(settings.get("include_tpose")))
    paths = export_segments(result.at_delta(delta), load, args.bvh, all_segments=not args.first_segment)
    print(f"{len(paths)} segments written to {Path(args.bvh).resolve()} (list: segments.csv)")
    return 0


def _method_names() -> list[str]:
    from .methods import METHODS

    return sorted(METHODS)


def build_parser() -> argparse.ArgumentParser:
    from .distributed.commands import add_engine_arguments, add_shard_command

    parser = argparse.ArgumentParser(prog="mocapsphere", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("index", help="index the BVH files below DATA_DIR (incremental)")
    p.add_argument("data_dir")
    p.add_argument("--out", help="index folder (default: a cache folder per library, never inside DATA_DIR)")
    p.add_argument("--workers", type=int, default=None, help="parallel processes (default: CPU count)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of every file in this library, overriding the files' Frame Time "
                        "(raw amc2bvh output claims 30 fps for 120 Hz CMU data: use --fps 120)")
    p.add_argument("--include-tpose", action="store_true",
                   help="also retrieve frame 0 of cgspeed CMU files (a synthetic T-pose)")
    p.add_argument("--skeletons", help="a JSON or TOML role table for further skeletons")
    p.add_argument("--fps-table", help="CSV with columns file,fps: per-file frame rates (win over --fps)")
    p.add_argument("--asf", help="ASF skeleton for .amc files whose folder has no SS.asf and not exactly one .asf")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    add_engine_arguments(p, shard_frames=True)
    p.set_defaults(func=cmd_index)

    p = sub.add_parser("skeleton", help="which skeleton each file has and why (or what was missing)")
    p.add_argument("files", nargs="+", metavar="FILE", help="motion files or folders")
    p.add_argument("--skeletons", help="a JSON or TOML role table for further skeletons")
    p.add_argument("--fps", type=float, default=None, help="frame rate overriding the files'")
    p.add_argument("--asf", help="ASF skeleton for .amc files")
    p.set_defaults(func=cmd_skeleton)

    p = sub.add_parser("sample", help="print the bundled CMU sample's folder (or copy it out)")
    p.add_argument("--copy", metavar="DIR", help="copy the sample into DIR (created) and print it")
    p.set_defaults(func=cmd_sample)

    p = sub.add_parser("query", help="run a query file against an index")
    p.add_argument("index", help="index folder, or the library folder of a default index")
    p.add_argument("query", help="query JSON file")
    p.add_argument("--delta", type=float, default=None, help="cover radius, overriding the query's")
    p.add_argument("--json", action="store_true", help="machine-readable results on stdout")
    add_engine_arguments(p, shard_frames=False)
    p.set_defaults(func=cmd_query)

    p = sub.add_parser("eval", help="precision / recall / F1 of queries, with a delta sweep")
    p.add_argument("index")
    p.add_argument("queries", nargs="+", metavar="QUERY.json")
    p.add_argument("--labels", required=True, help="labels CSV (a 'file' column plus the label column)")
    p.add_argument("--label-column", default="label", help="column holding the class (CMU: label, Bandai: content)")
    p.add_argument("--delta", type=float, default=None, help="evaluate at this delta instead of each query's")
    p.add_argument("--out", help="folder for the per-query delta-sweep CSV files")
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("loo", help="leave-one-out evaluation: every file of a class with >= 3 files is "
                                   "the query once, key poses suggested automatically")
    p.add_argument("index")
    p.add_argument("--labels", required=True, help="labels CSV (a 'file' column plus the label column)")
    p.add_argument("--label-column", default="label", help="column holding the class (CMU: label, Bandai: content)")
    p.add_argument("--method", action="append", choices=_method_names(), default=None,
                   help="a method to evaluate (repeatable; default: the paper's and the default method)")
    p.add_argument("--json", help="write the per-query records here")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_loo)

    p = sub.add_parser("export", help="write the matched segments of a query as trimmed BVH files")
    p.add_argument("index")
    p.add_argument("query")
    p.add_argument("--bvh", required=True, metavar="DIR", help="new or empty folder for the BVH files")
    p.add_argument("--delta", type=float, default=None, help="threshold (default: the query's)")
    p.add_argument("--first-segment", action="store_true", help="only each result's first segment")
    p.set_defaults(func=cmd_export)

    add_shard_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except MocapError as exc:
        print(f"mocapsphere: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mocapsphere: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
