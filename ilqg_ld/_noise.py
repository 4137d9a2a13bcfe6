"""Noise models for generalised iLQG (Todorov & Li 2005).

The plant is ``dx = f(x, u) dt + F(x, u) dω`` with p noise channels (columns of F). The
solver only needs the *scaled, linearised* channels along a trajectory,

    δx_{t+1} = A δx_t + B δu_t + Σ_i (c_i + C_i δu_t + D_i δx_t) ε_{t,i},

with ``c_i = s F^[i]``, ``C_i = s ∂F^[i]/∂u``, ``D_i = s ∂F^[i]/∂x`` and the scale
``s = sqrt(dt)`` (``scaling="brownian"``, Euler–Maruyama) or ``s = dt`` (``"per_step"``: each
held command is perturbed once per step).
"""
from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from .validation import as_float_array, check_choice, check_real

__all__ = ["NoiseModel"]


class NoiseModel:
    """Control- (and optionally state-) dependent noise for the iLQG backward pass.

    All given parts are stacked into one set of channels; ``F`` is expressed in
    continuous-time units (state units per second per unit noise), the scale ``s`` is applied
    by the model.

    Parameters
    ----------
    dt : float
        Time step [s] of the discrete dynamics. Must be > 0.
    multiplicative : array_like, shape (p, n_x, n_u), optional
        Matrices C_i of control-multiplicative channels ``F^[i](x, u) = C_i u``.
    additive : array_like, shape (n_x, q), optional
        Constant channels (columns of F independent of x and u).
    state : array_like, shape (r, n_x, n_x), optional
        Matrices D_j of state-multiplicative channels ``F^[j](x, u) = D_j x``.
    linearized : callable, optional
        ``linearized(X, U, A, B) -> (c, C, D)`` for arbitrary channels, with ``X`` shape
        (T, n_x) (states x_0..x_{T-1}), ``U`` (T, n_u), the discrete Jacobians ``A``
        (T, n_x, n_x), ``B`` (T, n_x, n_u) and returning *unscaled* ``c`` (T, p, n_x) = F^[i],
        ``C`` (T, p, n_x, n_u) = ∂F^[i]/∂u and ``D`` (T, p, n_x, n_x) = ∂F^[i]/∂x (``D`` may
        be ``None``). See :meth:`motor` for an example that uses ``B``.
    scaling : {"brownian", "per_step"}, default="brownian"
        Noise scale per step: ``sqrt(dt)`` or ``dt``.
    description : str, optional
        Human-readable label kept in :meth:`describe` (e.g. the noise level used).

    Notes
    -----
    The line-search surrogate (a project choice) evaluates the channels on candidate rollouts
    through this first-order model, ``c_i(x̂, û) ≈ c_i + C_i δu + D_i δx``, which is exact
    for the matrix forms above and consistent to second order in the expected cost otherwise.
    """

    def __init__(self, dt, *, multiplicative=None, additive=None, state=None,
                 linearized: Optional[Callable] = None, scaling: str = "brownian",
                 description: Optional[str] = None):
        self.dt = check_real(dt, "dt", low=0.0, low_open=True)
        self.scaling = check_choice(scaling, "scaling", {"brownian", "per_step"})
        self.multiplicative = None if multiplicative is None else as_float_array(
            multiplicative, "multiplicative", ndim=3)
        self.additive = None if additive is None else as_float_array(additive, "additive", ndim=2)
        self.state = None if state is None else as_float_array(state, "state", ndim=3)
        if self.state is not None and self.state.shape[1] != self.state.shape[2]:
            raise ValueError(f"state must have shape (r, n_x, n_x), got {self.state.shape}")
        if linearized is not None and not callable(linearized):
            raise TypeError(f"linearized must be callable, got {type(linearized).__name__}")
        self.linearized = linearized
        if all(v is None for v in (self.multiplicative, self.additive, self.state, linearized)):
            raise ValueError("NoiseModel needs at least one of multiplicative, additive, state "
                             "or linearized")
        self.description = description

    @property
    def scale(self) -> float:
        """Per-step noise scale s: sqrt(dt) (brownian) or dt (per_step)."""
        return float(np.sqrt(self.dt)) if self.scaling == "brownian" else self.dt

    @classmethod
    def motor(cls, sigma, dt, *, scaling: str = "brownian") -> "NoiseModel":
        """Motor noise proportional to the command, ``u_eff = u ⊙ (1 + σ ε)`` (a project choice).

        With the continuous control Jacobian estimated as ``f_u ≈ B / dt`` from the discrete
        ``B`` along the trajectory, channel i is ``F^[i] = σ_i u_i b_i`` (``b_i`` = column i of
        ``f_u``), so ``c_i = s σ_i ū_i b_i`` and ``C_i = s σ_i b_i e_iᵀ``. The ``ū_i ∂b_i/∂u``
        term is dropped (first derivatives only, a project choice for learned models);
        it is exact for control-affine dynamics. With ``scaling="per_step"`` the command is
        perturbed once per step: ``x_{t+1} = Φ(x_t, u_t ⊙ (1 + σ ε_t))`` to first order.

        Parameters
        ----------
        sigma : float or array_like, shape (n_u,)
            Relative noise magnitude per control (dimensionless). Must be >= 0.
        dt : float
            Time step [s]. Must be > 0.
        scaling : {"brownian", "per_step"}, default="brownian"
        """
        sig = as_float_array(sigma, "sigma")
        if sig.ndim > 1 or np.any(sig < 0):
            raise ValueError(f"sigma must be a non-negative scalar or 1-D array, got {sig}")
        dt_ = check_real(dt, "dt", low=0.0, low_open=True)

        def linearized(X, U, A, B):
            s = np.broadcast_to(sig, (U.shape[1],))
            b = B / dt_                                      # (T, n_x, n_u)
            # channel i: c = σ_i u_i b_i, C = σ_i b_i e_iᵀ
            c = np.transpose(b * (s * U)[:, None, :], (0, 2, 1))          # (T, n_u, n_x)
            eye = np.eye(U.shape[1])
            C = (b.transpose(0, 2, 1)[:, :, :, None] * (s[:, None] * eye)[None, :, None, :])
            return c, C, None

        return cls(dt_, linearized=linearized, scaling=scaling,
                   description=f"motor noise proportional to the command, sigma={sig.tolist()}, "
                               "d b_i/du term dropped")

    def linearize(self, X, U, A, B):
        """Scaled noise channels along a trajectory.

        Parameters
        ----------
        X : ndarray, shape (T, n_x)
            States x_0..x_{T-1}.
        U : ndarray, shape (T, n_u)
        A : ndarray, shape (T, n_x, n_x)
        B : ndarray, shape (T, n_x, n_u)

        Returns
        -------
        c : ndarray, shape (T, p, n_x)
        C : ndarray, shape (T, p, n_x, n_u)
        D : ndarray, shape (T, p, n_x, n_x)
        """
        T, n_x = X.shape
        n_u = U.shape[1]
        cs, Cs, Ds = [], [], []
        if self.multiplicative is not None:
            M = self.multiplicative
            if M.shape[1:] != (n_x, n_u):
                raise ValueError(f"multiplicative must have shape (p, {n_x}, {n_u}), got {M.shape}")
            cs.append(np.einsum("pij,tj->tpi", M, U))
            Cs.append(np.broadcast_to(M, (T,) + M.shape))
            Ds.append(np.zeros((T, M.shape[0], n_x, n_x)))
        if self.additive is not None:
            G = self.additive
            if G.shape[0] != n_x:
                raise ValueError(f"additive must have shape ({n_x}, q), got {G.shape}")
            q = G.shape[1]
            cs.append(np.broadcast_to(G.T, (T, q, n_x)))
            Cs.append(np.zeros((T, q, n_x, n_u)))
            Ds.append(np.zeros((T, q, n_x, n_x)))
        if self.state is not None:
            S = self.state
            if S.shape[1] != n_x:
                raise ValueError(f"state must have shape (r, {n_x}, {n_x}), got {S.shape}")
            cs.append(np.einsum("pij,tj->tpi", S, X))
            Cs.append(np.zeros((T, S.shape[0], n_x, n_u)))
            Ds.append(np.broadcast_to(S, (T,) + S.shape))
        if self.linearized is not None:
            c, C, D = self.linearized(X, U, A, B)
            c = np.asarray(c, dtype=np.float64)
            C = np.asarray(C, dtype=np.float64)
            if c.ndim != 3 or c.shape[0] != T or c.shape[2] != n_x:
                raise ValueError(f"noise linearized() must return c of shape ({T}, p, {n_x}), "
                                 f"got {c.shape}")
            p = c.shape[1]
            if C.shape != (T, p, n_x, n_u):
                raise ValueError(f"noise linearized() must return C of shape {(T, p, n_x, n_u)}, "
                                 f"got {C.shape}")
            D = np.zeros((T, p, n_x, n_x)) if D is None else np.asarray(D, dtype=np.float64)
            if D.shape != (T, p, n_x, n_x):
                raise ValueError(f"noise linearized() must return D of shape {(T, p, n_x, n_x)}, "
                                 f"got {D.shape}")
            cs.append(c)
            Cs.append(C)
            Ds.append(D)
        s = self.scale
        c = np.ascontiguousarray(np.concatenate(cs, axis=1) * s)
        C = np.ascontiguousarray(np.concatenate(Cs, axis=1) * s)
        D = np.ascontiguousarray(np.concatenate(Ds, axis=1) * s)
        return c, C, D

    def describe(self) -> dict:
        """Settings as a plain dict (reported in ``Result.metadata``)."""
        return {
            "dt": self.dt,
            "scaling": self.scaling,
            "multiplicative_channels": 0 if self.multiplicative is None else self.multiplicative.shape[0],
            "additive_channels": 0 if self.additive is None else self.additive.shape[1],
            "state_channels": 0 if self.state is None else self.state.shape[0],
            "linearized": self.linearized is not None,
            "description": self.description,
        }

    def __repr__(self) -> str:
        d = self.describe()
        return (f"NoiseModel(dt={self.dt}, scaling={self.scaling!r}, "
                f"multiplicative={d['multiplicative_channels']}, additive={d['additive_channels']}, "
                f"state={d['state_channels']}, linearized={d['linearized']})")
