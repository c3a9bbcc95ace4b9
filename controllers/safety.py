"""The safety supervisor: the one filter between a controller's command and the plant.

The same object runs in simulation and on the hardware bridge. Every control period the session
runtime calls

    applied, events = supervisor.filter(t_s, obs, command, x0)

and writes `applied` (never `command`) to the plant. The guards, in the order they act:

1. NaN/Inf guard: a non-finite observation, command or path point trips the supervisor to its
   safe state (``fault``, latched). A non-finite number never reaches the plant.
2. Actuator saturation: the command is clipped to the actuator input range of the plant
   description (valve voltage 0-10 V for PAMs, the motor torque limits for motors).
3. Joint range with a soft margin: inside the last `soft_margin_rad` before a joint limit, a
   command that would push the joint further out is cut.
   - PAMs only pull. A PAM whose pull direction (``+1``: toward q_max, the default; seed 000's
     PAMs all lift their joint against gravity) points at the limit being approached is vented
     (its valve goes to u_min) while the joint moves toward that limit, and is never allowed to
     rise above its last applied command while in the margin. At the other limit the PAM is not
     what drives the joint there (gravity is), so nothing is vented there.
   - Motors push both ways: in the margin the torque toward the limit is capped at a
     spring-damper that opposes the motion (`wall_stiffness_nm_per_rad`, `wall_damping_nms_per_rad`).
   A joint found beyond its hard limit by more than `range_trip_rad` trips ``fault``.
4. Joint speed: above `speed_soft_fraction * qdot_max` a command that would accelerate the joint
   further in its direction of motion is cut (motors: capped at a braking torque; a PAM pulling the
   way the joint moves: its valve command halved every period, since its pressure lags the command;
   a PAM whose joint falls against its pull: not vented faster than it already is); above `overspeed_trip_factor * qdot_max` the supervisor trips ``fault``.
5. Deviation stop (seed 001 section 3.2: "偏离过多时应该停止训练并重新评价患者病情", when the end point
   leaves the path too far, stop the training and reassess): if the distance between the end point
   X and the nearest point of the reference path X0 exceeds `deviation_max_m` the supervisor trips
   ``stopped`` (latched). The seed gives no number; our default is 0.10 m (10 cm: the paths of
   001 Fig. 11/12 stay within a few centimetres of the reference with K1 >= 200, and 10 cm is
   about a hand's width), settable within [0.01, 0.5] m. A warning event is logged at
   `deviation_warn_fraction` of it. The stop arms once the end point has been within the limit
   (after start and after every reset): "leaving" the path needs having been on it, and a PAM arm
   starts at rest on its stops, away from most paths, while the controller brings it there.
6. Heartbeat watchdog: the runtime calls `heartbeat(t_s)` whenever a controlling client shows
   signs of life; `heartbeat_timeout_s` (default 5 s) without one trips ``paused``.
7. E-stop: `estop(t_s, cause)` trips ``estop``, latched until an explicit `reset()`.

Every trip latches the safe command (valves vented; motors braked by a pure damping torque that
can only take energy out) until `reset()`. Each intervention returns one event dict
``{"t_s", "kind", "cause", "values"}``; continuous guards (saturation, margin cuts, speed cuts)
report their onset per joint (at most once a second per joint), not every step, so the event log stays
readable.

Pure numpy: no MuJoCo, no I/O, no clock (time comes in as `t_s`). Must not import `sim` or `backend`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

__all__ = ["SafetyLimits", "SafetySupervisor", "SAFE_STATES", "EVENT_KINDS"]

# Latched states of the supervisor; "ok" is the only one in which the controller's command passes.
SAFE_STATES = ("estop", "fault", "stopped", "paused")
EVENT_KINDS = (
    "nonfinite", "saturation", "joint_limit", "range_trip", "speed_limit", "overspeed",
    "deviation_unarmed", "deviation_warning", "deviation_stop", "watchdog", "estop", "reset",
)

DEFAULT_QDOT_MAX_RAD_S = 3.0
# Above the soft speed limit a PAM pulling in its direction of motion has its valve command multiplied by
# this every period (halved each millisecond: its pressure lags the valve, so the cut must be quick).
PAM_SPEED_BLEED = 0.5
# A continuous guard (saturation, margin, speed cut) that re-engages on a joint is reported again only
# after this long, so a limit cycle at a margin does not flood the log.
REPORT_QUIET_S = 1.0


def _check_range(name: str, value: Any, lo: float, hi: float, *, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {value!r}")
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")


@dataclass(frozen=True)
class SafetyLimits:
    """Thresholds of the supervisor. Frozen; validated on construction (ValueError names the field).

    Per-joint tuples (`qdot_max_rad_s`, `pull_direction`) default from the plant description
    (`desc.qdot_max`, `desc.extra["pull_direction"]`) when left None.
    """

    soft_margin_rad: float = math.radians(2.0)        # width of the soft zone inside each limit
    range_trip_rad: float = math.radians(3.0)         # beyond a hard limit by more than this: fault
    wall_stiffness_nm_per_rad: float = 50.0           # motors: opposing spring in the soft zone
    wall_damping_nms_per_rad: float = 5.0             # motors: opposing damper in the soft zone
    qdot_max_rad_s: tuple[float, ...] | None = None   # (dof,) rated joint speed
    speed_soft_fraction: float = 0.9                  # cut accelerating commands above this * qdot_max
    overspeed_trip_factor: float = 1.5                # fault above this * qdot_max
    deviation_stop: bool = True
    deviation_max_m: float = 0.10                     # |X - X0| that stops the training
    deviation_warn_fraction: float = 0.75             # warning event at this fraction of it
    heartbeat_timeout_s: float | None = 5.0           # None disables the watchdog
    brake_damping_nms_per_rad: float = 2.0            # motors: safe state is tau = -b qdot
    pull_direction: tuple[int, ...] | None = None     # (dof,) PAMs: +1 pulls toward q_max, -1 toward q_min

    # name -> (lo, hi) of every scalar field; the API quotes these in its 422 answers.
    RANGES = {
        "soft_margin_rad": (0.0, 0.3),
        "range_trip_rad": (1e-3, 0.5),
        "wall_stiffness_nm_per_rad": (0.0, 1e4),
        "wall_damping_nms_per_rad": (0.0, 1e3),
        "speed_soft_fraction": (0.1, 1.0),
        "overspeed_trip_factor": (1.0, 10.0),
        "deviation_max_m": (0.01, 0.5),
        "deviation_warn_fraction": (0.1, 1.0),
        "heartbeat_timeout_s": (0.1, 3600.0),
        "brake_damping_nms_per_rad": (0.0, 1e3),
    }

    def __post_init__(self) -> None:
        for name, (lo, hi) in self.RANGES.items():
            _check_range(name, getattr(self, name), lo, hi, allow_none=(name == "heartbeat_timeout_s"))
        if not isinstance(self.deviation_stop, bool):
            raise ValueError(f"deviation_stop must be true or false, got {self.deviation_stop!r}")
        if self.qdot_max_rad_s is not None:
            vals = tuple(self.qdot_max_rad_s)
            for i, v in enumerate(vals):
                _check_range(f"qdot_max_rad_s[{i}]", v, 0.01, 100.0)
            object.__setattr__(self, "qdot_max_rad_s", tuple(float(v) for v in vals))
        if self.pull_direction is not None:
            vals = tuple(self.pull_direction)
            for i, v in enumerate(vals):
                if v not in (1, -1) or isinstance(v, bool):
                    raise ValueError(f"pull_direction[{i}] must be +1 or -1, got {v!r}")
            object.__setattr__(self, "pull_direction", tuple(int(v) for v in vals))

    @classmethod
    def from_dict(cls, data: dict | None) -> "SafetyLimits":
        """Build from a plain dict (API, scenario file); unknown keys are a ValueError naming them."""
        data = dict(data or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown safety limit {unknown[0]!r}; valid: {sorted(known)}")
        for key in ("qdot_max_rad_s", "pull_direction"):
            if data.get(key) is not None:
                if not isinstance(data[key], (list, tuple)):
                    raise ValueError(f"{key} must be a list (one value per joint), got {data[key]!r}")
                data[key] = tuple(data[key])
        return cls(**data)

    def to_dict(self) -> dict:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in fields(self)}


class SafetySupervisor:
    """Filters commands for one plant. See the module docstring for the guards.

    desc: a `sim.plant.PlantDescription` (or anything with `dof`, `joint_names`, `q_min`, `q_max`,
    `u_min`, `u_max`, `actuator_kind`, `qdot_max`, `extra`).
    """

    def __init__(self, desc, limits: SafetyLimits | dict | None = None) -> None:
        if limits is None:
            limits = SafetyLimits()
        elif isinstance(limits, dict):
            limits = SafetyLimits.from_dict(limits)
        self.desc = desc
        self.limits = limits
        dof = int(desc.dof)
        self.dof = dof
        self.joint_names = tuple(desc.joint_names)
        self.q_min = np.asarray(desc.q_min, dtype=float).reshape(dof).copy()
        self.q_max = np.asarray(desc.q_max, dtype=float).reshape(dof).copy()
        self.u_min = np.asarray(desc.u_min, dtype=float).reshape(dof).copy()
        self.u_max = np.asarray(desc.u_max, dtype=float).reshape(dof).copy()
        for name, arr in (("q_min", self.q_min), ("q_max", self.q_max),
                          ("u_min", self.u_min), ("u_max", self.u_max)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"plant description {name} must be finite, got {arr.tolist()}")
        if np.any(self.q_max <= self.q_min):
            raise ValueError("plant description needs q_min < q_max for every joint")
        if np.any(self.u_max < self.u_min):
            raise ValueError("plant description needs u_min <= u_max for every actuator")
        self.kind = desc.actuator_kind
        if self.kind not in ("valve_voltage", "motor_torque"):
            raise ValueError(f"actuator_kind must be 'valve_voltage' or 'motor_torque', got {self.kind!r}")
        self.is_pam = self.kind == "valve_voltage"

        if limits.qdot_max_rad_s is not None:
            qdm = np.asarray(limits.qdot_max_rad_s, dtype=float)
        elif getattr(desc, "qdot_max", None) is not None:
            qdm = np.asarray(desc.qdot_max, dtype=float)
        else:
            qdm = np.full(dof, DEFAULT_QDOT_MAX_RAD_S)
        if qdm.shape != (dof,):
            raise ValueError(f"qdot_max_rad_s needs {dof} values (one per joint), got {qdm.size}")
        self.qdot_max = qdm
        extra = getattr(desc, "extra", None) or {}
        pull = limits.pull_direction if limits.pull_direction is not None else extra.get("pull_direction")
        pull = np.ones(dof) if pull is None else np.asarray(pull, dtype=float)
        if pull.shape != (dof,):
            raise ValueError(f"pull_direction needs {dof} values (one per joint), got {pull.size}")
        self.pull = pull
        # Margin may not eat more than a third of a joint's range.
        self.margin = np.minimum(limits.soft_margin_rad, (self.q_max - self.q_min) / 3.0)
        # Safe command: vented valves (u_min, clipped into the range) or zero torque (plus braking).
        self._safe_base = np.clip(np.zeros(dof), self.u_min, self.u_max) if not self.is_pam else self.u_min.copy()

        self.state = "ok"
        self.cause: str | None = None
        self.trip_t_s: float | None = None
        self.last_heartbeat_t_s: float | None = None
        self._last_list = self._safe_base.tolist()
        self._active = {k: [False] * dof for k in ("saturation", "joint_limit", "speed_limit")}
        self._reported = {k: [-math.inf] * dof for k in self._active}
        # plain-float copies for the per-step arithmetic
        self._qmin_l, self._qmax_l = self.q_min.tolist(), self.q_max.tolist()
        self._umin_l, self._umax_l = self.u_min.tolist(), self.u_max.tolist()
        self._margin_l, self._pull_l = self.margin.tolist(), self.pull.tolist()
        self._vsoft_l = (limits.speed_soft_fraction * self.qdot_max).tolist()
        self._vtrip_l = (limits.overspeed_trip_factor * self.qdot_max).tolist()
        self._dev_warned = False
        self._dev_armed = False
        self._dev_unarmed_noted = False
        self.last_deviation_m: float | None = None
        self.intervening: tuple[str, ...] = ()
        self.counts: dict[str, int] = {}

    # ------------------------------------------------------------------ inputs from the runtime
    def heartbeat(self, t_s: float) -> None:
        """A controlling client is alive at time t_s (same time base as `filter`)."""
        if self.last_heartbeat_t_s is None or t_s > self.last_heartbeat_t_s:
            self.last_heartbeat_t_s = float(t_s)

    def estop(self, t_s: float, cause: str = "e-stop requested", who: str | None = None) -> list[dict]:
        """Trip to the latched e-stop state; returns the event (empty if already e-stopped)."""
        if self.state == "estop":
            return []
        values = {"previous_state": self.state}
        if who is not None:
            values["who"] = who
        return [self._trip(t_s, "estop", "estop", cause, values)]

    def trip(self, t_s: float, state: str, kind: str, cause: str, values: dict | None = None) -> list[dict]:
        """Trip to one of SAFE_STATES from outside (e.g. a plant error); never downgrades an e-stop."""
        if state not in SAFE_STATES:
            raise ValueError(f"state must be one of {SAFE_STATES}, got {state!r}")
        if self.state == "estop" or (self.state != "ok" and state == "paused"):
            return []
        return [self._trip(t_s, state, kind, cause, values or {})]

    def reset(self, t_s: float, who: str | None = None) -> list[dict]:
        """Clear a latched trip (explicit operator action). Also restarts the heartbeat clock."""
        self.last_heartbeat_t_s = float(t_s)
        self._dev_warned = False
        self._dev_armed = False
        self._dev_unarmed_noted = False
        for key in self._active:
            self._active[key] = [False] * self.dof
        if self.state == "ok":
            return []
        ev = self._event(t_s, "reset", f"reset from {self.state}",
                         {"previous_state": self.state, "previous_cause": self.cause, **({"who": who} if who else {})})
        self.state, self.cause, self.trip_t_s = "ok", None, None
        return [ev]

    @property
    def tripped(self) -> bool:
        return self.state != "ok"

    def safe_command(self, obs=None) -> np.ndarray:
        """(dof,) the safe command: valves vented (u_min); motors a damping brake -b qdot (or zero)."""
        u = self._safe_base.copy()
        if not self.is_pam and obs is not None and self.limits.brake_damping_nms_per_rad > 0:
            qdot = np.asarray(obs.qdot, dtype=float)
            if qdot.shape == (self.dof,) and np.all(np.isfinite(qdot)):
                u = np.clip(-self.limits.brake_damping_nms_per_rad * qdot, self.u_min, self.u_max)
        return u

    def status(self) -> dict:
        """JSON-ready summary for the stream: state, cause, guards acting this step, last deviation."""
        return {"state": self.state, "cause": self.cause, "intervening": list(self.intervening),
                "deviation_m": self.last_deviation_m}

    # ------------------------------------------------------------------ the filter
    def filter(self, t_s: float, obs, command, x0=None) -> tuple[np.ndarray, list[dict]]:
        """One control period.

        t_s: s, the runtime's monotonic time base (for the watchdog and the events).
        obs: `Observation` with q, qdot (dof,) rad, rad/s and x_ee (3,) m.
        command: (dof,) what the controller asks (V or N m).
        x0: (3,) m nearest point of the reference path, or None when the mode has no path.
        Returns (applied (dof,), events).
        """
        # Per-joint scalar arithmetic: for 3-5 joints plain floats cost a fraction of numpy's per-call
        # overhead, and this runs every millisecond beside the controller and the plant.
        events: list[dict] = []
        intervening: list[str] = []
        dof = self.dof
        isfinite = math.isfinite

        # 1. NaN/Inf guard (also catches wrong shapes, which are a programming fault of the caller).
        bad: list[str] = []
        cmd = q = qdot = x = x0l = None
        try:
            cmd = _as_list(command, dof)
            q = _as_list(obs.q, dof)
            qdot = _as_list(obs.qdot, dof)
            x = _as_list(obs.x_ee, 3)
            x0l = None if x0 is None else _as_list(x0, 3)
            for name, vals in (("command", cmd), ("q", q), ("qdot", qdot), ("x_ee", x), ("x0", x0l)):
                if vals is not None and not all(map(isfinite, vals)):
                    bad.append(name)
        except (TypeError, ValueError, AttributeError) as exc:
            bad = [f"malformed input ({exc})"]
        if bad:
            if self.state not in ("estop", "fault"):
                values = {"fields": bad}
                if cmd is not None:
                    values["command"] = cmd
                events.append(self._trip(t_s, "fault", "nonfinite", "non-finite " + ", ".join(bad), values))
            self.intervening = ("nonfinite",)
            applied = self._safe_base.copy()   # qdot itself may be the bad value: no braking term
            self._last_list = applied.tolist()
            return applied, events

        lim = self.limits
        # 6. watchdog (checked first among the trips so a silent client pauses even while all is calm)
        to = lim.heartbeat_timeout_s
        if to is not None and self.state == "ok":
            if self.last_heartbeat_t_s is None:
                self.last_heartbeat_t_s = float(t_s)
            elif t_s - self.last_heartbeat_t_s > to:
                events.append(self._trip(t_s, "paused", "watchdog",
                                         f"no heartbeat for {t_s - self.last_heartbeat_t_s:.2f} s (timeout {to} s)",
                                         {"last_heartbeat_t_s": self.last_heartbeat_t_s, "timeout_s": to}))

        # 5. deviation from the path
        if x0l is not None:
            dev = math.sqrt((x[0] - x0l[0]) ** 2 + (x[1] - x0l[1]) ** 2 + (x[2] - x0l[2]) ** 2)
            self.last_deviation_m = dev
            if lim.deviation_stop and self.state == "ok" and not self._dev_armed:
                if dev <= lim.deviation_max_m:
                    self._dev_armed = True
                elif not self._dev_unarmed_noted:
                    self._dev_unarmed_noted = True
                    events.append(self._event(t_s, "deviation_unarmed",
                                              f"end point {dev * 1000:.0f} mm from the path: the deviation stop "
                                              "arms once it has reached the path", {"deviation_m": dev}))
            if lim.deviation_stop and self.state == "ok" and self._dev_armed:
                if dev > lim.deviation_max_m:
                    events.append(self._trip(t_s, "stopped", "deviation_stop",
                                             f"end point {dev * 1000:.0f} mm from the path "
                                             f"(limit {lim.deviation_max_m * 1000:.0f} mm)",
                                             {"deviation_m": dev, "limit_m": lim.deviation_max_m,
                                              "x_ee_m": x, "x0_m": x0l}))
                elif dev > lim.deviation_warn_fraction * lim.deviation_max_m:
                    if not self._dev_warned:
                        self._dev_warned = True
                        events.append(self._event(t_s, "deviation_warning",
                                                  f"end point {dev * 1000:.0f} mm from the path",
                                                  {"deviation_m": dev, "limit_m": lim.deviation_max_m}))
                elif dev < 0.5 * lim.deviation_warn_fraction * lim.deviation_max_m:
                    self._dev_warned = False
        else:
            self.last_deviation_m = None

        # hard range and overspeed trips
        qmin, qmax, rt = self._qmin_l, self._qmax_l, lim.range_trip_rad
        if self.state == "ok":
            for j in range(dof):
                if q[j] > qmax[j] + rt or q[j] < qmin[j] - rt:
                    events.append(self._trip(t_s, "fault", "range_trip",
                                             f"{self.joint_names[j]} at {math.degrees(q[j]):.1f} deg, outside "
                                             f"[{math.degrees(qmin[j]):.1f}, {math.degrees(qmax[j]):.1f}] deg",
                                             {"joint": self.joint_names[j], "q_rad": q}))
                    break
                if abs(qdot[j]) > self._vtrip_l[j]:
                    events.append(self._trip(t_s, "fault", "overspeed",
                                             f"{self.joint_names[j]} at {qdot[j]:.2f} rad/s "
                                             f"(trip {self._vtrip_l[j]:.2f})",
                                             {"joint": self.joint_names[j], "qdot_rad_s": qdot}))
                    break

        if self.state != "ok":
            applied = self.safe_command(obs)
            self.intervening = (self.state,)
            self._last_list = applied.tolist()
            return applied, events

        umin, umax, last = self._umin_l, self._umax_l, self._last_list
        margin, pull, vsoft = self._margin_l, self._pull_l, self._vsoft_l
        k_wall, b_wall = lim.wall_stiffness_nm_per_rad, lim.wall_damping_nms_per_rad
        is_pam = self.is_pam
        u = [0.0] * dof
        sat = [False] * dof
        cut = [False] * dof
        scut = [False] * dof
        zone = [""] * dof
        for j in range(dof):
            # 2. saturation
            c = cmd[j]
            v = umin[j] if c < umin[j] else (umax[j] if c > umax[j] else c)
            sat[j] = v != c
            qj, vj = q[j], qdot[j]
            # 3. joint range soft margin
            up = qj > qmax[j] - margin[j]
            lo = qj < qmin[j] + margin[j]
            if up or lo:
                zone[j] = "upper" if up else "lower"
                before = v
                if is_pam:
                    p = pull[j]
                    if (up and p > 0) or (lo and p < 0):       # this PAM drives toward the limit
                        if v > last[j]:
                            v = last[j]
                        if vj * p > 0:                         # ... and the joint is moving there: vent
                            v = umin[j]
                else:
                    if up:
                        cap = -k_wall * (qj - (qmax[j] - margin[j])) - b_wall * (vj if vj > 0 else 0.0)
                        if v > cap:
                            v = cap
                    else:
                        floor = k_wall * ((qmin[j] + margin[j]) - qj) + b_wall * (-vj if vj < 0 else 0.0)
                        if v < floor:
                            v = floor
                    v = umin[j] if v < umin[j] else (umax[j] if v > umax[j] else v)
                cut[j] = abs(v - before) > 1e-12
            # 4. speed limit
            if abs(vj) > vsoft[j]:
                before = v
                if is_pam:
                    p = pull[j]
                    if vj * p > 0:     # moving with the pull: bleed the valve (its pressure lags the command)
                        bleed = umin[j] + PAM_SPEED_BLEED * (last[j] - umin[j])
                        if v > bleed:
                            v = bleed
                    elif vj * p < 0 and v < last[j]:           # falling against it: do not vent faster
                        v = last[j]
                else:
                    brake = -(b_wall * (abs(vj) - vsoft[j])) if vj > 0 else b_wall * (abs(vj) - vsoft[j])
                    if vj > 0 and v > brake:
                        v = brake
                    elif vj < 0 and v < brake:
                        v = brake
                v = umin[j] if v < umin[j] else (umax[j] if v > umax[j] else v)
                scut[j] = abs(v - before) > 1e-12
            u[j] = v

        if any(sat):
            intervening.append("saturation")
            self._edges(t_s, "saturation", sat, events, lambda j: (
                f"{self.joint_names[j]} command {cmd[j]:.3g} outside [{umin[j]:.3g}, {umax[j]:.3g}]"),
                {"asked": cmd, "applied": u})
        else:
            self._active["saturation"] = sat
        if any(cut):
            intervening.append("joint_limit")
            self._edges(t_s, "joint_limit", cut, events, lambda j: (
                f"{self.joint_names[j]} at {math.degrees(q[j]):.1f} deg within {math.degrees(margin[j]):.1f} deg "
                f"of its {zone[j]} limit: command cut"), {"q_rad": q, "asked": cmd, "applied": u})
        else:
            self._active["joint_limit"] = cut
        if any(scut):
            intervening.append("speed_limit")
            self._edges(t_s, "speed_limit", scut, events, lambda j: (
                f"{self.joint_names[j]} at {qdot[j]:.2f} rad/s above {vsoft[j]:.2f} rad/s: command cut"),
                {"qdot_rad_s": qdot, "asked": cmd, "applied": u})
        else:
            self._active["speed_limit"] = scut
        self.intervening = tuple(intervening)
        self._last_list = u
        return np.array(u), events

    # ------------------------------------------------------------------ helpers
    def _event(self, t_s: float, kind: str, cause: str, values: dict) -> dict:
        self.counts[kind] = self.counts.get(kind, 0) + 1
        return {"t_s": float(t_s), "kind": kind, "cause": cause,
                "values": {k: _jsonable(v) for k, v in values.items()}}

    def _trip(self, t_s: float, state: str, kind: str, cause: str, values: dict) -> dict:
        self.state, self.cause, self.trip_t_s = state, cause, float(t_s)
        return self._event(t_s, kind, cause, {"state": state, **values})

    def _edges(self, t_s, kind, now: list, events: list, describe, values: dict) -> None:
        """Append one event per joint whose guard `kind` switched on this step."""
        prev = self._active[kind]
        last = self._reported[kind]
        for j in range(self.dof):
            if now[j] and not prev[j] and t_s - last[j] >= REPORT_QUIET_S:
                last[j] = t_s
                events.append(self._event(t_s, kind, describe(j), {"joint": self.joint_names[j], **values}))
        self._active[kind] = now


def _as_list(v, n: int) -> list[float]:
    """(n,) floats from an array or sequence; ValueError on the wrong length."""
    if isinstance(v, np.ndarray):
        out = v.astype(float, copy=False).ravel().tolist()
    else:
        out = [float(a) for a in v]
    if len(out) != n:
        raise ValueError(f"expected {n} values, got {len(out)}")
    return out


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return [float(x) if np.isfinite(x) else None for x in v.ravel()]
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v
