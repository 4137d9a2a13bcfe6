"""Behaviour shared by the frozen parameter dataclasses of the arm plants.

:class:`ParamsBase` (every plant's parameters) gives ``replace`` and the coercion
helpers of ``__post_init__``; :class:`AnalyticArmParams` (``KawatoParams``,
``TodorovLiParams``) adds named presets (``from_preset``) and the rigid body.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ilqg_ld.validation import as_float_array, check_real

from ._rigid_body import RigidBody2Link


class ParamsBase:
    """Mixin of a frozen parameter dataclass: ``replace`` and ``__post_init__`` helpers."""

    def replace(self, **changes):
        """A copy with some fields changed (the dataclass is frozen)."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------- __post_init__ coercion helpers
    def _set(self, name, value):
        object.__setattr__(self, name, value)  # the dataclass is frozen

    def _label(self, name) -> str:
        return f"{type(self).__name__}.{name}"

    def _coerce_reals(self, names, **limits):
        """Fields ``names`` as floats, checked by ``check_real(..., **limits)``."""
        for name in names:
            self._set(name, check_real(getattr(self, name), self._label(name), **limits))

    def _coerce_array(self, name, shape):
        """Field ``name`` as a float tuple of ``shape`` (nested for 2-D), finite."""
        arr = as_float_array(getattr(self, name), self._label(name), shape=shape)
        self._set(name, tuple(map(tuple, arr.tolist())) if arr.ndim == 2 else tuple(arr.tolist()))

    def _coerce_joint_limits(self):
        """``q_min``, ``q_max`` as (2,) tuples with q_min < q_max."""
        for name in ("q_min", "q_max"):
            self._coerce_array(name, (2,))
        if not np.all(np.asarray(self.q_min) < np.asarray(self.q_max)):
            raise ValueError(f"{self._label('q_min')} {self.q_min} must be < q_max {self.q_max}")


class AnalyticArmParams(ParamsBase):
    """:class:`ParamsBase` of an analytic arm: named presets and the rigid body.

    A subclass has the fields I1, I2, m2, l1, l2, s2 and B, lists its named presets
    in the class attribute ``_PRESETS`` (name -> field overrides; the default preset
    maps to ``{}``) and keeps one documented classmethod per preset that calls
    :meth:`from_preset`.
    """

    _PRESETS: dict = {}

    @classmethod
    def from_preset(cls, name: str, **overrides):
        """Build a preset by name, with some fields changed.

        Parameters
        ----------
        name : str
            A preset of the class: ``"kawato_howard"`` or ``"kawato_pyarm"`` for
            ``KawatoParams``, ``"todorov_li"`` or ``"li_thesis"`` for ``TodorovLiParams``.
        **overrides
            Fields that replace the preset's values.

        Raises
        ------
        ValueError
            If ``name`` is not a preset of the class (or an override is invalid).
        """
        if name not in cls._PRESETS:
            raise ValueError(f"preset must be one of {sorted(cls._PRESETS)}, got {name!r}")
        return cls(**{**cls._PRESETS[name], **overrides})

    def rigid_body(self) -> RigidBody2Link:
        """The shared rigid-body model with these inertias and lengths."""
        return RigidBody2Link(self.I1, self.I2, self.m2, self.l1, self.l2, self.s2, self.B)

    def _check_mass_matrix(self):
        # det M(q) = a1 a3 - a3^2 - a2^2 cos^2 q2 is smallest at cos^2 q2 = 1
        a1, a2, a3 = self.rigid_body().inertia_constants
        if a1 * a3 - a3 * a3 - a2 * a2 <= 0:
            raise ValueError(f"{type(self).__name__} inertias give a singular mass matrix "
                             "(need I1 + m2 l1^2 > m2^2 l1^2 s2^2 / I2)")
