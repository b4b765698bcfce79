"""Renderer benchmark: ms per frame on this machine's GL (llvmpipe here), printed as a table.

    .venv/bin/python bench/bench_render.py [--size 1280x800] [--samples 4] [--frames 60]

Cases: 1, 4 and 9 skeletons in a viewport grid, and a 60-pose filmstrip, each drawn into an
MSAA framebuffer. 'draw' = building instance data + upload + draw calls + glFinish; '+read' adds the resolve
and read-back to numpy (what headless PNG output pays). CMU skeletons (31 joints) when
../shared/data/cmu is present, else the 16-joint synthetic figure.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.render import synthetic as syn  # noqa: E402
from app.render.context import OffscreenTarget, standalone_context  # noqa: E402
from app.render.filmstrip import filmstrip, sample_frames  # noqa: E402
from app.render.skeleton_renderer import SkeletonRenderer  # noqa: E402
from app.render.tracks import Track  # noqa: E402
from app.render.viewports import grid_rects, playback_views, reset_camera  # noqa: E402

CMU = ROOT.parent / "shared" / "data" / "cmu" / "bvh"


def load_tracks(n: int) -> tuple[list[Track], str]:
    files = sorted(CMU.glob("*.bvh"))[:n] if CMU.is_dir() else []
    if len(files) >= n:
        from mocapsphere_core.motion import load_motion

        return [Track.from_motion(load_motion(f), color_index=i) for i, f in enumerate(files)], "CMU"
    return [Track.from_positions(syn.walk_clip(240), syn.PARENTS, syn.SIDE, color_index=i) for i in range(n)], \
        "synthetic"


def instance_count(make_views) -> int:
    """Impostors drawn (bones + joint spheres) in the case's first frame."""
    return sum(sum(len(rows) for rows in SkeletonRenderer.instances(v.figures, v.background))
               for v in make_views(0))


def time_case(renderer, target, make_views, frames: int, read: bool, batches: int = 10) -> tuple[float, float]:
    """(wall, cpu) ms per frame, each the best of ``batches`` batches: other processes on a
    2-core machine inflate single runs. cpu is process CPU time, all llvmpipe threads."""
    ctx = renderer.ctx
    for i in range(3):   # warm-up: shader JIT, texture allocation
        renderer.draw(make_views(i), target.fbo)
    ctx.finish()
    per = max(1, frames // batches)
    wall = cpu = float("inf")
    for b in range(batches):
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(per):
            renderer.draw(make_views(b * per + i), target.fbo)
            if read:
                target.read()
        ctx.finish()
        wall = min(wall, (time.perf_counter() - t0) * 1000 / per)
        cpu = min(cpu, (time.process_time() - c0) * 1000 / per)
    return wall, cpu


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", default="1280x800")
    p.add_argument("--samples", type=int, default=4)
    p.add_argument("--frames", type=int, default=60)
    a = p.parse_args()
    size = tuple(int(v) for v in a.size.split("x"))
    load0 = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    ctx = standalone_context()
    renderer = SkeletonRenderer(ctx)
    target = OffscreenTarget(ctx, size, a.samples)
    tracks, kind = load_tracks(9)
    rows = []
    for n in (1, 4, 9):
        rects = grid_rects(n, size)
        cams = [reset_camera(t, t.first_frame, r) for t, r in zip(tracks[:n], rects)]

        def views(i, n=n, rects=rects, cams=cams):
            return playback_views(tracks[:n], i / 30, rects, cams)

        inst = instance_count(views)
        rows.append((f"{n} skeleton{'s' if n > 1 else ''} ({n} viewport{'s' if n > 1 else ''})", inst,
                     time_case(renderer, target, views, a.frames, False),
                     time_case(renderer, target, views, a.frames, True)))
    tr = tracks[0]
    frames = sample_frames(tr.first_frame, tr.frames - 1, 60)
    rect = (0, 0, *size)

    def strip(i):
        return [filmstrip(tr, frames, rect, key_frames=frames[::10], mode="ghost")[0]]

    inst = instance_count(strip)
    rows.append((f"filmstrip, {len(frames)} poses", inst, time_case(renderer, target, strip, a.frames, False),
                 time_case(renderer, target, strip, a.frames, True)))
    print(f"{ctx.info['GL_RENDERER']} | {size[0]}x{size[1]} | {a.samples}x MSAA | {kind} skeletons | "
          f"{a.frames} frames per case")
    load = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    print(f"load average at the start: {load0}, at the end: {load} (on {__import__('os').cpu_count()} cores; "
          "over 1.5 means other jobs share the CPUs: rerun when quieter)")
    print("| case | instances | draw ms/frame | draw CPU ms/frame | draw+read ms/frame |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, inst, (d, dc), (r, _) in rows:
        print(f"| {name} | {inst} | {d:.2f} | {dc:.2f} | {r:.2f} |")


if __name__ == "__main__":
    main()
