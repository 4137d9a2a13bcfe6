"""
A CasADi model with control bounds
==================================

Robotics models are often written symbolically. :meth:`ilqg_ld.Problem.from_casadi`
takes ``casadi.Function`` objects for the discrete dynamics, the running cost and the
final cost, generates exact Jacobians, gradients and Hessians for the whole horizon,
and solves with box bounds on the controls.

The model here is a unicycle-like wheeled robot: state ``(x, y, heading, speed)`` in
m, m, rad, m/s; controls ``(acceleration, turn rate)`` in m/s² and rad/s, bounded by
``|a| <= 0.5`` and ``|omega| <= 0.4``. It has to park at ``(2, 1)`` facing +y, at rest.
"""
import casadi as ca
import matplotlib.pyplot as plt
import numpy as np

import ilqg_ld

# %%
# The model as casadi Functions
# -----------------------------
# Dynamics ``(x, u) -> x_next`` (here semi-implicit Euler), running cost
# ``(x, u) -> l`` including the ``dt`` factor, final cost ``(x) -> lf``.
dt, T = 0.05, 100
x = ca.SX.sym("x", 4)
u = ca.SX.sym("u", 2)
speed = x[3] + dt * u[0]
heading = x[2] + dt * u[1]
x_next = ca.vertcat(x[0] + dt * speed * ca.cos(heading),
                    x[1] + dt * speed * ca.sin(heading), heading, speed)
dynamics = ca.Function("f", [x, u], [x_next])

goal = np.array([2.0, 1.0, np.pi / 2, 0.0])
running = ca.Function("l", [x, u], [dt * (0.1 * u[0] ** 2 + 0.1 * u[1] ** 2)])
final = ca.Function("lf", [x], [100.0 * ca.sumsqr(x[:2] - goal[:2])
                                + 10.0 * (x[2] - goal[2]) ** 2 + 10.0 * x[3] ** 2])

u_max = np.array([0.5, 0.4])
problem = ilqg_ld.Problem.from_casadi(dynamics, running, final, T, u_min=-u_max, u_max=u_max,
                                      dt=dt, integrator="semi_implicit", name="parking")
print("derivative back end:", problem.metadata()["kernels"])

# %%
# Solve
# -----
# The controls start at zero; the solver clips any initial guess into the box. The
# bounds hold exactly in the result, and ``n_active_bounds`` counts the clamped
# control entries at the solution.
x0 = np.zeros(4)
result = ilqg_ld.solve(problem, x0, np.zeros((T, 2)))
print(result.status.name, "-", result.message)
print("final state:", np.round(result.X[-1], 3), "goal:", np.round(goal, 3))
print("max |u| per control:", np.abs(result.U).max(axis=0), "bounds:", u_max)
print("active bounds:", result.n_active_bounds)
assert np.all(np.abs(result.U) <= u_max + 1e-12)

# %%
# Plot the path and the saturated controls
# ----------------------------------------
t = np.arange(T) * dt
fig, (ax_path, ax_u) = plt.subplots(1, 2, figsize=(10, 4))
ax_path.plot(result.X[:, 0], result.X[:, 1], "-")
ax_path.plot(*goal[:2], "o", label="goal")
ax_path.set(xlabel="x [m]", ylabel="y [m]", title="path", aspect="equal")
ax_path.legend()
for j, name in enumerate(["acceleration [m/s²]", "turn rate [rad/s]"]):
    ax_u.step(t, result.U[:, j], where="post", label=name)
    ax_u.axhline(u_max[j], color=f"C{j}", ls=":")
    ax_u.axhline(-u_max[j], color=f"C{j}", ls=":")
ax_u.set(xlabel="time [s]", title="controls and their bounds (dotted)")
ax_u.legend()
fig.tight_layout()
