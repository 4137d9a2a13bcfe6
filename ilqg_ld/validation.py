"""Boundary validation helpers shared by the whole package.

Messages name the argument, what was expected and what was received, e.g.
"X must have shape (51, 4), got (50, 4)". Values and shapes raise ValueError,
types raise TypeError. Inner loops skip these checks.
"""
from __future__ import annotations

import numbers

import numpy as np


def as_float_array(value, name: str, *, ndim: int | None = None, shape=None,
                   finite: bool = True) -> np.ndarray:
    """Convert ``value`` to a float64 array and check it.

    Parameters
    ----------
    value : array_like
        The user input.
    name : str
        Argument name used in error messages.
    ndim : int, optional
        Required number of dimensions.
    shape : tuple, optional
        Required shape; ``None`` entries match any length.
    finite : bool, default=True
        Reject NaN and infinite entries.

    Returns
    -------
    ndarray
        A float64 array (a copy only when conversion needs one).

    Raises
    ------
    TypeError
        If ``value`` is not numeric.
    ValueError
        On a wrong ndim/shape or non-finite entries.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-dimensional, got shape {arr.shape}")
    if shape is not None:
        ok = arr.ndim == len(shape) and all(
            s is None or s == a for s, a in zip(shape, arr.shape)
        )
        if not ok:
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise ValueError(f"{name} contains {bad} non-finite value(s) (NaN or inf)")
    return arr


def check_trailing_dim(arr: np.ndarray, dim: int, name: str) -> None:
    """Raise ValueError unless ``arr.shape[-1] == dim``."""
    if arr.ndim == 0 or arr.shape[-1] != dim:
        raise ValueError(f"trailing dimension of {name} must be {dim}, got shape {np.shape(arr)}")


def check_real(value, name: str, *, low=None, high=None, low_open=False,
               high_open=False) -> float:
    """Check a real scalar lies in a range and return it as float.

    Raises
    ------
    TypeError
        If ``value`` is not a real number.
    ValueError
        If it is non-finite or outside the range.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    v = float(value)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    if low is not None and (v < low or (low_open and v == low)):
        raise ValueError(f"{name} must be {'>' if low_open else '>='} {low}, got {v}")
    if high is not None and (v > high or (high_open and v == high)):
        raise ValueError(f"{name} must be {'<' if high_open else '<='} {high}, got {v}")
    return v


def check_int(value, name: str, *, low=None, high=None) -> int:
    """Check an integer scalar lies in [low, high] and return it as int."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    v = int(value)
    if low is not None and v < low:
        raise ValueError(f"{name} must be >= {low}, got {v}")
    if high is not None and v > high:
        raise ValueError(f"{name} must be <= {high}, got {v}")
    return v


def check_choice(value, name: str, choices) -> str:
    """Check ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {sorted(choices)}, got {value!r}")
    return value
