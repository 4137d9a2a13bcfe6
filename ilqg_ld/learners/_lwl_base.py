"""Shared plumbing of the array-state learners (``RFWR``, ``BayesianLWR``, ``CMAC``).

Each of these learners keeps its hyper-parameters as plain attributes (set in
``__init__``, never validated there) and its learned state in one dict
``_state`` of NumPy arrays. This module gives them, in one place:

- ``get_params``/``set_params``/``__repr__`` from the ``__init__`` signature
  (scikit-learn conventions); structural parameters are locked once the model
  has learned;
- pickling and deep copies of the parameters plus the state dict;
- atomic, versioned ``save``/``load`` through :mod:`ilqg_ld.io`: an ``.npz``
  file with a JSON ``header`` (``format``, ``version``, ``params``) and one
  member per state array, read with ``allow_pickle=False``; the subclass checks
  the shapes of a loaded state (``_check_state``) so a corrupt file fails with a
  ``ValueError`` that names it;
- the boundary checks of samples and query batches (non-finite values are
  rejected before any state changes).
"""
from __future__ import annotations

import copy
import inspect
import json
import os

import numpy as np

from ..io import check_format, read_npz, write_npz
from ..validation import as_float_array

__all__ = []

# state members of a scalar kind are stored as 0-d arrays; these keys are JSON-encoded params
_ND = "ndarray"


def _encode(value):
    if isinstance(value, np.ndarray):
        return {_ND: value.tolist()}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return {_ND: np.asarray(value).tolist()}
    return value


def _decode(value):
    if isinstance(value, dict) and set(value) == {_ND}:
        return np.asarray(value[_ND], dtype=np.float64)
    return value


class ArrayStateLearner:
    """Base class: parameters, state dict, pickle, save/load and input checks.

    Subclasses define ``_FORMAT`` (file format name), ``_VERSION``, ``_KIND``
    (``config()["kind"]``), ``_STRUCTURAL`` (parameters locked after learning),
    ``_STATE_KEYS`` (the arrays of a learned state) and ``_check_state(state)``
    (raise ``ValueError`` on an inconsistent loaded state).
    """

    _FORMAT = ""
    _VERSION = 1
    _KIND = ""
    _STRUCTURAL: tuple = ()
    _STATE_KEYS: tuple = ()

    # ------------------------------------------------------------------ params
    @classmethod
    def _param_names(cls):
        sig = inspect.signature(cls.__init__)
        return [p for p in sig.parameters if p != "self"]

    def __setattr__(self, name, value):
        # any change of a hyperparameter drops the validated copy and derived caches
        if not name.startswith("_"):
            self.__dict__.pop("_packed", None)
            self.__dict__.pop("_cache", None)
        object.__setattr__(self, name, value)

    def get_params(self, deep=True):
        """Hyperparameters as a dict (scikit-learn convention).

        Parameters
        ----------
        deep : bool, default=True
            Ignored (no nested estimators); kept for scikit-learn compatibility.

        Returns
        -------
        dict
            Parameter name to value, exactly as stored.
        """
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params):
        """Set hyperparameters (validated at the next learning or prediction call).

        Structural parameters (listed in the class notes) are fixed once the
        model has learned: a different value raises ``ValueError`` naming the
        parameter and leaves the model unchanged. The whole call is checked
        before any parameter is set.

        Parameters
        ----------
        **params
            Constructor parameters by name.

        Returns
        -------
        self

        Raises
        ------
        TypeError
            On an unknown parameter name.
        ValueError
            On a change of a structural parameter of a model that has learned.
        """
        name = type(self).__name__
        valid = set(self._param_names())
        for key in params:
            if key not in valid:
                raise TypeError(f"Invalid parameter {key!r} for {name}; valid parameters "
                                f"are {sorted(valid)}")
        if self.__dict__.get("_state") is not None:
            for key, value in params.items():
                if key in self._STRUCTURAL and not _same(getattr(self, key), value):
                    raise ValueError(f"{key} is fixed once the model has learned (got "
                                     f"{value!r}); create a new {name}, or call reset() first")
        for key, value in params.items():
            setattr(self, key, value)
        return self

    def __repr__(self):
        defaults = {p.name: p.default for p in
                    inspect.signature(type(self).__init__).parameters.values()}
        names = self._param_names()
        parts = [repr(getattr(self, n)) for n in names[:2]]
        for name in names[2:]:
            if not _same(getattr(self, name), defaults[name]):
                parts.append(f"{name}={getattr(self, name)!r}")
        return f"{type(self).__name__}({', '.join(parts)})"

    def config(self):
        """JSON-able description ``{"kind": ..., "params": hyperparameters}``.

        Returns
        -------
        dict
            ``params`` is :meth:`get_params` without ``n_in``/``n_out``, arrays as lists.
        """
        params = {}
        for key, value in self.get_params().items():
            if key in ("n_in", "n_out"):
                continue
            params[key] = value.tolist() if isinstance(value, np.ndarray) else value
        return {"kind": self._KIND, "params": params}

    def reset(self):
        """Forget everything learned (keep the hyperparameters).

        Returns
        -------
        self
        """
        for key in ("_state", "_packed", "_cache"):
            self.__dict__.pop(key, None)
        return self

    def _fitted(self):
        st = self.__dict__.get("_state")
        if st is None:
            raise AttributeError(f"this {type(self).__name__} model has not learned anything "
                                 f"yet; call update, partial_fit or fit first")
        return st

    # ------------------------------------------------------------ input checks
    @staticmethod
    def _rows(X, n, name, what):
        """(B, n) float64 C-contiguous rows and whether a single 1-D row was given."""
        arr = as_float_array(X, name)
        single = arr.ndim == 1
        if single:
            arr = arr[None, :]
        if arr.ndim != 2:
            raise ValueError(f"{name} must have shape ({n},) or (n_samples, {n}), got "
                             f"{np.shape(X)}")
        if arr.shape[1] != n:
            raise ValueError(f"{name} has {arr.shape[1]} features, but {what} is expecting "
                             f"{n} features as input.")
        return np.ascontiguousarray(arr), single

    @staticmethod
    def _check_XY(X, Y, n, nout, what):
        X = as_float_array(X, "X", ndim=2)
        if X.shape[1] != n:
            raise ValueError(f"X has {X.shape[1]} features, but {what} is expecting {n} "
                             f"features as input.")
        Y = as_float_array(Y, "Y")
        if Y.ndim == 1 and nout == 1:
            Y = Y[:, None]
        if Y.ndim != 2 or Y.shape[1] != nout:
            raise ValueError(f"Y must have shape (n_samples, {nout}), got {Y.shape}")
        if Y.shape[0] != X.shape[0]:
            raise ValueError(f"X and Y must have the same number of rows, got {X.shape[0]} "
                             f"and {Y.shape[0]}")
        return np.ascontiguousarray(X), np.ascontiguousarray(Y)

    @staticmethod
    def _check_xy(x, y, n, nout):
        x = as_float_array(x, "x")
        if x.shape != (n,):
            raise ValueError(f"x must have shape ({n},), got {x.shape}")
        y = as_float_array(y, "y")
        if y.ndim == 0 and nout == 1:
            y = y[None]
        if y.shape != (nout,):
            raise ValueError(f"y must have shape ({nout},), got {y.shape}")
        return x[None, :], y[None, :]

    # ------------------------------------------------------- copy / pickle / io
    def __getstate__(self):
        state = {name: copy.deepcopy(getattr(self, name)) for name in self._param_names()}
        st = self.__dict__.get("_state")
        if st is not None:
            state["_state"] = {k: np.array(v, copy=True) for k, v in self._compact_state().items()}
        return state

    def __setstate__(self, state):
        state = dict(state)
        st = state.pop("_state", None)
        for key, value in state.items():
            setattr(self, key, value)
        if st is not None:
            object.__setattr__(self, "_state", self._expand_state(st))

    def _compact_state(self):
        """The learned state as saved (subclasses drop spare capacity here)."""
        return dict(self.__dict__["_state"])

    def _expand_state(self, st):
        """The inverse of :meth:`_compact_state` (writeable, C-contiguous arrays)."""
        return {k: np.array(v, copy=True, order="C") for k, v in st.items()}

    def _members(self):
        """(JSON-able header, dict of arrays) of the file format.

        Also the form in which a container (e.g. a ``TwoRateLearner``) can store this
        model as one of its parts; :meth:`_from_members` is the inverse.
        """
        params = {k: _encode(v) for k, v in self.get_params().items()}
        header = {"format": self._FORMAT, "version": self._VERSION, "params": params}
        st = self.__dict__.get("_state")
        arrays = {} if st is None else self._compact_state()
        header["learned"] = st is not None
        try:
            json.dumps(header, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"cannot save {type(self).__name__}: a hyperparameter is not "
                             f"serialisable ({exc})") from None
        return header, arrays

    @classmethod
    def _from_members(cls, path, header, arrays):
        """The model of a header and arrays from :meth:`_members`; ValueError naming ``path``."""
        what = f"{cls.__name__} model"
        check_format(path, header, cls._FORMAT, cls._VERSION, what, cls.__name__)
        try:
            model = cls(**{k: _decode(v) for k, v in header["params"].items()})
            model._validated()
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ValueError(f"{path!r}: invalid {cls.__name__} parameters in header "
                             f"({exc})") from None
        if not header.get("learned", False):
            return model
        missing = [k for k in cls._STATE_KEYS if k not in arrays]
        if missing:
            raise ValueError(f"{path!r}: {cls.__name__} state is incomplete (missing {missing})")
        st = {k: arrays[k] for k in cls._STATE_KEYS}
        try:
            model._check_state(st)
        except ValueError as exc:
            raise ValueError(f"{path!r}: corrupt {cls.__name__} state ({exc})") from None
        object.__setattr__(model, "_state", model._expand_state(st))
        return model

    def save(self, path):
        """Save hyperparameters and learned state atomically.

        The file is an ``.npz`` archive with a JSON ``header`` member
        (``format``, ``version``, ``params``, ``learned``) and one member per state
        array; it is written to a temporary file in the destination folder and moved
        into place (:func:`ilqg_ld.io.write_npz`).

        Parameters
        ----------
        path : str or os.PathLike
            Destination file (``.npz`` recommended); replaced atomically.

        Raises
        ------
        ValueError
            If a hyperparameter cannot be stored as JSON (nothing is written).
        """
        header, arrays = self._members()
        write_npz(path, header, arrays)

    @classmethod
    def load(cls, path):
        """Load a model written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        model
            A model that predicts and keeps learning exactly as the saved one.

        Raises
        ------
        FileNotFoundError
            If there is no file at ``path``.
        ValueError
            If the file is corrupt, foreign, or of an unsupported version.
        """
        path = os.fspath(path)
        header, arrays = read_npz(path, f"{cls.__name__} model")
        return cls._from_members(path, header, arrays)

    def _check_state(self, st):  # pragma: no cover - every subclass overrides it
        raise NotImplementedError

    def _validated(self):  # pragma: no cover - every subclass overrides it
        raise NotImplementedError


def _same(a, b):
    try:
        a_arr, b_arr = np.asarray(a), np.asarray(b)
        if a_arr.dtype.kind in "fiub" and b_arr.dtype.kind in "fiub":
            return bool(np.array_equal(np.broadcast_to(a_arr, np.broadcast_shapes(
                a_arr.shape, b_arr.shape)), np.broadcast_to(b_arr, np.broadcast_shapes(
                    a_arr.shape, b_arr.shape))))
        return bool(a == b)
    except Exception:  # noqa: BLE001 - anything not comparable counts as different
        return False


def check_state_arrays(st, want):
    """Raise ValueError unless every ``st[key]`` has ``want[key] = (shape, kind)`` and is finite.

    ``kind`` is ``"f"`` (float64) or ``"i"`` (int64); shapes may contain ``None``
    for any length.
    """
    for key, (shape, kind) in want.items():
        arr = st[key]
        dtype = np.float64 if kind == "f" else np.int64
        ok = arr.dtype == dtype and arr.ndim == len(shape) and all(
            s is None or s == a for s, a in zip(shape, arr.shape))
        if not ok:
            raise ValueError(f"{key} has shape {arr.shape} and dtype {arr.dtype}, expected "
                             f"{shape} {np.dtype(dtype)}")
        if kind == "f" and not np.all(np.isfinite(arr)):
            raise ValueError(f"non-finite {key}")
