"""Two-rate learner: a consolidated slow model plus a fast model of its residual.

In iLQG-LD a single LWPR model that keeps learning along the repeatedly
executed reaching path improves its values there but degrades its Jacobian:
nearly identical path samples, once the babbling data are forgotten, make the
local PLS regressions fit ill-conditioned directions. :class:`TwoRateLearner`
separates the two roles, like the two-state model of motor adaptation
(Smith, Ghazizadeh & Shadmehr 2006):

- the *slow* model learns from motor babbling and is then consolidated
  (:meth:`TwoRateLearner.consolidate`): it no longer learns, so its broad,
  well-conditioned picture of the plant is kept;
- the *fast* model learns, with forgetting, the residual y - slow(z) of every
  executed sample (an external force field, model error). The residual is
  small and smooth, so a coarse model of it spoils no Jacobian.

The prediction is slow(z) + fast(z). Any pair of objects implementing
:class:`ilqg_ld.Learner` with equal ``n_in``/``n_out`` works; ``save``/``load``
take as the slow model an :class:`ilqg_ld.LWPR`, a
:class:`ilqg_ld.GaussianProcess` or a learner of the locally weighted family
(``LWR``, ``KNNRegressor``, ``RBFNetwork``, ``RFWR``, ``BayesianLWR``, ``CMAC``),
and as the fast model an LWPR or a family learner, optionally behind an
:class:`ilqg_ld.InputSubset` (every learner the studies build except the known
arm's ``PlantPrior``, which holds a plant).

File format of :meth:`TwoRateLearner.save` (version 3)
------------------------------------------------------
One ``.npz`` archive (``allow_pickle=False``), written atomically: member
``header`` is JSON ``{"format": "ilqg_ld.TwoRateLearner", "version": 3,
"learn_slow": bool, "slow": <part>, "fast": <part>}`` with a part
``{"kind": <kind>, "model": <header of the model's own format>}``, ``<kind>``
the model's learner kind (``ilqg_ld.learners.LEARNER_KINDS``: ``"lwpr"``,
``"gp"``, ``"lwr"``, ``"knn"``, ...), or ``"input_subset"`` with also
``indices``, ``n_in`` and ``inner`` (the kind of the model behind the subset).
The state arrays of the two models are members ``slow.<name>`` and
``fast.<name>`` with the names, shapes and dtypes of the models' own formats
(``ilqg_ld.learners._lwpr_io``, ``ilqg_ld.learners._gp``,
``ilqg_ld.learners._base``). Version 2 (parts ``lwpr``, ``gp`` and
``input_subset`` of an LWPR, without ``inner``) and version 1 (two LWPR models,
the parts being their headers) are still read.
"""
from __future__ import annotations

import os

import numpy as np

from .._deprecation import renamed_method
from ..validation import as_float_array

FORMAT = "ilqg_ld.TwoRateLearner"
VERSION = 3
_READS = (1, 2, 3)
_METHODS = ("update", "partial_fit", "predict", "predict_jacobian")


def _size(model, name):
    for attr in ("n_in", "n_out"):
        v = getattr(model, attr, None)
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise TypeError(f"{name} must have integer attributes n_in and n_out, got "
                            f"{attr}={v!r} on {type(model).__name__}")
    return int(model.n_in), int(model.n_out)


class TwoRateLearner:
    """Sum of a slow (babbled, then frozen) and a fast (residual) online regressor.

    Implements the :class:`ilqg_ld.Learner` protocol (see the module docstring).

    Parameters
    ----------
    slow : Learner
        Model of the plant learned during babbling (typically an
        :class:`ilqg_ld.LWPR` with ``ilqg_ld._learned.default_lwpr_options``).
    fast : Learner
        Model of the residual, learned after :meth:`consolidate` (typically an
        LWPR with ``ilqg_ld._learned.default_fast_lwpr_options``); must have the
        same ``n_in`` and ``n_out`` as ``slow`` and be a different object.
    learn_slow : bool, default=True
        Initial stage: True trains ``slow`` only (babbling), False trains
        ``fast`` only on the residual.

    Attributes
    ----------
    learn_slow : bool
        Which model :meth:`update`/:meth:`partial_fit` train (see above).
    n_in, n_out : int
        Input and output dimensions (those of ``slow``).

    Raises
    ------
    TypeError
        If ``slow`` or ``fast`` lacks a Learner method or integer ``n_in``/``n_out``.
    ValueError
        If their dimensions differ or they are the same object.
    """

    def __init__(self, slow, fast, *, learn_slow: bool = True):
        for name, model in (("slow", slow), ("fast", fast)):
            for meth in _METHODS:
                if not callable(getattr(model, meth, None)):
                    raise TypeError(f"{name} must implement {meth}() of ilqg_ld.Learner; got "
                                    f"{type(model).__name__}")
        if slow is fast:
            raise ValueError("fast must be a different model object than slow")
        dims_slow, dims_fast = _size(slow, "slow"), _size(fast, "fast")
        if dims_slow != dims_fast:
            raise ValueError(f"fast must have the (n_in, n_out) of slow, {dims_slow}, got "
                             f"{dims_fast}")
        if not isinstance(learn_slow, (bool, np.bool_)):
            raise TypeError(f"learn_slow must be a bool, got {type(learn_slow).__name__}")
        self._slow = slow
        self._fast = fast
        self.n_in, self.n_out = dims_slow
        self.learn_slow = bool(learn_slow)

    def __repr__(self):
        return (f"TwoRateLearner(slow={self._slow!r}, fast={self._fast!r}, "
                f"learn_slow={self.learn_slow})")

    # ------------------------------------------------------------------ parts
    @property
    def slow(self):
        """The slow (babbled, consolidated) model."""
        return self._slow

    @property
    def fast(self):
        """The fast model of the residual y - slow(z)."""
        return self._fast

    def consolidate(self):
        """End the babbling stage: from now on only the fast model learns.

        Returns
        -------
        TwoRateLearner
            ``self``.
        """
        self.learn_slow = False
        return self

    # --------------------------------------------------------------- learning
    def _check_XY(self, X, Y):
        X = self._query(X)
        Y = as_float_array(Y, "Y")
        if Y.ndim == 1 and self.n_out == 1:
            Y = Y[:, None]
        if Y.shape != (X.shape[0], self.n_out):
            raise ValueError(f"Y must have shape ({X.shape[0]}, {self.n_out}), got {Y.shape}")
        return X, Y

    def partial_fit(self, X, Y):
        """Learn a batch in row order: the slow model while ``learn_slow``, else the fast
        model on the residual ``Y - slow.predict(X)`` (computed before the fast update).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in)
            Inputs, raw units.
        Y : array_like, shape (n_samples, n_out)
            Targets, raw units.

        Returns
        -------
        TwoRateLearner
            ``self``.

        Raises
        ------
        ValueError, TypeError
            On bad shapes, types or non-finite values; both models are unchanged.
        """
        X, Y = self._check_XY(X, Y)
        if self.learn_slow:
            self._slow.partial_fit(X, Y)
        else:
            R = Y - np.asarray(self._slow.predict(X), dtype=np.float64).reshape(Y.shape)
            self._fast.partial_fit(X, R)
        return self

    def update(self, x, y):
        """Learn one sample (the model chosen by ``learn_slow``, as in :meth:`partial_fit`).

        Parameters
        ----------
        x : array_like, shape (n_in,)
            Input, raw units.
        y : array_like, shape (n_out,)
            Target, raw units.

        Returns
        -------
        ndarray, shape (n_out,)
            The training-time prediction of the whole model: the slow model's
            while ``learn_slow``, else slow(x) + the fast model's.

        Raises
        ------
        ValueError, TypeError
            On bad shapes, types or non-finite values; both models are unchanged.
        """
        x = as_float_array(x, "x", shape=(self.n_in,))
        y = as_float_array(y, "y")
        if y.ndim == 0 and self.n_out == 1:
            y = y.reshape(1)
        if y.shape != (self.n_out,):
            raise ValueError(f"y must have shape ({self.n_out},), got {y.shape}")
        if self.learn_slow:
            return np.asarray(self._slow.update(x, y), dtype=np.float64)
        ys = np.asarray(self._slow.predict(x[None, :]), dtype=np.float64).reshape(self.n_out)
        return ys + np.asarray(self._fast.update(x, y - ys), dtype=np.float64)

    # ------------------------------------------------------------- prediction
    def _fast_is_empty(self) -> bool:
        # an LWPR without receptive fields predicts exactly 0 (and confidence 1e20)
        n = self._fast.num_rfs
        n = n() if callable(n) else n
        return not np.any(np.asarray(n) > 0)

    def _query(self, X):
        X = as_float_array(X, "X", ndim=2)
        if X.shape[1] != self.n_in:
            raise ValueError(f"X must have shape (n_samples, {self.n_in}), got {X.shape}")
        return X

    def predict(self, X):
        """Predicted outputs slow(X) + fast(X).

        Parameters
        ----------
        X : array_like, shape (n, n_in)
            Query inputs, raw units.

        Returns
        -------
        ndarray, shape (n, n_out)
            Predictions, output units (the slow model's alone while the fast
            model has learned nothing).
        """
        X = self._query(X)
        Y = np.asarray(self._slow.predict(X), dtype=np.float64).reshape(-1, self.n_out)
        if self._fast_is_empty():
            return Y
        return Y + np.asarray(self._fast.predict(X), dtype=np.float64).reshape(Y.shape)

    def predict_jacobian(self, X):
        """Predictions and their input derivatives (sums of both models').

        Parameters
        ----------
        X : array_like, shape (n, n_in)
            Query inputs, raw units.

        Returns
        -------
        Y : ndarray, shape (n, n_out)
            Same values as :meth:`predict`.
        J : ndarray, shape (n, n_out, n_in)
            dY/dX, output units per input unit.
        """
        X = self._query(X)
        Ys, Js = self._slow.predict_jacobian(X)
        Y = np.asarray(Ys, dtype=np.float64).reshape(-1, self.n_out)
        J = np.asarray(Js, dtype=np.float64).reshape(-1, self.n_out, self.n_in)
        if self._fast_is_empty():
            return Y, J
        Yf, Jf = self._fast.predict_jacobian(X)
        return (Y + np.asarray(Yf, dtype=np.float64).reshape(Y.shape),
                J + np.asarray(Jf, dtype=np.float64).reshape(J.shape))

    def predict_conf(self, X, *, return_w_max=False):
        """Predictions with a one-sigma uncertainty sqrt(conf_slow^2 + conf_fast^2).

        The fast model's term counts only where it predicts something: where
        none of its receptive fields is active (or it has learned nothing) it
        predicts exactly 0 and LWPR's conf there (1e20 * norm_out, "no data")
        would hide the slow model's confidence, so it is taken as 0.

        Parameters
        ----------
        X : array_like, shape (n, n_in)
            Query inputs, raw units.
        return_w_max : bool, default=False
            Also return the slow model's largest receptive-field activation:
            coverage means coverage by the model of the plant (the fast model
            only covers the executed paths).

        Returns
        -------
        Y : ndarray, shape (n, n_out)
            Same values as :meth:`predict`.
        conf : ndarray, shape (n, n_out)
            One-sigma uncertainty, output units.
        w_max : ndarray, shape (n, n_out)
            Only if ``return_w_max``; in [0, 1].

        Raises
        ------
        TypeError
            If a model has no ``predict_conf`` (or, for ``return_w_max``, the
            slow model's does not report w_max).
        """
        X = self._query(X)
        for name, model in (("slow", self._slow), ("fast", self._fast)):
            if not callable(getattr(model, "predict_conf", None)):
                raise TypeError(f"the {name} model {type(model).__name__} has no predict_conf")
        if return_w_max:
            Ys, Cs, W = self._slow.predict_conf(X, return_w_max=True)
        else:
            Ys, Cs = self._slow.predict_conf(X)
        shape = (X.shape[0], self.n_out)
        Y = np.asarray(Ys, dtype=np.float64).reshape(shape)
        C = np.asarray(Cs, dtype=np.float64).reshape(shape)
        if not self._fast_is_empty():
            try:
                Yf, Cf, Wf = self._fast.predict_conf(X, return_w_max=True)
                Cf = np.where(np.asarray(Wf).reshape(shape) > 0.0,
                              np.asarray(Cf, dtype=np.float64).reshape(shape), 0.0)
            except TypeError:
                Yf, Cf = self._fast.predict_conf(X)
            Y = Y + np.asarray(Yf, dtype=np.float64).reshape(shape)
            C = np.hypot(C, np.asarray(Cf, dtype=np.float64).reshape(shape))
        if return_w_max:
            return Y, C, np.asarray(W, dtype=np.float64).reshape(shape)
        return Y, C

    def max_activation(self, X):
        """The slow model's largest receptive-field activation (w_max), see :meth:`predict_conf`.

        Parameters
        ----------
        X : array_like, shape (n, n_in)
            Query inputs, raw units.

        Returns
        -------
        ndarray, shape (n, n_out)
            In [0, 1]; values near 0 flag inputs far from the babbling data.
        """
        return self.predict_conf(X, return_w_max=True)[2]

    def kernel_view(self):
        """The compiled form of :meth:`predict`, composed from the two models' views.

        The :class:`ilqg_ld.Learner` hook (``ilqg_ld._kernel_view``):
        ``sum_view`` of both views, for two LWPR models on all inputs, or a GP
        and an LWPR (optionally behind an :class:`ilqg_ld.InputSubset`); any
        other pair has no compiled form. While the fast model has learned
        nothing it is left out, as in :meth:`predict`.

        Returns
        -------
        ilqg_ld._kernel_view.KernelView or None
            None if the sum has no compiled form (the adapter then steps in Python).
        """
        from .._kernel_view import kernel_view_of, sum_view

        return sum_view(kernel_view_of(self._slow), kernel_view_of(self._fast), self.n_in,
                        fast_empty=self._fast_is_empty())

    def config(self):
        """JSON-able description of both models and the stage.

        Returns
        -------
        dict
            ``{"kind": "two_rate", "slow": ..., "fast": ..., "learn_slow": bool}``
            with each model's own ``config()`` (``{"kind": <class name>}`` for a
            model without one).
        """
        def part(model):
            hook = getattr(model, "config", None)
            return hook() if callable(hook) else {"kind": type(model).__name__}

        return {"kind": "two_rate", "slow": part(self._slow), "fast": part(self._fast),
                "learn_slow": bool(self.learn_slow)}

    # ---------------------------------------------------------- introspection
    @property
    def num_rfs(self):
        """Receptive fields per output of both models together, ndarray of int, (n_out,)."""
        out = []
        for model in (self._slow, self._fast):
            n = model.num_rfs
            out.append(np.asarray(n() if callable(n) else n, dtype=np.int64).reshape(-1))
        return out[0] + out[1]

    def rf_centers(self, output=0):
        """Receptive-field centers of the slow model (see ``LWPR.rf_centers``).

        Parameters
        ----------
        output : int, default=0
            Output index in [0, n_out).

        Returns
        -------
        ndarray, shape (num_rfs_slow[output], n_in)
            Input units.
        """
        return self._slow.rf_centers(output)

    rf_centres = renamed_method("rf_centers", "rf_centres")

    def receptive_fields(self, output=0):
        """Receptive-field state of the slow model (see ``LWPR.receptive_fields``).

        Parameters
        ----------
        output : int, default=0
            Output index in [0, n_out).

        Returns
        -------
        dict of ndarray
        """
        return self._slow.receptive_fields(output)

    # --------------------------------------------------------------------- io
    def save(self, path):
        """Save both models and the stage in one file, atomically (format: module docstring).

        Parameters
        ----------
        path : str or os.PathLike
            Destination file (``.npz`` recommended); replaced atomically.

        Raises
        ------
        TypeError
            If ``slow`` is not an :class:`ilqg_ld.LWPR`, an
            :class:`ilqg_ld.GaussianProcess` or a family learner, or ``fast`` not an
            LWPR or a family learner (optionally behind an :class:`ilqg_ld.InputSubset`);
            nothing is written then.
        ValueError
            If a model's hyperparameters cannot be stored (nothing is written).
        """
        from ..io import write_npz

        header = {"format": FORMAT, "version": VERSION, "learn_slow": self.learn_slow}
        arrays = {}
        for name, model in (("slow", self._slow), ("fast", self._fast)):
            header[name], state = _part_members(name, model)
            arrays.update({f"{name}.{k}": v for k, v in state.items()})
        write_npz(path, header, arrays)

    @classmethod
    def load(cls, path):
        """Load a learner written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            File written by ``TwoRateLearner.save``.

        Returns
        -------
        TwoRateLearner

        Raises
        ------
        FileNotFoundError
            If there is no file at ``path``.
        ValueError
            If the file is corrupt, foreign, or of an unsupported version.
        """
        from ..io import check_format, read_npz

        path = os.fspath(path)
        what = "ilqg_ld TwoRateLearner"
        header, arrays = read_npz(path, what=what)
        check_format(path, header, FORMAT, _READS, what, "TwoRateLearner")
        learn_slow = header.get("learn_slow")
        if not isinstance(learn_slow, bool):
            raise ValueError(f"{path!r}: corrupt TwoRateLearner header (learn_slow "
                             f"{learn_slow!r}, expected true or false)")
        models = {}
        for name in ("slow", "fast"):
            sub = header.get(name)
            if not isinstance(sub, dict):
                raise ValueError(f"{path!r}: corrupt TwoRateLearner header (no {name} model)")
            if header["version"] == 1:  # two LWPR models, the parts being their headers
                sub = {"kind": "lwpr", "model": sub}
            state = {k[len(name) + 1:]: v for k, v in arrays.items()
                     if k.startswith(name + ".")}
            try:
                models[name] = _part_from_members(name, path, sub, state)
            except ValueError as exc:
                raise ValueError(f"{path!r}: {name} model of the TwoRateLearner: {exc}") \
                    from None
        try:
            return cls(models["slow"], models["fast"], learn_slow=learn_slow)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path!r}: inconsistent TwoRateLearner models ({exc})") from None


def _model_members(model, role):
    """(kind, header, state arrays) of a model a part can hold, or None."""
    from . import _lwpr_io
    from ._base import LearnerBase
    from ._gp import GaussianProcess
    from ._lwpr import LWPR
    from ._registry import LEARNER_KINDS, learner_class

    if isinstance(model, LWPR):
        return ("lwpr",) + _lwpr_io.members(model, what="TwoRateLearner")
    if role == "slow" and isinstance(model, GaussianProcess):
        return ("gp",) + model._members()
    if isinstance(model, LearnerBase) and model._KIND in LEARNER_KINDS and \
            learner_class(model._KIND) is type(model):  # a registered class, not a subclass
        return (model._KIND,) + model._members()
    return None


def _part_members(name, model):
    """(part header, state arrays) of the slow or fast model for :meth:`TwoRateLearner.save`."""
    from ._subset import InputSubset

    if name == "fast" and isinstance(model, InputSubset):
        got = _model_members(model.learner, "inner")
        if got is not None:
            kind, head, state = got
            return {"kind": "input_subset", "inner": kind, "indices": list(model.indices),
                    "n_in": model.n_in, "model": head}, state
    else:
        got = _model_members(model, name)
        if got is not None:
            kind, head, state = got
            return {"kind": kind, "model": head}, state
    wanted = ("an LWPR, a GaussianProcess or a learner of the family (LWR, KNNRegressor, "
              "RBFNetwork, RFWR, BayesianLWR, CMAC)" if name == "slow"
              else "an LWPR or a learner of the family, optionally behind an InputSubset")
    raise TypeError(f"save needs {wanted} as the {name} model; got {type(model).__name__}")


def _model_from_members(kind, role, path, head, state):
    """The model of one part's header and state arrays; ValueError if corrupt."""
    from . import _lwpr_io
    from ._base import LearnerBase
    from ._gp import GaussianProcess
    from ._lwpr import LWPR
    from ._registry import LEARNER_KINDS, learner_class

    family = [k for k in LEARNER_KINDS if k not in ("lwpr", "gp")]
    kinds = ["lwpr"] + (["gp"] if role == "slow" else []) + family
    if kind not in kinds or not isinstance(head, dict):
        what = kinds + (["input_subset"] if role == "fast" else [])
        raise ValueError(f"corrupt part header (kind {kind!r}, expected one of {what})")
    if kind == "lwpr":
        return _lwpr_io.from_members(LWPR, path, head, state)
    if kind == "gp":
        return GaussianProcess._from_members(path, head, state)
    cls = learner_class(kind)
    if not issubclass(cls, LearnerBase):  # pragma: no cover - the registry's family
        raise ValueError(f"corrupt part header (kind {kind!r} has no file format)")
    return cls._from_members(path, head, state)


def _part_from_members(name, path, part, state):
    """The slow or fast model of a part header and its state arrays; ValueError if corrupt."""
    from ._subset import InputSubset

    kind, head = part.get("kind"), part.get("model")
    if not (kind == "input_subset" and name == "fast"):
        return _model_from_members(kind, name, path, head, state)
    model = _model_from_members(part.get("inner", "lwpr"), "inner", path, head, state)
    try:
        return InputSubset(model, part["indices"], part["n_in"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"corrupt input subset ({exc})") from None
