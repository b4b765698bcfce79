"""Evaluation of one query against the query clip's label: precision, recall, F1 and the delta sweep."""

from __future__ import annotations

import numpy as np

from app.state.messages import describe


def prf(retrieved: set[str], relevant: set[str]) -> tuple[float, float, float]:
    """Precision, recall and F1 of a retrieved set of files against the relevant ones."""
    tp = len(retrieved & relevant)
    precision = tp / len(retrieved) if retrieved else 0.0
    recall = tp / len(relevant) if relevant else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return precision, recall, f1


class EvaluationActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``pr_curve``."""

    def query_label(self) -> str | None:
        return None if self.query_entry is None or self.index is None else self.entry_label(self.query_entry)

    def relevant_files(self) -> set[str]:
        lab = self.query_label()
        if lab is None:
            return set()
        return {e.path for i, e in enumerate(self.index.entries) if self.entry_label(i) == lab}

    def evaluation(self) -> tuple[float, float, float] | None:
        """(precision, recall, F1) of the current results against the query clip's label."""
        rel = self.relevant_files()
        if not rel or self.result is None:
            return None
        return prf({self.index.entries[r.entry].path for r in self.rows if r.entry >= 0}, rel)

    def _compute_pr_curve(self) -> None:
        rel = self.relevant_files()
        if not rel or self.result is None:
            self.pr_curve = None
            return
        if hasattr(self.result, "match_kinds"):  # the real core: its own sweep, one pass per delta
            try:
                from mocapsphere_core import evaluate as ev

                labels = {e.path: self.entry_label(i) for i, e in enumerate(self.index.entries)
                          if self.entry_label(i)}
                rows = ev.sweep_delta(self.result, labels, self.query_label(), ev.default_deltas(self.result))
                self.pr_curve = {k: np.asarray(rows[k]) for k in ("delta", "precision", "recall", "f1")}
                return
            except Exception as exc:  # noqa: BLE001 - a method's sweep bug is a warning, the results stay
                self.warn(f"delta sweep: {describe(exc)}")
        deltas = np.linspace(0.05, 2.0, 40)
        ps, rs, fs = [], [], []
        for d in deltas:
            rows = self.rows_at(float(d))
            p, r, f = prf({self.index.entries[x.entry].path for x in rows if x.entry >= 0}, rel)
            ps.append(p), rs.append(r), fs.append(f)
        self.pr_curve = {"delta": deltas, "precision": np.array(ps), "recall": np.array(rs), "f1": np.array(fs)}
