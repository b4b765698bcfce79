"""Text as the UI shows it: file names whose bytes are not UTF-8 (Python keeps them as lone surrogates,
which ImGui's bindings refuse with ``TypeError``) and control characters (a newline in a name would
fake extra lines) are written as visible escapes. Paths themselves stay raw for opening files."""

from __future__ import annotations

import re

_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def shown(text) -> str:
    """``text`` safe to draw: undecodable bytes as ``\\xNN``, control characters as ``\\n``, ``\\x1b``..."""
    s = str(text)
    try:
        s.encode("utf-8")
    except UnicodeEncodeError:
        try:  # bytes a file name carried through os.fsdecode
            s = s.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
        except UnicodeEncodeError:  # any other lone surrogate
            s = s.encode("utf-8", "backslashreplace").decode("utf-8")
    if _CONTROL.search(s):
        s = _CONTROL.sub(lambda m: repr(m.group())[1:-1], s)
    return s
