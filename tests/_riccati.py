"""The finite-horizon discrete Riccati recursion: the closed-form reference for LQ solves."""
import numpy as np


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
