"""numba's on-disk cache of the fused kernels cannot go stale, wherever numba keeps it."""

import os
import time

from controllers import _jit, modes


def test_cache_guard_drops_kernels_built_against_other_dependency_contents(tmp_path):
    """A fused kernel's cache must go when a module it calls into changes, whatever the files' times say:
    here the dependency is edited but keeps an old modification time (as a copy or an archive can)."""
    mod = tmp_path / "fused.py"
    dep = tmp_path / "callee.py"
    cache = tmp_path / "cache"
    mod.write_text("# fused kernel\n")
    dep.write_text("def f(): return 1\n")

    def fake_cache():
        cache.mkdir(exist_ok=True)
        for suffix in ("k-10.py311.nbi", "k-10.py311.1.nbc"):
            (cache / f"fused.{suffix}").write_text("compiled")
        (cache / "other.k-3.py311.nbi").write_text("another module's")

    fake_cache()
    assert _jit.drop_stale_cache(str(mod), str(dep), folder=str(cache))  # no record yet: drop
    fake_cache()
    assert not _jit.drop_stale_cache(str(mod), str(dep), folder=str(cache))  # built against these contents
    assert (cache / "fused.k-10.py311.nbi").exists()
    old = time.time() - 3600
    dep.write_text("def f(): return 2\n")
    os.utime(dep, (old, old))  # edited, old time
    assert _jit.drop_stale_cache(str(mod), str(dep), folder=str(cache))
    assert not (cache / "fused.k-10.py311.nbi").exists() and not (cache / "fused.k-10.py311.1.nbc").exists()
    assert (cache / "other.k-3.py311.nbi").exists()  # other modules' caches stay


def test_cache_guard_looks_where_numba_caches(monkeypatch, tmp_path):
    """With NUMBA_CACHE_DIR set (a CI cache, say) the kernels are not in __pycache__: the guard must look
    where numba puts them."""
    import numba

    assert (
        _jit.cache_dir(modes.__file__) == os.path.join(os.path.dirname(modes.__file__), "__pycache__")
        or numba.config.CACHE_DIR
    )
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    d = _jit.cache_dir(modes.__file__)
    assert d.startswith(str(tmp_path))


def test_every_kernel_state_declares_exactly_its_record_fields():
    """`KernelState` sets a law's record fields as attributes at run time; each state class declares them for
    the type checker. A field added to a `state_fields` without its declaration (or a declaration left behind
    by a removed field, or one of the wrong dtype) fails here rather than typing a missing attribute."""
    import re

    from controllers import admittance, dim_ap, mfa_filter, mfasmc, pid, resistance
    from controllers.safety.guards import GuardState

    states = [
        pid.PidState(3),
        dim_ap.DimApState(dim_ap.DimApParams(), 3),
        mfa_filter.MfaFilterState(3),
        admittance.AdmittanceState(3),
        resistance.ResistanceState(3),
        mfasmc.MfasmcState(3),
        modes.ActiveChainState(3),
        GuardState(3),
    ]
    scalar = {"f": "float64", "b": "bool_", "i": "int64", "V": "void"}
    for st in states:
        dtype = st.record.dtype
        declared = type(st).__annotations__
        assert set(declared) == set(dtype.names), type(st).__name__
        for name in dtype.names:
            kind = dtype[name].base.kind
            m = re.fullmatch(r"npt\.NDArray\[np\.(\w+)\]", declared[name])
            assert m and m.group(1) == scalar[kind], (type(st).__name__, name, declared[name])
