"""The command-line side of sharded indexes and the Ray engine (called from ``cli.py``).

``mocapsphere index DATA --engine ray [--address A] [--shard-frames N]`` (or ``--shard-frames N``
alone: shards built by local processes), ``mocapsphere query INDEX Q.json --engine ray``, and
``mocapsphere shard INDEX --shard-frames N [--out DIR]``. Ray is imported only by the Ray engine.
"""

from __future__ import annotations

import sys
import time

from .shards import DEFAULT_SHARD_FRAMES


def add_engine_arguments(parser, *, shard_frames: bool) -> None:
    parser.add_argument("--engine", choices=("local", "ray"), default="local",
                        help="local: this process (default); ray: a Ray cluster (pip install 'mocapsphere[ray]')")
    parser.add_argument("--address", default=None,
                        help="Ray cluster to use (auto, host:port, ray://host:port); default: start a local one")
    if shard_frames:
        parser.add_argument("--shard-frames", type=int, default=None,
                            help=f"write a sharded index, at most N frames per new shard "
                                 f"(default with --engine ray: {DEFAULT_SHARD_FRAMES})")


def add_shard_command(sub) -> None:
    p = sub.add_parser("shard", help="split a single-process index into shards (for --engine ray)")
    p.add_argument("index", help="index folder, or the library folder of a default index")
    p.add_argument("--shard-frames", type=int, default=DEFAULT_SHARD_FRAMES, help="at most N frames per shard")
    p.add_argument("--out", default=None, help="sharded index folder (default: beside INDEX, name + '-shards')")
    p.set_defaults(func=cmd_shard)


def wants_shards(args) -> bool:
    return args.engine == "ray" or args.shard_frames is not None


def cmd_index_sharded(args, progress) -> int:
    from .shards import build_sharded_index

    start = time.perf_counter()
    options = dict(shard_frames=args.shard_frames or DEFAULT_SHARD_FRAMES, progress=progress,
                   frame_time=(1.0 / args.fps) if args.fps else None, include_tpose=args.include_tpose,
                   skeletons=args.skeletons, fps_table=args.fps_table, asf=args.asf,
                   rehash=args.rehash)
    if args.engine == "ray":
        from .ray_engine import build_with_ray

        catalogue = build_with_ray(args.data_dir, args.out, address=args.address, **options)
    else:
        catalogue = build_sharded_index(args.data_dir, args.out, workers=args.workers, **options)
    seconds = time.perf_counter() - start
    for error in catalogue.errors:
        print(f"skipped {error.path}: {error.error}", file=sys.stderr)
    print(f"{catalogue.motions} motions, {catalogue.total_frames} frames in {len(catalogue.shards)} shards "
          f"indexed in {seconds:.2f} s ({args.engine}) -> {catalogue.path}"
          + (f" ({len(catalogue.errors)} files failed)" if catalogue.errors else ""))
    return 1 if catalogue.errors else 0


def cmd_query_ray(args) -> int:
    from ..cover import check_delta
    from ..query import load_query, print_result
    from .ray_engine import RayCluster, RayLibrary
    from .shards import resolve_sharded

    query = load_query(args.query)
    delta = None if args.delta is None else check_delta(args.delta)
    with RayCluster(args.address), RayLibrary(resolve_sharded(args.index)) as library:
        result = library.query(query)
        print_result(result, delta, as_json=args.json)
    return 0


def cmd_shard(args) -> int:
    from .shards import split_index

    catalogue = split_index(args.index, args.out, shard_frames=args.shard_frames)
    print(f"{catalogue.motions} motions, {catalogue.total_frames} frames in {len(catalogue.shards)} shards "
          f"-> {catalogue.path}")
    return 0
