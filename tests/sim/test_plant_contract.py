"""The Plant contract, run against every registered plant (and, later, the hardware bridge's plant).

Add a plant by adding its factory to `tests/sim/conftest.py::plant_factories`.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim.plant import Observation, Plant, PlantError
from tests.sim.conftest import plant_factories

FACTORIES = plant_factories()
NAMES = sorted(FACTORIES)


@pytest.fixture(params=NAMES)
def name(request):
    return request.param


def _plant(name, **kw):
    return FACTORIES[name](**kw)


def _random_commands(desc, n, seed):
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(desc.u_min), np.asarray(desc.u_max)
    return lo + (hi - lo) * rng.random((n, desc.dof))


def _run(plant, cmds):
    out = []
    for c in cmds:
        plant.write(c)
        plant.step()
        o = plant.read()
        out.append(np.concatenate([[o.t_s], o.q, o.qdot, o.actuator, o.tau_h, o.x_ee]))
    return np.array(out)


def test_is_a_plant_and_describes_itself(name):
    p = _plant(name)
    assert isinstance(p, Plant)
    d = p.describe()
    assert d.dof == len(d.joint_names) == len(d.q_min) == len(d.q_max) == len(d.u_min) == len(d.u_max)
    assert np.all(np.asarray(d.q_min) < np.asarray(d.q_max))
    assert np.all(np.asarray(d.u_min) < np.asarray(d.u_max))
    assert d.actuator_kind in ("valve_voltage", "motor_torque")
    safe = p.safe_state()
    assert safe.shape == (d.dof,) and np.all(safe >= d.u_min) and np.all(safe <= d.u_max)
    o = p.read()
    assert isinstance(o, Observation)
    for arr, n in ((o.q, d.dof), (o.qdot, d.dof), (o.actuator, d.dof), (o.tau_h, d.dof), (o.x_ee, 3)):
        assert arr.shape == (n,) and np.all(np.isfinite(arr))


def test_read_returns_copies_not_views(name):
    p = _plant(name)
    p.write(p.describe().u_max * 0.5)
    for _ in range(20):
        p.step()
    a = p.read()
    snapshot = [a.q.copy(), a.qdot.copy(), a.actuator.copy(), a.tau_h.copy(), a.x_ee.copy()]
    for arr in (a.q, a.qdot, a.actuator, a.tau_h, a.x_ee):
        arr[:] = 1e9
    b = p.read()
    for before, after in zip(snapshot, (b.q, b.qdot, b.actuator, b.tau_h, b.x_ee), strict=True):
        np.testing.assert_array_equal(before, after)
    p.step()
    c = p.read()
    assert c.t_s > b.t_s
    np.testing.assert_array_equal(b.q, snapshot[0])  # an old reading does not follow the plant


def test_write_saturates_and_returns_applied(name):
    p = _plant(name)
    d = p.describe()
    lo, hi = np.asarray(d.u_min), np.asarray(d.u_max)
    applied = p.write(hi + 5.0 * (hi - lo))
    np.testing.assert_array_equal(applied, hi)
    applied = p.write(lo - 5.0 * (hi - lo))
    np.testing.assert_array_equal(applied, lo)
    mid = (lo + hi) / 2
    np.testing.assert_allclose(p.write(mid), mid)
    bad = mid.copy()
    bad[0] = np.nan
    applied = p.write(bad)
    assert np.all(np.isfinite(applied)) and applied[0] == p.safe_state()[0]
    applied[:] = 123.0  # the returned array is the caller's
    np.testing.assert_allclose(p.write(mid), mid)
    with pytest.raises(ValueError, match="shape"):
        p.write(np.zeros(d.dof + 1))


def test_deterministic_for_a_seed(name):
    d = _plant(name).describe()
    cmds = _random_commands(d, 300, seed=4)
    a = _run(_plant(name, seed=7), cmds)
    b = _run(_plant(name, seed=7), cmds)
    np.testing.assert_array_equal(a, b)
    c = _run(_plant(name, seed=8), cmds)
    assert not np.array_equal(a, c)  # the force-sensor noise follows the seed


def test_reset_restores_state_and_replays(name):
    p = _plant(name, seed=3)
    d = p.describe()
    cmds = _random_commands(d, 200, seed=5)
    first = _run(p, cmds)
    q0 = np.asarray(d.q_min) + 0.25 * (np.asarray(d.q_max) - np.asarray(d.q_min))
    o = p.reset(q0)
    np.testing.assert_allclose(o.q, q0)
    assert o.t_s == 0.0 and np.all(o.qdot == 0.0)
    p.reset()
    np.testing.assert_array_equal(_run(p, cmds), first)
    with pytest.raises(ValueError, match=d.joint_names[0]):
        bad = q0.copy()
        bad[0] = float(d.q_max[0]) + 1.0
        p.reset(bad)


def test_plant_error_on_divergence(name):
    p = _plant(name)
    if not hasattr(p, "data"):
        pytest.skip("divergence can only be injected into a simulated plant")
    p.step()
    p.data.qvel[0] = np.nan
    with pytest.raises(PlantError):
        p.step()
    with pytest.raises(PlantError, match="reset"):
        p.step()
    p.reset()
    p.step()
    assert np.all(np.isfinite(p.read().q))


def test_plant_error_on_huge_acceleration(name):
    p = _plant(name)
    if not hasattr(p, "data"):
        pytest.skip("divergence can only be injected into a simulated plant")
    p.data.qvel[0] = 1e7
    with pytest.raises(PlantError):
        p.step()


def test_hand_force_is_applied_as_jacobian_transpose(name):
    p = _plant(name, plant_overrides={"tau_h_noise_n": 0.0})
    if not hasattr(p, "jacobian"):
        pytest.skip("simulated plants only")
    p.reset()
    f = np.array([5.0, -3.0, 10.0])
    p.set_hand_force(f)
    jac = p.jacobian()
    p.step()
    np.testing.assert_allclose(p.true_tau_h(), jac.T @ f, atol=1e-9)
    np.testing.assert_allclose(p.read().tau_h, jac.T @ f, atol=1e-9)  # noise off: measured == true
    p.set_hand_force(None)
    p.step()
    np.testing.assert_allclose(p.read().tau_h, 0.0)
    with pytest.raises(ValueError, match="f_world_n"):
        p.set_hand_force([1.0, np.inf, 0.0])
