"""Retrieval quality over FILES: precision, recall and F1 against a labels CSV, and delta sweeps.

A file is *retrieved* when its match is "similar" or "main_similar"; it is *relevant* when its label
equals the query clip's label. The query's own file counts like any other. With nothing retrieved the
precision is 0 (not undefined), with nothing relevant the recall is 0, and F1 is 0 when both are 0.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from .errors import MocapError
from .safe_io import CSV_LIMIT, printable, read_text

SWEEP_DTYPE = np.dtype([("delta", np.float64), ("precision", np.float64), ("recall", np.float64),
                        ("f1", np.float64), ("tp", np.int64), ("fp", np.int64), ("fn", np.int64)])


def read_labels(path, column: str = "label") -> dict[str, str]:
    """Read a labels CSV: ``{value of the 'file' column: value of column}``.

    CMU's file has ``file,subject,trial,description,label`` (use ``column="label"``); Bandai's has
    ``file,content,style,take`` (use ``column="content"``). Rows with an empty label are skipped.
    """
    # Through safe_io: a FIFO or device is refused without blocking, the size is capped.
    text = read_text(path, "labels", CSV_LIMIT)
    try:
        with io.StringIO(text, newline="") as fh:
            reader = csv.DictReader(fh)
            fields = reader.fieldnames or []
            for need in ("file", column):
                if need not in fields:
                    raise MocapError(f"labels CSV has no '{need}' column (columns: {', '.join(fields)})",
                                     path=path, line=1)
            labels = {}
            for row in reader:
                name, label = (row.get("file") or "").strip(), (row.get(column) or "").strip()
                if name and label:
                    labels[name] = label
    except (csv.Error, UnicodeDecodeError) as exc:
        raise MocapError(f"malformed labels CSV: {exc}", path=path)
    return labels


def label_of(file: str, labels: dict[str, str]) -> str | None:
    """The label of a data-dir-relative ``file``: by relative path, else by basename; else None."""
    posix = PurePosixPath(str(file).replace("\\", "/"))
    return labels.get(str(posix), labels.get(posix.name))


def entry_labels(result, labels: dict[str, str]) -> np.ndarray:
    """``(motions,)`` object array: each index entry's label from ``labels`` (None where it has none)."""
    return np.array([label_of(e.path, labels) for e in result.entries], dtype=object)


def clip_label(result, labels: dict[str, str]) -> str | None:
    """The label of the query's clip: by its path relative to the index's data dir (when the clip
    resolves inside it), else by its path as written in the query, else by basename; None if unknown."""
    clip = result.query.clip
    candidates = [clip]
    data_dir = result.index.data_dir
    if data_dir is not None:
        try:
            path = result.query.resolve_clip(data_dir)
            candidates.insert(0, path.resolve().relative_to(Path(data_dir).resolve()).as_posix())
        except (MocapError, ValueError):
            pass
    for c in candidates:
        lab = label_of(c, labels)
        if lab is not None:
            return lab
    return None


def _counts(retrieved: np.ndarray, relevant: np.ndarray) -> tuple[int, int, int]:
    tp = int(np.count_nonzero(retrieved & relevant))
    return tp, int(np.count_nonzero(retrieved)) - tp, int(np.count_nonzero(relevant)) - tp


def _prf(tp, fp, fn):
    """Vectorised precision, recall, F1 (0 where undefined)."""
    tp, fp, fn = (np.asarray(x, dtype=np.float64) for x in (tp, fp, fn))
    with np.errstate(invalid="ignore", divide="ignore"):
        p = np.where(tp + fp > 0, tp / np.maximum(tp + fp, 1), 0.0)
        r = np.where(tp + fn > 0, tp / np.maximum(tp + fn, 1), 0.0)
        f = np.where(p + r > 0, 2 * p * r / np.where(p + r > 0, p + r, 1), 0.0)
    return p, r, f


def evaluate_query(result, labels: dict[str, str], query_label: str, delta=None) -> dict:
    """Precision / recall / F1 over files at ``delta`` (default: the result's delta).

    Returns ``dict(precision, recall, f1, tp, fp, fn, retrieved, relevant)``; ``retrieved`` and
    ``relevant`` are sorted lists of file paths.
    """
    kinds = result.match_kinds(delta)
    relevant = entry_labels(result, labels) == query_label
    retrieved = kinds > 0
    tp, fp, fn = _counts(retrieved, relevant)
    p, r, f = _prf(tp, fp, fn)
    files = np.array(result.files, dtype=object)
    return dict(precision=float(p), recall=float(r), f1=float(f), tp=tp, fp=fp, fn=fn,
                retrieved=sorted(files[retrieved].tolist()), relevant=sorted(files[relevant].tolist()))


def sweep_delta(result, labels: dict[str, str], query_label: str, deltas) -> np.ndarray:
    """Precision / recall / F1 at each delta: a ``(len(deltas),)`` structured array of SWEEP_DTYPE
    (fields delta, precision, recall, f1, tp, fp, fn). Each delta costs one ``match_kinds`` pass."""
    deltas = np.asarray(deltas, dtype=np.float64).ravel()
    relevant = entry_labels(result, labels) == query_label
    rows = np.zeros(deltas.size, dtype=SWEEP_DTYPE)
    rows["delta"] = deltas
    for j, d in enumerate(deltas):  # loop over deltas; each pass is vectorised over the index
        rows["tp"][j], rows["fp"][j], rows["fn"][j] = _counts(result.match_kinds(float(d)) > 0, relevant)
    rows["precision"], rows["recall"], rows["f1"] = _prf(rows["tp"], rows["fp"], rows["fn"])
    return rows


#: Absolute deltas every sweep includes: unit-vector features put useful radii between about 0.05 and 3
#: (two 24-D features are at most 2 * sqrt(8) = 5.7 apart), wherever the query's own delta lies.
SWEEP_GRID = np.round(np.arange(0.05, 3.0001, 0.05), 2)


def default_deltas(result) -> np.ndarray:
    """Sorted unique deltas for a sweep: 0.1x, 0.2x, ... 3.0x the result's delta (1.0x included),
    plus the absolute grid :data:`SWEEP_GRID`, so a best delta far from the query's is still found."""
    return np.unique(np.r_[np.arange(1, 31) / 10.0 * result.delta, SWEEP_GRID])


def best_delta(rows: np.ndarray) -> np.void:
    """The sweep row with the highest F1; ties go to the smaller delta."""
    if len(rows) == 0:
        raise MocapError("a delta sweep needs at least one delta")
    order = np.lexsort((rows["delta"], -rows["f1"]))
    return rows[order[0]]


def write_sweep_csv(rows: np.ndarray, path) -> None:
    """Write a sweep as CSV with a header ``delta,precision,recall,f1,tp,fp,fn``."""
    from .safe_io import write_output

    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    assert SWEEP_DTYPE.names is not None  # a structured dtype: its field names
    w.writerow(SWEEP_DTYPE.names)
    for r in rows:
        w.writerow([f"{r['delta']:.6g}", f"{r['precision']:.6f}", f"{r['recall']:.6f}",
                    f"{r['f1']:.6f}", int(r["tp"]), int(r["fp"]), int(r["fn"])])
    write_output(path, buf.getvalue(), "sweep CSV")


def evaluation_report(name: str, stats: dict, rows: np.ndarray | None = None) -> str:
    """A short text report for the CLI: the query's numbers at its delta and the best-F1 delta."""
    lines = [f"{name}: precision {stats['precision']:.3f}  recall {stats['recall']:.3f}  f1 {stats['f1']:.3f}"
             f"  (tp {stats['tp']}, fp {stats['fp']}, fn {stats['fn']}; {len(stats['relevant'])} relevant)"]
    if rows is not None and len(rows):
        b = best_delta(rows)
        lines.append(f"  best delta {b['delta']:.4g}: precision {b['precision']:.3f}  recall {b['recall']:.3f}"
                     f"  f1 {b['f1']:.3f}")
    return "\n".join(lines)


def evaluate_query_file(index, query_path, labels: dict[str, str], *, delta=None, deltas=None,
                        sweep_csv=None) -> dict:
    """Everything ``mocapsphere eval`` needs for one query file.

    Loads and runs the query, takes the clip's label from ``labels``, scores it at ``delta`` (default: the
    query's own / default delta), sweeps ``deltas`` (default :func:`default_deltas`) and, if
    ``sweep_csv`` is given, writes the sweep there. Returns the :func:`evaluate_query` dict plus
    ``query`` (path), ``label``, ``delta``, ``sweep`` (rows), ``best`` (best row) and ``report`` (text).
    """
    from .query import load_query, run_query

    query = load_query(query_path)
    result = run_query(index, query)
    label = clip_label(result, labels)
    if label is None:
        raise MocapError(f"the query clip '{query.clip}' has no label in the labels file", path=query_path)
    used = result.delta if delta is None else float(delta)
    stats = evaluate_query(result, labels, label, used)
    rows = sweep_delta(result, labels, label, default_deltas(result) if deltas is None else deltas)
    if sweep_csv is not None:
        write_sweep_csv(rows, sweep_csv)
    name = query.name or Path(query_path).stem
    stats.update(query=str(query_path), label=label, delta=used, sweep=rows, best=best_delta(rows),
                 report=evaluation_report(printable(f"{name} [{label}] at delta {used:.4g}"), stats, rows))
    return stats


# ---------------------------------------------------------------------------------------------------
# Leave-one-out: every clip of every class with >= LOO_MIN_MEMBERS files is the query once.

LOO_MIN_MEMBERS = 3


def loo_queries(index, labels: dict[str, str], min_members: int = LOO_MIN_MEMBERS) -> list[tuple[int, str]]:
    """``[(entry number, label)]`` of every indexed file whose class has at least ``min_members`` files."""
    labs = [label_of(e.path, labels) for e in index.entries]
    counts: dict[str, int] = {}
    for lab in labs:
        if lab is not None:
            counts[lab] = counts.get(lab, 0) + 1
    return [(i, lab) for i, lab in enumerate(labs) if lab is not None and counts[lab] >= min_members]


def loo_query(index, entry: int, method: str, poses: int | None = None):
    """The leave-one-out query of one indexed file, from the suggestion rule alone (no hand marking):
    the whole file (from its ``first_frame``) is the clip, :func:`suggest.suggest_key_poses` picks the
    window and the key poses, and the query has no delta (the method's automatic one is used)."""
    from .query import Query
    from .suggest import DEFAULT_POSES, suggest_key_poses

    e = index.entries[entry]
    lo, hi = index.starts[entry], index.starts[entry + 1]
    feats = np.asarray(index.features[lo:hi])
    s = suggest_key_poses(feats, e.frame_time, poses=poses or DEFAULT_POSES, first_frame=e.first_frame,
                          channels=np.asarray(index.array("channels")[lo:hi]))
    return Query(clip=str(e.path), key_poses=s.key_poses, method=method, frame_range=s.window), feats


def average_precision(ranking, relevant) -> float:
    """Average precision of a ranked list of EVERY file: the mean, over the relevant files, of the
    precision at each one's rank (1 when all relevant files come first; 0 when none is relevant).

    Args:
        ranking: ``(motions,)`` entry numbers, best first (``CoverResult.ranking``: the method's
            matches in rank order, then the files it does not retrieve by its ``file_values``, so
            no threshold decides where a relevant file lands).
        relevant: ``(motions,)`` bool per entry.
    """
    rel = np.asarray(relevant, dtype=bool)[np.asarray(ranking, dtype=np.int64)]
    if not rel.any():
        return 0.0
    hits = np.cumsum(rel)
    at = np.flatnonzero(rel)
    return float(np.mean(hits[at] / (at + 1.0)))


def leave_one_out(index, labels: dict[str, str], *, methods=None, progress=None) -> list[dict]:
    """Run the leave-one-out protocol; one record per query file.

    ``methods``: registry names (default: the paper's and ``methods.DEFAULT_METHOD``). Each record:
    ``file``, ``label``, ``default_method``, and per method ``m``: ``f"{m}_auto"`` (F1 at the method's
    automatic threshold), ``f"{m}_auto_precision"`` / ``_recall``, ``f"{m}_best"`` /
    ``f"{m}_best_delta"`` (F1 at the best delta of :func:`default_deltas`, the paper's hand-tuning,
    shown for reference: it looks at the labels), ``f"{m}_ap"`` (:func:`average_precision` of the
    method's full ranking at its automatic threshold). The default method's values are also under
    ``default_auto``, ``default_best``, ``default_ap`` (whatever its name).
    """
    from .methods import DEFAULT_METHOD
    from .query import run_query

    methods = tuple(methods) if methods else ("paper", DEFAULT_METHOD)
    out = []
    queries = loo_queries(index, labels)
    for n, (i, lab) in enumerate(queries):
        rec: dict[str, Any] = {"file": str(index.entries[i].path), "label": lab, "default_method": DEFAULT_METHOD}
        for m in methods:
            q, feats = loo_query(index, i, m)
            result = run_query(index, q, clip_features=feats)
            rows = sweep_delta(result, labels, lab, np.r_[[result.delta], default_deltas(result)])
            best = best_delta(rows)
            rec[f"{m}_auto"] = float(rows["f1"][0])
            rec[f"{m}_auto_precision"] = float(rows["precision"][0])
            rec[f"{m}_auto_recall"] = float(rows["recall"][0])
            rec[f"{m}_best"] = float(best["f1"])
            rec[f"{m}_best_delta"] = float(best["delta"])
            rec[f"{m}_ap"] = average_precision(result.ranking(), entry_labels(result, labels) == lab)
        if DEFAULT_METHOD in methods:
            for key in ("auto", "best", "ap"):
                rec[f"default_{key}"] = rec[f"{DEFAULT_METHOD}_{key}"]
        out.append(rec)
        if progress is not None:
            progress(n + 1, len(queries), rec["file"])
    return out


def loo_columns(methods) -> list[tuple[str, str]]:
    """The table columns for ``methods``: the paper's at its best delta, each at its automatic
    threshold (F1), then each one's mean average precision."""
    cols = [("paper_best", "paper @ best delta")] if "paper" in methods else []
    cols += [(f"{m}_auto", f"{m} @ auto") for m in methods]
    cols += [(f"{m}_ap", f"{m} AP") for m in methods]
    return cols


LOO_COLUMNS = (("paper_best", "paper @ best delta"), ("paper_auto", "paper @ auto"),
               ("robust_auto", "robust @ auto"), ("paper_ap", "paper AP"), ("robust_ap", "robust AP"))


def loo_table(records: list[dict], columns=LOO_COLUMNS, exclude_from_mean=("other",)) -> str:
    """A Markdown table: per class the mean / median F1 of each column, then the mean over classes
    (and, when a catch-all class such as ``other`` is present, the mean over classes without it)."""
    columns = [(k, t) for k, t in columns if records and k in records[0]]
    classes = sorted({r["label"] for r in records})
    head = "| class | n | " + " | ".join(f"{t} mean / median" for _, t in columns) + " |"
    lines = [head, "|" + " --- |" * (2 + len(columns))]
    means: dict[str, list[float]] = {k: [] for k, _ in columns}  # column -> per-class means
    means_wo: dict[str, list[float]] = {k: [] for k, _ in columns}
    for c in classes:
        rs = [r for r in records if r["label"] == c]
        cells = []
        for k, _ in columns:
            v = np.array([r[k] for r in rs])
            cells.append(f"{v.mean():.3f} / {np.median(v):.3f}")
            means[k].append(v.mean())
            if c not in exclude_from_mean:
                means_wo[k].append(v.mean())
        lines.append(f"| {printable(c)} | {len(rs)} | " + " | ".join(cells) + " |")
    lines.append("| **mean over classes** | " + str(len(records)) + " | "
                 + " | ".join(f"**{np.mean(means[k]):.3f}**" for k, _ in columns) + " |")
    if any(c in exclude_from_mean for c in classes):
        lines.append(f"| mean without {', '.join(x for x in exclude_from_mean if x in classes)} | "
                     f"{sum(r['label'] not in exclude_from_mean for r in records)} | "
                     + " | ".join(f"{np.mean(means_wo[k]):.3f}" for k, _ in columns) + " |")
    return "\n".join(lines)
