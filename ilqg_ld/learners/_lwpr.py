"""LWPR: Locally Weighted Projection Regression, faithful to the LWPR C library v1.2.6.

Vijayakumar, D'Souza & Schaal, *Neural Computation* 17(12):2602-2634 (2005);
Klanke, Vijayakumar & Schaal, *JMLR* 9:623-626 (2008).  The per-sample update
follows the operation order of the official C library exactly
(``lwpr_update`` / ``lwpr_aux_update_one`` in ``src/lwpr.c`` and
``src/lwpr_aux.c``); the compiled kernels are in ``_lwpr_kernels.py`` and the
file format in ``_lwpr_io.py``.

Deliberate differences from the reference library
-------------------------------------------------
None of these changes the learned model or its predictions unless opted in.

1. **Input validation and a finite state.**  Non-finite or wrongly shaped
   samples raise ``ValueError``/``TypeError`` and leave the model bitwise
   unchanged (the C library silently creates NaN receptive fields).  So does a
   finite sample whose update would put an inf or NaN anywhere into the model
   (e.g. ``y = 1e300``; conservatively also one that would push a signed
   statistic beyond ~1e154): the kernels check what an update writes, and a
   refused call is rolled back to a checkpoint of the store plus a journal of
   the samples since (``_lwpr_guard``; about twice the store's memory).  The
   state of a model is therefore always finite.
2. **Slopes outside the RFs.**  ``predict``/``predict_jacobian`` never write the
   library's slope cache or any buffer inside the RFs.  ``predict_jacobian``
   and the compiled rollout compute every RF's local slope (reverse mode
   through the PLS recursion) into tables kept beside the RFs until the next
   learning call, ``reset`` or hyperparameter change, and evaluate
   beta0 + slope.(x - mean_x), i.e. the library's slope-cache path;
   ``predict``/``predict_conf`` project through the PLS directions as the
   library does.  The two agree to rounding.
3. **Diagonal distances.**  When every distance metric is diagonal
   (``diag_only`` with a diagonal ``init_D``), q = d'Dd uses only the diagonal.
   Only exact-zero products are dropped, so results are bit-identical.
4. **Opt-in robust mode** (``robust_clip=k``).  Each trustworthy RF keeps
   its own forgetting-weighted residual scale (weighted mean squared error of
   its *pre-update* prediction, accumulated from the clipped targets, so an
   outlier cannot inflate it).  Once that scale rests on >= 20 effective
   samples, the RF's (normalised) target is clipped to its pre-update
   prediction +- k scale; before that (e.g. for a model that learned without
   robust mode) the library's CV error sum_e_cv2 / sum_w of the last used
   direction serves as the scale when its error statistics are active
   (n_1 (1 - lambda_1) > 0.1).  RFs without an established scale get the target
   clipped around the model's pre-update prediction with the pooled scale of
   the established RFs, but only where such an RF is active above ``w_gen``
   (inside well-learned territory; new regions are learned unclipped).  Off
   (``None``) by default; the library's (unguarded) update is then unchanged.
5. **Opt-in cap on receptive fields** (``max_rfs``).  Policy: once an output
   has ``max_rfs`` RFs, a sample that would create a new RF is still used to
   update the existing RFs, but no RF is created (``n_refused_adds_``
   counts these events).  Pruning works as usual and frees room again.
6. **Far from the data.**  Behaviour is the library's: with ``cutoff=0`` the
   prediction is the weighted extrapolation of the nearest RFs and ``conf``
   grows with the distance; if no RF contributes (every activation <= cutoff,
   or underflow to 0), y = 0, J = 0 and conf = 1e20 * norm_out.  The largest
   activation ``w_max`` is returned by ``predict_conf(..., return_w_max=True)``
   so callers can tell "far from data" apart from a confident prediction.
   No NaN is produced for finite input: a confidence that would be non-finite
   (a degenerate RF with sum_w <= SSp) is reported as 1e20 * norm_out.
   Note that, as in the library, an RF's error statistics only start after
   n_1 (1 - lambda_1) > 0.1 (about 100 samples), so the confidence of a young
   model reflects only the spread of the RF predictions and can be far too
   small; check ``n_updates_`` and ``receptive_fields()["n_data"]``.
7. **Jacobian layout.**  ``J`` is C-ordered with shape (n, n_out, n_in)
   (the library stores each J column-major).
"""
from __future__ import annotations

import copy
import inspect
import logging
import numbers
import types

import numpy as np

from . import _lwpr_guard, _lwpr_state
from ._lwpr_state import _compact, _grow, _new_state
from .._deprecation import renamed_method, renamed_property
from ..validation import as_float_array, check_int, check_real

logger = logging.getLogger(__name__)

__all__ = ["LWPR"]

_KERNELS_MODULE = None
_PREDICT_MODULE = None
_F64 = np.dtype(np.float64)


def _kernel_array(arr):
    """C-contiguous, writeable float64 (the one array type the kernels are compiled for)."""
    if arr.flags.c_contiguous and arr.flags.writeable:
        return arr
    return np.array(arr, dtype=np.float64, order="C", copy=True)


def _k():
    # the compiled kernels import numba: load them on first use only, then keep
    # the module in a global (an import statement per call has a fixed cost)
    global _KERNELS_MODULE
    if _KERNELS_MODULE is None:
        from . import _lwpr_kernels

        _KERNELS_MODULE = _lwpr_kernels
    return _KERNELS_MODULE


def _kp():
    # as _k(): the prediction kernels, imported once
    global _PREDICT_MODULE
    if _PREDICT_MODULE is None:
        from . import _lwpr_predict

        _PREDICT_MODULE = _lwpr_predict
    return _PREDICT_MODULE


class LWPR:
    """Locally Weighted Projection Regression (online, incremental).

    One independent sub-model of receptive fields (RFs) per output dimension.
    Defaults are those of the LWPR C library v1.2.6 (``lwpr_init_model``).
    ``__init__`` only stores the hyperparameters; they are validated on the
    first call that learns or predicts.

    Parameters
    ----------
    n_in : int
        Number of input dimensions N. Must be >= 1.
    n_out : int
        Number of output dimensions. Must be >= 1.
    init_D : float or array_like, shape (n_in,) or (n_in, n_in), default=25.0
        Distance metric of new RFs in *normalised* input units: a scalar d
        (d I), a vector (diagonal) or a symmetric positive definite matrix.
        Larger values mean narrower RFs. With ``diag_only`` use a diagonal
        init_D: as in the library, off-diagonal entries then stay frozen while
        the diagonal adapts and D is no longer M'M (the C library's
        ``lwpr_aux_update_distance_metric`` recomputes only D_nn = M_nn^2).
    init_alpha : float or array_like, shape (n_in, n_in), default=50.0
        Learning rates of the metric's Cholesky factor M. A scalar fills every
        element (as in the library); a vector fills the diagonal only.
    norm_in : float or array_like, shape (n_in,), default=1.0
        Input normalisation (expected range of each input, in input units).
    norm_out : float or array_like, shape (n_out,), default=1.0
        Output normalisation, in output units.
    diag_only : bool, default=True
        Adapt only the diagonal of M.
    update_D : bool, default=True
        Adapt the distance metrics.
    meta : bool, default=False
        Meta-learning (incremental delta-bar-delta) of ``init_alpha``.
    meta_rate : float, default=250.0
        Meta learning rate. Must be > 0.
    penalty : float, default=1e-6
        Regulariser gamma of the metric cost (gamma / N) sum D_ij^2. Must be >= 0.
    w_gen : float, default=0.1
        A sample whose largest activation is <= w_gen creates an RF. In (0, 1).
    w_prune : float, default=1.0
        Prune when the second-largest activation exceeds w_prune. In (0, 1].
    init_lambda, final_lambda, tau_lambda : float, defaults 0.999, 0.99999, 0.9999
        Forgetting factor of a new direction, its asymptote and the annealing
        rate. Each in (0, 1].
    init_S2 : float, default=1e-10
        Initial SSs2 of a new PLS direction. Must be > 0.
    add_threshold : float, default=0.5
        CV-error ratio required to add a PLS direction. Must be > 0.
    kernel : {"gaussian", "bisquare"}, default="gaussian"
        Activation kernel w(q) with q = (x - c)' D (x - c) (normalised units).
    robust_clip : float or None, default=None
        Opt-in outlier guard (not in the reference): clip each RF's training
        target at ``robust_clip`` times its running CV RMS error around its
        own prediction. ``None`` keeps the reference behaviour. Must be > 0.
    max_rfs : int or None, default=None
        Opt-in cap on RFs per output (not in the reference); when reached, no
        RF is added (see module notes). ``None`` means no cap.

    Attributes
    ----------
    n_features_in_ : int
        Input dimension seen when learning started (= ``n_in``).
    n_updates_ : int
        Number of samples learned.
    num_rfs : ndarray of int, shape (n_out,)
        Number of receptive fields per output.
    n_pruned_, n_refused_adds_ : ndarray of int, shape (n_out,)
        RFs pruned, and RF creations refused because of ``max_rfs``.
    input_mean_, input_var_ : ndarray, shape (n_in,)
        Running mean and variance of the raw inputs (informational).

    Notes
    -----
    Algorithm: Vijayakumar, D'Souza & Schaal (2005), sections 2-3; operation
    order and constants of the LWPR C library v1.2.6 (``lwpr_aux_update_one``
    in ``src/lwpr_aux.c``). Module notes
    list every deliberate difference from the library.

    Examples
    --------
    >>> import numpy as np, ilqg_ld
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-1, 1, (500, 1)); Y = np.sin(3 * X)
    >>> model = ilqg_ld.LWPR(1, 1, init_D=20.0).fit(X, Y, n_epochs=5)
    >>> bool(abs(model.predict(np.array([0.3]))[0] - np.sin(0.9)) < 0.05)
    True
    """

    def __init__(self, n_in, n_out, *, init_D=25.0, init_alpha=50.0, norm_in=1.0,
                 norm_out=1.0, diag_only=True, update_D=True, meta=False, meta_rate=250.0,
                 penalty=1e-6, w_gen=0.1, w_prune=1.0, init_lambda=0.999,
                 final_lambda=0.99999, tau_lambda=0.9999, init_S2=1e-10,
                 add_threshold=0.5, kernel="gaussian", robust_clip=None, max_rfs=None):
        self.n_in = n_in
        self.n_out = n_out
        self.init_D = init_D
        self.init_alpha = init_alpha
        self.norm_in = norm_in
        self.norm_out = norm_out
        self.diag_only = diag_only
        self.update_D = update_D
        self.meta = meta
        self.meta_rate = meta_rate
        self.penalty = penalty
        self.w_gen = w_gen
        self.w_prune = w_prune
        self.init_lambda = init_lambda
        self.final_lambda = final_lambda
        self.tau_lambda = tau_lambda
        self.init_S2 = init_S2
        self.add_threshold = add_threshold
        self.kernel = kernel
        self.robust_clip = robust_clip
        self.max_rfs = max_rfs

    # ------------------------------------------------------------------ params
    @classmethod
    def _param_names(cls):
        sig = inspect.signature(cls.__init__)
        return [p for p in sig.parameters if p != "self"]

    def __setattr__(self, name, value):
        # any change of a hyperparameter invalidates the packed (validated) copy,
        # and the journal, whose replay assumes the hyperparameters it was learned with
        if not name.startswith("_"):
            self.__dict__.pop("_packed", None)
            self.__dict__.pop("_table_cache", None)
            self.__dict__.pop("_journal", None)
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
        """Set hyperparameters (validated at the next learning/prediction call).

        Structural parameters (``n_in``, ``n_out``, ``norm_in``, ``norm_out``,
        ``kernel``, ``diag_only``) are fixed once the model has learned: a
        different value is refused (``ValueError`` naming the parameter, the
        model unchanged); an equal one (e.g. ``norm_in=[1.0, 1.0]`` for
        ``1.0``) is accepted. Use a new model, or ``reset()`` first.
        The whole call is checked before any parameter is set; on a model that
        has learned, every resulting value is also validated at once (an
        invalid one is refused with the model unchanged, so a learned model
        can never be left unable to predict or to be saved).

        Parameters
        ----------
        **params
            Constructor parameters by name (see the class docstring for each
            one's meaning, shape and units).

        Returns
        -------
        LWPR
            ``self``.

        Raises
        ------
        TypeError
            On an unknown parameter name, or (model that has learned) a value of
            the wrong type.
        ValueError
            On a change of a structural parameter of a model that has learned,
            or an invalid value for it.
        """
        valid = set(self._param_names())
        for key in params:
            if key not in valid:
                raise TypeError(f"Invalid parameter {key!r} for LWPR; valid parameters "
                                f"are {sorted(valid)}")
        st = self.__dict__.get("_state")
        if st is not None:
            for key, value in params.items():
                if not _lwpr_state.same_structure(st["struct"], key, value):
                    raise ValueError(
                        f"{key} is fixed once the model has learned (got {value!r}); "
                        f"create a new LWPR model, or call reset() first")
            trial = types.SimpleNamespace(**{**self.get_params(), **params})
            _lwpr_state.validated_params(trial)
        for key, value in params.items():
            setattr(self, key, value)
        return self

    def __repr__(self):
        defaults = {p.name: p.default for p in
                    inspect.signature(type(self).__init__).parameters.values()}
        parts = [repr(self.n_in), repr(self.n_out)]
        for name in self._param_names()[2:]:
            val = getattr(self, name)
            try:
                same = bool(np.all(np.asarray(val == defaults[name])))
            except Exception:  # noqa: BLE001 - any comparison failure means "show it"
                same = False
            if not same:
                parts.append(f"{name}={val!r}")
        return f"LWPR({', '.join(parts)})"

    # -------------------------------------------------------------- validation
    def _validated(self):
        """Check every hyperparameter; return a dict of derived arrays."""
        return _lwpr_state.validated_params(self)

    def _pack(self):
        """Validated parameters bound to the (possibly new) learned state."""
        packed = self.__dict__.get("_packed")
        if packed is not None:
            return packed
        packed = self._validated()
        st = self.__dict__.get("_state")
        if st is None:
            st = _new_state(packed["n"], packed["nout"], packed["struct"])
            object.__setattr__(self, "_state", st)
        elif st["struct"] != packed["struct"]:
            raise ValueError(
                "n_in, n_out, norm_in, norm_out, kernel and diag_only cannot change after "
                "the model has learned; call fit() or reset() to start a new model")
        # the diagonal-distance shortcut holds only while every RF has a diagonal D
        if not packed["diag_D"]:
            st["all_diag"] = False
        packed["par"][_k().P_DIAG_D] = float(packed["diag_D"] and st["all_diag"])
        packed["ws"] = np.zeros((5 * packed["n"] + 12, packed["n"]))
        packed["wbuf"] = np.empty((3, st["F"].shape[1]))
        object.__setattr__(self, "_packed", packed)
        return packed

    def _require_state(self):
        p = self._pack()
        return p, self.__dict__["_state"]

    # ------------------------------------------------------------- learning
    def reset(self):
        """Forget everything learned (keep the hyperparameters).

        Returns
        -------
        LWPR
            ``self``.
        """
        for key in ("_state", "_packed", "_table_cache", "_journal"):
            self.__dict__.pop(key, None)
        return self

    def _journal_of(self, st):
        """The checkpoint and journal of the learned state (``_lwpr_guard``)."""
        jr = self.__dict__.get("_journal")
        if jr is None:
            jr = _lwpr_guard.new_journal(st)
            object.__setattr__(self, "_journal", jr)
        return jr

    def _refuse(self, st, jr, p, code, what, touched):
        """Undo a refused learning call and raise its ValueError. ``touched``: the call
        may have written the store (a NONFINITE update, or any row after the first of
        a batch), so it is rolled back to checkpoint + journal."""
        K = _KERNELS_MODULE
        if touched:
            _lwpr_guard.rollback(st, jr, p, K, _grow)
        if code == K.NONFINITE:
            cause = "makes the model state non-finite (overflow)"
        else:
            cause = "overflows once divided by norm_in / norm_out"
        raise ValueError(f"{what} {cause}: refused, the model is unchanged (inputs and "
                         f"targets must be finite and of moderate size in normalised units)")

    def update(self, x, y):
        """Learn one sample and return the training-time prediction.

        Parameters
        ----------
        x : array_like, shape (n_in,)
            Input, in input units.
        y : array_like, shape (n_out,) (or a scalar when n_out == 1)
            Target, in output units.

        Returns
        -------
        ndarray, shape (n_out,)
            The library's training prediction (weighted mean of the
            trustworthy updated RFs after their update; 0 if none), in output
            units.

        Raises
        ------
        ValueError
            If ``x`` or ``y`` has the wrong shape or non-finite entries, or if
            learning the sample would put an inf or NaN anywhere into the model
            (e.g. ``y = 1e300``): the model is left bitwise unchanged.
        TypeError
            If ``x`` or ``y`` is not numeric.
        """
        p = self.__dict__.get("_packed") or self._pack()
        st = self.__dict__["_state"]
        jr = self.__dict__.get("_journal") or self._journal_of(st)
        self.__dict__.pop("_table_cache", None)
        n, nout = p["n"], p["nout"]
        # fast path: exactly the array type the compiled kernel was built for
        # (anything else, e.g. read-only or strided, is copied: a new array type
        # would trigger a fresh numba compilation)
        if not (type(x) is np.ndarray and x.dtype is _F64 and x.shape == (n,)
                and x.flags.c_contiguous and x.flags.writeable):
            x = self._sample(x, "x", (n,))
        if not (type(y) is np.ndarray and y.dtype is _F64 and y.shape == (nout,)
                and y.flags.c_contiguous and y.flags.writeable):
            y = self._sample(y, "y", (nout,))
        return self._update_one(x, y, p, st, jr, "x, y: learning this sample")

    def _update_one(self, x, y, p, st, jr, what):
        """Learn one validated sample (the kernels' array type) through ``update_one``,
        with the model's own scratch and journal; returns the training prediction.
        ``what`` names the sample in the refusal message."""
        yp = np.empty(p["nout"])
        K = _k()
        grown = False
        while True:
            code = K.update_one(x, y, st["F"], st["V"], st["S"], st["I"], st["Q"], st["cnt"],
                                st["mstat"], p["par"], p["init"], p["norm_in"],
                                p["norm_out"], yp, p["ws"], p["wbuf"], jr["J"], jr["n"])
            if code == 0:
                jr["n"] += 1
                return yp
            if code == K.FULL:
                _grow(st)
                grown = True
                logger.debug("LWPR store grown to %d RFs per output", st["F"].shape[1])
                continue
            if code == K.WS_SMALL:
                # per-model scratch reused across calls (no allocation per update)
                p["wbuf"] = np.empty((3, st["F"].shape[1]))
                continue
            if code == K.JOURNAL_FULL:
                jr = _lwpr_guard.new_journal(st)
                object.__setattr__(self, "_journal", jr)
                continue
            if code == K.NONFINITE or code == K.BAD_SCALE:
                # a store grown for the refused sample is rolled back too
                self._refuse(st, jr, p, code, what, code == K.NONFINITE or grown)
            name = "x" if code == K.BAD_X else "y"
            raise ValueError(f"{name} contains non-finite value(s) (NaN or inf)")

    @staticmethod
    def _sample(v, name, shape):
        if shape == (1,) and isinstance(v, numbers.Real) and not isinstance(v, bool):
            return np.array([float(v)])
        arr = as_float_array(v, name, finite=False)
        if arr.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
        return _kernel_array(arr)

    def partial_fit(self, X, Y):
        """Learn the rows of (X, Y) in order (identical to repeated ``update``).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in)
            Inputs, in input units.
        Y : array_like, shape (n_samples, n_out) (or (n_samples,) if n_out == 1)
            Targets, in output units.

        Returns
        -------
        LWPR
            ``self``.

        Raises
        ------
        ValueError, TypeError
            On bad shapes, types or non-finite values, or if learning some row
            would put an inf or NaN anywhere into the model; the model is left
            bitwise unchanged (no row of the call is learned).
        """
        self._learn_rows(X, Y)
        return self

    def _learn_rows(self, X, Y):
        p, st = self._require_state()
        self.__dict__.pop("_table_cache", None)
        X, Y = self._check_XY(X, Y, p)
        jr = self._journal_of(st)
        if X.shape[0] == 1:  # one row: the single-sample kernel (no scratch allocations,
            # the journal row written in the kernel: one compiled call instead of three)
            return self._update_one(X[0], Y[0], p, st, jr, "X, Y: learning row 0")[None, :]
        Yp = np.empty((X.shape[0], p["nout"]))
        K = _k()
        t = 0
        grown = False
        while t < X.shape[0]:
            t, code = K.update_stream(X, Y, t, st["F"], st["V"], st["S"], st["I"], st["Q"],
                                      st["cnt"], st["mstat"], p["par"], p["init"],
                                      p["norm_in"], p["norm_out"], Yp)
            if code == K.FULL:
                _grow(st)
                grown = True
            elif code != K.OK:
                self._refuse(st, jr, p, code, f"X, Y: learning row {t}",
                             code == K.NONFINITE or t > 0 or grown)
        if not _lwpr_guard.append(jr, X, Y, K):
            object.__setattr__(self, "_journal", _lwpr_guard.new_journal(st))
        return Yp

    def _check_XY(self, X, Y, p):
        n, nout = p["n"], p["nout"]
        # fast path: exactly the array types the compiled kernels were built for, every
        # value finite (checked in one compiled pass); anything else takes the general
        # conversion and checks below, which also raise the messages
        if (type(X) is np.ndarray and type(Y) is np.ndarray and X.dtype is _F64
                and Y.dtype is _F64 and X.ndim == 2 and X.shape[1] == n):
            Y2 = Y[:, None] if Y.ndim == 1 and nout == 1 else Y
            if (Y2.ndim == 2 and Y2.shape[1] == nout and Y2.shape[0] == X.shape[0]
                    and X.flags.c_contiguous and X.flags.writeable
                    and Y2.flags.c_contiguous and Y2.flags.writeable
                    and _k().all_finite(X, Y2)):
                return X, Y2
        X = as_float_array(X, "X", ndim=2)
        if X.shape[1] != n:
            raise ValueError(f"X has {X.shape[1]} features, but LWPR is expecting {n} "
                             f"features as input.")
        Y = as_float_array(Y, "Y")
        if Y.ndim == 1 and nout == 1:
            Y = Y[:, None]
        if Y.ndim != 2 or Y.shape[1] != nout:
            raise ValueError(f"Y must have shape (n_samples, {nout}), got {Y.shape}")
        if Y.shape[0] != X.shape[0]:
            raise ValueError(f"X and Y must have the same number of rows, got "
                             f"{X.shape[0]} and {Y.shape[0]}")
        return _kernel_array(X), _kernel_array(Y)

    def fit(self, X, Y, n_epochs=1, shuffle=True, seed=0, *, random_state=None):
        """Reset the model, then learn ``n_epochs`` passes over (X, Y).

        Epoch e (0-based) visits the rows in the order
        ``numpy.random.default_rng(seed + e).permutation(n_samples)``
        when ``shuffle`` (this is the reference cross-function protocol), or
        in the given order otherwise.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in)
            Inputs, in input units.
        Y : array_like, shape (n_samples, n_out) (or (n_samples,) if n_out == 1)
            Targets, in output units.
        n_epochs : int, default=1
            Number of passes. Must be >= 1.
        shuffle : bool, default=True
            Visit each epoch in a seeded random order.
        seed : int, default=0
            Seed of the per-epoch orders. Must be >= 0.
        random_state : int, optional
            Deprecated alias of ``seed`` (emits a DeprecationWarning); not
            together with a non-default ``seed``.

        Returns
        -------
        LWPR
            ``self``.
        """
        n_epochs = check_int(n_epochs, "n_epochs", low=1)
        if not isinstance(shuffle, (bool, np.bool_)):
            raise TypeError(f"shuffle must be a bool, got {type(shuffle).__name__}")
        if random_state is not None:
            from .._deprecation import warn_renamed

            warn_renamed("LWPR.fit(random_state=...)", "seed=...")
            if seed != 0:
                raise TypeError("pass seed only (random_state is its deprecated alias)")
            seed = check_int(random_state, "random_state", low=0)
        seed = check_int(seed, "seed", low=0)
        p = self._validated()
        X, Y = self._check_XY(X, Y, p)
        saved = {key: self.__dict__[key] for key in ("_state", "_packed", "_table_cache",
                                                     "_journal") if key in self.__dict__}
        self.reset()
        try:
            for e in range(n_epochs):
                order = (np.random.default_rng(seed + e).permutation(X.shape[0]) if shuffle
                         else np.arange(X.shape[0]))
                self._learn_rows(X[order], Y[order])
        except ValueError:
            # a refused row: the previous model comes back untouched
            self.reset()
            self.__dict__.update(saved)
            raise
        return self

    # ------------------------------------------------------------ prediction
    def _query(self, X):
        p, st = self._require_state()
        # fast path: a finite C-contiguous writeable float64 (n, n_in) array, the kernels'
        # own array type, is used as it is (the checks below would return it unchanged)
        if (type(X) is np.ndarray and X.dtype is _F64 and X.ndim == 2
                and X.shape[1] == p["n"] and X.flags.c_contiguous and X.flags.writeable
                and _kp().all_finite(X)):
            return p, st, X, False
        arr = as_float_array(X, "X")
        if arr.ndim == 1:
            single = True
            arr = arr[None, :]
        elif arr.ndim == 2:
            single = False
        else:
            raise ValueError(f"X must have shape (n_in,) or (n_samples, n_in), got {arr.shape}")
        if arr.shape[1] != p["n"]:
            raise ValueError(f"X has {arr.shape[1]} features, but LWPR is expecting "
                             f"{p['n']} features as input.")
        return p, st, _kernel_array(arr), single

    @staticmethod
    def _cutoff(cutoff):
        # an activation threshold (the library's ``cutoff``): activations lie in
        # [0, 1], so a cutoff >= 1 would silence every receptive field
        return check_real(cutoff, "cutoff", low=0.0, high=1.0, high_open=True)

    def predict(self, X, cutoff=0.0):
        """Predict outputs.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in) or (n_in,)
            Query inputs, in input units.
        cutoff : float, default=0.0
            RFs with activation <= cutoff are ignored (the C++ wrapper and the
            library examples use 0.001). An activation threshold: must lie in
            [0, 1), otherwise ``ValueError`` naming ``cutoff``.

        Returns
        -------
        ndarray, shape (n_samples, n_out) or (n_out,)
            Predictions in output units (0 where no RF contributes).
        """
        return self._predict(X, cutoff, False)[0]

    def predict_conf(self, X, cutoff=0.0, *, return_w_max=False):
        """Predict outputs with the library's confidence bounds.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in) or (n_in,)
            Query inputs, in input units.
        cutoff : float, default=0.0
            Activation cutoff in [0, 1), see ``predict``.
        return_w_max : bool, default=False
            Also return the largest activation per output (in [0, 1]); small
            values flag queries far from all receptive fields.

        Returns
        -------
        Y : ndarray, shape (n_samples, n_out) or (n_out,)
            Predictions, in output units.
        conf : ndarray, same shape as Y
            Confidence (one standard deviation, output units); 1e20 * norm_out
            where no RF contributes.
        w_max : ndarray, same shape as Y
            Only if ``return_w_max``.
        """
        Y, C, W = self._predict(X, cutoff, True)
        return (Y, C, W) if return_w_max else (Y, C)

    def _predict(self, X, cutoff, _conf):
        cutoff = self._cutoff(cutoff)
        p, st, Xa, single = self._query(X)
        npt, nout = Xa.shape[0], p["nout"]
        Y = np.empty((npt, nout))
        C = np.empty((npt, nout)) if _conf else np.empty((1, 1))
        W = np.empty((npt, nout))
        _kp().predict_batch(Xa, st["F"], st["V"], st["S"], st["I"], st["Q"], st["cnt"], p["par"],
                           p["norm_in"], p["norm_out"], cutoff, _conf, Y, C, W)
        if single:
            Y, C, W = Y[0], C[0], W[0]
        return Y, C, W

    def predict_jacobian(self, X, cutoff=0.0):
        """Predict outputs and their Jacobian with respect to the inputs.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in) or (n_in,)
            Query inputs, e.g. a whole trajectory, in input units.
        cutoff : float, default=0.0
            Activation cutoff in [0, 1), see ``predict``. Keep 0 for
            derivatives (a positive cutoff makes the prediction discontinuous).

        Returns
        -------
        Y : ndarray, shape (n_samples, n_out) or (n_out,)
            Predictions, in output units.
        J : ndarray, shape (n_samples, n_out, n_in) or (n_out, n_in)
            J[t, k, j] = dY[t, k] / dX[t, j], in output units per input unit.
        """
        if not (type(cutoff) is float and 0.0 <= cutoff < 1.0):
            cutoff = self._cutoff(cutoff)
        p, st, Xa, single = self._query(X)
        npt, nout, n = Xa.shape[0], p["nout"], p["n"]
        Y = np.empty((npt, nout))
        J = np.empty((npt, nout, n))
        _kp().predict_jacobian(Xa, st["F"], st["Q"], st["cnt"], p["par"],
                               self._tables("jacobian"), p["norm_in"], p["norm_out"], cutoff,
                               Y, J)
        if single:
            return Y[0], J[0]
        return Y, J

    def _tables(self, kind):
        """Per-RF tables derived from the learned state, kept until the next learning call.

        ``kind`` is ``"jacobian"`` (``_lwpr_predict._rf_tables``: slopes, centres,
        metrics) or ``"step"`` (``_lwpr_rollout._step_tables``, the rollout's
        layout). Building them is a pass over every RF, and a replan asks for
        them several times between two learning calls. Any learning call,
        ``reset`` or hyperparameter change drops them (the model's predictions
        never depend on them being stale).
        """
        p, st = self._require_state()
        cache = self.__dict__.get("_table_cache")
        if cache is None:
            cache = {}
            object.__setattr__(self, "_table_cache", cache)
        tables = cache.get(kind)
        if tables is None:
            args = (st["F"], st["V"], st["S"], st["I"], st["Q"], st["cnt"])
            if kind == "jacobian":
                tables = _kp()._rf_tables(*args, p["par"][_k().P_DIAG_D] != 0.0)
            elif kind == "step":
                from . import _lwpr_rollout

                tables = _lwpr_rollout._step_tables(*args, p["par"])
            else:
                raise ValueError(f"kind must be 'jacobian' or 'step', got {kind!r}")
            cache[kind] = tables
        return tables

    def kernel_view(self):
        """The compiled form of :meth:`predict` (cutoff 0), for the adapter's compiled rollout.

        The :class:`ilqg_ld.Learner` hook (``ilqg_ld._kernel_view``): references to
        this model's receptive-field store and its rollout tables, valid until the
        next learning call, ``reset`` or hyperparameter change. A model that has
        learned nothing is described by empty tables (it predicts 0), and asking
        for its view leaves it untouched.

        Returns
        -------
        ilqg_ld._kernel_view.LWPRSumView
            The sum of one model: this one.
        """
        from .._kernel_view import LWPRSumView, LWPRTables

        if self.__dict__.get("_state") is None:
            n_in = check_int(self.n_in, "n_in", low=1)
            return LWPRSumView((LWPRTables.empty(n_in, check_int(self.n_out, "n_out", low=1)),))
        p, st = self._require_state()
        return LWPRSumView((LWPRTables(F=st["F"], Q=st["Q"], cnt=st["cnt"], par=p["par"],
                                       norm_in=p["norm_in"], norm_out=p["norm_out"],
                                       step=self._tables("step")),))

    def config(self):
        """JSON-able description: ``{"kind": "lwpr", "params": hyperparameters}``.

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
        return {"kind": "lwpr", "params": params}

    # ---------------------------------------------------------- introspection
    @property
    def n_features_in_(self):
        """Input dimension seen when learning started (= ``n_in``), int."""
        self._fitted()
        return int(self.n_in)

    @property
    def n_updates_(self):
        """Number of training samples learned so far, int."""
        return int(self._fitted()["mstat"][0])

    @property
    def num_rfs(self):
        """Number of receptive fields per output, ndarray of int, shape (n_out,)."""
        st = self.__dict__.get("_state")
        if st is None:
            return np.zeros(check_int(self.n_out, "n_out", low=1), dtype=np.int64)
        return st["cnt"][:, 0].copy()

    @property
    def n_pruned_(self):
        """Number of pruned receptive fields per output, shape (n_out,)."""
        return self._fitted()["cnt"][:, 1].copy()

    @property
    def n_refused_adds_(self):
        """Per output, how often ``max_rfs`` prevented adding an RF, shape (n_out,)."""
        return self._fitted()["cnt"][:, 2].copy()

    n_pruned = renamed_property("n_pruned_", "n_pruned")
    n_refused_adds = renamed_property("n_refused_adds_", "n_refused_adds")

    @property
    def input_mean_(self):
        """Running mean of the raw inputs, shape (n_in,) [input units]."""
        st = self._fitted()
        n = st["F"].shape[-1]
        return st["mstat"][1:1 + n].copy()

    @property
    def input_var_(self):
        """Running variance of the raw inputs, shape (n_in,) [input units squared]."""
        st = self._fitted()
        n = st["F"].shape[-1]
        return st["mstat"][1 + n:].copy()

    def _fitted(self):
        st = self.__dict__.get("_state")
        if st is None:
            raise AttributeError("this LWPR model has not learned anything yet; call "
                                 "update, partial_fit or fit first")
        return st

    def rf_centers(self, output=0):
        """Centers of the receptive fields of one output, in input units.

        Parameters
        ----------
        output : int, default=0
            Output index in [0, n_out).

        Returns
        -------
        ndarray, shape (num_rfs[output], n_in)
        """
        st = self._fitted()
        return _lwpr_state.rf_centers(st, self._output(output, st))

    rf_centres = renamed_method("rf_centers", "rf_centres")

    def receptive_fields(self, output=0):
        """Copies of the receptive-field state of one output (for inspection).

        Parameters
        ----------
        output : int, default=0
            Output index in [0, n_out).

        Returns
        -------
        dict of ndarray
            With K = num_rfs[output] and N = n_in: ``centre`` (K, N) in input
            units; in normalised units ``D`` (K, N, N), ``M`` (K, N, N),
            ``alpha`` (K, N, N), ``mean_x`` (K, N), ``beta0`` (K,),
            ``beta`` (K, N) (entries beyond n_reg are 0), ``U``/``P``
            (K, N, N) (one direction per row); ``n_reg`` (K,), ``n_data``
            (K,) (forgetting-weighted count of the first direction),
            ``trustworthy`` (K,) bool, ``w`` (K,) activation at the last
            update, and ``slope`` (K, N): the local linear-model gradient
            dy/dx in output units per input unit (R' rule applied).
        """
        st = self._fitted()
        return _lwpr_state.receptive_field_arrays(st, self._output(output, st))

    @staticmethod
    def _output(output, st):
        return check_int(output, "output", low=0, high=st["cnt"].shape[0] - 1)

    # ------------------------------------------------------- copy / pickle / io
    def __getstate__(self):
        state = {name: copy.deepcopy(getattr(self, name)) for name in self._param_names()}
        st = self.__dict__.get("_state")
        if st is not None:
            state["_state"] = _compact(st)
        return state

    def __setstate__(self, state):
        st = state.pop("_state", None)
        for key, value in state.items():
            setattr(self, key, value)
        if st is not None:
            object.__setattr__(self, "_state", st)

    def save(self, path):
        """Save hyperparameters and learned state atomically (see ``_lwpr_io``).

        Parameters
        ----------
        path : str or os.PathLike
            Destination file (``.npz`` recommended); replaced atomically (on any
            failure the previous file is left as it was and no temporary file
            remains).

        Raises
        ------
        ValueError, TypeError
            If a hyperparameter of a model that has learned is invalid (e.g. set
            by attribute assignment): nothing is written, as ``load`` would
            refuse the file.
        """
        from ._lwpr_io import save

        if self.__dict__.get("_state") is not None:
            self._pack()
        save(self, path)

    @classmethod
    def load(cls, path):
        """Load a model written by ``save``.

        Parameters
        ----------
        path : str or os.PathLike
            File written by ``LWPR.save``.

        Returns
        -------
        LWPR

        Raises
        ------
        ValueError
            If the file is corrupt, foreign, or of an unsupported version.
        """
        from ._lwpr_io import load

        return load(cls, path)
