"""The leave-one-out queries of a real set, each answered with and without the verified method's
window checks (``methods/window_checks.py``): what the checks drop, measured on the same stage 1."""

from __future__ import annotations

from mocapsphere_core.evaluate import label_of, loo_query
from mocapsphere_core.query import run_query


def with_and_without_checks(index, labels, keep):
    """Yield ``(label, {True: labels of the matches, False: the same query's labels without checks})``
    for every indexed file whose label passes ``keep(label)``."""
    for e in index.entries:
        lab = label_of(e.path, labels)
        if not keep(lab):
            continue
        q, feats = loo_query(index, index.find(e.path), "verified")
        result = run_query(index, q, clip_features=feats)
        found = {True: [label_of(m.file, labels) for m in result.at_delta()]}
        result.checks, result._found = (), (None, None)  # the same result, its search cache dropped
        found[False] = [label_of(m.file, labels) for m in result.at_delta()]
        yield lab, found
