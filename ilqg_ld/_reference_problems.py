"""The solver's regression problem (a project benchmark) and its casadi + IPOPT oracle.

Torque-driven 2-link arm with the parameters of Li & Todorov (2004); the task is a project
choice: semi-implicit Euler, Δt = 0.01 s, T = 100, x0 = (π/4, π/2, 0, 0), hand target
(0.20, 0.40) m, J = Σ ½ Δt |u|² + ½ 10⁴ |p(q_T) − p*|² + ½ 10² |q̇_T|². Used by the tests and by
``benchmarks/solver_bench.py``; not part of the public API.
"""
from __future__ import annotations

import numpy as np

DT = 0.01
HORIZON = 100
X0 = np.array([np.pi / 4, np.pi / 2, 0.0, 0.0])
TARGET = np.array([0.20, 0.40])
L1, L2 = 0.30, 0.33
A1, A2, A3 = 0.160, 0.048, 0.045          # I1 + I2 + m2 l1², m2 l1 s2, I2  [kg m²]
BVISC = np.array([[0.05, 0.025], [0.025, 0.05]])
W_POS, W_VEL = 1e4, 1e2


def arm_step_numpy(X, U, t=None):
    """Vectorised discrete step, ``X`` (..., 4), ``U`` (..., 2) -> (..., 4)."""
    X = np.asarray(X, dtype=np.float64)
    U = np.asarray(U, dtype=np.float64)
    q2, dq1, dq2 = X[..., 1], X[..., 2], X[..., 3]
    c2, s2 = np.cos(q2), np.sin(q2)
    m11 = A1 + 2 * A2 * c2
    m12 = A3 + A2 * c2
    m22 = A3 + 0.0 * c2
    cor1 = -A2 * s2 * dq2 * (2 * dq1 + dq2)
    cor2 = A2 * s2 * dq1 ** 2
    r1 = U[..., 0] - cor1 - (BVISC[0, 0] * dq1 + BVISC[0, 1] * dq2)
    r2 = U[..., 1] - cor2 - (BVISC[1, 0] * dq1 + BVISC[1, 1] * dq2)
    det = m11 * m22 - m12 * m12
    ddq1 = (m22 * r1 - m12 * r2) / det
    ddq2 = (-m12 * r1 + m11 * r2) / det
    dq1n = dq1 + DT * ddq1
    dq2n = dq2 + DT * ddq2
    return np.stack([X[..., 0] + DT * dq1n, X[..., 1] + DT * dq2n, dq1n, dq2n], axis=-1)


def running_cost_numpy(X, U, t=None):
    return 0.5 * DT * np.sum(np.asarray(U) ** 2, axis=-1)


def hand(q1, q2, cos=np.cos, sin=np.sin):
    return (L1 * cos(q1) + L2 * cos(q1 + q2), L1 * sin(q1) + L2 * sin(q1 + q2))


def final_cost_numpy(X):
    X = np.asarray(X)
    px, py = hand(X[..., 0], X[..., 1])
    return (0.5 * W_POS * ((px - TARGET[0]) ** 2 + (py - TARGET[1]) ** 2)
            + 0.5 * W_VEL * (X[..., 2] ** 2 + X[..., 3] ** 2))


def casadi_functions():
    """casadi Functions (dynamics, running_cost, final_cost) of the reference arm."""
    import casadi as ca

    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    q2, dq1, dq2 = x[1], x[2], x[3]
    M = ca.vertcat(ca.horzcat(A1 + 2 * A2 * ca.cos(q2), A3 + A2 * ca.cos(q2)),
                   ca.horzcat(A3 + A2 * ca.cos(q2), A3))
    cor = A2 * ca.sin(q2) * ca.vertcat(-dq2 * (2 * dq1 + dq2), dq1 ** 2)
    r = u - cor - ca.mtimes(ca.DM(BVISC), x[2:])
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]      # explicit 2x2 inverse: fewest SX ops
    ddq = ca.vertcat(M[1, 1] * r[0] - M[0, 1] * r[1], -M[1, 0] * r[0] + M[0, 0] * r[1]) / det
    dqn = x[2:] + DT * ddq
    xn = ca.vertcat(x[:2] + DT * dqn, dqn)
    f = ca.Function("arm_step", [x, u], [xn])
    lc = ca.Function("arm_running_cost", [x, u], [0.5 * DT * ca.sumsqr(u)])
    px, py = hand(x[0], x[1], ca.cos, ca.sin)
    lf = ca.Function("arm_final_cost", [x], [
        0.5 * W_POS * ((px - TARGET[0]) ** 2 + (py - TARGET[1]) ** 2) + 0.5 * W_VEL * ca.sumsqr(x[2:])])
    return f, lc, lf


def reference_problem(bound=None, backend="casadi", noise=None):
    """The reference problem as an :class:`ilqg_ld.Problem` (``bound`` = |u| limit in N m)."""
    from ._problem import Problem

    lo = None if bound is None else -bound
    hi = None if bound is None else bound
    if backend == "casadi":
        f, lc, lf = casadi_functions()
        return Problem.from_casadi(f, lc, lf, HORIZON, u_min=lo, u_max=hi, noise=noise, dt=DT,
                                   integrator="semi_implicit_euler", name="reference_arm")
    if backend == "numpy":
        return Problem(arm_step_numpy, running_cost_numpy, final_cost_numpy, 4, 2, HORIZON,
                       u_min=lo, u_max=hi, noise=noise, dt=DT, integrator="semi_implicit_euler",
                       name="reference_arm")
    raise ValueError(f"backend must be 'casadi' or 'numpy', got {backend!r}")


def ipopt_multiple_shooting(bound=None, tol=1e-10, U0=None, expand=True):
    """Build a casadi + IPOPT multiple-shooting solver for the reference problem.

    Returns a callable ``run() -> dict(cost, X (T+1, 4), U (T, 2), iterations, status)``; the
    NLP (exact Hessian) is built once so that repeated calls time the solve only.
    """
    import casadi as ca

    f, lc, lf = casadi_functions()
    T = HORIZON
    Xv = ca.MX.sym("X", 4, T + 1)
    Uv = ca.MX.sym("U", 2, T)
    F = f.map(T)
    Lc = lc.map(T)
    J = ca.sum2(Lc(Xv[:, :T], Uv)) + lf(Xv[:, T])
    g = ca.vertcat(ca.vec(Xv[:, 0] - X0), ca.vec(F(Xv[:, :T], Uv) - Xv[:, 1:]))
    z = ca.vertcat(ca.vec(Xv), ca.vec(Uv))
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.tol": tol,
            "ipopt.acceptable_tol": tol, "ipopt.sb": "yes", "expand": bool(expand)}
    solver = ca.nlpsol("ms", "ipopt", {"x": z, "f": J, "g": g}, opts)
    nz = z.numel()
    lbx = -np.inf * np.ones(nz)
    ubx = np.inf * np.ones(nz)
    if bound is not None:
        lbx[4 * (T + 1):] = -bound
        ubx[4 * (T + 1):] = bound
    U0 = np.zeros((T, 2)) if U0 is None else U0
    Xinit = np.tile(X0, (T + 1, 1))
    z0 = np.concatenate([Xinit.ravel(), U0.ravel()])

    def run():
        sol = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
        zs = np.asarray(sol["x"]).ravel()
        st = solver.stats()
        return {"cost": float(sol["f"]), "X": zs[:4 * (T + 1)].reshape(T + 1, 4),
                "U": zs[4 * (T + 1):].reshape(T, 2), "iterations": int(st["iter_count"]),
                "status": st["return_status"], "success": bool(st["success"])}

    return run
