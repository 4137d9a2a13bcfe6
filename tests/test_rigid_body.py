"""Shared 2-link rigid body: inertia, Coriolis (via energy balance), kinematics vs FD, casadi forms."""
from __future__ import annotations

import numpy as np
import pytest

import arm_models

PLANTS = ["kawato", "kawato_pyarm", "todorov-li"]


def make(name):
    if name == "kawato_pyarm":
        return arm_models.KawatoArm("kawato_pyarm")
    return arm_models.make_plant(name)


@pytest.fixture(params=PLANTS)
def arm(request):
    return make(request.param)


def test_todorov_li_inertia_constants():
    # a1 = I1 + I2 + m2 l1^2, a2 = m2 l1 s2, a3 = I2 with Li & Todorov's (2004) parameters:
    # m2 = 1.0 kg (default) and m2 = 1.1 kg (the value attributed to Li 2006)
    np.testing.assert_allclose(arm_models.TodorovLiArm().rigid_body.inertia_constants,
                               (0.160, 0.048, 0.045), atol=1e-12)
    np.testing.assert_allclose(arm_models.TodorovLiArm("li_thesis").rigid_body.inertia_constants,
                               (0.169, 0.0528, 0.045), atol=1e-12)


def test_mass_matrix_symmetric_positive_definite(arm):
    q = np.stack(np.meshgrid(np.linspace(-3, 3, 7), np.linspace(-3, 3, 7)), -1).reshape(-1, 2)
    M = arm.mass_matrix(q)
    np.testing.assert_array_equal(M, np.swapaxes(M, -1, -2))
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_forward_dynamics_solves_M_qdd_equals_rhs(arm):
    rb = arm.rigid_body
    rng = np.random.default_rng(0)
    q, qd, tau = rng.normal(size=(3, 10, 2))
    qdd = rb.forward_dynamics(q, qd, tau)
    rhs = tau - rb.bias(q, qd) - qd @ rb.B_array.T
    np.testing.assert_allclose(np.einsum("nij,nj->ni", rb.mass_matrix(q), qdd), rhs, atol=1e-12)


def test_coriolis_conserves_energy(arm):
    # Lagrangian check of C independent of its formula: with tau = 0 and B = 0 the kinetic
    # energy is conserved, dT/dt = qdot^T M qddot + 0.5 qdot^T Mdot qdot = 0
    rb = arm.rigid_body
    free = type(rb)(rb.I1, rb.I2, rb.m2, rb.l1, rb.l2, rb.s2)
    rng = np.random.default_rng(1)
    q, qd = rng.normal(size=(2, 10, 2)) * 2
    qdd = free.forward_dynamics(q, qd, np.zeros(2))
    eps = 1e-6
    Mdot = (free.mass_matrix(q + eps * qd) - free.mass_matrix(q - eps * qd)) / (2 * eps)
    dT = np.einsum("ni,nij,nj->n", qd, free.mass_matrix(q), qdd) + 0.5 * np.einsum(
        "ni,nij,nj->n", qd, Mdot, qd)
    np.testing.assert_allclose(dT, 0.0, atol=1e-8)


def test_hand_jacobian_and_velocity_match_fd(arm):
    rng = np.random.default_rng(2)
    eps = 1e-6
    for q in rng.uniform(-np.pi, np.pi, (5, 2)):
        J_fd = np.stack([(arm.hand_position(q + eps * e) - arm.hand_position(q - eps * e))
                         / (2 * eps) for e in np.eye(2)], -1)
        np.testing.assert_allclose(arm.hand_jacobian(q), J_fd, atol=1e-9)
        qd = rng.normal(size=2)
        v_fd = (arm.hand_position(q + eps * qd) - arm.hand_position(q - eps * qd)) / (2 * eps)
        np.testing.assert_allclose(arm.hand_velocity(q, qd), v_fd, atol=1e-9)


def test_workspace_matches_link_lengths(arm):
    l1, l2 = arm.params.l1, arm.params.l2
    q = np.stack(np.meshgrid(np.linspace(-np.pi, np.pi, 41), np.linspace(-np.pi, np.pi, 41)),
                 -1).reshape(-1, 2)
    r = np.linalg.norm(arm.hand_position(q), axis=-1)
    np.testing.assert_allclose(r, np.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * np.cos(q[:, 1])),
                               atol=1e-12)
    assert r.max() == pytest.approx(l1 + l2) and r.min() == pytest.approx(abs(l1 - l2), abs=1e-12)
    # q = 0: arm stretched along +x; q1 = 90 deg, q2 = 0: along +y
    np.testing.assert_allclose(arm.hand_position([0.0, 0.0]), [l1 + l2, 0.0])
    np.testing.assert_allclose(arm.hand_position([np.pi / 2, 0.0]), [0.0, l1 + l2], atol=1e-15)


def test_casadi_forms_equal_numpy(arm):
    import casadi as ca

    rb = arm.rigid_body
    qs, qds, taus = ca.SX.sym("q", 2), ca.SX.sym("qd", 2), ca.SX.sym("tau", 2)
    fun = ca.Function("rb", [qs, qds, taus], [rb.forward_dynamics_casadi(qs, qds, taus),
                                              rb.hand_position_casadi(qs),
                                              rb.hand_jacobian_casadi(qs)])
    rng = np.random.default_rng(3)
    for q, qd, tau in rng.normal(size=(4, 3, 2)):
        qdd, p, J = fun(q, qd, tau)
        np.testing.assert_allclose(np.asarray(qdd).ravel(), rb.forward_dynamics(q, qd, tau),
                                   atol=1e-12)
        np.testing.assert_allclose(np.asarray(p).ravel(), rb.hand_position(q), atol=1e-14)
        np.testing.assert_allclose(np.asarray(J), rb.hand_jacobian(q), atol=1e-14)


def test_kinematics_batched_and_validated(arm):
    q = np.random.default_rng(4).normal(size=(3, 4, 2))
    P = arm.hand_position(q)
    J = arm.hand_jacobian(q)
    assert P.shape == (3, 4, 2) and J.shape == (3, 4, 2, 2)
    np.testing.assert_allclose(P[1, 2], arm.hand_position(q[1, 2]))
    np.testing.assert_allclose(J[2, 3], arm.hand_jacobian(q[2, 3]))
    with pytest.raises(ValueError, match="trailing dimension of q must be 2"):
        arm.hand_position(np.zeros(3))
    with pytest.raises(ValueError, match="q contains 1 non-finite"):
        arm.hand_jacobian([np.nan, 0.0])


def test_joint_limits_metadata():
    arm = arm_models.KawatoArm("kawato_pyarm")
    np.testing.assert_array_equal(arm.within_joint_limits([[0.5, 0.5], [0.5, -0.1]]), [True, False])
    with pytest.raises(ValueError, match="q_min"):
        arm_models.KawatoParams(q_min=(1.0, 1.0), q_max=(0.0, 2.0))
