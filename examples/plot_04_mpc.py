"""
Receding-horizon control (MPC)
==============================

Use the solver as a model-predictive controller: plan over a fixed horizon, apply
the first control to the real system, measure the state, and re-plan from it with
:func:`ilqg_ld.receding_horizon_step`. Each re-plan is warm-started from the previous
plan shifted by one step; the shifted feedback policy is rolled out from the measured
state, which absorbs the deviation between prediction and measurement.

The system is a torque-limited pendulum whose true mass is 20 % larger than the
model's, with a disturbance torque kick halfway through.

Cost design for receding horizon
--------------------------------

- **The final cost stands in for everything after the horizon.** With a short
  horizon, a final cost that only rewards the goal position lets every plan arrive at
  full speed; weight the velocity too (here ``10 * omega**2``) so that the plans
  arrive ready to stay.
- **Running costs include the** ``dt`` **factor**, so changing ``dt`` does not change
  the balance between effort and the final cost.
- **Keep the effort weight small but not zero.** It regularises the problem, but a
  large one trades goal accuracy for effort at every re-plan, and the closed loop
  settles off the goal.
- **Scale weights to the units.** A 0.05 rad error costs ``100 * 0.05**2 = 0.25``
  here, comparable to a second of 1 N m effort at weight 0.1; this is what decides how
  hard the controller pushes.
- **Budget the re-plan, not the accuracy.** ``max_iter`` (or ``time_limit``) bounds the
  work per control step; a warm-started re-plan needs few iterations because the
  previous plan is nearly optimal for the shifted problem.
"""
import time

import matplotlib.pyplot as plt
import numpy as np

import ilqg_ld

dt, T = 0.05, 60                     # a 3 s horizon
m, l, g, b = 1.0, 1.0, 9.81, 0.1


def dynamics(X, U, t):
    """Explicit Euler step of the pendulum model, vectorised over leading axes."""
    th, om = X[..., 0], X[..., 1]
    acc = (U[..., 0] - b * om - m * g * l * np.sin(th)) / (m * l**2)
    return np.stack([th + dt * om, om + dt * acc], axis=-1)


def running_cost(X, U, t):
    return dt * 0.1 * U[..., 0] ** 2


def final_cost(X):
    return 100.0 * (X[..., 0] - np.pi) ** 2 + 10.0 * X[..., 1] ** 2


problem = ilqg_ld.Problem(dynamics, running_cost, final_cost, n_x=2, n_u=1, horizon=T,
                          u_min=-3.0, u_max=3.0, dt=dt, integrator="euler")


def true_step(x, u, kick=0.0):
    """The 'real' pendulum: 20 % heavier than the model, with an optional kick [N m]."""
    m_true = 1.2 * m
    acc = (u[0] + kick - b * x[1] - m_true * g * l * np.sin(x[0])) / (m_true * l**2)
    return np.array([x[0] + dt * x[1], x[1] + dt * acc])


# %%
# The MPC loop
# ------------
x = np.zeros(2)
plan = ilqg_ld.solve(problem, x, np.zeros((T, 1)))       # the first plan, solved fully
n_steps = 200
xs, us, iters, times = [x], [], [], []
for k in range(n_steps):
    u = plan.policy(x, 0)                               # apply the first control
    x = true_step(x, u, kick=-8.0 if k == 120 else 0.0)
    xs.append(x)
    us.append(u)
    t0 = time.perf_counter()
    plan = ilqg_ld.receding_horizon_step(problem, x, plan, steps=1, max_iter=5)
    times.append(time.perf_counter() - t0)
    iters.append(plan.iterations)

xs, us = np.array(xs), np.array(us)
print(f"final angle {xs[-1, 0]:.3f} rad (goal {np.pi:.3f}), final speed {xs[-1, 1]:.3f} rad/s")
print(f"re-plan: median {1e3 * np.median(times):.1f} ms, "
      f"{np.mean(iters):.1f} iterations on average (budget 5)")
print("controls within the bounds:", bool(np.all(np.abs(us) <= 3.0)))

# %%
# The kick at 6 s throws the pendulum off the top; the re-plans bring it back within
# the torque limit.
t = np.arange(n_steps + 1) * dt
fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
ax1.plot(t, xs[:, 0])
ax1.axhline(np.pi, ls=":", color="k")
ax1.axvline(120 * dt, ls="--", color="C3", label="kick")
ax1.set(ylabel="angle [rad]")
ax1.legend()
ax2.step(t[:-1], us[:, 0], where="post")
ax2.axhline(3.0, ls=":", color="k")
ax2.axhline(-3.0, ls=":", color="k")
ax2.set(xlabel="time [s]", ylabel="torque [N m]")
fig.tight_layout()
