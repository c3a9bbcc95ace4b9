"""The seed 001 motor-driven exoskeleton: `motor5` (five joints) and `motor3` (wrist locked, seed 001 3.3).

This module holds the device's numbers (D-H table 1 of seed 001, joint ranges, masses: derived in
`sim/models/motor5/README.md`), its pure-numpy kinematics (`motor_chain`), the MJCF generator that sizes the
robot and the patient's arm from a `Sizing`, and the registry builders. The files
`sim/models/motor5/motor5.xml` and `sim/models/motor3/motor3.xml` are this generator's output for the default
sizing (`write_model_files()` rewrites them; a test keeps them in sync).

Frames. Seed 001 builds its model in SimMechanics, whose gravity is -y: the D-H base frame O has y up, and
at q = 0 the arm hangs straight down (-y). The device world frame (z up, DESIGN section 4) is
x = z_O (forward), y = x_O (to the patient's left), z = y_O (up), origin at O. The chain is a left arm with
abduction, flexion and elbow flexion positive.

Must not import backend. mujoco is imported only inside the builders, so the kinematics stay pure numpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.dh import DHChain, DHRow

D2R = math.pi / 180.0

JOINT_NAMES_5 = ("shoulder_abduction", "shoulder_flexion", "elbow_flexion", "wrist_pronation", "wrist_flexion")

# Joint ranges, deg. Seed 001 says only that every joint is limited for safety (section 1); these are our
# estimates from the usual rehabilitation-exoskeleton ranges (README, "Joint ranges").
RANGE_DEG_5 = ((-15.0, 90.0), (-30.0, 135.0), (0.0, 130.0), (-75.0, 75.0), (-60.0, 60.0))

# Rated joint speed (rad/s), our estimate for a geared rehabilitation drive (README).
QDOT_MAX_5 = (2.5, 2.5, 3.0, 4.0, 4.0)

# Seed 001 table 1 (theta_i deg, d_i m, a_i m, alpha_i deg); q means "joint angle". The table lists
# a_i, alpha_i on the row of the frame they lead *away* from; in Craig's form they are the a_{i-1},
# alpha_{i-1} of the next row (same product: TransX and RotX commute).
SEED_TABLE_1 = (
    # theta,  d,       a,      alpha, joint
    (90.0, 0.0925, 0.047, 0.0, None),
    (0.0, 0.1425, 0.0, -90.0, 0),
    (0.0, -0.1240, 0.0, 0.0, None),
    (0.0, 0.0682, -0.277, 0.0, 1),      # a2 = upper arm: shoulder flexion axis -> elbow axis
    (0.0, 0.0558, -0.220, 0.0, 2),      # a3 = forearm: elbow axis -> wrist
    (90.0, 0.0, 0.0, -90.0, None),
    (0.0, 0.0790, 0.0, 90.0, 3),
    (90.0, -0.0330, 0.0, 0.0, None),
    (0.0, 0.0330, 0.0, -90.0, 4),
    (90.0, 0.0800, 0.0, 0.0, None),     # H, the hand point
)
SEED_UPPER_ARM_M = 0.277
SEED_FOREARM_M = 0.220

# world <- O: x_w = z_O, y_w = x_O, z_w = y_O
BASE_WORLD_FROM_O = np.array([[0.0, 0.0, 1.0, 0.0],
                              [1.0, 0.0, 0.0, 0.0],
                              [0.0, 1.0, 0.0, 0.0],
                              [0.0, 0.0, 0.0, 1.0]])

DEFAULT_BODY_MASS_KG = 70.0


def _lengths(sizing: Any) -> tuple[float, float]:
    """(upper arm, forearm) exoskeleton link lengths in m: the joint axes follow the patient's joints."""
    if sizing is None:
        return SEED_UPPER_ARM_M, SEED_FOREARM_M
    ua = float(getattr(sizing, "upper_arm_length_mm", SEED_UPPER_ARM_M * 1000.0)) / 1000.0
    fa = float(getattr(sizing, "forearm_length_mm", SEED_FOREARM_M * 1000.0)) / 1000.0
    if not (0.20 <= ua <= 0.40):
        raise ValueError(f"upper_arm_length_mm = {ua * 1000:.0f} is outside [200, 400] mm for motor5")
    if not (0.15 <= fa <= 0.35):
        raise ValueError(f"forearm_length_mm = {fa * 1000:.0f} is outside [150, 350] mm for motor5")
    return ua, fa


def dh_rows(upper_arm_m: float = SEED_UPPER_ARM_M, forearm_m: float = SEED_FOREARM_M,
            locked_wrist: bool = False) -> list[DHRow]:
    """Seed 001 table 1 in Craig's form with the two adjustable lengths; locked wrist -> fixed rows at 0."""
    rows: list[DHRow] = []
    prev_a, prev_alpha = 0.0, 0.0
    for theta, d, a, alpha, joint in SEED_TABLE_1:
        if joint == 1:
            a = -upper_arm_m
        elif joint == 2:
            a = -forearm_m
        if locked_wrist and joint in (3, 4):
            joint = None
        rows.append(DHRow(alpha_prev=prev_alpha * D2R, a_prev=prev_a, theta=theta * D2R, d=d, joint=joint))
        prev_a, prev_alpha = a, alpha
    return rows


def motor_chain(sizing: Any = None, *, dof: int = 5) -> DHChain:
    """Kinematics of motor5 (dof=5) or motor3 (dof=3): `fk(q) -> (3,) m`, `jacobian(q) -> (3, dof)`."""
    if dof not in (3, 5):
        raise ValueError(f"dof must be 3 (motor3) or 5 (motor5), got {dof}")
    ua, fa = _lengths(sizing)
    rng = np.radians(np.asarray(RANGE_DEG_5[:dof], float))
    return DHChain(dh_rows(ua, fa, locked_wrist=(dof == 3)), base=BASE_WORLD_FROM_O,
                   q_min=rng[:, 0], q_max=rng[:, 1], joint_names=JOINT_NAMES_5[:dof])
