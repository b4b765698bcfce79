"""The exact merge of per-shard query results into the one-process JSON result.

Why it is exact: a result's rank key (match kind, score, file) is a property of one motion alone,
computed from that motion's own rows, so each shard's list is the one-process list restricted to
the shard's motions, and a k-way merge by the same key (``heapq.merge``) restores the one-process
order. The key uses the unrounded score (two scores equal after rounding to 6 places keep their
order), and ties fall to the file path as in one process.
"""

from __future__ import annotations

import heapq
from operator import itemgetter

from ..errors import MocapError


def rank_key(method: str, match) -> tuple:
    """The ranking key of one ``query.Match`` under ``method``, as the one-process sort uses it."""
    from ..query import SIMILAR

    if method == "paper":
        return (match.match != SIMILAR, -match.score, match.file)
    return (-match.score, match.file)


def ranked_rows(result, method: str, delta=None) -> tuple[dict, list[tuple[tuple, dict]]]:
    """One shard's answer: the JSON fields other than ``results`` and ``[(rank key, result row)]``.

    Rows are exactly those of ``result.to_json(delta)`` (same rounding), keys from the unrounded
    matches of ``result.at_delta(delta)``.
    """
    doc = result.to_json(delta)
    rows = doc.pop("results")
    matches = result.at_delta(delta)
    if [m.file for m in matches] != [r["file"] for r in rows]:
        raise MocapError("a shard's ranked matches and JSON rows disagree")
    return doc, [(rank_key(method, m), r) for m, r in zip(matches, rows)]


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
