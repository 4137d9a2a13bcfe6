"""Portable, versioned save/load of ``LWPR`` models.

File format (version 1)
-----------------------
A NumPy ``.npz`` archive (zip of ``.npy`` arrays, little-endian, read with
``allow_pickle=False`` so a file can never execute code) with these members:

==========  ================================  ======================================
member      shape / dtype                     content
==========  ================================  ======================================
``header``  () unicode                        JSON: ``{"format": "ilqg_ld.LWPR",
                                              "version": 1, "params": {...},
                                              "n_in", "n_out", "kernel", "diag_only",
                                              "all_diag"}``; params are the
                                              constructor arguments (arrays as
                                              ``{"ndarray": nested lists}``)
``F``       (n_out, K, 9, n_in, n_in) f8      per-RF matrices (see ``_lwpr_kernels``)
``V``       (n_out, K, 12, n_in) f8           per-RF vectors
``S``       (n_out, K, 7) f8                  per-RF scalars
``I``       (n_out, K, 2) i8                  per-RF n_reg, trustworthy
``Q``       (n_out, K, 2, n_in) f8            per-RF centre and diag(D)
``cnt``     (n_out, 3) i8                     RFs, pruned, refused adds per output
``mstat``   (1 + 2 n_in,) f8                  n_data, mean and variance of raw inputs
``norm_in`` (n_in,) f8, ``norm_out`` (n_out,) f8  normalisations used by the state
==========  ================================  ======================================

K is the number of stored RF slots (>= max num_rfs). Floats are stored
exactly, so a loaded model predicts and keeps learning bit-identically. A
model that has not learned yet is saved with ``header`` only. Writes go to a
temporary file in the destination folder, then ``os.replace`` (atomic).
"""
from __future__ import annotations

import json
import os

import numpy as np

from ..io import check_format, read_npz, write_npz

FORMAT = "ilqg_ld.LWPR"
VERSION = 1
_ARRAYS = ("F", "V", "S", "I", "Q", "cnt", "mstat", "norm_in", "norm_out")


def _encode(value):
    if isinstance(value, np.ndarray):
        return {"ndarray": value.tolist()}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return {"ndarray": np.asarray(value).tolist()}
    return value


def _decode(value):
    if isinstance(value, dict) and set(value) == {"ndarray"}:
        return np.asarray(value["ndarray"], dtype=np.float64)
    return value


def members(model, what="LWPR"):
    """Header dict and state arrays of ``model`` (the members of the format above).

    Shared with containers that store several models in one file
    (``ilqg_ld.learners._two_rate``); ``what`` names the model in error messages.
    """
    params = {k: _encode(v) for k, v in model.get_params().items()}
    header = {"format": FORMAT, "version": VERSION, "params": params}
    arrays = {}
    st = model.__dict__.get("_state")
    if st is not None:
        from ._lwpr_state import _compact

        st = _compact(st)
        n, nout, kernel, diag_only, nin_b, nout_b = st["struct"]
        header.update(n_in=n, n_out=nout, kernel=kernel, diag_only=diag_only,
                      all_diag=bool(st["all_diag"]))
        arrays = {k: st[k] for k in _ARRAYS[:7]}
        arrays["norm_in"] = np.frombuffer(nin_b, dtype=np.float64)
        arrays["norm_out"] = np.frombuffer(nout_b, dtype=np.float64)
    try:
        json.dumps(header, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"cannot save {what}: a hyperparameter is not serialisable ({exc})") \
            from None
    return header, arrays


def save(model, path):
    """Write ``model`` to ``path`` atomically (format above)."""
    header, arrays = members(model)
    write_npz(path, header, arrays)


def load(cls, path):
    """Read a model written by ``save``; raise ValueError on bad files."""
    path = os.fspath(path)
    header, arrays = read_npz(path, "LWPR model")
    return from_members(cls, path, header, {k: v for k, v in arrays.items() if k in _ARRAYS})


def from_members(cls, path, header, arrays):
    """Rebuild a model from a header and state arrays (as returned by :func:`members`);
    ``path`` is only used in error messages."""
    check_format(path, header, FORMAT, VERSION, "LWPR model", "LWPR")
    try:
        params = {k: _decode(v) for k, v in header["params"].items()}
        model = cls(**params)
    except (KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path!r}: invalid LWPR parameters in header ({exc})") from None
    if not arrays:
        return model
    missing = [k for k in _ARRAYS if k not in arrays]
    if missing:
        raise ValueError(f"{path!r}: LWPR state is incomplete (missing {missing})")
    _check_state(path, header, arrays)
    from ._lwpr_state import _KERNELS

    if header["kernel"] not in _KERNELS:
        raise ValueError(f"{path!r}: unknown kernel {header['kernel']!r}")
    st = {k: np.ascontiguousarray(arrays[k]) for k in _ARRAYS[:7]}
    st["struct"] = (int(header["n_in"]), int(header["n_out"]), header["kernel"],
                    bool(header["diag_only"]), arrays["norm_in"].astype(np.float64).tobytes(),
                    arrays["norm_out"].astype(np.float64).tobytes())
    st["all_diag"] = bool(header["all_diag"])
    object.__setattr__(model, "_state", st)
    try:
        model._pack()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path!r}: parameters inconsistent with the stored state ({exc})") \
            from None
    return model


def _check_state(path, header, a):
    from . import _lwpr_kernels as K

    try:
        n, nout = int(header["n_in"]), int(header["n_out"])
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{path!r}: header lacks n_in/n_out") from None
    cap = a["F"].shape[1] if a["F"].ndim == 5 else -1
    want = {"F": ((nout, cap, K.N_MAT, n, n), np.float64),
            "V": ((nout, cap, K.N_VEC, n), np.float64),
            "S": ((nout, cap, K.N_SCAL), np.float64),
            "I": ((nout, cap, K.N_INT), np.int64),
            "Q": ((nout, cap, 2, n), np.float64),
            "cnt": ((nout, 3), np.int64), "mstat": ((1 + 2 * n,), np.float64),
            "norm_in": ((n,), np.float64), "norm_out": ((nout,), np.float64)}
    for key, (shape, dtype) in want.items():
        arr = a[key]
        if arr.shape != shape or arr.dtype != dtype:
            raise ValueError(f"{path!r}: corrupt LWPR state, {key} has shape {arr.shape} "
                             f"and dtype {arr.dtype}, expected {shape} {np.dtype(dtype)}")
    cnt = a["cnt"]
    if np.any(cnt < 0) or np.any(cnt[:, 0] > cap):
        raise ValueError(f"{path!r}: corrupt LWPR state (RF counts {cnt[:, 0].tolist()} "
                         f"for {cap} slots)")
    for k in range(nout):
        m = cnt[k, 0]
        nreg = a["I"][k, :m, K.INREG]
        if np.any(nreg < 1) or np.any(nreg > n):
            raise ValueError(f"{path!r}: corrupt LWPR state (n_reg out of [1, {n}])")
        for key in ("F", "V", "S", "Q"):
            if not np.all(np.isfinite(a[key][k, :m])):
                raise ValueError(f"{path!r}: corrupt LWPR state (non-finite {key})")
