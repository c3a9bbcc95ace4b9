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

    def jit_inline(f):
        """`jit` for a small helper of other kernels: inlined into each caller (numba IR) rather than
        called, so that sharing it costs the 1 kHz step nothing."""
        return _njit(cache=True, nogil=True, inline="always")(f)

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    def jit(f):
        return f

    jit_inline = jit

    HAVE_NUMBA = False


def cache_dir(module_file: str) -> str:
    """The directory numba caches `module_file`'s kernels in: the locator numba itself picks
    (NUMBA_CACHE_DIR if set, else the source's __pycache__ if writable, else the user-wide cache)."""
    import os

    default = os.path.join(os.path.dirname(os.path.abspath(module_file)), "__pycache__")
    try:
        from numba.core import caching
        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl    # public from numba 0.60 on
        locators = list(impl._locator_classes)
    except Exception:  # noqa: BLE001  # pragma: no cover - no numba, or a numba without this layout
        return default

    def _probe():  # the locators read only the source path and a line number
        pass

    for cls in locators:
        try:
            loc = cls.from_function(_probe, os.path.abspath(module_file))
        except Exception:  # noqa: BLE001  # pragma: no cover - a locator that cannot serve this file
            loc = None
        if loc is not None:
            return loc.get_cache_path()
    return default  # pragma: no cover


def drop_stale_cache(module_file: str, *dependency_files: str, folder: str | None = None) -> bool:
    """Remove numba's on-disk cache of `module_file`'s kernels unless it was built against the present
    contents of `dependency_files`. Returns True if it removed anything.

    Numba keys a cached kernel on its own source file only (a hash of its contents): a kernel that calls
    compiled functions of another module (the fused active chain calls the filter, admittance and MFASMC
    kernels) would otherwise keep running the old callee after that module is edited, in a working tree or
    wherever a cache directory outlives a checkout (NUMBA_CACHE_DIR, a CI cache). A sidecar file beside the
    cache records a hash of the dependencies' contents; when it is missing or differs, the module's cached
    kernels are removed and the sidecar rewritten. Contents, not modification times: a checkout or a copy
    that keeps old times, or an edit made while a process had the old callee loaded, cannot fool it.
    Called at import, before anything compiles. `folder`: the cache directory (default: numba's own choice,
    see `cache_dir`).
    """
    import glob
    import hashlib
    import os

    folder = cache_dir(module_file) if folder is None else folder
    stem = os.path.splitext(os.path.basename(module_file))[0]
    h = hashlib.sha256()
    try:
        for f in dependency_files:
            with open(f, "rb") as fh:
                h.update(hashlib.sha256(fh.read()).digest())
    except OSError:
        return False
    digest = h.hexdigest()
    stamp = os.path.join(folder, f"{stem}.numba-deps")
    try:
        with open(stamp) as fh:
            if fh.read().strip() == digest:
                return False
    except OSError:
        pass
    removed = False
    for f in glob.glob(os.path.join(folder, f"{stem}.*.nbi")) + glob.glob(os.path.join(folder, f"{stem}.*.nbc")):
        try:
            os.remove(f)
            removed = True
        except OSError:
            pass
    try:
        os.makedirs(folder, exist_ok=True)
        with open(stamp, "w") as fh:
            fh.write(digest + "\n")
    except OSError:
        pass
    return removed
