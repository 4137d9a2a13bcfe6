"""LWPR model state: the receptive-field store, hyperparameter normalisation, views.

The store is a dict of arrays (layout documented in ``_lwpr_kernels``) plus
``struct`` (the structural parameters it was built with) and ``all_diag``
(every RF so far has a diagonal metric). It grows by doubling.
"""
from __future__ import annotations

import numpy as np

from ..validation import as_float_array

_KERNELS = {"gaussian": 0, "bisquare": 1}
_MIN_CAP = 16


def _kernels():
    from . import _lwpr_kernels

    return _lwpr_kernels


def _vector(value, n, name):
    arr = as_float_array(value, name)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}")
    if np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 everywhere")
    return np.ascontiguousarray(arr)


def _metric(value, n):
    arr = as_float_array(value, "init_D")
    if arr.ndim == 0:
        arr = float(arr) * np.eye(n)
    elif arr.shape == (n,):
        arr = np.diag(arr)
    elif arr.shape != (n, n):
        raise ValueError(f"init_D must be a scalar or have shape ({n},) or ({n}, {n}), "
                         f"got {arr.shape}")
    if not np.array_equal(arr, arr.T):
        raise ValueError("init_D must be symmetric")
    return np.array(arr, dtype=np.float64)


def _alpha(value, n):
    arr = as_float_array(value, "init_alpha")
    if arr.ndim == 0:
        arr = np.full((n, n), float(arr))
    elif arr.shape == (n,):
        arr = np.diag(arr)
    elif arr.shape != (n, n):
        raise ValueError(f"init_alpha must be a scalar or have shape ({n},) or ({n}, {n}), "
                         f"got {arr.shape}")
    if np.any(arr < 0):
        raise ValueError("init_alpha must be >= 0 everywhere")
    return np.array(arr, dtype=np.float64)


def _new_state(n, nout, struct, cap=_MIN_CAP):
    K = _kernels()
    return {
        "F": np.zeros((nout, cap, K.N_MAT, n, n)),
        "V": np.zeros((nout, cap, K.N_VEC, n)),
        "Q": np.zeros((nout, cap, 2, n)),
        "S": np.zeros((nout, cap, K.N_SCAL)),
        "I": np.zeros((nout, cap, K.N_INT), dtype=np.int64),
        "cnt": np.zeros((nout, 3), dtype=np.int64),
        "mstat": np.zeros(1 + 2 * n),
        "struct": struct,
        "all_diag": True,
    }


def _grow(st):
    """Double the RF capacity of every output (contents kept)."""
    cap = st["F"].shape[1]
    new = max(_MIN_CAP, 2 * cap)
    for key in ("F", "V", "S", "I", "Q"):
        old = st[key]
        arr = np.zeros((old.shape[0], new) + old.shape[2:], dtype=old.dtype)
        arr[:, :cap] = old
        st[key] = arr


def _compact(st):
    """Copy of the state trimmed to the used capacity (for pickling/saving)."""
    used = max(int(st["cnt"][:, 0].max()), 1)
    out = dict(st)
    for key in ("F", "V", "S", "I", "Q"):
        out[key] = np.ascontiguousarray(st[key][:, :used])
    out["cnt"] = st["cnt"].copy()
    out["mstat"] = st["mstat"].copy()
    return out


def _norms(st):
    """(norm_in (n_in,), norm_out (n_out,)) the store was built with."""
    return (np.frombuffer(st["struct"][4], dtype=np.float64),
            np.frombuffer(st["struct"][5], dtype=np.float64))


def rf_centres(st, k):
    """Centres (num_rfs[k], n_in) of output ``k``'s receptive fields, in input units."""
    K = _kernels()
    norm_in, _ = _norms(st)
    return st["Q"][k, :st["cnt"][k, 0], K.QC] * norm_in


def receptive_field_arrays(st, k):
    """Copies of output ``k``'s receptive-field state (``LWPR.receptive_fields``)."""
    K = _kernels()
    m = st["cnt"][k, 0]
    F, V, S, I = st["F"][k, :m], st["V"][k, :m], st["S"][k, :m], st["I"][k, :m]
    n = F.shape[-1]
    norm_in, norm_out = _norms(st)
    slope = np.zeros((m, n))
    for i in range(m):
        # the prediction's R' rule: the last direction counts only once it has
        # seen more than 2 n_in (weighted) samples
        r = int(I[i, K.INREG])
        if V[i, K.VN, r - 1] <= 2.0 * n:
            r -= 1
        g = np.zeros(n)
        for j in range(r - 1, -1, -1):
            sbar = V[i, K.VBETA, j] - g @ F[i, K.FP, j]
            g = g + sbar * F[i, K.FU, j]
        slope[i] = g * norm_out[k] / norm_in
    return {
        "centre": st["Q"][k, :m, K.QC] * norm_in, "D": F[:, K.FD].copy(), "M": F[:, K.FM].copy(),
        "alpha": F[:, K.FALPHA].copy(), "mean_x": V[:, K.VMX].copy(),
        "beta0": S[:, K.SB0].copy(), "beta": V[:, K.VBETA].copy(),
        "U": F[:, K.FU].copy(), "P": F[:, K.FP].copy(),
        "n_reg": I[:, K.INREG].copy(), "n_data": V[:, K.VN, 0].copy(),
        "trustworthy": I[:, K.ITRUST].astype(bool), "w": S[:, K.SW].copy(),
        "slope": slope,
    }
