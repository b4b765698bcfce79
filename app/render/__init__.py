"""Stick-figure renderer: moderngl + GLSL from ``shaders/``, on any context (window or EGL).

Drawing each frame (the browser, N viewports on one clock)::

    renderer = SkeletonRenderer(ctx)                      # skeleton_renderer.py; once per context
    tracks = [Track.from_motion(m, color_index=i, segment=(s, e), key_frames=keys) ...]  # tracks.py
    rects = grid_rects(len(tracks), fb_size)              # viewports.py, GL pixels (y up)
    cams = [reset_camera(t, t.frame_at(0.0), r) for t, r in zip(tracks, rects)]
    renderer.draw(playback_views(tracks, clock_time_s, rects, cams), clear=False)

Headless (EGL + MSAA + pillow): ``headless.render_frame / render_strip / render_playback``,
``sheet.render_sheet``; console command ``mocapsphere-render`` (cli.py).
"""
