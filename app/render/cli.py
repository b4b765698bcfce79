"""``mocapsphere-render``: headless PNG/GIF output through EGL (no display needed).

    mocapsphere-render frame CLIP.bvh --frame N --out F.png [--size WxH]
    mocapsphere-render strip CLIP.bvh --frames 100:400:30 [--key 160,220] [--mode spread|ghost] --out S.png
    mocapsphere-render sheet INDEX QUERY.json --out SHEET.png [--delta D] [--limit 12] [--gif PLAY.gif]
    mocapsphere-render play A.bvh[:S-E] B.bvh[:S-E] ... --out PLAY.gif|.png|.mp4 [--seconds 3] [--fps 15]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import sys
from pathlib import Path

from mocapsphere_core.safe_io import printable

from .shaders import ShaderError

QUERY_COLOR = (0.22, 0.24, 0.30)   # the query's tile: dark slate, unlike any result colour


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
        if w <= 0 or h <= 0 or w > 16384 or h > 16384:
            raise ValueError
        return w, h
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WxH in pixels, e.g. 1280x800, not {text!r}") from None


def _ints(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated frame numbers, not {text!r}") from None


def _range(text: str) -> tuple[int, int | None, int]:
    try:
        parts = [p.strip() for p in text.split(":")]
        start = int(parts[0]) if parts[0] else 0
        end = int(parts[1]) if len(parts) > 1 and parts[1] else None
        step = int(parts[2]) if len(parts) > 2 and parts[2] else 0
        return start, end, step
    except ValueError:
        raise argparse.ArgumentTypeError(f"frames must be START:END[:STEP], not {text!r}") from None


def _track(path, color_index=0, **kw):
    from mocapsphere_core.motion import load_motion

    from .tracks import Track

    motion = load_motion(path)
    return Track.from_motion(motion, color_index=color_index, label=Path(path).name, **kw)


def _check_frame(track, frame: int, path) -> None:
    from mocapsphere_core.errors import MocapError

    if not 0 <= frame < track.frames:
        raise MocapError(f"frame {frame} is out of range ({track.frames} frames, 0..{track.frames - 1})", path=path)


def cmd_frame(a) -> None:
    from .headless import render_frame

    tr = _track(a.clip)
    _check_frame(tr, a.frame, a.clip)
    caption = None if a.no_label else f"{Path(a.clip).name}  frame {a.frame}"
    render_frame(tr, a.frame, a.size, samples=a.samples, caption=caption).save(a.out)


def cmd_strip(a) -> None:
    from .filmstrip import sample_frames
    from .headless import render_strip

    tr = _track(a.clip)
    start, end, step = a.frames
    start = max(start, tr.first_frame) if a.frames == (0, None, 0) else start
    end = tr.frames - 1 if end is None else end
    _check_frame(tr, start, a.clip)
    _check_frame(tr, end, a.clip)
    frames = list(range(start, end + 1, step)) if step > 0 else sample_frames(start, end, a.count)
    for k in a.key:
        _check_frame(tr, k, a.clip)
    frames = sorted(set(frames) | set(a.key))
    caption = None if a.no_label else f"{Path(a.clip).name}  frames {start}-{end}"
    render_strip(tr, frames, a.size, key_frames=a.key, mode=a.mode, samples=a.samples, caption=caption).save(a.out)


def cmd_sheet(a) -> None:
    from mocapsphere_core.errors import MocapError
    from mocapsphere_core.index import load_index
    from mocapsphere_core.query import run_query, load_query

    from .sheet import SheetTile, match_key_poses, render_sheet

    index = load_index(a.index)
    query = load_query(a.query)
    result = run_query(index, query)
    delta = a.delta if a.delta is not None else result.delta
    matches = result.at_delta(delta)[: a.limit]
    data_dir = Path(index.data_dir)
    tiles = []
    if not a.no_query_tile:
        clip = query.resolve_clip(data_dir)
        tr = replace(_track(clip), color=QUERY_COLOR, label=f"QUERY {clip.name}")
        poses = {int(f): k for k, frames in enumerate(query.key_poses, 1) for f in frames}
        keys = sorted(poses)
        s, e = query.frame_range or (min(keys), max(keys))
        marked = ", ".join(f"P{k} {f}" for f, k in sorted(poses.items(), key=lambda fk: (fk[1], fk[0])))
        tiles.append(SheetTile(tr, (s, e), f"QUERY {clip.name}   key poses {marked}", key_poses=poses))
    for i, m in enumerate(matches):
        seg = (int(m.segments[0][0]), int(m.segments[0][1])) if m.segments else (0, 0)
        try:
            tr = _track(data_dir / m.file, color_index=i)
        except MocapError as exc:  # one unreadable file must not sink the sheet
            print(f"mocapsphere-render: skipping {printable(m.file)}: {exc}", file=sys.stderr)
            continue
        label = m.match.replace("_", " ")
        more = f" (+{len(m.segments) - 1})" if len(m.segments) > 1 else ""
        tr = replace(tr, label=f"{i + 1}. {Path(m.file).name}")
        tiles.append(SheetTile(tr, seg, f"{i + 1}. {Path(m.file).name}   {label}   score {m.score:.3f}"
                               f"   frames {seg[0]}-{seg[1]}{more}",
                               key_poses=match_key_poses(result, m, seg, delta)))
    title = (f"{query.name or Path(query.clip).name}: {len(matches)} of {len(result.at_delta(delta))} "
             f"results at delta {delta:.3g}  ({Path(a.index).name})")
    if not matches:
        print("mocapsphere-render: the query retrieved no motions; the sheet shows the query only", file=sys.stderr)
    cols = a.cols or (3 if len(tiles) > 4 else 2 if len(tiles) > 1 else 1)
    render_sheet(tiles, tile_size=a.tile, cols=cols, poses=a.poses, title=title, samples=a.samples).save(a.out)
    print(f"wrote {printable(a.out)}: {len(tiles)} tiles")
    if a.gif:
        from .headless import render_playback, save_animation

        tracks = [t.track for t in tiles[:9]]   # each loops its matched segment
        save_animation(render_playback(tracks, a.seconds, a.fps, a.gif_size, samples=a.samples), a.gif, a.fps)
        print(f"wrote {printable(a.gif)}")


def cmd_play(a) -> None:
    from .headless import render_playback, save_animation

    tracks = []
    for i, spec in enumerate(a.clips):
        path, seg = spec, None
        if ":" in spec and not Path(spec).exists():
            path, _, rng = spec.rpartition(":")
            try:
                s, e = (int(v) for v in rng.split("-"))
            except ValueError:
                raise SystemExit(f"mocapsphere-render: error: segment must be CLIP:START-END, not {spec!r}")
            seg = (s, e)
        tr = _track(path, color_index=i)
        if seg:
            _check_frame(tr, seg[0], path)
            _check_frame(tr, seg[1], path)
            tr = replace(tr, segment=seg)
        tracks.append(tr)
    images = render_playback(tracks, a.seconds, a.fps, a.size, samples=a.samples)
    out = Path(a.out)
    if out.suffix.lower() in (".gif", ".png", ".apng", ".mp4"):  # .mp4: the optional video extra
        save_animation(images, out, a.fps)
    else:  # a folder: numbered PNG sequence
        out.mkdir(parents=True, exist_ok=True)
        for i, img in enumerate(images):
            img.save(out / f"frame_{i:04d}.png")
    print(f"wrote {printable(out)}: {len(images)} frames")


ANIMATION_SUFFIXES = (".gif", ".png", ".apng")


def _image_suffixes() -> set[str]:
    """File suffixes Pillow can write (asked from Pillow itself, so the check and the save agree)."""
    from PIL import Image

    Image.init()
    return {ext for ext, fmt in Image.registered_extensions().items() if fmt in Image.SAVE}


_SHOWN_FIRST = (".png", ".gif", ".apng", ".jpg", ".bmp", ".tif", ".webp")


def check_out(path: str, what: str, suffixes, folder_ok: bool = False) -> None:
    """Refuse an output path that cannot be written, before anything is read or rendered."""
    from mocapsphere_core.errors import MocapError

    out = Path(path)
    listed = [x for x in _SHOWN_FIRST if x in suffixes]
    shown = ", ".join(listed) + (", ..." if len(suffixes) > len(listed) else "")
    if out.is_dir():
        if folder_ok:
            return
        raise MocapError(f"{what} is a folder; give a file name ending in {shown}", path)
    if folder_ok and not out.suffix:
        return  # a new folder for numbered PNGs
    if out.suffix.lower() not in suffixes:
        raise MocapError(f"{what}: cannot write {out.suffix or 'a file without a suffix'!r} files "
                         f"(use {shown})", path)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise MocapError(f"{what}: folder {parent} does not exist", path)


def _check_outputs(a) -> None:
    if a.command in ("frame", "strip", "sheet"):
        check_out(a.out, "--out", _image_suffixes())
    if a.command == "sheet" and a.gif:
        check_out(a.gif, "--gif", set(ANIMATION_SUFFIXES))
    if a.command == "play":
        check_out(a.out, "--out", set(ANIMATION_SUFFIXES), folder_ok=True)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mocapsphere-render", description="Headless stick-figure renders (EGL).")
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp, size):
        sp.add_argument("--out", required=True, help="output image path")
        sp.add_argument("--size", type=_size, default=size, help="WxH pixels")
        sp.add_argument("--samples", type=int, default=4, help="MSAA samples (0 = off)")

    f = sub.add_parser("frame", help="one frame of a motion")
    f.add_argument("clip")
    f.add_argument("--frame", type=int, required=True)
    f.add_argument("--no-label", action="store_true")
    common(f, (800, 600))
    f.set_defaults(run=cmd_frame)

    s = sub.add_parser("strip", help="a filmstrip (onion skin) of frames")
    s.add_argument("clip")
    s.add_argument("--frames", type=_range, default=(0, None, 0), help="START:END[:STEP] (inclusive)")
    s.add_argument("--count", type=int, default=9, help="poses when no STEP is given")
    s.add_argument("--key", type=_ints, default=[], help="key-pose frames, drawn heavier and labelled")
    s.add_argument("--mode", choices=("spread", "ghost"), default="spread")
    s.add_argument("--no-label", action="store_true")
    common(s, (1280, 400))
    s.set_defaults(run=cmd_strip)

    h = sub.add_parser("sheet", help="contact sheet of a query's retrieval results")
    h.add_argument("index")
    h.add_argument("query")
    h.add_argument("--out", required=True)
    h.add_argument("--delta", type=float, default=None, help="override the query's delta")
    h.add_argument("--limit", type=int, default=11, help="at most this many results")
    h.add_argument("--cols", type=int, default=None)
    h.add_argument("--tile", type=_size, default=(520, 250), help="tile WxH")
    h.add_argument("--poses", type=int, default=7, help="poses per tile")
    h.add_argument("--no-query-tile", action="store_true", help="leave out the query clip's tile")
    h.add_argument("--samples", type=int, default=4)
    h.add_argument("--gif", default=None, help="also write side-by-side playback of the results (GIF/APNG)")
    h.add_argument("--gif-size", type=_size, default=(800, 450))
    h.add_argument("--seconds", type=float, default=3.0)
    h.add_argument("--fps", type=float, default=12.0)
    h.set_defaults(run=cmd_sheet)

    y = sub.add_parser("play", help="side-by-side playback as GIF/APNG, or numbered PNGs into a folder")
    y.add_argument("clips", nargs="+", help="CLIP.bvh or CLIP.bvh:START-END (loops that segment)")
    y.add_argument("--seconds", type=float, default=3.0)
    y.add_argument("--fps", type=float, default=15.0)
    common(y, (800, 450))
    y.set_defaults(run=cmd_play)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from mocapsphere_core.errors import MocapError

    try:
        _check_outputs(args)
        args.run(args)
    except (MocapError, ShaderError) as exc:
        print(f"mocapsphere-render: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # one line naming the case (no space left on ..., read-only file system)
        from mocapsphere_core.safe_io import os_error

        print(f"mocapsphere-render: error: {os_error(exc)}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
