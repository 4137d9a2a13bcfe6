"""Per-trial measures of reaching and adaptation (project definitions, not from the papers).

All functions are pure NumPy on executed trajectories; none of them plans or
integrates. Conventions:

- ``hand`` is a hand path, shape (T+1, 2) [m], sampled at the control steps.
- ``p_start`` and ``p_target`` are the start and target hand positions [m]; the
  reach frame is e = (p_target - p_start)/|p_target - p_start| and e_perp = e
  rotated by +90 degrees (the convention of the perpendicular force field), so
  a positive signed deviation lies to the *left* of the reach direction.
- Paths compared with each other are time-aligned: same dt, same length.
"""
from __future__ import annotations

import numpy as np

from ilqg_ld.validation import as_float_array, check_real

#: Antagonist pairs (flexor, extensor) in canonical muscle order SF, SE, EF, EE, BF, BE.
ANTAGONIST_PAIRS = ((0, 1), (2, 3), (4, 5))


def _path(hand, name: str) -> np.ndarray:
    return as_float_array(hand, name, ndim=2, shape=(None, 2))


def _aligned(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> None:
    if a.shape != b.shape:
        raise ValueError(
            f"{name_a} and {name_b} must be time-aligned (same shape), got {a.shape} and {b.shape}"
        )


def reach_frame(p_start, p_target) -> tuple[np.ndarray, np.ndarray]:
    """Unit reach direction e and its left normal e_perp.

    Parameters
    ----------
    p_start, p_target : array_like, shape (2,)
        Start and target hand positions [m]; must differ.

    Returns
    -------
    e, e_perp : ndarray, shape (2,)
        e points from start to target; e_perp is e rotated by +90 degrees.

    Raises
    ------
    ValueError
        If the two points coincide (no reach direction).
    """
    ps = as_float_array(p_start, "p_start", shape=(2,))
    pt = as_float_array(p_target, "p_target", shape=(2,))
    d = pt - ps
    norm = float(np.hypot(*d))
    if norm < 1e-9:
        raise ValueError("p_start and p_target must differ to define a reach direction")
    e = d / norm
    return e, np.array([-e[1], e[0]])


def _signed_extreme(d: np.ndarray) -> float:
    """d[argmax |d|]: the signed value of largest magnitude (first one on ties)."""
    return float(d[int(np.argmax(np.abs(d)))])


def perpendicular_deviation(hand, p_start, p_target) -> np.ndarray:
    """Signed perpendicular deviation d(t) = (p(t) - p_start) . e_perp.

    Parameters
    ----------
    hand : array_like, shape (T+1, 2)
        Hand path [m].
    p_start, p_target : array_like, shape (2,)
        Start and target hand positions [m].

    Returns
    -------
    ndarray, shape (T+1,)
        Deviation [m], positive to the left of the reach direction.
    """
    hand = _path(hand, "hand")
    _, e_perp = reach_frame(p_start, p_target)
    return (hand - np.asarray(p_start, dtype=np.float64)) @ e_perp


def mpd(hand, p_start, p_target) -> float:
    """Signed maximum perpendicular deviation from the start-target line [m].

    d(t*) with t* = argmax |d(t)| (signed: a project choice), so the sign tells the
    side: positive is left of the reach direction.
    """
    return _signed_extreme(perpendicular_deviation(hand, p_start, p_target))


def perpendicular_error_at_peak_speed(hand, p_start, p_target, dt) -> float:
    """Signed perpendicular deviation at the time of peak hand speed [m].

    Parameters
    ----------
    hand : array_like, shape (T+1, 2)
        Hand path [m], T >= 1.
    p_start, p_target : array_like, shape (2,)
        Start and target hand positions [m].
    dt : float
        Sampling interval [s] (> 0).
    """
    hand = _path(hand, "hand")
    dt = check_real(dt, "dt", low=0.0, low_open=True)
    if hand.shape[0] < 2:
        raise ValueError(f"hand must have at least 2 samples, got {hand.shape[0]}")
    speed = np.linalg.norm(np.diff(hand, axis=0), axis=1) / dt
    k = int(np.argmax(speed))
    d = perpendicular_deviation(hand, p_start, p_target)
    return float(0.5 * (d[k] + d[k + 1]))


def deviation_from_path(hand, reference_hand, p_start, p_target) -> float:
    """Signed maximum perpendicular deviation from a reference path [m].

    max over t of (p(t) - p_ref(t)) . e_perp, signed (the value of largest
    magnitude), time-aligned. With the null-field analytic plan as reference this
    is the ``deviation_m`` aftereffect measure (a project choice, not from the papers).

    Parameters
    ----------
    hand, reference_hand : array_like, shape (T+1, 2)
        Executed and reference hand paths [m], same sampling.
    p_start, p_target : array_like, shape (2,)
        Start and target hand positions [m] defining e_perp.
    """
    hand = _path(hand, "hand")
    ref = _path(reference_hand, "reference_hand")
    _aligned(hand, ref, "hand", "reference_hand")
    _, e_perp = reach_frame(p_start, p_target)
    return _signed_extreme((hand - ref) @ e_perp)


def path_gap(hand, reference_hand) -> float:
    """Largest time-aligned distance max_t |p(t) - p_ref(t)| [m].

    With the oracle's hand path as reference this is ``oracle_gap_m``.
    """
    hand = _path(hand, "hand")
    ref = _path(reference_hand, "reference_hand")
    _aligned(hand, ref, "hand", "reference_hand")
    return float(np.max(np.linalg.norm(hand - ref, axis=1)))


def endpoint_error(hand, p_target) -> float:
    """Distance of the final hand position to the target, |p(q_N) - p*| [m]."""
    hand = _path(hand, "hand")
    pt = as_float_array(p_target, "p_target", shape=(2,))
    return float(np.linalg.norm(hand[-1] - pt))


def joint_error(X, q_target) -> float:
    """Final joint-angle error |q_N - q*| [rad]; X (T+1, n_x) with q = X[:, :2]."""
    X = as_float_array(X, "X", ndim=2)
    qt = as_float_array(q_target, "q_target", shape=(2,))
    return float(np.linalg.norm(X[-1, :2] - qt))


def final_speed(X) -> float:
    """Final joint speed |qdot_N| [rad/s]; X (T+1, n_x) with qdot = X[:, 2:4]."""
    X = as_float_array(X, "X", ndim=2)
    return float(np.linalg.norm(X[-1, 2:4]))


def trajectory_cost(X, U, q_target, weights, dt) -> float:
    """iLQG-LD cost of a trajectory (Mitrovic, Klanke, Osu, Kawato & Vijayakumar 2010, SI).

    J = w_p |q_N - q*|^2 + w_v |qdot_N|^2 + w_e sum_k |u_k|^2 dt, summed over the
    T applied controls.

    Parameters
    ----------
    X : array_like, shape (T+1, n_x)
        States, q = X[:, :2] [rad], qdot = X[:, 2:4] [rad/s].
    U : array_like, shape (T, n_u)
        Applied commands.
    q_target : array_like, shape (2,)
        Target joint angles [rad].
    weights : object with ``w_p``, ``w_v``, ``w_e`` or a 3-sequence
        Cost weights.
    dt : float
        Control interval [s].

    Returns
    -------
    float
        The cost (dimensionless).
    """
    X = as_float_array(X, "X", ndim=2)
    U = as_float_array(U, "U", ndim=2)
    if U.shape[0] != X.shape[0] - 1:
        raise ValueError(f"U must have {X.shape[0] - 1} rows to match X, got {U.shape[0]}")
    w_p, w_v, w_e = _weights(weights)
    dt = check_real(dt, "dt", low=0.0, low_open=True)
    qt = as_float_array(q_target, "q_target", shape=(2,))
    return float(w_p * np.sum((X[-1, :2] - qt) ** 2) + w_v * np.sum(X[-1, 2:4] ** 2)
                 + w_e * dt * np.sum(U**2))


def _weights(weights) -> tuple[float, float, float]:
    if hasattr(weights, "w_p"):
        vals = (weights.w_p, weights.w_v, weights.w_e)
    else:
        vals = tuple(weights)
        if len(vals) != 3:
            raise ValueError(f"weights must be (w_p, w_v, w_e), got {len(vals)} values")
    return tuple(check_real(v, n, low=0.0) for v, n in zip(vals, ("w_p", "w_v", "w_e")))


def coactivation_index(U, dt, pairs=ANTAGONIST_PAIRS) -> float:
    """Antagonist co-activation sum_pairs sum_k min(u_flexor, u_extensor) dt [s].

    Parameters
    ----------
    U : array_like, shape (T, 6)
        Muscle commands (or activations) in [0, 1].
    dt : float
        Control interval [s].
    pairs : sequence of (int, int), default=ANTAGONIST_PAIRS
        Column indices of the (flexor, extensor) pairs (SF/SE, EF/EE, BF/BE).
    """
    U = as_float_array(U, "U", ndim=2)
    dt = check_real(dt, "dt", low=0.0, low_open=True)
    total = 0.0
    for i, j in pairs:
        if not (0 <= i < U.shape[1] and 0 <= j < U.shape[1]):
            raise ValueError(f"pairs entry ({i}, {j}) is out of range for {U.shape[1]} muscles")
        total += float(np.sum(np.minimum(U[:, i], U[:, j]))) * dt
    return total


def bound_share(U, u_min, u_max, tol: float = 1e-9) -> float:
    """Fraction of control entries at a bound (within ``tol``)."""
    U = as_float_array(U, "U", ndim=2)
    lo = np.broadcast_to(np.asarray(u_min, dtype=np.float64), U.shape)
    hi = np.broadcast_to(np.asarray(u_max, dtype=np.float64), U.shape)
    return float(np.mean((U <= lo + tol) | (U >= hi - tol)))


def fit_exponential(values) -> dict:
    """Fit a + b exp(-j/tau) to a learning curve over trials j = 0, 1, ...

    Parameters
    ----------
    values : array_like, shape (n,)
        Per-trial measure (e.g. ``oracle_gap_m`` over the field trials), n >= 3.

    Returns
    -------
    dict
        ``{"a", "b", "tau_trials", "r2", "ok"}`` with tau in trials and ``r2`` the
        coefficient of determination 1 - SS_res / SS_tot of the fit (None for a
        flat curve); when the fit fails (e.g. on a flat or noisy curve) ``ok`` is
        False and the parameters are None, never NaN. Whether the model describes
        the curve at all is :func:`learning_curve_fit`'s question.
    """
    y = as_float_array(values, "values", ndim=1)
    if y.size < 3:
        raise ValueError(f"values must have at least 3 entries, got {y.size}")
    from scipy.optimize import curve_fit

    j = np.arange(y.size, dtype=np.float64)

    def model(jj, a, b, tau):
        return a + b * np.exp(-jj / tau)

    p0 = (float(y[-1]), float(y[0] - y[-1]), max(1.0, y.size / 4))
    try:
        with np.errstate(all="ignore"):
            popt, _ = curve_fit(model, j, y, p0=p0, bounds=([-np.inf, -np.inf, 1e-3],
                                                          [np.inf, np.inf, 1e4]), maxfev=5000)
        if not np.all(np.isfinite(popt)):
            raise RuntimeError("non-finite fit")
    except (RuntimeError, ValueError):
        return {"a": None, "b": None, "tau_trials": None, "r2": None, "ok": False}
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    ss_res = float(np.sum((y - model(j, *popt)) ** 2))
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else None
    return {"a": float(popt[0]), "b": float(popt[1]), "tau_trials": float(popt[2]),
            "r2": r2, "ok": True}


#: smallest R^2 of an accepted learning-curve fit (a project choice)
FIT_MIN_R2 = 0.8
#: accepted time constants [trials]: below, the curve is a step the trials cannot resolve;
#: above ``FIT_MAX_TAU_PER_TRIAL`` x the phase's trials it does not decay within the phase
FIT_MIN_TAU = 0.5
FIT_MAX_TAU_PER_TRIAL = 5.0


def learning_curve_fit(values) -> dict:
    """An exponential a + b exp(-j/tau) fitted to one phase's learning curve, accepted
    only when the model describes it (project criteria).

    Parameters
    ----------
    values : array_like, shape (n,)
        The measure per trial of one phase (e.g. ``oracle_gap_m``), n >= 1.

    Returns
    -------
    dict
        ``a``, ``b`` (units of ``values``), ``tau_trials``, ``r2`` (as
        :func:`fit_exponential`; None where not fitted), ``n`` (trials) and
        ``accepted`` with ``reason`` (why not, ``""`` if accepted). A fit is accepted
        when the phase has at least 4 finite trials (three parameters), the fit
        converges with ``r2 >= FIT_MIN_R2`` and ``FIT_MIN_TAU <= tau_trials <=
        FIT_MAX_TAU_PER_TRIAL * n``. A step (an overshooting washout that is back
        after one trial) is therefore refused rather than reported as tau ~ 0.
    """
    y = as_float_array(values, "values", ndim=1, finite=False)
    out = {"a": None, "b": None, "tau_trials": None, "r2": None, "n": int(y.size),
           "accepted": False, "reason": ""}
    if y.size < 4:
        out["reason"] = f"{y.size} trial(s); a fit of 3 parameters needs >= 4"
        return out
    if not np.all(np.isfinite(y)):
        out["reason"] = "non-finite values"
        return out
    import warnings

    with warnings.catch_warnings():  # an exact fit has no covariance; only popt is used
        warnings.simplefilter("ignore")
        fit = fit_exponential(y)
    if not fit["ok"]:
        out["reason"] = "the fit did not converge"
        return out
    out.update({k: fit[k] for k in ("a", "b", "tau_trials", "r2")})
    tau, r2 = fit["tau_trials"], fit["r2"]
    if r2 is None:
        out["reason"] = "a flat curve"
    elif r2 < FIT_MIN_R2:
        out["reason"] = f"R^2 {r2:.2f} < {FIT_MIN_R2:g}"
    elif tau < FIT_MIN_TAU:
        out["reason"] = f"a step (tau {tau:.2g} < {FIT_MIN_TAU:g} trials)"
    elif tau > FIT_MAX_TAU_PER_TRIAL * y.size:
        out["reason"] = (f"no decay within the phase (tau {tau:.3g} > "
                         f"{FIT_MAX_TAU_PER_TRIAL:g} x {y.size} trials)")
    else:
        out["accepted"] = True
    return out


def model_quality(model, plant, X, U, *, eps: float = 1e-6) -> dict:
    """Accuracy of a learned forward model along a trajectory (a project measure).

    Compares the model's predicted joint accelerations and their Jacobian with
    respect to the learner inputs z = (q, qdot, u) (or (q, qdot, a) for
    activation plants) against the true plant (no field), whose Jacobian is
    taken by central differences. LWPR's derivatives are much less accurate
    than its values (LWPR, Vijayakumar, D'Souza & Schaal 2005, is fitted to
    values only), and iLQG's fixed point depends on
    the derivatives, so both are reported.

    Parameters
    ----------
    model : ilqg_ld.LearnedDynamics
        The learned model (not modified).
    plant : arm_models.Plant
        The true plant.
    X : array_like, shape (T+1, n_x) or (T, n_x)
        States of the reference trajectory; the first T are used.
    U : array_like, shape (T, n_u)
        Its controls.
    eps : float, default=1e-6
        Relative central-difference step on the learner inputs
        (``arm_models.PlantPrior``'s ``fd_step``: one-sided for a command or
        activation at its bound, where the plant clips it).

    Returns
    -------
    dict
        ``value_rel_rmse`` (RMS error of qddot over RMS qddot),
        ``jacobian_rel_error_state`` (Frobenius error of d qddot / d(q, qdot)
        over its norm), ``jacobian_rel_error_command`` (same for the u or a
        columns), ``n_points``.
    """
    U = as_float_array(U, "U", ndim=2)
    X = as_float_array(X, "X", ndim=2)[: U.shape[0]]
    if X.shape[0] != U.shape[0]:
        raise ValueError(f"X must have at least {U.shape[0]} rows to match U, got {X.shape[0]}")
    Z = np.asarray(model.inputs(X, U), dtype=np.float64)
    # the reference: the unperturbed plant at the learner inputs, differenced one-sided
    # where a command or activation is at a bound (the plant clips it there)
    from arm_models import PlantPrior

    y_true, J_true = PlantPrior(plant, fd_step=eps).predict_jacobian(Z)
    y_hat, J_hat = model.learner.predict_jacobian(Z)
    y_hat = np.asarray(y_hat, dtype=np.float64).reshape(y_true.shape)
    J_hat = np.asarray(J_hat, dtype=np.float64).reshape(J_true.shape)

    def rel(a, b):
        return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))

    return {
        "value_rel_rmse": rel(y_hat, y_true),
        "jacobian_rel_error_state": rel(J_hat[:, :, :4], J_true[:, :, :4]),
        "jacobian_rel_error_command": rel(J_hat[:, :, 4:], J_true[:, :, 4:]),
        "n_points": int(Z.shape[0]),
    }
