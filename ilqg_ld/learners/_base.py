"""Shared plumbing of the locally weighted learners: parameters, checks, persistence.

:class:`LearnerBase` gives a learner the scikit-learn conventions that
:class:`ilqg_ld.LWPR` follows, so that each learner's own file holds only its
algorithm:

- ``__init__`` only stores the hyperparameters (validated at the first call that
  learns or predicts); ``get_params``/``set_params`` introspect the signature;
  structural parameters (``_STRUCTURAL``) are fixed once the model has learned;
- ``_check_XY``/``_query`` validate data at the boundary (shapes, finiteness,
  feature counts) before any state changes;
- ``update(x, y)`` is ``partial_fit`` of one row;
- ``save``/``load`` write an atomic, versioned ``.npz`` file through
  :mod:`ilqg_ld.io` (header: format, version, params; members: the learned
  arrays of ``_ARRAYS`` and scalars of ``_SCALARS``);
- ``config()`` is ``{"kind": _KIND, "params": ...}``.

A subclass sets ``_KIND``, ``_FORMAT``, ``_VERSION``, ``_STRUCTURAL``,
``_ARRAYS`` (names of learned ndarray attributes, saved and restored),
``_SCALARS`` (names of learned JSON-able attributes) and implements
``_is_fitted()``, ``_after_load()`` (rebuild caches such as a k-d tree).
"""
from __future__ import annotations

import inspect

import numpy as np

from ..validation import as_float_array, check_int


def jsonable(value):
    """``value`` with ndarrays (and NumPy scalars) turned into lists/Python numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value


class LearnerBase:
    """Base of the memory-based and basis-function learners (see module notes)."""

    _KIND = ""
    _FORMAT = ""
    _VERSION = 1
    _STRUCTURAL: tuple = ("n_in", "n_out")
    _ARRAYS: tuple = ()
    _SCALARS: tuple = ()

    # ------------------------------------------------------------------ params
    @classmethod
    def _param_names(cls):
        return [p for p in inspect.signature(cls.__init__).parameters if p != "self"]

    def get_params(self, deep=True):
        """Hyperparameters as a dict (scikit-learn convention).

        Parameters
        ----------
        deep : bool, default=True
            Ignored (no nested estimators).

        Returns
        -------
        dict
            Parameter name to value, exactly as stored.
        """
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params):
        """Set hyperparameters (validated at the next learning or prediction call).

        Structural parameters cannot change once the model has learned (a different
        value raises ``ValueError`` naming it; use a new model). The whole call is
        checked before any parameter is set.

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
                raise TypeError(f"Invalid parameter {key!r} for {name}; valid parameters are "
                                f"{sorted(valid)}")
        if self._is_fitted():
            for key, value in params.items():
                if key in self._STRUCTURAL and not _same(getattr(self, key), value):
                    raise ValueError(f"{key} is fixed once the {name} has learned (got "
                                     f"{value!r}); create a new model")
        for key, value in params.items():
            setattr(self, key, value)
        self._params_changed(set(params))
        return self

    def _params_changed(self, names):
        """Hook: drop caches that depend on the hyperparameters ``names`` just set."""

    def __repr__(self):
        defaults = {p.name: p.default for p in
                    inspect.signature(type(self).__init__).parameters.values()}
        parts = [repr(self.n_in), repr(self.n_out)]
        for key in self._param_names()[2:]:
            if not _same(getattr(self, key), defaults[key]):
                parts.append(f"{key}={getattr(self, key)!r}")
        return f"{type(self).__name__}({', '.join(parts)})"

    def _is_fitted(self) -> bool:  # pragma: no cover - every subclass overrides
        raise NotImplementedError

    def _dims(self):
        return check_int(self.n_in, "n_in", low=1), check_int(self.n_out, "n_out", low=1)

    # -------------------------------------------------------------- validation
    def _check_XY(self, X, Y):
        """(X (n, n_in), Y (n, n_out)) as float arrays, or ValueError/TypeError naming them."""
        n_in, n_out = self._dims()
        name = type(self).__name__
        X = as_float_array(X, "X")
        if X.ndim != 2 or X.shape[1] != n_in:
            raise ValueError(f"X must have shape (n_samples, {n_in}) for this {name}, got "
                             f"{X.shape}")
        Y = as_float_array(Y, "Y")
        if Y.ndim == 1 and n_out == 1:
            Y = Y[:, None]
        if Y.ndim != 2 or Y.shape[1] != n_out:
            raise ValueError(f"Y must have shape (n_samples, {n_out}) for this {name}, got "
                             f"{Y.shape}")
        if Y.shape[0] != X.shape[0]:
            raise ValueError(f"X and Y must have the same number of rows, got {X.shape[0]} "
                             f"and {Y.shape[0]}")
        return np.ascontiguousarray(X), np.ascontiguousarray(Y)

    def _query(self, X):
        """(X (n, n_in) float array, single-row flag); ValueError before fitting."""
        n_in, _ = self._dims()
        name = type(self).__name__
        X = as_float_array(X, "X")
        single = X.ndim == 1
        X = np.atleast_2d(X)
        if X.ndim != 2 or X.shape[1] != n_in:
            raise ValueError(f"X must have shape (n_in,) or (n_samples, n_in) with n_in = "
                             f"{n_in} for this {name}, got {np.shape(X)}")
        if not self._is_fitted():
            raise ValueError(f"the {name} has not learned anything yet (call fit or "
                             f"partial_fit first)")
        return np.ascontiguousarray(X), single

    def update(self, x, y):
        """Learn one sample and return the prediction at x after learning it.

        Parameters
        ----------
        x : array_like, shape (n_in,)
            Input, raw units.
        y : array_like, shape (n_out,)
            Target, raw units.

        Returns
        -------
        ndarray, shape (n_out,)
        """
        self.partial_fit(np.reshape(as_float_array(x, "x"), (1, -1)),
                         np.reshape(as_float_array(y, "y"), (1, -1)))
        return self.predict(np.reshape(x, -1))

    def rf_centers(self, output=0):
        """Receptive-field centres for plots and results: none for a memory-based learner.

        Parameters
        ----------
        output : int, default=0
            Output index in [0, n_out).

        Returns
        -------
        ndarray, shape (0, n_in)
        """
        n_in, n_out = self._dims()
        check_int(output, "output", low=0, high=n_out - 1)
        return np.empty((0, n_in))

    # ------------------------------------------------------------ persistence
    def config(self):
        """JSON-able description: ``{"kind": ..., "params": hyperparameters}``.

        Returns
        -------
        dict
            ``params`` is :meth:`get_params` without ``n_in``/``n_out``, arrays as lists.
        """
        params = {k: jsonable(v) for k, v in self.get_params().items()
                  if k not in ("n_in", "n_out")}
        return {"kind": self._KIND, "params": params}

    def save(self, path):
        """Write settings and learned state to ``path`` (``.npz``), atomically.

        The file goes to a temporary file in the same folder and is then moved into
        place; it carries a format name and version that :meth:`load` checks.

        Parameters
        ----------
        path : str or os.PathLike
            Destination file; replaced atomically.
        """
        from ..io import write_npz

        header = {"format": self._FORMAT, "version": self._VERSION,
                  "params": {k: jsonable(v) for k, v in self.get_params().items()},
                  "fitted": bool(self._is_fitted())}
        arrays = {}
        if self._is_fitted():
            header["scalars"] = {k: jsonable(getattr(self, k)) for k in self._SCALARS}
            arrays = {k: np.asarray(getattr(self, k)) for k in self._ARRAYS}
        write_npz(path, header, arrays)

    @classmethod
    def load(cls, path):
        """A model written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike

        Returns
        -------
        model

        Raises
        ------
        FileNotFoundError
            If there is no file.
        ValueError
            If the file is corrupt, foreign, or of an unsupported version.
        """
        from ..io import check_format, read_npz

        what = f"{cls.__name__} model"
        header, arrays = read_npz(path, what)
        check_format(path, header, cls._FORMAT, cls._VERSION, what, cls.__name__)
        try:
            model = cls(**header["params"])
            if header["fitted"]:
                for key in cls._SCALARS:
                    setattr(model, key, header["scalars"][key])
                for key in cls._ARRAYS:
                    setattr(model, key, np.array(arrays[key]))
                model._after_load()
        except (KeyError, TypeError, IndexError) as exc:
            raise ValueError(f"{path!r} is not a complete {what} file: {exc!r}") from None
        return model

    def _after_load(self):
        """Hook: rebuild derived state (trees, caches) after :meth:`load`."""


def _same(a, b) -> bool:
    """Equal values (a scalar equals an array of that value, as for LWPR's ``norm_in``)."""
    try:
        return bool(np.all(np.asarray(a) == np.asarray(b)))
    except Exception:  # noqa: BLE001 - any comparison failure means "different"
        return False
