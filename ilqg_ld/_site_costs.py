"""Task costs on a MuJoCo model's sites and joints, for :func:`ilqg_ld.mujoco_problem`.

Both costs are the reaching cost of the iLQG papers (Todorov & Li 2005, eq. 9;
Mitrovic, Klanke & Vijayakumar 2010): a terminal error, a terminal velocity and
the summed squared controls::

    J = w_p |e(q_N)|^2 + w_v |edot_N|^2 + w_e sum_k |u_k|^2 dt,

with e a site's position error (:class:`SiteReachCost`) or a set of joints' angle
error (:class:`JointTargetCost`). They work on the state x = (qpos, qvel, act) of
:class:`ilqg_ld.MujocoDynamics` and know no particular model.
"""
from __future__ import annotations

import numpy as np

from .validation import as_float_array, check_real

__all__ = ["SiteReachCost", "JointTargetCost"]


def _weights(w_p, w_v, w_e):
    return (check_real(w_p, "w_p", low=0.0), check_real(w_v, "w_v", low=0.0),
            check_real(w_e, "w_e", low=0.0))


def _check_dynamics(dynamics):
    from ._mujoco_dynamics import MujocoDynamics

    if not isinstance(dynamics, MujocoDynamics):
        raise TypeError(f"dynamics must be an ilqg_ld.MujocoDynamics, got {type(dynamics).__name__}")
    return dynamics


class _EffortCost:
    """Running cost w_e dt |u|^2 and the quadratize scaffolding shared by both costs."""

    def running(self, X, U, t=None):
        """Running cost ``w_e dt |u|^2`` (includes the dt factor), shape (...)."""
        return self.w_e * self.dt * np.sum(np.asarray(U, dtype=np.float64) ** 2, axis=-1)

    def total(self, X, U) -> float:
        """Cost of a trajectory X (T+1, n_x), U (T, n_u)."""
        X = np.asarray(X, dtype=np.float64)
        return float(np.sum(self.running(X[:-1], U)) + self.final(X[-1]))

    def quadratize(self, X, U):
        """Cost derivatives along a trajectory (the ``Problem.quadratize`` hook).

        Parameters
        ----------
        X : ndarray, shape (T+1, n_x)
        U : ndarray, shape (T, n_u)

        Returns
        -------
        lx (T, n_x), lu (T, n_u), lxx (T, n_x, n_x), lux (T, n_u, n_x), luu (T, n_u, n_u),
        lfx (n_x,), lfxx (n_x, n_x)
        """
        X = np.asarray(X, dtype=np.float64)
        U = np.asarray(U, dtype=np.float64)
        T, n_x, n_u = U.shape[0], self.n_x, self.n_u
        c = 2.0 * self.w_e * self.dt
        luu = np.broadcast_to(c * np.eye(n_u), (T, n_u, n_u)).copy()
        lfx, lfxx = self._final_derivatives(X[-1])
        return (np.zeros((T, n_x)), c * U, np.zeros((T, n_x, n_x)), np.zeros((T, n_u, n_x)), luu,
                lfx, lfxx)


class JointTargetCost(_EffortCost):
    """Reach joint-space targets: ``w_p |q_J - q*|^2 + w_v |qdot_J|^2`` at the end, plus effort.

    Parameters
    ----------
    dynamics : MujocoDynamics
        The model (joint names, dt, state layout).
    joints : sequence of str
        Names of the hinge or slide joints whose angles [rad] or positions [m] are
        targeted.
    q_target : array_like, shape (len(joints),)
        Target joint values (rad for hinges, m for slides).
    w_p : float, default=1000.0
        Final joint error weight (>= 0) [1/rad^2].
    w_v : float, default=1.0
        Final joint velocity weight (>= 0) [s^2/rad^2].
    w_e : float, default=1.0
        Effort weight (>= 0) [1/s] on ``sum |u|^2 dt``.

    Raises
    ------
    ValueError
        If a joint name is not in the model (all missing names are listed).

    Notes
    -----
    Derivatives are exact (the cost is quadratic in x and u).
    """

    def __init__(self, dynamics, joints, q_target, *, w_p=1000.0, w_v=1.0, w_e=1.0):
        dyn = _check_dynamics(dynamics)
        if isinstance(joints, str):
            joints = (joints,)
        joints = tuple(joints)
        missing = [j for j in joints if j not in dyn.joint_names]
        if missing:
            raise ValueError(f"joints: no joint named {', '.join(map(repr, missing))} in the model "
                             f"(its joints: {', '.join(map(repr, dyn.joint_names))})")
        m = dyn.model
        ids = [dyn.joint_names.index(j) for j in joints]
        self.joints = joints
        self._qidx = np.array([int(m.jnt_qposadr[i]) for i in ids])
        self._vidx = dyn.nq + np.array([int(m.jnt_dofadr[i]) for i in ids])
        qt = as_float_array(q_target, "q_target", shape=(len(joints),)).copy()
        qt.setflags(write=False)
        self.q_target = qt
        self.w_p, self.w_v, self.w_e = _weights(w_p, w_v, w_e)
        self.dt, self.n_x, self.n_u = dyn.dt, dyn.n_x, dyn.n_u

    def final(self, X):
        """Final cost ``w_p |q_J - q*|^2 + w_v |qdot_J|^2``, shape (...)."""
        X = np.asarray(X, dtype=np.float64)
        return (self.w_p * np.sum((X[..., self._qidx] - self.q_target) ** 2, axis=-1)
                + self.w_v * np.sum(X[..., self._vidx] ** 2, axis=-1))

    def _final_derivatives(self, x):
        lfx = np.zeros(self.n_x)
        lfx[self._qidx] = 2.0 * self.w_p * (x[self._qidx] - self.q_target)
        lfx[self._vidx] = 2.0 * self.w_v * x[self._vidx]
        lfxx = np.zeros((self.n_x, self.n_x))
        lfxx[self._qidx, self._qidx] = 2.0 * self.w_p
        lfxx[self._vidx, self._vidx] = 2.0 * self.w_v
        return lfx, lfxx

    def config(self) -> dict:
        """JSON-able description."""
        return {"kind": "joint_target", "joints": list(self.joints),
                "q_target": self.q_target.tolist(), "w_p": self.w_p, "w_v": self.w_v,
                "w_e": self.w_e, "dt": self.dt}


class SiteReachCost(_EffortCost):
    """Bring a site to a target point and stop it there, with minimum effort.

    ``J = w_p |p(q_N) - p*|^2 + w_v |v(q_N, qdot_N)|^2 + w_e sum_k |u_k|^2 dt`` with
    p the site's world position (``site_xpos``) and v = J_site(q) qdot its linear
    velocity (``mj_jacSite``).

    Parameters
    ----------
    dynamics : MujocoDynamics
        The model.
    site : str
        Name of the site (e.g. a hand or wrist site).
    target : array_like, shape (3,)
        Target position p* in world coordinates [m].
    w_p : float, default=1e4
        Final position weight (>= 0) [1/m^2].
    w_v : float, default=10.0
        Final site-velocity weight (>= 0) [s^2/m^2].
    w_e : float, default=1.0
        Effort weight (>= 0) [1/s].

    Raises
    ------
    ValueError
        If the model has no site of that name (the model's sites are listed).

    Notes
    -----
    The gradient is exact (d v / d q by central differences of the kinematics, step
    1e-6); the Hessian is the Gauss-Newton one, 2 w_p J^T J + 2 w_v J_v^T J_v, exact
    where the residuals vanish and positive semi-definite everywhere. One ``MjData``
    scratch buffer: not thread-safe.
    """

    def __init__(self, dynamics, site, target, *, w_p=1e4, w_v=10.0, w_e=1.0):
        import mujoco

        dyn = _check_dynamics(dynamics)
        m = dyn.model
        if not isinstance(site, str):
            raise TypeError(f"site must be a site name (str), got {type(site).__name__}")
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
        if sid < 0:
            names = [m.site(i).name for i in range(m.nsite)]
            shown = ", ".join(map(repr, names[:12])) + (", ..." if len(names) > 12 else "")
            raise ValueError(f"site: no site named {site!r} in the model (its sites: {shown or 'none'})")
        self._mj, self._m, self._d, self._sid = mujoco, m, mujoco.MjData(m), sid
        self.site = site
        pt = as_float_array(target, "target", shape=(3,)).copy()
        pt.setflags(write=False)
        self.target = pt
        self.w_p, self.w_v, self.w_e = _weights(w_p, w_v, w_e)
        self.dt, self.n_x, self.n_u = dyn.dt, dyn.n_x, dyn.n_u
        self.nq, self.nv = dyn.nq, dyn.nv
        self._fd = 1e-6

    def _kin(self, q):
        """Site position (3,) and translational Jacobian (3, nv) at qpos q."""
        mj, m, d = self._mj, self._m, self._d
        d.qpos[:] = q
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        jac = np.empty((3, self.nv))
        mj.mj_jacSite(m, d, jac, None, self._sid)
        return np.array(d.site_xpos[self._sid]), jac

    def site_state(self, X):
        """Site position and velocity of states X (..., n_x): two arrays (..., 3) [m, m/s]."""
        X = np.asarray(X, dtype=np.float64)
        flat = X.reshape(-1, self.n_x)
        P = np.empty((flat.shape[0], 3))
        V = np.empty((flat.shape[0], 3))
        for i, x in enumerate(flat):
            P[i], J = self._kin(x[:self.nq])
            V[i] = J @ x[self.nq:self.nq + self.nv]
        return P.reshape(X.shape[:-1] + (3,)), V.reshape(X.shape[:-1] + (3,))

    def final(self, X):
        """Final cost ``w_p |p - p*|^2 + w_v |v|^2``, shape (...)."""
        P, V = self.site_state(X)
        return self.w_p * np.sum((P - self.target) ** 2, axis=-1) + self.w_v * np.sum(V ** 2, axis=-1)

    def _final_derivatives(self, x):
        nq, nv = self.nq, self.nv
        q, qd = x[:nq], x[nq:nq + nv]
        p, J = self._kin(q)
        v = J @ qd
        dv_dq = np.empty((3, nq))  # d (J(q) qdot) / dq, central differences
        for i in range(nq):
            qp, qm = q.copy(), q.copy()
            qp[i] += self._fd
            qm[i] -= self._fd
            dv_dq[:, i] = (self._kin(qp)[1] @ qd - self._kin(qm)[1] @ qd) / (2 * self._fd)
        Jv = np.concatenate([dv_dq, J], axis=1)  # (3, nq + nv)
        lfx = np.zeros(self.n_x)
        lfx[:nq] = 2.0 * self.w_p * J.T @ (p - self.target)
        lfx[:nq + nv] += 2.0 * self.w_v * Jv.T @ v
        lfxx = np.zeros((self.n_x, self.n_x))
        lfxx[:nq, :nq] = 2.0 * self.w_p * J.T @ J
        lfxx[:nq + nv, :nq + nv] += 2.0 * self.w_v * Jv.T @ Jv
        return lfx, lfxx

    def config(self) -> dict:
        """JSON-able description."""
        return {"kind": "site_reach", "site": self.site, "target": self.target.tolist(),
                "w_p": self.w_p, "w_v": self.w_v, "w_e": self.w_e, "dt": self.dt}
