"""Where an arm starts: the `[start]` table of a scenario file and of a session (DESIGN section 6).

    [start]
    pose = "rest"        # default: how each device waits for a run - a PAM arm vented on its lower stops
                         # (vented valves cannot hold a pose), a motor arm held at the reference's first point
    pose = "path"        # at the reference's start, as a therapist places the arm before starting (a PAM
                         # arm is brought there and its muscles filled first: `sim.session.placement`)
    pose = "joints"      # at q0_deg (one angle per joint, deg), within the joints' ranges
    q0_deg = [10, 20, 30]

`start_pose(table, desc, trajectory)` checks the table and returns the q0 to reset the plant to (rad), or None
for the device's own rest pose. The session core (sim.session) places the arm by it, for an offline run and a
live session alike.

Must not import `backend`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

POSES = ("rest", "path", "joints")
KEYS = ("pose", "q0_deg")


def check_start(table: Any) -> dict:
    """The `[start]` table, checked (ValueError naming the key); {} means the default."""
    if table is None:
        return {}
    if not isinstance(table, dict):
        raise ValueError(f"start must be a table, got {type(table).__name__}")
    unknown = sorted(set(table) - set(KEYS))
    if unknown:
        raise ValueError(f"unknown key start.{unknown[0]} (valid: {', '.join(KEYS)})")
    pose = table.get("pose", "rest")
    if pose not in POSES:
        raise ValueError(f"start.pose = {pose!r} is not one of {', '.join(POSES)}")
    if pose == "joints":
        if "q0_deg" not in table:
            raise ValueError('start.q0_deg is required with pose = "joints" (one angle per joint, deg)')
    elif "q0_deg" in table:
        raise ValueError(f'start.q0_deg goes with pose = "joints", not {pose!r}')
    return dict(table)


def start_pose(table: Any, desc, trajectory) -> np.ndarray | None:
    """q0 (dof,) rad to reset the plant to, or None for the device's rest pose (its `home`). ValueError naming
    the key for a pose the device cannot take."""
    t = check_start(table)
    pose = t.get("pose", "rest")
    lo, hi = np.asarray(desc.q_min, float), np.asarray(desc.q_max, float)
    if pose == "joints":
        q = t["q0_deg"]
        if not isinstance(q, (list, tuple)) or len(q) != desc.dof:
            raise ValueError(
                f"start.q0_deg must be a list of {desc.dof} angles (deg), one per joint "
                f"({', '.join(desc.joint_names)}), got {q!r}"
            )
        out = np.empty(desc.dof)
        for i, v in enumerate(q):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"start.q0_deg[{i}] must be a number (deg), got {v!r}")
            r = math.radians(float(v))
            if not lo[i] - 1e-9 <= r <= hi[i] + 1e-9:
                raise ValueError(
                    f"start.q0_deg[{i}] ({desc.joint_names[i]}) = {v} deg is outside "
                    f"[{math.degrees(lo[i]):.1f}, {math.degrees(hi[i]):.1f}] deg"
                )
            out[i] = r
        return out
    if trajectory is None:
        return None
    q_ref = np.clip(np.asarray(trajectory.q_ref(0.0), float), lo, hi)
    if pose == "path":
        return q_ref
    # rest: a PAM arm cannot hold a pose on vented valves, so it waits on its stops; a motor arm is held at
    # the reference's first point
    return None if desc.actuator_kind == "valve_voltage" else q_ref


__all__ = ["KEYS", "POSES", "check_start", "start_pose"]
