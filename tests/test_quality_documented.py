"""The retrieval quality the README and docs/quality.md state is what the code gives, on the real data.

A change to a rule or a parameter of the default method that moves a documented figure fails here, so
the tables are re-measured and a trade-off (a gain on the leave-one-out sets against a loss on a
hand-marked example, as the standing radius scale of the fifth pass was) is seen before it ships.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from mocapsphere_core.evaluate import clip_label, evaluate_query, leave_one_out
from mocapsphere_core.methods import DEFAULT_METHOD
from mocapsphere_core.query import Query, run_query

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: docs/quality.md, "Summary": the default method at its automatic setting, mean over classes of F1
#: and of average precision.
LOO = {"cmu": (0.809, 0.892), "bandai1": (0.699, 0.783), "bandai2": (0.837, 0.874)}

#: README, "Retrieval quality on the shared data": the hand-marked examples with ``method`` and
#: ``delta`` removed (the default method at its automatic setting), F1 over files.
EXAMPLE_F1 = {
    ("cmu", "walk"): 0.837, ("cmu", "run"): 1.000, ("cmu", "jump"): 1.000,
    ("bandai", "walk"): 0.949, ("bandai", "walk-back"): 0.846, ("bandai", "bow"): 0.750,
    ("bandai", "guide"): 0.625, ("bandai", "run"): 0.629, ("bandai", "dash"): 0.400,
    ("bandai", "bye"): 0.333,
}


def class_means(records, key):
    """Mean over classes of the per-class mean of ``key`` (the tables' "mean over classes")."""
    by = {}
    for r in records:
        by.setdefault(r["label"], []).append(r[key])
    return float(np.mean([np.mean(v) for v in by.values()]))


@pytest.mark.parametrize("name", sorted(LOO))
def test_leave_one_out_of_the_default_is_the_documented_one(request, name):
    index, labels = request.getfixturevalue(name)
    records = leave_one_out(index, labels, methods=[DEFAULT_METHOD])
    f1, ap = LOO[name]
    assert class_means(records, "default_auto") == pytest.approx(f1, abs=6e-4)
    assert class_means(records, "default_ap") == pytest.approx(ap, abs=6e-4)


@pytest.mark.parametrize("folder", ["cmu", "bandai"])
def test_hand_marked_examples_under_the_default_are_the_documented_ones(request, folder):
    index, labels = request.getfixturevalue("cmu" if folder == "cmu" else "bandai1")
    got = {}
    for path in sorted((EXAMPLES / folder).glob("*.json")):
        d = json.loads(path.read_text())
        d.pop("method", None)
        d.pop("delta", None)
        result = run_query(index, Query.from_dict(d, source=path))
        assert result.method == DEFAULT_METHOD
        got[(folder, path.stem)] = round(evaluate_query(result, labels, clip_label(result, labels))["f1"], 3)
    want = {k: v for k, v in EXAMPLE_F1.items() if k[0] == folder}
    assert got == want
