"""Query panel: method combo, delta slider (live: thresholds kept distances), suggest delta, run, and the
ranked results with a cover-sequence strip each; click a result to open it at its matched segment."""

from __future__ import annotations


from imgui_bundle import imgui

from app.panels import files
from app.panels.common import MATCH_COLORS, cover_strip, fit_text, help_marker, runs
from app.scene import pose_color

from app.state.query import METHODS
from app.state.text import shown
from mocapsphere_core.methods.verified import ANY_ORDER_SECONDS

# Logarithmic, over a range where a few pixels of drag are a few per cent: a scale of the automatic
# radii (robust) or one ball radius (paper) in the 24-D unit-bone-vector space.
RANGES = {"scale": (0.25, 4.0), "delta": (0.05, 2.5)}
METHOD_NAMES = list(METHODS)


def draw(ui, state) -> None:
    if not ui.begin("Query"):
        imgui.end()
        return
    imgui.text("Method")
    imgui.same_line()
    imgui.set_next_item_width(-30)  # room for the help marker
    current = METHOD_NAMES.index(state.session.method) if state.session.method in METHOD_NAMES else 0
    changed, m = imgui.combo("##method", current, [METHODS[k] for k in METHOD_NAMES])
    ui.mark("method")
    if changed and m != current:
        state.set_method(METHOD_NAMES[m])
    help_marker("verified (default): robust's retrieval with travel-direction weights from the query, each\n"
                "match then checked over time (hands, root motion, turns) and ranked by that check; a query\n"
                "that moves about (a dance, a climb) ranks its matches by pose distance instead; a query\n"
                f"window of {ANY_ORDER_SECONDS:g} s or more whose key poses do not repeat matches them in any order.\n"
                "robust: a radius per pose chosen automatically, minimum durations, cyclic poses,\n"
                "ranking by match quality; the slider scales every radius.\n"
                "paper (exact): the paper's method, one ball radius delta for every pose.")
    threshold(ui, state)
    ready = bool(state.session.key_poses) and state.library.index is not None and state.query_job is None
    if not ready:
        imgui.begin_disabled()
    if imgui.button("Run query (Enter)" if state.query_job is None else "Query running...", imgui.ImVec2(-1, 0)):
        state.run_query_soon()
    ui.mark("run_query")
    if not ready:
        imgui.end_disabled()
    if state.query_job is not None:  # on a thread (query.run_soon): the rows below are the last run's
        imgui.text_disabled(f"running the query over {state.query_job.index.total_frames:,} frames...")
    if state.results.result is None:
        imgui.text_wrapped("Mark key poses on a clip, then run the query. Moving delta afterwards "
                           "updates the results live.")
        imgui.end()
        return
    sim = sum(r.match == "similar" for r in state.results.rows)
    imgui.text(f"{sim} similar, {len(state.results.rows) - sim} main similar")
    imgui.same_line()
    imgui.text_disabled(f"(update {state.results.last_delta_ms:.1f} ms)")
    imgui.same_line()
    if imgui.small_button("BVH...") and state.results.rows:
        files.export_segments(ui, state)
    if imgui.is_item_hovered():
        imgui.set_tooltip("export every result's matched segments as trimmed BVH files\n"
                          "(right-click a result: only its segments)")
    help_marker("similar: the motion's cover sequence contains the whole Remark Sequence 1..p;\n"
                "main similar: it contains it with one pose left out (both in any order of the poses\n"
                "when the note below says so: a long query window that does not repeat).\n"
                "Strip: frames coloured by the pose whose cover domain holds them; outlined: matched segments.")
    note = state.results.ranking_note()
    cut = fit_text(note, imgui.get_content_region_avail().x)
    imgui.text_disabled(cut)
    if cut != note and imgui.is_item_hovered():  # the whole note where the panel is too narrow for it
        imgui.set_tooltip(note)
    imgui.begin_child("rows")
    clipper = imgui.ListClipper()
    clipper.begin(len(state.results.rows), 38)
    while clipper.step():
        for r in range(clipper.display_start, clipper.display_end):
            row = state.results.rows[r]
            imgui.push_id(r)
            p = imgui.get_cursor_screen_pos()
            w = imgui.get_content_region_avail().x
            clicked, _ = imgui.selectable("##row", state.results.result_selected == r, 0, imgui.ImVec2(0, 34))
            ui.mark(f"result_row_{r}")
            if clicked:
                state.open_result(r)
                ui.view_mode = "clip"
            if imgui.begin_popup_context_item("row_menu"):
                if imgui.menu_item_simple("Open at its segment"):
                    state.open_result(r)
                if imgui.menu_item_simple(f"Export its {len(row.segments)} segment(s) as BVH..."):
                    files.export_segments(ui, state, r)
                imgui.end_popup()
            if imgui.is_item_hovered():
                segs = ", ".join(f"{a}-{b}" for a, b in row.segments[:6])
                imgui.set_tooltip(f"{shown(row.file)}  ({row.label or 'no label'})\n"
                                  f"{row.match}, score {row.score:.3f}\n"
                                  f"segments: {segs}\nclick to open at its segment")
            dl = imgui.get_window_draw_list()
            col = imgui.color_convert_float4_to_u32(imgui.ImVec4(*MATCH_COLORS.get(row.match, (1, 1, 1, 1))))
            white = imgui.color_convert_float4_to_u32(imgui.ImVec4(0.92, 0.92, 0.92, 1))
            grey = imgui.color_convert_float4_to_u32(imgui.ImVec4(0.6, 0.6, 0.6, 1))
            seg = row.segment
            kind = "similar" if row.match == "similar" else "main sim."
            more = f" +{len(row.segments) - 1}" if len(row.segments) > 1 else ""
            info = f"{row.score:.2f}  {seg[0]}-{seg[1]}{more}"
            info_w = imgui.calc_text_size(info).x
            kind_w = imgui.calc_text_size("main sim.").x
            slot_w = max(info_w, imgui.calc_text_size("0.00  000-000 +0").x)  # a steady column
            x_info = p.x + w - info_w - 4
            x_kind = p.x + w - slot_w - kind_w - 14
            name = fit_text(f"{r + 1:>2}. {row.name}", x_kind - p.x - 8)
            dl.add_text(imgui.ImVec2(p.x + 2, p.y + 1), white, name)
            dl.add_text(imgui.ImVec2(x_kind, p.y + 1), col, kind)
            dl.add_text(imgui.ImVec2(x_info, p.y + 1), grey, info)
            labels = state.cover_labels(row.entry)
            key = (row.entry, state.session.delta)
            cr = ui.run_cache.get(key)
            if cr is None and labels is not None:
                if len(ui.run_cache) > 256:
                    ui.run_cache.clear()
                cr = ui.run_cache[key] = runs(labels)
            cover_strip(dl, p.x + 2, p.y + 18, w - 4, 12, labels, row.segments, cr)
            imgui.pop_id()
    imgui.end_child()
    imgui.end()


def threshold(ui, state) -> None:
    """The method's threshold parameter: its name, a logarithmic slider, the per-pose radii it sets."""
    kind = state.session.threshold_kind()
    imgui.text("radius x" if kind == "scale" else "delta")
    imgui.same_line()
    imgui.set_next_item_width(-imgui.calc_text_size("Suggest delta").x - 3 * imgui.get_style().item_spacing.x - 8)
    lo, hi = RANGES[kind]
    value = state.session.threshold_value()
    changed, v = imgui.slider_float("##delta", value, lo, hi, "x%.2f" if kind == "scale" else "%.3f",
                                    imgui.SliderFlags_.logarithmic)
    ui.mark("delta")
    if imgui.is_item_hovered():
        imgui.set_tooltip("scale of the automatic per-pose radii (1 = as computed from the key poses);\n"
                          "a larger value covers more frames, so more motions match.\n- / = step it by 3%"
                          if kind == "scale" else
                          "delta: the radius of every key pose's ball in the 24-D pose space;\n"
                          "a larger value covers more frames, so more motions match.\n- / = step it by 3%")
    if changed:
        state.set_threshold(v)
    imgui.same_line()
    if imgui.button("Suggest delta"):
        state.suggest_delta()
    if imgui.is_item_hovered():
        imgui.set_tooltip("robust: back to the automatic radii (x1)\npaper: best F1 on the labels, else from the poses")
    ui.mark("suggest_delta")
    radii = state.results.pose_radii(state.session.delta)
    if radii is not None and len(radii):
        imgui.text_disabled("radii:")
        for k, r in enumerate(radii):
            imgui.same_line()
            imgui.text_colored(imgui.ImVec4(*pose_color(k + 1), 1.0), f"{r:.2f}")
        imgui.same_line()
        imgui.text_disabled(f"(mean {state.session.delta:.2f})")
    elif kind == "scale":
        imgui.text_disabled("radii: set per pose by the run (x the scale above)")

