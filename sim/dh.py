"""Modified (Craig) Denavit-Hartenberg forward kinematics and positional Jacobian.

Used by the seed 001 devices (`motor5`, `motor3`), by the admittance law (J, X of seed 001 eq. 29) and by
the hardware bridge; it sits in the 1 kHz loop, so the per-call path allocates nothing and is compiled
with numba (`controllers._jit`).

Convention (Craig, "Introduction to Robotics", 3rd ed., section 3.4): frame i follows frame i-1 by

    T_{i-1,i} = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i),   theta_i = offset_i + q_j

A row with `joint=None` is a fixed frame (the seed tables' intermediate points "-" and the end point H).
Since RotZ(q) commutes with TransZ(d), the chain folds into constants: T = C_0 Rz(q_1) C_1 ... Rz(q_n) C_n,
which is what `DHChain` precomputes.

The positional Jacobian is analytic: column j = z_j x (p_end - p_j) with z_j, p_j the axis and origin of
joint j's frame in the world (all joints revolute).

Must not import mujoco or backend, nor controllers beyond its jit helper (`controllers._jit`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controllers._jit import jit


@dataclass(frozen=True)
class DHRow:
    """One row of a modified D-H table (Craig). Angles in radians, lengths in metres.

    alpha_prev, a_prev: twist and length along x_{i-1} (alpha_{i-1}, a_{i-1});
    theta: joint angle offset (the whole angle for a fixed row); d: offset along z_i;
    joint: index into q of the revolute joint driving this row, or None for a fixed frame.
    """

    alpha_prev: float
    a_prev: float
    theta: float
    d: float
    joint: int | None = None


def _rotx(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rotz(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def row_transform(row: DHRow, q_j: float = 0.0) -> np.ndarray:
    """(4, 4) homogeneous transform T_{i-1,i} of one row (reference implementation, allocates)."""
    return _rotx(row.alpha_prev) @ _trans(row.a_prev, 0, 0) @ _rotz(row.theta + q_j) @ _trans(0, 0, row.d)


def chain_transforms(
    rows: Sequence[DHRow], q: np.ndarray, base: np.ndarray | None = None
) -> list[np.ndarray]:
    """World transform of every row's frame, multiplied out row by row (reference, allocates)."""
    T = np.eye(4) if base is None else np.asarray(base, float).copy()
    out = []
    for r in rows:
        T = T @ row_transform(r, 0.0 if r.joint is None else float(q[r.joint]))
        out.append(T)
    return out


@jit
def _fk_jac_kernel(C, q, T, P, x_out, J_out, want_jac):  # pragma: no cover - compiled
    """Forward kinematics and positional Jacobian.

    C (n+1,4,4) folded constants, q (n,) rad, T (4,4) and P (n,3) scratch, x_out (3,) m, J_out (3,n).
    """
    n = q.shape[0]
    for r in range(4):
        for c in range(4):
            T[r, c] = C[0, r, c]
    for j in range(n):
        if want_jac:
            J_out[0, j] = T[0, 2]
            J_out[1, j] = T[1, 2]
            J_out[2, j] = T[2, 2]
            P[j, 0] = T[0, 3]
            P[j, 1] = T[1, 3]
            P[j, 2] = T[2, 3]
        cj = math.cos(q[j])
        sj = math.sin(q[j])
        for r in range(3):
            t0 = T[r, 0]
            t1 = T[r, 1]
            T[r, 0] = t0 * cj + t1 * sj
            T[r, 1] = -t0 * sj + t1 * cj
        for r in range(3):
            a0 = T[r, 0]
            a1 = T[r, 1]
            a2 = T[r, 2]
            a3 = T[r, 3]
            for c in range(4):
                T[r, c] = (
                    a0 * C[j + 1, 0, c] + a1 * C[j + 1, 1, c] + a2 * C[j + 1, 2, c] + a3 * C[j + 1, 3, c]
                )
    px = T[0, 3]
    py = T[1, 3]
    pz = T[2, 3]
    x_out[0] = px
    x_out[1] = py
    x_out[2] = pz
    if want_jac:
        for j in range(n):
            zx = J_out[0, j]
            zy = J_out[1, j]
            zz = J_out[2, j]
            dx = px - P[j, 0]
            dy = py - P[j, 1]
            dz = pz - P[j, 2]
            J_out[0, j] = zy * dz - zz * dy
            J_out[1, j] = zz * dx - zx * dz
            J_out[2, j] = zx * dy - zy * dx


class DHChain:
    """A serial chain of revolute joints from a modified D-H table, with a world base transform.

    rows: the table, fixed rows included; joints are numbered by `DHRow.joint` (0..dof-1, in chain order).
    base: (4, 4) world <- table base frame (default identity).
    q_min, q_max: optional (dof,) rad joint ranges, carried for trajectories and IK.

    `fk(q) -> (3,) m` and `jacobian(q) -> (3, dof)` return fresh copies; `fk_jac_into(q, x, J)` writes into
    caller-owned arrays and allocates nothing (the 1 kHz path).
    """

    def __init__(
        self,
        rows: Sequence[DHRow],
        base: np.ndarray | None = None,
        q_min: np.ndarray | None = None,
        q_max: np.ndarray | None = None,
        joint_names: Sequence[str] | None = None,
    ):
        self.rows = tuple(rows)
        joints = [r.joint for r in self.rows if r.joint is not None]
        if joints != list(range(len(joints))):
            raise ValueError(f"D-H rows must number their joints 0..n-1 in chain order, got {joints}")
        self.dof = len(joints)
        self.base = np.eye(4) if base is None else np.asarray(base, float).copy()
        self.q_min = None if q_min is None else np.asarray(q_min, float).copy()
        self.q_max = None if q_max is None else np.asarray(q_max, float).copy()
        self.joint_names = (
            tuple(joint_names) if joint_names is not None else tuple(f"q{i + 1}" for i in range(self.dof))
        )
        # fold: T = C0 Rz(q1) C1 ... Rz(qn) Cn
        C = np.zeros((self.dof + 1, 4, 4))
        acc = self.base.copy()
        k = 0
        for r in self.rows:
            pre = _rotx(r.alpha_prev) @ _trans(r.a_prev, 0, 0) @ _rotz(r.theta)
            if r.joint is None:
                acc = acc @ pre @ _trans(0, 0, r.d)
            else:
                C[k] = acc @ pre
                k += 1
                acc = _trans(0, 0, r.d)
        C[k] = acc
        self._C = C
        self._T = np.zeros((4, 4))
        self._P = np.zeros((self.dof, 3))
        self._x = np.zeros(3)
        self._J = np.zeros((3, self.dof))
        self._q = np.zeros(self.dof)
        self.fk_jac_into(self._q, self._x, self._J)  # compile (or load the cache) now, not in the loop

    @property
    def folded(self) -> np.ndarray:
        """(dof+1, 4, 4) constants C_k of T = C_0 Rz(q_1) C_1 ... Rz(q_n) C_n (copy).

        C_0 is the first joint frame in the world, C_k (0 < k < n) joint k+1's frame in joint k's rotated frame,
        C_n the end point in the last joint's frame: exactly a MuJoCo body tree's pos/quat.
        """
        return self._C.copy()

    def fk_jac_into(self, q: np.ndarray, x_out: np.ndarray, J_out: np.ndarray) -> None:
        """Write the end point (3,) m and the positional Jacobian (3, dof) m/rad; allocates nothing.

        q must be a float64 (dof,) array.
        """
        _fk_jac_kernel(self._C, q, self._T, self._P, x_out, J_out, True)

    def fk_into(self, q: np.ndarray, x_out: np.ndarray) -> None:
        _fk_jac_kernel(self._C, q, self._T, self._P, x_out, self._J, False)

    def _as_q(self, q) -> np.ndarray:
        qa = np.asarray(q, dtype=float)
        if qa.shape != (self.dof,):
            raise ValueError(f"q must have shape ({self.dof},), got {qa.shape}")
        return np.ascontiguousarray(qa)

    def fk(self, q) -> np.ndarray:
        """(3,) m: end point in the world frame."""
        x = np.empty(3)
        self.fk_into(self._as_q(q), x)
        return x

    def jacobian(self, q) -> np.ndarray:
        """(3, dof) m/rad: positional Jacobian dX/dq of the end point."""
        x = np.empty(3)
        J = np.empty((3, self.dof))
        self.fk_jac_into(self._as_q(q), x, J)
        return J

    def fk_jac(self, q) -> tuple[np.ndarray, np.ndarray]:
        x = np.empty(3)
        J = np.empty((3, self.dof))
        self.fk_jac_into(self._as_q(q), x, J)
        return x, J

    def frames(self, q) -> list[np.ndarray]:
        """World (4, 4) transform of every row's frame (reference implementation, for models and tests)."""
        return chain_transforms(self.rows, self._as_q(q), self.base)

    def joint_frames(self, q) -> list[np.ndarray]:
        """World (4, 4) frame of each joint (the row carrying it); its z axis is the joint axis."""
        fr = self.frames(q)
        return [T for T, r in zip(fr, self.rows, strict=True) if r.joint is not None]
