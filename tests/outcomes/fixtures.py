"""A stored, ended session with samples and events, written straight into the database (no runtime)."""
import datetime as dt
import zlib

import numpy as np

FS = 1000.0


def synthetic_samples(n=4000, dof=3):
    """Columns as the session runtime logs them: a minimum-jerk reach along x, joint tracking with error."""
    t = np.arange(n) / FS
    tau = np.clip((t - 0.5) / 2.0, 0, 1)
    s = 0.2 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    cols = {"t_s": t, "state": np.zeros(n)}
    for i in range(dof):
        cols[f"q_d_{i}"] = 0.4 + 0.2 * np.sin(2 * np.pi * 0.5 * t + i)
        cols[f"q_{i}"] = cols[f"q_d_{i}"] + np.radians(1.0 + i) * np.sin(2 * np.pi * 2 * t)
        cols[f"qdot_{i}"] = np.gradient(cols[f"q_{i}"], 1 / FS)
        cols[f"tau_h_{i}"] = 0.5 * np.sin(2 * np.pi * 0.5 * t)
        cols[f"tau_h_f_{i}"] = 0.45 * np.sin(2 * np.pi * 0.5 * t - 0.1)
        cols[f"u_cmd_{i}"] = 1.0 + 0.5 * np.cos(t)
        cols[f"u_applied_{i}"] = np.minimum(cols[f"u_cmd_{i}"], 1.4)
        cols[f"actuator_{i}"] = 0.8 * np.cos(2 * np.pi * 0.5 * t)
    for k, v in enumerate((0.3 + s, np.zeros(n), 0.1 + 0.3 * s)):
        cols[f"x_ee_{k}"] = v
    for k, v in enumerate((0.3 + s, np.zeros(n), 0.1 + 0.25 * s)):
        cols[f"x0_{k}"] = v
    cols["s_m"] = s
    return cols


EVENTS = [
    (0.0, "state.running", "session started", {}),
    (0.2, "game.spawn", "ball 1", {"ball": 1, "ball_m": [0.5, 0.0, 0.16]}),
    (2.4, "game.touch", "ball 1 touched", {"ball": 1}),
    (2.4, "game.spawn", "ball 2", {"ball": 2, "ball_m": [0.3, 0.0, 0.1]}),
    (3.0, "params.changed", "K1 200 -> <800>", {"K1": 800}),
    (3.9, "state.stopped", "stopped", {}),
]


def store_session(sessionmaker, patient_id, therapist_id, device="motor3", state="stopped", samples=None):
    """Insert an ended session with chunks of <= 1000 rows and the EVENTS; returns its id."""
    from backend.models import SessionEvent, SessionSampleChunk, TrainingSession

    samples = samples if samples is not None else synthetic_samples()
    columns = list(samples)
    data = np.stack([samples[c] for c in columns], axis=1)
    with sessionmaker() as db:
        row = TrainingSession(patient_id=patient_id, therapist_id=therapist_id, device=device, mode="active",
                              controller="mfasmc", state=state, steps_run=len(data),
                              config={"trajectory": {"kind": "line", "speed_m_s": 0.1},
                                      "params": {"K1": 200, "F_g": [0, 0, 2]}, "virtual_patient": None},
                              started_at=dt.datetime(2024, 5, 1, 9, 0, tzinfo=dt.UTC),
                              ended_at=dt.datetime(2024, 5, 1, 9, 4, tzinfo=dt.UTC))
        db.add(row)
        db.flush()
        for seq, start in enumerate(range(0, len(data), 1000)):
            block = np.ascontiguousarray(data[start:start + 1000], dtype="<f8")
            db.add(SessionSampleChunk(session_id=row.id, seq=seq, t0_s=float(block[0, 0]), n_samples=len(block),
                                      columns=columns, compression="zlib", payload=zlib.compress(block.tobytes())))
        for seq, (t, kind, msg, d) in enumerate(EVENTS):
            db.add(SessionEvent(session_id=row.id, seq=seq, t_s=t, kind=kind, message=msg, data=d,
                                user_id=therapist_id if kind == "params.changed" else None))
        db.commit()
        return row.id


def assert_same_metrics(got: dict, want: dict, rel=1e-9) -> None:
    """Every documented metric equal (floats to rel), the per-ball rows too."""
    import pytest

    from sim.metrics import METRICS

    for name in list(METRICS) + ["balls_pending", "n_samples", "joint_names"]:
        g, w = got.get(name), want.get(name)
        if isinstance(w, (float, list)) and w and not isinstance(w[0] if isinstance(w, list) else 0, str):
            assert g == pytest.approx(w, rel=rel, abs=1e-12), name
        else:
            assert g == w, name
    assert len(got["balls"]) == len(want["balls"])
    for gb, wb in zip(got["balls"], want["balls"], strict=True):
        assert gb["outcome"] == wb["outcome"]
        for k in ("time_to_target_s", "reaction_time_s", "sparc"):
            assert (gb[k] is None) == (wb[k] is None) and (wb[k] is None or gb[k] == pytest.approx(wb[k], rel=rel))
