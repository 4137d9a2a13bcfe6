"""Hand force fields: hand position/velocity/time -> hand force [N].

A field is a plant *argument*, not plant state, so it can be switched on and off
between trials: every plant method that integrates the arm takes ``field=None``.
The plant maps the hand force to joint torques as ``tau_ext = J(q)^T F`` (virtual
work: the field is added to the rigid-body torques of the arm).

Every field has two forms:

- ``field(p, v, t) -> F`` (NumPy), vectorised over leading axes:
  ``p`` (..., 2) hand position [m], ``v`` (..., 2) hand velocity [m/s],
  ``t`` float or array broadcastable to ``p.shape[:-1]`` [s, time within the trial],
  returns ``F`` (..., 2) [N];
- ``field.casadi(p, v, t) -> F`` with casadi (2, 1) column expressions (``t`` a float
  or a casadi scalar), used by ``Plant.casadi_dynamics(dt, field=...)`` so that an
  *oracle* planner's model can include the field.

``field.config()`` returns a JSON-serialisable description for result files.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ilqg_ld.validation import as_float_array, check_real

#: Viscous field of Shadmehr & Mussa-Ivaldi (1994, J. Neurosci. 14:3208, experiment 1),
#: hand space, F = B v [N s/m]. Symmetric as published (eigenvalues -14.9 and +15.9 N s/m),
#: so it is not a pure (antisymmetric) curl: it deflects *and* resists/assists.
SHADMEHR_B = np.array([[-10.1, -11.2], [-11.2, 11.1]])
SHADMEHR_B.setflags(write=False)


def _rotate90(vec: np.ndarray) -> np.ndarray:
    """Rotate a 2-vector by +90 degrees (counter-clockwise)."""
    return np.array([-vec[1], vec[0]])


class Field:
    """Base class of hand force fields.

    Subclasses implement :meth:`force` (NumPy) and :meth:`casadi` (casadi) and
    :meth:`config`. ``field(p, v, t)`` validates its arguments and calls ``force``;
    plants call ``force`` directly on already validated arrays.
    """

    #: short name used in :meth:`config`
    kind = "field"

    def __call__(self, p, v, t=0.0) -> np.ndarray:
        """Hand force of the field.

        Parameters
        ----------
        p : array_like, shape (..., 2)
            Hand position [m].
        v : array_like, shape (..., 2)
            Hand velocity [m/s].
        t : float or array_like, default=0.0
            Time within the trial [s], broadcastable to ``p.shape[:-1]``.

        Returns
        -------
        ndarray, shape (..., 2)
            Hand force [N].

        Raises
        ------
        ValueError
            On non-finite input or a trailing dimension other than 2.
        """
        p = as_float_array(p, "p")
        v = as_float_array(v, "v")
        for arr, name in ((p, "p"), (v, "v")):
            if arr.ndim == 0 or arr.shape[-1] != 2:
                raise ValueError(f"trailing dimension of {name} must be 2, got shape {arr.shape}")
        t = as_float_array(t, "t")
        return self.force(p, v, t)

    def force(self, p: np.ndarray, v: np.ndarray, t) -> np.ndarray:  # pragma: no cover
        """Unchecked NumPy form, shapes as in ``__call__``."""
        raise NotImplementedError

    def casadi(self, p, v, t=0.0):  # pragma: no cover
        """casadi form: ``p``, ``v`` casadi (2, 1) expressions, ``t`` [s] -> (2, 1) [N]."""
        raise NotImplementedError(f"{type(self).__name__} has no casadi form")

    @property
    def is_null(self) -> bool:
        """True if the field is identically zero (lets plants skip the kinematics)."""
        return False

    def config(self) -> dict:
        """JSON-serialisable description (kind and parameters)."""
        return {"kind": self.kind}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.config().items() if k != "kind")
        return f"{type(self).__name__}({args})"


class NoField(Field):
    """The null field, F = 0."""

    kind = "none"

    def force(self, p, v, t):
        """Zero force [N], shape ``broadcast(p, v)`` = (..., 2)."""
        return np.zeros(np.broadcast_shapes(p.shape, v.shape))

    def casadi(self, p, v, t=0.0):
        """casadi form: a (2, 1) zero hand force [N] whatever ``p``, ``v``, ``t``."""
        import casadi as ca

        return ca.DM.zeros(2, 1)

    @property
    def is_null(self) -> bool:
        """Always True: the null field lets plants skip the hand kinematics."""
        return True


class ConstantField(Field):
    """Constant hand force F = force_N * d, on the whole time.

    Parameters
    ----------
    force_N : float
        Magnitude along ``direction`` [N]; a negative value points the other way.
    direction : float or array_like, shape (2,)
        Either an angle [rad] measured counter-clockwise from the +x axis, or a
        non-zero 2-vector (normalised here).

    Notes
    -----
    The iLQG-LD adaptation field is perpendicular to the reach: use
    :meth:`perpendicular`, which sets ``direction`` to e rotated by +90 degrees, with
    e the unit vector from start to target hand position. Neither its magnitude nor
    its sign is given in the iLQG-LD papers (Mitrovic, Klanke & Vijayakumar 2008), so
    both are configuration; the deviation measures of the studies use the same e_perp.

    Examples
    --------
    >>> f = ConstantField.perpendicular(2.0, p_start=[0.0, 0.4], p_target=[0.0, 0.6])
    >>> f([0.0, 0.5], [0.0, 0.0])  # reach along +y: +90 deg is -x
    array([-2.,  0.])
    """

    kind = "constant"

    def __init__(self, force_N, direction):
        self.force_N = check_real(force_N, "force_N")
        if isinstance(direction, (int, float, np.integer, np.floating)) and not isinstance(
            direction, bool
        ):
            ang = check_real(direction, "direction")
            unit = np.array([math.cos(ang), math.sin(ang)])
        else:
            d = as_float_array(direction, "direction", shape=(2,))
            norm = float(np.hypot(d[0], d[1]))
            if norm < 1e-12:
                raise ValueError("direction must be a non-zero 2-vector, got (0, 0)")
            unit = d / norm
        unit.setflags(write=False)
        self.direction = unit
        self._vec = self.force_N * unit

    @classmethod
    def perpendicular(cls, force_N, p_start, p_target, sign: int = 1) -> "ConstantField":
        """Field perpendicular to the reach from ``p_start`` to ``p_target``.

        Parameters
        ----------
        force_N : float
            Magnitude F0 [N].
        p_start, p_target : array_like, shape (2,)
            Start and target hand positions [m]; must differ.
        sign : {1, -1}, default=1
            sigma: +1 pushes to the left of the reach direction (e rotated by +90
            degrees), -1 to the right.

        Returns
        -------
        ConstantField
            F = sign * force_N * e_perp.
        """
        if sign not in (1, -1):
            raise ValueError(f"sign must be +1 or -1, got {sign!r}")
        ps = as_float_array(p_start, "p_start", shape=(2,))
        pt = as_float_array(p_target, "p_target", shape=(2,))
        d = pt - ps
        norm = float(np.hypot(d[0], d[1]))
        if norm < 1e-9:
            raise ValueError("p_start and p_target must differ to define a reach direction")
        return cls(sign * check_real(force_N, "force_N"), _rotate90(d / norm))

    def force(self, p, v, t):
        """Unchecked NumPy form: ``force_N * direction`` [N] broadcast to (..., 2)."""
        shape = np.broadcast_shapes(p.shape, v.shape, np.shape(t) + (2,))
        return np.broadcast_to(self._vec, shape).copy()

    def casadi(self, p, v, t=0.0):
        """casadi form: the constant (2, 1) hand force [N] (``p``, ``v``, ``t`` unused)."""
        import casadi as ca

        return ca.DM(self._vec.reshape(2, 1))

    @property
    def is_null(self) -> bool:
        """True if ``force_N`` is 0 [N]."""
        return self.force_N == 0.0

    def config(self) -> dict:
        """``{"kind": "constant", "force_N": [N], "direction": unit 2-vector}``."""
        return {"kind": self.kind, "force_N": self.force_N,
                "direction": [float(x) for x in self.direction]}


class CurlField(Field):
    """Viscous hand-space field F = scale * B v.

    Parameters
    ----------
    B : array_like, shape (2, 2), default=SHADMEHR_B
        Viscosity matrix [N s/m]. The default is Shadmehr & Mussa-Ivaldi's (1994)
        experiment-1 matrix ``[[-10.1, -11.2], [-11.2, 11.1]]``, which is symmetric,
        i.e. not a pure curl (the class keeps the customary name).
    scale : float, default=1.0
        Dimensionless multiplier of ``B``. The published matrix was imposed on human
        subjects and is strong for the soft Katayama-Kawato arm; 0.1-0.3 is a project
        suggestion for that arm, not from the papers.

    Notes
    -----
    In joint space the torque is ``tau = J^T (scale B) J qdot`` since v = J qdot.
    """

    kind = "curl"

    def __init__(self, B=SHADMEHR_B, scale=1.0):
        self.B = as_float_array(B, "B", shape=(2, 2)).copy()
        self.B.setflags(write=False)
        self.scale = check_real(scale, "scale")
        self._Bs = self.scale * self.B

    def force(self, p, v, t):
        """Unchecked NumPy form: ``scale * B v`` [N], shape (..., 2), for v (..., 2) [m/s]."""
        F = v @ self._Bs.T
        shape = np.broadcast_shapes(p.shape, F.shape, np.shape(t) + (2,))
        return np.broadcast_to(F, shape).copy() if F.shape != shape else F

    def casadi(self, p, v, t=0.0):
        """casadi form: ``scale * B v`` (2, 1) [N] for a (2, 1) hand velocity ``v`` [m/s]."""
        import casadi as ca

        return ca.mtimes(ca.DM(self._Bs), v)

    @property
    def is_null(self) -> bool:
        """True if ``scale`` is 0 or ``B`` is the zero matrix."""
        return self.scale == 0.0 or not np.any(self.B)

    def config(self) -> dict:
        """``{"kind": "curl", "B": 2x2 list [N s/m], "scale": float}``."""
        return {"kind": self.kind, "B": self.B.tolist(), "scale": self.scale}


class CustomField(Field):
    """A field from user functions.

    Parameters
    ----------
    fn : callable
        ``fn(p, v, t) -> F`` on NumPy arrays: ``p``, ``v`` (..., 2) [m], [m/s],
        ``t`` [s] (float or array broadcastable to ``p.shape[:-1]``), returning a hand
        force broadcastable to (..., 2) [N]. It must be vectorised over leading axes.
    casadi_fn : callable, optional
        The same map on casadi (2, 1) expressions (``t`` a float or casadi scalar),
        needed only for ``casadi_dynamics(dt, field=...)``.
    name : str, default="custom"
        Label used in :meth:`config`.

    Raises
    ------
    TypeError
        If ``fn`` or ``casadi_fn`` is not callable.

    Examples
    --------
    >>> f = CustomField(lambda p, v, t: -5.0 * v)  # isotropic damping
    >>> f([0.0, 0.5], [0.1, 0.0])
    array([-0.5, -0. ])
    """

    kind = "custom"

    def __init__(self, fn: Callable, casadi_fn: Callable | None = None, name: str = "custom"):
        if not callable(fn):
            raise TypeError(f"fn must be callable, got {type(fn).__name__}")
        if casadi_fn is not None and not callable(casadi_fn):
            raise TypeError(f"casadi_fn must be callable or None, got {type(casadi_fn).__name__}")
        self.fn = fn
        self.casadi_fn = casadi_fn
        self.name = str(name)

    def force(self, p, v, t):
        """Unchecked NumPy form: ``fn(p, v, t)`` [N] as (..., 2); ValueError if bad/non-finite."""
        shape = np.broadcast_shapes(p.shape, v.shape)
        F = np.asarray(self.fn(p, v, t), dtype=np.float64)
        try:
            F = np.broadcast_to(F, shape)
        except ValueError:
            raise ValueError(
                f"CustomField {self.name!r}: fn returned shape {F.shape}, expected {shape}"
            ) from None
        if not np.all(np.isfinite(F)):
            raise ValueError(f"CustomField {self.name!r}: fn returned non-finite force")
        return np.array(F)

    def casadi(self, p, v, t=0.0):
        """casadi form: ``casadi_fn(p, v, t)`` as (2, 1) [N]; ValueError without ``casadi_fn``."""
        if self.casadi_fn is None:
            raise ValueError(
                f"CustomField {self.name!r} has no casadi form; pass casadi_fn=... to use it "
                "in casadi_dynamics"
            )
        import casadi as ca

        F = self.casadi_fn(p, v, t)
        if not isinstance(F, (ca.SX, ca.MX, ca.DM)):
            F = ca.DM(np.asarray(F, dtype=np.float64).reshape(2, 1))
        if F.shape != (2, 1):
            F = ca.reshape(F, 2, 1)
        return F

    def config(self) -> dict:
        """``{"kind": "custom", "name": str}`` (the functions are not serialisable)."""
        return {"kind": self.kind, "name": self.name}


def as_field(field) -> Field:
    """Normalise a ``field=`` argument: None -> NoField, Field -> itself.

    Raises
    ------
    TypeError
        If ``field`` is neither None nor a :class:`Field` (wrap plain functions in
        :class:`CustomField`).
    """
    if field is None:
        return _NO_FIELD
    if isinstance(field, Field):
        return field
    raise TypeError(
        f"field must be None or an arm_models.Field (wrap functions in CustomField), "
        f"got {type(field).__name__}"
    )


_NO_FIELD = NoField()
