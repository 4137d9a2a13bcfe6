"""The finite-horizon discrete Riccati recursion: the closed-form reference for LQ solves,
and the LQ problem it solves as an ``ilqg_ld.Problem``."""
import numpy as np

import ilqg_ld


def lq_problem(A, B, Q, R, Qf, N):
    """The LQ problem x_{t+1} = A x_t + B u_t, cost 0.5 (sum x'Qx + u'Ru + x_N' Qf x_N),
    with its exact linearisation and quadratisation."""
    n, m = B.shape
    return ilqg_ld.Problem(
        lambda X, U, t: X @ A.T + U @ B.T,
        lambda X, U, t: 0.5 * np.einsum("...i,ij,...j->...", X, Q, X)
        + 0.5 * np.einsum("...i,ij,...j->...", U, R, U),
        lambda X: 0.5 * np.einsum("...i,ij,...j->...", X, Qf, X), n, m, N,
        linearize=lambda X, U: (np.broadcast_to(A, (N, n, n)), np.broadcast_to(B, (N, n, m))),
        quadratize=lambda X, U: (X[:N] @ Q, U @ R, np.broadcast_to(Q, (N, n, n)),
                                 np.zeros((N, m, n)), np.broadcast_to(R, (N, m, m)),
                                 Qf @ X[N], Qf))


def riccati(A, B, Q, R, Qf, N):
    """Gains K_t (u_t = K_t x_t) and cost-to-go matrices P_t of the LQ problem
    x_{t+1} = A x_t + B u_t, cost sum x'Qx + u'Ru + x_N' Qf x_N (t = 0..N-1)."""
    P = Qf.copy()
    Ks, Ps = [None] * N, [None] * (N + 1)
    Ps[N] = P
    for t in range(N - 1, -1, -1):
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A + B @ K)
        P = 0.5 * (P + P.T)
        Ks[t], Ps[t] = K, P
    return np.array(Ks), np.array(Ps)
