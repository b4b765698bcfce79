"""Keyboard shortcuts: the help text and the handler run once per frame (skipped while a text box has focus)."""

from __future__ import annotations

from imgui_bundle import imgui

from app.panels import files

SHORTCUTS = [  # (keys, what): the help window's table (F1)
    ("space", "play / pause"),
    ("left / right", "step one frame (shift: ten)"),
    ("home / end", "start / end of the query range"),
    ("[ / ]", "set the query range start / end"),
    ("shift+drag", "on the timeline: select the query range"),
    ("K", "mark the current frame as a new key pose"),
    ("E", "mark it as another example of the last pose"),
    ("enter", "run the query"),
    ("- / =", "threshold (delta or radius x) down / up by 3%"),
    ("G", "clip view / side by side"),
    ("pgup / pgdn", "previous / next page of results"),
    ("drag / wheel", "in the 3D view: orbit / zoom (right drag: pan)"),
    ("ctrl+Z", "undo the last query change (Edit menu)"),
    ("ctrl+shift+Z, ctrl+Y", "redo"),
    ("ctrl+O", "open a folder (or drop one on the window)"),
    ("ctrl+S / ctrl+L", "save / load the query"),
    ("F12", "screenshot into the output folder"),
    ("F1", "this help (again, or escape: close it)"),
    ("ctrl+Q", "quit"),
]


def handle(ui, state) -> None:
    """Apply this frame's shortcut keys to ``state`` and ``ui`` (a :class:`~app.panels.layout.BrowserUI`)."""
    io = imgui.get_io()
    if io.want_text_input:
        return
    s = state
    K = imgui.Key
    pressed = imgui.is_key_pressed
    ctrl, shift = io.key_ctrl, io.key_shift
    if pressed(K.space, False):
        s.playback.play_toggle()
    if pressed(K.left_arrow):
        s.playback.step(-10 if shift else -1)
    if pressed(K.right_arrow):
        s.playback.step(10 if shift else 1)
    if pressed(K.home, False):
        s.playback.seek(s.playback.selection[0] if s.playback.selection else 0)
    if pressed(K.end, False):
        s.playback.seek(s.playback.selection[1] if s.playback.selection else s.playback.clock.frames - 1)
    if pressed(K.left_bracket, False) and s.playback.motion is not None:
        pb = s.playback
        s.set_selection(pb.clock.frame, pb.selection[1] if pb.selection else pb.clock.frames - 1)
    if pressed(K.right_bracket, False) and s.playback.motion is not None:
        s.set_selection(s.playback.selection[0] if s.playback.selection else 0, s.playback.clock.frame)
    if ctrl and pressed(K.z, False):
        (s.redo if shift else s.undo)()
    if ctrl and pressed(K.y, False):
        s.redo()
    if pressed(K.k, False) and not ctrl:
        s.mark_new_pose()
    if pressed(K.e, False) and not ctrl and s.session.key_poses:
        s.mark_example(len(s.session.key_poses) - 1)
    if pressed(K.enter, False) or pressed(K.keypad_enter, False):
        s.run_query_soon()
    if pressed(K.minus):
        s.set_delta(s.session.delta * 0.97)
    if pressed(K.equal):
        s.set_delta(s.session.delta / 0.97)
    if pressed(K.g, False) and not ctrl:
        ui.view_mode = "grid" if ui.view_mode == "clip" else "clip"
    if pressed(K.page_down):
        s.results.page(1)
    if pressed(K.page_up):
        s.results.page(-1)
    if pressed(K.f1, False):
        ui.show_help = not ui.show_help
    if pressed(K.escape, False):  # closes the help and any open menu (a prompt handles its own)
        ui.show_help = False
        imgui.internal.close_popups_except_modals()
    if pressed(K.f12, False):
        files.screenshot(ui, s, ask=False)
    if ctrl and pressed(K.s, False):
        files.save_query(ui, s)
    if ctrl and pressed(K.l, False):
        files.load_query(ui, s)
    if ctrl and pressed(K.o, False):
        files.open_folder(ui, s)
    if ctrl and pressed(K.q, False):
        ui.quit = True
