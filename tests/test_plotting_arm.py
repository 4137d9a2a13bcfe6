"""Arm drawing helpers: geometry of the drawn links and paths, headless figures, input checks."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import arm_models
from scenarios import plotting

DEG = np.pi / 180.0


@pytest.fixture()
def ax():
    from matplotlib.figure import Figure

    return Figure().add_subplot(1, 1, 1)


def test_draw_arm_link_geometry(ax):
    arm = arm_models.KawatoArm()
    q = np.array([[45.0, 70.0], [80.0, 40.0]]) * DEG
    lines = plotting.draw_arm(ax, arm, q, alpha=[0.5, 1.0])
    assert len(lines) == 2
    for line, qi in zip(lines, q):
        xy = np.c_[line.get_xdata(), line.get_ydata()] / 100.0  # cm -> m
        np.testing.assert_allclose(xy[0], 0.0)
        np.testing.assert_allclose(np.linalg.norm(xy[1] - xy[0]), arm.params.l1)
        np.testing.assert_allclose(np.linalg.norm(xy[2] - xy[1]), arm.params.l2)
        np.testing.assert_allclose(xy[2], arm.hand_position(qi))
    assert lines[0].get_alpha() == 0.5


def test_draw_hand_path_matches_kinematics(ax):
    arm = arm_models.TodorovLiArm()
    X = arm.rollout(arm.default_state(), np.full((20, 6), 0.2), 0.01)
    (line,) = plotting.draw_hand_path(ax, arm, X, label="reach", marker_every=5)
    xy = np.c_[line.get_xdata(), line.get_ydata()] / 100.0
    np.testing.assert_allclose(xy, arm.hand_position(X[:, :2]))
    assert line.get_label() == "reach"
    lines = plotting.draw_hand_path(ax, arm, np.stack([X, X]))
    assert len(lines) == 2


def test_plot_arm_figure_with_paths_targets_and_field(tmp_path):
    arm = arm_models.KawatoArm()
    q0, qt = np.array([45.0, 70.0]) * DEG, np.array([80.0, 40.0]) * DEG
    field = arm_models.ConstantField.perpendicular(2.0, arm.hand_position(q0),
                                                   arm.hand_position(qt))
    U = np.full((30, 6), 0.1)
    X0 = arm.rollout(arm.default_state(), U, 0.01)
    X1 = arm.rollout(arm.default_state(), U, 0.01, field=field)
    fig = plotting.plot_arm(arm, postures=np.stack([q0, qt]), X=[X0, X1],
                            labels=["null", "field"], targets=arm.hand_position(qt), field=field,
                            title="reach")
    ax = fig.axes[0]
    assert ax.get_title() == "reach" and ax.get_xlabel() == "x [cm]"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"null", "field", "target", "field (constant)"} <= set(legend)
    # the quiver arrows point along e_perp
    quiver = [c for c in ax.collections if type(c).__name__ == "Quiver"][0]
    uv = np.c_[quiver.U, quiver.V]
    np.testing.assert_allclose(uv / np.linalg.norm(uv, axis=1, keepdims=True),
                               np.tile(field.direction, (len(uv), 1)), atol=1e-12)
    out = tmp_path / "arm.png"
    fig.savefig(out)
    assert out.stat().st_size > 1000
    # a velocity field is drawn too; defaults draw q0
    fig2 = plotting.plot_arm(arm_models.TodorovLiArm(), field=arm_models.CurlField(scale=0.2))
    assert len(fig2.axes) == 1


def test_draws_every_plant(ax):
    # plotting only needs params.l1/l2 and hand_position: MuJoCo's arm works too
    for arm in (arm_models.KawatoArm("kawato_pyarm"), arm_models.TodorovLiArm(),
                arm_models.MujocoArm()):
        (line,) = plotting.draw_arm(ax, arm, arm.params.q0)
        xy = np.c_[line.get_xdata(), line.get_ydata()] / 100.0
        np.testing.assert_allclose(xy[2], arm.hand_position(arm.params.q0), atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(xy[1]), arm.params.l1)


def test_bad_input(ax):
    arm = arm_models.KawatoArm()
    with pytest.raises(ValueError, match="trailing dimension of q must be 2"):
        plotting.draw_arm(ax, arm, np.zeros(3))
    with pytest.raises(ValueError, match="X must have shape"):
        plotting.draw_hand_path(ax, arm, np.zeros(4))
    with pytest.raises(ValueError, match="labels must have 1 entries"):
        plotting.plot_arm(arm, X=np.zeros((3, 4)), labels=["a", "b"])


def test_plotting_is_lazy():
    code = ("import sys, scenarios.plotting, arm_models;"
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
