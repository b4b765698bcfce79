"""One query on one shard, and the exact merge of the shards' answers into the one-process JSON.

Why it is exact: a result's rank key (the method's ``sort_keys``: kind, unrounded score, file) is a
property of one motion alone, computed from that motion's rows and the query, so each shard's list
is the one-process list restricted to the shard's motions, and a k-way merge by the same key
(``heapq.merge``) restores the one-process order; ties fall to the file path as in one process.

The query clip: a method reads the clip's own frame arrays, frame time and first frame
(``methods.base.QueryClip``); in one process they are the index's rows when the clip is an indexed
file. A shard may not hold the clip, so the driver takes them once from the shard that does (or
from the file, as one process would) and ships them to every shard (:class:`ShippedClip`).
Nothing here imports Ray.
"""

from __future__ import annotations

import heapq
from operator import itemgetter

import numpy as np

from ..errors import MocapError
from ..methods import QueryClip, get_method


def clip_payload(index, query) -> dict:
    """What :class:`ShippedClip` needs, as one process's ``QueryClip(index, query)`` sees it:
    ``{"arrays": {name: (frames, k)}, "frame_time", "first_frame"}``."""
    clip = QueryClip(index, query)
    return {"arrays": {name: np.ascontiguousarray(clip.array(name)) for name in index.array_names},
            "frame_time": clip.frame_time, "first_frame": clip.first_frame}


class ShippedClip(QueryClip):
    """A query clip whose arrays, frame time and first frame were taken elsewhere (the shard holding
    the clip, or the clip file) and shipped here."""

    def __init__(self, index, query, payload: dict):
        super().__init__(index, query)
        self._payload = payload

    @property
    def features(self) -> np.ndarray:
        return self.array("features")

    def array(self, name: str) -> np.ndarray:
        arrays = self._payload["arrays"]
        if name not in arrays:
            raise MocapError(f"the query clip has no frame array {name!r}", self.query.source)
        return arrays[name]

    @property
    def frame_time(self) -> float:
        return float(self._payload["frame_time"])

    @property
    def first_frame(self) -> int:
        return int(self._payload["first_frame"])


def run_on_shard(index, query, payload: dict):
    """``query`` (checked) over one shard with the shipped clip: the method's result object."""
    return get_method(query.method, source=query.source).run(index, query, ShippedClip(index, query, payload))


def ranked_rows(result, delta=None) -> tuple[dict, list[tuple[tuple, dict]]]:
    """One shard's answer at ``delta``: the JSON fields other than ``results``, and
    ``[(rank key, result row)]`` in rank order (rows as ``result.to_json`` writes them, keys the
    method's ``sort_keys`` of the unrounded matches)."""
    delta = result._delta(delta)
    header = {"delta": delta, **result.json_extra(delta)}
    matches = result.at_delta(delta)
    return header, [(key, result.json_row(m)) for key, m in zip(result.sort_keys(matches), matches)]


def merge_answers(answers: list[tuple[dict, list]], names: list[str]) -> dict:
    """The one-process JSON result from every shard's :func:`ranked_rows` answer (shard order free).

    Raises:
        MocapError: shards disagree on the query-wide fields (delta, radii): never merged.
    """
    if not answers:
        raise MocapError("no shards to query")
    header = answers[0][0]
    for (doc, _), name in zip(answers, names):
        if doc != header:
            raise MocapError(f"shard {name} answered for {doc}, shard {names[0]} for {header}: not merged")
    out = dict(header)
    out["results"] = [row for _, row in heapq.merge(*(rows for _, rows in answers), key=itemgetter(0))]
    return out


def clip_owner(shards, query) -> int | None:
    """The number of the shard whose entries hold the query clip, else None (a clip from elsewhere)."""
    return next((i for i, shard in enumerate(shards) if shard.find(query.clip) is not None), None)


class LocalShards:
    """The shard-by-shard query in this process, shard after shard: what the Ray engine does on its
    actors, without Ray (tests, and a check of the merge on any machine).

    Args:
        path: a sharded index folder.
    """

    def __init__(self, path):
        from .shards import load_catalogue, load_shard

        catalogue = load_catalogue(path)
        self.names = [s.name for s in catalogue.shards]
        self.shards = [load_shard(catalogue, s) for s in catalogue.shards]
        self.results = []

    def query(self, query) -> "LocalShards":
        owner = clip_owner(self.shards, query)
        payload = clip_payload(self.shards[0 if owner is None else owner], query)
        self.results = [run_on_shard(shard, query, payload) for shard in self.shards]
        return self

    def to_json(self, delta=None) -> dict:
        return merge_answers([ranked_rows(r, delta) for r in self.results], self.names)
