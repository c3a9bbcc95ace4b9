"""Device registry: build a simulated exoskeleton from a device name and the patient's sizing.

    plant = make_plant("pam3", sizing=Sizing(body_mass_kg=80), seed=1)
    kin = kinematics("pam3", sizing)          # pure numpy fk(q) -> (3,) m, jacobian(q) -> (3, dof)

Each device module registers itself with `register_device(name, builder, kinematics=...)`:

- `builder(sizing: Sizing, overrides: dict) -> (mujoco.MjModel, actuation, PlantDescription)`. The builder
  consumes the device-specific keys of `overrides` (the scenario's `[plant]` table) and must raise
  `ValueError` naming any key it does not know. The actuation is the hook described in
  `sim.mujoco_plant` (`sim.pam.PamActuation`, `sim.motor.MotorActuation`).
- `kinematics(sizing) -> obj` with `fk(q) -> (3,) m` and `jacobian(q) -> (3, dof)` in the device's world
  frame (z up), the same numbers as the MuJoCo model's `hand` site. Without one, `kinematics()` falls back
  to a MuJoCo-backed evaluator.

Known device modules are imported on first use, so `make_plant("motor5")` works without importing
`sim.devices.motor5` first. Must not import `backend`.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

__all__ = [
    "Sizing",
    "register_device",
    "make_plant",
    "kinematics",
    "registered_devices",
    "device_names",
    "PLANT_KEYS",
]

# device name -> module that registers it (imported lazily; a module not written yet is skipped)
_KNOWN_MODULES = {
    "pam3": "sim.devices.pam3",
    "motor5": "sim.devices.motor5",
    "motor3": "sim.devices.motor5",
}

# plant-level overrides handled by MujocoPlant itself, not by the device builder
PLANT_KEYS = ("tau_h_noise_n", "sensor_lever_m")


@dataclass(frozen=True)
class Sizing:
    """The patient's measures that size the exoskeleton and the arm riding in it.

    Defaults are an average adult (1.72 m, 75 kg; segment lengths from Winter's ratios of stature:
    upper arm 0.186 H, forearm 0.146 H). `shoulder_width_mm` is the exoskeleton's shoulder adjustment L1
    (seed 000: 175-250 mm, set from the patient's chest depth). Devices clamp lengths to their own
    adjustment ranges and report it in `PlantDescription.extra["sizing_clamped"]`.
    """

    body_mass_kg: float = 75.0
    upper_arm_length_mm: float = 320.0
    forearm_length_mm: float = 251.0
    shoulder_width_mm: float = 210.0

    _RANGES = {
        "body_mass_kg": (25.0, 200.0),
        "upper_arm_length_mm": (200.0, 450.0),
        "forearm_length_mm": (150.0, 400.0),
        "shoulder_width_mm": (120.0, 320.0),
    }

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            lo, hi = self._RANGES[f.name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"Sizing.{f.name} must be a finite number in [{lo}, {hi}], got {v!r}")
            if not (lo <= v <= hi):
                raise ValueError(f"Sizing.{f.name} must be in [{lo}, {hi}], got {v}")

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> Sizing:
        """From a patient record or a scenario table; unknown keys are refused, missing ones default."""
        d = dict(d or {})
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown sizing key(s) {unknown}; valid: {sorted(names)}")
        return cls(
            **{k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v for k, v in d.items()}
        )

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class _Device:
    name: str
    builder: Callable[[Sizing, dict], tuple]
    kinematics: Callable[[Sizing], Any] | None


_REGISTRY: dict[str, _Device] = {}


def register_device(
    name: str, builder: Callable[[Sizing, dict], tuple], kinematics: Callable[[Sizing], Any] | None = None
) -> None:
    """Register (or replace) a device: `builder(sizing, overrides) -> (MjModel, actuation, PlantDescription)`."""
    if not isinstance(name, str) or not name:
        raise ValueError("device name must be a non-empty string")
    _REGISTRY[name] = _Device(name, builder, kinematics)


def _lookup(device: str) -> _Device:
    if device not in _REGISTRY and device in _KNOWN_MODULES:
        _import(_KNOWN_MODULES[device])
    if device not in _REGISTRY:
        raise ValueError(f"unknown device {device!r}; registered devices: {registered_devices()}")
    return _REGISTRY[device]


def _import(module: str) -> None:
    importlib.import_module(module)


def registered_devices() -> list[str]:
    """Every device that can be built now (known device modules are imported)."""
    for module in dict.fromkeys(_KNOWN_MODULES.values()):
        _import(module)
    return sorted(_REGISTRY)


device_names = registered_devices


def make_plant(
    device: str,
    *,
    sizing: Sizing | None = None,
    seed: int = 0,
    patient=None,
    plant_overrides: dict | None = None,
):
    """Build a `MujocoPlant` for `device`, sized for the patient.

    `plant_overrides`: the scenario's `[plant]` table. `tau_h_noise_n` (N, force-sensor noise, seed 001
    eq. 30) and `sensor_lever_m` are taken by the plant; every other key goes to the device builder, which
    refuses the ones it does not know.
    """
    from sim.mujoco_plant import MujocoPlant

    dev = _lookup(device)
    if sizing is None:
        sizing = Sizing()
    elif isinstance(sizing, dict):
        sizing = Sizing.from_dict(sizing)
    overrides = dict(plant_overrides or {})
    plant_kw = {k: overrides.pop(k) for k in PLANT_KEYS if k in overrides}
    model, actuation, desc = dev.builder(sizing, overrides)
    # the vertical hand force that carries all of this patient's arm (controllers.modes: support_pct)
    desc.extra.setdefault("arm_support_n", arm_support_force_n(sizing))
    plant = MujocoPlant(model, actuation, desc, seed=seed, **plant_kw)
    if patient is not None:
        plant.set_patient(patient)
    return plant


# Winter, "Biomechanics and Motor Control of Human Movement", 4th ed. (2009), Table 4.1: segment mass / body
# mass and centre of mass / segment length from the proximal joint; hand length 0.108 of stature against the
# upper arm's 0.186 (Winter Fig. 4.1)
_ARM_SEGMENTS = (("upper_arm", 0.028, 0.436), ("forearm", 0.016, 0.430), ("hand", 0.006, 0.506))
_HAND_PER_UPPER_ARM = 0.108 / 0.186
GRAVITY_M_S2 = 9.81


def arm_support_force_n(sizing: Sizing | None = None) -> float:
    """The upward force at the hand, N, that carries all of the patient's arm: it balances the gravity moment
    of the upper arm, forearm and hand about the shoulder with the arm straight and horizontal.

        F_100 = g m_arm r_com / r_hand

    m_arm and the segments' centres of mass from Winter's tables and the patient's body mass and segment
    lengths (the hand's length in proportion to the upper arm's), r_com the arm's centre of mass from the
    shoulder, r_hand the hand's centre, where the cuff and the force act. A support of p % is p / 100 of it
    (F_g's vertical component: `controllers.modes`, parameter support_pct). The exoskeleton's own links are
    the device's to carry, not the patient's, and are not counted. 75 kg, 320 / 251 mm: 16.3 N."""
    sz = sizing if sizing is not None else Sizing()
    L_ua, L_fa = sz.upper_arm_length_mm / 1000.0, sz.forearm_length_mm / 1000.0
    lengths = {"upper_arm": L_ua, "forearm": L_fa, "hand": _HAND_PER_UPPER_ARM * L_ua}
    start, mass, moment, r_hand = 0.0, 0.0, 0.0, 0.0
    for name, m_frac, c_frac in _ARM_SEGMENTS:
        m = m_frac * sz.body_mass_kg
        r = start + c_frac * lengths[name]
        mass += m
        moment += m * r
        if name == "hand":
            r_hand = r
        start += lengths[name]
    return GRAVITY_M_S2 * moment / r_hand


class _MujocoKinematics:
    """Fallback kinematics from the MuJoCo model's `hand` site (not pure numpy; for devices without one)."""

    def __init__(self, model, site: str = "hand"):
        import mujoco

        self._mj = mujoco
        self._m = model
        self._d = mujoco.MjData(model)
        self._sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        self._jacp = np.zeros((3, model.nv))

    def fk(self, q: np.ndarray) -> np.ndarray:
        self._d.qpos[:] = q
        self._mj.mj_kinematics(self._m, self._d)
        return self._d.site_xpos[self._sid].copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        self.fk(q)
        self._mj.mj_comPos(self._m, self._d)
        self._mj.mj_jacSite(self._m, self._d, self._jacp, None, self._sid)
        return self._jacp.copy()


def kinematics(device: str, sizing: Sizing | None = None):
    """Pure-numpy kinematics of `device` for `sizing`: `fk(q) -> (3,) m`, `jacobian(q) -> (3, dof)`."""
    dev = _lookup(device)
    sizing = (
        Sizing() if sizing is None else (Sizing.from_dict(sizing) if isinstance(sizing, dict) else sizing)
    )
    if dev.kinematics is not None:
        return dev.kinematics(sizing)
    model, _, _ = dev.builder(sizing, {})
    return _MujocoKinematics(model)
