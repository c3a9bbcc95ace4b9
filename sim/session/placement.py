"""Placing a simulated arm before its run: the start pose of a session and of a scenario (`sim.start`).

A simulated arm can be put at a pose by fiat (`plant.reset(q0)`), but what holds it there differs by actuator:

- motors: the drives hold the arm where it was placed with the joints' gravity torque (`plant.holding_command`);
  the session's mode takes over from that command, so the arm does not drop while the mode's bumpless start
  holds its first command (with zero torque a motor5 arm fell for 40 ms, 2 mm from the path, at 0.8 rad/s);
- valves: vented muscles hold no pose (a PAM arm put at q0 falls, the elbow past the overspeed trip within
  0.3 s), so the arm starts on its stops and is brought to q0 as a therapist brings it there before a session
  starts: passive `pid` along a minimum-jerk path of `APPROACH_S`, then held `SETTLE_S` while the muscles fill,
  with nobody in the device and the supervisor filtering every command. The plant's clock then restarts at 0
  (`plant.restart_clock`): the run begins with the arm at q0 and its muscles filled, and its mode takes over
  from the command applied last.

`place(plant, supervisor, obs, q0, patient)` does the second and returns the observation, the command that
holds the arm and what it did (`placed_s`, `error_deg`: the largest joint's distance from q0). It is a
ValueError naming the start pose when the arm cannot be brought there (a supervisor trip, or more than
`PLACE_TOLERANCE_DEG` away at the end); a plant error is the plant's own (`PlantError`).

Imports numpy and `controllers.modes` (the passive pid); never `backend`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

APPROACH_S = 3.0  # a PAM arm's way from its stops to the start pose (passive, minimum jerk)
SETTLE_S = 2.0  # then held there while its muscles fill, before the mode takes over
PLACE_TOLERANCE_DEG = 3.0  # a placement that ends further than this from q0 on any joint is refused


class MinJerk:
    """A joint-space reference from a to b (rad) along a minimum-jerk profile of T s from t0 (s), then b."""

    def __init__(self, a: np.ndarray, b: np.ndarray, t0_s: float, T: float):
        self.a, self.d, self.t0, self.T = a, b - a, t0_s, float(T)

    def _u(self, t_s: float) -> float:
        return min(max((t_s - self.t0) / self.T, 0.0), 1.0)

    def q_ref(self, t_s: float) -> np.ndarray:
        u = self._u(t_s)
        return self.a + self.d * (u * u * u * (10.0 + u * (-15.0 + 6.0 * u)))

    def qdot_ref(self, t_s: float) -> np.ndarray:
        u = self._u(t_s)
        return self.d * (30.0 * u * u * (1.0 - u) ** 2 / self.T)


class Approach:
    """A PAM arm brought from where it is (q_from, on its stops) to q0 (rad): passive `pid` along a minimum-jerk
    path of APPROACH_S from t0_s, then SETTLE_S held at q0 while the muscles fill (`place`, and the live
    assessment, `sim.assess.live`). `command(obs, dt)` is the passive mode's command for one control period;
    `steps` how many periods it takes."""

    def __init__(self, desc: Any, q_from: np.ndarray, q0: np.ndarray, t0_s: float):
        from controllers.modes import make_mode

        self.mode = make_mode("passive", "pid", desc, {})
        self.path = MinJerk(np.asarray(q_from, float).copy(), np.asarray(q0, float), float(t0_s), APPROACH_S)
        self.steps = int(round((APPROACH_S + SETTLE_S) / float(desc.control_period_s)))

    def command(self, obs: Any, dt: float) -> np.ndarray:
        command, _ = self.mode.step(obs, self.path, dt)
        return np.asarray(command, float)


def place(
    plant: Any, supervisor: Any, obs: Any, q0: np.ndarray, patient: Any = None
) -> tuple[Any, np.ndarray, dict]:
    """Bring a valve-driven arm from where it is (`obs`, on its stops) to q0 (rad) before its run (see the module
    docstring); `patient`, the virtual patient attached to the plant, is detached meanwhile. Returns (obs at q0
    with plant time 0, the command applied last, {"placed_s", "error_deg"})."""
    desc = plant.describe()
    dt = float(desc.control_period_s)
    q0 = np.asarray(q0, float)
    approach = Approach(desc, np.asarray(obs.q, float), q0, float(obs.t_s))
    t_end = float(obs.t_s) + approach.steps * dt
    if patient is not None:
        plant.set_patient(None)  # nobody in the device while it is placed
    u = np.asarray(supervisor.safe_command(obs), float)
    try:
        for _ in range(approach.steps):
            # the supervisor's clock runs up to 0, where the session's starts; the placement is the server's
            # own doing, before any client watches, so the watchdog is fed (every other guard acts)
            t = float(obs.t_s) - t_end
            supervisor.heartbeat(t)
            u, _ = supervisor.filter(t, obs, approach.command(obs, dt), None)
            if supervisor.tripped:
                raise ValueError(
                    f"start.pose: the {desc.device} arm could not be brought to its start pose: "
                    f"{supervisor.cause or 'safety stop'}"
                )
            u = np.asarray(plant.write(u), float)
            plant.step()
            obs = plant.read()
    finally:
        if patient is not None:
            plant.set_patient(patient)
    error_deg = float(np.max(np.abs(np.degrees(np.asarray(obs.q, float) - q0))))
    if not math.isfinite(error_deg) or error_deg > PLACE_TOLERANCE_DEG:
        raise ValueError(
            f"start.pose: the {desc.device} arm came to {error_deg:.1f} deg from its start pose, more than "
            f"{PLACE_TOLERANCE_DEG:g} deg"
        )
    plant.restart_clock()
    return (
        plant.read(),
        u.copy(),
        {"placed_s": round(approach.steps * dt, 3), "error_deg": round(error_deg, 3)},
    )
