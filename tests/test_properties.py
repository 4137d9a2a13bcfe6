"""Property-based tests (hypothesis, fixed example budgets) of the solver and of the
fields and measures, each against an independent reference:

- random convex LQ problems: iLQG's first Newton step is the closed-form Riccati optimum
  (gains, value Hessians and cost, Bertsekas 2005, vol. 1, sec. 4.1);
- random box-QPs: ``box_qp`` against a dense bounded least-squares solution (scipy's
  ``lsq_linear``, BVLS: H = L L^T turns 1/2 x^T H x + g^T x into 1/2 |L^T x + L^-1 g|^2);
- fields and measures: the sign conventions (positive = left of the reach, the
  perpendicular field pushes to the left for a positive magnitude) hold for every
  reach direction, the measures are invariant under rotations and translations of the
  whole geometry, and a mirror image flips exactly the signed ones.

The LQ and box-QP problems are built from hypothesis-drawn seeds, sizes and scales, so
hypothesis explores the sizes and conditioning while numpy makes the matrices.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.linalg import cholesky, solve_triangular
from scipy.optimize import lsq_linear

import arm_models
import ilqg_ld
from ilqg_ld._boxqp import box_qp
from scenarios import _measures as M
from _riccati import lq_problem, riccati

BUDGET = settings(max_examples=40, deadline=None, derandomize=True,
                  suppress_health_check=[HealthCheck.too_slow])

seeds = st.integers(0, 2**32 - 1)


# ----------------------------------------------------------------- LQ vs Riccati


def _spd(rng, n, cond):
    """A random symmetric positive definite matrix with eigenvalues in [1/cond, 1]."""
    Qm, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Qm * np.geomspace(1.0 / cond, 1.0, n)) @ Qm.T


@BUDGET
@given(seed=seeds, n=st.integers(1, 5), m=st.integers(1, 3), N=st.integers(1, 25),
       cond=st.floats(1.0, 1e3), spread=st.floats(0.0, 0.3))
def test_random_convex_lq_matches_the_riccati_solution(seed, n, m, N, cond, spread):
    rng = np.random.default_rng(seed)
    A = np.eye(n) + spread * rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    Q, R, Qf = 0.1 * _spd(rng, n, cond), 0.1 * _spd(rng, m, cond), _spd(rng, n, cond)
    problem = lq_problem(A, B, Q, R, Qf, N)
    x0 = rng.standard_normal(n)
    res = ilqg_ld.solve(problem, x0, np.zeros((N, m)),
                        options=ilqg_ld.SolverOptions(lambda_init=0.0, warn=False))
    K, P = riccati(A, B, Q, R, Qf, N)
    J = 0.5 * x0 @ P[0] @ x0
    assert res.trace[0].accepted and res.trace[0].alpha == 1.0  # one exact Newton step
    assert res.cost == pytest.approx(J, rel=1e-8, abs=1e-12)
    scale = max(1.0, np.abs(K).max())
    np.testing.assert_allclose(res.K, K, rtol=1e-7, atol=1e-9 * scale)
    np.testing.assert_allclose(res.Vxx, P, rtol=1e-7, atol=1e-9 * np.abs(P).max())
    X = [x0]  # the optimal controls are the Riccati feedback along its own trajectory
    for t in range(N):
        X.append(A @ X[-1] + B @ (K[t] @ X[-1]))
    np.testing.assert_allclose(res.X, np.array(X), rtol=1e-7, atol=1e-9 * max(1, abs(x0).max()))
    assert np.all(np.isfinite(res.U)) and np.all(np.isfinite(res.Vx))


# ----------------------------------------------------------------- box-QP vs dense
@BUDGET
@given(seed=seeds, n=st.integers(1, 8), cond=st.floats(1.0, 1e4), g_scale=st.floats(0.0, 10.0),
       one_sided=st.booleans(), warm=st.booleans())
def test_random_box_qps_match_a_dense_reference(seed, n, cond, g_scale, one_sided, warm):
    rng = np.random.default_rng(seed)
    H = _spd(rng, n, cond) * rng.uniform(0.1, 10.0)
    g = g_scale * rng.standard_normal(n)
    lo, hi = -rng.uniform(0.05, 2.0, n), rng.uniform(0.05, 2.0, n)
    if one_sided:
        hi[rng.integers(n)] = np.inf
    L = cholesky(H, lower=True)
    ref = lsq_linear(L.T, -solve_triangular(L, g, lower=True), bounds=(lo, hi),
                     method="bvls", tol=1e-14, lsmr_tol=None)
    value = lambda x: 0.5 * x @ H @ x + g @ x  # noqa: E731
    res = box_qp(H, g, lo, hi, x0=rng.uniform(lo, np.minimum(hi, 2.0)) if warm else None)
    assert res.status >= 1, res.status
    assert np.all(res.x >= lo) and np.all(res.x <= hi)
    assert value(res.x) <= value(ref.x) + 1e-9 * max(1.0, abs(value(ref.x)))
    np.testing.assert_allclose(res.x, ref.x, atol=1e-6 * max(1.0, np.abs(ref.x).max()))
    grad = g + H @ res.x  # KKT: clamped at a bound with the gradient pushing outwards
    for i in np.flatnonzero(~res.free):
        assert (res.x[i] == lo[i] and grad[i] >= 0) or (res.x[i] == hi[i] and grad[i] <= 0)


# ----------------------------------------------------------------- fields and measures
def _rot(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


MIRROR = np.diag([1.0, -1.0])
angles = st.floats(-np.pi, np.pi)
points = st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)).map(np.array)


def _reach(theta, start, length, bow, n=31):
    """A bowed reach of ``length`` [m] from ``start`` in direction ``theta``: the hand
    leaves the line by ``bow`` [m] to the left (a sine bump), its speed peaks mid-way."""
    s = np.linspace(0.0, 1.0, n)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    e = np.array([np.cos(theta), np.sin(theta)])
    ep = np.array([-e[1], e[0]])
    return start + length * s[:, None] * e + (bow * np.sin(np.pi * s))[:, None] * ep


@BUDGET
@given(theta=angles, start=points, length=st.floats(0.01, 0.5),
       force=st.floats(-10.0, 10.0).filter(lambda f: abs(f) > 1e-3), sign=st.sampled_from([1, -1]))
def test_perpendicular_field_pushes_left_for_every_reach_direction(theta, start, length, force,
                                                                    sign):
    target = start + length * np.array([np.cos(theta), np.sin(theta)])
    e, e_perp = M.reach_frame(start, target)
    assert np.isclose(e[0] * e_perp[1] - e[1] * e_perp[0], 1.0) and np.isclose(e @ e_perp, 0.0, atol=1e-15)
    f = arm_models.ConstantField.perpendicular(force, start, target, sign=sign)
    F = f(np.array([0.1, 0.4]), np.array([0.3, -0.2]))
    assert F @ e == pytest.approx(0.0, abs=1e-12 * abs(force))
    assert F @ e_perp == pytest.approx(sign * force, rel=1e-12)
    # a path pushed along F deviates to the side the sign says
    bowed = _reach(theta, start, length, 0.01 * np.sign(F @ e_perp))
    assert np.sign(M.mpd(bowed, start, target)) == np.sign(sign * force)


@BUDGET
@given(theta=angles, start=points, length=st.floats(0.02, 0.5), bow=st.floats(-0.1, 0.1),
       ref_bow=st.floats(-0.1, 0.1), phi=angles, shift=points)
def test_measures_are_invariant_under_rotation_and_flip_sign_in_a_mirror(
        theta, start, length, bow, ref_bow, phi, shift):
    target = start + length * np.array([np.cos(theta), np.sin(theta)])
    hand = _reach(theta, start, length, bow)
    ref = _reach(theta, start, length, ref_bow)
    dt = 0.01

    def measures(T, offset):
        tf = lambda p: p @ T.T + offset  # noqa: E731
        h, r, ps, pt = tf(hand), tf(ref), tf(start), tf(target)
        return (np.array([M.mpd(h, ps, pt), M.deviation_from_path(h, r, ps, pt),
                          M.perpendicular_error_at_peak_speed(h, ps, pt, dt)]),
                np.array([M.path_gap(h, r), M.endpoint_error(h, pt)]))

    signed, unsigned = measures(np.eye(2), 0.0)
    # the sign conventions: positive to the left of the reach
    if abs(bow) > 1e-6:
        assert np.sign(signed[0]) == np.sign(bow)
    if abs(bow - ref_bow) > 1e-6:
        assert np.sign(signed[1]) == np.sign(bow - ref_bow)
    tol = 1e-9
    rs, ru = measures(_rot(phi), shift)  # rotated and moved: nothing changes
    np.testing.assert_allclose(rs, signed, atol=tol)
    np.testing.assert_allclose(ru, unsigned, atol=tol)
    ms, mu = measures(_rot(phi) @ MIRROR, shift)  # mirrored: left becomes right
    np.testing.assert_allclose(ms, -signed, atol=tol)
    np.testing.assert_allclose(mu, unsigned, atol=tol)


@BUDGET
@given(v=st.tuples(st.floats(-2, 2), st.floats(-2, 2)).map(np.array),
       scale=st.floats(-2, 2), k=st.floats(-3, 3))
def test_curl_field_is_linear_in_velocity_and_scale(v, scale, k):
    f = arm_models.CurlField(scale=scale)
    p = np.array([0.0, 0.5])
    F = f(p, v)
    np.testing.assert_allclose(F, scale * arm_models.SHADMEHR_B @ v, atol=1e-12)
    np.testing.assert_allclose(f(p, k * v), k * F, atol=1e-12)
    np.testing.assert_allclose(arm_models.CurlField(scale=k * scale)(p, v), k * F, atol=1e-12)
