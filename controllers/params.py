"""Every parameter a therapist or a scenario file can set on a control mode: one table, read by the laws that
check them and by `GET /api/v1/meta`, from
which the web app takes names, units, valid ranges and descriptions.

    PARAMS["K1"].lo, .hi, .lo_open, .hi_open     the valid range (what the law accepts)
    PARAMS["K1"].unit, .description, .laws      what it is, and which law uses it
    check_number("K1", v)                       v as a float, or ValueError naming it and its range
    check_vector("Gamma", v, n)                 one number or n numbers as an (n,) array, checked alike

The one validation helper of every law (controllers.pid, dim_ap, mfa_filter, admittance, mfasmc,
resistance, modes): a name the table does not hold (an output limit, the control period) is checked the
same way with its bounds given.

Defaults are not here: they depend on the device (`controllers.modes` builds them; the meta endpoint reports
them per device, mode and controller). A bound another parameter sets (MFASMC's q < 1/T, phi2_min < phi2_0)
is checked by the law itself and said in the description.

numpy and the standard library only.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Param:
    name: str
    unit: str
    lo: float
    hi: float
    description: str
    laws: tuple[str, ...]
    lo_open: bool = False
    hi_open: bool = False
    #: "scalar", "per_joint" (one number for every joint, or one per joint), "vector3" (x, y, z) or "integer"
    shape: str = "scalar"

    def range_text(self) -> str:
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"

    def contains(self, v: float) -> bool:
        return (v > self.lo if self.lo_open else v >= self.lo) and (
            v < self.hi if self.hi_open else v <= self.hi
        )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["laws"] = list(self.laws)
        return d


def _p(name: str, unit: str, lo: float, hi: float, description: str, laws: Iterable[str], **kw: Any) -> Param:
    return Param(name, unit, float(lo), float(hi), description, tuple(laws), **kw)


PARAMS: dict[str, Param] = {
    p.name: p
    for p in (
        # passive: joint PID (seed 000 section 4.1)
        _p(
            "kp",
            "V/deg or N m/rad",
            0,
            1e6,
            "proportional gain on the joint error (V per deg on the PAM device, "
            "N m per rad on the motor devices)",
            ["pid"],
            shape="per_joint",
        ),
        _p(
            "ki",
            "V/(deg s) or N m/(rad s)",
            0,
            1e6,
            "integral gain on the joint error",
            ["pid"],
            shape="per_joint",
        ),
        _p(
            "kd",
            "V s/deg or N m s/rad",
            0,
            1e6,
            "derivative gain on the joint error",
            ["pid"],
            shape="per_joint",
        ),
        _p("d_filter_s", "s", 0, 1, "time constant of the derivative's low-pass filter", ["pid"]),
        # passive: DIM+AP hysteresis compensation (seed 000 eq. 31-36)
        _p(
            "n_operators",
            "1",
            1,
            32,
            "number of play operators of the hysteresis model (seed 000: 6)",
            ["dim_ap"],
            shape="integer",
        ),
        _p(
            "gamma",
            "1",
            0,
            2,
            "projection gain of the weight update (seed 000 eq. 36)",
            ["dim_ap"],
            lo_open=True,
            hi_open=True,
        ),
        _p(
            "eps",
            "1",
            0,
            1e3,
            "regularisation of the weight update's normalisation (seed 000 eq. 36)",
            ["dim_ap"],
            lo_open=True,
        ),
        # active and resistance: MFA filter of tau_h -> admittance -> MFASMC (seed 001)
        _p(
            "sigma",
            "1",
            0,
            1,
            "step factor of the MFA filter of the interaction torque (seed 001 eq. 33; 0.05)",
            ["mfa_filter"],
            lo_open=True,
        ),
        _p(
            "K1",
            "N/m",
            0,
            1e5,
            "stiffness pulling the hand back to the path (seed 001 eq. 29); 0 leaves the hand "
            "free to leave the path",
            ["admittance"],
        ),
        _p(
            "K2",
            "N s/m",
            0,
            1e4,
            "damping of the hand's motion (seed 001 eq. 29)",
            ["admittance"],
            lo_open=True,
        ),
        _p(
            "F_g",
            "N",
            -100,
            100,
            "compensation force at the hand, world frame, z up; F_g[2] > 0 supports the arm "
            "(seed 001's F_gy)",
            ["admittance"],
            shape="vector3",
        ),
        _p(
            "qdot_max",
            "rad/s",
            0,
            50,
            "speed cap of the admittance's joint-speed target",
            ["admittance"],
            lo_open=True,
            shape="per_joint",
        ),
        _p(
            "tau_deadband_nm",
            "N m",
            0,
            5,
            "noise floor of the filtered interaction torque's norm (0: the seed's law)",
            ["admittance"],
        ),
        _p(
            "Gamma",
            "1",
            0,
            1e4,
            "MFASMC's per-joint weights of the sliding variable (seed 001 eq. 15)",
            ["mfasmc"],
            lo_open=True,
            shape="per_joint",
        ),
        _p(
            "mu",
            "1",
            0,
            1e6,
            "MFASMC's pseudo-gradient update weight (seed 001 eq. 12)",
            ["mfasmc"],
            lo_open=True,
        ),
        _p("eta", "1", 0, 2, "MFASMC's pseudo-gradient step (seed 001 eq. 12)", ["mfasmc"], lo_open=True),
        _p(
            "lambda", "1", 0, 1e6, "MFASMC's control-input weight (seed 001 eq. 16)", ["mfasmc"], lo_open=True
        ),
        _p("rho", "1", 0, 1, "MFASMC's control step (seed 001 eq. 16)", ["mfasmc"], lo_open=True),
        _p(
            "q",
            "1/s",
            0,
            1e6,
            "sliding-mode reaching rate; below 1/T (seed 001 eq. 15)",
            ["mfasmc"],
            lo_open=True,
            hi_open=True,
        ),
        _p(
            "epsilon",
            "1/s",
            0,
            1e4,
            "sliding-mode switching gain; below (2 - q T) delta / T (seed 001 eq. 15)",
            ["mfasmc"],
        ),
        _p(
            "delta",
            "rad/s",
            0,
            10,
            "boundary layer of the sliding mode's saturation (seed 001's sign replaced)",
            ["mfasmc"],
            lo_open=True,
        ),
        _p(
            "phi1_0", "1", -10, 10, "initial value of the first pseudo-gradient (seed 001 eq. 12)", ["mfasmc"]
        ),
        _p(
            "phi2_0",
            "rad/s per N m",
            0,
            1e3,
            "initial pseudo-gradient of the input, per joint",
            ["mfasmc"],
            lo_open=True,
            shape="per_joint",
        ),
        _p(
            "phi2_min",
            "rad/s per N m",
            0,
            1e3,
            "reset floor of the input's pseudo-gradient; below phi2_0",
            ["mfasmc"],
            shape="per_joint",
        ),
        # the modes
        _p("bumpless_s", "s", 0, 10, "time over which a mode switch or a gain change blends in", ["modes"]),
        _p(
            "limit_margin_deg",
            "deg",
            0,
            30,
            "margin inside each joint limit where the active modes stop driving toward it",
            ["modes"],
        ),
        _p(
            "resistance_n",
            "N",
            0,
            100,
            "resistance against the patient's progress along the path (resistance mode)",
            ["modes"],
        ),
        _p(
            "support_pct",
            "%",
            0,
            100,
            "arm-weight support: the share of the patient's arm that F_g's vertical "
            "component carries (100 %: the arm feels weightless; sim.devices.arm_support_force_n); sets F_g, so "
            "the two are not given together",
            ["modes"],
        ),
    )
}


def _bounds(
    name: str, lo: float | None, hi: float | None, lo_open: bool | None, hi_open: bool | None
) -> tuple[float, float, bool, bool]:
    """The range to check `name` against: the table's, with any bound given explicitly taking its place (a
    bound another parameter sets); a name outside the table must give both bounds."""
    p = PARAMS.get(name)
    if p is None:
        if lo is None or hi is None:
            raise KeyError(f"{name!r} is not in controllers.params.PARAMS: give its bounds")
        return (
            float(lo),
            float(hi),
            False if lo_open is None else lo_open,
            False if hi_open is None else hi_open,
        )
    return (
        p.lo if lo is None else float(lo),
        p.hi if hi is None else float(hi),
        p.lo_open if lo_open is None else lo_open,
        p.hi_open if hi_open is None else hi_open,
    )


def _range_text(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def _outside(f: float, lo: float, hi: float, lo_open: bool, hi_open: bool) -> bool:
    return (f <= lo if lo_open else f < lo) or (f >= hi if hi_open else f > hi)


def check_number(
    name: str,
    v: object,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool | None = None,
    hi_open: bool | None = None,
) -> float:
    """v as a float within the table's range for `name` (or the bounds given, for a bound another parameter
    sets, or a name the table does not hold); ValueError naming the parameter and the range otherwise."""
    lo, hi, lo_open, hi_open = _bounds(name, lo, hi, lo_open, hi_open)
    rng = _range_text(lo, hi, lo_open, hi_open)
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} = {v!r} must be a finite number in {rng}")
    f = float(v)
    if not math.isfinite(f):
        raise ValueError(f"{name} = {v!r} must be a finite number in {rng}")
    if _outside(f, lo, hi, lo_open, hi_open):
        raise ValueError(f"{name} = {v!r} is outside {rng}")
    return f


def check_vector(
    name: str,
    v: object,
    n: int | None = None,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool | None = None,
    hi_open: bool | None = None,
) -> npt.NDArray[np.float64]:
    """v (one number, or a flat list of numbers) as a float array, each entry within the range (as
    `check_number`); with `n`, one number is broadcast to n entries and any other count than 1 or n is
    refused. ValueError naming the parameter otherwise."""
    lo, hi, lo_open, hi_open = _bounds(name, lo, hi, lo_open, hi_open)
    rng = _range_text(lo, hi, lo_open, hi_open)
    if isinstance(v, (bool, np.bool_, str, bytes, dict)) or (
        isinstance(v, (list, tuple)) and any(isinstance(x, (bool, np.bool_, str, bytes)) for x in v)
    ):
        raise ValueError(f"{name} = {v!r} must be a number or a list of numbers in {rng}")
    try:
        a = np.atleast_1d(np.asarray(v, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {v!r} must be a number or a list of numbers in {rng}") from None
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"{name} = {v!r} must be a number or a flat, non-empty list of numbers in {rng}")
    if n is not None:
        if a.size == 1:
            a = np.full(n, a[0])
        elif a.size != n:
            raise ValueError(f"{name} must have {n} numbers (one per joint) or one for all, got {a.size}")
    bad = [float(x) for x in a if not math.isfinite(x) or _outside(float(x), lo, hi, lo_open, hi_open)]
    if bad:
        raise ValueError(f"{name} = {a.tolist()!r} has entries outside {rng}: {bad}")
    return a


__all__ = ["PARAMS", "Param", "check_number", "check_vector"]
