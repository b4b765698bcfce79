"""Compare two result JSONs: the same files, order, match kinds and segments exactly; numbers within a
tolerance.

Why not bytes: the cover and DTW kernels compute ``|a|^2 + |b|^2 - 2 a.b`` with float32 BLAS, whose
rounding depends on the kernel OpenBLAS picks for the CPU and on how a process threads it. Measured on
an AMD EPYC (OpenBLAS 0.3.31 picks its Haswell kernels): the paper golden's self-match score
0.564502 against 0.564492 pinned with the SkylakeX kernels (``OPENBLAS_CORETYPE=SkylakeX`` reproduces
the pinned bytes on the same machine), and a Ray worker's self-match DTW cost 0.000255 against 0.000247
in the driver. Those are the rounding noise of a distance near 0 (a square root of cancellation
error), not a change of method; any change of rule moves files, segments or scores far beyond
``TOLERANCE``.
"""

from __future__ import annotations

TOLERANCE = 1e-4


def assert_same_results(got, want, tolerance: float = TOLERANCE, where: str = "") -> None:
    """Assert ``got == want`` (nested dicts, lists, strings, ints) with floats within ``tolerance``."""
    if isinstance(want, float) or isinstance(got, float):
        assert isinstance(got, (int, float)) and isinstance(want, (int, float)), (where, got, want)
        assert abs(got - want) <= tolerance, (where, got, want)
    elif isinstance(want, dict):
        assert isinstance(got, dict) and list(got) == list(want), (where, list(got), list(want))
        for key in want:
            assert_same_results(got[key], want[key], tolerance, f"{where}.{key}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), (where, len(got), len(want))
        for i, (g, w) in enumerate(zip(got, want)):
            assert_same_results(g, w, tolerance, f"{where}[{i}]")
    else:
        assert got == want, (where, got, want)
