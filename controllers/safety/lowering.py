"""The PAM device's safe state: a staged, speed-governed valve ramp-down (`PamLowering`), the same in the
supervisor and in the device emulator's firmware.

Part of `controllers.safety` (its docstring lists the guards). Numpy and numba only: no MuJoCo, no I/O, no
clock. Must not import `sim` or `backend`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from controllers.safety.limits import _check_range

# ------------------------------------------------------------------------------------ controlled lowering
# A PAM only pulls and gravity returns its joint: venting a tripped PAM device at once drops the arm (the
# pam3 elbow falls at about 9.8 rad/s when vented straight to 0 V). Its safe command is therefore a staged,
# speed-governed valve ramp-down (`PamLowering`), the same code in the supervisor and in the device
# emulator's firmware safe state (`backend.bridge.emulator`). docs/bridge-protocol.md section 5.
SAFE_LOWERING_SPEED_RAD_S = 0.35  # bound on every joint's speed while the safe state lowers the arm
PAM_RAMP_V_PER_S = 0.5  # fastest valve-voltage ramp-down of a lowering joint, V/s
PAM_GOVERNOR_SPEED_RAD_S = 0.15  # a joint's ramp slows as its lowering speed nears this, stops at it
PAM_VENT_V_PER_S = 5.0  # a joint resting at its lower stop vents this fast
PAM_BLIND_RAMP_V_PER_S = 0.1  # no finite q/qdot to govern with: open-loop ramp-down, V/s
BOTTOM_BAND_RAD = 0.02  # "at its lower stop": within this of q_min (pull +1)
BOTTOM_SPEED_RAD_S = 0.05  # ... and slower than this
PAM_PRESSURE_MAX_MPA = 0.6  # VPPM valves: 0-10 V -> 0-0.6 MPa (DESIGN section 2)
RISE_SPEED_RAD_S = 0.02  # a lowering joint rising faster than this with its pull is bled ...
RISE_BLEED_V_PER_RAD = 20.0  # ... at ramp + this * its rise speed, V/s (at most the vent rate)


class PamLowering:
    """Safe command of a valve-actuated (PAM) device: a staged, speed-governed valve ramp-down.

    Pure numpy, no clock: `enter(obs, last_applied)` once when the safe state begins, then
    `command(obs, dt)` -> (dof,) V every period (obs: anything with q, qdot (dof,) rad, rad/s and,
    optionally, actuator (dof,) MPa muscle pressures; dt in s).

    - Start: the voltage that holds the present pressure when obs reports finite pressures in
      [0, pressure_max_mpa] (a valve still filling would keep lifting, one still venting would drop),
      else the last applied command (non-finite entries of it: u_min).
    - Stages: every joint but the last (the shoulder) lowers first while the last (the elbow) holds
      its pressure, then the last lowers.
    - A lowering joint's voltage ramps down at `ramp_v_per_s * clip(1 - v / governor_speed_rad_s, 0, 1)`,
      v its lowering speed (so the ramp stops while the joint sinks at the governor speed and the
      rising pressure lag brakes it); a joint resting at its lower stop vents at `vent_v_per_s`.
    - A joint rising with its pull faster than RISE_SPEED_RAD_S (its valve was filling when the safe state
      began, and the pressure held still lifts it) is bled whatever its stage, at
      ramp + RISE_BLEED_V_PER_RAD * its rise speed (at most `vent_v_per_s`), until it stops rising: held,
      it went on up to its upper stop. The speed bound applies to the lowering; what a joint already
      rising carries (its momentum and the pressure lag) it loses in the first few hundred ms.
    - `command_blind(dt)`: when q/qdot are not finite there is no speed to govern with. Venting at
      once drops the arm, holding forever leaves the patient's arm up with no way down; the safest
      of the three is to hold the last finite command and ramp it down open-loop at
      `blind_ramp_v_per_s` (a fifth of the governed rate), staged the same way (see the tests for the
      speeds it gives on pam3).
    Output is always finite and within [u_min, u_max]. Pull direction +1 means the PAM lifts the
    joint toward q_max (gravity returns it toward q_min); from `desc.extra["pull_direction"]`.
    """

    def __init__(
        self,
        desc: Any,
        *,
        ramp_v_per_s: float = PAM_RAMP_V_PER_S,
        governor_speed_rad_s: float = PAM_GOVERNOR_SPEED_RAD_S,
        vent_v_per_s: float = PAM_VENT_V_PER_S,
        blind_ramp_v_per_s: float = PAM_BLIND_RAMP_V_PER_S,
        pressure_max_mpa: float | None = None,
        pull_direction: npt.ArrayLike | None = None,
    ) -> None:
        dof = int(desc.dof)
        self.dof = dof
        self.u_min = np.asarray(desc.u_min, float).reshape(dof).copy()
        self.u_max = np.asarray(desc.u_max, float).reshape(dof).copy()
        self.q_min = np.asarray(desc.q_min, float).reshape(dof).copy()
        self.q_max = np.asarray(desc.q_max, float).reshape(dof).copy()
        extra = getattr(desc, "extra", None) or {}
        pull = extra.get("pull_direction") if pull_direction is None else pull_direction
        self.pull = np.sign(np.asarray(np.ones(dof) if pull is None else pull, float).reshape(dof))
        self.pull[self.pull == 0] = 1.0
        self.p_max = float(pressure_max_mpa or extra.get("pressure_max_mpa", PAM_PRESSURE_MAX_MPA))
        for name, v in (
            ("ramp_v_per_s", ramp_v_per_s),
            ("governor_speed_rad_s", governor_speed_rad_s),
            ("vent_v_per_s", vent_v_per_s),
            ("blind_ramp_v_per_s", blind_ramp_v_per_s),
            ("pressure_max_mpa", self.p_max),
        ):
            _check_range(name, v, 1e-6, 1e3)
        self.ramp = float(ramp_v_per_s)
        self.vent = float(vent_v_per_s)
        self.blind = float(blind_ramp_v_per_s)
        self.v_gov = float(governor_speed_rad_s)
        self.stage = np.zeros(dof, int)
        if dof > 1:
            self.stage[-1] = 1
        self.u = self.u_min.copy()
        self._u_min_l, self._u_max_l = self.u_min.tolist(), self.u_max.tolist()
        self._q_min_l, self._q_max_l = self.q_min.tolist(), self.q_max.tolist()
        self._pull_l, self._stage_l = self.pull.tolist(), self.stage.tolist()

    def enter(self, obs: Any, last_applied: npt.ArrayLike) -> None:
        """Begin lowering from the present pressure (or the last applied command, (dof,) V)."""
        dof = self.dof
        p = getattr(obs, "actuator", None)
        try:
            p = None if p is None else np.asarray(p, float).reshape(dof)
        except (TypeError, ValueError):
            p = None
        if p is not None and np.all(np.isfinite(p)) and np.all(p >= -1e-9) and np.all(p <= 1.05 * self.p_max):
            start = self.u_min + p / self.p_max * (self.u_max - self.u_min)
        else:
            try:
                start = np.asarray(last_applied, float).reshape(dof)
            except (TypeError, ValueError):
                start = self.u_min.copy()
            start = np.where(np.isfinite(start), start, self.u_min)
        self.u = np.clip(start, self.u_min, self.u_max)

    def _current_stage(self, lowering: list[bool]) -> int:
        current = None
        for j in range(self.dof):
            if lowering[j]:
                st = self._stage_l[j]
                current = st if current is None or st < current else current
        return 0 if current is None else current

    def command(self, obs: Any, dt: float) -> npt.NDArray[np.float64]:
        """(dof,) V for one period of dt s; falls back to `command_blind` if q or qdot is not finite."""
        dt = float(dt) if math.isfinite(dt) and dt > 0 else 0.0
        # Plain floats: three joints at 1 kHz, numpy's per-call overhead would dominate.
        qdot = np.asarray(obs.qdot, float).ravel().tolist()
        pos = np.asarray(obs.q, float).ravel().tolist()
        dof = self.dof
        if len(qdot) != dof or len(pos) != dof or not all(map(math.isfinite, qdot + pos)):
            return self.command_blind(dt)
        u = self.u.tolist()
        u_lo, q_lo, q_hi = self._u_min_l, self._q_min_l, self._q_max_l
        bottom = [False] * dof
        lowering = [False] * dof
        for j in range(dof):
            at = (
                pos[j] <= q_lo[j] + BOTTOM_BAND_RAD
                if self._pull_l[j] > 0
                else pos[j] >= q_hi[j] - BOTTOM_BAND_RAD
            )
            bottom[j] = at and abs(qdot[j]) < BOTTOM_SPEED_RAD_S
            lowering[j] = u[j] > u_lo[j] + 1e-9 and not bottom[j]
        current = self._current_stage(lowering)
        for j in range(dof):
            v_down = -self._pull_l[j] * qdot[j]  # >0: lowering under gravity
            if bottom[j]:
                rate = self.vent
            elif v_down < -RISE_SPEED_RAD_S:
                # rising with its pull (the pressure held still lifts it, e.g. a valve that was filling):
                # bleed it whatever its stage, the faster the faster it rises, so it stops short of its stop
                rate = min(self.vent, self.ramp + RISE_BLEED_V_PER_RAD * (-v_down))
            elif self._stage_l[j] == current:
                rate = self.ramp * min(1.0, max(0.0, 1.0 - v_down / self.v_gov))
            else:
                rate = 0.0
            u[j] = min(self._u_max_l[j], max(u_lo[j], u[j] - rate * dt))
        self.u = np.array(u)
        return self.u.copy()

    def command_blind(self, dt: float) -> npt.NDArray[np.float64]:
        """(dof,) V with no usable q/qdot: hold the last finite command, ramp it down open-loop (staged)."""
        dt = float(dt) if math.isfinite(dt) and dt > 0 else 0.0
        u = self.u.tolist()
        lowering = [u[j] > self._u_min_l[j] + 1e-9 for j in range(self.dof)]
        current = self._current_stage(lowering)
        for j in range(self.dof):
            if self._stage_l[j] == current:
                u[j] = max(self._u_min_l[j], u[j] - self.blind * dt)
        self.u = np.array(u)
        return self.u.copy()

    def finished(self) -> bool:
        return bool(np.all(self.u <= self.u_min + 1e-9))
