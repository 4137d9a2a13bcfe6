"""
Analytic reach on the Kawato arm
================================

Plan a 0.5 s point-to-point reach of the muscle-driven Kawato arm with iLQG on the
arm's exact model (no learning), then execute the feedback policy on the arm with and
without a force field.

The arm has six muscles with commands in [0, 1]. The cost is the one the studies use:

.. math::

   J = w_p \\lVert q_N - q^* \\rVert^2 + w_v \\lVert \\dot q_N \\rVert^2
       + w_e \\sum_k \\lVert u_k \\rVert^2 \\Delta t .
"""
import casadi as ca
import matplotlib.pyplot as plt
import numpy as np

import arm_models
import ilqg_ld
from scenarios.plotting import plot_arm

# %%
# The plant and the task
# ----------------------
# ``casadi_dynamics`` gives the discrete step (explicit Euler at ``dt``) as a
# ``casadi.Function``, so :meth:`ilqg_ld.Problem.from_casadi` can generate exact
# derivatives for the whole horizon.
arm = arm_models.KawatoArm()
dt, T = 0.01, 50
x0 = arm.default_state()                       # q0 = (45 deg, 70 deg), at rest
q_target = np.radians([80.0, 40.0])
w_p, w_v, w_e = 1e3, 1.0, 1.0

x = ca.SX.sym("x", arm.n_x)
u = ca.SX.sym("u", arm.n_u)
running = ca.Function("l", [x, u], [w_e * ca.sumsqr(u) * dt])
final = ca.Function("lf", [x], [w_p * ca.sumsqr(x[:2] - q_target) + w_v * ca.sumsqr(x[2:4])])
problem = ilqg_ld.Problem.from_casadi(arm.casadi_dynamics(dt), running, final, T,
                                      u_min=arm.u_min, u_max=arm.u_max, dt=dt,
                                      integrator="euler")

# %%
# Solve
# -----
result = ilqg_ld.solve(problem, x0, np.full((T, arm.n_u), 0.1))
print(result.status.name, "after", result.iterations, "iterations; cost", f"{result.cost:.4f}")
p_end = arm.hand_position(result.X[-1, :2])
p_target = arm.hand_position(q_target)
print(f"planned endpoint error: {1e3 * np.linalg.norm(p_end - p_target):.2f} mm")
print("commands within [0, 1]:", bool(np.all((result.U >= 0) & (result.U <= 1))))

# %%
# Execute on the arm, with and without a field
# --------------------------------------------
# The policy ``u = clip(U[t] + K[t] (x - X[t]))`` corrects deviations from the plan.
# A 2 N field pushing to the left of the reach bends the path; the feedback reduces,
# but does not remove, the error, because the plan does not know the field.
p_start = arm.hand_position(x0[:2])
field = arm_models.ConstantField.perpendicular(2.0, p_start, p_target)


def execute(field):
    xs = [x0]
    for t in range(T):
        u_t = result.policy(xs[-1], t)
        xs.append(arm.step(xs[-1], u_t, dt, field=field))
    return np.array(xs)


X_null, X_field = execute(None), execute(field)
for name, X in (("no field", X_null), ("2 N field", X_field)):
    err = np.linalg.norm(arm.hand_position(X[-1, :2]) - p_target)
    print(f"{name}: executed endpoint error {1e3 * err:.2f} mm")

# The package's figures are headless ``Figure`` objects; pass a pyplot figure to show
# one in a notebook or on this page.
fig = plot_arm(arm, postures=np.array([x0[:2], q_target]), X=[X_null, X_field],
               targets=p_target, field=field, labels=["no field", "2 N field"],
               title="Kawato arm: analytic iLQG reach", fig=plt.figure(figsize=(6, 6)))
