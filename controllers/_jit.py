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


def drop_stale_cache(module_file: str, *dependency_files: str) -> None:
    """Remove numba's on-disk cache of `module_file`'s kernels if a file they call into is newer.

    Numba keys a cached kernel on its own source file only; a kernel that calls compiled functions of
    another module (the fused active chain calls the filter, admittance and MFASMC kernels) would otherwise
    keep running the old callee after that module is edited. Called at import, before anything compiles.
    """
    import glob
    import os

    folder = os.path.join(os.path.dirname(module_file), "__pycache__")
    stem = os.path.splitext(os.path.basename(module_file))[0]
    cached = glob.glob(os.path.join(folder, f"{stem}.*.nbi")) + glob.glob(os.path.join(folder, f"{stem}.*.nbc"))
    if not cached:
        return
    try:
        newest_dep = max(os.path.getmtime(f) for f in dependency_files)
        oldest_cache = min(os.path.getmtime(f) for f in cached)
    except OSError:
        return
    if newest_dep > oldest_cache:
        for f in cached:
            try:
                os.remove(f)
            except OSError:
                pass
