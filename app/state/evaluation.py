"""The evaluation part: precision, recall and F1 of the results against the query clip's label, and the
delta sweep. It reads labels from the library and the result from the results part, and writes to the
shared message log; the caller passes the query clip (testable alone: tests/test_app_parts.py)."""

from __future__ import annotations

import numpy as np

from app.state.library import Library
from app.state.messages import MessageLog, describe
from app.state.results import Results
from mocapsphere_core import evaluate as ev


def prf(retrieved: set[str], relevant: set[str]) -> tuple[float, float, float]:
    """Precision, recall and F1 of a retrieved set of files against the relevant ones."""
    tp = len(retrieved & relevant)
    precision = tp / len(retrieved) if retrieved else 0.0
    recall = tp / len(relevant) if relevant else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return precision, recall, f1


class Evaluation:
    """``pr_curve``: the last run's sweep (``delta``, ``precision``, ``recall``, ``f1`` arrays) or ``None``."""

    def __init__(self, library: Library, results: Results, messages: MessageLog):
        self.library = library
        self.results = results
        self.messages = messages
        self.pr_curve: dict[str, np.ndarray] | None = None

    def query_label(self, query_entry: int | None) -> str | None:
        return None if query_entry is None or self.library.index is None else self.library.entry_label(query_entry)

    def relevant_files(self, query_entry: int | None) -> set[str]:
        lab = self.query_label(query_entry)
        if lab is None:
            return set()
        lib = self.library
        return {e.path for i, e in enumerate(lib.entries()) if lib.entry_label(i) == lab}

    def _retrieved(self, rows) -> set[str]:
        return {self.library.entry_path(r.entry) for r in rows if r.entry >= 0}

    def scores(self, query_entry: int | None) -> tuple[float, float, float] | None:
        """(precision, recall, F1) of the rows shown against the query clip's label (None: no label, no run)."""
        rel = self.relevant_files(query_entry)
        if not rel or self.results.result is None:
            return None
        return prf(self._retrieved(self.results.rows), rel)

    def sweep(self, query_entry: int | None, method: str) -> None:
        """The precision-recall sweep of the result shown (``pr_curve``): the core's own sweep (one
        ``match_kinds`` pass per delta); a result without ``match_kinds`` (the ``--ray`` engine's)
        is swept through its rows at 40 deltas."""
        self.pr_curve = None
        result, label = self.results.result, self.query_label(query_entry)
        rel = self.relevant_files(query_entry)
        if label is None or not rel or result is None:
            return
        if hasattr(result, "match_kinds"):
            lib = self.library
            labels = {e.path: lab for i, e in enumerate(lib.entries()) if (lab := lib.entry_label(i))}
            try:
                rows = ev.sweep_delta(result, labels, label, ev.default_deltas(result))
            except Exception as exc:  # noqa: BLE001 - a method's sweep bug is a warning, the results stay
                self.messages.warn(f"delta sweep: {describe(exc)}")
                return
            self.pr_curve = {k: np.asarray(rows[k]) for k in ("delta", "precision", "recall", "f1")}
            return
        deltas = np.linspace(0.05, 2.0, 40)
        scores = np.array([prf(self._retrieved(self.results.rows_at(float(d), method)), rel) for d in deltas])
        self.pr_curve = {"delta": deltas, "precision": scores[:, 0], "recall": scores[:, 1], "f1": scores[:, 2]}
