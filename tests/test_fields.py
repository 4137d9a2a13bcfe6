"""Force fields: sign conventions, the Shadmehr matrix, tau = J^T F, casadi == NumPy."""
from __future__ import annotations

import numpy as np
import pytest

import arm_models

DEG = np.pi / 180.0
Q0 = np.array([45.0, 70.0]) * DEG
QT = np.array([80.0, 40.0]) * DEG


def casadi_eval(field, p, v, t=0.0):
    import casadi as ca

    ps, vs = ca.SX.sym("p", 2), ca.SX.sym("v", 2)
    fun = ca.Function("field", [ps, vs], [field.casadi(ps, vs, t)])
    return np.asarray(fun(p, v)).ravel()


def test_constant_field_angle_and_vector_directions():
    f = arm_models.ConstantField(3.0, np.pi / 2)
    np.testing.assert_allclose(f([0.1, 0.5], [0.0, 0.0]), [0.0, 3.0], atol=1e-15)
    g = arm_models.ConstantField(2.0, [3.0, 4.0])  # normalised
    np.testing.assert_allclose(g.direction, [0.6, 0.8])
    np.testing.assert_allclose(g(np.zeros((4, 2)), np.zeros((4, 2))), np.tile([1.2, 1.6], (4, 1)))
    # independent of position, velocity and time
    np.testing.assert_allclose(g([5.0, -1.0], [3.0, 2.0], 7.0), [1.2, 1.6])
    with pytest.raises(ValueError, match="non-zero 2-vector"):
        arm_models.ConstantField(1.0, [0.0, 0.0])
    with pytest.raises(ValueError, match=r"direction must have shape \(2\)"):
        arm_models.ConstantField(1.0, [1.0, 0.0, 0.0])


def test_perpendicular_field_sign_convention():
    # reach along +x: e_perp = e rotated by +90 deg = +y, i.e. to the left of the reach
    f = arm_models.ConstantField.perpendicular(2.0, [0.0, 0.5], [0.2, 0.5])
    np.testing.assert_allclose(f([0.0, 0.5], [0.0, 0.0]), [0.0, 2.0], atol=1e-15)
    g = arm_models.ConstantField.perpendicular(2.0, [0.0, 0.5], [0.2, 0.5], sign=-1)
    np.testing.assert_allclose(g([0.0, 0.5], [0.0, 0.0]), [0.0, -2.0], atol=1e-15)
    # the cross product e x F is positive (counter-clockwise) for sign = +1
    e = np.array([0.2, 0.0])
    F = f([0, 0], [0, 0])
    assert e[0] * F[1] - e[1] * F[0] > 0
    with pytest.raises(ValueError, match="must differ"):
        arm_models.ConstantField.perpendicular(2.0, [0.1, 0.1], [0.1, 0.1])
    with pytest.raises(ValueError, match="sign must be"):
        arm_models.ConstantField.perpendicular(2.0, [0, 0], [1, 0], sign=2)


def test_default_reach_geometry():
    # default reach (45, 70) -> (80, 40) deg (the target of Howard's Kawato-arm demo):
    # e = (-0.9321, 0.3623), e_perp = (-0.3623, -0.9321) for kawato_howard
    arm = arm_models.KawatoArm()
    ps, pt = arm.hand_position(Q0), arm.hand_position(QT)
    np.testing.assert_allclose(ps, (0.0853, 0.4840), atol=1e-4)
    np.testing.assert_allclose(pt, (-0.0979, 0.5552), atol=1e-4)
    assert np.linalg.norm(pt - ps) == pytest.approx(0.1966, abs=1e-4)
    f = arm_models.ConstantField.perpendicular(1.0, ps, pt)
    np.testing.assert_allclose(f.direction, (-0.3623, -0.9321), atol=1e-4)
    np.testing.assert_allclose(arm.field_torque(Q0, [0, 0], f), (0.0958, 0.2167), atol=1e-4)


def test_shadmehr_matrix_and_scale():
    B = arm_models.SHADMEHR_B
    np.testing.assert_array_equal(B, [[-10.1, -11.2], [-11.2, 11.1]])
    np.testing.assert_allclose(np.linalg.eigvalsh(B), (-14.9, 15.9), atol=0.05)
    with pytest.raises(ValueError):
        B[0, 0] = 0.0  # read-only constant
    v = np.array([0.3, -0.2])
    np.testing.assert_allclose(arm_models.CurlField()([0, 0], v), B @ v)
    np.testing.assert_allclose(arm_models.CurlField(scale=0.2)([0, 0], v), 0.2 * (B @ v))
    custom = np.array([[0.0, 13.0], [-13.0, 0.0]])  # a true (antisymmetric) curl
    f = arm_models.CurlField(custom)
    assert np.dot(f([0, 0], v), v) == pytest.approx(0.0, abs=1e-15)  # does no work
    assert arm_models.CurlField(scale=0.0).is_null and not arm_models.CurlField().is_null


def test_null_fields_do_nothing():
    arm = arm_models.KawatoArm()
    x = np.array([0.9, 1.1, 0.7, -1.2])
    u = np.full(6, 0.3)
    ref = arm.step(x, u, 0.01)
    for f in (None, arm_models.NoField(), arm_models.ConstantField(0.0, 1.0),
              arm_models.CurlField(scale=0.0)):
        np.testing.assert_array_equal(arm.step(x, u, 0.01, field=f), ref)


@pytest.mark.parametrize("plant", ["kawato", "todorov-li"])
def test_field_torque_is_virtual_work_gradient(plant):
    # for a constant hand force F, tau_ext = d/dq [F . p(q)] (virtual work), checked by FD
    arm = arm_models.make_plant(plant)
    F = np.array([1.3, -0.7])
    f = arm_models.ConstantField(np.linalg.norm(F), F)
    q = np.array([0.6, 1.3])
    eps = 1e-6
    grad = np.array([(F @ arm.hand_position(q + eps * e) - F @ arm.hand_position(q - eps * e))
                     / (2 * eps) for e in np.eye(2)])
    np.testing.assert_allclose(arm.field_torque(q, [0.4, -0.2], f), grad, rtol=1e-8)


def test_curl_field_joint_torque_is_JT_B_J_qdot():
    arm = arm_models.KawatoArm()
    f = arm_models.CurlField(scale=0.3)
    q, qd = np.array([0.7, 1.2]), np.array([1.1, -0.6])
    J = arm.hand_jacobian(q)
    np.testing.assert_allclose(arm.field_torque(q, qd, f), J.T @ (0.3 * arm_models.SHADMEHR_B) @ J @ qd)


@pytest.mark.parametrize("plant", ["kawato", "todorov-li"])
def test_field_enters_dynamics_as_MinvJTF(plant):
    arm = arm_models.make_plant(plant)
    x = arm.default_state([0.7, 1.2])
    x[2:4] = [0.9, -0.4]
    u = np.full(6, 0.2)
    f = arm_models.CurlField(scale=0.5)
    d = arm.dynamics(x, u, field=f) - arm.dynamics(x, u)
    tau = arm.field_torque(x[:2], x[2:4], f)
    np.testing.assert_allclose(d[2:4], np.linalg.solve(arm.mass_matrix(x[:2]), tau), rtol=1e-10)
    np.testing.assert_allclose(d[:2], 0.0)
    np.testing.assert_allclose(d[4:], 0.0)


@pytest.mark.parametrize("field", [
    arm_models.NoField(),
    arm_models.ConstantField(2.5, 0.4),
    arm_models.CurlField(scale=0.25),
    arm_models.CustomField(lambda p, v, t: np.stack([p[..., 1] * v[..., 0], -3.0 * p[..., 0]], -1),
                           casadi_fn=lambda p, v, t: __import__("casadi").vertcat(p[1] * v[0],
                                                                                  -3.0 * p[0])),
])
def test_casadi_form_equals_numpy_form(field):
    rng = np.random.default_rng(0)
    for _ in range(5):
        p, v = rng.normal(size=2), rng.normal(size=2)
        np.testing.assert_allclose(casadi_eval(field, p, v), field(p, v), atol=1e-14)


def test_custom_field_time_aware_in_step():
    # a force pulse on only for t in [0.1, 0.2) s; the plant passes trial time to the field
    def pulse(p, v, t):
        on = ((np.asarray(t) >= 0.1) & (np.asarray(t) < 0.2)).astype(float)
        return np.multiply.outer(on, [0.0, 5.0]) + 0.0 * p

    def pulse_ca(p, v, t):
        import casadi as ca

        on = 1.0 if 0.1 <= t < 0.2 else 0.0
        return ca.DM([0.0, 5.0 * on])

    f = arm_models.CustomField(pulse, casadi_fn=pulse_ca, name="pulse")
    arm = arm_models.KawatoArm()
    x, u = arm.default_state(), np.zeros(6)
    np.testing.assert_array_equal(arm.step(x, u, 0.01, field=f, t=0.05), x)
    moved = arm.step(x, u, 0.01, field=f, t=0.15)
    assert np.abs(moved[2:]).max() > 0
    np.testing.assert_allclose(np.asarray(arm.casadi_dynamics(0.01, field=f, t=0.15)(x, u)).ravel(),
                               moved, atol=1e-14)
    # rollout advances the trial time: the pulse acts on steps 10..19 only
    X = arm.rollout(x, np.zeros((30, 6)), 0.01, field=f)
    np.testing.assert_array_equal(X[:11], np.tile(x, (11, 1)))
    assert not np.allclose(X[11], x)
    assert f.config() == {"kind": "custom", "name": "pulse"}
    # batched evaluation with one time per sample (as the trial loop's exact-qddot targets)
    Xb = np.tile(x, (3, 1))
    tb = np.array([0.05, 0.15, 0.25])
    Xd = arm.dynamics(Xb, np.zeros((3, 6)), f, tb)
    for i in range(3):
        np.testing.assert_allclose(Xd[i], arm.dynamics(x, u, f, tb[i]), atol=1e-12)
    assert np.abs(Xd[1]).max() > 1.0 and np.abs(Xd[[0, 2]]).max() < 1e-12


def test_fields_switch_between_trials_without_state():
    arm = arm_models.KawatoArm()
    x, U = arm.default_state(), np.full((20, 6), 0.1)
    f = arm_models.ConstantField.perpendicular(2.0, arm.hand_position(Q0), arm.hand_position(QT))
    null1 = arm.rollout(x, U, 0.01)
    field = arm.rollout(x, U, 0.01, field=f)
    null2 = arm.rollout(x, U, 0.01)
    np.testing.assert_array_equal(null1, null2)
    # pushed towards e_perp: the hand deviates with positive sign
    d = (arm.hand_position(field[-1, :2]) - arm.hand_position(null1[-1, :2])) @ f.direction
    assert d > 0.001


def test_custom_field_errors():
    with pytest.raises(TypeError, match="fn must be callable"):
        arm_models.CustomField(3.0)
    with pytest.raises(TypeError, match="casadi_fn must be callable"):
        arm_models.CustomField(lambda p, v, t: p, casadi_fn=1)
    bad = arm_models.CustomField(lambda p, v, t: np.zeros(3), name="bad")
    with pytest.raises(ValueError, match="fn returned shape"):
        bad([0, 0], [0, 0])
    nan = arm_models.CustomField(lambda p, v, t: np.full(2, np.nan))
    with pytest.raises(ValueError, match="non-finite force"):
        arm_models.KawatoArm().step(np.zeros(4), np.zeros(6), 0.01, field=nan)
    no_ca = arm_models.CustomField(lambda p, v, t: 0 * p)
    with pytest.raises(ValueError, match="has no casadi form"):
        arm_models.KawatoArm().casadi_dynamics(0.01, field=no_ca)


def test_field_call_validates_input():
    f = arm_models.CurlField()
    with pytest.raises(ValueError, match="trailing dimension of p must be 2"):
        f(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="v contains 1 non-finite"):
        f(np.zeros(2), [np.nan, 0.0])


def test_config_and_repr():
    f = arm_models.ConstantField(2.0, [0.0, 1.0])
    assert f.config() == {"kind": "constant", "force_N": 2.0, "direction": [0.0, 1.0]}
    assert "force_N=2.0" in repr(f)
    c = arm_models.CurlField(scale=0.2).config()
    assert c["kind"] == "curl" and c["scale"] == 0.2 and c["B"][0] == [-10.1, -11.2]
    assert arm_models.NoField().config() == {"kind": "none"}
