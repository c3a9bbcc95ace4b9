"""MFASMC (seed 001 eq. 9, 11, 15, 16): velocity-step tracking, inverse, reset, validation, properties."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.mfasmc import SEED_GAMMA_3, SEED_GAMMA_5, MfasmcParams, init_state, step


def _linear_plant(p, inertia, coupling, yd, n_steps=2000, damping=0.3, load=None):
    """y(k+1) = y(k) + T M^-1 (u - b y - load): a linear, coupled joint-velocity plant."""
    n = len(inertia)
    Minv = np.linalg.inv(np.diag(inertia) + coupling)
    s = init_state(p, p.n, None if load is None else load)
    y = np.zeros(n)
    out = []
    for _ in range(n_steps):
        _, u, _ = step(p, s, y, yd, 0.001)
        y = y + 0.001 * Minv @ (u - damping * y - (0 if load is None else load))
        out.append(y.copy())
    return np.array(out), s


def test_tracks_a_velocity_step_on_a_linear_plant():
    p = MfasmcParams()
    inertia = np.array([0.4, 0.6, 0.15, 0.011, 0.011])
    coupling = 0.02 * (np.ones((5, 5)) - np.eye(5)) * np.sqrt(np.outer(inertia, inertia))
    yd = np.array([0.3, -0.2, 0.5, 1.0, -0.5])
    y, s = _linear_plant(p, inertia, coupling, yd)
    err = np.abs(y - yd)
    assert np.all(err[-500:].max(axis=0) < 0.02 * np.abs(yd) + 1e-3)  # within 2 % after 1.5 s
    assert np.all(err[300:].max(axis=0) < 0.15 * np.abs(yd) + 5e-3)  # within 15 % after 0.3 s
    assert s.steps[0] == 2000


def test_rejects_a_constant_load_with_its_mfa_integral():
    p = MfasmcParams(Gamma=SEED_GAMMA_3, u_min=-40, u_max=40)
    inertia = np.array([0.4, 0.6, 0.15])
    yd = np.array([0.2, 0.2, -0.2])
    y, s = _linear_plant(p, inertia, np.zeros((3, 3)), yd, n_steps=4000, load=np.array([3.0, 8.0, 2.0]))
    assert np.abs(y[-500:] - yd).max() < 0.01
    assert np.allclose(s.u_mfa, [3.0, 8.0, 2.0] + 0.3 * yd, atol=0.2)  # u_MFA took the load


def test_sherman_morrison_inverse_stays_exact():
    p = MfasmcParams()
    rng = np.random.default_rng(1)
    s = init_state(p, p.n)
    y = np.zeros(5)
    for _ in range(3000):
        _, u, _ = step(p, s, y, rng.normal(size=5) * 0.5, 0.001)
        y = y + 0.001 * (u - 0.5 * y) / np.array([0.4, 0.6, 0.15, 0.02, 0.02]) + 1e-3 * rng.normal(size=5)
    assert np.allclose(s.Phi2_inv, np.linalg.inv(s.Phi2 + p.reg * np.eye(5)), rtol=1e-6, atol=1e-8)


def test_degenerate_estimate_is_reset():
    p = MfasmcParams()
    s = init_state(p, p.n)
    s.Phi2[2, 2] = -1.0  # wrong sign: the estimate has degenerated
    step(p, s, np.zeros(5), np.ones(5), 0.001)
    assert s.resets[0] == 1
    assert np.allclose(s.Phi2, np.diag(p.phi2_0)) and np.allclose(s.Phi1, np.eye(5))


def test_bias_start_is_bumpless():
    p = MfasmcParams()
    u0 = np.array([5.0, 8.0, 2.0, 0.1, -0.2])
    s = init_state(p, p.n, u0)
    _, u, _ = step(p, s, np.zeros(5), np.zeros(5), 0.001)
    assert np.allclose(u, u0)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-20, 20), min_size=3, max_size=3),
    st.lists(st.floats(-5, 5), min_size=3, max_size=3),
    st.floats(1e-3, 100),
    st.floats(0.01, 1.0),
)
def test_property_output_finite_and_within_limits(y, yd, lam, rho):
    p = MfasmcParams(Gamma=(85.0, 25.0, 3.0), lambda_=lam, rho=rho, u_min=(-40, -40, -25), u_max=(40, 40, 25))
    s = init_state(p, p.n)
    y, yd = np.array(y), np.array(yd)
    for k in range(20):
        _, u, tel = step(p, s, y * (1 + 0.1 * k), yd, 0.001)
        assert np.all(np.isfinite(u)) and np.all(u >= p.u_min) and np.all(u <= p.u_max)
        assert np.all(np.isfinite(s.Phi2)) and np.all(np.isfinite(s.Phi2_inv))
    _, u, _ = step(p, s, np.full(3, np.nan), yd, 0.001)  # a lost measurement
    assert np.all(np.isfinite(u))


@pytest.mark.parametrize(
    "kw, msg",
    [
        ({"mu": 0}, r"mu.*\(0, 1e\+06\]"),
        ({"eta": 3}, r"eta.*\(0, 2\]"),
        ({"rho": 1.5}, r"rho.*\(0, 1\]"),
        ({"lambda_": -1}, "lambda"),
        ({"q": 1000}, r"q .*\(0, 1000\)"),
        ({"epsilon": -1}, "epsilon"),
        ({"Gamma": (1, 2), "phi2_0": (1, 2, 3)}, "phi2_0 must have 2"),
        ({"Gamma": (1, -2, 3)}, "Gamma"),
        ({"u_min": 50}, "u_min"),
        ({"phi2_0": 0}, "phi2_0"),
        ({"epsilon": 60}, r"epsilon = 60 makes the sliding mode unstable.*below \(2 - q T\) delta / T = 55 "),
        ({"epsilon": 100, "q": 1}, r"epsilon.*below .* = 99\.95"),
    ],
)
def test_invalid_params_are_named(kw, msg):
    with pytest.raises(ValueError, match=msg):
        MfasmcParams(**kw)


def test_seed_defaults():
    p = MfasmcParams()
    assert p.Gamma == SEED_GAMMA_5 and (p.mu, p.eta, p.lambda_, p.rho, p.q, p.epsilon) == (
        2,
        1,
        2,
        0.3,
        900,
        10,
    )
    assert p.n == 5 and MfasmcParams(Gamma=SEED_GAMMA_3).n == 3


def test_estimate_that_loses_diagonal_dominance_is_reset():
    """Off-diagonal entries large against the diagonal make Phi2 indefinite (here eigenvalues 3 and -1): its
    inverse would turn u_SM against the error. Every entry is within phi_max and the diagonal above phi2_min,
    so only the dominance check catches it."""
    p = MfasmcParams(Gamma=(85.0, 25.0), phi2_0=(1.0, 1.0))
    s = init_state(p, p.n)
    s.Phi2[:] = [[1.0, 2.0], [2.0, 1.0]]
    s.Phi2_inv[:] = np.linalg.inv(s.Phi2 + p.reg * np.eye(2))
    step(p, s, np.zeros(2), np.zeros(2), 0.001)
    assert s.resets[0] == 1
    assert np.allclose(s.Phi2, np.eye(2))


def test_blocked_joint_does_not_wind_u_mfa_up_to_the_limit():
    """A joint held still (y = 0) while asked to move: u_MFA integrates until u saturates and then stops
    (conditional integration), so when the target reverses the command follows at once."""
    p = MfasmcParams(Gamma=(85.0,), u_min=-40.0, u_max=40.0)
    s = init_state(p, p.n, np.array([5.0]))
    for _ in range(3000):
        _, u, _ = step(p, s, np.zeros(1), np.array([0.5]), 0.001)
    assert u[0] == 40.0  # saturated, pressing
    assert s.u_mfa[0] < 10.0  # ... but u_MFA stopped integrating (was 40)
    for k in range(200):  # noqa: B007 - the target reverses; k is read after the loop
        _, u, _ = step(p, s, np.zeros(1), np.array([-0.5]), 0.001)
        if u[0] < 5.0:
            break
    assert k < 5  # the command lets go within a few steps


def test_a_lost_speed_sample_is_held_and_keeps_the_estimates():
    """One NaN speed on one joint of a linear 5-joint plant: the law holds that joint's previous sample and
    this step does not update the pseudo-Jacobian. It used to store the NaN as history, which reset every
    joint's estimates on three steps in a row and froze the joint's command."""
    from controllers.mfasmc import MfasmcParams, init_state, step

    def run(lose_at):
        p = MfasmcParams()
        B = 0.001 * np.diag(1.0 / np.array([0.5, 0.5, 0.15, 0.01, 0.01]))  # rad/s per N m per step
        s = init_state(p, p.n, np.zeros(5))
        y, us = np.zeros(5), []
        for k in range(2100):
            yd = 0.3 * np.sin(2 * np.pi * 0.5 * k * 0.001 + np.arange(5))
            yin = y.copy()
            if k == lose_at:
                yin[3] = np.nan
            _, u, _ = step(p, s, yin, yd, 0.001)
            assert np.all(np.isfinite(u))
            us.append(u.copy())
            y = y + B @ u
        return np.array(us), int(s.resets[0]), s.Phi2.copy()

    clean, resets_clean, phi_clean = run(-1)
    lost, resets_lost, phi_lost = run(2000)
    assert resets_lost == resets_clean == 0
    np.testing.assert_allclose(phi_lost, phi_clean, atol=1e-5)
    assert np.abs(lost - clean)[2000:2100].max() < 0.01  # N m: the command carries on


def test_epsilon_up_to_the_reaching_law_bound_is_accepted():
    assert MfasmcParams(epsilon=54.9).epsilon == 54.9  # (2 - 0.9) 0.05 / 0.001 = 55
    assert MfasmcParams(epsilon=99.9, q=1.0).epsilon == 99.9  # the bound rises as q falls
    assert MfasmcParams(epsilon=0.0).epsilon == 0.0
