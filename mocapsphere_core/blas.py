"""numpy's OpenBLAS kept to one thread on the calling thread, for the thin matrix products of the
retrieval kernels (:mod:`.cover`, :mod:`.dtw`).

Why: on these products (a few dozen output columns) OpenBLAS's own threads spin on the other core.
Measured on the shared 2-core machine: a ``(60, 10) @ (10, 65536)`` DTW cost product took 10.5 ms
with BLAS's default two threads and 1.7 ms with one; the cover pass was 3-5x slower (cover.py,
``SINGLE_THREAD_PRODUCT``). The kernels choose their own parallelism.
"""

from __future__ import annotations

import ctypes
import glob
import os
import threading
from contextlib import contextmanager

import numpy as np


def _find_openblas_local():
    """OpenBLAS's ``openblas_set_num_threads_local`` (sets the calling thread's BLAS threads and
    returns the previous number) from numpy's own BLAS, or None when not found."""
    folder = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    for path in glob.glob(os.path.join(folder, "libscipy_openblas*.so*")) + glob.glob(
            os.path.join(folder, "libopenblas*.so*")):
        try:
            fn = ctypes.CDLL(path).openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_int]
        return fn
    return None


_LOCAL = _find_openblas_local()
#: True when the calling thread's BLAS threads can be set (numpy's bundled OpenBLAS >= 0.3.27).
AVAILABLE = _LOCAL is not None


_LOCK = threading.Lock()
_held = [0, 0]  # [blocks active on any thread, the count in force before the first of them]


@contextmanager
def one_thread():
    """One BLAS thread inside the ``with`` block, the previous count restored when the last block
    active on any thread ends.

    Why not each block restoring its own: numpy's OpenBLAS applies the "thread-local" count to every
    thread, so a worker leaving its block set two threads again under the other worker still inside
    one, whose products then ran split over two threads and rounded differently: the same 4M-frame
    query gave stage-1 distances differing by up to 7.7e-6 and verified costs in the last bit from one
    process to the next (5 of 6 runs differed). Counted across threads, 5 of 5 runs were identical,
    and equal to a run under ``OPENBLAS_NUM_THREADS=1``."""
    if _LOCAL is None:
        yield
        return
    with _LOCK:
        if _held[0] == 0:
            _held[1] = _LOCAL(1)
        _held[0] += 1
    try:
        yield
    finally:
        with _LOCK:
            _held[0] -= 1
            if _held[0] == 0:
                _LOCAL(_held[1])
