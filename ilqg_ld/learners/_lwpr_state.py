"""LWPR model state: the receptive-field store, hyperparameter normalisation, views.

The store is a dict of arrays (layout documented in ``_lwpr_kernels``) plus
``struct`` (the structural parameters it was built with) and ``all_diag``
(every RF so far has a diagonal metric). It grows by doubling.
"""
from __future__ import annotations

import numpy as np

from ..validation import as_float_array, check_choice, check_int, check_real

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


def validated_params(model):
    """Check every hyperparameter of an LWPR model; return a dict of derived arrays
    (``LWPR._validated``: the packed parameters, initial metric, normalisations)."""
    n = check_int(model.n_in, "n_in", low=1)
    nout = check_int(model.n_out, "n_out", low=1)
    for name in ("diag_only", "update_D", "meta"):
        if not isinstance(getattr(model, name), (bool, np.bool_)):
            raise TypeError(f"{name} must be a bool, got {type(getattr(model, name)).__name__}")
    if not isinstance(model.kernel, str):
        raise TypeError(f"kernel must be a str, got {type(model.kernel).__name__}")
    check_choice(model.kernel.lower(), "kernel", _KERNELS)
    meta_rate = check_real(model.meta_rate, "meta_rate", low=0.0, low_open=True)
    penalty = check_real(model.penalty, "penalty", low=0.0)
    w_gen = check_real(model.w_gen, "w_gen", low=0.0, high=1.0, low_open=True,
                       high_open=True)
    w_prune = check_real(model.w_prune, "w_prune", low=0.0, high=1.0, low_open=True)
    lam = [check_real(getattr(model, nm), nm, low=0.0, high=1.0, low_open=True)
           for nm in ("init_lambda", "final_lambda", "tau_lambda")]
    init_S2 = check_real(model.init_S2, "init_S2", low=0.0, low_open=True)
    add_thr = check_real(model.add_threshold, "add_threshold", low=0.0, low_open=True)
    clip = 0.0
    if model.robust_clip is not None:
        clip = check_real(model.robust_clip, "robust_clip", low=0.0, low_open=True)
    max_rfs = 0
    if model.max_rfs is not None:
        max_rfs = check_int(model.max_rfs, "max_rfs", low=1)

    norm_in = _vector(model.norm_in, n, "norm_in")
    norm_out = _vector(model.norm_out, nout, "norm_out")
    init_D = _metric(model.init_D, n)
    try:
        L = np.linalg.cholesky(init_D)
    except np.linalg.LinAlgError:
        raise ValueError("init_D must be symmetric positive definite") from None
    init_M = np.ascontiguousarray(L.T)  # upper triangular, D = M'M
    init_alpha = _alpha(model.init_alpha, n)
    diag_D = bool(model.diag_only) and np.count_nonzero(init_D - np.diag(np.diag(init_D))) == 0

    K = _kernels()
    par = np.zeros(K.N_PAR)
    par[K.P_INIT_LAMBDA], par[K.P_FINAL_LAMBDA], par[K.P_TAU_LAMBDA] = lam
    par[K.P_INIT_S2] = init_S2
    par[K.P_ADD_THR] = add_thr
    par[K.P_PENALTY] = penalty
    par[K.P_W_GEN] = w_gen
    par[K.P_W_PRUNE] = w_prune
    par[K.P_META_RATE] = meta_rate
    par[K.P_DIAG_ONLY] = float(bool(model.diag_only))
    par[K.P_UPDATE_D] = float(bool(model.update_D))
    par[K.P_META] = float(bool(model.meta))
    par[K.P_KERNEL] = _KERNELS[model.kernel.lower()]
    par[K.P_DIAG_D] = float(diag_D)
    par[K.P_CLIP] = clip
    par[K.P_MAX_RFS] = max_rfs
    init = np.ascontiguousarray(np.stack([init_D, init_M, init_alpha]))
    struct = (n, nout, model.kernel.lower(), bool(model.diag_only), norm_in.tobytes(),
              norm_out.tobytes())
    return {"n": n, "nout": nout, "par": par, "init": init, "norm_in": norm_in,
            "norm_out": norm_out, "struct": struct, "diag_D": diag_D}


_STRUCT_INDEX = {"n_in": 0, "n_out": 1, "kernel": 2, "diag_only": 3, "norm_in": 4,
                 "norm_out": 5}


def same_structure(struct, key, value):
    """Whether setting hyperparameter ``key`` to ``value`` keeps the learned
    store's structure ``struct`` (always true for a non-structural ``key``;
    false for a structural value that does not validate)."""
    idx = _STRUCT_INDEX.get(key)
    if idx is None:
        return True
    try:
        if key in ("n_in", "n_out"):
            new = check_int(value, key, low=1)
        elif key == "kernel":
            if not isinstance(value, str):
                return False
            new = value.lower()
        elif key == "diag_only":
            if not isinstance(value, (bool, np.bool_)):
                return False
            new = bool(value)
        else:
            size = struct[0] if key == "norm_in" else struct[1]
            new = _vector(value, size, key).astype(np.float64).tobytes()
    except (TypeError, ValueError):
        return False
    return new == struct[idx]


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


def rf_centers(st, k):
    """Centers (num_rfs[k], n_in) of output ``k``'s receptive fields, in input units."""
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
