"""Evaluation and messages: precision/recall/F1 against the query clip's label, the precision-recall
curve over delta (ImPlot) with the current delta as a draggable line, and the message log."""

from __future__ import annotations

import time

import numpy as np
from imgui_bundle import imgui, implot

from app.panels.common import ERROR_COLOR, WARN_COLOR

_fitted_curve: int | None = None  # id() of the curve the "over delta" plot was last fitted to


def draw(ui, state) -> None:
    if not ui.begin("Evaluation"):
        imgui.end()
        return
    if imgui.begin_tab_bar("evtabs"):
        if imgui.begin_tab_item("Evaluation")[0]:
            _evaluation(state)
            imgui.end_tab_item()
        errs = sum(m.level == "error" for m in state.messages)
        if imgui.begin_tab_item(f"Messages ({errs} errors)###msgs")[0]:
            _messages(state)
            imgui.end_tab_item()
        imgui.end_tab_bar()
    imgui.end()


def _evaluation(state) -> None:
    lab = state.evaluation.query_label(state.session.query_entry)
    if lab is None and state.session.query_entry is None and state.playback.selected is not None:
        lab = state.library.entry_label(state.playback.selected)
        if lab is not None:
            imgui.text_wrapped(f"label '{lab}': mark key poses and run the query to see its precision and recall.")
            return
    if lab is None:
        imgui.text_wrapped("Precision and recall appear when the query clip has a label (labels.csv).")
        return
    ev = state.scores()
    if ev is None:
        imgui.text(f"query label: {lab}. Run the query to evaluate it.")
        return
    p, r, f = ev
    at = (f"radius x{state.session.threshold_value():.2f} (mean radius {state.session.delta:.3f})"
          if state.session.threshold_kind() == "scale" else f"delta {state.session.delta:.3f}")
    imgui.text_wrapped(f"query label '{lab}' at {at}:")
    imgui.text(f"precision {p:.2f}   recall {r:.2f}   F1 {f:.2f}")
    curve = state.evaluation.pr_curve
    if curve is None:
        if state.evaluation.sweeping:
            imgui.text_disabled("sweeping over delta...")
        return
    avail = imgui.get_content_region_avail()
    size = imgui.ImVec2(avail.x / 2 - 4, max(avail.y, 120))
    global _fitted_curve
    new_curve, _fitted_curve = id(curve) != _fitted_curve, id(curve)
    if implot.begin_plot("over delta", size):
        implot.setup_axes("delta", "", implot.AxisFlags_.auto_fit, implot.AxisFlags_.lock)
        implot.setup_legend(implot.Location_.south_east)
        implot.setup_axis_limits(implot.ImAxis_.y1, 0, 1.05)
        d = np.ascontiguousarray(curve["delta"], np.float64)
        if new_curve and len(d):  # auto_fit fits to the data a frame late: a new curve's first frame
            # showed the default 0..1 (a headless screenshot right after a background sweep landed)
            implot.setup_axis_limits(implot.ImAxis_.x1, float(d.min()), float(d.max()), implot.Cond_.always)
        for name in ("precision", "recall", "f1"):
            implot.plot_line(name, d, np.ascontiguousarray(curve[name], np.float64))
        changed, x, *_ = implot.drag_line_x(0, state.session.delta, imgui.ImVec4(1, 1, 1, 0.9), 2)
        if changed:
            state.set_delta(max(0.01, x))
        implot.end_plot()
    imgui.same_line()
    if implot.begin_plot("precision-recall", size, implot.Flags_.no_legend):
        implot.setup_axes("recall", "precision", implot.AxisFlags_.lock, implot.AxisFlags_.lock)
        implot.setup_axes_limits(0, 1.05, 0, 1.05)
        implot.plot_line("PR", np.ascontiguousarray(curve["recall"], np.float64),
                         np.ascontiguousarray(curve["precision"], np.float64))
        spec = implot.Spec()
        spec.marker = implot.Marker_.circle
        spec.marker_size = 5
        implot.plot_scatter("current delta", np.array([r], np.float64), np.array([p], np.float64), spec)
        implot.plot_text(f"delta {state.session.delta:.2f}", r, p, imgui.ImVec2(-38 if r > 0.6 else 38, -10))
        implot.end_plot()


def _messages(state) -> None:
    if imgui.small_button("clear"):
        state.messages.clear()
    imgui.begin_child("log")
    for m in reversed(state.messages[-200:]):
        col = ERROR_COLOR if m.level == "error" else WARN_COLOR if m.level == "warning" else (0.8, 0.8, 0.8, 1)
        imgui.text_colored(imgui.ImVec4(*col), time.strftime("%H:%M:%S", time.localtime(m.time)))
        imgui.same_line()
        imgui.text_wrapped(m.text)
    imgui.end_child()
