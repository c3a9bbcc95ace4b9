"""controllers.pid: components, limits, anti-windup, bumpless start, refusal of bad parameters."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import pid

DT = 0.001


def test_pam3_seed_gains_are_the_default():
    p = pid.PidParams.pam3_seed()
    assert p.kp.tolist() == [0.001] and p.ki.tolist() == [0.2] and p.kd.tolist() == [0.0]
    assert p.error_unit == "deg" and p.u_min.tolist() == [0.0] and p.u_max.tolist() == [10.0]


def test_components_add_up_and_use_degrees():
    p = pid.PidParams(kp=0.5, ki=2.0, kd=0.0, u_min=-100, u_max=100)
    s = pid.init_state(p, 2)
    q_ref = np.radians([2.0, -1.0])
    s, u, tel = pid.step(p, s, q_ref, np.zeros(2), DT)
    np.testing.assert_allclose(tel["error"], [2.0, -1.0])
    np.testing.assert_allclose(tel["p"], [1.0, -0.5])
    np.testing.assert_allclose(tel["i"], [2.0 * 2.0 * DT, -2.0 * DT])
    np.testing.assert_allclose(u, tel["p"] + tel["i"] + tel["d"])


def test_derivative_acts_on_the_measurement_only():
    p = pid.PidParams(kp=0.0, ki=0.0, kd=1.0, u_min=-1e3, u_max=1e3, d_filter_s=0.0)
    s = pid.init_state(p, 1)
    s, u, _ = pid.step(p, s, np.zeros(1), np.zeros(1), DT)
    s, u, tel = pid.step(p, s, np.radians([10.0]), np.zeros(1), DT)  # reference step: no kick
    assert tel["d"][0] == 0.0
    s, u, tel = pid.step(p, s, np.radians([10.0]), np.radians([0.001]), DT)
    assert tel["d"][0] == pytest.approx(-1.0 * 0.001 / DT)


def test_output_limits_and_anti_windup():
    p = pid.PidParams(kp=0.01, ki=5.0, kd=0.0, u_min=0.0, u_max=10.0)
    s = pid.init_state(p, 1)
    for _ in range(5000):  # 5 s of a large error: saturated high
        s, u, tel = pid.step(p, s, np.radians([30.0]), np.zeros(1), DT)
        assert 0.0 <= u[0] <= 10.0
    assert u[0] == 10.0 and tel["i"][0] <= 10.0 + 1e-12
    # the error reverses: a wound-up integral would hold the output at 10 V for seconds
    steps = 0
    while u[0] >= 10.0 and steps < 5000:
        s, u, _ = pid.step(p, s, np.zeros(1), np.radians([1.0]), DT)
        steps += 1
    assert steps * DT < 1.0


def test_bumpless_start_from_the_current_command():
    p = pid.PidParams.pam3_seed()
    s = pid.init_state(p, 3, u0=np.array([1.0, 2.5, 4.0]))
    _, u, _ = pid.step(p, s, np.zeros(3), np.zeros(3), DT)
    np.testing.assert_allclose(u, [1.0, 2.5, 4.0])


def test_a_lost_first_sample_gives_no_derivative_kick():
    """The motor default gains (kd > 0): a NaN first measurement, then the arm at rest on the reference;
    the derivative must not see a jump from an invalid 0 to q."""
    p = pid.PidParams(kp=150.0, ki=0.0, kd=15.0, u_min=-30.0, u_max=30.0, error_unit="rad", d_filter_s=0.002)
    s = pid.init_state(p, 2)
    q = np.array([0.5, 1.2])
    s, u, _ = pid.step(p, s, q, np.array([np.nan, 1.2]), DT)
    for _ in range(10):
        s, u, tel = pid.step(p, s, q, q, DT)
        np.testing.assert_allclose(u, 0.0, atol=1e-12)
        np.testing.assert_allclose(tel["d"], 0.0, atol=1e-12)


def test_a_lost_sample_mid_run_holds_the_output():
    p = pid.PidParams(kp=50.0, ki=20.0, kd=2.0, u_min=-30.0, u_max=30.0, error_unit="rad")
    s = pid.init_state(p, 1)
    for k in range(200):
        s, u, _ = pid.step(p, s, np.array([0.3]), np.array([0.1 + 0.0005 * k]), DT)
    held, integral = u.copy(), s.integral.copy()
    for lost in (np.array([np.nan]), np.array([np.inf])):
        s, u, tel = pid.step(p, s, np.array([0.3]), lost, DT)
        assert u[0] == pytest.approx(held[0], rel=1e-3), (u, held)  # no dip to the I term alone
        np.testing.assert_array_equal(s.integral, integral)  # the integral does not move
    s, u, _ = pid.step(p, s, np.array([np.nan]), np.array([0.2]), DT)  # a lost reference: held too
    assert u[0] == pytest.approx(held[0], rel=1e-2)


def test_bad_period_and_shapes_are_refused():
    p = pid.PidParams()
    s = pid.init_state(p, 3)
    for dt in (0.0, -0.001, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="dt"):
            pid.step(p, s, np.zeros(3), np.zeros(3), dt)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        pid.step(p, s, np.zeros(3), np.zeros(5), DT)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        pid.step(p, s, np.zeros(2), np.zeros(3), DT)


@pytest.mark.parametrize(
    "kwargs,name",
    [
        ({"kp": -1.0}, "kp"),
        ({"ki": float("nan")}, "ki"),
        ({"kd": [0.1, 0.2]}, "kd"),
        ({"u_min": 5.0, "u_max": 1.0}, "u_min"),
        ({"error_unit": "grad"}, "error_unit"),
        ({"d_filter_s": 3.0}, "d_filter_s"),
    ],
)
def test_invalid_parameters_are_refused_naming_them(kwargs, name):
    kw = {"dof": 3} if name == "kd" else {}
    with pytest.raises(ValueError, match=name) as exc:
        pid.PidParams(**kwargs, **kw)
    assert any(w in str(exc.value) for w in ("[", "one of", "below", "numbers"))


@settings(max_examples=60, deadline=None)
@given(
    kp=st.floats(0, 10),
    ki=st.floats(0, 50),
    kd=st.floats(0, 1),
    lo=st.floats(-10, 0),
    span=st.floats(0.1, 20),
    refs=st.lists(st.floats(-3, 3), min_size=5, max_size=40),
    meas=st.lists(st.one_of(st.floats(-3, 3), st.just(float("nan"))), min_size=5, max_size=40),
)
def test_outputs_are_finite_and_within_limits(kp, ki, kd, lo, span, refs, meas):
    p = pid.PidParams(kp=kp, ki=ki, kd=kd, u_min=lo, u_max=lo + span)
    s = pid.init_state(p, 1)
    for r, m in zip(refs, meas, strict=False):
        s, u, tel = pid.step(p, s, np.array([r]), np.array([m]), DT)
        assert np.all(np.isfinite(u)) and lo - 1e-9 <= u[0] <= lo + span + 1e-9
        assert all(np.all(np.isfinite(v)) for v in tel.values() if isinstance(v, np.ndarray))
