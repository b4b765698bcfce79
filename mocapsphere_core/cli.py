"""``mocapsphere index|query|eval|loo|skeleton|sample``: the command line over the core package.

Exit status: 0 success, 1 some input failed (for ``index``: some files were skipped, the index
of the good ones is still written; when every file failed the previous index is kept), 2 a bad
request (bad argument, unreadable query, missing index, full disk...). Errors print as one line
``mocapsphere: path:line: reason``, never a traceback; names are printed escaped (safe_io.printable).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import time
from pathlib import Path
from typing import cast

from . import validate
from .errors import MocapError
from .safe_io import os_error, printable, write_output


def _progress_printer(stream=None):
    """A progress bar on a terminal, sparse lines otherwise (CI logs). ``stream``: default the
    current ``sys.stderr`` (looked up now, not at import, so a redirected stderr is honoured)."""
    stream = sys.stderr if stream is None else stream
    tty = stream.isatty()
    state = {"last": -1}

    def show(done: int, total: int, rel: str) -> None:
        if tty:
            width = 30
            filled = int(width * done / max(total, 1))
            stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {printable(rel)[-40:]:<40}")
            if done == total:
                stream.write("\n")
            stream.flush()
        else:
            step = int(10 * done / max(total, 1))
            if step != state["last"]:
                state["last"] = step
                stream.write(f"indexed {done}/{total}\n")

    return show


def _count(n: int, noun: str) -> str:
    """``"1 file"``, ``"2 files"``."""
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _print_skipped(errors) -> None:
    for error in errors:
        print(f"skipped {printable(error.path)}: {printable(error.error)}", file=sys.stderr)


def cmd_index(args) -> int:
    from .distributed.commands import cmd_index_sharded, wants_shards
    from .index import IndexKept, build_index
    from .index_notes import index_notes

    if wants_shards(args):
        return cmd_index_sharded(args, None if args.quiet else _progress_printer())
    start = time.perf_counter()
    shown = None if args.quiet else _progress_printer()
    read = 0  # files this run read (parsed): build_index reports each one through `progress`

    def progress(done: int, total: int, rel: str) -> None:
        nonlocal read
        read += 1
        if shown is not None:
            shown(done, total, rel)

    try:
        index = build_index(args.data_dir, args.out, workers=args.workers, progress=progress, notice=_notice,
                            frame_time=(1.0 / args.fps) if args.fps is not None else None,
                            include_tpose=args.include_tpose, skeletons=args.skeletons,
                            fps_table=args.fps_table, asf=args.asf, rehash=args.rehash)
    except IndexKept as kept:
        _print_skipped(kept.errors)
        print(f"mocapsphere: {kept}", file=sys.stderr)
        return 1
    seconds = time.perf_counter() - start
    _print_skipped(index.errors)
    print(f"{len(index.entries)} motions, {index.total_frames} frames indexed in {seconds:.2f} s "
          f"({_count(read, 'file')} read, {len(index.entries) + len(index.errors) - read} unchanged) "
          f"-> {printable(index.path)}" + (f" ({len(index.errors)} files failed)" if index.errors else ""))
    for _, line in index_notes(index):
        print(printable(line))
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
              f"(first: {printable(stale[0])}); re-run `mocapsphere index`", file=sys.stderr)
    return index, load_query


def cmd_query(args) -> int:
    from .cover import check_delta
    from .query import print_result, run_query

    if args.engine == "ray":
        from .distributed.commands import cmd_query_ray

        return cmd_query_ray(args)
    index, load_query = _load(args)
    query = load_query(args.query)
    delta = None if args.delta is None else check_delta(args.delta)
    result = run_query(index, query)
    print_result(result, delta, as_json=args.json)
    return 0


def cmd_eval(args) -> int:
    from .cover import check_delta
    from .evaluate import evaluate_query_file, read_labels

    index, _ = _load(args)
    labels = read_labels(args.labels, args.label_column)
    delta = None if args.delta is None else check_delta(args.delta)
    out_dir = Path(args.out) if args.out else None
    if out_dir is not None:
        if out_dir.exists() and not out_dir.is_dir():
            raise MocapError("exists and is not a folder (--out names the folder for sweep CSVs)", out_dir)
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
          f"rest by each method's threshold-free closeness to the query: its file_values)")
    if args.json:
        write_output(args.json, json.dumps(records, indent=1) + "\n", "leave-one-out JSON")
    return 0


class _OneLineParser(argparse.ArgumentParser):
    """Argument errors as one line with exit status 2, like every other error (usage: --help)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {printable(message)} (see {self.prog} --help)\n")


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

    parser = _OneLineParser(prog="mocapsphere", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_OneLineParser)

    p = sub.add_parser("index", help="index the BVH files below DATA_DIR (incremental)")
    p.add_argument("data_dir", type=validate.text_arg)
    p.add_argument("--out", type=validate.text_arg,
                   help="index folder (default: a cache folder per library, never inside DATA_DIR); "
                        "must be new, empty, or an index folder")
    p.add_argument("--workers", type=validate.workers_arg, default=None,
                   help=f"parallel processes, 1 to {validate.MAX_WORKERS} (default: CPU count)")
    p.add_argument("--fps", type=validate.fps_arg, default=None,
                   help="frame rate of every file in this library, overriding the files' Frame Time "
                        "(raw amc2bvh output claims 30 fps for 120 Hz CMU data: use --fps 120)")
    p.add_argument("--include-tpose", action="store_true",
                   help="also retrieve frame 0 of cgspeed CMU files (a synthetic T-pose)")
    p.add_argument("--skeletons", type=validate.text_arg, help="a JSON or TOML role table for further skeletons")
    p.add_argument("--fps-table", type=validate.text_arg,
                   help="CSV with columns file,fps: per-file frame rates (win over --fps)")
    p.add_argument("--asf", type=validate.text_arg,
                   help="ASF skeleton for .amc files whose folder has no SS.asf and not exactly one .asf")
    p.add_argument("--rehash", action="store_true",
                   help="hash every file that looks unchanged instead of trusting its status (size, "
                        "mtime, ctime, inode; e.g. after the clock was set back)")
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
    p.add_argument("--delta", type=validate.delta_arg, default=None, help="cover radius, overriding the query's")
    p.add_argument("--json", action="store_true", help="machine-readable results on stdout")
    add_engine_arguments(p, shard_frames=False)
    p.set_defaults(func=cmd_query)

    p = sub.add_parser("eval", help="precision / recall / F1 of queries, with a delta sweep")
    p.add_argument("index")
    p.add_argument("queries", nargs="+", metavar="QUERY.json")
    p.add_argument("--labels", type=validate.text_arg, required=True,
                   help="labels CSV (a 'file' column plus the label column)")
    p.add_argument("--label-column", type=validate.text_arg, default="label",
                   help="column holding the class (CMU: label, Bandai: content)")
    p.add_argument("--delta", type=validate.delta_arg, default=None,
                   help="evaluate at this delta instead of each query's")
    p.add_argument("--out", help="folder for the per-query delta-sweep CSV files")
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("loo", help="leave-one-out evaluation: every file of a class with >= 3 files is "
                                   "the query once, key poses suggested automatically")
    p.add_argument("index")
    p.add_argument("--labels", type=validate.text_arg, required=True,
                   help="labels CSV (a 'file' column plus the label column)")
    p.add_argument("--label-column", type=validate.text_arg, default="label",
                   help="column holding the class (CMU: label, Bandai: content)")
    p.add_argument("--method", action="append", choices=_method_names(), default=None,
                   help="a method to evaluate (repeatable; default: the paper's and the default method)")
    p.add_argument("--json", help="write the per-query records here")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_loo)

    p = sub.add_parser("export", help="write the matched segments of a query as trimmed BVH files")
    p.add_argument("index")
    p.add_argument("query")
    p.add_argument("--bvh", required=True, metavar="DIR", help="new or empty folder for the BVH files")
    p.add_argument("--delta", type=validate.delta_arg, default=None, help="threshold (default: the query's)")
    p.add_argument("--first-segment", action="store_true", help="only each result's first segment")
    p.set_defaults(func=cmd_export)

    add_shard_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    for stream in (sys.stdout, sys.stderr):  # a strict encoding never turns a name into a traceback
        try:
            # A replaced stream may have no reconfigure: the AttributeError is caught
            cast(io.TextIOWrapper, stream).reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError):
            pass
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
    except OSError as exc:  # a fault of the machine (full disk, read-only folder) outside a reader
        print(f"mocapsphere: {os_error(exc)}", file=sys.stderr)
        return 2
    except MemoryError:
        print("mocapsphere: out of memory", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug: one line, exit 3; the traceback on request
        if os.environ.get("MOCAPSPHERE_DEBUG"):
            raise
        print(f"mocapsphere: internal error: {type(exc).__name__}: {printable(exc)} "
              f"(MOCAPSPHERE_DEBUG=1 shows the traceback; please report it)", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
