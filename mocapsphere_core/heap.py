"""Returning freed heap memory to the operating system.

Why: the index build receives every motion's frame arrays from its workers as many small numpy
buffers (50-200 KB each: below glibc's mmap threshold, so they live on the C heap). Freed once
written, their pages stay with the process (the heap is fragmented, and glibc trims only its top), so
at 4M frames the parent kept ~600 MiB of anonymous memory while the reloaded index mapped another
575 MB of files: 1,143 MiB tree PSS. ``malloc_trim(0)`` hands the free pages back (glibc 2.8+ releases
whole free pages anywhere in the heap, not only at its top).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys


def release_freed_memory() -> bool:
    """Give the C heap's free pages back to the OS (glibc's ``malloc_trim``); True when it ran.
    A no-op returning False where there is no glibc (macOS, Windows, musl)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return False
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    trim(0)
    return True
