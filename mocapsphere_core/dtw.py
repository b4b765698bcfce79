"""Subsequence dynamic time warping of a short template against many library rows at once.

The template (a query clip, ``(m, d)``) is aligned with EVERY contiguous stretch of the library rows
(``(n, d)``, any number of motions laid end to end) in one pass: the loop runs over the template's
``m`` frames, each step vectorised over all ``n`` rows. That is possible because the step pattern
never stays on a template frame: each step advances the template by 1 or 2 frames and the library
by 1 or 2 rows, ``(1, 1)``, ``(1, 2)`` or ``(2, 1)`` (Sakoe-Chiba / Itakura slope constraint), so row
``i`` of the recursion needs only rows ``i - 1`` and ``i - 2``. A matched stretch is therefore between
half and twice the template's duration: a slow old man's walk and a brisk one align, a still pose
cannot absorb a whole template.

Every template frame contributes exactly one cost (a ``(2, 1)`` step also pays for the template frame
it skips), so the result is the mean per-frame distance along the best path: comparable between
templates of different lengths and in the units of the rows.
"""

from __future__ import annotations

import numpy as np

from .errors import MocapError

#: Rows of the (template, library) cost matrix computed at once, bounding memory: with a 60-frame
#: template a block of 2**16 rows is 15 MB of float32.
BLOCK_ROWS = 1 << 16


def _costs(template: np.ndarray, rows: np.ndarray, weights: np.ndarray | None) -> np.ndarray:
    """``(m, n)`` float32 Euclidean distances between template frames and rows, times ``weights`` (m,)."""
    t2 = np.einsum("ij,ij->i", template, template)[:, None]
    r2 = np.einsum("ij,ij->i", rows, rows)[None, :]
    c = t2 + r2 - 2.0 * (template @ rows.T)
    np.maximum(c, 0.0, out=c)
    np.sqrt(c, out=c)
    if weights is not None:
        c *= weights[:, None]
    return c


def subsequence_dtw(template, rows, motion, *, frame_weights=None) -> np.ndarray:
    """Best alignment of the whole template ENDING at each library row.

    Args:
        template: ``(m, d)`` float32 frames of the query clip (``m >= 1``).
        rows: ``(n, d)`` float32 library frames, motions laid end to end.
        motion: ``(n,)`` int motion of each row; a path never crosses from one motion to another.
        frame_weights: optional ``(m,)`` positive weight per template frame (normalised to mean 1).
    Returns:
        ``(n,)`` float32: the mean per-template-frame distance of the best path of the whole template
        ending at that row (``inf`` where no path fits, e.g. too few rows of the motion before it).
    """
    q = np.ascontiguousarray(template, dtype=np.float32)
    x = np.ascontiguousarray(rows, dtype=np.float32)
    motion = np.asarray(motion)
    if q.ndim != 2 or x.ndim != 2 or q.shape[1] != x.shape[1] or len(q) == 0:
        raise MocapError(f"dtw: template {q.shape} and rows {x.shape} must be (m >= 1, d) and (n, d)")
    if motion.shape != (len(x),):
        raise MocapError(f"dtw: motion has shape {motion.shape}, expected ({len(x)},)")
    w = None
    if frame_weights is not None:
        w = np.asarray(frame_weights, dtype=np.float32)
        if w.shape != (len(q),) or not np.all(w > 0):
            raise MocapError(f"dtw: frame_weights must be {len(q)} positive numbers")
        w = w / w.mean()
    n, m = len(x), len(q)
    out = np.empty(n, dtype=np.float32)
    # Blocks overlap by 2 m rows (the longest path), so every path ending in a block is complete.
    reach = 2 * m
    for lo in range(0, n, BLOCK_ROWS):
        a = max(0, lo - reach)
        hi = min(n, lo + BLOCK_ROWS)
        out[lo:hi] = _dtw_block(q, x[a:hi], motion[a:hi], w)[lo - a:]
    return out / np.float32(m)


def _dtw_block(q, x, motion, w) -> np.ndarray:
    """:func:`subsequence_dtw` (summed, not averaged) over one block of rows."""
    c = _costs(q, x, w)  # (m, n)
    n = x.shape[0]
    inf = np.float32(np.inf)
    same1 = np.zeros(n, dtype=bool)  # row j-1 belongs to row j's motion
    same1[1:] = motion[1:] == motion[:-1]
    same2 = np.zeros(n, dtype=bool)
    same2[2:] = motion[2:] == motion[:-2]
    prev2 = None
    prev = c[0].copy()  # a path may start at any row: free start
    step = np.empty(n, dtype=np.float32)
    for i in range(1, len(q)):  # loop over TEMPLATE frames; each line is vectorised over all rows
        best = np.full(n, inf, dtype=np.float32)
        best[1:] = np.where(same1[1:], prev[:-1], inf)                       # (1, 1) from (i-1, j-1)
        step[:] = inf
        step[2:] = np.where(same2[2:], prev[:-2], inf)                       # (1, 2) from (i-1, j-2)
        np.minimum(best, step, out=best)
        if prev2 is not None:                                                # (2, 1) from (i-2, j-1)
            step[:] = inf
            step[1:] = np.where(same1[1:], prev2[:-1] + c[i - 1, 1:], inf)
            np.minimum(best, step, out=best)
        prev2, prev = prev, c[i] + best
    return prev
