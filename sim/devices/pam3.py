"""The `pam3` device: seed 000's PAM-driven 3-DOF upper-limb exoskeleton with the patient's arm in it.

`build(sizing, overrides)` loads `sim/models/pam3/scene.xml` into a `mujoco.MjSpec`, sets the adjustable
lengths (L1 shoulder 175-250 mm, L2 upper arm 290-350 mm, L3 forearm) and the patient's segment masses and
inertias (Winter's anthropometric table scaled by body mass) from the `Sizing`, compiles it and pairs it with
the `PamActuation` of the three muscles. `Pam3Kinematics` is seed 000 eq. 8 in the device's world frame.
Every number is derived in `sim/models/pam3/README.md`. Must not import `backend`.

Frames. Seed 000 eq. 8 is written in a base frame {O} whose -y points down (the arm hangs along -y at
theta = 0), x lateral and z forward. The device's world frame is MuJoCo's (z up): x forward, y lateral
(left arm: +y points away from the body), z up, origin `BASE_POS_M` above the floor. So
world = BASE_POS_M + R @ eq8 with R mapping (x_s, y_s, z_s) -> (z_s, x_s, y_s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from controllers._jit import jit
from sim.devices import Sizing, register_device
from sim.pam import DMSP10, DMSP20, PamActuation, PulleyGeometry, TriangleGeometry, ValveParams
from sim.plant import PlantDescription

__all__ = [
    "build",
    "Pam3Kinematics",
    "Pam3Dimensions",
    "dimensions",
    "triangle_from_lengths",
    "seed_fk_eq8",
    "JOINT_NAMES",
    "Q_MAX_DEG",
    "BASE_POS_M",
    "MODEL_DIR",
    "pam_actuation",
    "OVERRIDE_KEYS",
]

MODEL_DIR = Path(__file__).resolve().parent.parent / "models" / "pam3"
JOINT_NAMES = ("shoulder_abduction", "shoulder_flexion", "elbow_flexion")
Q_MAX_DEG = (47.7, 78.6, 105.6)  # seed 000 section 1.1
BASE_POS_M = np.array([0.0, 0.0, 1.2])  # abduction axis point O above the floor (seated patient)
R_SEED_TO_WORLD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
L0_M = 0.06  # lateral offset of the arm links along the flexion axis
L1_RANGE_MM = (175.0, 250.0)  # seed 000: shoulder adjustment
L2_RANGE_MM = (290.0, 350.0)  # seed 000: elbow (upper-arm) adjustment

# seed 000's measured pivot-to-pivot length ranges (m) and Phi angles
PAM2_LENGTHS_M = (0.245, 0.215)
PAM3_LENGTHS_M = (0.262, 0.234)
PHI2_RAD = math.radians(35.0)
PHI3_RAD = math.radians(35.0)
# PAM1 cable and pulley (seed eq. 1-3 are missing: our design, README section "PAM1")
PULLEY_B_M = 0.090
PULLEY_R_M = 0.012
PULLEY_PSI0_RAD = math.radians(10.0)
PAM1_STROKE_M = 0.040  # 20 % of the DMSP-20-200N's nominal length over [0, 47.7) deg

# joint viscosity, N m s/rad: the relaxed human arm (shoulder ~0.5-1, elbow ~0.2-0.4 in the literature on
# passive joint impedance) plus bearings, the PAM1 cable and the muscle fittings (README "Damping")
JOINT_DAMPING_NMS = (1.2, 1.2, 0.6)
# exoskeleton links (our estimates: aluminium links, cuffs, valves' fittings; README "Masses")
EXO_LINK1_KG = 1.2
EXO_LINK2_KG = 0.9
EXO_LINK3_KG = 0.5
# Winter, Biomechanics and Motor Control of Human Movement, 4th ed., Table 4.1
WINTER_UPPER_ARM = dict(mass=0.028, com=0.436, rg=0.322)
WINTER_FOREARM_HAND = dict(mass=0.022, com=0.682, rg=0.468)
LONGITUDINAL_RG = dict(upper_arm=0.158, forearm_hand=0.121)  # de Leva 1996 (longitudinal radii)

OVERRIDE_KEYS = {
    "force_scale": (0.2, 3.0),
    "hysteresis_scale": (0.0, 5.0),
    "payload_kg": (0.0, 5.0),
    "valve_delay_s": (0.0, 0.2),
    "valve_tau_scale": (0.2, 5.0),
    # damping studies (README "Damping"): scale the joint viscosity and the muscles' viscous element (c1, c2),
    # and turn on the air's compressibility in muscle and line (polytropic index; 0 = off, the default)
    "joint_damping_scale": (0.0, 5.0),
    "muscle_damping_scale": (0.0, 50.0),
    "air_polytropic_n": (0.0, 1.4),
}
# tubing from each valve to its muscle [ours]: 1 m of 4 mm bore hose (Festo PUN-6), 12.6 cm^3
LINE_VOLUME_M3 = math.pi * 0.002**2 * 1.0


def triangle_from_lengths(
    phi_rad: float, length_long_m: float, length_short_m: float, theta_max_rad: float
) -> tuple[float, float]:
    """(a, b) of the PAM triangle whose pivot distance is `length_long_m` at theta = 0 and `length_short_m`
    at `theta_max_rad`, with L^2 = a^2 + b^2 + 2ab cos(theta + Phi)."""
    l0, l1 = length_long_m**2, length_short_m**2
    ab = (l0 - l1) / (2.0 * (math.cos(phi_rad) - math.cos(theta_max_rad + phi_rad)))
    s2 = l0 - 2.0 * ab * math.cos(phi_rad)  # a^2 + b^2
    apb = math.sqrt(s2 + 2.0 * ab)
    bma = math.sqrt(s2 - 2.0 * ab)
    return (apb - bma) / 2.0, (apb + bma) / 2.0


def _pulley_anchor_radius() -> float:
    """Anchor radius a1 that gives PAM1 its stroke over the abduction range (bisection)."""
    lo, hi = 0.01, 0.2
    th = math.radians(Q_MAX_DEG[0])
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        g = PulleyGeometry(mid, PULLEY_B_M, PULLEY_R_M, PULLEY_PSI0_RAD)
        if g.length(0.0) - g.length(th) > PAM1_STROKE_M:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class Pam3Dimensions:
    """Lengths of seed 000 eq. 8 (m) for one sizing, and what was clamped to the mechanism's range."""

    L0: float
    L1: float
    L2: float
    L3: float
    clamped: tuple[str, ...]


def dimensions(sizing: Sizing) -> Pam3Dimensions:
    clamped = []
    l1 = sizing.shoulder_width_mm
    if not (L1_RANGE_MM[0] <= l1 <= L1_RANGE_MM[1]):
        clamped.append("shoulder_width_mm")
        l1 = min(max(l1, L1_RANGE_MM[0]), L1_RANGE_MM[1])
    l2 = sizing.upper_arm_length_mm
    if not (L2_RANGE_MM[0] <= l2 <= L2_RANGE_MM[1]):
        clamped.append("upper_arm_length_mm")
        l2 = min(max(l2, L2_RANGE_MM[0]), L2_RANGE_MM[1])
    return Pam3Dimensions(L0_M, l1 / 1000.0, l2 / 1000.0, sizing.forearm_length_mm / 1000.0, tuple(clamped))


def seed_fk_eq8(q: np.ndarray, L0: float, L1: float, L2: float, L3: float) -> np.ndarray:
    """Seed 000 eq. 8, literally, in the seed's base frame {O}: (3,) m."""
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s2, c2 = math.sin(q[1]), math.cos(q[1])
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    x = L0 * c1 + L2 * c2 * s1 - L3 * s1 * s2 * s3 + L3 * s1 * c2 * c3
    y = L0 * s1 - L2 * c1 * c2 + L3 * c1 * s2 * s3 - L3 * c1 * c2 * c3
    z = L2 * s2 + L3 * c2 * s3 + L3 * c3 * s2 + L1
    return np.array([x, y, z])


@jit  # the active modes evaluate the kinematics every control step
def _fk_jac_kernel(c, q, x_out, J_out, want_jac):  # pragma: no cover - compiled
    """c = (L0, L1, L2, L3, base x, y, z); writes the hand (3,) m and, if want_jac, its Jacobian (3, 3)."""
    L0 = c[0]
    L1 = c[1]
    L2 = c[2]
    L3 = c[3]
    s1 = math.sin(q[0])
    c1 = math.cos(q[0])
    s2 = math.sin(q[1])
    c2 = math.cos(q[1])
    s23 = math.sin(q[1] + q[2])
    c23 = math.cos(q[1] + q[2])
    reach = L2 * c2 + L3 * c23
    x_out[0] = c[4] + L1 + L2 * s2 + L3 * s23
    x_out[1] = c[5] + L0 * c1 + s1 * reach
    x_out[2] = c[6] + L0 * s1 - c1 * reach
    if want_jac:
        dreach2 = -L2 * s2 - L3 * s23
        dreach3 = -L3 * s23
        J_out[0, 0] = 0.0
        J_out[0, 1] = reach
        J_out[0, 2] = L3 * c23
        J_out[1, 0] = -L0 * s1 + c1 * reach
        J_out[1, 1] = s1 * dreach2
        J_out[1, 2] = s1 * dreach3
        J_out[2, 0] = L0 * c1 + s1 * reach
        J_out[2, 1] = -c1 * dreach2
        J_out[2, 2] = -c1 * dreach3


class Pam3Kinematics:
    """Hand position of pam3 in the world frame (seed 000 eq. 8 rotated to z up) and its Jacobian.

    `fk(q: (3,) rad) -> (3,) m`, `jacobian(q) -> (3, 3) m/rad` return fresh arrays; `fk_jac_into(q, x, J)`
    writes both into caller-owned arrays and allocates nothing (the 1 kHz path of the active modes; one
    compiled call when numba is there). Pure numpy/math.
    """

    dof = 3

    def __init__(self, sizing: Sizing | None = None, dims: Pam3Dimensions | None = None):
        self.dims = dims if dims is not None else dimensions(sizing or Sizing())
        self.base = BASE_POS_M.copy()
        d = self.dims
        self._c = np.array([d.L0, d.L1, d.L2, d.L3, *self.base], dtype=float)
        self._J = np.zeros((3, 3))
        self.fk_jac_into(
            np.zeros(3), np.zeros(3), self._J
        )  # compile (or load the cache) now, not in the loop

    def fk_jac_into(self, q: np.ndarray, x_out: np.ndarray, J_out: np.ndarray) -> None:
        """Write the hand (3,) m and the Jacobian (3, 3) m/rad; q a float64 (3,) array. Allocates nothing."""
        _fk_jac_kernel(self._c, q, x_out, J_out, True)

    def fk_into(self, q: np.ndarray, x_out: np.ndarray) -> None:
        _fk_jac_kernel(self._c, q, x_out, self._J, False)

    @staticmethod
    def _as_q(q) -> np.ndarray:
        qa = np.ascontiguousarray(np.asarray(q, dtype=float).reshape(-1))
        if qa.shape != (3,):
            raise ValueError(f"q must have shape (3,), got {qa.shape}")
        return qa

    def fk(self, q: np.ndarray) -> np.ndarray:
        x = np.empty(3)
        self.fk_into(self._as_q(q), x)
        return x

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        x = np.empty(3)
        J = np.empty((3, 3))
        self.fk_jac_into(self._as_q(q), x, J)
        return J


def pam_actuation(
    dt: float = 0.001,
    *,
    force_scale: float = 1.0,
    hysteresis_scale: float = 1.0,
    valve_delay_s: float = 0.02,
    valve_tau_scale: float = 1.0,
    muscle_damping_scale: float = 1.0,
    air_polytropic_n: float = 0.0,
) -> PamActuation:
    """The three muscles, their geometry and valves (README "PAM1", "PAM2 and PAM3", "Valves", "Damping")."""
    a2, b2 = triangle_from_lengths(PHI2_RAD, *PAM2_LENGTHS_M, math.radians(Q_MAX_DEG[1]))
    a3, b3 = triangle_from_lengths(PHI3_RAD, *PAM3_LENGTHS_M, math.radians(Q_MAX_DEG[2]))
    geoms = (
        PulleyGeometry(_pulley_anchor_radius(), PULLEY_B_M, PULLEY_R_M, PULLEY_PSI0_RAD),
        TriangleGeometry(a2, b2, PHI2_RAD),
        TriangleGeometry(a3, b3, PHI3_RAD),
    )
    ms = muscle_damping_scale
    muscles = (
        DMSP20(0.200, c1=150.0 * ms, c2=400.0 * ms),
        DMSP20(0.150, c1=150.0 * ms, c2=400.0 * ms),
        DMSP10(0.200, c1=60.0 * ms, c2=160.0 * ms),
    )
    ts = valve_tau_scale
    # fill / exhaust time constants: the volume ordering is physical (PAM1 > PAM2 > PAM3), the common scale
    # is calibrated against seed 000 Table 3 (README "Valves and lines")
    air = dict(line_volume_m3=LINE_VOLUME_M3, polytropic_n=air_polytropic_n)
    valves = (
        ValveParams(valve_delay_s, 0.084 * ts, 0.120 * ts, **air),
        ValveParams(valve_delay_s, 0.072 * ts, 0.102 * ts, **air),
        ValveParams(valve_delay_s, 0.048 * ts, 0.072 * ts, **air),
    )
    return PamActuation(
        muscles, geoms, valves, dt=dt, force_scale=force_scale, hysteresis_scale=hysteresis_scale
    )


def _segment_inertia(mass: float, length: float, rg: float, rg_long: float) -> list[float]:
    it = mass * (rg * length) ** 2
    return [it, it, mass * (rg_long * length) ** 2]


def _check_overrides(overrides: dict) -> dict:
    out = {}
    for k, v in overrides.items():
        if k not in OVERRIDE_KEYS:
            raise ValueError(f"unknown pam3 plant override {k!r}; valid: {sorted(OVERRIDE_KEYS)}")
        lo, hi = OVERRIDE_KEYS[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"pam3 plant override {k!r} must be a number in [{lo}, {hi}], got {v!r}")
        if not (lo <= v <= hi):
            raise ValueError(f"pam3 plant override {k!r} must be in [{lo}, {hi}], got {v}")
        if k == "air_polytropic_n" and 0.0 < v < 1.0:
            raise ValueError(
                f"pam3 plant override 'air_polytropic_n' must be 0 (off) or in [1, 1.4], got {v}"
            )
        out[k] = float(v)
    return out


def build_spec(
    sizing: Sizing, payload_kg: float = 0.0, joint_damping_scale: float = 1.0
) -> tuple[mujoco.MjSpec, Pam3Dimensions]:
    """The pam3 MjSpec resized for `sizing` (not compiled)."""
    dims = dimensions(sizing)
    spec = mujoco.MjSpec.from_file(str(MODEL_DIR / "scene.xml"))
    L0, L1, L2, L3 = dims.L0, dims.L1, dims.L2, dims.L3
    M = sizing.body_mass_kg

    link1 = spec.body("link1")
    link1.explicitinertial = True
    link1.mass = EXO_LINK1_KG
    link1.ipos = [L1 / 2, L0 / 2 + 0.02, 0.0]
    link1.inertia = [
        EXO_LINK1_KG * (L0**2 + 0.05**2) / 3,
        EXO_LINK1_KG * (L1**2 + 0.05**2) / 12,
        EXO_LINK1_KG * (L1**2 + L0**2) / 12,
    ]
    spec.geom("link1_frame").fromto = [0, 0, 0, L1, L0, 0]

    link2 = spec.body("link2")
    link2.pos = [L1, L0, 0.0]
    link2.explicitinertial = True
    link2.mass = EXO_LINK2_KG
    link2.ipos = [0.0, 0.0, -L2 / 2]
    link2.inertia = [EXO_LINK2_KG * L2**2 / 12, EXO_LINK2_KG * L2**2 / 12, EXO_LINK2_KG * 0.03**2 / 2]
    spec.geom("link2_bar").fromto = [0, 0, 0, 0, 0, -L2]

    ua = spec.body("patient_upper_arm")
    m_ua = WINTER_UPPER_ARM["mass"] * M
    c_ua = WINTER_UPPER_ARM["com"] * L2
    ua.pos = [0.0, 0.0, -c_ua]
    ua.explicitinertial = True
    ua.mass = m_ua
    ua.ipos = [0.0, 0.0, 0.0]
    ua.inertia = _segment_inertia(m_ua, L2, WINTER_UPPER_ARM["rg"], LONGITUDINAL_RG["upper_arm"])
    spec.geom("upper_arm_skin").fromto = [0, 0, c_ua, 0, 0, c_ua - L2]

    link3 = spec.body("link3")
    link3.pos = [0.0, 0.0, -L2]
    link3.explicitinertial = True
    link3.mass = EXO_LINK3_KG
    link3.ipos = [0.0, 0.0, -L3 / 2]
    link3.inertia = [EXO_LINK3_KG * L3**2 / 12, EXO_LINK3_KG * L3**2 / 12, EXO_LINK3_KG * 0.03**2 / 2]
    spec.geom("link3_bar").fromto = [0, 0, 0, 0, 0, -L3]

    fh = spec.body("patient_forearm_hand")
    m_fh = WINTER_FOREARM_HAND["mass"] * M
    c_fh = WINTER_FOREARM_HAND["com"] * L3
    fh.pos = [0.0, 0.0, -c_fh]
    fh.explicitinertial = True
    fh.mass = m_fh
    fh.ipos = [0.0, 0.0, 0.0]
    fh.inertia = _segment_inertia(m_fh, L3, WINTER_FOREARM_HAND["rg"], LONGITUDINAL_RG["forearm_hand"])
    spec.geom("forearm_skin").fromto = [0, 0, c_fh, 0, 0, c_fh - L3]

    spec.site("hand").pos = [0.0, 0.0, -L3]
    for name, damping in zip(JOINT_NAMES, JOINT_DAMPING_NMS, strict=True):
        spec.joint(name).damping = [damping * joint_damping_scale, 0.0, 0.0]
    if payload_kg > 0:
        pl = link3.add_body(name="payload", pos=[0.0, 0.0, -L3])
        pl.explicitinertial = True
        pl.mass = payload_kg
        pl.inertia = [payload_kg * 1e-4] * 3
        pl.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.03, 0, 0],
            group=2,
            contype=0,
            conaffinity=0,
            density=0,
            rgba=[0.3, 0.3, 0.3, 1],
        )
    return spec, dims


def build(sizing: Sizing, overrides: dict | None = None):
    """Registry builder: `(MjModel, PamActuation, PlantDescription)` for `sizing` and `[plant]` overrides."""
    ov = _check_overrides(dict(overrides or {}))
    spec, dims = build_spec(sizing, ov.get("payload_kg", 0.0), ov.get("joint_damping_scale", 1.0))
    model = spec.compile()
    dt = float(model.opt.timestep)
    act = pam_actuation(
        dt,
        force_scale=ov.get("force_scale", 1.0),
        hysteresis_scale=ov.get("hysteresis_scale", 1.0),
        valve_delay_s=ov.get("valve_delay_s", 0.02),
        valve_tau_scale=ov.get("valve_tau_scale", 1.0),
        muscle_damping_scale=ov.get("muscle_damping_scale", 1.0),
        air_polytropic_n=ov.get("air_polytropic_n", 0.0),
    )
    desc = PlantDescription(
        device="pam3",
        joint_names=JOINT_NAMES,
        q_min=model.jnt_range[:, 0].copy(),
        q_max=model.jnt_range[:, 1].copy(),
        actuator_kind="valve_voltage",
        u_min=act.u_min.copy(),
        u_max=act.u_max.copy(),
        control_period_s=dt,
        qdot_max=np.array([2.0, 2.0, 3.0]),
        extra={
            "hand_site": "hand",
            "sizing": sizing.as_dict(),
            "sizing_clamped": list(dims.clamped),
            "lengths_m": {"L0": dims.L0, "L1": dims.L1, "L2": dims.L2, "L3": dims.L3},
            "muscles": [m.model for m in act.muscles],
            "pressure_max_mpa": 0.6,
            "pull_direction": [1, 1, 1],
            "overrides": ov,
        },
    )
    return model, act, desc


register_device("pam3", build, kinematics=lambda sizing: Pam3Kinematics(sizing))
