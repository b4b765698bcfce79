"""One validation path for every query the browser applies (``--query``, File > Load, drag and drop,
the autosave): the core's own schema check (``Query.from_dict``) and frame check (``Query.check_frames``),
so the browser accepts exactly what ``mocapsphere query`` accepts, and nothing is applied before all of
it has been checked."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

from mocapsphere_core.errors import MocapError
from mocapsphere_core.query import Query

MAX_JSON_BYTES = 16 * 1024 * 1024  # a query or autosave is a few kB; this never reads /dev/zero whole


def read_json(path: str | Path, *, limit: int = MAX_JSON_BYTES):
    """JSON from a regular file of at most ``limit`` bytes; every problem is a MocapError. Opened without
    blocking and checked on the open handle, so a FIFO or device in its place can never hang the browser."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise MocapError(f"cannot read: {exc.strerror or exc}", path=path) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise MocapError("not a regular file (a folder, FIFO or device)", path=path)
        if st.st_size > limit:
            raise MocapError(f"{st.st_size} bytes is more than such a file can be ({limit} bytes)", path=path)
        with os.fdopen(fd, "rb") as fh:
            fd = -1
            raw = fh.read(limit + 1)
        return json.loads(raw.decode("utf-8"))
    except MocapError:
        raise
    except (OSError, UnicodeDecodeError) as exc:
        raise MocapError(f"cannot read: {exc.__class__.__name__}: {exc}".replace("\n", " "), path=path) from None
    except json.JSONDecodeError as exc:
        raise MocapError(f"malformed JSON: {exc.msg} (column {exc.colno})", path=path, line=exc.lineno) from None
    except RecursionError:
        raise MocapError("JSON nested too deeply", path=path) from None
    finally:
        if fd >= 0:
            os.close(fd)


def read_json_object(path: str | Path, *, limit: int = MAX_JSON_BYTES) -> dict:
    """A JSON object (see :func:`read_json`)."""
    data = read_json(path, limit=limit)
    if not isinstance(data, dict):
        raise MocapError(f"a JSON object expected, got {type(data).__name__}", path=path)
    return data


def checked_query(d: dict, source: str | Path | None) -> Query:
    """``d`` checked against the core's query schema (a :class:`Query`; frames not yet against a clip)."""
    return Query.from_dict(d, source=source)
