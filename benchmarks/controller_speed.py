"""Closed-loop speed of every training mode on every device, against bare `mujoco.mj_step` on the same model.

One closed-loop step is what a live session or `exo simulate` runs 1000 times per simulated second:
`obs = plant.read()` -> `mode.step(obs, ref, dt)` (the control law, with its kinematics and nearest-point
query) -> `plant.write(u)` -> `plant.step()` (actuation hook, virtual patient, sensors, physics, checks).
Target (issue 4): every mode at 50x real time or faster, i.e. at most 20 us per 1 ms step, on one core.

Measured in one process, interleaved in chunks so that the load of a shared machine hits every case alike;
figures are medians over the chunks, and ratios are to the bare mj_step of the same model measured in the
same chunk round. The controller alone (mode.step on a fixed observation) is printed too. Each section is
timed on two clocks: CPU time of the process (`time.process_time`: what a step costs on the core it runs
on, the target's measure) and wall time (`time.perf_counter`: also counts the time the process waited while
other work had the core, so it reads high on a shared, loaded machine). The load average is printed beside.
Results: benchmarks/results/controller_speed.{json,md}.
"""
from __future__ import annotations

import os
import time

import numpy as np

from benchmarks.seed000_common import peak_rss_mb, write_results

NAME = "controller_speed"
CHUNK = 2000
ROUNDS = 15
TARGET_US = 20.0


def _cases():
    return [("motor5", "passive", "pid"), ("motor5", "active", "mfasmc"), ("motor5", "resistance", "mfasmc"),
            ("motor3", "passive", "pid"), ("motor3", "active", "mfasmc"), ("motor3", "resistance", "mfasmc"),
            ("pam3", "passive", "pid"), ("pam3", "passive", "dim_ap"), ("pam3", "active", "mfasmc"),
            ("pam3", "resistance", "mfasmc")]


class _Case:
    def __init__(self, device, mode, controller):
        import mujoco

        from controllers.modes import make_mode
        from sim.devices import kinematics, make_plant
        from sim.patient import VirtualPatient
        from sim.trajectories import make_trajectory

        self.name = f"{device} {mode}/{controller}"
        self.device, self.mode, self.controller = device, mode, controller
        kin = kinematics(device)
        self.plant = make_plant(device, seed=1)
        desc = self.plant.describe()
        path = make_trajectory({"kind": "line", "speed_m_s": 0.05}, desc, kin)
        if mode == "passive":
            self.ref = make_trajectory({"kind": "sine", "frequency_hz": 0.1, "amplitude_deg": 10,
                                        "offset_deg": np.degrees(path.q_start()).tolist()}, desc, kin)
            profile = "passive"
        else:
            self.ref = path
            profile = "moderate"
        self.patient = VirtualPatient(profile, desc.dof, self.ref, seed=2)
        self.plant.set_patient(self.patient)
        self.obs = self.plant.reset(self.ref.q_start())
        self.modeobj = make_mode(mode, controller, desc, {}, kinematics=kin)
        self.modeobj.start(self.obs, self.plant.data.qfrc_bias.copy() if desc.actuator_kind == "motor_torque"
                           else np.full(desc.dof, 3.0))
        self.bare_model = self.plant.model
        self.bare_data = mujoco.MjData(self.bare_model)
        self.bare_data.qpos[:] = self.ref.q_start()
        self._mj_step = mujoco.mj_step
        self.t = {"bare": [], "loop": [], "ctrl": [], "bare_wall": [], "loop_wall": [], "ctrl_wall": []}
        self.steps = 0

    def chunk(self):
        m, d, step = self.bare_model, self.bare_data, self._mj_step
        cpu, wall = time.process_time, time.perf_counter
        c0, w0 = cpu(), wall()
        for _ in range(CHUNK):
            step(m, d)
        c1, w1 = cpu(), wall()
        plant, mode, ref, obs = self.plant, self.modeobj, self.ref, self.obs
        for _ in range(CHUNK):
            u, _ = mode.step(obs, ref, 0.001)
            plant.write(u)
            plant.step()
            obs = plant.read()
        c2, w2 = cpu(), wall()
        for _ in range(CHUNK):
            mode.step(obs, ref, 0.001)
        c3, w3 = cpu(), wall()
        self.obs = obs
        self.steps += CHUNK
        k = 1e6 / CHUNK
        for key, a, b in (("bare", c0, c1), ("loop", c1, c2), ("ctrl", c2, c3)):
            self.t[key].append((b - a) * k)
        for key, a, b in (("bare_wall", w0, w1), ("loop_wall", w1, w2), ("ctrl_wall", w2, w3)):
            self.t[key].append((b - a) * k)


def _breakdown(device: str = "motor5") -> dict:
    """Where one motor5 active step goes: each part timed alone, as a multiple of bare mj_step."""
    import mujoco

    c = _Case(device, "active", "mfasmc")
    plant, mode, ref = c.plant, c.modeobj, c.ref
    obs = plant.read()
    u, _ = mode.step(obs, ref, 0.001)
    q, qd, x = obs.q, obs.qdot, obs.x_ee
    J = plant.jacobian()
    parts = {
        "bare mj_step": lambda: mujoco.mj_step(c.bare_model, c.bare_data),
        "plant.read": plant.read,
        "plant.write": lambda: plant.write(u),
        "plant.step (hook, patient, physics, checks)": plant.step,
        "patient.torque alone": lambda: c.patient.torque(1.0, q, qd, x, J),
        "mode.step (kinematics, X0, filter, admittance, MFASMC)": lambda: mode.step(obs, ref, 0.001),
    }
    res = {}
    for _ in range(5):
        for name, f in parts.items():
            t0 = time.process_time()
            for _ in range(CHUNK):
                f()
            res.setdefault(name, []).append((time.process_time() - t0) / CHUNK * 1e6)
    med = {k: float(np.median(v)) for k, v in res.items()}
    return {k: {"us": v, "x_bare": v / med["bare mj_step"]} for k, v in med.items()}


def run(write: bool = True) -> dict:
    t_start = time.perf_counter()
    breakdown = _breakdown()
    cases = [_Case(*c) for c in _cases()]
    for c in cases:           # warm-up: compiled kernels loaded, caches hot
        c.chunk()
        c.t = {k: [] for k in c.t}
    for _ in range(ROUNDS):
        for c in cases:
            c.chunk()
    rows = {}
    for c in cases:
        bare = float(np.median(c.t["bare"]))
        loop = float(np.median(c.t["loop"]))
        ctrl = float(np.median(c.t["ctrl"]))
        ratio = float(np.median(np.array(c.t["loop"]) / np.array(c.t["bare"])))
        bare_w = float(np.median(c.t["bare_wall"]))
        loop_w = float(np.median(c.t["loop_wall"]))
        rows[c.name] = {"bare_mj_step_us": bare, "closed_loop_us": loop, "controller_us": ctrl,
                        "bare_mj_step_wall_us": bare_w, "closed_loop_wall_us": loop_w,
                        "closed_loop_wall_over_bare": float(np.median(np.array(c.t["loop_wall"])
                                                                      / np.array(c.t["bare_wall"]))),
                        "closed_loop_over_bare": ratio, "closed_loop_steps_per_s": 1e6 / loop,
                        "realtime_factor": 1000.0 / loop, "bare_steps_per_s": 1e6 / bare,
                        "meets_50x": loop <= TARGET_US}
    load = os.getloadavg()
    out = {"name": NAME, "chunk_steps": CHUNK, "rounds": ROUNDS, "target_us": TARGET_US, "clock": "process_time",
           "results": rows,
           "breakdown_motor5_active": breakdown,
           "load_average_1_5_15": load, "cpu_count": os.cpu_count(),
           "all_meet_50x": all(r["meets_50x"] for r in rows.values()),
           # a target, not a must-hold: absolute speed depends on what else the machine runs
           "goals": {f"{name}: 50x real time (<= {TARGET_US:g} us per closed-loop step)": r["meets_50x"]
                     for name, r in rows.items()},
           "peak_rss_mb": peak_rss_mb(),
           "bench_wall_s": time.perf_counter() - t_start}
    text = _table(out)
    print(text)
    if write:
        write_results(NAME, out, text)
    return out


def _table(out: dict) -> str:
    lines = ["## Closed-loop speed per mode and device (median of chunks, one run)", "",
             ("CPU time per 1 ms step on the core it runs on (process_time); wall time beside (perf_counter: "
              "includes waiting for the core on a shared machine)."), "",
             ("| device mode/controller | bare mj_step (us) | closed loop (us/step) | x real time | loop / bare "
              "| controller alone (us) | 50x target | wall: bare / loop (us) |"), "|---|---|---|---|---|---|---|---|"]
    for name, r in out["results"].items():
        lines.append(f"| {name} | {r['bare_mj_step_us']:.2f} | {r['closed_loop_us']:.2f} | {r['realtime_factor']:.0f} | "
                     f"{r['closed_loop_over_bare']:.1f} | {r['controller_us']:.2f} | "
                     f"{'yes' if r['meets_50x'] else '**no**'} | {r['bare_mj_step_wall_us']:.2f} / "
                     f"{r['closed_loop_wall_us']:.2f} |")
    lines += ["", "Where a motor5 active step goes (each part alone, CPU time):", "", "| part | us | x bare mj_step |",
              "|---|---|---|"]
    lines += [f"| {k} | {v['us']:.2f} | {v['x_bare']:.1f} |" for k, v in out["breakdown_motor5_active"].items()]
    la = out["load_average_1_5_15"]
    lines.append(f"\nload average {la[0]:.1f} / {la[1]:.1f} / {la[2]:.1f} on {out['cpu_count']} cores while measured; "
                 f"peak RSS {out['peak_rss_mb']:.0f} MB; {out['bench_wall_s']:.1f} s wall")
    return "\n".join(lines)


if __name__ == "__main__":
    run()
