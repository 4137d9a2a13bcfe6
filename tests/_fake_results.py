"""Small synthetic study results shaped like the runners' (the user guide's results
schema), for the writer/CLI/plotting tests that must not depend on a full iLQG-LD run.

The numbers are made up but self-consistent: hand paths bow off the start-target
line, field trials start off the oracle's path and converge to it, washout trials
show an aftereffect of the opposite sign that decays.
"""
from __future__ import annotations

import numpy as np

import scenarios
from scenarios import StudyResult, TrialRecord


def _other_measures(rng) -> dict:
    """The TrialRecord measures the figures do not use, made up."""
    return {"joint_error_rad": 1e-3 * rng.random(), "perp_error_at_peak_speed_m": 0.05,
            "bound_share": 0.5 * rng.random(), "u_range": (0.0, 0.9), "planned_cost": 0.04,
            "stationarity": 1e-3}


def _path(start, target, bow, n, sigma=None):
    s = np.linspace(0.0, 1.0, n)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum-jerk time course
    e = target - start
    ep = np.array([-e[1], e[0]]) / np.hypot(*e)
    return start + s[:, None] * e + (bow * np.sin(np.pi * s))[:, None] * ep


def fake_adaptation(n_baseline=2, n_field=4, n_washout=3, n_steps=20, n_rf=(12, 9), seed=0):
    rng = np.random.default_rng(seed)
    study = scenarios.Study(n_baseline=n_baseline, n_field=n_field, n_washout=n_washout,
                            dt=0.5 / n_steps, learner=scenarios.GpLwprSettings(n_babble=100))
    n = n_steps + 1
    start, target = np.array([-0.05, 0.40]), np.array([0.10, 0.52])
    null = _path(start, target, 0.10, n)
    oracle = _path(start, target, 0.16, n)
    ignoring = _path(start, target, 0.147, n) + np.linspace(0, 1, n)[:, None] * [0.01, -0.012]
    phases = study.phases
    hands, recs = [], []
    k_field = k_wash = 0
    for i, ph in enumerate(phases):
        if ph == "baseline":
            h, gap_ref = null + rng.normal(0, 1e-4, (n, 2)), null
        elif ph == "field":
            a = np.exp(-k_field / 1.5)
            h, gap_ref = a * ignoring + (1 - a) * oracle, oracle
            k_field += 1
        else:
            a = np.exp(-k_wash / 1.2)
            h, gap_ref = a * _path(start, target, 0.045, n) + (1 - a) * null, null
            k_wash += 1
        hands.append(h)
        recs.append(TrialRecord(**{
            "trial": i + 1, "phase": ph,
            "mpd_m": float(np.max(np.abs(h - null)) * 0 + 0.1 + (h[n // 2, 1] - null[n // 2, 1])),
            "deviation_m": float((h - null)[n // 2] @ [-0.6, 0.8]),
            "oracle_gap_m": float(np.max(np.hypot(*(h - gap_ref).T))),
            "endpoint_error_m": float(np.hypot(*(h[-1] - target))),
            "cost": 0.04 + 0.01 * rng.random(), "oracle_cost": 0.04,
            "iterations": int(rng.integers(3, 20)), "solve_time_s": 0.01,
            "num_rfs": list(n_rf), "model_error": 0.1 * rng.random(),
            "coactivation": 0.02 * rng.random(),
            "status": "CONVERGED_COST", "target_index": 0, "n_updates": np.int64(100 + i * n_steps),
            "final_speed": np.float64(0.01), **_other_measures(rng),
        }))
    ref_rec = TrialRecord(mpd_m=0.1, deviation_m=0.0, oracle_gap_m=0.0, endpoint_error_m=0.0,
                          cost=0.04, oracle_cost=0.04, final_speed=0.01, coactivation=0.01,
                          iterations=30, solve_time_s=0.05, status="tol_fun",
                          **_other_measures(rng))
    reference = {
        "null": ref_rec,
        "oracle": {"baseline": ref_rec, "field": TrialRecord(**{**ref_rec.to_dict(),
                                                                "deviation_m": 0.06}),
                   "washout": ref_rec},
        "field_ignoring": {"baseline": ref_rec,
                           "field": TrialRecord(**{**ref_rec.to_dict(), "oracle_gap_m": 0.07,
                                                   "endpoint_error_m": 0.0157,
                                                   "deviation_m": 0.0477}),
                           "washout": ref_rec},
    }
    X = rng.uniform(0.5, 1.5, (len(phases), n, 4))
    X[:, :, 0] = np.linspace(np.radians(45), np.radians(80), n)
    X[:, :, 1] = np.linspace(np.radians(70), np.radians(40), n)
    traj = {
        "X": X, "U": rng.uniform(0, 1, (len(phases), n_steps, 6)),
        "hand": np.stack(hands), "plan_hand": np.stack(hands),
        "null_hand": null, "oracle_hand": oracle, "field_ignoring_hand": ignoring,
        "start_hand": start, "target_hand": target, "t": np.arange(n) * study.dt,
    }
    for k, m in enumerate(n_rf):
        c = np.zeros((m, 10))
        c[:, 0] = rng.uniform(np.radians(40), np.radians(85), m)
        c[:, 1] = rng.uniform(np.radians(35), np.radians(75), m)
        traj[f"rf_centers_{k}"] = c
    config = dict(study.to_dict(), package_version="0.1.0", plant_params={"l1": 0.3},
                  rf_input_names=["q1", "q2", "qd1", "qd2", "u1", "u2", "u3", "u4", "u5", "u6"],
                  rf_output_names=["qdd1", "qdd2"])
    return StudyResult(kind="adaptation", study=study, config=config, records=recs,
                       references=reference, trajectories=traj)


def fake_reaching(n_targets=3, n_steps=20, seed=0):
    """Layout of scenarios.run_reaching: records alternate analytic/learned per target."""
    rng = np.random.default_rng(seed)
    study = scenarios.Study(kind="reaching", name="fake-reaching", dt=0.5 / n_steps,
                            targets_deg=[(80, 40), (60, 90), (30, 60)][:n_targets],
                            field=scenarios.FieldSpec("none", 0.0))
    n = n_steps + 1
    start = np.array([-0.05, 0.40])
    targets = start + rng.uniform(-0.15, 0.15, (n_targets, 2))
    recs, tr = [], {f"{p}_{k}": [] for p in ("analytic", "learned") for k in ("hand", "X", "U")}
    for j in range(n_targets):
        for planner in ("analytic", "learned"):
            tr[f"{planner}_hand"].append(_path(start, targets[j], 0.05 + 0.005 * (planner == "learned"), n))
            X = np.zeros((n, 4))
            X[:, 0] = np.linspace(np.radians(45), np.radians(80 - 10 * j), n)
            X[:, 1] = np.linspace(np.radians(70), np.radians(40 + 10 * j), n)
            tr[f"{planner}_X"].append(X)
            tr[f"{planner}_U"].append(rng.uniform(0, 1, (n_steps, 6)))
            recs.append(TrialRecord(target_index=j, planner=planner, cost=0.04 + 0.005 * j,
                                    endpoint_error_m=0.001 * (1 + (planner == "learned")),
                                    iterations=10, solve_time_s=0.02, oracle_cost=0.04,
                                    mpd_m=0.1, deviation_m=0.001, oracle_gap_m=0.002,
                                    final_speed=0.01, coactivation=0.01, status="tol_fun",
                                    **_other_measures(rng),
                                    cost_ratio=1.0 + 0.1 * (planner == "learned")))
    traj = {k: np.stack(v) for k, v in tr.items()}
    traj.update(start_hand=start, target_hand=targets, t=np.arange(n) * study.dt,
                rf_centers_0=rng.uniform(0.5, 1.5, (7, 10)), rf_centers_1=rng.uniform(0.5, 1.5, (5, 10)))
    config = dict(study.to_dict(), package_version="0.1.0",
                  rf_input_names=["q1", "q2", "qd1", "qd2", "u1", "u2", "u3", "u4", "u5", "u6"])
    return StudyResult(kind="reaching", study=study, config=config, records=recs,
                       references={"analytic": recs[::2]}, trajectories=traj)
