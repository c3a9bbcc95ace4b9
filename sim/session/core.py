"""One session's core, clock-free: plant + mode + safety supervisor + game + the sample row, stepped by a driver.

Every driver runs the same object: the offline runner (`sim.scenario.run_scenario`, `exo simulate` and the seed
benchmarks) steps it as fast as it goes; the live runtime (`backend.runtime.worker`) paces it to the wall clock
(or the device's), carries commands to it and its rows and events to storage and the stream. So an offline run
and a live session of the same settings (same seed, no hand force) log the same samples.

    core = SessionCore(spec)          # spec: the session's tables (`backend.runtime.spec`, `sim.scenario`)
    core.start()
    while not core.done:
        core.step()                   # one control period
        core.apply({"op": "pause"})   # commands only between two steps (never inside one)
    core.take_chunks(), core.take_events()

`SessionCore(spec)` builds the parts from the spec (`sim.session.parts`): the device plant sized from `sizing`,
the reference trajectory (`sim.session.reference.SessionReference`: on the session's reference clock), the mode
controller, the virtual patient (simulation), the supervisor and the touch-the-ball game (`sim.session.game`).

Every control period `step()`:
    obs = plant.read()
    command, telemetry = mode.step(obs, ref, dt)            (only while running)
    applied, events = supervisor.filter(t, obs, command, X0)
    plant.write(applied); plant.step()
    game.step(t, x_ee); one sample row (`outcomes.columns`)
Parameter changes go through the mode's own bumpless `update_params`; starting, resuming and switching the
mode hand over from the previous applied command (the training modes' own `start`: they hold it for a few
steps and let the offset decay over their `bumpless_s`; a mode without one is blended over `ramp_s`), so the
actuators never jump. A passive mode that takes over an arm away from its joint reference (a switch from an
active mode, a resume after the safe state lowered or held it) first moves its reference from the measured
pose to where it stands (`SessionReference.rejoin_from`), the reference clock held meanwhile. While paused, the
plant keeps stepping on the supervisor's safe command (the real device keeps running too) and the reference
clock stands still; samples are logged throughout (the `state` column tells paused rows apart). A session ends
at its planned `duration_s` of running time (`completed`), by a command, or by a supervisor trip; the safe
command is then held for `settle_s` more (logged), and `done` is set.

Start pose: `start` (`sim.start`): by default a motor arm at the reference's first point, a PAM arm on its
stops. A placed motor arm starts on its drives' holding torque, and a PAM arm placed at a pose is first brought
there with its muscles filled, its clock restarted (`sim.session.placement`); the mode takes over from that
command. A device that cannot be placed (`describe().extra["supports_reset"]` False: hardware behind the bridge)
starts where it is, and a passive mode's joint reference first moves from the measured pose to the trajectory's
start (`SessionReference.start_from`). A device that does not answer its set-up is a `SpecError` on "device"
(a refusal naming it). A plant the device clocks (`device_clocked`) is paced by its own `step()`.

Why here, in sim/: the offline runner is part of the simulation, and sim/ must not import backend/ (the service
depends on the simulation, never the reverse); so the core, and the game and the session states it needs, live
below the service, and the service's runtime adds only pacing, IPC and storage. The core drives any `Plant`
(`sim.plant`: the MuJoCo simulation, or `backend.bridge`'s hardware link, handed in through the factories).

Imports numpy, `controllers.safety`, `outcomes.columns` and `sim.session` / `sim.start` / `sim.plant` at module
level; the simulation's parts and the controllers come through the factories. Never imports `backend`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from controllers.adaptation import Adapter
from outcomes.columns import SAFETY_CODES, STATE_CODES, columns_for
from sim.plant import PlantError
from sim.session.parts import Factories, SpecError, build_parts, resolve, stage
from sim.session.placement import place
from sim.session.states import FINAL_STATES, LIVE_STATES
from sim.start import start_pose

# the supervisor guards whose trip, when it ends a session, makes it a safety stop (the others, a non-finite reading
# or command, make it a fault of the device or the controller)
SAFETY_STOP_GUARDS = ("deviation_stop", "range_trip", "overspeed", "interaction_limit")
HAND_FORCE_MAX_N = 150.0  # a hand force from the stream above this is refused
HAND_FORCE_HOLD_S = 0.5  # a hand force not refreshed for this long drops to zero
RAMP_S_DEFAULT = 0.3  # bumpless blend at start, resume and mode switch
SETTLE_S_DEFAULT = 0.25  # safe command held (and logged) after the session ends
ADAPT_STEP_SHARE = 0.01  # adaptation: applied in steps of 1 % of the therapist's range
REJOIN_MIN_RAD = math.radians(1.0)  # a passive mode taking over an arm this far from its reference rejoins it
CHUNK_MAX_SAMPLES = 1000  # rows handed out at once (one second at 1 kHz): a chunk of the live log


class CommandError(Exception):
    """A command the loop refuses: `status` 409 (wrong state) or 422 (bad value), `field` names what."""

    def __init__(self, status: int, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.field = field


class SampleBuffer:
    """Preallocated rows for one chunk. `row()` hands out the next row (a view) to fill in place."""

    def __init__(self, columns: list[str], capacity: int = CHUNK_MAX_SAMPLES) -> None:
        self.columns = list(columns)
        self.capacity = capacity
        self._data = np.zeros((capacity, len(columns)))
        self.n = 0

    def row(self) -> np.ndarray:
        if self.n >= self.capacity:
            raise OverflowError("sample buffer full: take() it first")
        r = self._data[self.n]
        self.n += 1
        return r

    @property
    def full(self) -> bool:
        return self.n >= self.capacity

    def take(self) -> np.ndarray:
        """The filled rows (a copy), and the buffer empties."""
        out = self._data[: self.n].copy()
        self.n = 0
        return out


class SessionCore:
    """See the module docstring. `spec`: the session's tables, checked (`backend.runtime.spec.make_spec` for a live
    session, `sim.scenario.session_spec` for an offline run); `trajectory` None only for a mode that needs no
    reference (the offline runner's open loop)."""

    def __init__(self, spec: dict, factories: Factories | dict | None = None) -> None:
        self.factories = Factories(**factories) if isinstance(factories, dict) else (factories or Factories())
        self.spec = spec
        self.seed = int(spec.get("seed", 0))
        p = build_parts(spec, self.factories)
        self.sizing, self.plant, self.kin, self.trajectory, self.ref = (
            p.sizing,
            p.plant,
            p.kin,
            p.trajectory,
            p.ref,
        )
        self.mode, self.patient, self.supervisor, self.game = p.mode, p.patient, p.supervisor, p.game
        self.adaptation = p.adaptation
        # an assessment session (`sim.assess.live`): its protocol sets the goal, which is the mode's reference
        self.assessment = p.assessment
        if self.assessment is not None:
            self.ref = self.assessment.ref
        self._assessment_reported = False
        self.desc = self.plant.describe()
        self.dof = self.desc.dof
        self.dt = float(self.desc.control_period_s)
        self.cartesian = bool(getattr(self.trajectory, "cartesian", False))
        self.mode_name = spec["mode"]
        self.controller = spec.get("controller")
        self.estop_pending_t_mono: float | None = None
        self._mode_error_logged = False
        try:
            self._set_up(spec)
        except BaseException:  # whatever fails from here, the plant (a device link) is not left open
            self.plant.close()
            raise

    def _set_up(self, spec: dict) -> None:
        """The rest of the construction, once the parts exist: start pose, log columns, state."""
        # a simulated device has no clock of its own (the session process may step it in short bursts)
        self.simulated = bool(
            getattr(self.plant, "simulated", type(self.plant).__module__.startswith("sim."))
        )
        extra = self.desc.extra or {}
        # a device with its own clock (the bridge: `step()` blocks on the device's next STATE) paces the loop
        # itself; the session process then must not wait on the wall clock as well (`backend.runtime.worker`)
        self.device_clocked = bool(getattr(self.plant, "device_clocked", extra.get("device_clocked", False)))
        # a real device cannot be put at q0 by fiat: it starts where it is (`supports_reset` False)
        self.supports_reset = bool(extra.get("supports_reset", True))
        self.ramp_s = float(spec.get("ramp_s", RAMP_S_DEFAULT))
        self.settle_s = float(spec.get("settle_s", SETTLE_S_DEFAULT))
        self.duration_s = spec.get("duration_s")
        # start pose: the `start` table, by the same rule as sim.scenario (sim.start) - if the device can be
        # placed at all (a device behind the bridge starts where it is)
        start = spec.get("start") or {}
        with stage("start"):
            q0 = start_pose(start, self.desc, self.trajectory)
        if (
            self.assessment is not None
        ):  # the protocol's centre posture (a PAM arm: its stops, then approached)
            q0 = self.assessment.start_q0
        if not self.supports_reset:
            if start.get("pose", "rest") != "rest":
                raise SpecError(
                    "start",
                    f"start.pose = {start['pose']!r}: device {spec['device']!r} cannot be "
                    'placed; it starts where it is (pose "rest")',
                )
            q0 = None
        # a valve-driven arm cannot be put at a pose (vented muscles hold none): it starts on its stops and is
        # brought there before the run (`sim.session.placement`)
        place_q0 = None
        if (
            self.assessment is None
            and self.desc.actuator_kind == "valve_voltage"
            and start.get("pose", "rest") != "rest"
            and q0 is not None
        ):
            place_q0, q0 = q0, None
        try:
            self.obs = self.plant.reset(q0)
        except (PlantError, ValueError, OSError) as exc:
            # a device that does not answer its set-up (RESET, DISARM, coming to rest) is a refusal naming the
            # device, not a failure of the server (the caller closes the plant)
            raise SpecError("device", f"device {spec['device']!r} could not be set up: {exc}") from exc
        self.start_offset: np.ndarray | None = None  # set by start() for a device that starts where it is
        self._ref_offset_s = 0.0  # plant time - reference time, set as the reference clock (re)starts

        self.columns = columns_for(self.dof, self.desc.actuator_kind)
        # PAM devices log the joint torque of their muscles (motor devices: the `actuator` column is it); a
        # plant that cannot tell (the hardware bridge: the device reports pressures) logs NaN
        self._tau_robot = None
        self._tau_robot_nan: list[float] = []
        if self.desc.actuator_kind == "valve_voltage":
            self._tau_robot = getattr(self.plant, "actuator_torque", None)
            self._tau_robot_nan = [math.nan] * self.dof
        self.buffer = SampleBuffer(self.columns, CHUNK_MAX_SAMPLES)
        self.chunks: list[tuple[float, np.ndarray]] = []
        self._chunk_t0 = 0.0

        self.state = "created"
        self.end_cause: str | None = None
        self.end_reason: str | None = None  # sim.session.states.END_REASONS, once ended
        self.end_detail: dict = {}  # who, which guard and its values, the cause
        self._last_trip: dict | None = None  # the supervisor's latest trip event (kind, values)
        self.steps = 0
        self.t_s = 0.0  # session (plant) time of the next step, s
        self.ref_t_s = 0.0  # reference time: advances only while running
        self.ref_steps = 0  # (times are step counts x dt, so they do not drift by rounding)
        self.settle_left = 0
        self.done = False
        self.hand_force = np.zeros(3)
        self._hand_force_until = -1.0
        self.placement: dict | None = None  # what placing the arm did (`sim.session.placement`), if it was
        self._ramp_from = self._held_command(place_q0)
        self._ramp_t0 = 0.0
        self.last_cmd = np.zeros(self.dof)
        self.last_applied = self._ramp_from.copy()
        self.last_telemetry: dict = {}
        self.q_d = np.full(self.dof, np.nan)
        self.qdot_d = np.full(self.dof, np.nan)
        self._nan_dof = np.full(self.dof, np.nan)
        # X0 and its arc length: without a reference there is no path (NaN), a joint reference's starts at 0 on
        # its first running step (`_joint_path_point`)
        self.x0 = np.asarray(self.obs.x_ee, float).copy() if self.ref is not None else np.full(3, math.nan)
        self.s_m = 0.0 if self.ref is not None else math.nan
        self._x0_seen = False
        self.deviation_m = float("nan")
        self.tau_h_f = np.zeros(self.dof)
        self.params_version = 0
        self.estop_latency_ms: float | None = None
        self._pending_events: list[dict] = []
        self._set_up_adapter()

    def _held_command(self, place_q0: np.ndarray | None) -> np.ndarray:
        """The command the arm is held with when the session starts, which the mode takes over from: a PAM arm
        placed at `place_q0` the command that brought it there; a motor arm the plant placed (simulation) the
        drives' holding torque (`sim.session.placement`); otherwise the supervisor's safe command."""
        if place_q0 is not None:
            try:
                self.obs, u, info = place(self.plant, self.supervisor, self.obs, place_q0, self.patient)
            except PlantError as exc:
                raise SpecError("start", f"start.pose: the arm could not be placed: {exc}") from exc
            except ValueError as exc:
                raise SpecError("start", str(exc)) from exc
            self.placement = {"pose": (self.spec.get("start") or {}).get("pose"), **info}
            return np.asarray(u, float)
        hold = getattr(self.plant, "holding_command", None) if self.supports_reset else None
        held = hold() if callable(hold) else None
        if held is not None:
            return np.clip(np.asarray(held, float), self.supervisor.u_min, self.supervisor.u_max)
        return self.supervisor.safe_command(self.obs)

    def _set_up_adapter(self) -> None:
        """Assist-as-needed (`controllers.adaptation`), when the spec has an `adaptation` table: the adapter starts
        from the session's own support_pct and K1; `_adapt` applies its values as they ramp."""
        self.adapter: Adapter | None = None
        if self.adaptation is None:
            return
        p = self.mode.params_dict()
        self.adapter = Adapter(self.adaptation, support_pct0=p.get("support_pct"), K1_0=p.get("K1"))
        c = self.adaptation
        # a value is applied once it has moved this far from the one applied last: bumpless steps, not an event
        # every control period
        self._adapt_quantum: dict[str, float] = {
            "support_pct": ADAPT_STEP_SHARE * (c.support_pct_max - c.support_pct_min),
            "K1": ADAPT_STEP_SHARE * (c.K1_max - c.K1_min),
        }
        self._adapt_applied: dict[str, Any] = {
            k: p.get(k) for k in ("support_pct", "K1") if k in self.adapter.values(0.0)
        }

    # ------------------------------------------------------------------ construction helpers
    def _make_mode(self, mode: str, controller: str | None, params: dict):
        return resolve(self.factories.make_mode)(mode, controller, self.desc, params, kinematics=self.kin)

    def _hand_over(self) -> None:
        """Bumpless: the mode takes over from the command applied last (modes with `start`), else the
        loop blends from it over ramp_s."""
        if hasattr(self.mode, "start"):
            self.mode.start(self.obs, self.last_applied.copy())
            self._ramp_t0 = -1e9
        else:
            self._ramp_from = self.last_applied.copy()
            self._ramp_t0 = self.t_s

    # ------------------------------------------------------------------ events
    def _event(
        self,
        kind: str,
        message: str,
        data: dict | None = None,
        user_id: int | None = None,
        t_s: float | None = None,
    ) -> dict:
        ev = {
            "t_s": self.t_s if t_s is None else float(t_s),
            "kind": kind,
            "message": message,
            "data": data or {},
            "user_id": user_id,
        }
        self._pending_events.append(ev)
        return ev

    def take_events(self) -> list[dict]:
        out, self._pending_events = self._pending_events, []
        return out

    def _from_safety(self, evs: list[dict]) -> None:
        for e in evs:
            if e["kind"] == self.supervisor.trip_kind:
                self._last_trip = e
            kind = e["kind"] if "." in e["kind"] else "safety." + e["kind"]
            self._event(kind, e["cause"], e["values"], t_s=e["t_s"])

    # ------------------------------------------------------------------ state machine
    def start(self, user_id: int | None = None) -> None:
        if self.state != "created":
            raise CommandError(409, f"session is {self.state}: only a created session can start")
        if self.device_clocked:
            # a device's clock ran on while the session was set up, so the observation read then is stale:
            # start on its current STATE (the first COMMAND sent is the held safe command, which arms it)
            try:
                self.plant.step()
                self.obs = self.plant.read()
            except Exception as exc:  # noqa: BLE001 - as in step(): a plant failure faults the session
                self._plant_failed(exc)
                return
        if (
            self.desc.actuator_kind != "valve_voltage"
            and not self.supports_reset
            and self.mode_name == "passive"
            and self.ref is not None
        ):
            # the arm is where it is (now, not at set-up: it may have moved since): a mode that tracks the
            # joint reference (passive, on a joint trajectory or a Cartesian path's joint path) starts from the
            # measured pose and moves to the trajectory's start first; the active modes follow the nearest
            # point of the path from wherever the hand is
            self.start_offset = self.ref.start_from(np.asarray(self.obs.q, float))
        self.state = "running"
        self._restart_reference_clock()
        self.supervisor.reset(self.t_s)
        self._hand_over()
        self._event(
            "state.running",
            "session started",
            {
                "previous": "created",
                "mode": self.mode_name,
                "controller": self.controller,
                "params": _jsonable(self.mode.params_dict()),
                **({"placement": self.placement} if self.placement else {}),
            },
            user_id,
        )
        if self.adapter is not None:
            self._adapt(force=True)
        if self.game is not None:
            for e in self.game.start(self.ref_t_s, self.obs.x_ee):
                self._game_event(e)
        if self.assessment is not None:
            try:
                self._assessment_events(self.assessment.begin(self.obs))
            except Exception as exc:  # noqa: BLE001 - as in _advance_reference
                msg = f"assessment {self.assessment.protocol} failed: {type(exc).__name__}: {exc}"
                self.assessment.fail(msg)
                self._finish("faulted", msg)

    def _finish(
        self,
        state: str,
        cause: str,
        user_id: int | None = None,
        data: dict | None = None,
        reason: str | None = None,
    ) -> None:
        if self.assessment is not None and not self.assessment.done:
            self.assessment.abort(state, self.obs)  # the protocol ends with what it measured
        prev = self.state
        self.state = state
        self.end_cause = cause
        self.end_reason, self.end_detail = self._why_ended(state, cause, user_id, data or {}, reason)
        self.settle_left = int(round(self.settle_s / self.dt))
        if state != "stopped" and self.supervisor.state == "ok":
            self.supervisor.trip(self.t_s, "fault" if state == "faulted" else "stopped", "session_end", cause)
        self._event(f"state.{state}", cause, {"previous": prev, **(data or {})}, user_id)
        if self.assessment is not None and not self._assessment_reported:
            self._assessment_reported = True
            res = self.assessment.result or {}
            self._event(
                "assessment.result",
                f"assessment {self.assessment.protocol} "
                + ("complete" if res.get("completed") else "ended early")
                + f": {len(res.get('trials') or [])} trials",
                res,
            )
        if self.adapter is not None:
            # assist-as-needed's figures for the outcome metrics (`metrics.adaptation`, offline and live alike)
            summ = self.adapter.summary(self.ref_t_s)
            self._event(
                "adaptation.summary",
                f"assist-as-needed: {summ['balls']} balls, final "
                + ", ".join(
                    f"{k} {_brief(summ[f])}"
                    for k, f in (("support", "final_support_pct"), ("K1", "final_K1"))
                    if summ[f] is not None
                ),
                _jsonable(summ),
            )

    def _why_ended(self, state: str, cause: str, user_id, data: dict, reason: str | None) -> tuple[str, dict]:
        """The end reason (sim.session.states.END_REASONS) and its detail: who, which guard and its values."""
        who = {"user_id": user_id} if user_id is not None else {}
        if reason is not None:
            return reason, {"cause": cause, **who}
        if state == "interrupted":
            return "interrupted", {"cause": cause}
        if state == "estopped":
            return "estop", {
                "cause": cause,
                **who,
                **({"source": data["source"]} if data.get("source") else {}),
            }
        trip = self._last_trip if data.get("by") == "safety" else None
        if trip is not None and trip["kind"] in SAFETY_STOP_GUARDS:
            values = {k: v for k, v in (trip.get("values") or {}).items() if k != "state"}
            return "safety_stop", {"guard": trip["kind"], "cause": cause, **_jsonable(values)}
        if state == "faulted":
            return "fault", {"cause": cause, **({"guard": trip["kind"]} if trip is not None else {})}
        return "stopped", {"cause": cause, **who}

    def interrupt(self, cause: str) -> None:
        """The server is gone (or the process is told to quit): end now, safely."""
        if self.state in FINAL_STATES:
            return
        self.supervisor.trip(self.t_s, "stopped", "session_end", cause)
        self._finish("interrupted", cause)

    def apply(self, cmd: dict) -> dict:
        """Apply one command between steps. Returns a JSON-ready result; raises CommandError (409/422).

        cmd: {"op": "pause"|"resume"|"stop"|"estop"|"params"|"hand_force"|"heartbeat", "who": user id,
              "t_mono": the time.monotonic() the server received the request, ...}
        """
        handler = self._COMMANDS.get(str(cmd.get("op")))
        if handler is None:
            raise CommandError(422, f"unknown command {cmd.get('op')!r}", "op")
        return handler(self, cmd, cmd.get("who"))

    def _heartbeat(self, cmd: dict, who) -> dict:
        self.supervisor.heartbeat(self.t_s)
        return {"state": self.state}

    def _estop(self, cmd: dict, who) -> dict:
        st = self.state
        if self.done or st == "estopped" or self.supervisor.state == "estop":
            raise CommandError(
                409, f"session is already {st}" + (" and e-stopped" if st != "estopped" else "")
            )
        cause = cmd.get("cause") or "e-stop requested"
        self._from_safety(self.supervisor.estop(self.t_s, cause, who=None if who is None else str(who)))
        self.estop_pending_t_mono = cmd.get("t_mono")
        if st in FINAL_STATES:
            # still settling after a stop: the e-stop latches the supervisor and tells the device
            self._event("safety.estop_after_end", "e-stop while the session settled after " + st, {}, who)
        else:
            self._finish(
                "estopped", cause, who, {"requested_t_mono": cmd.get("t_mono"), "source": cmd.get("source")}
            )
        self._tell_device(cause)
        return {"state": self.state}

    def _pause(self, cmd: dict, who) -> dict:
        if self.state != "running":
            raise CommandError(409, f"session is {self.state}: only a running session can be paused")
        self.state = "paused"
        self.supervisor.trip(self.t_s, "paused", "pause", "paused by request")
        self._event("state.paused", "paused by request", {"previous": "running"}, who)
        return {"state": self.state}

    def _resume(self, cmd: dict, who) -> dict:
        if self.state != "paused":
            raise CommandError(409, f"session is {self.state}: only a paused session can be resumed")
        self._from_safety(self.supervisor.reset(self.t_s, who=None if who is None else str(who)))
        self.state = "running"
        self._restart_reference_clock()
        self._hand_over()
        self._event("state.running", "resumed", {"previous": "paused", **self._rejoin()}, who)
        return {"state": self.state}

    def _stop(self, cmd: dict, who) -> dict:
        if self.state not in LIVE_STATES:
            raise CommandError(
                409, f"session is {self.state}: only a running or paused session can be stopped"
            )
        self._finish("stopped", cmd.get("cause") or "stopped by request", who)
        return {"state": self.state}

    def _params(self, cmd: dict, who) -> dict:
        if self.state not in LIVE_STATES:
            raise CommandError(
                409, f"session is {self.state}: parameters can change only while it runs or is paused"
            )
        if self.assessment is not None:
            # what an assessment measures is the patient's own movement with the robot transparent: gains or a
            # mode changed midway would make its trials incomparable
            raise CommandError(
                409,
                "an assessment keeps the robot transparent: its mode and gains do not change while it runs",
            )
        return self._apply_params(dict(cmd.get("params") or {}), who)

    def _hand_force(self, cmd: dict, who) -> dict:
        """A force at the hand from the stream (the therapist playing the patient), held HAND_FORCE_HOLD_S
        unless refreshed; a zero force is the release."""
        if self.state in FINAL_STATES:
            raise CommandError(409, f"session is {self.state}")
        try:
            fa = np.asarray(cmd.get("force_n"), dtype=float).reshape(3)
        except (TypeError, ValueError):
            raise CommandError(
                422, "force_n must be a list of three numbers (N, world frame)", "force_n"
            ) from None
        if not np.all(np.isfinite(fa)) or np.linalg.norm(fa) > HAND_FORCE_MAX_N:
            raise CommandError(
                422, f"force_n must be finite with magnitude at most {HAND_FORCE_MAX_N} N", "force_n"
            )
        was, now = bool(np.any(self.hand_force)), bool(np.any(fa))
        self.hand_force = fa
        self._hand_force_until = self.t_s + HAND_FORCE_HOLD_S if now else -1.0
        self.supervisor.heartbeat(self.t_s)
        if hasattr(self.plant, "set_hand_force"):
            self.plant.set_hand_force(fa)
        if now != was:
            self._event(
                "hand_force.start" if now else "hand_force.end",
                "hand force applied" if now else "hand force released",
                {"force_n": fa.tolist()},
                who,
            )
        return {"state": self.state}

    _COMMANDS = {
        "heartbeat": _heartbeat,
        "estop": _estop,
        "pause": _pause,
        "resume": _resume,
        "stop": _stop,
        "params": _params,
        "hand_force": _hand_force,
    }

    def _restart_reference_clock(self) -> None:
        """The reference clock carries on from where it stood, at the plant's time (the modes ask at plant time;
        a device's clock does not start at 0)."""
        self._ref_offset_s = float(self.obs.t_s) - self.ref_t_s
        if self.ref is not None:
            self.ref.offset_s = self._ref_offset_s

    def _rejoin(self) -> dict:
        """A passive mode taking over an arm away from its joint reference (more than REJOIN_MIN_RAD on a
        joint: after an active mode, or a pause whose safe state lowered the arm) would drive it there at
        whatever speed its gains give (motor5 shoulder: 2.3 rad/s from 48 deg away); the reference instead
        moves from the measured pose to where it stands, like a session that starts where the arm is
        (`SessionReference.rejoin_from`). Returns the event data ({} if there was nothing to cover)."""
        if self.mode_name != "passive" or self.ref is None:
            return {}
        delta = self.ref.rejoin_from(np.asarray(self.obs.q, float), float(self.obs.t_s), REJOIN_MIN_RAD)
        if delta is None:
            return {}
        return {
            "approach_s": round(float(self.ref.approach_s), 3),
            "approach_from_deg": [round(math.degrees(v), 2) for v in delta],
        }

    def _apply_params(self, params: dict, who, by: str | None = None) -> dict:
        new_mode = params.pop("mode", None)
        new_ctrl = params.pop("controller", None)
        for key, v in (("mode", new_mode), ("controller", new_ctrl)):
            if v is not None and (not isinstance(v, str) or not v):
                raise CommandError(422, f"{key} must be a name, got {v!r}", key)
        old = self.mode.params_dict()
        if new_mode is not None or new_ctrl is not None:
            mode_name = new_mode or self.mode_name
            ctrl = (
                new_ctrl
                if new_ctrl is not None
                else (self.controller if new_mode in (None, self.mode_name) else None)
            )
            # the new mode keeps the gains it shares with the old one, plus what the request sets
            try:
                probe = self._make_mode(mode_name, ctrl, {})
                shared = {k: v for k, v in old.items() if k in probe.params_dict()}
                mode = self._make_mode(mode_name, ctrl, {**shared, **params})
            except (ValueError, TypeError, KeyError) as exc:
                raise CommandError(
                    422, str(exc).strip("'\""), _field_of(str(exc), {"mode": 1, **params})
                ) from None
            prev_mode = self.mode_name
            self.mode, self.mode_name = mode, mode_name
            self.controller = getattr(mode, "controller", ctrl)  # the one running, defaults included
            self._hand_over()
            self.params_version += 1
            rejoin = self._rejoin() if mode_name == "passive" and prev_mode != "passive" else {}
            self._event(
                "mode.changed",
                f"mode {prev_mode} -> {mode_name}",
                {
                    "previous": prev_mode,
                    "mode": mode_name,
                    "controller": self.controller,
                    "params": _jsonable(mode.params_dict()),
                    **rejoin,
                },
                who,
            )
            return {
                "state": self.state,
                "mode": mode_name,
                "params": _jsonable(mode.params_dict()),
                "params_version": self.params_version,
            }
        if not params:
            raise CommandError(422, "no parameter given", "params")
        try:
            self.mode.update_params(params)
        except (ValueError, TypeError, KeyError) as exc:
            raise CommandError(422, str(exc).strip("'\""), _field_of(str(exc), params)) from None
        new = self.mode.params_dict()
        if self.adapter is not None and by is None:
            # the therapist set an adapted parameter by hand: the adapter restarts from their value
            mine = {
                k: new.get(k)
                for k in self._adapt_applied
                if k in params or (k == "support_pct" and "F_g" in params)
            }
            if mine:
                self.adapter.take_over(self.ref_t_s, mine)
                self._adapt_applied.update(mine)
        # what the request set, and what it changed with it (support_pct sets F_g), old and new
        keys = sorted(set(params) | {k for k in new if _jsonable(old.get(k)) != _jsonable(new.get(k))})
        changed = {k: {"from": _jsonable(old.get(k)), "to": _jsonable(new.get(k))} for k in keys}
        changes = {k: {"old": v["from"], "new": v["to"]} for k, v in changed.items()}
        self.params_version += 1
        self._event(
            "params.changed",
            ("adaptation: " if by else "")
            + "changed "
            + "; ".join(f"{k} {_brief(v['old'])} -> {_brief(v['new'])}" for k, v in sorted(changes.items())),
            {"changed": changed, "changes": changes, **({"by": by} if by else {})},
            who,
        )
        return {"state": self.state, "params": _jsonable(new), "params_version": self.params_version}

    # ------------------------------------------------------------------ the step
    def step(self, lateness_ms: float = 0.0) -> None:
        """One control period. Raises nothing for plant errors: they fault the session."""
        if self.done:
            return
        obs = self.obs
        t = self.t_s
        st = self.state
        running = st == "running"
        if self._hand_force_until >= 0 and t > self._hand_force_until:
            self._hand_force_until = -1.0
            self.hand_force = np.zeros(3)
            if hasattr(self.plant, "set_hand_force"):
                self.plant.set_hand_force(None)
            self._event("hand_force.end", "hand force expired (no update)", {})
        cmd = self._mode_command(obs, t) if running else self.supervisor.safe_command(obs)
        self.last_cmd = cmd
        # the deviation stop is about leaving a path: only a Cartesian reference gives one
        applied, sev = self.supervisor.filter(t, obs, cmd, self.x0 if (running and self.cartesian) else None)
        if sev:
            self._from_safety(sev)
            self._after_safety()
        try:
            self.last_applied = np.asarray(self.plant.write(applied), dtype=float)
            self.plant.step()
            new_obs = self.plant.read()
        except Exception as exc:  # noqa: BLE001 - PlantError or a physics failure: fault, log, carry on safely
            self._plant_failed(exc)
            new_obs = obs
        self._record(obs, t, st, lateness_ms)
        self.steps += 1
        self.obs = new_obs
        self.t_s = self.steps * self.dt
        if running and self.state == "running":
            self._advance_reference(new_obs)
        if self.state in FINAL_STATES:
            if self.settle_left <= 0:
                self.done = True
            self.settle_left -= 1

    def _mode_command(self, obs, t: float) -> np.ndarray:
        """The mode's command for this period (its telemetry taken: q_d, X0, ...), blended from the last applied
        command over ramp_s for a mode without its own hand-over. A failure of the law is a NaN command, which
        the supervisor turns into a fault and the safe command this very step; its text is kept."""
        if self.assessment is not None and self.assessment.approaching:
            # a PAM arm being brought to the assessment's centre posture (passive, `sim.assess.rig.Approach`)
            self.last_telemetry = {}
            return self.assessment.approach_command(obs, self.dt)
        try:
            cmd, tel = self.mode.step(obs, self.ref, self.dt)
            tel = tel if isinstance(tel, dict) else {}
            cmd = np.asarray(cmd, dtype=float)
            self._take_telemetry(obs, tel)
        except Exception as exc:  # noqa: BLE001 - any failure of the law
            cmd, tel = np.full(self.dof, np.nan), {"error": f"{type(exc).__name__}: {exc}"}
            if not self._mode_error_logged:
                self._mode_error_logged = True
                self._event(
                    "mode.error",
                    f"controller failed: {type(exc).__name__}: {exc}",
                    {"mode": self.mode_name, "controller": self.controller},
                )
        self.last_telemetry = tel
        if self._ramp_t0 > -1e8:
            a = (t - self._ramp_t0) / self.ramp_s if self.ramp_s > 0 else 1.0
            if a < 1.0 and np.all(np.isfinite(cmd)):
                cmd = self._ramp_from + max(a, 0.0) * (cmd - self._ramp_from)
        return cmd

    def _advance_reference(self, new_obs) -> None:
        """A running period done: the reference clock, the game and the planned duration move on."""
        self.ref_steps += 1
        if self.device_clocked:
            # the device's clock: periods it ran without the loop (skipped, late) are reference time too, so the
            # game and the planned duration keep the time the modes' reference keeps
            self.ref_t_s = max(self.ref_t_s, float(new_obs.t_s) - self._ref_offset_s)
        else:
            self.ref_t_s = self.ref_steps * self.dt
        if self.game is not None:
            for e in self.game.step(self.ref_t_s, new_obs.x_ee):
                self._game_event(e)
        if self.adapter is not None:
            self._adapt()
        if self.assessment is not None:
            a = self.assessment
            try:
                self._assessment_events(a.on_sample(new_obs))
                if a.take_hand_over():  # a PAM arm brought to the centre posture: the active chain takes over
                    self._hand_over()
                    self._assessment_events(a.begin_protocol(new_obs))
            except Exception as exc:  # noqa: BLE001 - a failing protocol ends the session safely, said why
                msg = f"assessment {a.protocol} failed: {type(exc).__name__}: {exc}"
                a.fail(msg)
                self._finish("faulted", msg)
                return
            if a.done:
                self._finish("stopped", f"assessment {self.assessment.protocol} complete", reason="completed")
                return
        if self.duration_s is not None and self.ref_t_s >= self.duration_s - 1e-9:
            self._finish("stopped", f"planned duration {self.duration_s} s reached", reason="completed")

    def _assessment_events(self, evs: list[dict]) -> None:
        for e in evs:
            self._event(e["kind"], e["message"], e["data"])

    def _take_telemetry(self, obs, tel: dict) -> None:
        """q_d, qdot_d, filtered tau_h and X0 from the mode's telemetry (`controllers.modes` names), or from
        the reference where the mode does not say."""
        qr = tel.get("q_ref")
        if qr is not None:
            self.q_d = np.array(qr, float)
        elif self.mode_name == "passive" and self.ref is not None:
            self.q_d = self.ref.q_ref(obs.t_s)  # the reference is asked at plant time, as the modes do
        else:
            self.q_d = self._nan_dof  # active modes follow the patient, not a joint target
        qd = tel.get("qdot_d")
        self.qdot_d = np.array(qd, float) if qd is not None else self._nan_dof
        thf = tel.get("tau_h_filtered")
        self.tau_h_f = np.array(thf, float) if thf is not None else obs.tau_h
        x0 = tel.get("x0")
        if x0 is not None:
            self.x0 = np.array(x0, float)
            sm = tel.get("s_m")
            if sm is not None:
                self.s_m = float(np.asarray(sm).ravel()[0])
        elif self.cartesian:
            x0, s, _ = self.trajectory.nearest(obs.x_ee)
            self.x0 = x0
            self.s_m = float(s)
        elif self.ref is not None:
            self._joint_path_point()
        d = obs.x_ee - self.x0
        self.deviation_m = math.sqrt(float(d @ d))

    def _joint_path_point(self) -> None:
        """A joint reference's X0: its own point fk(q_d) (the joint path traced in space; a passive mode's q_d is
        the reference now), and s_m the arc length X0 has travelled since the session started."""
        x0 = np.asarray(self.kin.fk(self.q_d), float)
        if self._x0_seen:
            d = x0 - self.x0
            self.s_m += math.sqrt(float(d @ d))
        self._x0_seen = True
        self.x0 = x0

    def _after_safety(self) -> None:
        sup = self.supervisor.state
        if self.state == "running":
            if sup == "paused":
                self.state = "paused"
                self._event(
                    "state.paused",
                    self.supervisor.cause or "paused by the supervisor",
                    {"previous": "running", "by": self.supervisor.trip_kind or "safety"},
                )
            elif sup == "stopped":
                self._finish(
                    "stopped", self.supervisor.cause or "stopped by the supervisor", data={"by": "safety"}
                )
            elif sup == "fault":
                self._finish("faulted", self.supervisor.cause or "fault", data={"by": "safety"})
                self._tell_device(self.supervisor.cause or "fault")
            elif sup == "estop":
                self._finish("estopped", self.supervisor.cause or "e-stop")
                self._tell_device(self.supervisor.cause or "e-stop")
        elif self.state == "paused" and sup == "fault":
            self._finish("faulted", self.supervisor.cause or "fault", data={"by": "safety"})
            self._tell_device(self.supervisor.cause or "fault")

    def _tell_device(self, cause: str) -> None:
        """A plant that is a device link (`BridgePlant.estop`) is told to latch its own e-stop: the device
        then lowers the arm by itself (the same `PamLowering`) even if this server dies next. Best effort:
        a link that fails here is already failing, and the supervisor's safe command still goes out."""
        estop = getattr(self.plant, "estop", None)
        if not callable(estop):
            return
        try:
            estop(f"server: {cause}"[:120])
        except Exception as exc:  # noqa: BLE001 - never let the warning path break the safe path
            self._event(
                "safety.device_estop_failed", f"could not tell the device: {type(exc).__name__}: {exc}", {}
            )

    def fail_safe(self, exc: BaseException) -> None:
        """The session process failed outside the step's own guards: trip the supervisor to fault, tell a
        device link to latch its own stop (it lowers the arm by itself), and write the safe command once,
        each best effort. Events go to `take_events` as usual."""
        msg = f"session process error: {type(exc).__name__}: {exc}"
        try:
            self._from_safety(self.supervisor.trip(self.t_s, "fault", "process_error", msg))
        except Exception:  # noqa: BLE001
            pass
        self._tell_device(msg)
        try:
            safe = self.supervisor.safe_command(self.obs)
            applied, ev = self.supervisor.filter(self.t_s, self.obs, safe, None)
            self._from_safety(ev)
            self.last_applied = np.asarray(self.plant.write(applied), dtype=float)
        except Exception:  # noqa: BLE001 - the plant may be what failed
            pass
        if self.state not in FINAL_STATES:
            self.state = "faulted"
            self.end_cause = msg
            self.end_reason, self.end_detail = "fault", {"cause": msg}
        self.done = True

    def _plant_failed(self, exc: Exception) -> None:
        msg = f"plant error: {type(exc).__name__}: {exc}"
        self.supervisor.trip(self.t_s, "fault", "plant_error", msg)
        counters = getattr(exc, "counters", None)  # BridgeLinkError: the link's counters at the failure
        self._event(
            "safety.plant_error", msg, {"counters": dict(counters)} if isinstance(counters, dict) else {}
        )
        self._tell_device(msg)
        if self.state not in FINAL_STATES:
            self._finish("faulted", msg)
        self.settle_left = 0  # a broken plant cannot be stepped any more
        self.done = True

    def _game_event(self, e: dict) -> None:
        data = dict(e["values"])
        if "ball_m" in data:
            data["position_m"] = data["ball_m"]
        self._event(e["kind"], e["cause"], data, t_s=self.t_s)
        if self.adapter is not None and e["kind"] in ("game.touch", "game.miss"):
            ev = self.adapter.on_ball(self.ref_t_s, e["kind"] == "game.touch")
            if ev is not None:
                self._event("adaptation", ev["cause"], _jsonable(ev["values"]))

    def _adapt(self, force: bool = False) -> None:
        """The adapter's values at this running time, applied through the parameter update a therapist's change
        takes (`_apply_params`: bumpless, a `params.changed` event with old and new values, by "adaptation")
        once one has moved ADAPT_STEP_SHARE of its range from the value applied last, or reached its target."""
        ad = self.adapter
        if ad is None:
            return
        t = self.ref_t_s
        want = ad.values(t)
        final = ad.level(t) == ad.target
        change, due = {}, force or final
        for k, v in want.items():
            old = self._adapt_applied.get(k)
            if old is None or not isinstance(old, (int, float)):
                change[k], due = v, True
                continue
            d = abs(v - old)
            if d > 1e-6:
                change[k] = v
                due = due or d >= self._adapt_quantum[k] - 1e-12
        if not change or not due:  # (the adapted values move together, in one event)
            return
        change = {k: round(float(v), 6) for k, v in change.items()}
        self._apply_params(dict(change), None, by="adaptation")
        self._adapt_applied.update(change)

    def flush(self) -> None:
        """Close the chunk being filled (if it holds any rows) and queue it in `chunks`."""
        if self.buffer.n:
            self.chunks.append((self._chunk_t0, self.buffer.take()))
        self._chunk_t0 = self.t_s

    def take_chunks(self) -> list[tuple[float, np.ndarray]]:
        """Finished chunks (t0_s, rows (n, ncols)) since the last call, in order."""
        out, self.chunks = self.chunks, []
        return out

    def _record(self, obs, t: float, st: str, lateness_ms: float) -> None:
        if self.buffer.full:
            self.chunks.append((self._chunk_t0, self.buffer.take()))
            self._chunk_t0 = t
        r = self.buffer.row()
        # one assignment of the whole row (in `columns_for` order): far cheaper than a slice per signal
        r[:] = (
            [t, self.ref_t_s, STATE_CODES.get(st, 2), SAFETY_CODES[self.supervisor.state]]
            + obs.q.tolist()
            + obs.qdot.tolist()
            + self.q_d.tolist()
            + self.qdot_d.tolist()
            + obs.x_ee.tolist()
            + self.x0.tolist()
            + [self.s_m, self.deviation_m]
            + obs.tau_h.tolist()
            + self.tau_h_f.tolist()
            + self.last_cmd.tolist()
            + self.last_applied.tolist()
            + obs.actuator.tolist()
            + self.hand_force.tolist()
            + [self.game.score if self.game is not None else 0, lateness_ms]
            + (self._tau_robot().tolist() if self._tau_robot is not None else self._tau_robot_nan)
        )

    # ------------------------------------------------------------------ the stream
    def frame(self) -> dict:
        """A JSON-ready snapshot for the watchers (q, q_d, X, X0, tau_h raw/filtered, commands, states)."""
        o = self.obs
        return {
            "type": "frame",
            "t_s": round(self.t_s, 6),
            "ref_t_s": round(self.ref_t_s, 6),
            "step": self.steps,
            "state": self.state,
            "mode": self.mode_name,
            "controller": self.controller,
            "q_rad": _jsonable(o.q),
            "qdot_rad_s": _jsonable(o.qdot),
            "q_d_rad": _jsonable(self.q_d),
            "qdot_d_rad_s": _jsonable(self.qdot_d),
            "x_ee_m": _jsonable(o.x_ee),
            "x0_m": _jsonable(self.x0),
            "s_m": self.s_m,
            "deviation_m": _jsonable(self.deviation_m),
            "tau_h_nm": _jsonable(o.tau_h),
            "tau_h_f_nm": _jsonable(self.tau_h_f),
            "u_cmd": _jsonable(self.last_cmd),
            "u_applied": _jsonable(self.last_applied),
            "actuator": _jsonable(o.actuator),
            "hand_force_n": _jsonable(self.hand_force),
            "safety": self.supervisor.status(),
            "game": self.game.state(self.ref_t_s) if self.game is not None else None,
            "params": _jsonable(self.mode.params_dict()),
            "params_version": self.params_version,
            "adaptation": self._adaptation_status(),
            "assessment": self.assessment.status() if self.assessment is not None else None,
        }

    def _adaptation_status(self) -> dict | None:
        """Assist-as-needed as the live page shows it (None without it): the success over the moving window and
        how many balls it holds, the band, and the level of assistance now and where it is going (0-1 of the
        therapist's range)."""
        ad = self.adapter
        if ad is None:
            return None
        c = ad.config
        rate = ad.success_rate()
        return {
            "success_rate": None if rate is None else round(rate, 4),
            "balls_in_window": min(ad.balls, c.window_balls),
            "window_balls": c.window_balls,
            "target_success": list(c.target_success),
            "adapt": list(c.adapt),
            "level": round(ad.level(self.ref_t_s), 4),
            "target_level": round(ad.target, 4),
        }

    def close(self) -> None:
        try:
            self.plant.close()
        except Exception:  # noqa: BLE001 - closing is best effort
            pass


def _brief(v) -> str:
    """A parameter's value in an event message: numbers to 4 significant digits, vectors in brackets."""
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_brief(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _field_of(message: str, params: dict) -> str | None:
    """The parameter a validation message is about (the first parameter name it mentions)."""
    for k in sorted(params, key=len, reverse=True):
        if k in message:
            return k
    return None


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return [float(x) if math.isfinite(x) else None for x in v.ravel().tolist()]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v
