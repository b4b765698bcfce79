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


def tally_with_and_without_checks(index, labels, keep, wrong):
    """``(wrong, own)``, each ``{True: n, False: n}`` (with / without the checks): over the queries of
    :func:`with_and_without_checks`, the matches whose label ``m`` has ``wrong(query label, m)``, and
    those with the query's own label."""
    bad, own = {True: 0, False: 0}, {True: 0, False: 0}
    for lab, found in with_and_without_checks(index, labels, keep):
        for checked in (True, False):
            bad[checked] += sum(bool(wrong(lab, m)) for m in found[checked])
            own[checked] += found[checked].count(lab)
    return bad, own
