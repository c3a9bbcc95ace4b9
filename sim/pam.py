"""PAM actuation of the `pam3` exoskeleton (seed 000 sections 1-2): valve, muscle, geometry, hysteresis.

One `PamActuation` drives every joint of a PAM device through the actuation hook that
`sim.mujoco_plant.MujocoPlant` calls each control period:

    tau = actuation.torque(u, q, qdot, dt)     # u: (dof,) V, q: (dof,) rad, qdot: (dof,) rad/s -> (dof,) N m

For each joint i, in order:

1. Valve and line (Festo VPPM-6L-L-1, 0-10 V -> 0-0.6 MPa): the set pressure u/10 * 0.6 MPa reaches the
   muscle after a transport delay `delay_s` and a first-order lag whose time constant differs for filling
   (`tau_fill_s`) and exhausting (`tau_exhaust_s`) - first order plus dead time, asymmetric.
2. Geometry: the muscle's pivot-to-pivot (or cable path) length L(theta) and its moment arm
   l(theta) = -dL/dtheta (virtual work). Contraction x = L(0) - L(theta) + x0, contraction rate
   xdot = l * thetadot. PAM2/PAM3 sit in a triangle (eq. 4-5, with the arccos of the errata):
   L = sqrt(a^2 + b^2 - 2ab cos(180 deg - theta - Phi)), l = a b sin(theta + Phi) / L. PAM1 pulls a cable
   over a fixed pulley (eq. 24's tangent length sqrt(a^2 + b^2 - r^2 - 2ab cos beta) plus the wrap on the
   pulley); see `PulleyGeometry`.
3. Three-element muscle force (eq. 9-10), p in MPa, x in m, xdot in m/s, F in N:
   F = (f1 + f2 p) - (c1 + c2 p) xdot - (k11 + k12 p) x - (k21 + k22 p) x^2 - (h0 + h1 p) z
   where the last term is our hysteresis element: braid-on-bladder friction whose direction z in [-1, 1]
   follows a Dahl (exponential pre-sliding) law in the contraction x with pre-sliding length `presliding_m`.
   It is rate independent on its own; with the valve lag and the muscle's viscous term the joint's
   valve-voltage -> angle loop widens with frequency (seed 000 Fig. 12). PAMs only pull: F = max(F, 0).
   Optional air compressibility (off by default, `ValveParams.polytropic_n` = 0): the muscle's volume
   V(x) = V0 + V_line + int_0^x A dx' with the effective area A(x) = dF/dp = f2 - k12 x - k22 x^2 (virtual
   work, F = p dV/dx), and a contraction changes the pressure by dp = -n (p + p_atm) A dx / V on top of the
   valve's lag: a gas spring that the valve relaxes (a Maxwell spring-damper at the joint).
4. Joint torque tau = F * l(theta) * force_scale (the PAM lifts its joint; gravity returns it).

The per-step arithmetic runs in one compiled kernel (numba) over preallocated arrays: the hook costs about a
microsecond per call. The arrays returned by `torque()` are owned by the actuation and overwritten by the
next call; `state()` returns a copy.

Must not import `backend`, nor `controllers` beyond its jit helper (`controllers._jit`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controllers._jit import drop_stale_cache, jit
from sim import _torque_sum
from sim._torque_sum import interaction_torque, torque_sum

drop_stale_cache(__file__, _torque_sum.__file__)  # the step kernel inlines the torque sum's kernels

__all__ = [
    "PamMuscle",
    "TriangleGeometry",
    "PulleyGeometry",
    "ValveParams",
    "PamActuation",
    "DMSP20",
    "DMSP10",
    "festo_muscle",
]

P_MAX_MPA = 0.6
U_MAX_V = 10.0


# ----------------------------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class PamMuscle:
    """Three-element model of one Festo DMSP muscle (eq. 9-10) plus its friction (hysteresis) element.

    Units: p in MPa, contraction x in m, xdot in m/s, forces in N. `f1` N, `f2` N/MPa, `c1` N s/m,
    `c2` N s/(m MPa), `k11` N/m, `k12` N/(m MPa), `k21` N/m^2, `k22` N/(m^2 MPa), `h0` N, `h1` N/MPa,
    `presliding_m` m.
    """

    model: str
    nominal_length_m: float
    f1: float
    f2: float
    c1: float
    c2: float
    k11: float
    k12: float
    k21: float
    k22: float
    h0: float
    h1: float
    presliding_m: float
    volume_m3: float = 0.0  # internal volume at zero contraction (used only with air compressibility)

    def __post_init__(self) -> None:
        if not (0.0 <= self.volume_m3 <= 0.01):
            raise ValueError(f"volume_m3 must be in [0, 0.01] m^3, got {self.volume_m3}")
        if not (0.01 <= self.nominal_length_m <= 2.0):
            raise ValueError(f"nominal_length_m must be in [0.01, 2] m, got {self.nominal_length_m}")
        if self.presliding_m <= 0:
            raise ValueError(f"presliding_m must be > 0 m, got {self.presliding_m}")
        for name in ("f1", "f2", "c1", "c2", "k11", "k12", "k21", "k22", "h0", "h1"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v}")

    def static_force(self, p_mpa: float, x_m: float) -> float:
        """Force of the contractile and spring elements only (no damping, no friction), N."""
        p, x = p_mpa, x_m
        return (self.f1 + self.f2 * p) - (self.k11 + self.k12 * p) * x - (self.k21 + self.k22 * p) * x * x


def festo_muscle(
    model: str,
    nominal_length_m: float,
    f_max_n: float,
    *,
    threshold_mpa: float = 0.02,
    max_contraction: float = 0.25,
    curvature: float = 0.6,
    k11: float = 1000.0,
    c1: float = 150.0,
    c2: float = 400.0,
    friction_fraction: float = 0.06,
    presliding_m: float = 0.0008,
    volume_m3: float = 0.0,
) -> PamMuscle:
    """Three-element parameters that reproduce a DMSP datasheet's force curve.

    At 0.6 MPa: F(0) = `f_max_n`, F(max_contraction * L_n) = 0, and the convex Festo shape
    F/F0 = 1 - (1 + curvature) s + curvature s^2, s = x / x_max. The force rises from zero at
    `threshold_mpa` (the bladder's pre-tension). Friction h0 + h1 p is `friction_fraction` of F0 at 0.6 MPa.
    """
    x_max = max_contraction * nominal_length_m
    f2 = f_max_n / (P_MAX_MPA - threshold_mpa)
    f1 = -f2 * threshold_mpa
    k1_at_pmax = (1.0 + curvature) * f_max_n / x_max
    k2_at_pmax = -curvature * f_max_n / x_max**2
    k12 = (k1_at_pmax - k11) / P_MAX_MPA
    k21 = 0.0
    k22 = k2_at_pmax / P_MAX_MPA
    h_total = friction_fraction * f_max_n
    return PamMuscle(
        model=model,
        nominal_length_m=nominal_length_m,
        f1=f1,
        f2=f2,
        c1=c1,
        c2=c2,
        k11=k11,
        k12=k12,
        k21=k21,
        k22=k22,
        h0=0.1 * h_total,
        h1=0.9 * h_total / P_MAX_MPA,
        presliding_m=presliding_m,
        volume_m3=volume_m3,
    )


def _bore_volume(inner_diameter_m: float, nominal_length_m: float) -> float:
    """Internal volume of a DMSP at zero contraction: a cylinder of the bore (the 20 or 10 in DMSP-20/-10, mm)
    and the nominal length, m^3 [ours: the datasheet gives no volume]."""
    return math.pi * (0.5 * inner_diameter_m) ** 2 * nominal_length_m


def DMSP20(nominal_length_m: float, **kw) -> PamMuscle:
    """Festo DMSP-20-xxxN: about 1500 N at 0.6 MPa and zero contraction, 25 % maximum contraction."""
    kw.setdefault("volume_m3", _bore_volume(0.020, nominal_length_m))
    return festo_muscle(f"DMSP-20-{round(nominal_length_m * 1000)}N", nominal_length_m, 1500.0, **kw)


def DMSP10(nominal_length_m: float, **kw) -> PamMuscle:
    """Festo DMSP-10-xxxN: about 630 N at 0.6 MPa and zero contraction, 25 % maximum contraction."""
    kw.setdefault("c1", 60.0)
    kw.setdefault("c2", 160.0)
    kw.setdefault("volume_m3", _bore_volume(0.010, nominal_length_m))
    return festo_muscle(f"DMSP-10-{round(nominal_length_m * 1000)}N", nominal_length_m, 630.0, **kw)


@dataclass(frozen=True)
class TriangleGeometry:
    """PAM between two pivots at distances a and b from the joint axis (seed 000 Fig. 4, eq. 4-5, 26).

    The angle at the joint between the pivots is 180 deg - theta - Phi, so the pivot distance is
    L = sqrt(a^2 + b^2 + 2ab cos(theta + Phi)) and the moment arm l = -dL/dtheta = ab sin(theta + Phi) / L.
    """

    a_m: float
    b_m: float
    phi_rad: float
    x0_m: float = 0.0  # contraction at theta = 0 (0: the muscle hangs at its nominal length)

    def __post_init__(self) -> None:
        if not (0 < self.a_m < self.b_m):
            raise ValueError(f"need 0 < a_m < b_m, got a_m={self.a_m}, b_m={self.b_m}")
        if not (0 < self.phi_rad < math.pi / 2):
            raise ValueError(f"phi_rad must be in (0, pi/2), got {self.phi_rad}")

    def length(self, theta: float) -> float:
        a, b = self.a_m, self.b_m
        return math.sqrt(a * a + b * b + 2 * a * b * math.cos(theta + self.phi_rad))

    def moment_arm(self, theta: float) -> float:
        return self.a_m * self.b_m * math.sin(theta + self.phi_rad) / self.length(theta)

    def as_row(self) -> tuple[float, float, float, float, float]:
        return (0.0, self.a_m, self.b_m, self.phi_rad, 0.0)


@dataclass(frozen=True)
class PulleyGeometry:
    """Cable from the anchor A1 on link 1 over a fixed pulley to PAM1 on the back frame (seed 000 Fig. 2).

    In the frontal plane with the abduction axis O at the origin (lateral +u, up +w): the pulley of radius
    `r_m` is centred at P = (0, b) above O; the anchor A1 = a (cos(theta - psi0), sin(theta - psi0)) turns
    with the joint. The cable runs straight from A1 to its tangent point T on the pulley's lateral side,
    wraps over the top and leaves the pulley's medial side straight down to the muscle. Cable length
    L = |A1 T| + r * wrap (|A1 T| = sqrt(|P A1|^2 - r^2): seed eq. 24's d1), moment arm
    l = (A1 x (T - A1))_z / |A1 T| = -dL/dtheta.
    """

    a_m: float
    b_m: float
    r_m: float
    psi0_rad: float
    x0_m: float = 0.0

    def __post_init__(self) -> None:
        if not (0 < self.r_m < self.b_m and self.a_m > 0):
            raise ValueError(f"need a_m > 0 and 0 < r_m < b_m, got a={self.a_m}, b={self.b_m}, r={self.r_m}")

    def _geo(self, theta: float) -> tuple[float, float]:
        return _pulley_geo(self.a_m, self.b_m, self.r_m, self.psi0_rad, theta)

    def length(self, theta: float) -> float:
        return self._geo(theta)[0]

    def moment_arm(self, theta: float) -> float:
        return self._geo(theta)[1]

    def as_row(self) -> tuple[float, float, float, float, float]:
        return (1.0, self.a_m, self.b_m, self.psi0_rad, self.r_m)


@dataclass(frozen=True)
class ValveParams:
    """Proportional pressure valve and line: first order plus dead time, 0-10 V -> 0-0.6 MPa.

    `polytropic_n` = 0 (default) treats the air as incompressible: the muscle pressure follows the valve alone.
    With n in [1, 1.4] (isothermal .. adiabatic) the muscle's volume change moves its pressure too (see the
    module docstring); `line_volume_m3` is the tubing's volume added to the muscle's.
    """

    delay_s: float = 0.02
    tau_fill_s: float = 0.12
    tau_exhaust_s: float = 0.16
    p_max_mpa: float = P_MAX_MPA
    u_max_v: float = U_MAX_V
    line_volume_m3: float = 0.0
    polytropic_n: float = 0.0

    def __post_init__(self) -> None:
        if not (self.polytropic_n == 0.0 or 1.0 <= self.polytropic_n <= 1.4):
            raise ValueError(f"polytropic_n must be 0 (off) or in [1, 1.4], got {self.polytropic_n}")
        if not (0.0 <= self.line_volume_m3 <= 0.01):
            raise ValueError(f"line_volume_m3 must be in [0, 0.01] m^3, got {self.line_volume_m3}")
        if not (0 <= self.delay_s <= 1.0):
            raise ValueError(f"delay_s must be in [0, 1] s, got {self.delay_s}")
        for name in ("tau_fill_s", "tau_exhaust_s"):
            v = getattr(self, name)
            if not (1e-4 <= v <= 10.0):
                raise ValueError(f"{name} must be in [1e-4, 10] s, got {v}")


# ------------------------------------------------------------------------------------------------- kernels
@jit
def _pulley_geo(a, b, r, psi0, theta):  # pragma: no cover - compiled
    ax = a * math.cos(theta - psi0)
    ay = a * math.sin(theta - psi0)
    vx = ax
    vy = ay - b
    d2 = vx * vx + vy * vy
    d = math.sqrt(d2)
    s = math.sqrt(max(d2 - r * r, 1e-12))
    phi_t = math.atan2(vy, vx) + math.acos(min(r / d, 1.0))
    tx = r * math.cos(phi_t)
    ty = b + r * math.sin(phi_t)
    length = s + r * (math.pi - phi_t)
    arm = (ax * (ty - ay) - ay * (tx - ax)) / s
    return length, arm


@jit
def _geometry(g, theta):  # pragma: no cover - compiled
    """(length m, moment arm m) for one geometry row g = (kind, a, b, angle, r)."""
    if g[0] == 0.0:
        a = g[1]
        b = g[2]
        c = math.sqrt(a * a + b * b + 2.0 * a * b * math.cos(theta + g[3]))
        return c, a * b * math.sin(theta + g[3]) / c
    return _pulley_geo(g[1], g[2], g[4], g[3], theta)


# muscle row layout
(
    _F1,
    _F2,
    _C1,
    _C2,
    _K11,
    _K12,
    _K21,
    _K22,
    _H0,
    _H1,
    _DELTA,
    _L0,
    _X0,
    _TAUF,
    _TAUE,
    _PMAX,
    _UMAX,
    _VOL,
    _NPOLY,
) = range(19)
_NPAR = 19
P_ATM_MPA = 0.101325
# state row layout
_P, _Z, _XPREV, _INIT, _FORCE, _ARM, _X = range(7)
_NSTATE = 7


@jit
def _pam_step(par, geo, st, ring, idx, u, q, qdot, dt, fscale, hscale, tau):  # pragma: no cover - compiled
    n = par.shape[0]
    nd = ring.shape[1]
    for i in range(n):
        pr = par[i]
        s = st[i]
        ui = u[i]
        if not (ui > 0.0):  # also catches NaN: a vented valve
            ui = 0.0
        elif ui > pr[_UMAX]:
            ui = pr[_UMAX]
        p_set = ui / pr[_UMAX] * pr[_PMAX]
        if nd > 0:
            p_in = ring[i, idx]
            ring[i, idx] = p_set
        else:
            p_in = p_set
        p = s[_P]
        tau_v = pr[_TAUF] if p_in > p else pr[_TAUE]
        p = p + (p_in - p) * (1.0 - math.exp(-dt / tau_v))
        length, arm = _geometry(geo[i], q[i])
        x = pr[_L0] - length + pr[_X0]
        xdot = arm * qdot[i]
        if pr[_NPOLY] > 0.0:  # air compressibility: dp = -n (p + p_atm) dV / V, dV = A(x) dx (A in m^2)
            area = (pr[_F2] - pr[_K12] * x - pr[_K22] * x * x) * 1e-6
            vol = pr[_VOL] + (pr[_F2] * x - 0.5 * pr[_K12] * x * x - pr[_K22] * x * x * x / 3.0) * 1e-6
            p = p - pr[_NPOLY] * (p + P_ATM_MPA) * area * xdot * dt / vol
            if p < 0.0:
                p = 0.0
            elif p > pr[_PMAX]:
                p = pr[_PMAX]
        s[_P] = p
        z = s[_Z]
        if s[_INIT] == 0.0:
            s[_INIT] = 1.0
        else:
            dx = x - s[_XPREV]
            if dx > 0.0:
                z = 1.0 - (1.0 - z) * math.exp(-dx / pr[_DELTA])
            elif dx < 0.0:
                z = -1.0 + (1.0 + z) * math.exp(dx / pr[_DELTA])
        s[_Z] = z
        s[_XPREV] = x
        f = (
            (pr[_F1] + pr[_F2] * p)
            - (pr[_C1] + pr[_C2] * p) * xdot
            - (pr[_K11] + pr[_K12] * p) * x
            - (pr[_K21] + pr[_K22] * p) * x * x
            - hscale * (pr[_H0] + pr[_H1] * p) * z
        )
        f = f * fscale
        if not (f > 0.0):
            f = 0.0
        s[_FORCE] = f
        s[_ARM] = arm
        s[_X] = x
        tau[i] = f * arm
    idx += 1
    if idx >= nd:
        idx = 0
    return idx


@jit
def _pam_step_apply(
    par,
    geo,
    st,
    ring,
    ix,
    u,
    q,
    qdot,
    dt,
    fscale,
    hscale,
    tau,
    tp,
    jac,
    f,
    ext,
    tau_ext,
    tau_dist,
    noise,
    k,
    qfrc,
    tau_h,
):  # pragma: no cover - compiled
    """`_pam_step` and the plant's torque sum in one call (MujocoPlant's fast path for PAM devices). With
    ext > 0 the interaction torque first: tau_ext = tp + (J^T f if ext == 2), a non-finite tp entry counted
    as 0; then qfrc = tau + tau_ext + tau_dist, tau_h = tau_ext + noise[k]; ix[0] is the valve ring index.
    Returns False if tp was not finite (the plant raises)."""
    ok = interaction_torque(tp, jac, f, ext, tau_ext)
    ix[0] = _pam_step(par, geo, st, ring, ix[0], u, q, qdot, dt, fscale, hscale, tau)
    torque_sum(tau, tau_ext, tau_dist, noise, k, qfrc, tau_h)
    return ok


# ---------------------------------------------------------------------------------------------- actuation
@dataclass
class PamActuation:
    """Actuation hook for PAM devices: valve voltage (V) in, joint torque (N m) out.

    `muscles`, `geometries`, `valves`: one per joint. `force_scale` and `hysteresis_scale` scale the muscle
    force and its friction element (robustness runs, scenario `[plant]`). `dt` is the control period the
    valve delay line is sampled at (s).
    """

    muscles: tuple[PamMuscle, ...]
    geometries: tuple[TriangleGeometry | PulleyGeometry, ...]
    valves: tuple[ValveParams, ...]
    dt: float = 0.001
    force_scale: float = 1.0
    hysteresis_scale: float = 1.0
    kind: str = field(default="valve_voltage", init=False)

    def __post_init__(self) -> None:
        n = len(self.muscles)
        if n == 0 or len(self.geometries) != n or len(self.valves) != n:
            raise ValueError("muscles, geometries and valves need one entry per joint")
        if not (0.0 < self.force_scale <= 10.0):
            raise ValueError(f"force_scale must be in (0, 10], got {self.force_scale}")
        if not (0.0 <= self.hysteresis_scale <= 10.0):
            raise ValueError(f"hysteresis_scale must be in [0, 10], got {self.hysteresis_scale}")
        if not (1e-5 <= self.dt <= 0.1):
            raise ValueError(f"dt must be in [1e-5, 0.1] s, got {self.dt}")
        self.dof = n
        self.u_min = np.zeros(n)
        self.u_max = np.array([v.u_max_v for v in self.valves], dtype=float)
        self._par = np.zeros((n, _NPAR))
        self._geo = np.zeros((n, 5))
        for i, (m, g, v) in enumerate(zip(self.muscles, self.geometries, self.valves, strict=True)):
            self._geo[i] = g.as_row()
            self._par[i, : _DELTA + 1] = (
                m.f1,
                m.f2,
                m.c1,
                m.c2,
                m.k11,
                m.k12,
                m.k21,
                m.k22,
                m.h0,
                m.h1,
                m.presliding_m,
            )
            self._par[i, _L0] = g.length(0.0)
            self._par[i, _X0] = g.x0_m
            self._par[i, _TAUF] = v.tau_fill_s
            self._par[i, _TAUE] = v.tau_exhaust_s
            self._par[i, _PMAX] = v.p_max_mpa
            self._par[i, _UMAX] = v.u_max_v
            self._par[i, _VOL] = m.volume_m3 + v.line_volume_m3
            self._par[i, _NPOLY] = v.polytropic_n
            if v.polytropic_n > 0.0 and self._par[i, _VOL] <= 0.0:
                raise ValueError(
                    f"joint {i}: air compressibility (polytropic_n > 0) needs a muscle or line volume > 0"
                )
        delays = {round(v.delay_s / self.dt) for v in self.valves}
        nd = max(delays)
        # one ring for all joints: per-joint delays differing by less than a step are not distinguished
        self._ring = np.zeros((n, nd))
        self._st = np.zeros((n, _NSTATE))
        self._tau = np.zeros(n)
        self._ix = np.zeros(1, dtype=np.int64)
        self._fscale = float(self.force_scale)
        self._hscale = float(self.hysteresis_scale)
        self.reset()
        # compile now, not inside the first control period
        _pam_step(
            self._par,
            self._geo,
            self._st.copy(),
            self._ring.copy(),
            0,
            np.zeros(n),
            np.zeros(n),
            np.zeros(n),
            self.dt,
            1.0,
            1.0,
            np.zeros(n),
        )

    # -- hook interface
    def reset(self) -> None:
        """Vent every muscle and forget the valve line and friction history."""
        self._ring[:] = 0.0
        self._st[:] = 0.0
        self._tau[:] = 0.0
        self._ix[0] = 0

    def torque(self, u: np.ndarray, q: np.ndarray, qdot: np.ndarray, dt: float) -> np.ndarray:
        """Advance valves and friction by dt and return the joints' PAM torques, (dof,) N m (internal buffer)."""
        self._ix[0] = _pam_step(
            self._par,
            self._geo,
            self._st,
            self._ring,
            self._ix[0],
            u,
            q,
            qdot,
            dt,
            self._fscale,
            self._hscale,
            self._tau,
        )
        return self._tau

    def fused_args(self):
        """(kernel, leading arguments) of the compiled step that also sums the plant's torques; used by
        `MujocoPlant` to save a call per step. The kernel's remaining arguments are u, q, qdot, dt, fscale,
        hscale, tau, tp, jac, f, ext, tau_ext, tau_dist, noise, k, qfrc, tau_h (see `_pam_step_apply`)."""
        return _pam_step_apply, (self._par, self._geo, self._st, self._ring, self._ix)

    def state(self) -> np.ndarray:
        """Muscle pressures, (dof,) MPa (copy)."""
        return self._st[:, _P].copy()

    def safe_command(self) -> np.ndarray:
        """Vent every valve: (dof,) V of zeros."""
        return np.zeros(self.dof)

    # -- inspection (tests, README, plots)
    def forces(self) -> np.ndarray:
        """Muscle tensions of the last step, (dof,) N (copy)."""
        return self._st[:, _FORCE].copy()

    def moment_arms(self, q: np.ndarray) -> np.ndarray:
        """Moment arms at q, (dof,) m."""
        return np.array([g.moment_arm(float(qi)) for g, qi in zip(self.geometries, q, strict=True)])

    def contraction(self, q: np.ndarray) -> np.ndarray:
        """Muscle contraction at q, (dof,) m."""
        return np.array(
            [g.length(0.0) - g.length(float(qi)) + g.x0_m for g, qi in zip(self.geometries, q, strict=True)]
        )

    def set_scales(self, force_scale: float | None = None, hysteresis_scale: float | None = None) -> None:
        if force_scale is not None:
            if not (0.0 < force_scale <= 10.0):
                raise ValueError(f"force_scale must be in (0, 10], got {force_scale}")
            self._fscale = float(force_scale)
        if hysteresis_scale is not None:
            if not (0.0 <= hysteresis_scale <= 10.0):
                raise ValueError(f"hysteresis_scale must be in [0, 10], got {hysteresis_scale}")
            self._hscale = float(hysteresis_scale)


# --------------------------------------------------------------------------------------- open-loop analysis
def eq30_voltage(t_s: float, f_hz: float, amplitude_v: float = 2.5, offset_v: float = 2.6) -> float:
    """Seed 000 eq. 30: u = 2.5 sin(2 pi f t - pi/2) + 2.6 V (0.1-5.1 V, starting at the bottom)."""
    return amplitude_v * math.sin(2.0 * math.pi * f_hz * t_s - 0.5 * math.pi) + offset_v


def hysteresis_loop(plant, joint: int, f_hz: float, *, cycles: int = 3, others_v: float = 0.0):
    """Drive `joint` of a PAM plant open loop with eq. 30 (other valves at `others_v`) and return the last
    cycle: (u (n,) V, angle (n,) deg)."""
    desc = plant.describe()
    plant.reset()
    dt = desc.control_period_s
    n_cycle = int(round(1.0 / (f_hz * dt)))
    cmd = np.full(desc.dof, float(others_v))
    u = np.empty(n_cycle)
    y = np.empty(n_cycle)
    for k in range(cycles * n_cycle):
        cmd[joint] = eq30_voltage(k * dt, f_hz)
        plant.write(cmd)
        plant.step()
        j = k - (cycles - 1) * n_cycle
        if j >= 0:
            u[j] = cmd[joint]
            y[j] = math.degrees(plant.read().q[joint])
    return u, y


def loop_metrics(u: np.ndarray, y: np.ndarray, levels: int = 21) -> dict:
    """Width and asymmetry of one input-output loop (u rising then falling).

    width: descending minus ascending branch at the same input, on `levels` inputs inside the loop.
    `width_max` (unit of y), `width_pct` (% of the output range), `asymmetry`: mean distance between the
    loop and its 180-degree rotation about the loop's centre, in % of the output range (0 for a loop with the
    odd symmetry of a classical PI model)."""
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    k = int(np.argmax(u))
    ua, ya = u[: k + 1], y[: k + 1]
    ud, yd = u[k:][::-1], y[k:][::-1]
    oa, od = np.argsort(ua, kind="stable"), np.argsort(ud, kind="stable")
    lo, hi = float(u.min()), float(u.max())
    pad = 0.05 * (hi - lo)
    lv = np.linspace(lo + pad, hi - pad, levels)
    up = np.interp(lv, ua[oa], ya[oa])
    dn = np.interp(lv, ud[od], yd[od])
    width = dn - up
    rng = float(y.max() - y.min()) or 1.0
    uc = 0.5 * (lo + hi)
    yc = 0.5 * (float(y.max()) + float(y.min()))
    # rotated loop: ascending branch of the rotation is the descending branch mapped through the centre
    up_rot = 2 * yc - np.interp(2 * uc - lv, ud[od], yd[od])
    asym = float(np.mean(np.abs(up - up_rot))) / rng * 100.0
    return {
        "levels_v": lv,
        "width": width,
        "width_max": float(width.max()),
        "width_pct": float(width.max()) / rng * 100.0,
        "asymmetry_pct": asym,
        "y_min": float(y.min()),
        "y_max": float(y.max()),
    }
