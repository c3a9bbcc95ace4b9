"""controllers.dim_ap: play operators, the static PI model, the projection update, parameter checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import dim_ap

DT = 0.001


def test_thresholds_follow_eq35():
    r = dim_ap.thresholds(np.array([105.6]), 6)
    np.testing.assert_allclose(r[0], [0.0, 8.8, 17.6, 26.4, 35.2, 44.0])
    p = dim_ap.DimApParams.pam3_seed()
    assert p.n_operators == 6 and p.gamma == 0.00016 and p.eps == 1e-4
    np.testing.assert_allclose(p.r[:, 1], np.array([47.7, 78.6, 105.6]) / 12)


@settings(max_examples=80, deadline=None)
@given(xs=st.lists(st.floats(-100, 100), min_size=1, max_size=60), r=st.floats(0, 30))
def test_play_operator_stays_within_x_plus_minus_r(xs, r):
    y = dim_ap.play(np.array(xs[0]), r, 0.0)  # eq. 32 start
    for x in xs:
        y = dim_ap.play(np.array(x), r, y)
        assert x - r - 1e-12 <= float(y) <= x + r + 1e-12


def test_static_pi_model_is_rate_independent():
    r = np.array([0.0, 2.0, 5.0, 9.0])
    w = np.array([0.8, 0.3, 0.2, 0.1])
    turning = [0.0, 20.0, 4.0, 15.0, -3.0, 10.0]
    ends = []
    for samples_per_segment in (7, 70, 700):  # the same input path, 100x faster or slower
        model = dim_ap.PIModel(r, w)
        seg_end = []
        for a, b in zip(turning[:-1], turning[1:], strict=True):
            for x in np.linspace(a, b, samples_per_segment)[1:]:
                y = model(x)
            seg_end.append(y)  # output at each turning point
        ends.append(np.array(seg_end))
    for e in ends[1:]:
        np.testing.assert_allclose(e, ends[0], atol=1e-12)
    assert len(set(np.round(ends[0], 6))) > 3  # and the model is not trivially constant


def _static_plant_run(params, gain_deg_per_v, seconds, hysteretic=False):
    """theta = G * u (optionally G * play(u, 0.4 V)): the projection update must learn the inverse."""
    s = dim_ap.init_state(params, 1)
    n = int(seconds / DT)
    theta = 0.0
    play_state = 0.0
    err = np.empty(n)
    for k in range(n):
        t = k * DT
        th_d = 16.0 - 15.0 * math.cos(2 * math.pi * 0.05 * t)
        s, u, tel = dim_ap.step(params, s, np.radians([th_d]), np.radians([theta]), DT)
        v = float(u[0])
        if hysteretic:
            play_state = max(v - 0.4, min(v + 0.4, play_state))
            v = play_state
        theta = gain_deg_per_v * v
        err[k] = th_d - theta
    return err, s


@pytest.mark.parametrize("hysteretic", [False, True], ids=["linear", "backlash"])
def test_projection_update_drives_the_error_down_on_a_static_gain_plant(hysteretic):
    params = dim_ap.DimApParams(theta_max_deg=[60.0], gamma=0.00016, u_min=0.0, u_max=10.0)
    err, s = _static_plant_run(params, 8.0, 120.0, hysteretic)
    first = np.sqrt(np.mean(err[: int(5.0 / DT)] ** 2))  # from w = 0: nothing learnt yet
    middle = np.sqrt(np.mean(err[int(20.0 / DT) : int(40.0 / DT)] ** 2))
    last = np.sqrt(np.mean(err[-int(20.0 / DT) :] ** 2))
    if hysteretic:
        # a 3.2 deg backlash is finer than the operators' 5 deg threshold step: less is learnable
        assert last < 0.9 * first and last < 1.5, (first, middle, last)
    else:
        assert last < 0.1 * first and middle < 0.1 * first, (first, middle, last)
    assert np.all(np.isfinite(s.w))
    # telemetry carries the weights
    _, _, tel = dim_ap.step(params, s, np.radians([10.0]), np.radians([9.0]), DT)
    assert tel["w"].shape == (1, 6)


@pytest.mark.parametrize(
    "kwargs,name",
    [
        ({"gamma": 2.0}, "gamma"),
        ({"gamma": 0.0}, "gamma"),
        ({"n_operators": 0}, "n_operators"),
        ({"n_operators": 2.5}, "n_operators"),
        ({"eps": 0.0}, "eps"),
        ({"theta_max_deg": [-1.0, 5, 5]}, "theta_max_deg"),
        ({"u_min": 3.0, "u_max": 2.0}, "u_min"),
        ({"w0": np.zeros((2, 2))}, "w0"),
    ],
)
def test_invalid_parameters_are_refused_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name) as exc:
        dim_ap.DimApParams(**kwargs)
    msg = str(exc.value)
    assert any(c in msg for c in ("[", "(")), msg


@settings(max_examples=50, deadline=None)
@given(
    gamma=st.floats(1e-6, 1.9),
    n=st.integers(1, 10),
    lo=st.floats(-5, 0),
    span=st.floats(0.5, 20),
    refs=st.lists(st.floats(-2, 2), min_size=3, max_size=40),
    meas=st.lists(st.one_of(st.floats(-2, 2), st.just(float("nan"))), min_size=3, max_size=40),
)
def test_outputs_are_finite_and_within_limits(gamma, n, lo, span, refs, meas):
    p = dim_ap.DimApParams(theta_max_deg=[90.0], n_operators=n, gamma=gamma, u_min=lo, u_max=lo + span)
    s = dim_ap.init_state(p, 1)
    for r, m in zip(refs, meas, strict=False):
        s, u, tel = dim_ap.step(p, s, np.array([r]), np.array([m]), DT)
        assert np.isfinite(u[0]) and lo - 1e-9 <= u[0] <= lo + span + 1e-9
        assert np.all(np.isfinite(tel["w"]))


def test_update_is_eq36_exactly_previous_operators_and_previous_tracking_error():
    """w(t) = w(t-T) + gamma u_r(t-T) e(t-T) / (||u_r(t-T)||^2 + eps), e = theta_d - theta in deg,
    one update per call, then u(t) = w(t)^T u_r(t)."""
    p = dim_ap.DimApParams(theta_max_deg=(60.0,), n_operators=4, gamma=0.3, eps=1e-4, w0=0.05)
    state = dim_ap.init_state(p, 1)
    refs_deg, meas_deg = [10.0, 12.0, 15.0, 13.0], [9.0, 11.5, 16.0, 12.0]
    w, ur, e = np.full(4, 0.05), None, None
    r = p.r[0]
    for th_d, th in zip(refs_deg, meas_deg, strict=True):
        state, u, _ = dim_ap.step(p, state, np.radians([th_d]), np.radians([th]), 0.001)
        if ur is None:
            ur = dim_ap.play(np.full(4, th_d), r, np.zeros(4))  # eq. 32
        else:
            w = w + p.gamma * ur * e / (ur @ ur + p.eps)  # eq. 36
            ur = dim_ap.play(np.full(4, th_d), r, ur)  # eq. 34
        e = th_d - th
        np.testing.assert_allclose(state.w[0], w, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(u[0], w @ ur, rtol=1e-12)


def test_bad_period_and_shapes_are_refused():
    p = dim_ap.DimApParams.pam3_seed()
    s = dim_ap.init_state(p, 3)
    for dt in (0.0, -0.001, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="dt"):
            dim_ap.step(p, s, np.zeros(3), np.zeros(3), dt)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        dim_ap.step(p, s, np.zeros(3), np.zeros(5), 0.001)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        dim_ap.step(p, s, np.zeros(2), np.zeros(3), 0.001)
