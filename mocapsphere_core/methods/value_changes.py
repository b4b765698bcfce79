"""Where a thresholded per-row value changes: the one pass of a robust or verified re-threshold.

``value = (relative <= limit) * key`` over the whole index (``relative`` ``(n,)`` float32 relative
distances, ``key`` ``(n,)`` unsigned, never 0 on a row that can be covered): the rows where it differs
from the previous row's are exactly where covered runs start and end (:meth:`.robust.RobustResult.
covered_runs`).

The first pass reads every row, and keeps each :data:`SKIP_ROWS`-row block's smallest ``relative``.
A later threshold reads only the blocks whose minimum is within it (:func:`skipping_value_changes`):
every row of another block is off the cover (value 0), so its changes are known without reading it.
Measured at 4M frames (the bench's 11 queries): the whole pass 1.7-2.9 ms, the skipping one 0.2-0.8
ms at limit 0.5 (a dash, a run, a walk backwards: 0.3-0.9 ms at 1.5), for 1.2-1.8 ms more in the first.
"""

from __future__ import annotations

import numpy as np

#: Rows per block of :func:`value_changes` (its temporaries, ~0.75 MiB, stay in the caches). Measured at
#: 4M frames (tenth pass; cmu-walk / bandai-bye / bandai-dash queries): 2^16 3.5 / 2.9-3.3 / 2.3-3.4 ms,
#: 2^18 2.9 / 2.5-2.6 / 2.0-3.0 ms, 2^20 2.8 / 2.8 / 2.9 ms, 2^22 3.5 / 3.2 / 3.1 ms.
CHANGE_BLOCK = 1 << 18
#: Rows per block of the summary that lets a re-threshold skip rows (:func:`skipping_value_changes`).
#: Measured at 4M frames on the bench's 11 queries at limits 0.5-1.5: 64, 128 and 256 rows skip about
#: as well; the summary costs 3.7 / 1.3 / 1.4 ms to build (``np.minimum.reduceat``; 64 rows 1.8 ms).
SKIP_ROWS = 128
#: A threshold that reaches more than this fraction of the blocks reads every row: the gathered pass
#: costs as much as the whole one at about 0.3 of the blocks (e.g. a 4M-frame walk's 2.5 ms pass
#: took 2.4 ms at 0.28 of its blocks, 3.9 ms at 0.53).
SKIP_MAX_FRACTION = 0.3


def value_changes(relative: np.ndarray, limit, key: np.ndarray, block_min: np.ndarray | None = None,
                  skip_rows: int = SKIP_ROWS) -> tuple[np.ndarray, np.ndarray]:
    """``(rows (k,) int64, values (k,))``: where ``value = (relative <= limit) * key`` differs from the
    previous row's (the row before row 0 counts as 0), and the value there.

    With ``key`` = ``2 * pose + motion parity`` (never 0), value is 0 off the cover and changes exactly
    where a covered run starts or ends (a gap, a new pose, a new motion): the rows with a non-zero
    value are the run starts, each run ending before the next change. One pass over ``relative``
    ``(n,)`` float32 and ``key`` ``(n,)``, block by block. ``block_min``: a ``(ceil(n / skip_rows),)``
    float32 array filled, on the way, with each ``skip_rows``-row block's smallest ``relative``."""
    n = relative.size
    step = CHANGE_BLOCK if block_min is None else max(skip_rows, CHANGE_BLOCK // skip_rows * skip_rows)
    size = min(n, step)
    mask = np.empty(size, dtype=bool)
    # 0 / 1 bytes, so the product is uint8 x uint8 (bool x uint8 casts: 4M frames 4.7-6.8 -> 3.1-3.7 ms)
    flags = mask.view(np.uint8)
    value = np.zeros(size + 1, dtype=key.dtype)  # value[0]: the previous block's last value
    change = np.empty(size, dtype=bool)
    rows, values = [np.zeros(0, np.int64)], [np.zeros(0, key.dtype)]
    for a in range(0, n, step):  # loop over blocks, each vectorised
        k = min(n, a + step) - a
        part = relative[a:a + k]
        if block_min is not None:  # the block is in the caches now
            first = a // skip_rows
            np.minimum.reduceat(part, np.arange(0, k, skip_rows), out=block_min[first:first - (-k // skip_rows)])
        np.less_equal(part, limit, out=mask[:k])
        np.multiply(flags[:k], key[a:a + k], out=value[1:k + 1])
        np.not_equal(value[1:k + 1], value[:k], out=change[:k])
        at = np.flatnonzero(change[:k])
        rows.append(at + a)
        values.append(value[1:][at])
        value[0] = value[k]
    return np.concatenate(rows), np.concatenate(values)


def skipping_value_changes(relative: np.ndarray, limit, key: np.ndarray, block_min: np.ndarray,
                           skip_rows: int = SKIP_ROWS) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`value_changes` reading only the ``skip_rows``-row blocks whose ``block_min`` is at most
    ``limit`` (the same answer, exactly); None when more than ``SKIP_MAX_FRACTION`` of the blocks are
    (the caller reads every row).

    Every row of a skipped block is off the cover (value 0), so a run of read blocks starts from
    value 0, and a change back to 0 falls on the first row after it when its last value is not 0."""
    n, width = relative.size, skip_rows
    blocks = np.flatnonzero(block_min <= limit)  # (k,) the blocks read, increasing
    if blocks.size > SKIP_MAX_FRACTION * block_min.size:
        return None
    if blocks.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, key.dtype)
    whole = n // width  # blocks of `width` rows; a last shorter one is padded (off the cover)
    inner = blocks[blocks < whole]
    # np.take gathers whole rows (0.47 -> 0.28 ms for a quarter of a 4M-row index's blocks)
    part_rel = np.take(relative[:whole * width].reshape(whole, width), inner, axis=0)
    part_key = np.take(key[:whole * width].reshape(whole, width), inner, axis=0)
    if blocks[-1] >= whole:
        tail = n - whole * width
        last_rel = np.full((1, width), np.inf, np.float32)
        last_key = np.zeros((1, width), key.dtype)
        last_rel[0, :tail], last_key[0, :tail] = relative[whole * width:], key[whole * width:]
        part_rel, part_key = np.concatenate([part_rel, last_rel]), np.concatenate([part_key, last_key])
    value = (part_rel <= limit).view(np.uint8)
    np.multiply(value, part_key, out=part_key)
    flat = part_key.ravel()
    change = np.empty(flat.size, dtype=bool)
    np.not_equal(flat[1:], flat[:-1], out=change[1:])
    # the first row of a block after a skipped one compares with 0, not with the previous read block
    opens = np.ones(blocks.size, dtype=bool)
    opens[1:] = blocks[1:] != blocks[:-1] + 1
    starts = np.flatnonzero(opens) * width
    change[starts] = flat[starts] != 0
    at = np.flatnonzero(change)
    rows = blocks[at // width] * width + at % width
    values = flat[at]
    # back to 0 on the first row after each run of read blocks, when that row exists
    closes = np.flatnonzero(np.append(opens[1:], True))
    ends = (blocks[closes] + 1) * width
    back = (flat[closes * width + width - 1] != 0) & (ends < n)
    if back.any():
        ends = ends[back]
        where = np.searchsorted(rows, ends)
        rows = np.insert(rows, where, ends)
        values = np.insert(values, where, np.zeros(ends.size, values.dtype))
    inside = rows < n  # a padded row's change (the tail's last run ending) is past the index
    return rows[inside], values[inside]
