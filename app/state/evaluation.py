"""The evaluation part: precision, recall and F1 of the results against the query clip's label, and the
delta sweep. It reads labels from the library and the result from the results part, and writes to the
shared message log; the caller passes the query clip (testable alone: tests/test_app_parts.py)."""

from __future__ import annotations

import numpy as np

from app.state.background import Task
from app.state.library import Library
from app.state.messages import MessageLog, describe
from app.state.results import Results
from mocapsphere_core import evaluate as ev
from mocapsphere_core.methods import CoverResult


def prf(retrieved: set[str], relevant: set[str]) -> tuple[float, float, float]:
    """Precision, recall and F1 of a retrieved set of files against the relevant ones."""
    tp = len(retrieved & relevant)
    precision = tp / len(retrieved) if retrieved else 0.0
    recall = tp / len(relevant) if relevant else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return precision, recall, f1


#: A library of more frames than this sweeps over delta in the background, on a result of its own: at
#: 4M frames the 78-delta sweep of a walk query verified 5,952 of 7,840 motions and held the UI thread
#: 0.9-1.1 s after every query (CMU's 96k frames: a few ms, kept inline).
BACKGROUND_SWEEP_FRAMES = 1_000_000


class Evaluation:
    """``pr_curve``: the last run's sweep (``delta``, ``precision``, ``recall``, ``f1`` arrays) or ``None``;
    ``sweeping``: a sweep is running in the background (:data:`BACKGROUND_SWEEP_FRAMES`). Setting
    ``pr_curve`` (a new query, an edit, an undo) discards a sweep still running: only the sweep of the
    result shown ever lands."""

    def __init__(self, library: Library, results: Results, messages: MessageLog):
        self.library = library
        self.results = results
        self.messages = messages
        self._pr_curve: dict[str, np.ndarray] | None = None
        self._generation = 0  # bumped by every pr_curve assignment; a background sweep carries its own
        self._task: Task | None = None  # the background sweep of generation _task_generation
        self._task_generation = 0
        self.sweeping = False

    @property
    def pr_curve(self) -> dict[str, np.ndarray] | None:
        return self._pr_curve

    @pr_curve.setter
    def pr_curve(self, value: dict[str, np.ndarray] | None) -> None:
        self._generation += 1
        self.sweeping = False
        self._pr_curve = value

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

    def _sweep_in_background(self, twin, labels: dict, label: str, deltas) -> None:
        def work() -> dict[str, np.ndarray]:
            rows = ev.sweep_delta(twin, labels, label, deltas)
            return {k: np.asarray(rows[k]) for k in ("delta", "precision", "recall", "f1")}

        self.sweeping = True
        self._task, self._task_generation = Task(work, name="pr-sweep"), self._generation

    def poll(self) -> None:
        """Take a finished background sweep (once per frame): its curve if it is still the result
        shown's, else nothing."""
        task = self._task
        if task is None or not task.done.is_set():
            return
        self._task = None
        if self._task_generation != self._generation:
            return  # the query, its poses or the method changed while it ran
        self.sweeping = False
        if task.error is not None:  # a method's sweep bug is a warning, the results stay
            self.messages.warn(f"delta sweep: {describe(task.error)}")
        else:
            self._pr_curve = task.value

    def wait(self, timeout: float) -> None:
        """Wait up to ``timeout`` seconds for a background sweep, then :meth:`poll` (an action that reads
        the curve, Suggest delta, gets the same answer however soon it is asked)."""
        if self._task is not None:
            self._task.wait(timeout)
        self.poll()

    def scores(self, query_entry: int | None) -> tuple[float, float, float] | None:
        """(precision, recall, F1) of the rows shown against the query clip's label (None: no label, no run)."""
        rel = self.relevant_files(query_entry)
        if not rel or self.results.result is None:
            return None
        return prf(self._retrieved(self.results.rows), rel)

    def sweep(self, query_entry: int | None, method: str) -> None:
        """The precision-recall sweep of the result shown (``pr_curve``): the core's own sweep (one
        ``match_kinds`` pass per delta); a result without ``match_kinds`` (the ``--ray`` engine's)
        is swept through its rows at 40 deltas. On a library of more than :data:`BACKGROUND_SWEEP_FRAMES`
        frames the sweep runs on a thread over the shown result's ``twin()``, taken here on the UI
        thread (the same per-row arrays, its own per-delta caches: a result caches what each delta
        verifies, so two threads never share one), and ``pr_curve`` is set by :meth:`poll` when it is
        done."""
        self.pr_curve = None
        result, label = self.results.result, self.query_label(query_entry)
        rel = self.relevant_files(query_entry)
        if label is None or not rel or result is None:
            return
        if isinstance(result, CoverResult):  # the core's (the --ray engine's has no per-delta pass)
            lib = self.library
            labels = {e.path: lab for i, e in enumerate(lib.entries()) if (lab := lib.entry_label(i))}
            if lib.index is not None and lib.index.total_frames > BACKGROUND_SWEEP_FRAMES:
                self._sweep_in_background(result.twin(), labels, label, ev.default_deltas(result))
                return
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
