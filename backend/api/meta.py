"""`GET /api/v1/meta`: what the server knows, from the one place each thing is defined, for the web app and
outside tools (DESIGN section 6): devices (dof, joint names and ranges, rated speeds and interaction torques),
modes and their controllers, every parameter (name, unit, valid range, description, and its default per
device, mode and controller), the guidance presets per device, mode and controller (`guidance_presets`),
trajectory kinds, session states and end reasons, and the safety limits a session may tighten.

Sources: sim.devices (the models), controllers.modes (modes, controllers, defaults), controllers.params (the
parameter table), controllers.safety (limits and ratings), sim.trajectories (kinds), sim.session.states (states,
end reasons). Built once per process (it builds each device's model) and cached.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field

from backend.api.common import ERROR_RESPONSES
from backend.api.deps import CurrentUser
from controllers.adaptation import KEYS as ADAPTATION_KEYS
from controllers.adaptation import AdaptationConfig
from sim.session.states import END_REASONS, FINAL_STATES, LIVE_STATES, SESSION_STATES

router = APIRouter(tags=["meta"], responses=ERROR_RESPONSES)


class ParameterMeta(BaseModel):
    name: str
    unit: str
    min: float
    max: float
    min_open: bool = Field(description="the minimum itself is excluded")
    max_open: bool = Field(description="the maximum itself is excluded")
    shape: str = Field(description="scalar, per_joint, vector3 or integer")
    description: str
    laws: list[str]


class GuidancePreset(BaseModel):
    name: str = Field(description="none, low, medium or high")
    share_of_default: float = Field(description="K1 as a share of the mode's default K1 for the device")
    params: dict[str, float] = Field(description="what the preset sets: K1 (N/m) and K2 (N s/m)")


class DeviceMeta(BaseModel):
    name: str
    dof: int
    joint_names: list[str]
    actuator_kind: str
    q_min_deg: list[float]
    q_max_deg: list[float]
    qdot_max_deg_s: list[float]
    u_min: list[float]
    u_max: list[float]
    u_unit: str
    control_period_s: float
    rated_interaction_torque_nm: list[float] | None = None
    #: mode -> controller -> parameter name -> default value for this device
    defaults: dict[str, dict[str, dict[str, Any]]]
    #: mode -> controller -> the guidance presets, none to high (modes with the admittance law only)
    guidance_presets: dict[str, dict[str, list[GuidancePreset]]] = Field(default_factory=dict)


class SafetyLimitMeta(BaseModel):
    name: str
    default: Any
    min: float | None = None
    max: float | None = None
    tighter: str = Field(
        description="which way a session may move it: down, up, on (may not be switched "
        "off), same (must agree with the device), device (per joint, at most the "
        "device's rating)"
    )


class Meta(BaseModel):
    devices: list[DeviceMeta]
    modes: list[str]
    controllers: dict[str, list[str]] = Field(description="mode -> the controllers that run it")
    parameters: list[ParameterMeta]
    trajectory_kinds: dict[str, list[str]] = Field(description="joint and cartesian kinds")
    session_states: list[str]
    live_states: list[str]
    final_states: list[str]
    end_reasons: list[str]
    safety_limits: list[SafetyLimitMeta]
    adaptation_defaults: dict[str, Any] = Field(
        description="assist-as-needed's [adaptation] table as it is when a key is left out "
        "(controllers.adaptation.AdaptationConfig): target_success, adapt, window_balls, "
        "support_pct_min/max, K1_min/max, max_rate_per_min"
    )


def _finite(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if hasattr(v, "tolist"):
        return _finite(v.tolist())
    return v


#: Guidance in clinical terms: the stiffness K1 that pulls the hand back to the path, as a share of the mode's
#: default for the device (the highest guidance the device's loop is tuned to follow: seed 001's K1 = 800 N/m on
#: the motor devices, 50 N/m on the PAM device, controllers.modes.PAM3_ACTIVE_DEFAULTS). On the motor devices
#: none, low and high are seed 001's own three (K1 in {0, 200, 800}). K2 (damping: how heavy the arm feels)
#: stays the mode's default in every preset, as in the seed's experiments; it is tuned on its own.
GUIDANCE_LEVELS = (("none", 0.0), ("low", 0.25), ("medium", 0.5), ("high", 1.0))


def guidance_presets(defaults: dict) -> list[dict]:
    """The presets for one mode's defaults ({} when the mode has no K1 and K2), each checked against the
    parameter table's valid range (controllers.params)."""
    from controllers.params import check_number

    k1, k2 = defaults.get("K1"), defaults.get("K2")
    if not isinstance(k1, (int, float)) or not isinstance(k2, (int, float)):
        return []
    return [
        {
            "name": name,
            "share_of_default": share,
            "params": {"K1": check_number("K1", round(share * float(k1), 6)), "K2": check_number("K2", k2)},
        }
        for name, share in GUIDANCE_LEVELS
    ]


@lru_cache(maxsize=1)
def build_meta() -> dict:
    from controllers.modes import CONTROLLERS, MODES, make_mode
    from controllers.params import PARAMS
    from controllers.safety import TIGHTEN, SafetyLimits, SafetySupervisor
    from sim.devices import kinematics, make_plant, registered_devices
    from sim.trajectories import CARTESIAN_KINDS, JOINT_KINDS

    devices = []
    for name in registered_devices():
        plant = make_plant(name)
        try:
            d = plant.describe()
        finally:
            close = getattr(plant, "close", None)
            if callable(close):
                close()
        kin = kinematics(name)
        defaults: dict[str, dict[str, dict]] = {}
        guidance: dict[str, dict[str, list]] = {}
        for mode in MODES:
            for ctrl in CONTROLLERS[mode]:
                if ctrl == "dim_ap" and d.actuator_kind != "valve_voltage":
                    continue
                try:
                    m = make_mode(mode, ctrl, d, {}, kinematics=kin)
                except ValueError:
                    continue
                defaults.setdefault(mode, {})[ctrl] = _finite(m.params_dict())
                presets = guidance_presets(defaults[mode][ctrl])
                if presets:
                    guidance.setdefault(mode, {})[ctrl] = presets
        rated = SafetySupervisor.ratings(d).get("interaction_torque_max_nm")
        devices.append(
            {
                "name": name,
                "dof": d.dof,
                "joint_names": list(d.joint_names),
                "actuator_kind": d.actuator_kind,
                "q_min_deg": [round(math.degrees(v), 3) for v in d.q_min],
                "q_max_deg": [round(math.degrees(v), 3) for v in d.q_max],
                "qdot_max_deg_s": [round(math.degrees(v), 3) for v in d.qdot_max],
                "u_min": [float(v) for v in d.u_min],
                "u_max": [float(v) for v in d.u_max],
                "u_unit": "V" if d.actuator_kind == "valve_voltage" else "N m",
                "control_period_s": float(d.control_period_s),
                "rated_interaction_torque_nm": [float(v) for v in rated] if rated is not None else None,
                "defaults": defaults,
                "guidance_presets": guidance,
            }
        )
    parameters = [
        {
            "name": p.name,
            "unit": p.unit,
            "min": p.lo,
            "max": p.hi,
            "min_open": p.lo_open,
            "max_open": p.hi_open,
            "shape": p.shape,
            "description": p.description,
            "laws": list(p.laws),
        }
        for p in PARAMS.values()
    ]
    limits = SafetyLimits()
    safety = []
    for key, direction in TIGHTEN.items():
        lo, hi = SafetyLimits.RANGES.get(key, (None, None))
        safety.append(
            {
                "name": key,
                "default": _finite(getattr(limits, key, None)),
                "min": lo,
                "max": hi,
                "tighter": direction,
            }
        )
    return {
        "devices": devices,
        "modes": list(MODES),
        "controllers": {m: list(c) for m, c in CONTROLLERS.items()},
        "parameters": parameters,
        "trajectory_kinds": {"joint": list(JOINT_KINDS), "cartesian": list(CARTESIAN_KINDS)},
        "session_states": list(SESSION_STATES),
        "live_states": list(LIVE_STATES),
        "final_states": list(FINAL_STATES),
        "end_reasons": list(END_REASONS),
        "safety_limits": safety,
        "adaptation_defaults": {
            k: v for k, v in AdaptationConfig().to_dict().items() if k in ADAPTATION_KEYS
        },
    }


@router.get("/meta", response_model=Meta)
async def meta(user: CurrentUser) -> dict:
    """Devices, modes, controllers, every parameter with its unit, range and per-device default, the guidance
    presets, trajectory kinds, session states and end reasons, and the safety limits a session may tighten."""
    return await run_in_threadpool(build_meta)
