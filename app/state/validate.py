"""One validation path for every query the browser applies (``--query``, File > Load, drag and drop,
the autosave): the core's own schema check (``Query.from_dict``) and frame check (``Query.check_frames``),
so the browser accepts exactly what ``mocapsphere query`` accepts, and nothing is applied before all of
it has been checked."""

from __future__ import annotations

from pathlib import Path

from mocapsphere_core.errors import MocapError
from mocapsphere_core.query import Query
from mocapsphere_core.safe_io import load_json

MAX_JSON_BYTES = 16 * 1024 * 1024  # a query or autosave is a few kB; this never reads /dev/zero whole


def read_json(path: str | Path, *, limit: int = MAX_JSON_BYTES):
    """JSON from a regular file of at most ``limit`` bytes, through the core's one way of opening user
    files (:func:`mocapsphere_core.safe_io.load_json`: no blocking on a FIFO or device, depth and size
    capped); every problem is a MocapError."""
    return load_json(path, "query file", limit)


def read_json_object(path: str | Path, *, limit: int = MAX_JSON_BYTES) -> dict:
    """A JSON object (see :func:`read_json`)."""
    data = read_json(path, limit=limit)
    if not isinstance(data, dict):
        raise MocapError(f"a JSON object expected, got {type(data).__name__}", path=path)
    return data


def checked_query(d: dict, source: str | Path | None) -> Query:
    """``d`` checked against the core's query schema (a :class:`Query`; frames not yet against a clip)."""
    return Query.from_dict(d, source=source)
