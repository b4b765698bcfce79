"""``printable(name)``: any name or message safe to print on one line (no dependencies, so the
error type and the file helpers can both use it)."""

from __future__ import annotations

import os
import unicodedata


def printable(text) -> str:
    """``text`` (str, bytes or path) safe to print on one line of any UTF-8 stream.

    Undecodable bytes (file names arrive as surrogate escapes) become ``\\xNN``; control characters,
    line and paragraph separators become ``\\n``, ``\\t``, ``\\xNN`` or ``\\uNNNN``. Printable text,
    backslashes included, is unchanged, so ``printable(printable(s)) == printable(s)``.
    """
    if isinstance(text, (bytes, bytearray)):
        text = text.decode("utf-8", "surrogateescape")
    text = os.fspath(text) if isinstance(text, os.PathLike) else str(text)
    if text.isprintable():  # the common case, at C speed
        return text
    out = []
    for ch in text:
        code = ord(ch)
        if 0xDC80 <= code <= 0xDCFF:  # surrogateescape of a raw byte
            out.append(f"\\x{code - 0xDC00:02x}")
        elif ch.isprintable() or ch == " ":
            out.append(ch)
        elif ch in "\n\r\t":
            out.append({"\n": "\\n", "\r": "\\r", "\t": "\\t"}[ch])
        elif code < 0x100:
            out.append(f"\\x{code:02x}")
        elif unicodedata.category(ch) in ("Zs",):  # odd spaces stay spaces
            out.append(ch)
        else:
            out.append(f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")
    return "".join(out)
