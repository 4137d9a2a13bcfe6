"""Compiled rows of :class:`arm_models.HandForceMap` for a two-link rigid body.

The map is evaluated once per time step of every learned-model rollout, on a few
rows at a time, where NumPy's per-call overhead would be most of the cost. The
equations are those of :mod:`arm_models._hand_force` (planar two-link kinematics
and inertia, :class:`arm_models.RigidBody2Link`).
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def hand_force_rows(Z, l1, l2, a1, a2, a3, derivatives):
    """Phi (n, 4), G (n, 2, 2) and, if ``derivatives``, dPhi (n, 4, n_in) and
    dG (n, 2, 2, n_in) of the rows Z (n, n_in) = (q, qdot, ...); otherwise the
    derivative arrays are empty (n, 0, 0) and (n, 0, 0, 0)."""
    n, n_in = Z.shape
    Phi = np.empty((n, 4))
    G = np.empty((n, 2, 2))
    if derivatives:
        dPhi = np.zeros((n, 4, n_in))
        dG = np.zeros((n, 2, 2, n_in))
    else:
        dPhi = np.zeros((n, 0, 0))
        dG = np.zeros((n, 0, 0, 0))
    J = np.empty((2, 2))
    Mi = np.empty((2, 2))
    dJ = np.empty((2, 2, 2))
    dM = np.zeros((2, 2, 2))
    for r in range(n):
        q1, q2, d1, d2 = Z[r, 0], Z[r, 1], Z[r, 2], Z[r, 3]
        s1, c1 = np.sin(q1), np.cos(q1)
        s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
        c2, s2 = np.cos(q2), a2 * np.sin(q2)
        J[0, 0] = -l1 * s1 - l2 * s12
        J[0, 1] = -l2 * s12
        J[1, 0] = l1 * c1 + l2 * c12
        J[1, 1] = l2 * c12
        m11, m12 = a1 + 2.0 * a2 * c2, a3 + a2 * c2
        det = m11 * a3 - m12 * m12
        Mi[0, 0], Mi[0, 1], Mi[1, 0], Mi[1, 1] = a3 / det, -m12 / det, -m12 / det, m11 / det
        Phi[r, 0] = l1 * c1 + l2 * c12
        Phi[r, 1] = l1 * s1 + l2 * s12
        Phi[r, 2] = J[0, 0] * d1 + J[0, 1] * d2
        Phi[r, 3] = J[1, 0] * d1 + J[1, 1] * d2
        for i in range(2):          # G = M^-1 J^T
            for k in range(2):
                G[r, i, k] = Mi[i, 0] * J[k, 0] + Mi[i, 1] * J[k, 1]
        if not derivatives:
            continue
        dJ[0, 0, 1] = dJ[0, 1, 1] = dJ[0, 1, 0] = -l2 * c12
        dJ[1, 0, 1] = dJ[1, 1, 1] = dJ[1, 1, 0] = -l2 * s12
        dJ[0, 0, 0] = -l1 * c1 - l2 * c12
        dJ[1, 0, 0] = -l1 * s1 - l2 * s12
        dM[0, 0, 1] = -2.0 * s2
        dM[0, 1, 1] = dM[1, 0, 1] = -s2
        for i in range(2):
            for j in range(2):
                dPhi[r, i, j] = J[i, j]
                dPhi[r, 2 + i, 2 + j] = J[i, j]
                dPhi[r, 2 + i, j] = dJ[i, 0, j] * d1 + dJ[i, 1, j] * d2
        for j in range(2):          # dG/dq_j = M^-1 ((dJ/dq_j)^T - (dM/dq_j) G)
            for i in range(2):
                for k in range(2):
                    acc = 0.0
                    for m in range(2):
                        acc += Mi[i, m] * (dJ[k, m, j] - (dM[m, 0, j] * G[r, 0, k] +
                                                          dM[m, 1, j] * G[r, 1, k]))
                    dG[r, i, k, j] = acc
    return Phi, G, dPhi, dG
