"""RFWR, BayesianLWR and CMAC: speed on arm data and the reference figures; prints JSON.

Usage::

    python benchmarks/lwl_family_bench.py [--part speed|blwr_trial|figures|all] [--repeats 3]

Parts
-----
* ``speed``: 10-input Kawato-arm babbling data (q, qdot, u) -> qddot (2000 samples,
  ``scenarios._babble.babble`` with seed 0, dt 0.01 s, joints in [20, 100] deg,
  ``u_exponent=2``, ``p_silent=0.5``). For each learner: ``partial_fit`` of the first
  1000 samples into a fresh model [s] (fastest of ``--repeats``; wall clock and process
  CPU time, all threads), then ``predict`` plus
  ``predict_jacobian`` of a 50-row batch (rows 1000-1049) [ms] (fastest of 20 calls),
  the model size (``num_rfs``) and the nMSE per output on rows 1000-1999. ``LWPR`` with
  ``ilqg_ld.default_lwpr_options`` is the baseline in the same process; ratios are to it.
  The numba kernels are compiled before any timing.
* ``blwr_trial``: BayesianLWR fitted to 5000 babbling samples (50 interleaved arms), then
  one ``partial_fit`` of 100 more: times [s] and model counts.
* ``figures``: RFWR on the LWPR cross protocol (``tests/data/lwpr_cross``, 20 epochs, with
  and without meta-learning);
  BayesianLWR's mean-field / exact posterior variance ratio, its kernel opening on a line
  and its 1-D fit of sin(3x) with both weight evidences; CMAC on sin(2 pi x) against the
  number of tilings (the lecture's exercise) and on a 10-input function with and without
  the normalised output.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import ilqg_ld

ROOT = Path(__file__).resolve().parents[1]


def _cmac_box():
    return dict(low=[0, 0, -2, -2] + [0] * 6, high=[2, 2, 2, 2] + [1] * 6)


def speed(repeats):
    import arm_models
    from scenarios._babble import babble

    arm = arm_models.KawatoArm()
    lo, hi = np.radians([20.0, 20.0]), np.radians([100.0, 100.0])
    data = babble(arm, 2000, dt=0.01, seed=0, q_low=lo, q_high=hi, u_exponent=2.0,
                  p_silent=0.5)
    ld = ilqg_ld.LearnedDynamics(arm, 0.01)
    Z = ld.inputs(data.X, data.U)
    Y = ld.targets(data.X, data.X_next)
    Ztr, Ytr, Zq, Zt, Yt = Z[:1000], Y[:1000], Z[1000:1050], Z[1000:], Y[1000:]
    opts = ilqg_ld.default_lwpr_options(arm)
    ni, no, D0 = opts["norm_in"], opts["norm_out"], np.array(opts["init_D"])
    learners = {
        "lwpr": lambda: ilqg_ld.LWPR(10, 2, **opts),
        "rfwr": lambda: ilqg_ld.RFWR(10, 2, norm_in=ni, norm_out=no, init_D=D0, w_gen=0.2),
        "rfwr_fixed_D": lambda: ilqg_ld.RFWR(10, 2, norm_in=ni, norm_out=no, init_D=D0,
                                             w_gen=0.2, update_D=False),
        "blwr": lambda: ilqg_ld.BayesianLWR(10, 2, norm_in=ni, norm_out=no, init_h=1.0,
                                            max_iter=50),
        "cmac_discrete": lambda: ilqg_ld.CMAC(10, 2, norm_in=ni, norm_out=no, n_tilings=8,
                                              quantum=0.25, table_size=2 ** 18, **_cmac_box()),
        "cmac_continuous": lambda: ilqg_ld.CMAC(10, 2, norm_in=ni, norm_out=no, n_tilings=8,
                                                quantum=0.25, table_size=2 ** 18,
                                                continuous=True, normalize=True, **_cmac_box()),
    }
    settings = {
        "rfwr": "init_D as default_lwpr_options, w_gen 0.2, metric adapted",
        "rfwr_fixed_D": "as rfwr, update_D=False",
        "blwr": "init_h 1, max_iter 50",
        "cmac_discrete": "8 tilings, quantum 0.25, 2^18 hashed cells",
        "cmac_continuous": "as cmac_discrete, smoothstep cells, normalised output",
    }
    for make in learners.values():
        m = make().partial_fit(Ztr[:20], Ytr[:20])
        m.predict(Zq), m.predict_jacobian(Zq), m.predict_jacobian(Zq[:3])
    out = {}
    for name, make in learners.items():
        t_fit = c_fit = np.inf
        for _ in range(repeats):
            m = make()
            t0, c0 = time.perf_counter(), time.process_time()
            m.partial_fit(Ztr, Ytr)
            t_fit = min(t_fit, time.perf_counter() - t0)
            c_fit = min(c_fit, time.process_time() - c0)
        t_pj = np.inf
        for _ in range(20):
            t0 = time.perf_counter()
            m.predict(Zq)
            m.predict_jacobian(Zq)
            t_pj = min(t_pj, time.perf_counter() - t0)
        P = m.predict(Zt)
        out[name] = {"settings": settings.get(name, "default_lwpr_options"),
                     "partial_fit_1000_s": round(t_fit, 4),
                     "partial_fit_1000_cpu_s": round(c_fit, 4),
                     "predict_and_jacobian_50_rows_ms": round(1e3 * t_pj, 3),
                     "size": int(m.num_rfs[0]),
                     "nmse": [round(float(v), 3) for v in np.mean((P - Yt) ** 2, 0) / np.var(Yt, 0)]}
    base = out["lwpr"]
    for v in out.values():
        v["fit_ratio_to_lwpr"] = round(v["partial_fit_1000_s"] / base["partial_fit_1000_s"], 2)
        v["predict_jacobian_ratio_to_lwpr"] = round(
            v["predict_and_jacobian_50_rows_ms"] / base["predict_and_jacobian_50_rows_ms"], 2)
    return out


def blwr_trial():
    """BayesianLWR learning cost in a study-like pattern: fit 5000 babbling samples, then one
    ``partial_fit`` of 100 new samples (one trial's worth)."""
    import arm_models
    from scenarios._babble import babble

    arm = arm_models.KawatoArm()
    lo, hi = np.radians([20.0, 20.0]), np.radians([100.0, 100.0])
    data = babble(arm, 5100, dt=0.01, seed=0, q_low=lo, q_high=hi, u_exponent=2.0,
                  p_silent=0.5, n_parallel=50)
    ld = ilqg_ld.LearnedDynamics(arm, 0.01)
    Z, Y = ld.inputs(data.X, data.U), ld.targets(data.X, data.X_next)
    opts = ilqg_ld.default_lwpr_options(arm)
    m = ilqg_ld.BayesianLWR(10, 2, norm_in=opts["norm_in"], norm_out=opts["norm_out"],
                            init_h=1.0, max_iter=50)
    t0 = time.perf_counter()
    m.partial_fit(Z[:5000], Y[:5000])
    t_fit, r_fit = time.perf_counter() - t0, m.n_models_
    t0 = time.perf_counter()
    m.partial_fit(Z[5000:], Y[5000:])
    return {"settings": "init_h 1, max_iter 50, refit_iter 10",
            "fit_5000_s": round(t_fit, 2), "models_after_fit": r_fit,
            "partial_fit_100_more_s": round(time.perf_counter() - t0, 2),
            "models_after": m.n_models_}


def figures():
    sys.path.insert(0, str(ROOT / "tests"))
    from _cross_data import load
    from ilqg_ld.learners._blwr import em_local_model

    out = {}
    Xtr, Ytr, Xte, Yte = load()
    Ytr, Yte = Ytr.reshape(len(Ytr), -1), Yte.reshape(len(Yte), -1)
    for diag, meta in ((False, True), (False, False), (True, False)):
        m = ilqg_ld.RFWR(2, 1, init_D=25.0, w_gen=0.2, init_alpha=250.0, penalty=1e-6,
                         diag_only=diag, meta=meta).fit(Xtr, Ytr, n_epochs=20, seed=0)
        P = m.predict(Xte)
        out[f"rfwr_cross_20_epochs_diag_only_{diag}_meta_{meta}"] = {
            "num_rfs": int(m.num_rfs[0]), "n_pruned": m.n_pruned_,
            "nmse": round(float(np.mean((P - Yte) ** 2) / np.var(Yte)), 4)}
    rng = np.random.default_rng(0)
    Xl = rng.uniform(-1, 1, (150, 3))
    Y = np.stack([np.sin(2 * Xl[:, 0]) + Xl[:, 1], Xl @ [0.5, -1.0, 2.0] + 0.3], 1)
    Y += 0.1 * rng.standard_normal(Y.shape)
    r = em_local_model(Xl, Y, np.array([2.0, 0.5, 1.0]), mu=np.zeros((4, 2)),
                       psi_y=np.array([0.02, 0.05]), psi_z=np.full((4, 2), 0.01), sigma_b0=10.0,
                       max_iter=5000, tol=1e-13, update_h=False, update_w=False,
                       update_psi=False)
    ratio = r["var_b"].T / np.diagonal(r["Sigma_b"], axis1=1, axis2=2)
    out["blwr_meanfield_over_exact_variance"] = {
        "min": round(float(ratio.min()), 4), "max": round(float(ratio.max()), 4),
        "em_iterations_to_1e-13": r["n_iter"]}
    x = np.linspace(-1, 1, 100)[:, None]
    r = em_local_model(x, 2 * x + 1, np.array([10.0]), max_iter=300)
    out["blwr_line_bandwidth"] = {"h_start": 10.0, "h_after_10": float(r["h_history"][10, 0]),
                                  "h_final": float(r["h"][0]), "iterations": r["n_iter"]}
    X = rng.uniform(-1, 1, (300, 1))
    Ys = np.sin(3 * X) + 0.05 * rng.standard_normal((300, 1))
    xt = np.linspace(-1, 1, 201)[:, None]
    for lik in ("marginal", "complete"):
        m = ilqg_ld.BayesianLWR(1, 1, init_h=20.0, likelihood=lik).fit(X, Ys)
        out[f"blwr_sin3x_{lik}"] = {
            "models": m.n_models_, "h": np.round(m.local_models()["h"].ravel(), 3).tolist(),
            "rmse": round(float(np.sqrt(np.mean((m.predict(xt) - np.sin(3 * xt)) ** 2))), 4)}
    X = np.linspace(0, 1, 200)[:, None]
    Yc = np.sin(2 * np.pi * X)
    xt = np.linspace(0, 1, 1001)[:, None]
    res = {}
    for cont in (False, True):
        for rho in ((1, 2, 4, 8, 16) if not cont else (2, 4, 8, 16)):
            row = []
            for ep in (1, 5, 20):
                m = ilqg_ld.CMAC(1, 1, n_tilings=rho, quantum=0.01, low=0.0, high=1.0,
                                 continuous=cont).fit(X, Yc, n_epochs=ep, seed=0)
                row.append(round(float(np.sqrt(np.mean((m.predict(xt)
                                                        - np.sin(2 * np.pi * xt)) ** 2))), 4))
            res[f"{'continuous' if cont else 'discrete'}_rho_{rho}"] = row
    out["cmac_sin2pix_rmse_after_1_5_20_epochs"] = res
    rng = np.random.default_rng(0)
    X10 = rng.uniform(-1, 1, (2000, 10))
    Xv = rng.uniform(-1, 1, (2000, 10))

    def f10(Z):
        return np.stack([np.sin(Z[:, 0]) + Z[:, 1] * Z[:, 2], Z[:, 3] ** 2], 1)

    res = {}
    for name, kw in {"discrete": {}, "continuous": {"continuous": True},
                     "continuous_normalised": {"continuous": True, "normalize": True}}.items():
        m = ilqg_ld.CMAC(10, 2, table_size=2 ** 16, quantum=0.25, **kw).fit(X10, f10(X10),
                                                                             n_epochs=5)
        res[name] = {
            "train_nmse": np.round(np.mean((m.predict(X10) - f10(X10)) ** 2, 0)
                                   / np.var(f10(X10), 0), 3).tolist(),
            "test_nmse": np.round(np.mean((m.predict(Xv) - f10(Xv)) ** 2, 0)
                                  / np.var(f10(Xv), 0), 3).tolist()}
    out["cmac_10_inputs_2000_samples_5_epochs"] = res
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("speed", "blwr_trial", "figures", "all"), default="all")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    out = {}
    if args.part in ("speed", "all"):
        out["speed"] = speed(args.repeats)
    if args.part in ("blwr_trial", "all"):
        out["blwr_trial"] = blwr_trial()
    if args.part in ("figures", "all"):
        out["figures"] = figures()
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
