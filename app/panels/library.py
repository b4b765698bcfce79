"""Library panel: open a folder, indexing progress, the filterable motion list, failed files."""

from __future__ import annotations

from pathlib import Path

from imgui_bundle import imgui

from app.panels import files
from app.panels.common import ERROR_COLOR, duration
from app.state.text import shown

TABLE_FLAGS = (imgui.TableFlags_.borders_inner_v | imgui.TableFlags_.scroll_y
               | imgui.TableFlags_.resizable | imgui.TableFlags_.sizing_stretch_prop)


def draw(ui, state) -> None:
    if not ui.begin("Library"):
        imgui.end()
        return
    if imgui.button("Open folder..."):
        files.open_folder(ui, state)
    imgui.same_line()
    imgui.text_disabled(shown(state.library.data_dir) if state.library.data_dir else "no folder open")
    if state.library.indexing:
        done, total = state.library.progress
        frac = done / total if total else 0.0
        imgui.progress_bar(frac, imgui.ImVec2(-1, 0), f"indexing {done}/{total}" if total else "indexing...")
    imgui.set_next_item_width(-1)
    _, state.library.filter_text = imgui.input_text_with_hint("##filter", "filter by name or label (e.g. walk)",
                                                      state.library.filter_text)
    ui.mark("filter")
    idx = state.library.index
    errors = state.library.failed_files()
    avail = imgui.get_content_region_avail()
    table_h = avail.y - (imgui.get_frame_height_with_spacing() * (1.5 + min(2 * len(errors), 6)) if errors else 0)
    if idx is not None and imgui.begin_table("motions", 5, TABLE_FLAGS, imgui.ImVec2(0, max(table_h, 80))):
        imgui.table_setup_scroll_freeze(0, 1)
        pad = 2 * imgui.get_style().cell_padding.x + 4
        imgui.table_setup_column("name", imgui.TableColumnFlags_.width_stretch, 1.0)
        for name, sample in (("duration", "00:00.0"), ("frames", "000000"), ("fps", "fps")):  # fit the header
            w = max(imgui.calc_text_size(name).x, imgui.calc_text_size(sample).x) + pad
            imgui.table_setup_column(name, imgui.TableColumnFlags_.width_fixed, w)
        imgui.table_setup_column("label", imgui.TableColumnFlags_.width_fixed, _label_width(ui, state) + pad)
        imgui.table_headers_row()
        listed = state.library.filtered_entries()
        scroll_to = None
        if state.playback.selected != ui.library_seen:  # selected elsewhere (a result, a query): bring it in view
            ui.library_seen = state.playback.selected
            if state.playback.selected in listed and not imgui.is_window_hovered(imgui.HoveredFlags_.child_windows):
                scroll_to = listed.index(state.playback.selected)
        clipper = imgui.ListClipper()
        clipper.begin(len(listed))
        if scroll_to is not None:
            clipper.include_item_by_index(scroll_to)
        while clipper.step():
            for i in listed[clipper.display_start:clipper.display_end]:
                e = idx.entries[i]
                imgui.table_next_row()
                imgui.table_next_column()
                sel = state.playback.selected == i
                clicked, _ = imgui.selectable(f"{state.library.entry_name(i)}##m{i}", sel,
                                              imgui.SelectableFlags_.span_all_columns)
                ui.mark(f"library_row_{i}")
                if clicked:
                    if state.select(i):
                        state.results.view_mode = "clip"
                    ui.library_seen = i
                if scroll_to is not None and i == listed[scroll_to]:
                    imgui.set_scroll_here_y(0.5)
                if imgui.is_item_hovered():
                    imgui.set_tooltip(f"{state.library.entry_name(i)}\n{shown(e.path)}")
                imgui.table_next_column()
                imgui.text(duration(e.frames, e.frame_time))
                imgui.table_next_column()
                imgui.text(str(e.frames))
                if e.first_frame and imgui.is_item_hovered():
                    imgui.set_tooltip(f"{e.frames} frames in the file, 0..{e.frames - 1}; frame 0 is the "
                                      "converter's T-pose, shown but never retrieved")
                imgui.table_next_column()
                imgui.text(f"{1 / e.frame_time:.0f}" if e.frame_time else "?")
                imgui.table_next_column()
                imgui.text(state.library.entry_label(i) or "")
                if imgui.is_item_hovered() and state.library.entry_label(i):
                    imgui.set_tooltip(state.library.entry_label(i))
        imgui.end_table()
        if not listed and state.library.filter_text.strip():
            imgui.text_disabled(f"No motion's name or label contains '{state.library.filter_text.strip()}'.")
        elif not idx.entries:
            imgui.text_wrapped("No BVH files in this folder. Open another one (File > Open folder, or drop a "
                               "folder on the window).")
    elif idx is None and not state.library.indexing:
        imgui.text_wrapped("Open a folder of BVH files (File > Open folder, or start the browser with DATA_DIR).")
    if errors:
        imgui.text_colored(imgui.ImVec4(*ERROR_COLOR), f"{len(errors)} file(s) failed to load:")
        imgui.begin_child("errors", imgui.ImVec2(0, 0))
        for path, msg in errors:  # the whole reason, wrapped; hover: the file's full path too
            imgui.text_colored(imgui.ImVec4(*ERROR_COLOR), shown(Path(path).name))
            if imgui.is_item_hovered():
                imgui.set_tooltip(f"{shown(path)}\n{shown(msg)}")
            imgui.indent()
            imgui.text_wrapped(shown(msg))
            imgui.unindent()
        imgui.end_child()
    imgui.end()


def _label_width(ui, state) -> float:
    """Pixels of the widest label (and the header), at most 9 em; computed once per index and font."""
    key = (id(state.library.index), len(state.library.labels), imgui.get_font_size())
    if ui.cache.get("label_width", (None,))[0] != key:
        labels = {state.library.entry_label(i) or "" for i in range(len(state.library.index.entries))}
        w = max([imgui.calc_text_size(t).x for t in labels | {"label"}])
        ui.cache["label_width"] = (key, min(w, 9 * imgui.get_font_size()))
    return ui.cache["label_width"][1]

