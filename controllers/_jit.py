"""Optional compilation for the 1 kHz control laws (numba when installed, plain Python otherwise).

The laws in this package are written as loops over preallocated arrays so that, compiled, one step of the
active chain costs about a microsecond. Without numba the same functions run as plain Python (the
numbers are identical, only slower). Must not import mujoco, sim or backend.
"""
from __future__ import annotations

try:  # pragma: no cover - exercised by whichever branch the environment has
    from numba import njit as _njit

    def jit(f):
        return _njit(cache=True, nogil=True)(f)

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    def jit(f):
        return f

    HAVE_NUMBA = False
