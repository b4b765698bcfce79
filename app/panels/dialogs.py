"""File dialogs: the desktop's own (imgui-bundle's ``portable_file_dialogs``: zenity, kdialog, ...) when
one is installed, else a typed path prompt with Tab completion (as under Xvfb in tests).

Native dialogs run in their own process; :meth:`Dialogs.draw` polls the open one once per frame, so the
UI keeps drawing while it is up. ``MOCAPSPHERE_DIALOGS=typed`` forces the prompt.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any, Callable

from imgui_bundle import imgui

from app.state.text import shown

DIALOG_TOOLS = ("zenity", "kdialog", "qarma", "matedialog")  # what portable_file_dialogs runs on Linux


def native_available() -> bool:
    if os.environ.get("MOCAPSPHERE_DIALOGS", "").lower() == "typed":
        return False
    return any(shutil.which(t) for t in DIALOG_TOOLS)


def complete_path(text: str) -> str:
    """Tab completion of a typed path: the longest common continuation of what matches (a folder gets
    its ``/``); ``text`` unchanged when nothing matches."""
    p = Path(text).expanduser()
    folder, stem = (p, "") if text.endswith(os.sep) else (p.parent, p.name)
    try:
        hidden = stem.startswith(".")  # dot files only when asked for
        names = sorted(n for n in os.listdir(folder) if n.startswith(stem) and (hidden or not n.startswith(".")))
    except OSError:
        return text
    if not names:
        return text
    common = os.path.commonprefix(names)
    head = text[: len(text) - len(stem)] if stem else text
    out = head + common
    if len(names) == 1 and (folder / common).is_dir():
        out += os.sep
    return out


def _complete(data: imgui.InputTextCallbackData) -> int:
    if data.event_flag == imgui.InputTextFlags_.callback_completion:
        new = complete_path(str(data.buf))  # a str at run time (the stub says int)
        if new != data.buf:
            data.delete_chars(0, data.buf_text_len)
            data.insert_chars(0, new)
    return 0


class Dialogs:
    """Open folder / open file / save file; each calls ``action(path)`` once the user chose a path."""

    def __init__(self, native: bool | None = None):
        self.native = native_available() if native is None else native
        self._open: tuple[Any, Callable[[str], object]] | None = None  # (native dialog object, action)
        self.prompt_state: tuple[str, str, Callable[[str], object]] | None = None  # (title, text, action)
        self._prompt_new = False

    # -- asking ------------------------------------------------------------------------------

    def open_folder(self, title: str, default: str | Path, action: Callable[[str], object]) -> None:
        if not self._native(lambda: _pfd().select_folder(title, str(default)), action):
            self.prompt(title, str(default), action)

    def open_file(self, title: str, default: str | Path, filters: list[str], action: Callable[[str], object]) -> None:
        if not self._native(lambda: _pfd().open_file(title, str(default), filters), action):
            self.prompt(title, str(default), action)

    def save_file(self, title: str, default: str | Path, filters: list[str], action: Callable[[str], object]) -> None:
        if not self._native(lambda: _pfd().save_file(title, str(default), filters), action):
            self.prompt(title, str(default), action)

    def prompt(self, title: str, default: str, action: Callable[[str], object]) -> None:
        """The typed path prompt (Tab completes, Enter confirms, Escape cancels)."""
        self.prompt_state = (title, default, action)
        self._prompt_new = True

    def _native(self, make, action) -> bool:
        if not self.native:
            return False
        try:
            self._open = (make(), action)
            return True
        except Exception:  # noqa: BLE001 - the dialog tool failed to start: fall back to the prompt
            self.native = False
            return False

    @property
    def busy(self) -> bool:
        return self._open is not None or self.prompt_state is not None

    # -- per frame ---------------------------------------------------------------------------

    def draw(self) -> None:
        if self._open is not None:
            dlg, action = self._open
            if dlg.ready(0):
                self._open = None
                res = dlg.result()
                path = res[0] if isinstance(res, list) and res else res if isinstance(res, str) else ""
                if path:
                    action(path)
        if self.prompt_state is not None:
            self._draw_prompt(self.prompt_state)

    def _draw_prompt(self, prompt: tuple[str, str, Callable[[str], object]]) -> None:
        title, value, action = prompt
        if self._prompt_new:
            imgui.open_popup(title)
            self._prompt_new = False
        em = imgui.get_font_size()
        imgui.set_next_window_size(imgui.ImVec2(40 * em, 0))
        if imgui.begin_popup_modal(title, None, imgui.WindowFlags_.always_auto_resize)[0]:
            imgui.text("Path (Tab completes):")
            imgui.set_next_item_width(-1)
            if imgui.is_window_appearing():
                imgui.set_keyboard_focus_here()
            flags = imgui.InputTextFlags_.enter_returns_true | imgui.InputTextFlags_.callback_completion
            entered, value = imgui.input_text("##path", value, flags, _complete)
            self.prompt_state = (title, value, action)
            p = Path(value).expanduser()
            if value and not p.parent.is_dir():
                imgui.text_disabled(f"no folder {shown(p.parent)}")
            if imgui.button("OK", imgui.ImVec2(8 * em, 0)) or entered:
                self.prompt_state = None
                imgui.close_current_popup()
                action(value)
            imgui.same_line()
            if imgui.button("Cancel", imgui.ImVec2(8 * em, 0)) or imgui.is_key_pressed(imgui.Key.escape):
                self.prompt_state = None
                imgui.close_current_popup()
            imgui.end_popup()
        elif self.prompt_state is not None and not imgui.is_popup_open(title):
            self.prompt_state = None  # closed from outside


def _pfd():
    from imgui_bundle import portable_file_dialogs

    return portable_file_dialogs
