"""
MyoSuite's arm26 port: a minimum-effort reach and an adaptation study
======================================================================

Bring your own MuJoCo model: ``myoelbow_2dof6muscles.xml`` from MyoSuite's model
package ``myo-sim`` (OpenSim's arm26 in MuJoCo: two hinge joints, six muscles, a
``wrist`` site) becomes an iLQG problem and an ``arm_models`` plant with
``arm_models.MujocoArm(xml=..., hand_site=..., joints=...)``. We plan the reach
(20°, 90°) → (55°, 60°) with minimum effort on the model itself, then run a short
iLQG-LD adaptation study in a curl field on it.

Needs ``pip install '.[myosuite]'``; without myo-sim the example says so and stops.
"""
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import arm_models
import ilqg_ld
import scenarios


def find_arm26():
    """Path of myo-sim's myoelbow_2dof6muscles.xml, or None if myo-sim is absent."""
    try:
        import myo_sim
    except ImportError:
        return None
    hits = sorted(Path(myo_sim.__file__).parent.rglob("myoelbow_2dof6muscles.xml"))
    return str(hits[0]) if hits else None


XML = find_arm26()
if XML is None:
    print("myo-sim is not installed (pip install '.[myosuite]'): skipping this example")

# %%
# The plant
# ---------
# Joint names, muscle order, limits, activation time constants and gravity come
# from the MJCF; the hand is the ``wrist`` site in the arm's plane of motion.
if XML is not None:
    arm = arm_models.MujocoArm(xml=XML, hand_site="wrist",
                               joints=["r_shoulder_elev", "r_elbow_flex"])
    print(arm)
    print("muscles:", arm.params.muscles)
    print("joint limits [deg]:", np.degrees(arm.params.q_min).round(1),
          np.degrees(arm.params.q_max).round(1))

# %%
# A minimum-effort reach on the model
# -----------------------------------
# The study defaults of the ``mujoco`` plant: 0.5 s at dt = 10 ms (5 MuJoCo substeps
# of 2 ms per control step), final joint error and velocity plus effort. The
# problem steps the model through :class:`ilqg_ld.MujocoDynamics` (derivatives by
# ``mjd_transitionFD``, the ``ctrlrange`` 0.001..1 as box bounds). The plan starts
# from the plant's default initial controls: the minimum-effort hold of the start
# posture against gravity (``arm.hold_controls``). This model's muscles cannot quite
# hold the arm at (20°, 90°) (``feasible`` is False), so the arm still falls first.
if XML is not None:
    study = scenarios.Study.default("reaching", "mujoco")
    q_start, q_target = np.radians([20.0, 90.0]), np.radians([55.0, 60.0])
    cost = arm_models.ReachCost.from_weights(study.weights, q_target, study.dt,
                                             arm.n_x, arm.n_u)
    problem = arm_models.plant_problem(arm, cost, study.n_steps, study.dt)
    x0 = arm.default_state(q_start)
    hold = arm.hold_controls(q_start)
    print(f"hold of the start: feasible {hold.feasible}, shoulder shortfall "
          f"{hold.residual[0]:.1f} N m")
    result = ilqg_ld.solve(problem, x0, arm.initial_controls(x0, study.n_steps, study.u_init),
                           options=ilqg_ld.SolverOptions(warn=False, line_search="serial"))
    hand = arm.hand_position(result.X[:, :2])
    err = np.linalg.norm(hand[-1] - arm.hand_position(q_target))
    print(f"{result.iterations} iterations, {result.status.name.lower()}, "
          f"endpoint error {1e3 * err:.1f} mm")

    t = np.arange(study.n_steps) * study.dt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    from scenarios.plotting import draw_arm

    draw_arm(ax1, arm, result.X[::10, :2], alpha=np.linspace(0.25, 1.0, 6))
    ax1.plot(100 * hand[:, 0], 100 * hand[:, 1], color="C3", label="wrist path")
    ax1.set_aspect("equal")
    ax1.set_xlabel("e_x [cm]")
    ax1.set_ylabel("e_y [cm]")
    ax1.legend()
    for i, name in enumerate(arm.params.muscles):
        ax2.plot(t, result.U[:, i], label=name)
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("command u")
    ax2.legend(fontsize=8)
    fig.tight_layout()

# %%
# Adaptation to a curl field
# --------------------------
# The iLQG-LD loop on the same plant, scaled down to run in the gallery (1,000
# babbling samples, 1 / 3 / 2 trials); the command line runs the full study with
# ``ilqg-ld adapt --plant mujoco --set plant_options.xml=... --field curl:0.25``.
if XML is not None:
    adapt = scenarios.Study.default("adaptation", "mujoco").replace(
        name="arm26-curl", start_deg=(20.0, 90.0), targets_deg=((55.0, 60.0),),
        field="curl:0.25", n_baseline=1, n_field=3, n_washout=2,
        plant_options={"xml": XML, "hand_site": "wrist",
                       "joints": ["r_shoulder_elev", "r_elbow_flex"]},
        learner={"n_babble": 1000},
        solver={"max_iter": 40},  # caps the reference plans (analytic, oracle) for the gallery
    )
    res = scenarios.run_adaptation(adapt)
    for r in res.records:
        print(f"trial {r.trial:2d} {r.phase:8s} endpoint {1e3 * r.endpoint_error_m:5.1f} mm  "
              f"deviation {1e3 * r.deviation_m:+6.1f} mm")
