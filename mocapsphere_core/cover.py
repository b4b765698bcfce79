"""Hyper-sphere cover: per-frame distance to each key pose's nearest centre, and the cover labels.

A key pose k has centres ``M_{j,k}`` (one per marked frame); its cover domain ``D_k`` is the union of
balls of radius ``delta`` around them. A frame lies in ``D_k`` exactly when its distance to pose k's
nearest centre is ``<= delta``, so the distances (computed once) are all a query needs; every delta
after that is one threshold pass.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import cast

import numpy as np

from . import blas
from .errors import MocapError

# Rows per block, at most: bounds the (block, centres) temporaries to a few MiB whatever the library size.
BLOCK_ROWS = 65536
# Blocks are sized so that each matrix product has rows * dims * centres <= this, below OpenBLAS's
# threshold for going multi-threaded (65536 * GEMM_MULTITHREAD_THRESHOLD 4): measured on a busy
# 2-core machine, BLAS's own threads on these thin products spin on a shared core and made the
# 100k-frame cover pass 3-5x slower (median 22 ms vs 6 ms). Parallelism comes from THREAD_ROWS below.
SINGLE_THREAD_PRODUCT = 262144
# With at least this many rows per thread, chunks of blocks run in a thread pool (numpy releases the
# GIL in the products and ufuncs); smaller libraries stay on the calling thread.
THREAD_ROWS = 262144
_MIN_BLOCK = 256
_LARGE_BLOCK = 16384


def zero_negatives(x: np.ndarray) -> np.ndarray:
    """``x`` (float32 or float64, any shape) with its entries below 0 (rounding residues of an expanded squared
    distance) set to 0, in place, before a square root. A masked copy rather than
    ``np.maximum(x, 0.0, out=x)``: against a scalar that takes 0.46 ns per entry here (numpy 2.4,
    AVX2), the masked copy 0.33 ns (0.18 ns on a DTW block), with the same values (-0.0 becomes 0.0
    either way, NaN stays)."""
    np.copyto(x, np.float32(0.0), where=x <= 0.0)
    return x


def _as_centre_stack(centres, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Stack every pose's centres into one ``(M, width)`` float32 array plus ``(p,)`` start offsets."""
    if len(centres) == 0:
        raise MocapError("a query needs at least one key pose")
    blocks = []
    for k, c in enumerate(centres):
        c = np.asarray(c, dtype=np.float32)
        if c.ndim == 1:
            c = c[None, :]
        if c.ndim != 2 or c.shape[0] == 0 or c.shape[1] != width:
            raise MocapError(f"pose {k + 1} centres have shape {c.shape}, expected (m, {width}) with m >= 1")
        if not np.all(np.isfinite(c)):
            raise MocapError(f"pose {k + 1} has a centre that is not finite")
        blocks.append(c)
    offsets = np.cumsum([0] + [b.shape[0] for b in blocks[:-1]]).astype(np.intp)
    return np.concatenate(blocks, axis=0), offsets


def _pose_groups(centres, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, bool]:
    """:func:`_as_centre_stack` plus what both distance kernels derive from it: ``(stack (M, width),
    offsets (p,), counts (p,) centres per pose, widest count, padded)``. ``padded``: every pose is laid
    out with ``widest`` centres (a pose with fewer repeats its first one, which never changes a
    minimum), unless that would double the product."""
    stack, offsets = _as_centre_stack(centres, width)
    counts = np.diff(np.append(offsets, stack.shape[0]))
    widest = int(counts.max())
    return stack, offsets, counts, widest, widest * len(offsets) <= 2 * stack.shape[0]


def nearest_pose_distances(features, centres, *, block_rows: int | None = None) -> np.ndarray:
    """Distance from every frame to each pose's nearest centre.

    Args:
        features: ``(n, d)`` frame features (float32; a ``np.memmap`` is read block by block).
        centres: list of ``p`` arrays, pose k's centres ``(m_k, d)``.
        block_rows: rows per block (default: sized to the number of centres, see
            ``SINGLE_THREAD_PRODUCT``; at most ``BLOCK_ROWS``).
    Returns:
        ``(n, p)`` float32: entry ``[i, k]`` = min over pose k's centres of ``||features[i] - c||``.

    Brute force ``||a||^2 + ||b||^2 - 2 a.b`` in float32 blocks: one small single-threaded matrix
    product per block, blocks spread over threads for large libraries (see ``THREAD_ROWS``).
    Measured in bench/bench_scale.py against scipy's cKDTree (over the centres or the library) and
    faiss: brute force wins for every query size an animator marks (docs/scale.md). Rounding can make
    tiny squared distances negative, hence the clamp at 0 before the square root (absolute error ~1e-3
    near 0 for unit-vector features, far below any useful delta).
    """
    features = np.asarray(features) if not isinstance(features, np.ndarray) else features
    if features.ndim != 2:
        raise MocapError(f"features must be (frames, dims), got shape {features.shape}")
    n, d = features.shape
    stack, offsets, counts, widest, padded = _pose_groups(centres, d)
    p, m = len(offsets), stack.shape[0]
    # Centre-major layout: column j*p + k of the product is pose k's centre j, a pose with fewer
    # centres repeating its first one (a repeated centre never changes a min). Each pose's min is
    # then widest - 1 elementwise minimums of contiguous (b, p) column groups, and the product lands
    # with frames on rows, like the output. Used unless the padding would double the product.
    if padded:
        m = widest * p
    if block_rows is None:
        block_rows = SINGLE_THREAD_PRODUCT // max(1, d * m)
        if block_rows < _MIN_BLOCK // 2:  # hundreds of centres: BLAS threads pay off, big blocks then
            block_rows = _LARGE_BLOCK
        block_rows = int(min(BLOCK_ROWS, max(_MIN_BLOCK, block_rows // _MIN_BLOCK * _MIN_BLOCK)))
    block_rows = max(1, int(block_rows))
    out = np.empty((n, p), dtype=np.float32)
    if padded:
        slots = offsets[None, :] + np.minimum(np.arange(widest)[:, None], counts[None, :] - 1)  # (widest, p)
        grid = stack[slots.ravel()]  # (widest * p, d)
        neg2_t = np.ascontiguousarray(-2.0 * grid.T)  # (d, widest * p)
        grid_sq = np.einsum("ij,ij->i", grid, grid)

        def work(lo: int, hi: int) -> None:
            for a in range(lo, hi, block_rows):  # loop over blocks, not frames
                block = np.ascontiguousarray(features[a:min(a + block_rows, hi)], dtype=np.float32)
                best = out[a:a + block.shape[0]]
                if widest == 1:  # one centre per pose: the product is written straight into out
                    np.matmul(block, neg2_t, out=best)  # (b, p) = -2 a.c
                    best += grid_sq
                else:
                    part = block @ neg2_t  # (b, widest * p) = -2 a.c
                    part += grid_sq
                    np.minimum(part[:, :p], part[:, p:2 * p], out=best)
                    for j in range(2, widest):  # loop over centres per pose
                        np.minimum(best, part[:, j * p:(j + 1) * p], out=best)
                # ||a||^2 is the same for all centres, so it is added after the min.
                best += np.einsum("ij,ij->i", block, block)[:, None]
                zero_negatives(best)
                np.sqrt(best, out=best)
    else:  # very uneven centre counts: centres on rows, each pose's min a reduction over its rows
        neg2 = -2.0 * stack  # (M, d): the product's left operand, scaled once
        stack_sq_col = np.einsum("ij,ij->i", stack, stack)[:, None]
        bounds = list(offsets) + [stack.shape[0]]

        def work(lo: int, hi: int) -> None:
            scratch = np.empty((p, block_rows), dtype=np.float32)
            for a in range(lo, hi, block_rows):  # loop over blocks, not frames
                block = np.ascontiguousarray(features[a:min(a + block_rows, hi)], dtype=np.float32)
                best = scratch[:, :block.shape[0]]
                part = neg2 @ block.T  # (M, b) = -2 c.a
                part += stack_sq_col
                for k in range(p):  # loop over poses
                    np.min(part[bounds[k]:bounds[k + 1]], axis=0, out=best[k])
                best += np.einsum("ij,ij->i", block, block)[None, :]
                zero_negatives(best)
                np.sqrt(best, out=best)
                out[a:a + block.shape[0]] = best.T

    threads = min(os.cpu_count() or 1, n // THREAD_ROWS)
    if threads <= 1:
        work(0, n)
    else:
        chunk = max(block_rows, n // (threads * 8)) // block_rows * block_rows  # whole blocks per chunk
        spans = [(lo, min(lo + chunk, n)) for lo in range(0, n, chunk)]
        with ThreadPoolExecutor(threads) as pool:
            for _ in pool.map(lambda span: work(*span), spans):  # re-raises a worker's error
                pass
    return out

def check_delta(delta) -> float:
    """Return ``delta`` as a float, or raise MocapError unless it is a positive number finite in
    float32 (the distances' type: a larger delta would cover the never-covered ``inf`` rows)."""
    from .validate import positive_float32
    return positive_float32(delta, "delta")


def nearest_pose(distances: np.ndarray, valid_mask=None) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the nearest pose and its distance; both independent of delta.

    Args:
        distances: ``(n, p)`` from :func:`nearest_pose_distances`.
        valid_mask: optional ``(n,)`` bool; False frames get distance ``inf`` (never covered).
    Returns:
        ``(best (n,) int16 1-based pose number, min_distance (n,) float32)``. Ties go to the lower pose
        number (``np.argmin`` returns the first minimum).
    """
    distances = np.asarray(distances)
    if distances.ndim != 2 or distances.shape[1] == 0:
        raise MocapError(f"distances must be (frames, poses), got shape {distances.shape}")
    best = np.argmin(distances, axis=1)
    # The minimum by a running elementwise min over the few pose columns: the same values as gathering
    # at ``best``, without take_along_axis's index arrays (~70 ms of a 4M-frame query).
    mind = np.array(distances[:, 0], dtype=np.float32)
    for k in range(1, distances.shape[1]):  # loop over poses, not frames
        np.minimum(mind, distances[:, k], out=mind)
    if valid_mask is not None:
        valid_mask = np.asarray(valid_mask, dtype=bool)
        if valid_mask.shape != (distances.shape[0],):
            raise MocapError(f"valid_mask must have shape ({distances.shape[0]},), got {valid_mask.shape}")
        mind[~valid_mask] = np.inf
    return (best + 1).astype(np.int16), mind


def labels_from_nearest(best: np.ndarray, min_distance: np.ndarray, delta) -> np.ndarray:
    """The cover labels from :func:`nearest_pose` output: ``(n,)`` int16, ``best`` where covered else 0.

    This is the cheap per-delta pass (one comparison over the frames).
    """
    delta = check_delta(delta)
    return np.where(min_distance <= np.float32(delta), best, np.int16(0)).astype(np.int16, copy=False)


def cover_labels(distances, delta, valid_mask=None) -> np.ndarray:
    """The Cover Sequence of frames: ``(n,)`` int16.

    Args:
        distances: ``(n, p)`` distances to each pose's nearest centre.
        delta: cover radius, a finite positive number (else MocapError).
        valid_mask: optional ``(n,)`` bool; frames where it is False get 0.
    Returns:
        label ``1 + argmin_k distances[i, k]`` if that minimum is ``<= delta``, else 0. A frame inside
        several cover domains gets the nearest pose; on an exact tie, the lower pose number.
    """
    delta = check_delta(delta)
    best, mind = nearest_pose(distances, valid_mask)
    return labels_from_nearest(best, mind, delta)


# -- the per-row minimum over poses, without the (n, p) matrix ------------------------------------

#: Rows per block of :func:`pose_minimum` when BLAS can be kept on one thread: the block's columns
#: and its (centres, block) product stay in the L2 cache (measured best of 2048-32768 at 4M frames).
MIN_BLOCK_ROWS = 8192
#: Rows per span of :func:`pose_minimum`'s elementwise passes (unscaled, the paper's, its BLAS products
#: still run on ``block_rows`` sub-blocks, so their rounding, and every output bit, is that of
#: ``block_rows``; scaled, each span's products are one BLAS call each):
#: numpy's per-call cost on (poses, 8192) blocks was most of the kernel. Measured at 4M frames, two
#: threads, one process, spans interleaved (7 runs, median; 4 poses / 4 poses x 2 centres): 8192 rows
#: 160 / 155 ms, 16384 129 / 135, 32768 100 / 118, 65536 86 / 110, 131072 92 / 110 (docs/scale.md,
#: eighth pass). SPAN_ENTRIES caps a span's (centres, rows) buffers (4 MiB each) for queries with many
#: centres.
SPAN_ROWS = 65536
SPAN_ENTRIES = 1 << 20


def row_norms_sq(features, block_rows: int = 65536) -> np.ndarray:
    """``(n,)`` float32 ``||f||^2`` of every row, by the same per-row sum the distance kernels use
    (so the distances are bit-identical to computing it per block). A query-independent table: keep
    it with the index (``index.derived``). Each block is summed in row-major order, whatever the
    array's layout (einsum's float32 sums depend on the memory order: measured, not identical)."""
    n = features.shape[0]
    out = np.empty(n, dtype=np.float32)
    for a in range(0, n, block_rows):  # loop over blocks, not frames
        block = np.ascontiguousarray(features[a:a + block_rows], dtype=np.float32)
        out[a:a + block.shape[0]] = np.einsum("ij,ij->i", block, block)
    return out


def column_squares(array) -> np.ndarray:
    """``(k, n)`` float32 squares of the columns of an ``(n, k)`` array, row-major (each column's
    squares contiguous, so a block of rows is a view): a query-independent table for
    :func:`pose_minimum`'s ``extra_squares``. One ufunc pass, no copy of a float32 input (4M frames,
    4 columns: 13-14 ms warm)."""
    return np.square(np.asarray(array, dtype=np.float32).T, order="C")


class _Columns:
    """One ``(n, k)`` float32 source of :func:`pose_minimum` read as ``(k, b)`` blocks of its columns.

    A column-major array (the index's ``features`` and ``channels``, see ``layout.COLUMN_MAJOR``) gives
    them as views; any other array is copied block by block into ``buffer`` (a query clip's rows)."""

    def __init__(self, array, block_rows: int):
        arr = np.asarray(array)  # a plain view of a memmap: slicing it skips memmap.__getitem__
        self.rows = arr
        # Columns usable as they are: float32 with each column's rows adjacent (a column-major array,
        # or rows of one); BLAS takes the column stride as its leading dimension.
        self.columns = arr.T if arr.dtype == np.float32 and arr.ndim == 2 and arr.strides[0] == 4 else None
        self.buffer = None if self.columns is not None else np.empty((arr.shape[1], block_rows), np.float32)

    def block(self, a: int, b: int) -> np.ndarray:
        """``(k, b)`` columns of rows ``a .. a + b``."""
        if self.columns is not None:
            return self.columns[:, a:a + b]
        assert self.buffer is not None  # no columns: the buffer was allocated
        out = self.buffer[:, :b]
        np.copyto(out, self.rows[a:a + b].T, casting="unsafe")
        return out

    def row_block(self, a: int, b: int) -> np.ndarray:
        """``(b, k)`` C-contiguous rows (for the row sums, whose float32 rounding depends on layout)."""
        return np.ascontiguousarray(self.rows[a:a + b], dtype=np.float32)


def _weighted_sq(columns: np.ndarray, w_col: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``(b,)`` ``sum_j (w_j x_j)^2`` of a ``(e, b)`` block of columns, summed pairwise
    (``(t0 + t1) + (t2 + t3)`` for the 4 channels: the float32 order of einsum's row sum, so it is
    bit-identical to ``row_norms_sq(x * w)``; measured on the 4M-frame library). ``out``: ``(e, b)``
    scratch, overwritten."""
    np.multiply(columns, w_col, out=out)
    out *= out
    rows = [out[j] for j in range(out.shape[0])]
    while len(rows) > 1:  # loop over the tree's levels (2 for 4 columns)
        pairs = [np.add(rows[j], rows[j + 1], out=rows[j]) for j in range(0, len(rows) - 1, 2)]
        rows = pairs + ([rows[-1]] if len(rows) % 2 else [])
    return rows[0]


def pose_minimum(features, centres, *, scales=None, extra=(), row_sq=None, feature_sq=None, extra_squares=None,
                 valid=None, invalid=None, block_rows: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the nearest pose and its distance, without the ``(n, p)`` distance matrix.

    Args:
        features: ``(n, d)`` float32 rows (a memmap is read block by block; column-major is fastest).
        centres: per pose ``(m_k, d + e)`` centres (``e`` = total columns of ``extra``).
        scales: optional ``(p,)`` positive per-pose divisors: pose ``k``'s distance counts as
            ``d_k / scales[k]`` (the robust method's relative distance ``d / r``). The minimum over
            poses is then taken on ``d_k^2 / s_k^2`` and one square root taken of it: measured at 4M
            frames (4 poses, 28 columns), 101-103 -> 85-87 ms, the clamp and the root of every pose's
            row being a third of the elementwise passes; values within 1 float32 ulp of ``sqrt(d^2) /
            s`` (1.5e-7 relative), 1 of 4.1M poses differing (a near tie), LOO JSON byte-identical.
        extra: ``(array (n, e_i), weights (e_i,))`` pairs appended to each row as ``weights * array``
            (motion channels beside the limb features), never materialised for the whole library.
        row_sq: optional ``(n,)`` float32 squared norm of each full row (features and weighted
            extra columns, :func:`row_norms_sq`): a per-index table that saves one pass per query.
        feature_sq: instead of ``row_sq``, ``(n,)`` ``||f||^2`` of the feature columns only (the
            per-index table); each block then adds its extra columns' weighted squares, so weights
            that change with every query need no ``(n,)`` table of their own (bit-identical to
            ``feature_sq + row_norms_sq(x * w)``).
        extra_squares: with ``feature_sq``, per extra source an ``(e_i, n)`` float32 table of its
            squared columns (:func:`column_squares`, per index): a block's weighted squares are then one
            thin product ``w^2 @ squares`` instead of four elementwise passes over its columns
            (rounded as ``w^2 x^2``, not ``(w x)^2``: within a few float32 ulps of the per-block sum).
        valid: optional ``(n,)`` bool; False rows get ``inf`` (never covered).
        invalid: optional int array of the rows that get ``inf`` (the same, when they are few and
            known in advance: a per-index table saves a pass over the mask).
    Returns:
        ``(best (n,) int16 1-based pose, value (n,) float32)``: ``value = min_k d_k / s_k`` and
        ``best`` its pose, ties to the lower pose number. Without ``scales`` and ``extra`` these are
        bit-identical to ``nearest_pose(nearest_pose_distances(features, centres), valid)``: the same
        float32 operations per element, laid out as ``(centres, rows)`` so that every minimum is a
        pass over contiguous rows.

    The product ``(M, D) @ (D, b)`` reads the block's COLUMNS: on a column-major library they are
    contiguous and BLAS runs the block at full vector width with the output already centre-major
    (measured at 4M frames, one core: 6-9 ms per million rows, against 11-14 ms for the row-major
    ``(b, D) @ (D, M)`` plus ~2.5 ms for its transposed copy; the two give bit-identical products).
    """
    n, d = features.shape
    widths = [np.asarray(a).shape[1] for a, _ in extra]
    dim = d + sum(widths)
    stack, offsets, counts, widest, padded = _pose_groups(centres, dim)
    p, m = len(offsets), stack.shape[0]
    # Centre-major rows: row j*p + k of the product is pose k's centre j (a pose with fewer centres
    # repeats its first one, which never changes a min), so each pose's minimum over its centres is
    # widest - 1 elementwise minimums of contiguous (p, b) row groups. Used unless the padding would
    # double the product; otherwise each pose's rows are reduced on their own.
    if padded:
        slots = offsets[None, :] + np.minimum(np.arange(widest)[:, None], counts[None, :] - 1)  # (widest, p)
        stack = stack[slots.ravel()]
    rows_total = stack.shape[0]
    bounds = list(offsets) + [m]
    # -2 c, with the extra columns' weights folded in (w*x . c = x . w*c): a block is the plain rows.
    col_weights = np.concatenate([np.ones(d, np.float32)] + [np.asarray(w, np.float32) for _, w in extra])
    neg2 = np.ascontiguousarray(-2.0 * stack * col_weights[None, :], dtype=np.float32)  # (M, D)
    # Per source its columns of the product's left operand: the features' and each extra array's own
    # product, summed (two thin products cost less than copying the rows side by side).
    cuts = np.cumsum([0, d] + widths)
    operands = [np.ascontiguousarray(neg2[:, cuts[i]:cuts[i + 1]]) for i in range(len(cuts) - 1)]
    csq = np.einsum("ij,ij->i", stack, stack)[:, None]  # (M, 1)
    if scales is not None:
        scales = np.asarray(scales, dtype=np.float32)
        if scales.shape != (p,) or not np.all(scales > 0):
            raise MocapError(f"scales must be {p} positive numbers, got {scales!r}")
        inv_scale_sq = (np.float32(1.0) / (scales * scales))[:, None]
    sq_weights = [np.asarray(w, dtype=np.float32) ** 2 for _, w in extra]
    if block_rows is None:
        block_rows = MIN_BLOCK_ROWS if blas.AVAILABLE else max(
            _MIN_BLOCK, SINGLE_THREAD_PRODUCT // max(1, dim * rows_total) // _MIN_BLOCK * _MIN_BLOCK)
    best = np.empty(n, dtype=np.int16)
    value = np.empty(n, dtype=np.float32)
    extra_w = [np.asarray(w, np.float32)[:, None] for _, w in extra]  # (e_i, 1)
    if extra_squares is not None:
        extra_squares = [np.asarray(t) for t in extra_squares]
        if len(extra_squares) != len(extra) or feature_sq is None or any(
                t.shape != (e, n) for t, e in zip(extra_squares, widths)):
            raise MocapError("extra_squares needs feature_sq and one (columns, rows) table per extra source")
    w2_rows = [(np.asarray(w, np.float32) ** 2)[None, :] for _, w in extra]  # (1, e_i)
    # Elementwise passes over spans of whole product blocks (see SPAN_ROWS).
    span = max(block_rows, min(SPAN_ROWS, SPAN_ENTRIES // max(1, rows_total)) // block_rows * block_rows)

    whole_span = scales is not None  # the features' product in one call per span (see the loop)

    def work(lo: int, hi: int) -> None:
        sources = [_Columns(features, span)] + [_Columns(x, span) for x, _ in extra]
        squares = [np.empty((e, span), np.float32) for e in widths] if feature_sq is not None else []
        part = np.empty((rows_total, span), dtype=np.float32)
        # None without extra sources, when it is never read
        spare = cast(np.ndarray, np.empty((rows_total, span), dtype=np.float32) if extra else None)
        own = np.empty((p, span), dtype=np.float32)
        flags = np.empty((max(p - 1, 1), span), dtype=bool)
        count = np.empty(span, dtype=np.uint8)
        for a in range(lo, hi, span):  # loop over spans, not frames
            b = min(a + span, hi) - a
            if row_sq is not None:
                sq = row_sq[a:a + b]
            elif extra_squares is not None:
                sq = feature_sq[a:a + b]
                for table, w2, buf in zip(extra_squares, w2_rows, squares):
                    np.matmul(w2, table[:, a:a + b], out=buf[:1, :b])
                    sq = np.add(sq, buf[0, :b], out=buf[0, :b])
            elif feature_sq is not None:
                sq = feature_sq[a:a + b]
                for src, w_col, buf in zip(sources[1:], extra_w, squares):  # summed into the scratch rows
                    sq = np.add(sq, _weighted_sq(src.block(a, b), w_col, buf[:, :b]), out=buf[0, :b])
            else:
                sq = np.einsum("ij,ij->i", *(2 * [sources[0].row_block(a, b)]))
                for src, w2 in zip(sources[1:], sq_weights):
                    x = src.row_block(a, b)
                    sq = sq + x * x @ w2
            prod = part[:, :b]
            for i, (src, operand) in enumerate(zip(sources, operands)):
                target = prod if i == 0 else spare[:, :b]
                # An extra source's product (the channels: 4 columns) is one BLAS call per span: in
                # block_rows pieces its calls cost more than their arithmetic (4M frames, 4-8 centres:
                # 71-106 -> 60-93 ms, bit-identical on the bench's 11 queries). So is the features'
                # product when scaled (robust, verified: bye 54 -> 51 ms at 4M frames, bit-identical
                # with one centre per pose; with several, values move by float32 rounding as the
                # product's width does). Unscaled (the paper) it stays in block_rows pieces: its
                # golden answers' rounding follows the piece's width.
                if (i or whole_span) and rows_total > 1:
                    np.matmul(operand, src.block(a, b), out=target)
                    if i:
                        prod += target
                    continue
                for s in range(0, b, block_rows):  # loop over BLAS blocks within the span
                    c = min(s + block_rows, b) - s
                    if rows_total == 1:  # one centre: BLAS takes a vector product, whose rounding
                        np.matmul(src.row_block(a + s, c), operand[0], out=target[0, s:s + c])  # follows the rows
                    else:
                        np.matmul(operand, src.block(a + s, c), out=target[:, s:s + c])  # (M, c) = -2 c.a
                if i:
                    prod += target
            prod += csq
            if padded:
                dist = prod[:p]
                for j in range(1, widest):  # loop over centres per pose
                    np.minimum(dist, prod[j * p:(j + 1) * p], out=dist)
            else:
                dist = own[:, :b]
                for k in range(p):  # loop over poses: a reduction over that pose's rows
                    np.min(prod[bounds[k]:bounds[k + 1]], axis=0, out=dist[k])
            dist += sq  # ||a||^2 is the same for all centres, so it is added after the min
            if scales is None:
                zero_negatives(dist)
                np.sqrt(dist, out=dist)
            else:  # the minimum over poses on (d / s)^2 and one root of it (see ``scales``)
                dist *= inv_scale_sq
            # Prefix minimums (row k = min over poses 1..k+1), the last one written straight into the
            # output: the first pose reaching the minimum (ties: the lower pose) is 1 + the number of
            # prefixes still above it. Whole-row passes only; no argmin along the short pose axis.
            out = value[a:a + b]
            if p == 1:
                out[:] = dist[0]
            for k in range(1, p):  # loop over poses
                np.minimum(dist[k - 1], dist[k], out=out if k == p - 1 else dist[k])
            pose = best[a:a + b]
            if p == 1:
                pose[:] = 1
            else:
                above = flags[:p - 1, :b]
                np.greater(dist[:p - 1], out, out=above)
                if p <= 255:  # counted in bytes, row by row: a bool sum along the short axis, cast to
                    ones = above.view(np.uint8)  # int16, took twice as long (4 poses: 2.3 -> 1.2 ms at 4M)
                    np.add(ones[0], np.uint8(1), out=count[:b])
                    for k in range(1, p - 1):  # loop over poses
                        np.add(count[:b], ones[k], out=count[:b])
                    np.copyto(pose, count[:b])
                else:
                    np.sum(above, axis=0, dtype=np.int16, out=pose)
                    pose += 1
            if scales is not None:
                np.sqrt(zero_negatives(out), out=out)

    def work_one_blas_thread(rows: tuple[int, int]) -> None:
        with blas.one_thread():
            work(*rows)

    threads = min(os.cpu_count() or 1, n // THREAD_ROWS)
    if threads <= 1:
        work_one_blas_thread((0, n))
    else:
        chunk = max(block_rows, n // (threads * 4)) // block_rows * block_rows
        spans = [(lo, min(lo + chunk, n)) for lo in range(0, n, chunk)]
        with ThreadPoolExecutor(threads) as pool:
            for _ in pool.map(work_one_blas_thread, spans):  # re-raises a worker's error
                pass
    if valid is not None:
        value[~np.asarray(valid, dtype=bool)] = np.inf
    if invalid is not None:
        value[np.asarray(invalid, dtype=np.int64)] = np.inf
    return best, value
