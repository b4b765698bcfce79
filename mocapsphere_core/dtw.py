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

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from . import blas
from .cover import zero_negatives
from .errors import MocapError

#: Entries of the (template, library) cost matrix computed at once: 4 MB of float32 (and its float64
#: product, 8 MB), so a block's costs and the recursion's rows stay in the caches. Measured (60-frame
#: template, 400k rows, one core): 82 ms in blocks of 2**20 entries, 171 ms in blocks of 2**16 columns
#: (15 MB), 120 ms in blocks of 2**17 entries (the per-step numpy calls then dominate).
BLOCK_ELEMENTS = 1 << 20
#: Columns per block at most (the overlap of ``2 m`` columns is paid once per block).
BLOCK_ROWS = 1 << 17
#: With at least this many blocks per thread, blocks are spread over threads.
THREAD_BLOCKS = 4
#: Rows of ``inf`` cost laid before every motion: the longest step moves 2 rows, so 2 such rows
#: keep every path inside one motion with no per-step test of "same motion" (measured at 4M frames:
#: the two ``np.where`` masks and their ``inf`` fills were half of the recursion's passes).
PAD = 2
#: ``||t - r||^2`` is taken as ``(1 - ROUNDING) (||t||^2 + ||r||^2) - 2 t.r``: the rounding of the
#: expanded form leaves up to ~1e-6 x ``||t||^2 + ||r||^2`` where the rows are equal (float32 norms),
#: whose square root (0.0002-0.001 measured) ordered copies of one file and a file's match with itself
#: arbitrarily. 1e-5 of the squared norms makes equal rows exactly 0 and moves a distance of 1 by at
#: most 1e-5 x the norms (~3e-4).
ROUNDING = 1e-5


def _costs(expanded_template: np.ndarray, rows: np.ndarray, weights: np.ndarray | None,
           buffers: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    """``(m, n)`` float32 Euclidean distances between template frames and ``(n, d)`` float32 rows, times
    ``weights`` (m,).

    ``(1 - ROUNDING)(||t||^2 + ||r||^2) - 2 t.r`` as ONE float64 product of ``expanded_template`` ``(m,
    d + 2)`` = ``[-2 t, (1 - ROUNDING) ||t||^2, 1]`` (:func:`_expanded`) with ``[r; 1; (1 - ROUNDING)
    ||r||^2]`` ``(d + 2, n)``, rounded once to float32. Why float64: every factor is a float32 value, so
    every product is exact in float64 and a BLAS kernel's fused or unfused multiply-add gives the same
    sum; a float32 product's bits followed the row's place in the block (FMA against multiply-then-add,
    edge kernels), so a motion's verified cost changed in its last bits with the motions verified beside
    it (30 of 160 CMU walk matches; a shard's JSON then differed from one process's in the 6th decimal).
    Measured, one core, per 1M cells: 2.3-4.4 ms against 1.7-3.0 ms in float32 (m = 69 / 12). Written
    into reused flat ``buffers`` (float32 ``m n``, float64 ``m n``, float64 ``(d + 2) n``): fresh 4 MB
    temporaries per block cost a page fault per page."""
    m, n, d = len(expanded_template), len(rows), rows.shape[1]
    c = buffers[0][:m * n].reshape(m, n)
    wide = buffers[1][:m * n].reshape(m, n)
    right = buffers[2][:(d + 2) * n].reshape(d + 2, n)
    right[:d] = rows.T
    right[d] = 1.0
    right[d + 1] = np.einsum("ij,ij->i", rows, rows) * np.float32(1.0 - ROUNDING)  # float32 values
    np.matmul(expanded_template, right, out=wide)
    np.copyto(c, wide, casting="same_kind")  # rounded once to float32
    zero_negatives(c)
    np.sqrt(c, out=c)
    if weights is not None:
        c *= weights[:, None]
    return c


def _expanded(template: np.ndarray) -> np.ndarray:
    """``(m, d + 2)`` float64 ``[-2 t, (1 - ROUNDING) ||t||^2, 1]`` of a ``(m, d)`` float32 template
    (:func:`_costs`' left factor; each entry a float32 value)."""
    t2 = np.einsum("ij,ij->i", template, template) * np.float32(1.0 - ROUNDING)
    return np.concatenate([np.float32(-2.0) * template, t2[:, None], np.ones((len(template), 1), np.float32)],
                          axis=1).astype(np.float64)


@dataclass(frozen=True)
class Layout:
    """Rows laid out for :func:`laid_out_dtw`: :data:`PAD` rows before every motion.

    Attributes:
        source: ``(total,)`` int64, for each laid-out row the input row it holds (a pad row holds its
            motion's first row: any value does, its costs are set to ``inf``).
        position: ``(n,)`` int64, where each input row lies in the layout.
        pad_rows: ``(PAD * motions,)`` int64 laid-out rows that are pads.
        run_starts: ``(motions,)`` int64 first laid-out row (a pad) of each motion.
    """

    source: np.ndarray
    position: np.ndarray
    pad_rows: np.ndarray
    run_starts: np.ndarray


def motion_layout(motion: np.ndarray) -> Layout:
    """The :class:`Layout` of rows whose ``(n,)`` ``motion`` labels come in runs (one run per motion)."""
    motion = np.asarray(motion)
    n = len(motion)
    new_run = np.ones(n, dtype=bool)
    new_run[1:] = motion[1:] != motion[:-1]
    first = np.flatnonzero(new_run)  # each run's first input row
    position = np.arange(n, dtype=np.int64) + PAD * np.cumsum(new_run)
    run_starts = position[first] - PAD
    pad_rows = (run_starts[:, None] + np.arange(PAD)[None, :]).ravel()
    source = np.empty(n + PAD * len(first), dtype=np.int64)
    source[position] = np.arange(n)
    source[pad_rows] = np.repeat(first, PAD)
    return Layout(source, position, pad_rows, run_starts)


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
    x = np.asarray(rows)
    motion = np.asarray(motion)
    if x.ndim != 2:
        raise MocapError(f"dtw: rows {x.shape} must be (n, d)")
    if motion.shape != (len(x),):
        raise MocapError(f"dtw: motion has shape {motion.shape}, expected ({len(x)},)")
    layout = motion_layout(motion)
    return laid_out_dtw(template, x[layout.source], layout.pad_rows, frame_weights=frame_weights)[layout.position]


def laid_out_dtw(template, padded, pad_rows, *, frame_weights=None, threads: int | None = None) -> np.ndarray:
    """:func:`subsequence_dtw` over rows already laid out (:func:`motion_layout`): ``padded``
    ``(total, d)`` with the :data:`PAD` rows before each motion at ``pad_rows``. Returns ``(total,)``
    float32, ``inf`` on the pads. A caller that gathers its rows itself gathers them once, laid out.
    ``threads``: at most this many (default: the CPU count; a caller already on a worker thread of
    its own gives 1)."""
    q = np.ascontiguousarray(template, dtype=np.float32)
    padded = np.ascontiguousarray(padded, dtype=np.float32)
    if q.ndim != 2 or padded.ndim != 2 or q.shape[1] != padded.shape[1] or len(q) == 0:
        raise MocapError(f"dtw: template {q.shape} and rows {padded.shape} must be (m >= 1, d) and (n, d)")
    w = None
    if frame_weights is not None:
        w = np.asarray(frame_weights, dtype=np.float32)
        if w.shape != (len(q),) or not np.all(w > 0):
            raise MocapError(f"dtw: frame_weights must be {len(q)} positive numbers")
        w = w / w.mean()
    total, m = len(padded), len(q)
    out = np.empty(total, dtype=np.float32)
    if total == 0:
        return out
    # Blocks overlap by 2 m rows (the longest path), so every path ending in a block is complete.
    reach = 2 * m
    cols = min(BLOCK_ROWS, max(reach, BLOCK_ELEMENTS // m))
    expanded = _expanded(q)
    width = min(total, cols + reach)
    starts = list(range(0, total, cols))

    def work(span: list[int]) -> None:
        buffers = (np.empty(m * width, np.float32), np.empty(m * width, np.float64),
                   np.empty((q.shape[1] + 2) * width, np.float64))
        lines = np.empty((4, width), np.float32)
        with blas.one_thread():  # a thin (m, d + 2) x (d + 2, n) product: BLAS threads only spin (blas.py)
            for lo in span:  # loop over blocks; each block is independent of the others
                a = max(0, lo - reach)
                hi = min(total, lo + cols)
                c = _costs(expanded, padded[a:hi], w, buffers)
                pads = pad_rows[(pad_rows >= a) & (pad_rows < hi)] - a
                c[:, pads] = np.inf  # no path enters a pad row, so none crosses into the next motion
                out[lo:hi] = _dtw_block(c, lines)[lo - a:]

    threads = min(threads or os.cpu_count() or 1, len(starts) // THREAD_BLOCKS)
    if threads <= 1:
        work(starts)
    else:  # numpy releases the GIL in the products and ufuncs; halves of the blocks per thread
        with ThreadPoolExecutor(threads) as pool:
            for _ in pool.map(work, [starts[i::threads] for i in range(threads)]):  # re-raises errors
                pass
    out /= np.float32(m)
    return out


def _dtw_block(c: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """The recursion over one block's ``(m, n)`` costs: ``(n,)`` summed cost of the best path of all
    ``m`` template frames ending at each column (a view into ``lines``, ``(4, >= n)`` scratch).
    Columns 0 and 1 are never a path's end (a block starts with pad rows or inside the overlap that
    only feeds later columns)."""
    m, n = c.shape
    prev2, prev, cur, step = (line[:n] for line in lines)
    prev[:] = c[0]  # a path may start at any row: free start
    cur[:2] = np.inf
    for i in range(1, m):  # loop over TEMPLATE frames; each line is vectorised over all rows
        np.minimum(prev[1:-1], prev[:-2], out=cur[2:])                  # (1, 1) and (1, 2) steps
        if i >= 2:                                                      # (2, 1) from (i-2, j-1),
            np.add(prev2[1:-1], c[i - 1, 2:], out=step[2:])             # paying the skipped frame
            np.minimum(cur[2:], step[2:], out=cur[2:])
        cur += c[i]
        prev2, prev, cur = prev, cur, prev2
        cur[:2] = np.inf
    return prev
