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
from typing import Any

import numpy as np

from sim.devices import register_device
from sim.dh import DHChain, DHRow

D2R = math.pi / 180.0

JOINT_NAMES_5 = (
    "shoulder_abduction",
    "shoulder_flexion",
    "elbow_flexion",
    "wrist_pronation",
    "wrist_flexion",
)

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
    (0.0, 0.0682, -0.277, 0.0, 1),  # a2 = upper arm: shoulder flexion axis -> elbow axis
    (0.0, 0.0558, -0.220, 0.0, 2),  # a3 = forearm: elbow axis -> wrist
    (90.0, 0.0, 0.0, -90.0, None),
    (0.0, 0.0790, 0.0, 90.0, 3),
    (90.0, -0.0330, 0.0, 0.0, None),
    (0.0, 0.0330, 0.0, -90.0, 4),
    (90.0, 0.0800, 0.0, 0.0, None),  # H, the hand point
)
SEED_UPPER_ARM_M = 0.277
SEED_FOREARM_M = 0.220

# world <- O: x_w = z_O, y_w = x_O, z_w = y_O; O sits on the exoskeleton's stand 1.2 m above the floor
# (the same height as pam3's base), so the floor is z = 0 in both devices' world frames.
BASE_HEIGHT_M = 1.2
BASE_WORLD_FROM_O = np.array(
    [[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, BASE_HEIGHT_M], [0.0, 0.0, 0.0, 1.0]]
)

DEFAULT_BODY_MASS_KG = 70.0


# The wrist-flexion axis sits d4 = 79 mm beyond the pronation frame (table 1, row 4), so the patient's
# forearm (elbow axis -> wrist axis) is |a3| + d4; the seed's a3 = 220 mm fits a 299 mm forearm.
WRIST_D4_M = 0.0790
# Adjustment ranges of the two telescopic links (our estimate around the seed's setting), m.
UPPER_ARM_RANGE_M = (0.240, 0.360)
FOREARM_RANGE_M = (0.220, 0.320)
SEED_FOREARM_PATIENT_M = SEED_FOREARM_M + WRIST_D4_M


def link_lengths(sizing: Any) -> tuple[float, float, dict]:
    """(|a2|, |a3|) link lengths in m for a patient, and what was clamped to the adjustment ranges.

    |a2| = upper arm (shoulder -> elbow axis); |a3| = forearm (elbow -> wrist axis) - d4. `sizing` is a
    `sim.devices.Sizing` (or anything with upper_arm_length_mm / forearm_length_mm); None -> the seed's
    table 1 exactly.
    """
    if sizing is None:
        return SEED_UPPER_ARM_M, SEED_FOREARM_M, {}
    ua = float(sizing.upper_arm_length_mm) / 1000.0
    fa = float(sizing.forearm_length_mm) / 1000.0
    clamped = {}
    ua_c = min(max(ua, UPPER_ARM_RANGE_M[0]), UPPER_ARM_RANGE_M[1])
    fa_c = min(max(fa, FOREARM_RANGE_M[0]), FOREARM_RANGE_M[1])
    if ua_c != ua:
        clamped["upper_arm_length_mm"] = (ua * 1000.0, ua_c * 1000.0)
    if fa_c != fa:
        clamped["forearm_length_mm"] = (fa * 1000.0, fa_c * 1000.0)
    return ua_c, fa_c - WRIST_D4_M, clamped


def _lengths(sizing: Any) -> tuple[float, float]:
    ua, a3, _ = link_lengths(sizing)
    return ua, a3


def dh_rows(
    upper_arm_m: float = SEED_UPPER_ARM_M, forearm_m: float = SEED_FOREARM_M, locked_wrist: bool = False
) -> list[DHRow]:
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
    return DHChain(
        dh_rows(ua, fa, locked_wrist=(dof == 3)),
        base=BASE_WORLD_FROM_O,
        q_min=rng[:, 0],
        q_max=rng[:, 1],
        joint_names=JOINT_NAMES_5[:dof],
    )


# ----------------------------------------------------------------------------------------------------------
# Masses (README "Masses and inertias")
# ----------------------------------------------------------------------------------------------------------
# Exoskeleton links (kg): our estimates for aluminium links with geared servo drives (seed 001 gives none).
EXO_LINK_MASS_KG = (1.40, 1.10, 0.70, 0.40, 0.30)
EXO_LINK_NAMES = (
    "shoulder_abduction_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_rotation_link",
    "hand_link",
)
# Reflected rotor inertia of each drive (kg m^2): rotor ~3e-6..6e-5 kg m^2 through 100:1 gears.
ARMATURE_KG_M2 = (0.05, 0.05, 0.03, 0.005, 0.005)

# Winter, "Biomechanics and Motor Control of Human Movement", 4th ed. (2009), Table 4.1:
# segment mass / body mass, centre of mass / segment length from the proximal joint, radius of gyration
# about the centre of mass / segment length.
WINTER_UPPER_ARM = (0.028, 0.436, 0.322)
WINTER_FOREARM = (0.016, 0.430, 0.303)
WINTER_HAND = (0.006, 0.506, 0.297)
# hand length (wrist axis -> knuckle II) and stature ratio, Winter Fig. 4.1: 0.108 H; upper arm 0.186 H
HAND_PER_UPPER_ARM = 0.108 / 0.186
SEGMENT_RADIUS_M = {"upper_arm": 0.045, "forearm": 0.035, "hand": 0.03}


def _mat2quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def _f(v) -> str:
    return " ".join(f"{x:.6g}" if abs(x) > 1e-12 else "0" for x in np.ravel(v))


def _rod_inertia(points: list[np.ndarray], mass: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(centre of mass (3,), inertia (3, 3) about it) of a uniform rod along a polyline (kg, m)."""
    segs = [(a, b) for a, b in zip(points[:-1], points[1:], strict=True) if np.linalg.norm(b - a) > 1e-9]
    if not segs:
        c = points[0].copy()
        return c, np.eye(3) * 0.4 * mass * radius**2
    lens = np.array([np.linalg.norm(b - a) for a, b in segs])
    ms = mass * lens / lens.sum()
    mids = np.array([(a + b) / 2 for a, b in segs])
    com = (ms[:, None] * mids).sum(0) / mass
    I = np.zeros((3, 3))
    for (a, b), L, m, c in zip(segs, lens, ms, mids, strict=True):
        u = (b - a) / L
        Ic = (
            m * L**2 / 12.0 * (np.eye(3) - np.outer(u, u))
            + 0.5 * m * radius**2 * np.outer(u, u)
            + 0.25 * m * radius**2 * (np.eye(3) - np.outer(u, u))
        )
        d = c - com
        I += Ic + m * ((d @ d) * np.eye(3) - np.outer(d, d))
    return com, I


def _segment_inertia(
    p0: np.ndarray, p1: np.ndarray, mass: float, com_frac: float, rg_frac: float, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Winter segment from proximal p0 to distal p1: (COM (3,), inertia (3, 3) about it)."""
    L = float(np.linalg.norm(p1 - p0))
    u = (p1 - p0) / L
    com = p0 + com_frac * (p1 - p0)
    I = mass * (rg_frac * L) ** 2 * (np.eye(3) - np.outer(u, u)) + 0.5 * mass * radius**2 * np.outer(u, u)
    return com, I


def _inertial_xml(com: np.ndarray, mass: float, I: np.ndarray) -> str:
    I = 0.5 * (I + I.T)
    I = np.where(np.abs(I) < 1e-12, 0.0, I)
    return (
        f'<inertial pos="{_f(com)}" mass="{mass:.6g}" '
        f'fullinertia="{I[0, 0]:.6g} {I[1, 1]:.6g} {I[2, 2]:.6g} {I[0, 1]:.6g} {I[0, 2]:.6g} {I[1, 2]:.6g}"/>'
    )


def build_mjcf(
    sizing: Any = None, *, dof: int = 5, payload_kg: float = 0.0, arm_mass_scale: float = 1.0
) -> str:
    """MJCF text of motor5 (dof=5) or motor3 (dof=3, wrist joints welded at 0) sized for a patient.

    The body tree is the D-H chain folded into constants (sim.dh.DHChain.folded): body k's pos/quat is C_k,
    its hinge is its own z axis, the `hand` site is C_n. Patient segments are welded child bodies.
    """
    if dof not in (3, 5):
        raise ValueError(f"dof must be 3 or 5, got {dof}")
    ua, a3, _ = link_lengths(sizing)
    body_mass = (
        float(getattr(sizing, "body_mass_kg", DEFAULT_BODY_MASS_KG))
        if sizing is not None
        else DEFAULT_BODY_MASS_KG
    )
    chain = DHChain(dh_rows(ua, a3), base=BASE_WORLD_FROM_O)
    C = chain.folded
    q0 = np.zeros(5)
    rows = chain.rows
    row_frames = chain.frames(q0)  # world frame of every row at q = 0
    joint_row = [i for i, r in enumerate(rows) if r.joint is not None]
    # world pose of each body (before its own rotation) at q = 0
    B = []
    acc = np.eye(4)
    for k in range(5):
        acc = acc @ C[k]
        B.append(acc.copy())
    hand_world = (acc @ C[5])[:3, 3]
    # anatomical points (world, q = 0): shoulder centre = abduction and flexion axes' crossing, etc.
    shoulder = np.array([B[1][0, 3], 0.0, B[1][2, 3]])
    elbow = np.array([B[2][0, 3], 0.0, B[2][2, 3]])
    wrist = np.array([B[4][0, 3], 0.0, B[4][2, 3]])
    hand_len = HAND_PER_UPPER_ARM * ua
    hand_dir = (hand_world - wrist) / np.linalg.norm(hand_world - wrist)
    hand_tip = wrist + hand_dir * hand_len
    names = JOINT_NAMES_5
    rng = RANGE_DEG_5

    def local(k: int, p: np.ndarray) -> np.ndarray:
        Binv = np.linalg.inv(B[k])
        return (Binv @ np.r_[p, 1.0])[:3]

    def local_I(k: int, I: np.ndarray) -> np.ndarray:
        R = B[k][:3, :3]
        return R.T @ I @ R

    # link k's structure: body origin -> row origins up to the next joint -> next body origin
    link_pts = []
    for k in range(5):
        start = joint_row[k]
        stop = joint_row[k + 1] if k + 1 < 5 else len(rows)
        pts = [B[k][:3, 3]] + [row_frames[i][:3, 3] for i in range(start, stop)]
        pts.append(B[k + 1][:3, 3] if k + 1 < 5 else hand_world)
        link_pts.append([local(k, p) for p in pts])

    segs = {
        1: ("patient_upper_arm", shoulder, elbow, WINTER_UPPER_ARM, SEGMENT_RADIUS_M["upper_arm"]),
        2: ("patient_forearm", elbow, wrist, WINTER_FOREARM, SEGMENT_RADIUS_M["forearm"]),
        4: ("patient_hand", wrist, hand_tip, WINTER_HAND, SEGMENT_RADIUS_M["hand"]),
    }
    lines = []
    ind = "    "

    def body_open(k: int, depth: int) -> None:
        T = C[k]
        pad = ind * depth
        lines.append(
            f'{pad}<body name="{EXO_LINK_NAMES[k]}" pos="{_f(T[:3, 3])}" quat="{_f(_mat2quat(T[:3, :3]))}">'
        )
        if k < dof:
            cls = "wrist" if k >= 3 else "arm"
            arm = (
                ""
                if ARMATURE_KG_M2[k] == (ARMATURE_KG_M2[3] if k >= 3 else ARMATURE_KG_M2[0])
                else f' armature="{ARMATURE_KG_M2[k]:g}"'
            )
            lines.append(
                f'{pad}{ind}<joint name="{names[k]}" class="{cls}" range="{rng[k][0]:g} {rng[k][1]:g}"{arm}/>'
            )
        com, I = _rod_inertia(link_pts[k], EXO_LINK_MASS_KG[k], 0.03)
        mass = EXO_LINK_MASS_KG[k]
        if k == 4 and payload_kg > 0:
            # a payload held at the hand point: a point mass added to the hand link
            mass, com, I = _combine(((mass, com, I), (payload_kg, local(4, hand_world), np.zeros((3, 3)))))
        lines.append(f"{pad}{ind}{_inertial_xml(com, mass, I)}")
        for a, b in zip(link_pts[k][:-1], link_pts[k][1:], strict=True):
            if np.linalg.norm(b - a) > 1e-6:
                lines.append(f'{pad}{ind}<geom class="exo_visual" fromto="{_f(a)} {_f(b)}"/>')
        if k in segs:
            nm, p0, p1, (mf, cf, rf), rad = segs[k]
            m = mf * body_mass * arm_mass_scale
            com_w, I_w = _segment_inertia(p0, p1, m, cf, rf, rad)
            com_l = local(k, com_w)
            lines.append(f'{pad}{ind}<body name="{nm}">')
            lines.append(f"{pad}{ind}{ind}{_inertial_xml(com_l, m, local_I(k, I_w))}")
            lines.append(
                f'{pad}{ind}{ind}<geom class="arm_visual" size="{rad:.3g}" '
                f'fromto="{_f(local(k, p0))} {_f(local(k, p1))}"/>'
            )
            lines.append(f"{pad}{ind}</body>")
        if k == 4:
            lines.append(
                f'{pad}{ind}<site name="hand" pos="{_f(C[5][:3, 3])}" quat="{_f(_mat2quat(C[5][:3, :3]))}"/>'
            )

    for k in range(5):
        body_open(k, 2 + k)
    for k in reversed(range(5)):
        lines.append(f"{ind * (2 + k)}</body>")
    body = "\n".join(lines)
    name = f"motor{dof}"
    locked = (
        ""
        if dof == 5
        else (
            "\n     motor3: the same robot with the two wrist joints locked at 0 (seed 001 section 3.3): the wrist"
            "\n     bodies are welded to the forearm."
        )
    )
    sz = (
        "seed 001 table 1 lengths"
        if sizing is None
        else (
            f"sizing: body mass {body_mass:g} kg, upper arm {ua * 1000:.0f} mm, forearm {(a3 + WRIST_D4_M) * 1000:.0f} mm"
        )
    )
    home = " ".join(f"{math.radians(v):.6g}" for v in HOME_DEG[:dof])
    return f"""<!-- ExoRehab {name}: the 5-DOF motor-driven upper-limb exoskeleton of seed 001 (left arm), with the
     patient's arm riding in it.{locked}
     World frame of the device: x forward, y left, z up; the D-H base O (seed Fig. 2) sits 1.2 m above the
     floor with y_O up. Lengths m, masses kg, inertias kg m^2, angles deg. Generated by
     sim/devices/motor5.py build_mjcf() ({sz}); every number is derived in sim/models/motor5/README.md.
     Torque limits and joint friction (seed 001 eq. 2) come from sim/motor.py; the builder adds the Coulomb part
     as frictionloss. -->
<mujoco model="{name}">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <default>
    <default class="{name}">
      <joint type="hinge" limited="true" damping="0.05" solreflimit="0.004 1" solimplimit="0.95 0.99 0.001"
        solreffriction="0.002 1" solimpfriction="0.99 0.999 0.001"/>
      <default class="arm">
        <joint armature="{ARMATURE_KG_M2[0]:g}"/>
      </default>
      <default class="wrist">
        <joint armature="{ARMATURE_KG_M2[3]:g}"/>
      </default>
      <default class="visual">
        <geom type="capsule" group="2" contype="0" conaffinity="0" density="0"/>
        <default class="exo_visual">
          <geom rgba="0.55 0.58 0.62 1" size="0.012"/>
        </default>
        <default class="arm_visual">
          <geom rgba="0.93 0.76 0.64 0.6" size="0.04"/>
        </default>
      </default>
      <site group="3" rgba="1 0.2 0.2 1" size="0.012"/>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="{name}">
      <geom name="stand" class="exo_visual" size="0.03" fromto="-0.08 0 0 -0.08 0 {BASE_HEIGHT_M + 0.1:g}"/>
      <geom name="back_plate" class="exo_visual" fromto="-0.08 0 {BASE_HEIGHT_M + 0.1:g} 0.0925 0 {BASE_HEIGHT_M + 0.047:g}"/>
{body}
    </body>
  </worldbody>

  <keyframe>
    <key name="home" qpos="{home}"/>
  </keyframe>
</mujoco>
"""


def _combine(parts):
    """Combine (mass, com (3,), inertia about own com (3,3)) parts -> (mass, com, inertia about com)."""
    M = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / M
    I = np.zeros((3, 3))
    for m, c, Ic in parts:
        d = c - com
        I += Ic + m * ((d @ d) * np.eye(3) - np.outer(d, d))
    return M, com, I


# Home pose (deg): the start of the default reach (sim.trajectories), elbow bent, hand forward and low.
HOME_DEG = (20.0, 15.0, 70.0, 0.0, 0.0)

SCENE_XML = """<!-- ExoRehab {name} scene: the robot, a floor and a light (Menagerie layout). -->
<mujoco model="{name} scene">
  <include file="{name}.xml"/>
  <statistic center="0.4 0 1.0" extent="1.2"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-20"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
"""


def model_dir(dof: int = 5):
    from pathlib import Path

    return Path(__file__).resolve().parents[1] / "models" / f"motor{dof}"


def write_model_files() -> None:
    """Rewrite sim/models/motor5|motor3/{motorN.xml, scene.xml} for the default Sizing."""
    from sim.devices import Sizing

    for dof in (5, 3):
        d = model_dir(dof)
        d.mkdir(parents=True, exist_ok=True)
        (d / f"motor{dof}.xml").write_text(build_mjcf(Sizing(), dof=dof))
        (d / "scene.xml").write_text(SCENE_XML.format(name=f"motor{dof}"))


# ----------------------------------------------------------------------------------------------------------
# Drives (README "Friction and torque limits"): seed 001 eq. 2 with our estimates
# ----------------------------------------------------------------------------------------------------------
#                 tau_max  f_c    f_s    qdot_s kappa  nu     brake
DRIVE_PARAMS_5 = (
    (40.0, 0.60, 0.90, 0.10, 2.0, 0.30, 3.0),
    (40.0, 0.60, 0.90, 0.10, 2.0, 0.30, 3.0),
    (25.0, 0.40, 0.60, 0.10, 2.0, 0.20, 2.0),
    (6.0, 0.08, 0.12, 0.10, 2.0, 0.03, 0.3),
    (6.0, 0.08, 0.12, 0.10, 2.0, 0.03, 0.3),
)

PLANT_OVERRIDE_KEYS = ("friction_scale", "payload_kg", "arm_mass_scale", "torque_limit_scale")


def _check_overrides(overrides: dict | None) -> dict:
    ov = dict(overrides or {})
    for k in ov:
        if k not in PLANT_OVERRIDE_KEYS:
            raise ValueError(
                f"unknown plant key {k!r} for motor devices (valid: {', '.join(PLANT_OVERRIDE_KEYS)})"
            )
    lim = {
        "friction_scale": (0.0, 10.0),
        "payload_kg": (0.0, 10.0),
        "arm_mass_scale": (0.0, 5.0),
        "torque_limit_scale": (0.05, 5.0),
    }
    for k, v in ov.items():
        lo, hi = lim[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= float(v) <= hi):
            raise ValueError(f"plant.{k} = {v!r} is outside [{lo}, {hi}]")
    return ov


def build_motor(sizing: Any, overrides: dict | None = None, *, dof: int = 5):
    """Registry builder: (mujoco.MjModel, MotorActuation, PlantDescription) of motor5 / motor3."""
    import mujoco

    from sim.motor import JointFriction, MotorActuation, stable_v_eps
    from sim.plant import PlantDescription

    ov = _check_overrides(overrides)
    _, _, clamped = link_lengths(sizing)
    xml = build_mjcf(
        sizing,
        dof=dof,
        payload_kg=float(ov.get("payload_kg", 0.0)),
        arm_mass_scale=float(ov.get("arm_mass_scale", 1.0)),
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.qpos[:] = np.radians(HOME_DEG[:dof])
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    dt = float(model.opt.timestep)
    tscale = float(ov.get("torque_limit_scale", 1.0))
    joints = []
    for i in range(dof):
        tmax, fc, fs, qs, kap, nu, brake = DRIVE_PARAMS_5[i]
        # the smallest effective inertia over the range is about the armature plus the distal mass near the
        # axis: use half the home-pose diagonal as the conservative value
        joints.append(
            JointFriction(
                tau_max=tmax * tscale,
                f_c=fc,
                f_s=fs,
                qdot_s=qs,
                kappa=kap,
                nu=nu,
                v_eps=float(stable_v_eps(fs, 0.5 * M[i, i], dt)),
                brake_damping=brake,
            )
        )
    act = MotorActuation(
        tuple(joints), friction_scale=float(ov.get("friction_scale", 1.0)), coulomb_by_model=True
    )
    # the Coulomb part f_c as MuJoCo dry friction (frictionloss, solved implicitly): a loaded joint can stick,
    # which an explicit, regularised sgn cannot do (it creeps at v_eps atanh(load / f_s)). The friction
    # constraint is made stiff in the MJCF (solreffriction 2 ms, the shortest MuJoCo allows at a 1 ms step,
    # impedance 0.99-0.999): with the default soft one (20 ms, 0.9-0.95) it acts below f_c as a damper of
    # about 60 N m s/rad, so a held arm sagged at millimetres per second under a load the friction should hold
    model.dof_frictionloss[:dof] = act.coulomb()
    rng = np.radians(np.asarray(RANGE_DEG_5[:dof], float))
    desc = PlantDescription(
        device=f"motor{dof}",
        joint_names=JOINT_NAMES_5[:dof],
        q_min=rng[:, 0].copy(),
        q_max=rng[:, 1].copy(),
        actuator_kind="motor_torque",
        u_min=act.u_min.copy(),
        u_max=act.u_max.copy(),
        control_period_s=dt,
        qdot_max=np.asarray(QDOT_MAX_5[:dof], float),
        extra={
            "sizing_clamped": clamped,
            "home_q": np.radians(HOME_DEG[:dof]).tolist(),
            "hand_site": "hand",
            "friction": [j.__dict__ for j in joints],
            "overrides": ov,
        },
    )
    return model, act, desc


def _register() -> None:
    register_device(
        "motor5",
        lambda sizing, overrides: build_motor(sizing, overrides, dof=5),
        kinematics=lambda sizing: motor_chain(sizing, dof=5),
    )
    register_device(
        "motor3",
        lambda sizing, overrides: build_motor(sizing, overrides, dof=3),
        kinematics=lambda sizing: motor_chain(sizing, dof=3),
    )


_register()
