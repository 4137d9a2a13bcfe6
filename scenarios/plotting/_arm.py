"""Drawing the 2-link arm: postures (stick figures), hand paths, force fields.

Works with any plant that has ``hand_position(q)``, ``params.l1`` and ``params.l2``
(every ``arm_models`` plant); a plant with ``joint_positions(q)`` (a user's MJCF arm)
supplies its elbow itself. Figures are built without pyplot (headless); the
``draw_*`` functions draw into an existing matplotlib ``Axes``. Axes are in cm,
like the study figures (``_study.py``).
"""
from __future__ import annotations

import numpy as np

from ilqg_ld.validation import as_float_array

__all__ = ["draw_arm", "draw_hand_path", "plot_arm"]

_CM = 100.0  # metres -> cm on the axes


def _joint_points(plant, q):
    """Shoulder, elbow and hand positions (..., 3, 2) [m] for postures q (..., 2) [rad]."""
    q = as_float_array(q, "q")
    if q.ndim == 0 or q.shape[-1] != 2:
        raise ValueError(f"trailing dimension of q must be 2, got shape {q.shape}")
    if hasattr(plant, "joint_positions"):  # a user's MJCF arm knows its own elbow
        return np.asarray(plant.joint_positions(q))
    l1 = float(plant.params.l1)
    elbow = l1 * np.stack([np.cos(q[..., 0]), np.sin(q[..., 0])], axis=-1)
    hand = np.asarray(plant.hand_position(q))
    return np.stack([np.zeros_like(elbow), elbow, hand], axis=-2)


def draw_arm(ax, plant, q, *, color="0.2", alpha=1.0, lw=3.0, label=None):
    """Draw the arm as a stick figure at one or several postures.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Target axes (x, y in cm).
    plant : arm_models.Plant
        Supplies the link lengths and the hand kinematics.
    q : array_like, shape (2,) or (k, 2)
        Joint angles [rad] (shoulder from +x, elbow relative).
    color : color, default="0.2"
        Link colour.
    alpha : float or array_like, shape (k,), default=1.0
        Opacity per posture (e.g. fading from start to end).
    lw : float, default=3.0
        Link line width [pt].
    label : str, optional
        Legend label (first posture only).

    Returns
    -------
    list of matplotlib.lines.Line2D
        One line per posture.

    Raises
    ------
    ValueError
        If ``q`` is not finite or its trailing dimension is not 2.
    """
    pts = _joint_points(plant, q).reshape(-1, 3, 2) * _CM
    alphas = np.broadcast_to(np.asarray(alpha, dtype=float), (pts.shape[0],))
    lines = []
    for i, p in enumerate(pts):
        (line,) = ax.plot(p[:, 0], p[:, 1], "-o", color=color, alpha=float(alphas[i]), lw=lw,
                          ms=lw * 1.6, mfc="white", solid_capstyle="round",
                          label=label if i == 0 else None)
        lines.append(line)
    ax.plot([0.0], [0.0], "s", color="black", ms=lw * 2.2)  # the shoulder (fixed)
    return lines


def draw_hand_path(ax, plant, X, *, color=None, label=None, lw=1.5, marker_every=None,
                   endpoints=True):
    """Draw hand path(s) of state trajectories.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Target axes (cm).
    plant : arm_models.Plant
        Supplies ``hand_position``.
    X : array_like, shape (T+1, n_x) or (n, T+1, n_x)
        State trajectories; only the first two columns (q [rad]) are used.
    color : color, optional
        Line colour (matplotlib's cycle if None).
    label : str, optional
        Legend label (first path only).
    lw : float, default=1.5
        Line width [pt].
    marker_every : int, optional
        Put a dot every ``marker_every`` steps (shows speed along the path).
    endpoints : bool, default=True
        Mark start (circle) and end (cross).

    Returns
    -------
    list of matplotlib.lines.Line2D
    """
    X = as_float_array(X, "X")
    if X.ndim not in (2, 3) or X.shape[-1] < 2:
        raise ValueError(f"X must have shape (T+1, n_x) or (n, T+1, n_x), got {X.shape}")
    P = np.asarray(plant.hand_position(X[..., :2])).reshape(-1, X.shape[-2], 2) * _CM
    lines = []
    for i, p in enumerate(P):
        (line,) = ax.plot(p[:, 0], p[:, 1], color=color, lw=lw, label=label if i == 0 else None,
                          marker="." if marker_every else None, markevery=marker_every)
        c = line.get_color()
        if endpoints:
            ax.plot(p[0, 0], p[0, 1], "o", color=c, mfc="none", ms=6)
            ax.plot(p[-1, 0], p[-1, 1], "x", color=c, ms=6)
        lines.append(line)
    return lines


def plot_arm(plant, postures=None, X=None, *, targets=None, field=None, labels=None,
             title=None, fig=None):
    """Figure of arm postures, hand paths, targets and a force field.

    Parameters
    ----------
    plant : arm_models.Plant
        The arm.
    postures : array_like, shape (2,) or (k, 2), optional
        Joint angles [rad] to draw as stick figures (fading from first to last).
        Default: ``plant.params.q0``.
    X : array_like or sequence of array_like, optional
        State trajectories (T+1, n_x) or (n, T+1, n_x); a list draws several groups,
        each in its own colour.
    targets : array_like, shape (2,) or (m, 2), optional
        Target hand positions [m], drawn as circles.
    field : arm_models.Field, optional
        Drawn as a quiver of hand forces over the reachable area, evaluated at zero
        hand velocity for constant fields; for velocity-dependent fields at a unit
        velocity along +x (so the arrows show F per m/s).
    labels : sequence of str, optional
        Legend labels, one per group in ``X``.
    title : str, optional
        Axes title.
    fig : matplotlib.figure.Figure, optional
        Draw into this figure (a new headless figure by default).

    Returns
    -------
    matplotlib.figure.Figure
        One axes, equal aspect, x/y in cm.

    Examples
    --------
    >>> import arm_models, numpy as np
    >>> from scenarios.plotting import plot_arm
    >>> arm = arm_models.KawatoArm()
    >>> fig = plot_arm(arm, postures=np.radians([[45, 70], [80, 40]]))
    >>> len(fig.axes)
    1
    """
    if fig is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(5.0, 5.0), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    q = np.asarray(plant.params.q0, float) if postures is None else as_float_array(postures,
                                                                                   "postures")
    q = q.reshape(-1, 2) if q.ndim >= 1 and q.shape[-1] == 2 else q
    k = q.shape[0] if q.ndim == 2 else 1
    draw_arm(ax, plant, q, alpha=np.linspace(0.35, 1.0, k) if k > 1 else 1.0)
    if X is not None:
        groups = list(X) if isinstance(X, (list, tuple)) else [X]
        if labels is not None and len(labels) != len(groups):
            raise ValueError(f"labels must have {len(groups)} entries, got {len(labels)}")
        for g, Xg in enumerate(groups):
            draw_hand_path(ax, plant, Xg, label=None if labels is None else labels[g],
                           color=f"C{g}")
    if targets is not None:
        T = as_float_array(targets, "targets").reshape(-1, 2) * _CM
        ax.plot(T[:, 0], T[:, 1], "o", ms=14, mfc="none", mec="tab:red", mew=1.5, label="target")
    reach = (float(plant.params.l1) + float(plant.params.l2)) * _CM
    if field is not None and not field.is_null:
        g = np.linspace(-reach, reach, 9) / _CM
        P = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
        P = P[np.linalg.norm(P, axis=1) <= reach / _CM]
        V = np.zeros_like(P) if field.kind == "constant" else np.tile([1.0, 0.0], (len(P), 1))
        F = field(P, V, 0.0)
        ax.quiver(P[:, 0] * _CM, P[:, 1] * _CM, F[:, 0], F[:, 1], color="tab:purple",
                  alpha=0.6, angles="xy", label=f"field ({field.kind})")
    ax.set_aspect("equal")
    ax.set_xlim(-reach * 1.05, reach * 1.05)
    ax.set_ylim(-reach * 0.35, reach * 1.05)
    ax.set_xlabel("x [cm]")
    ax.set_ylabel("y [cm]")
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower left", fontsize="small")
    return fig
