"""Full-rate sample rows of a live session: the column layout, the chunk buffer, and chunk (de)coding.

One row per control step. Column names follow `sim.metrics` (vector signals as `name_0, name_1, ...`) so
the outcome metrics read a session log as they read an offline run; `UNITS` gives each column's unit for
the CSV header. A chunk (table `session_sample_chunk`) is a C-order little-endian float64 array of shape
(n_samples, len(columns)), zlib-compressed, holding at most `CHUNK_MAX_SAMPLES` rows (one second at 1 kHz).

Imports numpy only (the session process and the API both use it).
"""
from __future__ import annotations

import zlib

import numpy as np

CHUNK_MAX_SAMPLES = 1000
COMPRESSION = "zlib"
ZLIB_LEVEL = 1          # fast: the session process compresses a chunk a second beside the 1 kHz loop

# Codes of the `state` column (the session state while the step ran).
STATE_CODES = {"running": 0, "paused": 1, "stopping": 2}
# Codes of the `safety` column (the supervisor state after the step).
SAFETY_CODES = {"ok": 0, "paused": 1, "stopped": 2, "fault": 3, "estop": 4}


def columns_for(dof: int, actuator_kind: str) -> list[str]:
    """Column names for a device with `dof` joints. A valve-driven (PAM) device adds `tau_robot_i`, the
    joint torque its muscles applied (N m; NaN where the plant cannot tell, as over the hardware bridge),
    for the work metrics; on a motor device the `actuator` column is that torque."""
    def vec(name, n):
        return [f"{name}_{i}" for i in range(n)]
    return (["t_s", "ref_t_s", "state", "safety"]
            + vec("q", dof) + vec("qdot", dof) + vec("q_d", dof) + vec("qdot_d", dof)
            + vec("x_ee", 3) + vec("x0", 3) + ["s_m", "deviation_m"]
            + vec("tau_h", dof) + vec("tau_h_f", dof)
            + vec("u_cmd", dof) + vec("u_applied", dof) + vec("actuator", dof)
            + ["hand_force_0", "hand_force_1", "hand_force_2", "game_score", "lateness_ms"]
            + (vec("tau_robot", dof) if actuator_kind == "valve_voltage" else []))


def units_for(columns: list[str], actuator_kind: str) -> dict[str, str]:
    """Unit of each column (for the CSV header)."""
    u_unit = "V" if actuator_kind == "valve_voltage" else "N m"
    a_unit = "MPa" if actuator_kind == "valve_voltage" else "N m"
    table = {"t_s": "s", "ref_t_s": "s", "state": "code", "safety": "code", "q": "rad", "qdot": "rad/s",
             "q_d": "rad", "qdot_d": "rad/s", "x_ee": "m", "x0": "m", "s_m": "m", "deviation_m": "m", "tau_h": "N m",
             "tau_h_f": "N m", "u_cmd": u_unit, "u_applied": u_unit, "actuator": a_unit, "hand_force": "N",
             "game_score": "count", "lateness_ms": "ms", "tau_robot": "N m"}
    out = {}
    for c in columns:
        base = c.rsplit("_", 1)[0] if c.rsplit("_", 1)[-1].isdigit() else c
        out[c] = table.get(base, table.get(c, "1"))
    return out


class SampleBuffer:
    """Preallocated rows for one chunk. `row()` hands out the next row (a view) to fill in place."""

    def __init__(self, columns: list[str], capacity: int = CHUNK_MAX_SAMPLES) -> None:
        self.columns = list(columns)
        self.index = {c: i for i, c in enumerate(self.columns)}
        self.capacity = capacity
        self._data = np.zeros((capacity, len(columns)))
        self.n = 0

    def slices(self, *names: str) -> list[slice]:
        """Column slices for contiguous groups, e.g. slices('q') -> the q_0..q_{n-1} block."""
        out = []
        for name in names:
            idx = [i for c, i in self.index.items() if c == name or (c.startswith(name + "_") and
                                                                     c[len(name) + 1:].isdigit())]
            out.append(slice(min(idx), max(idx) + 1))
        return out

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


def encode_chunk(rows: np.ndarray) -> bytes:
    """(n, ncols) float64 -> zlib-compressed little-endian bytes."""
    arr = np.ascontiguousarray(rows, dtype="<f8")
    return zlib.compress(arr.tobytes(), ZLIB_LEVEL)


def decode_chunk(payload: bytes, n_samples: int, n_columns: int, compression: str | None) -> np.ndarray:
    """Bytes of a chunk -> (n_samples, n_columns) float64."""
    raw = zlib.decompress(payload) if compression == "zlib" else payload
    arr = np.frombuffer(raw, dtype="<f8")
    if arr.size != n_samples * n_columns:
        raise ValueError(f"chunk holds {arr.size} values, expected {n_samples} x {n_columns}")
    return arr.reshape(n_samples, n_columns).astype(float)
