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


def set_one_thread() -> None:
    """One BLAS thread for the calling thread from now on (for a kernel's own worker threads)."""
    if _LOCAL is not None:
        _LOCAL(1)


@contextmanager
def one_thread():
    """One BLAS thread for the calling thread inside the ``with`` block, restored after it."""
    if _LOCAL is None:
        yield
        return
    old = _LOCAL(1)
    try:
        yield
    finally:
        _LOCAL(old)
