"""How the index stores its frame arrays in memory and on disk: row-major, or column-major for the
arrays the cover pass reads whole.

Why column-major for ``features`` and ``channels``: every query multiplies the whole library by a
handful of centres (:func:`cover.pose_minimum`). Read as columns, each block's product is
``(centres, D) @ (D, rows)`` with contiguous rows, which BLAS runs at full vector width and which
lands centre-major, the layout the minimums need. Measured at 4M frames on one core: 6-9 ms per
million rows against 11-14 ms (plus ~2.5 ms for a transposed copy) for the row-major product, with
bit-identical results. A motion's rows (``motion_array``) are then a strided view, which no method
minds. The ``.npy`` header records the order, so ``np.load`` maps either kind, and checksums are over
the rows in row-major order whatever the layout: an index written row-major (before this layout)
still loads and gives the same answers, only slower (``mocapsphere index`` rewrites it
column-major), and older code reads a column-major index.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

#: Frame arrays stored column-major (Fortran order); every other array is row-major.
COLUMN_MAJOR = frozenset({"features", "channels"})


def order_of(name: str) -> str:
    """``"F"`` for a column-major array name, ``"C"`` otherwise."""
    return "F" if name in COLUMN_MAJOR else "C"


def in_layout(name: str, array) -> np.ndarray:
    """``array`` as float32 in the layout of ``name`` (no copy when it already is)."""
    return np.asarray(array, dtype=np.float32, order=order_of(name))


def has_layout(name: str, array: np.ndarray) -> bool:
    """True when ``array`` is contiguous in the layout of ``name``."""
    return bool(array.flags.f_contiguous if name in COLUMN_MAJOR else array.flags.c_contiguous)


def stack(name: str, blocks: Iterable[np.ndarray], width: int) -> np.ndarray:
    """``(sum of frames, width)`` float32 of per-motion ``(frames, width)`` blocks, in the layout of
    ``name``, written block by block into one array (no second whole-library copy)."""
    blocks = list(blocks)
    out = np.empty((sum(len(b) for b in blocks), width), dtype=np.float32, order=order_of(name))
    row = 0
    for b in blocks:  # loop over motions, not frames
        out[row:row + len(b)] = b
        row += len(b)
    return out


def row_major_chunks(array: np.ndarray, rows: int = 65536):
    """The bytes of ``array`` in row-major order, a block of ``rows`` rows at a time (no whole-array
    copy of a column-major array). Checksums are taken over these, whatever the stored layout, so a
    column-major index and a row-major one of the same rows have the same checksums (and code that
    hashes ``np.ascontiguousarray(array)`` reads either)."""
    if array.flags.c_contiguous:
        yield memoryview(array).cast("B")
        return
    for a in range(0, array.shape[0], rows):  # loop over row blocks, not rows
        yield memoryview(np.ascontiguousarray(array[a:a + rows])).cast("B")
