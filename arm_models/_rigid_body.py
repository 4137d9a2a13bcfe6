"""Rigid 2-link planar arm in the horizontal plane (no gravity), NumPy and casadi forms.

Equations (Li & Todorov 2004; Katayama & Kawato 1993; the standard planar 2-link
Lagrangian dynamics):

- M(q) = [[a1 + 2 a2 cos q2, a3 + a2 cos q2], [a3 + a2 cos q2, a3]] with
  a1 = I1 + I2 + m2 l1^2, a2 = m2 l1 s2, a3 = I2. I1, I2 are inertias about the
  *joints* (shoulder, elbow), which is why m1 and s1 do not appear.
- C(q, qdot) = a2 sin q2 * [-qdot2 (2 qdot1 + qdot2), qdot1^2].
- qddot = M(q)^-1 (tau - C(q, qdot) - B qdot).
- Hand p(q) = (l1 c1 + l2 c12, l1 s1 + l2 s12), J(q) = dp/dq, pdot = J qdot.

Angles [rad]: q1 shoulder from the +x axis, q2 elbow relative to the upper arm,
positive = flexion (counter-clockwise). NumPy functions broadcast over leading axes;
casadi functions take (2, 1) column expressions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RigidBody2Link:
    """Inertial and kinematic parameters of the 2-link arm.

    Parameters
    ----------
    I1 : float
        Upper-arm inertia about the shoulder [kg m^2].
    I2 : float
        Forearm inertia about the elbow [kg m^2].
    m2 : float
        Forearm mass [kg].
    l1, l2 : float
        Upper-arm and forearm (to hand) lengths [m].
    s2 : float
        Elbow to forearm centre of mass [m].
    B : tuple of tuples, shape (2, 2)
        Joint viscosity [N m s/rad].
    """

    I1: float
    I2: float
    m2: float
    l1: float
    l2: float
    s2: float
    B: tuple = ((0.0, 0.0), (0.0, 0.0))

    def __post_init__(self):
        # cached derived constants: forward_dynamics is on the simulation hot path
        B = np.array(self.B, dtype=np.float64).reshape(2, 2)
        B.setflags(write=False)
        object.__setattr__(self, "_B", B)
        object.__setattr__(self, "_has_B", bool(np.any(B)))
        object.__setattr__(self, "_a", (self.I1 + self.I2 + self.m2 * self.l1**2,
                                        self.m2 * self.l1 * self.s2, self.I2))

    @property
    def inertia_constants(self) -> tuple[float, float, float]:
        """(a1, a2, a3) [kg m^2] of the mass matrix."""
        return self._a

    @property
    def B_array(self) -> np.ndarray:
        """Joint viscosity matrix, shape (2, 2) [N m s/rad] (read-only)."""
        return self._B

    # ------------------------------------------------------------------ NumPy
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q), q (..., 2) [rad] -> (..., 2, 2) [kg m^2]."""
        a1, a2, a3 = self.inertia_constants
        c2 = np.cos(q[..., 1])
        m11 = a1 + 2.0 * a2 * c2
        m12 = a3 + a2 * c2
        M = np.empty(q.shape[:-1] + (2, 2))
        M[..., 0, 0] = m11
        M[..., 0, 1] = m12
        M[..., 1, 0] = m12
        M[..., 1, 1] = a3
        return M

    def bias(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Coriolis/centripetal torque C(q, qdot) (..., 2) [N m]."""
        a2 = self.inertia_constants[1]
        s2 = a2 * np.sin(q[..., 1])
        d1, d2 = qdot[..., 0], qdot[..., 1]
        return np.stack([-s2 * d2 * (2.0 * d1 + d2), s2 * d1 * d1], axis=-1)

    def forward_dynamics(self, q, qdot, tau) -> np.ndarray:
        """qddot (..., 2) [rad/s^2] from q, qdot (..., 2) and total torque tau (..., 2) [N m].

        The viscous term -B qdot is added here; ``tau`` excludes it.
        """
        a1, a2, a3 = self._a
        c2 = np.cos(q[..., 1])
        s2 = a2 * np.sin(q[..., 1])
        m11 = a1 + 2.0 * a2 * c2
        m12 = a3 + a2 * c2
        d1, d2 = qdot[..., 0], qdot[..., 1]
        r1 = tau[..., 0] + s2 * d2 * (2.0 * d1 + d2)
        r2 = tau[..., 1] - s2 * d1 * d1
        if self._has_B:
            B = self._B
            r1 = r1 - (B[0, 0] * d1 + B[0, 1] * d2)
            r2 = r2 - (B[1, 0] * d1 + B[1, 1] * d2)
        det = m11 * a3 - m12 * m12  # = a1 a3 - a3^2 - a2^2 cos^2 q2 > 0 for physical params
        return np.stack([(a3 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det], axis=-1)

    def kinetic_energy(self, q, qdot) -> np.ndarray:
        """0.5 qdot^T M(q) qdot (...,) [J]."""
        M = self.mass_matrix(q)
        return 0.5 * np.einsum("...i,...ij,...j->...", qdot, M, qdot)

    def hand_position(self, q) -> np.ndarray:
        """Hand position (..., 2) [m] from q (..., 2) [rad]."""
        q1 = q[..., 0]
        q12 = q1 + q[..., 1]
        return np.stack(
            [self.l1 * np.cos(q1) + self.l2 * np.cos(q12),
             self.l1 * np.sin(q1) + self.l2 * np.sin(q12)], axis=-1)

    def hand_jacobian(self, q) -> np.ndarray:
        """Hand Jacobian dp/dq (..., 2, 2) [m/rad] (rows x, y; columns q1, q2)."""
        q1 = q[..., 0]
        q12 = q1 + q[..., 1]
        s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
        J = np.empty(q.shape[:-1] + (2, 2))
        J[..., 0, 0] = -self.l1 * s1 - self.l2 * s12
        J[..., 0, 1] = -self.l2 * s12
        J[..., 1, 0] = self.l1 * c1 + self.l2 * c12
        J[..., 1, 1] = self.l2 * c12
        return J

    def hand_velocity(self, q, qdot) -> np.ndarray:
        """Hand velocity J(q) qdot (..., 2) [m/s]."""
        return np.einsum("...ij,...j->...i", self.hand_jacobian(q), qdot)

    # ----------------------------------------------------------------- casadi
    def forward_dynamics_casadi(self, q, qdot, tau):
        """casadi qddot (2, 1) from (2, 1) expressions q, qdot, tau."""
        import casadi as ca

        a1, a2, a3 = self.inertia_constants
        c2 = ca.cos(q[1])
        s2 = a2 * ca.sin(q[1])
        m11 = a1 + 2.0 * a2 * c2
        m12 = a3 + a2 * c2
        C = ca.vertcat(-s2 * qdot[1] * (2.0 * qdot[0] + qdot[1]), s2 * qdot[0] ** 2)
        rhs = tau - C - ca.mtimes(ca.DM(self.B_array), qdot)
        det = m11 * a3 - m12 * m12
        return ca.vertcat((a3 * rhs[0] - m12 * rhs[1]) / det, (m11 * rhs[1] - m12 * rhs[0]) / det)

    def hand_position_casadi(self, q):
        """casadi hand position (2, 1) [m]."""
        import casadi as ca

        q12 = q[0] + q[1]
        return ca.vertcat(self.l1 * ca.cos(q[0]) + self.l2 * ca.cos(q12),
                          self.l1 * ca.sin(q[0]) + self.l2 * ca.sin(q12))

    def hand_jacobian_casadi(self, q):
        """casadi hand Jacobian (2, 2) [m/rad]."""
        import casadi as ca

        q12 = q[0] + q[1]
        s1, c1, s12, c12 = ca.sin(q[0]), ca.cos(q[0]), ca.sin(q12), ca.cos(q12)
        return ca.vertcat(
            ca.horzcat(-self.l1 * s1 - self.l2 * s12, -self.l2 * s12),
            ca.horzcat(self.l1 * c1 + self.l2 * c12, self.l2 * c12))
