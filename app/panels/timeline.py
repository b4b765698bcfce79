"""Timeline panel: transport (play/pause, speed, step, loop), the scrub bar with the query range and
key-pose ticks, and the filmstrip of the query range (key poses heavier)."""

from __future__ import annotations

from pathlib import Path

from imgui_bundle import imgui

from app.panels.common import cover_strip, help_marker, pose_u32, u32
from app.state.text import shown

SPEEDS = (0.25, 0.5, 1.0, 2.0)


def draw(ui, state) -> None:
    if not ui.begin("Timeline"):
        imgui.end()
        return
    c = state.playback.clock
    if state.playback.motion is None:
        imgui.text_disabled("Select a motion in the Library.")
        imgui.end()
        return
    if imgui.button("Pause" if c.playing else "Play", imgui.ImVec2(60, 0)):
        state.playback.play_toggle()
    ui.mark("play")
    imgui.same_line()
    if imgui.arrow_button("##back", imgui.Dir.left):
        state.playback.step(-1)
    imgui.same_line()
    if imgui.arrow_button("##fwd", imgui.Dir.right):
        state.playback.step(1)
    imgui.same_line()
    _, c.loop = imgui.checkbox("loop", c.loop)
    imgui.same_line()
    imgui.set_next_item_width(70)
    if imgui.begin_combo("##speed", f"{c.speed:g}x"):
        for s in SPEEDS:
            if imgui.selectable(f"{s:g}x", c.speed == s)[0]:
                c.speed = s
        imgui.end_combo()
    imgui.same_line()
    t = c.frame * c.frame_time
    imgui.text(f"frame {c.frame} of 0-{c.frames - 1}   {t:6.2f} s")
    if imgui.is_item_hovered():
        first = state.playback.motion.first_frame
        imgui.set_tooltip(f"{c.frames} frames, numbered from 0 as in the file"
                          + ("; frame 0 is the converter's T-pose (shaded), never retrieved" if first else ""))
    imgui.same_line()
    if state.playback.selected is not None:
        imgui.text_disabled(shown(Path(state.library.index.entries[state.playback.selected].path).name))

    # range (query clip) controls
    sel = state.playback.selection
    if imgui.small_button("[ range start"):
        state.set_selection(c.frame, sel[1] if sel else c.frames - 1)
    imgui.same_line()
    if imgui.small_button("range end ]"):
        state.set_selection(sel[0] if sel else 0, c.frame)
    imgui.same_line()
    if imgui.small_button("clear range"):
        state.set_selection(None)
    imgui.same_line()
    if sel:
        imgui.text(f"query clip: {sel[0]}-{sel[1]} ({(sel[1] - sel[0] + 1) * c.frame_time:.2f} s)")
    elif (c.range_start, c.range_end) != (0, c.frames - 1):
        r = state.results.result_selected
        row = state.results.rows[r] if r is not None and r < len(state.results.rows) else None
        if row is not None and row.entry == state.playback.selected and (c.range_start, c.range_end) == row.segment:
            imgui.text(f"looping result {r + 1}'s matched segment {c.range_start}-{c.range_end}")
        else:  # the results changed since (method, threshold, cleared): say what plays, nothing more
            imgui.text(f"looping frames {c.range_start}-{c.range_end}")
    else:
        imgui.text("query clip: whole motion")
    help_marker("Drag on the bar to scrub. Shift+drag selects the query clip range.\n"
                "Ticks mark key poses (colour = pose number).")

    timeline_bar(state, 34)
    ui.mark("timeline")
    # filmstrip of the query range
    avail = imgui.get_content_region_avail()
    h = int(min(avail.y - 4, 140))
    if h > 30 and ui.scene is not None:
        w = int(avail.x)
        tex = ui.scene.filmstrip_image(state, (w, h))
        if tex is not None:
            imgui.image(imgui.ImTextureRef(tex), imgui.ImVec2(w, h), imgui.ImVec2(0, 1), imgui.ImVec2(1, 0))
            if imgui.is_item_hovered():
                imgui.set_tooltip("Filmstrip of the query clip: key poses heavier, in full colour")
    imgui.end()


def timeline_bar(state, height: float) -> None:
    """The scrub bar: a custom widget drawn with the window's draw list."""
    c = state.playback.clock
    dl = imgui.get_window_draw_list()
    p = imgui.get_cursor_screen_pos()
    w = max(imgui.get_content_region_avail().x, 10)
    imgui.invisible_button("timeline", imgui.ImVec2(w, height))
    n = max(c.frames - 1, 1)

    def fx(f):
        return p.x + w * f / n

    io = imgui.get_io()
    if imgui.is_item_active():
        f = int(round((io.mouse_pos.x - p.x) / w * n))
        f = max(0, min(c.frames - 1, f))
        if imgui.is_item_activated():
            state.playback.drag_anchor = f
        if io.key_shift:
            anchor = state.playback.drag_anchor
            state.set_selection(f if anchor is None else anchor, f)
            c.seek(f)
        else:
            c.playing = False
            c.seek(f)
    dl.add_rect_filled(p, imgui.ImVec2(p.x + w, p.y + height), u32(0.18, 0.19, 0.22), 3.0)
    first = state.playback.motion.first_frame
    if first:
        dl.add_rect_filled(p, imgui.ImVec2(fx(first), p.y + height), u32(0.30, 0.12, 0.12, 0.7), 3.0)
    if state.playback.selection:
        a, b = state.playback.selection
        dl.add_rect_filled(imgui.ImVec2(fx(a), p.y), imgui.ImVec2(fx(b), p.y + height), u32(0.35, 0.55, 0.85, 0.45))
    # second ticks
    secs = int(c.frames * c.frame_time)
    step = max(1, secs // 12)
    for s in range(0, secs + 1, step):
        x = fx(s / c.frame_time)
        dl.add_line(imgui.ImVec2(x, p.y + height - 6), imgui.ImVec2(x, p.y + height), u32(0.6, 0.6, 0.6), 1.0)
        dl.add_text(imgui.ImVec2(x + 2, p.y + height - 24), u32(0.6, 0.6, 0.6), f"{s}s")
    if state.session.query_entry == state.playback.selected:
        labelled = set()
        for f, k in state.session.key_frames():
            x = fx(f)
            dl.add_rect_filled(imgui.ImVec2(x - 1.5, p.y), imgui.ImVec2(x + 1.5, p.y + height * 0.6), pose_u32(k))
            if k not in labelled:  # one number per pose, on its first example
                labelled.add(k)
                dl.add_text(imgui.ImVec2(x + 3, p.y), pose_u32(k), str(k))
    if state.results.result is not None and state.playback.selected is not None:
        # this motion's cover sequence under the bar: why it matched (or did not)
        labels = state.cover_labels(state.playback.selected)
        segs: list = []
        if state.results.result_selected is not None and state.results.result_selected < len(state.results.rows):
            row = state.results.rows[state.results.result_selected]
            segs = row.segments if row.entry == state.playback.selected else []
        cover_strip(dl, p.x, p.y + height - 8, w, 7, labels, segs)
    x = fx(c.frame)
    dl.add_line(imgui.ImVec2(x, p.y - 2), imgui.ImVec2(x, p.y + height + 2), u32(1, 1, 1), 2.0)
