"""pam3: kinematics against seed 000 eq. 8, the muscles and their geometry, rest and full-pressure poses,
the open-loop hysteresis of Fig. 12, and the sizing from the patient record."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.devices import Sizing, kinematics, make_plant, pam3
from sim.pam import DMSP10, DMSP20, PulleyGeometry, TriangleGeometry, hysteresis_loop, loop_metrics

Q_MAX = np.radians(pam3.Q_MAX_DEG)


def _random_sizings(rng, n):
    for _ in range(n):
        yield Sizing(
            body_mass_kg=float(rng.uniform(45, 120)),
            upper_arm_length_mm=float(rng.uniform(290, 350)),
            forearm_length_mm=float(rng.uniform(200, 320)),
            shoulder_width_mm=float(rng.uniform(175, 250)),
        )


def test_fk_of_the_mujoco_model_equals_seed_eq8():
    rng = np.random.default_rng(0)
    worst = 0.0
    for sizing in [Sizing(), *_random_sizings(rng, 5)]:
        model, _, desc = pam3.build(sizing, {})
        data = mujoco.MjData(model)
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "hand")
        d = pam3.dimensions(sizing)
        kin = kinematics("pam3", sizing)
        for _ in range(40):
            q = rng.uniform(0.0, Q_MAX)
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            site = data.site_xpos[sid]
            eq8 = pam3.BASE_POS_M + pam3.R_SEED_TO_WORLD @ pam3.seed_fk_eq8(q, d.L0, d.L1, d.L2, d.L3)
            worst = max(worst, float(np.abs(site - eq8).max()))
            np.testing.assert_allclose(kin.fk(q), site, atol=1e-9)
    assert worst < 1e-3, worst


def test_kinematics_jacobian_matches_mujoco():
    sizing = Sizing(upper_arm_length_mm=300, forearm_length_mm=270)
    p = make_plant("pam3", sizing=sizing)
    kin = kinematics("pam3", sizing)
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(0.0, Q_MAX * 0.99)
        p.reset(q)
        np.testing.assert_allclose(kin.jacobian(q), p.jacobian(), atol=1e-9)
        np.testing.assert_allclose(p.read().x_ee, kin.fk(q), atol=1e-12)


def test_muscle_forces_match_the_datasheet_order():
    for muscle, f0 in ((DMSP20(0.2), 1500.0), (DMSP20(0.15), 1500.0), (DMSP10(0.2), 630.0)):
        assert muscle.static_force(0.6, 0.0) == pytest.approx(f0, rel=1e-9)
        x_max = 0.25 * muscle.nominal_length_m
        assert abs(muscle.static_force(0.6, x_max)) < 1e-6 * f0
        # monotone in pressure and contraction over the working range
        xs = np.linspace(0, x_max, 20)
        f = [muscle.static_force(0.6, x) for x in xs]
        assert np.all(np.diff(f) < 0)
        assert muscle.static_force(0.3, 0.0) < muscle.static_force(0.6, 0.0)
        assert muscle.static_force(0.0, 0.0) <= 0.0  # vented: no pull (the actuation clamps at 0)


@pytest.mark.parametrize(
    "geometry,theta_max_deg",
    [
        (PulleyGeometry(0.05, 0.09, 0.012, math.radians(10)), 60.0),
        (TriangleGeometry(0.025, 0.22, math.radians(35)), 105.6),
    ],
    ids=["pulley", "triangle"],
)
def test_moment_arm_is_minus_dlength_dtheta(geometry, theta_max_deg):
    h = 1e-6
    for th in np.linspace(0.0, math.radians(theta_max_deg), 41):
        dl = (geometry.length(th + h) - geometry.length(th - h)) / (2 * h)
        assert geometry.moment_arm(th) == pytest.approx(-dl, rel=1e-6, abs=1e-9)
        assert geometry.moment_arm(th) > 0  # the muscle shortens as the joint lifts


def test_pam3_geometry_keeps_the_seed_ranges():
    act = make_plant("pam3").actuation
    h = 1e-6
    for i, (g, qmax) in enumerate(zip(act.geometries, Q_MAX, strict=True)):
        for th in np.linspace(0.0, qmax, 25):
            dl = (g.length(th + h) - g.length(max(th - h, 0.0))) / (th + h - max(th - h, 0.0))
            assert act.moment_arms(np.full(3, th))[i] == pytest.approx(abs(dl), rel=1e-4)
    # seed 000: PAM2 215-245 mm over [0, 78.6) deg, PAM3 234-262 mm over [0, 105.6) deg
    g2, g3 = act.geometries[1], act.geometries[2]
    assert g2.length(0) == pytest.approx(0.245, abs=1e-6) and g2.length(Q_MAX[1]) == pytest.approx(
        0.215, abs=1e-6
    )
    assert g3.length(0) == pytest.approx(0.262, abs=1e-6) and g3.length(Q_MAX[2]) == pytest.approx(
        0.234, abs=1e-6
    )
    # contraction never exceeds the DMSP's 25 %
    c = act.contraction(Q_MAX)
    assert np.all(c <= 0.25 * np.array([m.nominal_length_m for m in act.muscles]) + 1e-9)


def _hold(plant, u, seconds):
    plant.reset()
    for _ in range(int(seconds / plant.describe().control_period_s)):
        plant.write(u)
        plant.step()
    return plant.read()


def test_zero_input_settles_at_the_lower_stops():
    p = make_plant("pam3")
    p.reset(Q_MAX * 0.5)
    for _ in range(6000):
        p.write(np.zeros(3))
        p.step()
    o = p.read()
    assert np.all(np.abs(np.degrees(o.q)) < 0.5), np.degrees(o.q)
    assert np.all(np.abs(o.qdot) < 1e-2)
    assert np.all(o.actuator < 1e-4)


def test_full_pressure_lifts_each_joint_into_the_upper_part_of_its_range():
    p = make_plant("pam3")
    o = _hold(p, np.full(3, 10.0), 6.0)
    frac = o.q / Q_MAX
    assert np.all(frac > 0.6), np.degrees(o.q)
    for j in range(3):  # each muscle alone, the others vented
        u = np.zeros(3)
        u[j] = 10.0
        o = _hold(p, u, 6.0)
        assert o.q[j] / Q_MAX[j] > 0.5, (j, np.degrees(o.q))
        np.testing.assert_allclose(o.actuator[j], 0.6, atol=1e-3)


def test_open_loop_eq30_is_hysteretic_asymmetric_and_widens_with_frequency():
    p = make_plant("pam3")
    print()
    for j, name in enumerate(pam3.JOINT_NAMES):
        widths = []
        for f in (0.05, 0.1, 0.2):
            u, y = hysteresis_loop(p, j, f, cycles=2)
            m = loop_metrics(u, y)
            widths.append(m["width_pct"])
            print(
                f"{name:20s} f = {f:4.2f} Hz: width {m['width_max']:5.2f} deg = {m['width_pct']:4.1f} % of "
                f"{m['y_min']:.1f}-{m['y_max']:.1f} deg, asymmetry {m['asymmetry_pct']:.1f} %"
            )
            assert m["width_pct"] > 5.0  # hysteretic
            assert m["asymmetry_pct"] > 3.0  # not the odd-symmetric loop of a classical PI model
            assert np.all(m["width"] > -0.5)  # descending branch above the ascending one
        assert widths[0] < widths[1] < widths[2], (name, widths)


def test_loop_metrics_see_no_asymmetry_in_an_odd_symmetric_loop():
    t = np.linspace(0, 1, 2001)
    u = -np.cos(2 * np.pi * t)
    y = np.sin(2 * np.pi * t - 0.3 - np.pi / 2) * 1.0  # an ellipse: odd-symmetric
    m = loop_metrics(u, y)
    assert m["asymmetry_pct"] < 0.5
    assert m["width_pct"] > 5


def test_sizing_sets_lengths_and_segment_masses():
    light = pam3.build(Sizing(body_mass_kg=50, upper_arm_length_mm=290), {})[0]
    heavy = pam3.build(Sizing(body_mass_kg=100, upper_arm_length_mm=350), {})[0]
    dm = heavy.body_subtreemass[1] - light.body_subtreemass[1]
    assert dm == pytest.approx(50 * (0.028 + 0.022), rel=1e-6)  # Winter: upper arm + forearm/hand
    assert heavy.body("link3").pos[2] == pytest.approx(-0.350)
    assert light.body("link3").pos[2] == pytest.approx(-0.290)
    _, _, desc = pam3.build(Sizing(upper_arm_length_mm=380), {})
    assert desc.extra["sizing_clamped"] == ["upper_arm_length_mm"]
    assert desc.extra["lengths_m"]["L2"] == pytest.approx(0.350)


@pytest.mark.parametrize(
    "field,value",
    [("body_mass_kg", 10.0), ("forearm_length_mm", float("nan")), ("upper_arm_length_mm", "long")],
)
def test_sizing_refuses_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        Sizing(**{field: value})


def test_plant_overrides_are_validated_and_applied():
    with pytest.raises(ValueError, match="stiffness"):
        make_plant("pam3", plant_overrides={"stiffness": 2.0})
    with pytest.raises(ValueError, match="force_scale"):
        make_plant("pam3", plant_overrides={"force_scale": 50.0})
    weak = _hold(make_plant("pam3", plant_overrides={"force_scale": 0.7}), np.full(3, 4.0), 4.0)
    nominal = _hold(make_plant("pam3"), np.full(3, 4.0), 4.0)
    loaded = _hold(make_plant("pam3", plant_overrides={"payload_kg": 1.0}), np.full(3, 4.0), 4.0)
    assert np.all(weak.q < nominal.q)
    assert loaded.q[2] < nominal.q[2]


def test_valve_is_first_order_plus_dead_time_and_exhausts_slower():
    act = pam3.pam_actuation(0.001)
    q = np.zeros(3)
    p = []
    for _ in range(600):
        act.torque(np.full(3, 5.0), q, q, 0.001)
        p.append(act.state())
    p = np.array(p)
    target = 0.3  # 5 V -> 0.3 MPa
    assert np.all(p[18] == 0.0)  # nothing before the 20 ms dead time
    for j, v in enumerate(act.valves):
        k63 = int(np.argmax(p[:, j] >= 0.632 * target))
        assert abs(k63 * 0.001 - (v.delay_s + v.tau_fill_s)) < 0.003, (j, k63)
    assert np.all(np.abs(p[-1] - target) < 0.01)
    down = []
    for _ in range(600):
        act.torque(np.zeros(3), q, q, 0.001)
        down.append(act.state())
    down = np.array(down)
    k_up = np.argmax(p >= 0.5 * target, axis=0)
    k_down = np.argmax(down <= 0.5 * p[-1], axis=0)
    assert np.all(k_down > k_up)  # exhausting is the slower way
    # the valve saturates: 12 V is 10 V is 0.6 MPa, a NaN vents
    for _ in range(3000):
        act.torque(np.array([12.0, 10.0, np.nan]), q, q, 0.001)
    np.testing.assert_allclose(act.state(), [0.6, 0.6, 0.0], atol=1e-6)


def test_damping_overrides_scale_the_joint_and_muscle_viscosity_and_default_to_the_plant_as_it_is():
    base = make_plant("pam3").model.dof_damping.copy()
    model = make_plant("pam3", plant_overrides={"joint_damping_scale": 2.5}).model
    assert np.allclose(model.dof_damping, 2.5 * base) and np.allclose(base, pam3.JOINT_DAMPING_NMS)
    act = pam3.pam_actuation(muscle_damping_scale=3.0)
    for m, ref in zip(act.muscles, pam3.pam_actuation().muscles, strict=True):
        assert (m.c1, m.c2) == pytest.approx((3.0 * ref.c1, 3.0 * ref.c2))
        assert (m.f2, m.k12, m.h1) == (ref.f2, ref.k12, ref.h1)  # only the viscous element
    for key, bad in (
        ("joint_damping_scale", 6.0),
        ("muscle_damping_scale", -1.0),
        ("air_polytropic_n", 0.5),
        ("air_polytropic_n", 1.6),
    ):
        with pytest.raises(ValueError, match=key):
            make_plant("pam3", plant_overrides={key: bad})


def _pressure_after_a_stretch(n: float) -> tuple[float, float]:
    """Muscle pressure of PAM3 held at 5 V, then stretched (the elbow extended by 20 deg in 0.1 s), MPa."""
    act = pam3.pam_actuation(0.001, air_polytropic_n=n)
    q, qd = np.array([0.0, 0.0, 0.6]), np.zeros(3)
    for _ in range(1500):
        act.torque(np.full(3, 5.0), q, qd, 0.001)
    p0 = float(act.state()[2])
    qd = np.array([0.0, 0.0, -math.radians(200.0)])
    for _ in range(100):
        act.torque(np.full(3, 5.0), q, qd, 0.001)
        q = q + qd * 0.001
    return p0, float(act.state()[2])


def test_air_compressibility_raises_the_pressure_of_a_stretched_muscle_and_is_off_by_default():
    p0, p_off = _pressure_after_a_stretch(0.0)
    assert p0 == pytest.approx(0.3, abs=1e-6) and p_off == pytest.approx(p0, abs=1e-9)
    p0, p_iso = _pressure_after_a_stretch(1.0)
    _, p_adi = _pressure_after_a_stretch(1.4)
    # the volume shrinks by A dx: with the valve relaxing it, the rise is below the closed-volume n (p + p_atm) dV / V
    assert p0 < p_iso < p_adi < 0.6
    act = pam3.pam_actuation(air_polytropic_n=1.0)
    m, g = act.muscles[2], act.geometries[2]
    dx = g.length(0.6 - math.radians(20.0)) - g.length(0.6)  # lengthening, m
    x = g.length(0.0) - g.length(0.6)
    vol = m.volume_m3 + pam3.LINE_VOLUME_M3 + m.f2 * 1e-6 * x
    assert p_iso - p0 < (p0 + 0.101325) * m.f2 * 1e-6 * dx / vol
