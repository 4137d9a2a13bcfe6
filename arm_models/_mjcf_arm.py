"""Any planar two-joint muscle arm from a user's MJCF, as an ``arm_models`` plant.

``MujocoArm(xml=..., hand_site=..., joints=(...))`` builds an :class:`MjcfArm`:
the user's model stepped by :class:`ilqg_ld.MujocoDynamics`, with the hand
position from a named site projected onto the plane of motion, joint limits,
muscle order, activation time constants and gravity from the model, and force
fields applied as a point force at the hand site (``xfrc_applied`` of the site's
body). Everything the studies use (step, rollout, linearize, activation
dynamics, hand kinematics, motor noise) follows the :class:`arm_models.Plant`
protocol, so babbling, learned models, references and figures work on it.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ilqg_ld.validation import as_float_array, check_choice, check_int, check_real

from ._fields import as_field
from ._params import ParamsBase
from ._plant import CONTROL_BOUNDS

__all__ = ["MjcfArmParams", "MjcfArmMixin", "INITIAL_CONTROLS"]

#: choices of ``MjcfArm(initial_controls=...)``
INITIAL_CONTROLS = ("auto", "hold", "constant")


@dataclass(frozen=True)
class MjcfArmParams(ParamsBase):
    """What an :class:`MjcfArm` was built from, and what it read from the model.

    Parameters
    ----------
    xml : str
        Path of the MJCF file (or MJCF text).
    hand_site : str
        Name of the site whose position is the hand.
    joints : tuple of str
        The two hinge joints (shoulder, elbow), in the model's qpos order.
    gravity : bool
        Whether the model's gravity acts (False: ``opt.gravity`` set to zero, for
        horizontal-plane studies on a model built upright).
    q0 : tuple (2,)
        Standard posture [rad] (``default_state``, figures); default the middle of the
        joint ranges.
    q_min, q_max : tuple (2,)
        Joint limits [rad] from the model (+-inf for unlimited joints).
    l1, l2 : float
        Shoulder-elbow and elbow-hand distances in the plane of motion at q = 0 [m]
        (drawing only).
    timestep : float
        The model's own timestep [s], the largest substep of ``step``.
    muscles : tuple of str
        Actuator names: the muscle (control) order.
    motor_noise : float
        sigma_u of control-multiplicative motor noise, dimensionless (>= 0).
    """

    xml: str
    hand_site: str
    joints: tuple
    gravity: bool
    q0: tuple
    q_min: tuple
    q_max: tuple
    l1: float
    l2: float
    timestep: float
    muscles: tuple
    motor_noise: float = 0.0

    @property
    def preset(self) -> str:
        """Label of the model (the MJCF file name)."""
        return os.path.basename(self.xml) if not self.xml.lstrip().startswith("<") else "mjcf-text"


def _plane_frame(n):
    """Orthonormal in-plane axes (2, 3) for a plane with unit normal n: e_x the first
    world axis (x, y, z) not within ~25 deg of n, projected; e_y = n x e_x, or its
    negative if that points down (world -z), so that a vertical plane is drawn upright."""
    for axis in np.eye(3):
        if abs(float(axis @ n)) < 0.9:
            ex = axis - (axis @ n) * n
            ex /= np.linalg.norm(ex)
            ey = np.cross(n, ex)
            return np.stack([ex, -ey if ey[2] < -1e-9 else ey])
    raise AssertionError("unreachable")  # pragma: no cover


class MjcfArmMixin:
    """A planar two-joint muscle arm read from a user's MJCF (see module docstring).

    The implementation of ``arm_models.MjcfArm`` (defined in ``_mujoco.py`` as
    ``MjcfArm(MjcfArmMixin, MujocoArm)``, so that ``MujocoArm(xml=...)`` can build it
    without an import cycle); the activation dynamics, the field derivatives and the
    input checks are :class:`MujocoArm`'s.

    Built by ``MujocoArm(xml=..., hand_site=..., joints=...)`` or
    ``arm_models.make_plant("mujoco", xml=..., ...)``.

    Parameters
    ----------
    xml : str or os.PathLike
        MJCF file (includes and meshes resolve relative to it) or MJCF text.
    hand_site : str
        Site whose position is the hand (e.g. MyoSuite's ``"wrist"``).
    joints : sequence of 2 str, optional
        Shoulder and elbow hinge joints, in the model's qpos order; default the model's
        two joints. The model must have exactly these two degrees of freedom.
    gravity : bool, default=True
        Keep the model's gravity; False zeroes it (horizontal-plane studies).
    q0 : array_like, shape (2,), optional
        Standard posture [rad]; default the middle of the joint ranges.
    motor_noise : float, default=0.0
        sigma_u of ``apply_motor_noise`` (>= 0).
    control_bounds : {"clip", "raise"}, default="clip"
        Commands outside ``ctrlrange``: clipped or rejected.
    n_threads : int, default=1
        Threads of the batched steps and derivatives (:class:`ilqg_ld.MujocoDynamics`).
    jacobian : {"chained", "frozen"}, default="chained"
        Planning derivatives without a field (:class:`ilqg_ld.MujocoDynamics`):
        ``mjd_transitionFD`` at every substep, or once per control step (faster, approximate).
    initial_controls : {"auto", "hold", "constant"}, default="auto"
        The controls a cold plan starts from (:meth:`initial_controls`): ``"hold"`` the
        minimum-effort static-equilibrium controls of the start posture
        (:meth:`hold_controls`) at every step, ``"constant"`` the study's ``u_init`` for
        every muscle (the behaviour before the hold), ``"auto"`` ``"hold"`` with gravity
        and ``"constant"`` without.

    Attributes
    ----------
    model : mujoco.MjModel
        The compiled model (gravity switch applied; do not modify).
    params : MjcfArmParams
    n_x, n_u, n_act : int
        4 + nu, nu, nu (every actuator is a muscle with one activation state).
    u_min, u_max : ndarray, shape (n_u,)
        The actuators' ``ctrlrange``.
    plane : ndarray, shape (2, 3)
        World axes (e_x, e_y) of the plane of motion; hand coordinates are
        p = plane @ (site_xpos - shoulder anchor).

    Raises
    ------
    ValueError
        A missing site or joint (named, with the model's names), a model with other
        than two hinge degrees of freedom, free/ball joints, or an actuator that is not
        a MuJoCo muscle with first-order activation (``tausmooth`` = 0, ``actearly`` off).

    Notes
    -----
    **State** x = (q1, q2, qdot1, qdot2, a_1..a_nu) [rad, rad/s, 1], muscles in the
    model's actuator order. **Plane of motion**: normal = the shoulder axis at q = 0,
    origin = the shoulder joint anchor, e_x = the first world axis not nearly parallel
    to the normal, projected (world x for a horizontal arm), e_y = normal x e_x, negated
    if it points down (so that a vertical plane is drawn upright; the joint angles then
    turn clockwise in the plane). For an
    arm whose two axes are not exactly parallel (MyoSuite's arm26) the hand moves
    slightly out of this plane; p is the projection.
    **Fields** F(p, pdot, t) (in plane coordinates [N]) act as the world force
    plane^T F at the hand site, re-evaluated at every substep (after MuJoCo's position
    and velocity stages); the joint torque is J_site^T plane^T F (:meth:`field_torque`).
    **Integrator**: the model's own, with ceil(dt / timestep) substeps per control
    step (Euler or implicit integrators; position_weight assumes them).
    """

    def __init__(self, params=None, *, xml=None, hand_site=None, joints=None, gravity=True,
                 q0=None, motor_noise=0.0, control_bounds: str = "clip", n_threads: int = 1,
                 jacobian: str = "chained", initial_controls: str = "auto"):
        if params is not None:
            raise TypeError("MujocoArm(xml=...) takes no params; pass hand_site, joints, "
                            "gravity, q0, motor_noise as keywords")
        if xml is None:
            raise TypeError("MjcfArm needs xml= (an MJCF path or text)")
        if hand_site is None:
            raise ValueError("hand_site: name the site that is the hand (e.g. hand_site='wrist')")
        if not isinstance(hand_site, str):
            raise TypeError(f"hand_site must be a site name (str), got {type(hand_site).__name__}")
        if not isinstance(gravity, bool):
            raise TypeError(f"gravity must be True or False, got {gravity!r}")
        self.control_bounds = check_choice(control_bounds, "control_bounds", CONTROL_BOUNDS)
        self._n_threads = check_int(n_threads, "n_threads", low=1)
        self._jacobian = check_choice(jacobian, "jacobian", ("chained", "frozen"))
        self._initial = check_choice(initial_controls, "initial_controls", INITIAL_CONTROLS)
        self._options = {"xml": os.fspath(xml), "hand_site": hand_site,
                         "joints": None if joints is None else tuple(joints),
                         "gravity": gravity, "q0": q0, "motor_noise": motor_noise}
        self._build_from(**self._options)

    # ---------------------------------------------------------------- building
    def _build_from(self, xml, hand_site, joints, gravity, q0, motor_noise):
        import mujoco

        from ilqg_ld import load_mjcf

        self._mj = mujoco
        model = load_mjcf(xml)
        names = [model.joint(j).name for j in range(model.njnt)]
        if joints is None:
            joints = tuple(names)
        if isinstance(joints, str) or len(joints) != 2:
            raise ValueError(f"joints must name the two joints (shoulder, elbow), got {joints!r}")
        joints = tuple(str(j) for j in joints)
        missing = [j for j in joints if j not in names]
        if missing:
            raise ValueError(f"joints: no joint named {', '.join(map(repr, missing))} in the "
                             f"model (its joints: {', '.join(map(repr, names)) or 'none'})")
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, hand_site)
        if sid < 0:
            sites = [model.site(i).name for i in range(model.nsite)]
            shown = ", ".join(map(repr, sites[:12])) + (", ..." if len(sites) > 12 else "")
            raise ValueError(f"hand_site: no site named {hand_site!r} in the model "
                             f"(its sites: {shown or 'none'})")
        ids = [names.index(j) for j in joints]
        types = [int(model.jnt_type[i]) for i in ids]
        if any(t != int(mujoco.mjtJoint.mjJNT_HINGE) for t in types):
            kinds = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}
            bad = [f"{j!r} is a {kinds.get(t, t)} joint" for j, t in zip(joints, types)
                   if t != int(mujoco.mjtJoint.mjJNT_HINGE)]
            raise ValueError(f"joints must be hinge joints: {', '.join(dict.fromkeys(bad))}")
        if model.nq != 2 or model.nv != 2 or model.njnt != 2:
            raise ValueError(f"xml: the model must have exactly the two hinge joints "
                             f"{joints} (nq = nv = 2), got nq = {model.nq}, nv = {model.nv} "
                             f"with joints {names}")
        if [int(model.jnt_qposadr[i]) for i in ids] != [0, 1]:
            raise ValueError(f"joints must be listed in the model's order (shoulder first): "
                             f"{tuple(names)}, got {joints}")
        self._check_muscles(model)
        if not gravity:
            model.opt.gravity[:] = 0.0
        self.model = model
        self.n_q, self.n_u = 2, int(model.nu)
        self.n_act, self.n_x = self.n_u, 4 + self.n_u
        self._hand_site = sid
        self._hand_body = int(model.site_bodyid[sid])
        lim = np.asarray(model.jnt_limited, dtype=bool)[ids]
        rng = np.asarray(model.jnt_range, dtype=np.float64)[ids]
        q_min = np.where(lim, rng[:, 0], -np.inf)
        q_max = np.where(lim, rng[:, 1], np.inf)
        if q0 is None:
            q0 = np.where(lim, 0.5 * (rng[:, 0] + rng[:, 1]), 0.0)
        q0 = as_float_array(q0, "q0", shape=(2,))
        self._data = mujoco.MjData(model)
        self._init_frame(ids)
        d = self._data
        d.qpos[:] = 0.0
        mujoco.mj_kinematics(model, d)
        elbow = self.plane @ (d.xanchor[ids[1]] - self._origin)
        hand = self.plane @ (d.site_xpos[sid] - self._origin)
        u_min = np.asarray(model.actuator_ctrlrange[:, 0], dtype=np.float64).copy()
        u_max = np.asarray(model.actuator_ctrlrange[:, 1], dtype=np.float64).copy()
        u_min.setflags(write=False)
        u_max.setflags(write=False)
        self.u_min, self.u_max = u_min, u_max
        self._tau_act = np.asarray(model.actuator_dynprm[:, 0], dtype=np.float64).copy()
        self._tau_deact = np.asarray(model.actuator_dynprm[:, 1], dtype=np.float64).copy()
        xml_s = xml if isinstance(xml, str) else os.fspath(xml)
        self.params = MjcfArmParams(
            xml=xml_s, hand_site=hand_site, joints=joints, gravity=gravity,
            q0=tuple(q0.tolist()), q_min=tuple(q_min.tolist()), q_max=tuple(q_max.tolist()),
            l1=float(np.linalg.norm(elbow)), l2=float(np.linalg.norm(hand - elbow)),
            timestep=float(model.opt.timestep),
            muscles=tuple(model.actuator(i).name for i in range(model.nu)),
            motor_noise=check_real(motor_noise, "motor_noise", low=0.0))
        self._elbow_joint = ids[1]
        self._dyns = {}
        self.name = "mujoco"

    @staticmethod
    def _check_muscles(model):
        import mujoco

        bad = []
        for i in range(model.nu):
            name = model.actuator(i).name or f"#{i}"
            if int(model.actuator_dyntype[i]) != int(mujoco.mjtDyn.mjDYN_MUSCLE):
                bad.append(f"{name!r} is not a <muscle> (dyntype {int(model.actuator_dyntype[i])})")
            elif model.actuator_dynprm[i, 2] != 0.0:
                bad.append(f"{name!r} has tausmooth = {model.actuator_dynprm[i, 2]} (must be 0)")
            elif bool(model.actuator_actearly[i]):
                bad.append(f"{name!r} has actearly on")
            elif not bool(model.actuator_ctrllimited[i]):
                bad.append(f"{name!r} has no ctrlrange")
        if model.nu == 0:
            bad.append("the model has no actuators")
        if bad:
            raise ValueError("xml: every actuator must be a MuJoCo muscle with first-order "
                             "activation dynamics and a ctrlrange: " + "; ".join(bad))

    def _init_frame(self, ids):
        mj, m, d = self._mj, self.model, self._data
        d.qpos[:] = 0.0
        mj.mj_kinematics(m, d)
        n = np.array(d.xaxis[ids[0]], dtype=np.float64)
        n /= np.linalg.norm(n)
        self.plane = _plane_frame(n)
        self.plane.setflags(write=False)
        self._origin = np.array(d.xanchor[ids[0]], dtype=np.float64)

    def __getstate__(self):
        return {"options": self._options, "control_bounds": self.control_bounds,
                "n_threads": self._n_threads, "jacobian": self._jacobian,
                "initial_controls": self._initial}

    def __setstate__(self, state):
        self.control_bounds = state["control_bounds"]
        self._n_threads = state["n_threads"]
        self._jacobian = state["jacobian"]
        self._initial = state.get("initial_controls", "auto")
        self._options = state["options"]
        self._build_from(**self._options)

    def __repr__(self) -> str:
        p = self.params
        return (f"MujocoArm(xml={p.preset!r}, hand_site={p.hand_site!r}, joints={p.joints}, "
                f"n_u={self.n_u}, gravity={p.gravity})")

    def mujoco_dynamics(self, dt, *, eps: float = 1e-6, centered: bool = True):
        """The :class:`ilqg_ld.MujocoDynamics` of one control step ``dt`` [s] (cached)."""
        from ilqg_ld import MujocoDynamics

        n, _ = self._n_sub(check_real(dt, "dt", low=0.0, low_open=True))
        key = (float(dt), float(eps), bool(centered))
        dyn = self._dyns.get(key)
        if dyn is None:
            dyn = MujocoDynamics(self.model, dt, substeps=n, fd_eps=eps, centered=centered,
                                 jacobian=self._jacobian, n_threads=self._n_threads)
            self._dyns[key] = dyn
        return dyn

    # ------------------------------------------------------------ equilibrium
    def hold_controls(self, q):
        """Minimum-effort muscle commands that hold posture ``q`` at rest.

        :meth:`ilqg_ld.MujocoDynamics.hold_controls` of the model (gravity switch
        applied): the steady-state commands within ``ctrlrange`` whose muscle torques
        cancel gravity, joint limits and the passive muscle forces at q, or, where the
        muscles cannot (``feasible`` False), come closest in the least-squares sense.

        Parameters
        ----------
        q : array_like, shape (2,)
            Joint angles [rad].

        Returns
        -------
        ilqg_ld.HoldControls
            ``u`` (n_u,) commands, ``act`` (n_u,) steady-state activations,
            ``residual`` (2,) joint torque the muscles cannot supply [N m], ``feasible``.
        """
        q = as_float_array(q, "q", shape=(2,))
        return self.mujoco_dynamics(self._default_dt()).hold_controls(q)

    def initial_controls(self, x0, n_steps, u_init):
        """The controls (n_steps, n_u) a cold plan from ``x0`` starts from.

        ``initial_controls="hold"`` (the default with gravity, ``"auto"``):
        :meth:`hold_controls` of the start posture x0[:2] at every step, so that the
        first rollout stays near the start instead of dropping under gravity (the
        start activations x0[4:] are the task's, not changed); ``"constant"`` (the
        default without gravity): ``u_init`` for every muscle, clipped to ``ctrlrange``.

        Parameters
        ----------
        x0 : array_like, shape (n_x,)
            Start state.
        n_steps : int
            Horizon T (>= 1).
        u_init : float
            The constant command of ``"constant"``.

        Returns
        -------
        ndarray, shape (n_steps, n_u)
        """
        x0 = self._check_state(as_float_array(x0, "x0", shape=(self.n_x,)), "x0")
        n_steps = check_int(n_steps, "n_steps", low=1)
        mode = self._initial
        if mode == "auto":
            mode = "hold" if self.params.gravity else "constant"
        if mode == "hold":
            u = self.hold_controls(x0[:2]).u
        else:
            u = np.clip(np.full(self.n_u, check_real(u_init, "u_init")), self.u_min, self.u_max)
        return np.tile(u, (n_steps, 1))

    # ------------------------------------------------------------- kinematics
    def _site_kin(self, d):
        """Hand position (2,), plane Jacobian (2, 2) from a data whose position stage ran."""
        jac = np.empty((3, 2))
        self._mj.mj_jacSite(self.model, d, jac, None, self._hand_site)
        p = self.plane @ (np.asarray(d.site_xpos[self._hand_site]) - self._origin)
        return p, self.plane @ jac

    def _kin_batch(self, q):
        mj, m, d = self._mj, self.model, self._data
        q = self._check_joint(q, "q")
        flat = q.reshape(-1, 2)
        P = np.empty((flat.shape[0], 2))
        J = np.empty((flat.shape[0], 2, 2))
        for i, qi in enumerate(flat):
            d.qpos[:] = qi
            mj.mj_kinematics(m, d)
            mj.mj_comPos(m, d)
            P[i], J[i] = self._site_kin(d)
        return q.shape[:-1], P, J

    def hand_position(self, q) -> np.ndarray:
        """Hand (site) position in the plane of motion, (..., 2) [m], shoulder at the origin.

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].
        """
        lead, P, _ = self._kin_batch(q)
        return P.reshape(lead + (2,))

    def hand_jacobian(self, q) -> np.ndarray:
        """dp/dq of :meth:`hand_position`, (..., 2, 2) [m/rad] (``mj_jacSite``, projected)."""
        lead, _, J = self._kin_batch(q)
        return J.reshape(lead + (2, 2))

    def hand_velocity(self, q, qdot) -> np.ndarray:
        """Hand velocity J(q) qdot in the plane, (..., 2) [m/s]."""
        qdot = self._check_joint(qdot, "qdot")
        J = self.hand_jacobian(q)
        return np.einsum("...ij,...j->...i", J, qdot)

    def joint_positions(self, q) -> np.ndarray:
        """Shoulder, elbow and hand in the plane of motion, (..., 3, 2) [m] (for drawing).

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].
        """
        mj, m, d = self._mj, self.model, self._data
        q = self._check_joint(q, "q")
        flat = q.reshape(-1, 2)
        out = np.zeros((flat.shape[0], 3, 2))
        for i, qi in enumerate(flat):
            d.qpos[:] = qi
            mj.mj_kinematics(m, d)
            out[i, 1] = self.plane @ (d.xanchor[self._elbow_joint] - self._origin)
            out[i, 2] = self.plane @ (d.site_xpos[self._hand_site] - self._origin)
        return out.reshape(q.shape[:-1] + (3, 2))

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia M(q) from ``mj_fullM`` (including joint armature).

        Parameters
        ----------
        q : array_like, shape (..., 2)
            Joint angles [rad].

        Returns
        -------
        ndarray, shape (..., 2, 2)
            Symmetric positive definite inertia [kg m^2].
        """
        mj, m, d = self._mj, self.model, self._data
        q = self._check_joint(q, "q")
        flat = q.reshape(-1, 2)
        out = np.empty((flat.shape[0], 2, 2))
        for i, qi in enumerate(flat):
            d.qpos[:] = qi
            mj.mj_kinematics(m, d)
            mj.mj_comPos(m, d)
            mj.mj_crb(m, d)
            if hasattr(d, "qM"):  # MuJoCo 3
                mj.mj_fullM(m, out[i], d.qM)
            else:  # MuJoCo 4: mj_fullM(m, d, dst)
                mj.mj_fullM(m, d, out[i])
        return out.reshape(q.shape[:-1] + (2, 2))

    # ---------------------------------------------------------------- fields
    def _field_torque(self, q, qdot, field, t):
        if field.is_null:
            return 0.0
        lead, P, J = self._kin_batch(q)
        qd = np.broadcast_to(qdot, lead + (2,)).reshape(-1, 2)
        V = np.einsum("nij,nj->ni", J, qd)
        tf = np.broadcast_to(np.asarray(t, dtype=np.float64), lead).reshape(-1)
        F = field.force(P, V, tf)
        return np.einsum("nji,nj->ni", J, F).reshape(lead + (2,))

    def _perturb(self, field):
        """``perturb(data, t)`` for :meth:`ilqg_ld.MujocoDynamics.step_one`: the field's
        hand force as xfrc_applied of the hand site's body (force and its moment)."""
        b, s = self._hand_body, self._hand_site

        def perturb(d, t):
            p, J = self._site_kin(d)
            v = J @ np.asarray(d.qvel)
            F = np.asarray(field.force(p, v, t), dtype=np.float64).reshape(2)
            F3 = self.plane.T @ F
            arm = np.asarray(d.site_xpos[s]) - np.asarray(d.xipos[b])
            d.xfrc_applied[b, :3] = F3
            d.xfrc_applied[b, 3:] = np.cross(arm, F3)

        return perturb

    # ------------------------------------------------------------------ core
    def _load(self, x, u):
        self.mujoco_dynamics(self._default_dt()).load(self._data, x, u)

    def _default_dt(self):
        return float(self.params.timestep)

    def dynamics(self, X, U, field=None, t=0.0) -> np.ndarray:
        """Continuous-time state derivative from ``mj_forward``.

        Parameters
        ----------
        X : array_like, shape (..., n_x)
            States (q [rad], qdot [rad/s], a [0, 1]).
        U : array_like, shape (..., n_u)
            Commands in ``ctrlrange`` (clipped or rejected, see ``control_bounds``).
        field : Field, optional
            Hand force field; None means no field.
        t : float or array_like, default=0.0
            Time within the trial [s], passed to the field.

        Returns
        -------
        ndarray, shape (..., n_x)
            (qdot, qddot, adot); qddot includes gravity, joint damping and limit forces.
        """
        X = self._check_state(X)
        U = self._check_controls(U)
        t = as_float_array(t, "t")
        field = as_field(field)
        lead, (Xf, Uf, tf) = self._broadcast([("X", X), ("U", U), ("t", t)], (1, 1, 0))
        mj, m, d = self._mj, self.model, self._data
        dyn = self.mujoco_dynamics(self._default_dt())
        push = None if field.is_null else self._perturb(field)
        out = np.empty((Xf.shape[0], self.n_x))
        for i in range(Xf.shape[0]):
            dyn.load(d, Xf[i], Uf[i])
            if push is not None:
                mj.mj_fwdPosition(m, d)
                mj.mj_fwdVelocity(m, d)
                push(d, float(tf[i]))
            mj.mj_forward(m, d)
            out[i, 0:2] = d.qvel
            out[i, 2:4] = d.qacc
            out[i, 4:] = d.act_dot
        return self._check_finite_result(out.reshape(lead + (self.n_x,)), "dynamics")

    def step(self, X, U, dt, field=None, t=0.0, *, _check: bool = True) -> np.ndarray:
        """One control step of ``dt`` with the model's integrator (u held).

        Parameters
        ----------
        X : array_like, shape (..., n_x)
        U : array_like, shape (..., n_u)
        dt : float
            Step [s] > 0, split into ceil(dt / params.timestep) substeps.
        field : Field, optional
            Hand force field, re-evaluated at every substep.
        t : float or array_like, default=0.0
            Trial time at the start of the step [s].

        Returns
        -------
        ndarray, shape (..., n_x)

        Raises
        ------
        ValueError, TypeError
            On bad input (see :meth:`dynamics`), ``dt <= 0``.
        FloatingPointError
            If MuJoCo diverges.
        """
        if _check:
            X = self._check_state(X)
            U = self._check_controls(U)
            dt = check_real(dt, "dt", low=0.0, low_open=True)
        t = as_float_array(t, "t")
        field = as_field(field)
        dyn = self.mujoco_dynamics(dt)
        if field.is_null:
            return self._check_finite_result(dyn.step(X, U), "step")
        lead, (Xf, Uf, tf) = self._broadcast([("X", X), ("U", U), ("t", t)], (1, 1, 0))
        push = self._perturb(field)
        out = np.empty((Xf.shape[0], self.n_x))
        for i in range(Xf.shape[0]):
            out[i] = dyn.step_one(Xf[i], Uf[i], push, float(tf[i]))
        return self._check_finite_result(out.reshape(lead + (self.n_x,)), "step")

    def rollout(self, x0, U, dt, field=None, t0=0.0) -> np.ndarray:
        """Open-loop rollout, equal to repeated :meth:`step`.

        Parameters
        ----------
        x0 : array_like, shape (..., n_x)
        U : array_like, shape (..., T, n_u)
        dt : float
        field : Field, optional
        t0 : float, default=0.0

        Returns
        -------
        ndarray, shape (..., T+1, n_x)
        """
        x0, U, dt, t0 = self._check_rollout_args(x0, U, dt, t0)
        field = as_field(field)
        lead, (Xf, Uf) = self._broadcast([("x0", x0), ("U", U)], (1, 2))
        T = U.shape[-2]
        dyn = self.mujoco_dynamics(dt)
        push = None if field.is_null else self._perturb(field)
        out = np.empty((Xf.shape[0], T + 1, self.n_x))
        out[:, 0] = Xf
        for i in range(Xf.shape[0]):
            for k in range(T):
                out[i, k + 1] = dyn.step_one(out[i, k], Uf[i, k], push, t0 + k * dt)
        return self._check_finite_result(out.reshape(lead + (T + 1, self.n_x)), "rollout")

    def linearize(self, X, U, dt, field=None, t=0.0, *, eps: float = 1e-6,
                  centered: bool = True):
        """Discrete Jacobians of :meth:`step` along a trajectory.

        Without a field: :meth:`ilqg_ld.MujocoDynamics.linearize` (``mjd_transitionFD``
        chained over the substeps); with a field, differences of :meth:`step` itself.

        Parameters
        ----------
        X : array_like, shape (T+1, n_x) or (T, n_x)
        U : array_like, shape (T, n_u)
        dt : float
        field : Field, optional
        t : float or array_like, shape (T,), default=0.0
        eps : float, default=1e-6
        centered : bool, default=True

        Returns
        -------
        A : ndarray, shape (T, n_x, n_x)
        B : ndarray, shape (T, n_x, n_u)
        """
        field = as_field(field)
        if not field.is_null:
            return super().linearize(X, U, dt, field, t, eps=eps, centered=centered)
        U = self._check_controls(U)
        X = self._check_state(X)
        dt = check_real(dt, "dt", low=0.0, low_open=True)
        eps = check_real(eps, "eps", low=0.0, low_open=True)
        return self.mujoco_dynamics(dt, eps=eps, centered=centered).linearize(X, U)

    # ---------------------------------------------------------------- muscles
    def _actuation(self, q, qdot, a):
        lead, (qf, qdf, af) = self._check_qqa(q, qdot, a)
        mj, m, d = self._mj, self.model, self._data
        dyn = self.mujoco_dynamics(self._default_dt())
        tau = np.empty((qf.shape[0], 2))
        force = np.empty((qf.shape[0], self.n_u))
        for i in range(qf.shape[0]):
            dyn.load(d, np.concatenate([qf[i], qdf[i], af[i]]), self.u_min)
            mj.mj_forward(m, d)
            tau[i] = d.qfrc_actuator
            force[i] = -d.actuator_force
        return tau.reshape(lead + (2,)), force.reshape(lead + (self.n_u,))

    def mechanical_energy(self, X):
        """Not available for a user's MJCF (its passive muscle energy is not modelled here)."""
        raise NotImplementedError("mechanical_energy is only defined for the package's own "
                                  "MuJoCo arm")

    def rigid_body_acceleration(self, q, qdot, tau):
        """Not available for a user's MJCF (a check of the package's own model)."""
        raise NotImplementedError("rigid_body_acceleration is only defined for the package's "
                                  "own MuJoCo arm")

