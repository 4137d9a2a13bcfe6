"""Speed of "bring your own MuJoCo model": MyoSuite's arm26 port as an iLQG reach.

Plans the reach (20, 90) -> (55, 60) deg of ``ilqg-ld reach`` (the mujoco plant's
default study: dt = 10 ms, 0.5 s, weights (1e3, 1, 1), from the plant's default initial
controls, ``MjcfArm.initial_controls``: the start-posture hold) in the same process
through ``arm_models.MujocoArm(xml=...)`` / ``ilqg_ld.mujoco_problem`` (the default, and
the variants: forward differences ``centered=False``, 5 instead of the solver's 11
line-search step sizes, the frozen Jacobian) and through a hand-wired
``ilqg_ld.Problem`` (a Python loop over ``mj_step`` for the dynamics and
``mjd_transitionFD`` per substep for the derivatives, the solver's own line search), and
prints one JSON object: per-iteration and per-solve times [ms], their ratio, components
(linearize, line-search rollouts), stop status and the endpoint error. Without myo-sim it
uses the package's toy arm (``"model"`` says which).

    python benchmarks/byo_mujoco_bench.py [--repeat 3] [--line-search serial]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from importlib import resources
from pathlib import Path

import numpy as np


def _median_ms(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def _model():
    try:
        import myo_sim

        hits = sorted(Path(myo_sim.__file__).parent.rglob("myoelbow_2dof6muscles.xml"))
        if hits:
            return "myoelbow_2dof6muscles", str(hits[0]), "wrist", ("r_shoulder_elev",
                                                                    "r_elbow_flex")
    except ImportError:
        pass
    return "toy_arm", str(resources.files("arm_models").joinpath("assets", "toy_arm.xml")), \
        "hand", ("shoulder", "elbow")


def hand_wired_problem(xml, cost, T, dt):
    """The baseline: MuJoCo wired into ilqg_ld.Problem by hand, one sample at a time."""
    import mujoco

    import ilqg_ld

    m = mujoco.MjModel.from_xml_path(xml)
    n_sub = int(np.ceil(dt / m.opt.timestep - 1e-9))
    m.opt.timestep = dt / n_sub
    d = mujoco.MjData(m)
    nx, nu = m.nq + m.nv + m.na, m.nu

    def load(x, u):
        d.time = 0.0
        d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = x[:2], x[2:4], x[4:], u
        d.qacc_warmstart[:] = 0.0

    def one(x, u):
        load(x, u)
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
        return np.concatenate([d.qpos, d.qvel, d.act])

    def dynamics(X, U, t):
        lead = np.broadcast_shapes(X.shape[:-1], U.shape[:-1])
        Xf = np.broadcast_to(X, lead + (nx,)).reshape(-1, nx)
        Uf = np.broadcast_to(U, lead + (nu,)).reshape(-1, nu)
        return np.stack([one(x, u) for x, u in zip(Xf, Uf)]).reshape(lead + (nx,))

    def linearize(X, U):
        A = np.empty((len(U), nx, nx))
        B = np.empty((len(U), nx, nu))
        Aj, Bj = np.empty((nx, nx)), np.empty((nx, nu))
        for k in range(len(U)):
            load(X[k], U[k])
            Ak, Bk = np.eye(nx), np.zeros((nx, nu))
            for j in range(n_sub):
                mujoco.mjd_transitionFD(m, d, 1e-6, True, Aj, Bj, None, None)
                Ak, Bk = Aj @ Ak, Aj @ Bk + Bj
                if j < n_sub - 1:
                    mujoco.mj_step(m, d)
            A[k], B[k] = Ak, Bk
        return A, B

    lo, hi = m.actuator_ctrlrange[:, 0].copy(), m.actuator_ctrlrange[:, 1].copy()
    return ilqg_ld.Problem(dynamics, cost.running, cost.final, nx, nu, T, u_min=lo, u_max=hi,
                           linearize=linearize, quadratize=cost.quadratize, dt=dt)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="repeats of each timing")
    parser.add_argument("--line-search", default="parallel", choices=("parallel", "serial"),
                        help="solver line search (the study default is parallel)")
    parser.add_argument("--threads", type=int, default=1, help="MujocoDynamics n_threads")
    args = parser.parse_args(argv)

    import mujoco

    import arm_models
    import ilqg_ld
    import scenarios

    label, xml, site, joints = _model()
    arm = arm_models.MujocoArm(xml=xml, hand_site=site, joints=joints, n_threads=args.threads)
    study = scenarios.Study.default("reaching", "mujoco")
    dt, T = study.dt, study.n_steps
    qt = np.radians([55.0, 60.0])
    x0 = arm.default_state(np.radians([20.0, 90.0]))
    cost = arm_models.ReachCost.from_weights(study.weights, qt, dt, arm.n_x, arm.n_u)
    byo = arm_models.plant_problem(arm, cost, T, dt)
    forward = ilqg_ld.mujoco_problem(arm.mujoco_dynamics(dt, centered=False), cost, T)
    frozen_arm = arm_models.MujocoArm(xml=xml, hand_site=site, joints=joints,
                                      n_threads=args.threads, jacobian="frozen")
    frozen = arm_models.plant_problem(frozen_arm, cost, T, dt)
    hand = hand_wired_problem(xml, cost, T, dt)
    opts = ilqg_ld.SolverOptions(warn=False, line_search=args.line_search)
    # 5 step sizes spanning the same range (1 .. 1e-3) as the solver's 11
    opts5 = dataclasses.replace(opts, alphas=tuple(float(a) for a in np.logspace(0, -3, 5)))
    U0 = arm.initial_controls(x0, T, study.u_init)
    r = args.repeat

    out = {"benchmark": "byo_mujoco", "model": label, "mujoco": mujoco.__version__,
           "python": platform.python_version(), "line_search": args.line_search,
           "threads": args.threads, "horizon": T, "dt": dt, "substeps": arm.mujoco_dynamics(dt)
           .n_substeps, "repeat": r}
    results = {}
    variants = (("byo", byo, opts), ("byo_forward_differences", forward, opts),
                ("byo_5_alphas", byo, opts5), ("byo_frozen_jacobian", frozen, opts),
                ("hand_wired", hand, opts))
    for name, prob, opts in variants:
        t0 = time.perf_counter()
        res = ilqg_ld.solve(prob, x0, U0, options=opts)
        cold = time.perf_counter() - t0
        # a warm solve: the same problem from the converged plan, at most 10 iterations
        wopts = dataclasses.replace(opts, max_iter=10)
        warm = _median_ms(lambda: ilqg_ld.solve(prob, x0, res.U, options=wopts), r)
        wres = ilqg_ld.solve(prob, x0, res.U, options=wopts)
        lin = _median_ms(lambda: prob.linearize(res.X, res.U), r)
        results[name] = res
        out[name] = {"cold_solve_ms": 1e3 * cold, "iterations": int(res.iterations),
                     "status": res.status.name.lower(),
                     "ms_per_iteration": 1e3 * cold / max(1, res.iterations),
                     "warm_solve_ms": warm, "warm_iterations": int(wres.iterations),
                     "linearize_ms": lin,
                     "endpoint_error_mm": 1e3 * float(np.linalg.norm(
                         arm.hand_position(res.X[-1, :2]) - arm.hand_position(qt))),
                     "cost": float(res.cost)}
        if name != "hand_wired":
            K = np.zeros((T, arm.n_u, arm.n_x))
            z = np.zeros((T, arm.n_u))
            alphas = np.asarray(opts.alphas)
            out[name]["line_search_rollouts_ms"] = _median_ms(
                lambda: prob.rollout(x0, res.X, res.U, z, K, alphas), r)
            out[name]["one_rollout_ms"] = _median_ms(
                lambda: prob.rollout(x0, res.X, res.U, z, K, alphas[:1]), r)
    out["same_plan"] = bool(np.allclose(results["byo"].U, results["hand_wired"].U, atol=1e-6))
    out["ratio_ms_per_iteration"] = (out["hand_wired"]["ms_per_iteration"]
                                     / out["byo"]["ms_per_iteration"])
    out["ratio_linearize"] = out["hand_wired"]["linearize_ms"] / out["byo"]["linearize_ms"]
    out["ratio_warm_solve"] = out["hand_wired"]["warm_solve_ms"] / out["byo"]["warm_solve_ms"]
    for v in ("byo_forward_differences", "byo_5_alphas", "byo_frozen_jacobian"):
        short = v[len("byo_"):]
        out[f"ratio_ms_per_iteration_{short}"] = (out["byo"]["ms_per_iteration"]
                                                  / out[v]["ms_per_iteration"])
        out[f"ratio_warm_solve_{short}"] = out["byo"]["warm_solve_ms"] / out[v]["warm_solve_ms"]
        out[f"ratio_cold_solve_{short}"] = out["byo"]["cold_solve_ms"] / out[v]["cold_solve_ms"]
    out["targets"] = {"ms_per_iteration": 5.0, "warm_solve_ms": 500.0}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
