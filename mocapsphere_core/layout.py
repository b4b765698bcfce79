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

import hashlib
from collections.abc import Iterable, Iterator
from typing import Literal

import numpy as np

#: Frame arrays stored column-major (Fortran order); every other array is row-major.
COLUMN_MAJOR = frozenset({"features", "channels"})


def order_of(name: str) -> Literal["C", "F"]:
    """``"F"`` for a column-major array name, ``"C"`` otherwise."""
    return "F" if name in COLUMN_MAJOR else "C"


def in_layout(name: str, array) -> np.ndarray:
    """``array`` as float32 in the layout of ``name`` (no copy when it already is)."""
    return np.asarray(array, dtype=np.float32, order=order_of(name))


def has_layout(name: str, array: np.ndarray) -> bool:
    """True when ``array`` is contiguous in the layout of ``name``."""
    return bool(array.flags.f_contiguous if name in COLUMN_MAJOR else array.flags.c_contiguous)


def take_rows(array: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``(len(rows), width)`` copy of the ``rows`` of a 2-D ``(n, width)`` array (a memory map too).

    A row-major array's rows are gathered as one opaque item each (a ``void`` view of ``width``
    floats): numpy's fancy indexing copies a short row element by element, and the 475k rows a 4M-frame
    walk query verifies took 20.8 ms of ``hands`` (6 columns) against 8-11 ms this way, the same bytes.
    A column-major array gathers column by column already (5.8 ms for ``channels``)."""
    a = np.asarray(array)
    if a.ndim != 2 or not a.flags.c_contiguous or a.shape[1] == 0:
        return a[rows]
    items = a.view(np.dtype((np.void, a.dtype.itemsize * a.shape[1]))).reshape(len(a))
    return np.take(items, rows).view(a.dtype).reshape(len(rows), a.shape[1])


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


def _bytes(array: np.ndarray) -> memoryview:
    """The bytes of the C-contiguous ``array``, as a flat ``"B"`` memoryview (no copy)."""
    return memoryview(array).cast("B")  # type: ignore[arg-type]  # numpy stubs give __buffer__ only on 3.12+


def row_major_chunks(array: np.ndarray, rows: int = 65536) -> Iterator[memoryview]:
    """The bytes of ``array`` in row-major order, a block of ``rows`` rows at a time (no whole-array
    copy of a column-major array). Checksums are taken over these, whatever the stored layout, so a
    column-major index and a row-major one of the same rows have the same checksums (and code that
    hashes ``np.ascontiguousarray(array)`` reads either)."""
    if array.flags.c_contiguous:
        yield _bytes(array)
        return
    for a in range(0, array.shape[0], rows):  # loop over row blocks, not rows
        yield _bytes(np.ascontiguousarray(array[a:a + rows]))


#: Rows per chunk of :func:`save_blocks` (24 columns: 25 MB of float32, the only whole-chunk copy).
SAVE_CHUNK_ROWS = 1 << 18


def _row_chunks(blocks: list[np.ndarray], width: int, rows: int) -> Iterator[tuple[int, np.ndarray]]:
    """``(first row, (k, width) C-contiguous float32)`` chunks of about ``rows`` rows of the stacked
    ``blocks``, in order. Consumes ``blocks`` (each block is dropped from the list once copied), so
    the caller's per-motion arrays can be freed while the chunks are written."""
    blocks.reverse()  # pop() from the end: the first block first
    pending: list[np.ndarray] = []
    row, have = 0, 0
    while blocks or pending:
        if blocks and have < rows:
            b = blocks.pop()
            if len(b):
                pending.append(b)
                have += len(b)
            continue
        whole = np.concatenate(pending) if len(pending) > 1 else pending[0]
        take = min(rows, len(whole)) if blocks or len(whole) > rows else len(whole)
        chunk = np.ascontiguousarray(whole[:take], dtype=np.float32)
        if chunk.shape[1:] != (width,):
            raise ValueError(f"a block of shape {whole.shape[1:]} in a frame array of {width} columns")
        yield row, chunk
        row += take
        rest = whole[take:]
        pending, have = ([rest], len(rest)) if len(rest) else ([], 0)


def save_blocks(handle, name: str, blocks: list[np.ndarray], width: int) -> str:
    """Write the ``.npy`` file of the per-motion ``(frames, width)`` ``blocks`` stacked, in the layout
    of ``name``, to the seekable binary ``handle``, without the whole-library array in memory;
    returns the SHA-256 of its rows in row-major order (the index's checksum, whatever the layout).

    The bytes are exactly ``np.save`` of :func:`stack` of the same blocks. Why not stack, then save:
    at 4M frames the frame arrays are 575 MB, and holding the blocks and the stacked copy at once put
    the index build's peak at 1.2 GB (measured: 1,191 MiB RSS, 1,229 MiB tree PSS). A column-major
    array is written column by column, each chunk's column at its offset (a seek per chunk and
    column). ``blocks`` is consumed (see :func:`_row_chunks`).
    """
    n = sum(len(b) for b in blocks)
    # As np.save: an array of one row or one column is C- and F-contiguous alike, recorded as C.
    fortran = order_of(name) == "F" and n > 1 and width > 1
    header = {"descr": np.lib.format.dtype_to_descr(np.dtype(np.float32)), "fortran_order": fortran,
              "shape": (n, width)}
    np.lib.format.write_array_header_1_0(handle, header)
    start = handle.tell()
    digest = hashlib.sha256()
    for row, chunk in _row_chunks(blocks, width, SAVE_CHUNK_ROWS):  # loop over chunks, not frames
        digest.update(_bytes(chunk))
        if not fortran:
            handle.write(_bytes(chunk))
            continue
        for j in range(width):  # loop over columns
            handle.seek(start + 4 * (j * n + row))
            handle.write(_bytes(np.ascontiguousarray(chunk[:, j])))
    handle.seek(start + 4 * n * width)
    return digest.hexdigest()
