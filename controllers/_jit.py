"""The one compilation helper of ExoRehab's 1 kHz kernels (control laws, safety guards, plant actuation).

numba is a declared requirement (pyproject.toml): there is no pure-Python fallback. Without numba one
MFASMC step alone costs about 1.4 ms, over the 1 ms control period, so a fallback could only pretend to work.

    @jit                 compiled, cached on disk
    @jit_inline          the same, inlined into each compiled caller (a small helper shared by kernels)
    drop_stale_cache(__file__, *dependency_files)   at import, before a fused kernel first runs
    KernelState(fields)  a law's state: named numpy fields in one record, one argument to its kernel

Uses numba's public API only. Must not import mujoco, sim or backend.
"""

from __future__ import annotations

import glob
import hashlib
import os
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeAlias, TypeVar

import numpy as np
import numpy.typing as npt
from numba import njit

if TYPE_CHECKING:
    from numba.core.dispatcher import Dispatcher

__all__ = ["KernelRecord", "KernelState", "drop_stale_cache", "jit", "jit_inline"]

#: a state record as a compiled helper sees it (`record[0]` inside a kernel, or a nested law's record, a numba
#: Record): its fields are read and written by attribute with numba's types, which no Python type expresses
#: (numpy's `np.record` types its attributes as Any and takes ArrayLike on assignment, wrong for a scalar field)
KernelRecord: TypeAlias = Any

#: a kernel's Python function; its dispatcher keeps its signature for the type checker (numba itself reads no
#: annotations: it types each call from the arguments' numba types)
_F = TypeVar("_F", bound=Callable[..., object])


def jit(f: _F) -> Dispatcher[_F]:
    # the GIL is kept: a kernel runs for about a microsecond, and releasing and taking back the GIL around
    # it costs as much again (more while the session's uplink thread wants it)
    return njit(cache=True)(f)


def jit_inline(f: _F) -> Dispatcher[_F]:
    """`jit` for a small helper of other kernels: inlined into each caller (numba IR) rather than called,
    so that sharing it costs the 1 kHz step nothing."""
    return njit(cache=True, inline="always")(f)


class KernelState:
    """A law's state as named fields of one numpy record: `record` ((1,) structured array) is what the
    compiled kernel takes, one argument however many fields (each array argument of a numba call costs
    about 0.1-0.2 us of dispatch at 1 kHz), and the kernel reads them by name (`s = record[0]; s.u_mfa[i]`).
    Every field is also an attribute of the object, a view into the record: an array field as its array,
    a scalar field as a (1,) array. `fields`: numpy dtype fields [(name, dtype, shape), ...]; `record`: a
    record to view instead of a fresh one (a law's state nested in a chain's, `chain.record["mfasmc"]`)."""

    def __init__(self, fields: list[tuple[Any, ...]], record: npt.NDArray[np.void] | None = None) -> None:
        dtype = np.dtype(fields)
        self.record: npt.NDArray[np.void] = np.zeros(1, dtype) if record is None else record
        if self.record.dtype != dtype or self.record.shape != (1,):
            raise ValueError(
                f"record must be a (1,) array of {dtype}, got {self.record.shape} {self.record.dtype}"
            )
        for name in dtype.names or ():  # a dtype from a list of fields always has names
            setattr(self, name, self.record[name][0] if dtype[name].shape else self.record[name])


def cache_dir(module_file: str) -> str:
    """The directory numba caches `module_file`'s kernels in, as numba itself chooses it (NUMBA_CACHE_DIR if
    set, else the source's __pycache__ if writable, else the user-wide cache): read from the `stats` of a
    cached dispatcher whose code names `module_file` as its source. Nothing is compiled or written."""
    code = compile("def probe():\n    pass\n", os.path.abspath(module_file), "exec")
    scope: dict[str, Any] = {}
    exec(code, scope)
    path = njit(cache=True)(scope["probe"]).stats.cache_path
    if path is None:  # numba leaves it None only for a dispatcher without cache=True
        raise RuntimeError(f"numba reports no cache directory for {module_file}")
    return path


def drop_stale_cache(module_file: str, *dependency_files: str, folder: str | None = None) -> bool:
    """Remove numba's on-disk cache of `module_file`'s kernels unless it was built against the present
    contents of `dependency_files`. Returns True if it removed anything.

    Numba keys a cached kernel on its own source file only: a kernel that calls compiled functions of
    another module (the fused active chain calls the filter, admittance, resistance and MFASMC kernels)
    would otherwise keep running the old callee after that module is edited, in a working tree or wherever
    a cache directory outlives a checkout (NUMBA_CACHE_DIR, a CI cache). A sidecar file beside the cache
    records a hash of the dependencies' contents; when it is missing or differs, the module's cached
    kernels are removed and the sidecar rewritten. Contents, not modification times: a checkout that keeps
    old times, or an edit made while a process had the old callee loaded, cannot fool it. Call it at import,
    before anything compiles. `folder`: the cache directory (default: numba's own choice, `cache_dir`).
    """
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
    for f in glob.glob(os.path.join(folder, f"{stem}.*.nbi")) + glob.glob(
        os.path.join(folder, f"{stem}.*.nbc")
    ):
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
