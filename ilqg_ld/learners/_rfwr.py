"""RFWR: Receptive Field Weighted Regression (Schaal & Atkeson 1998).

Schaal & Atkeson, "Constructive incremental learning from only local
information", *Neural Computation* 10(8):2047-2084 (1998). The operation order
and constants follow Schaal's MATLAB implementation ``rfwr.m`` (2002); the
compiled kernels are in ``_rfwr_kernels.py``.

RFWR is LWPR without the projections: every receptive field (RF) holds a full
local linear model of all outputs, fitted by weighted recursive least squares
with forgetting; its distance metric D = M'M is adapted by gradient descent on
the penalised leave-one-out (PRESS) cost; RFs are created where no RF is active
and pruned where two overlap.

Choices where the sources leave room (each a parameter)
-------------------------------------------------------
1. **Local model** ``local_model``. ``"augmented"`` (default): an RF regresses
   y on xh = [x - c; 1] (c its centre), so its RLS solution is exactly the
   forgetting-weighted batch least-squares solution with the prior term
   lambda^(n-1) P0^-1. ``"centred"`` (rfwr.m): the intercept is the weighted
   running mean beta0 of y and the slopes regress y - beta0 on x - mean_x with
   the running mean of x at each sample, which matches batch least squares only
   approximately; predictions are beta0 + B' (x - mean_x).
2. **Transient multiplier** ``clip_transient=True``: T = min(1, (SSE/E)^4)
   as in the LWPR C library (rfwr.m does not clip).
3. **Step safeguard** ``safeguard``: where a step of M_rm exceeds 0.1 max|M|,
   alpha_rm is halved and M_rm kept (``"lwpr_c"``, default) or stepped with
   the halved rate (``"rfwr_m"``).
4. **Metric gate** ``metric_gate``: the metric (and the error sums) are not
   updated while every (``"all"``, rfwr.m) or any (``"any"``) variance
   inflation factor diag(P) * var(x) exceeds 5.
5. **Pruning** ``prune_rule``: when two RFs are active above ``w_prune``,
   remove the one whose sum of D entries is larger (``"rfwr_m"``, default) or
   the one with the smaller trace of D (``"lwpr_c"``; then no RF is pruned in a
   call that added one).
6. **Template RF.** A new RF copies M, D and alpha of the most active RF if
   that is trustworthy and active above 0.1 w_gen; its intercept is that RF's
   local prediction at the new centre (rfwr.m copies the intercept of its
   centred form). Otherwise it starts from ``init_D``/``init_alpha`` with the
   intercept set to the creating (normalised) target. The creating sample is
   not used for training.
7. **Confidence** (not in rfwr.m, heuristic): per RF
   sigma_k^2 = (E_k / W_k)(1 + xh' P_k xh) per output, blended as
   sqrt(sum w_k (sigma_k^2 + (yhat_k - y)^2) / sum w_k).
8. **Meta-learning** (``meta``, off by default): before the metric step each
   element's log rate b = log alpha moves by -clip(meta_rate T dJ/dM h, +-0.1)
   (b clipped to [-10, 10]) and its trace h <- h max(0, 1 - alpha T d2J/dM^2)
   - alpha T dJ/dM, as in LWPR, with rfwr.m's d2J1/dw2.

Bad input (non-finite, wrong shape or type) raises before any state changes.
Far from every trustworthy RF the prediction is 0, J = 0 and conf = 1e20 norm_out.
"""
from __future__ import annotations

import numpy as np

from ._base import LearnerBase, check_state_arrays
from ..validation import as_float_array, check_choice, check_int, check_real

__all__ = ["RFWR"]

_KERNELS = {"gaussian": 0, "bisquare": 1}
_STATE = ("C", "M", "D", "AL", "MB", "MH", "B", "P", "H", "R", "MX", "VX", "E", "SSE", "S", "TR",
          "cnt")


def _kern():
    from . import _rfwr_kernels

    return _rfwr_kernels


def _vector(value, name, n, positive=True):
    arr = as_float_array(value, name)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0")
    return np.ascontiguousarray(arr)


class RFWR(LearnerBase):
    """Receptive Field Weighted Regression (incremental, memoryless).

    ``__init__`` only stores the hyperparameters; they are validated on the
    first call that learns or predicts. Defaults are those of rfwr.m ``Init``
    where it sets them, else the LWPR defaults (module notes list every choice).

    Parameters
    ----------
    n_in : int
        Number of inputs N >= 1.
    n_out : int
        Number of outputs K >= 1 (all share each RF and its metric).
    init_D : float or array_like, shape (n_in,) or (n_in, n_in), default=25.0
        Distance metric of new RFs, normalised input units (scalar: d I;
        vector: diagonal; matrix: symmetric positive definite, only without
        ``diag_only``). Larger is narrower.
    init_alpha : float or array_like, shape (n_in,) or (n_in, n_in), default=50.0
        Learning rates of M (scalar: every entry; vector: the diagonal). > 0.
    norm_in : float or array_like, shape (n_in,), default=1.0
        Input normalisation (expected range of each input, input units). > 0.
    norm_out : float or array_like, shape (n_out,), default=1.0
        Output normalisation (output units). > 0.
    diag_only : bool, default=True
        Keep M and D diagonal (adapt only the diagonal).
    update_D : bool, default=True
        Adapt the distance metrics.
    penalty : float, default=1e-6
        gamma of the metric penalty (gamma / N) sum D_ij^2. >= 0.
    w_gen : float, default=0.1
        A sample whose largest activation is <= w_gen creates an RF. In (0, 1).
    w_prune : float, default=0.9
        Prune when two RFs are active above w_prune. In (0, 1].
    init_lambda, final_lambda, tau_lambda : float, defaults 0.999, 0.9999, 0.99999
        Forgetting factor of a new RF, its asymptote and its annealing rate
        (lambda <- tau lambda + (1 - tau) final_lambda). Each in (0, 1].
    init_P : float, default=1e10
        Initial RLS inverse covariance P0 = init_P I (a ridge 1/init_P that
        decays with forgetting). > 0.
    kernel : {"gaussian", "bisquare"}, default="gaussian"
        Activation w(q): exp(-q/2), or (1 - q/4)^2 for q < 4 (LWPR's).
    clip_transient : bool, default=True
        Clip the transient multiplier (SSE/E)^4 at 1.
    safeguard : {"lwpr_c", "rfwr_m"}, default="lwpr_c"
        Large-step rule of the metric update (module notes, 3).
    prune_rule : {"rfwr_m", "lwpr_c"}, default="rfwr_m"
        Which of two overlapping RFs is removed (module notes, 5).
    metric_gate : {"all", "any"}, default="all"
        Skip the metric update while all/any variance inflation factor > 5.
    local_model : {"augmented", "centred"}, default="augmented"
        The RF's regression (module notes, 1).
    meta : bool, default=False
        Meta-learning of the rates alpha (incremental delta-bar-delta, Sutton 1992),
        with rfwr.m's second derivative of the cost.
    meta_rate : float, default=250.0
        Meta learning rate, > 0.

    Attributes
    ----------
    n_features_in_ : int
        Input dimension (= ``n_in``) once the model has learned.
    n_updates_ : int
        Samples learned.
    num_rfs : ndarray of int, shape (n_out,)
        Number of RFs, repeated per output (the RFs are shared).
    n_pruned_ : int
        RFs pruned so far.

    Notes
    -----
    Per sample (rfwr.m order), for every RF with activation w > 0.001: the
    weighted running mean and variance of x; the RLS step
    e_cv = t - beta' xh, P <- (P - P xh xh' P / (lambda/w + xh' P xh)) / lambda,
    beta <- beta + w P xh e_cv'; the trust test; the PRESS-gradient step on M
    with the memory traces H and R; W, n_data and lambda. Then RF creation and
    pruning. The Jacobian of the blended prediction is the blend formula
    [sum_k w_k dyhat_k/dx + sum_k (yhat_k - y) grad w_k'] / sum_k w_k, exact for
    the stored state.

    Examples
    --------
    >>> import numpy as np, ilqg_ld
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-1, 1, (2000, 1)); Y = np.sin(3 * X)
    >>> model = ilqg_ld.RFWR(1, 1, init_D=100.0).fit(X, Y, n_epochs=3)
    >>> bool(abs(model.predict(np.array([0.3]))[0] - np.sin(0.9)) < 0.05)
    True
    """

    _FORMAT = "ilqg_ld.RFWR"
    _VERSION = 1
    _KIND = "rfwr"
    _CACHES = ("_packed", "_cache")  # validated parameters, prediction tables
    _STRUCTURAL = ("n_in", "n_out", "norm_in", "norm_out", "kernel", "diag_only",
                   "local_model")

    def __init__(self, n_in, n_out, *, init_D=25.0, init_alpha=50.0, norm_in=1.0,
                 norm_out=1.0, diag_only=True, update_D=True, penalty=1e-6, w_gen=0.1,
                 w_prune=0.9, init_lambda=0.999, final_lambda=0.9999, tau_lambda=0.99999,
                 init_P=1e10, kernel="gaussian", clip_transient=True, safeguard="lwpr_c",
                 prune_rule="rfwr_m", metric_gate="all", local_model="augmented", meta=False,
                 meta_rate=250.0):
        self.n_in = n_in
        self.n_out = n_out
        self.init_D = init_D
        self.init_alpha = init_alpha
        self.norm_in = norm_in
        self.norm_out = norm_out
        self.diag_only = diag_only
        self.update_D = update_D
        self.penalty = penalty
        self.w_gen = w_gen
        self.w_prune = w_prune
        self.init_lambda = init_lambda
        self.final_lambda = final_lambda
        self.tau_lambda = tau_lambda
        self.init_P = init_P
        self.kernel = kernel
        self.clip_transient = clip_transient
        self.safeguard = safeguard
        self.prune_rule = prune_rule
        self.metric_gate = metric_gate
        self.local_model = local_model
        self.meta = meta
        self.meta_rate = meta_rate

    # -------------------------------------------------------------- validation
    def _validated(self):
        packed = self.__dict__.get("_packed")
        if packed is not None:
            return packed
        n = check_int(self.n_in, "n_in", low=1)
        nout = check_int(self.n_out, "n_out", low=1)
        for name in ("diag_only", "update_D", "clip_transient", "meta"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise TypeError(f"{name} must be a bool, got {type(getattr(self, name)).__name__}")
        D = as_float_array(self.init_D, "init_D")
        if D.ndim == 0:
            D = float(D) * np.eye(n)
        elif D.ndim == 1:
            if D.shape != (n,):
                raise ValueError(f"init_D must have shape ({n},) or ({n}, {n}), got {D.shape}")
            D = np.diag(D)
        elif D.shape != (n, n):
            raise ValueError(f"init_D must have shape ({n},) or ({n}, {n}), got {D.shape}")
        if not np.allclose(D, D.T, rtol=0, atol=1e-12 * max(1.0, np.abs(D).max())):
            raise ValueError("init_D must be symmetric")
        if self.diag_only and np.any(D != np.diag(np.diag(D))):
            raise ValueError("init_D must be diagonal (a scalar or a vector) with diag_only=True")
        try:
            M = np.linalg.cholesky(D).T.copy()
        except np.linalg.LinAlgError:
            raise ValueError("init_D must be positive definite") from None
        A = as_float_array(self.init_alpha, "init_alpha")
        if A.ndim == 0:
            A = np.full((n, n), float(A))
        elif A.ndim == 1 and A.shape == (n,):
            A = np.diag(A)
        elif A.shape != (n, n):
            raise ValueError(f"init_alpha must be a scalar or have shape ({n},) or ({n}, {n}), "
                             f"got {A.shape}")
        if np.any(A < 0) or not np.any(A > 0):
            raise ValueError("init_alpha must be >= 0 (and not all zero)")
        K = _kern()
        par = np.zeros(K.N_PAR)
        par[K.P_INIT_LAMBDA] = check_real(self.init_lambda, "init_lambda", low=0, high=1,
                                          low_open=True)
        par[K.P_FINAL_LAMBDA] = check_real(self.final_lambda, "final_lambda", low=0, high=1,
                                           low_open=True)
        par[K.P_TAU_LAMBDA] = check_real(self.tau_lambda, "tau_lambda", low=0, high=1,
                                         low_open=True)
        par[K.P_PENALTY] = check_real(self.penalty, "penalty", low=0)
        par[K.P_W_GEN] = check_real(self.w_gen, "w_gen", low=0, high=1, high_open=True)
        par[K.P_W_PRUNE] = check_real(self.w_prune, "w_prune", low=0, high=1, low_open=True)
        par[K.P_INIT_P] = check_real(self.init_P, "init_P", low=0, low_open=True)
        par[K.P_DIAG_ONLY] = float(bool(self.diag_only))
        par[K.P_UPDATE_D] = float(bool(self.update_D))
        par[K.P_KERNEL] = _KERNELS[check_choice(self.kernel, "kernel", _KERNELS)]
        par[K.P_CLIP_T] = float(bool(self.clip_transient))
        par[K.P_SAFEGUARD_M] = float(check_choice(self.safeguard, "safeguard",
                                                  ("lwpr_c", "rfwr_m")) == "rfwr_m")
        par[K.P_PRUNE_LWPR] = float(check_choice(self.prune_rule, "prune_rule",
                                                 ("rfwr_m", "lwpr_c")) == "lwpr_c")
        par[K.P_GATE_ANY] = float(check_choice(self.metric_gate, "metric_gate",
                                               ("all", "any")) == "any")
        par[K.P_META] = float(bool(self.meta))
        par[K.P_META_RATE] = check_real(self.meta_rate, "meta_rate", low=0, low_open=True)
        par[K.P_CENTRED] = float(check_choice(self.local_model, "local_model",
                                              ("augmented", "centred")) == "centred")
        packed = {"n": n, "nout": nout, "par": par, "init_D": np.ascontiguousarray(D),
                  "init_M": np.ascontiguousarray(M), "init_alpha": np.ascontiguousarray(A),
                  "norm_in": _vector(self.norm_in, "norm_in", n),
                  "norm_out": _vector(self.norm_out, "norm_out", nout)}
        object.__setattr__(self, "_packed", packed)
        return packed

    def _new_state(self, p, cap=16):
        n, nout = p["n"], p["nout"]
        n1 = n + 1
        z = np.zeros
        return {"C": z((cap, n)), "M": z((cap, n, n)), "D": z((cap, n, n)),
                "AL": z((cap, n, n)), "MB": z((cap, n, n)), "MH": z((cap, n, n)),
                "B": z((cap, n1, nout)), "P": z((cap, n1, n1)),
                "H": z((cap, n1, nout)), "R": z((cap, n1, n1)), "MX": z((cap, n)),
                "VX": z((cap, n)), "E": z((cap, nout)), "SSE": z((cap, nout)),
                "S": z((cap, 4)), "TR": z(cap, dtype=np.int64), "cnt": z(3, dtype=np.int64),
                "norm": np.concatenate([p["norm_in"], p["norm_out"]])}

    def _require_state(self):
        p = self._validated()
        st = self.__dict__.get("_state")
        if st is None:
            st = self._new_state(p)
            object.__setattr__(self, "_state", st)
        elif not np.array_equal(st["norm"], np.concatenate([p["norm_in"], p["norm_out"]])) \
                or st["C"].shape[1] != p["n"] or st["B"].shape[2] != p["nout"]:
            raise ValueError("n_in, n_out, norm_in and norm_out cannot change after the model "
                             "has learned; call reset() first")
        return p, st

    @staticmethod
    def _grow(st):
        cap = st["C"].shape[0]
        for key in _STATE[:-1]:
            arr = st[key]
            new = np.zeros((2 * cap,) + arr.shape[1:], dtype=arr.dtype)
            new[:cap] = arr
            st[key] = new

    # ------------------------------------------------------------- learning
    def update(self, x, y):
        """Learn one sample and return the training-time prediction.

        Parameters
        ----------
        x : array_like, shape (n_in,)
            Input, input units.
        y : array_like, shape (n_out,) (or a scalar when n_out == 1)
            Target, output units.

        Returns
        -------
        ndarray, shape (n_out,)
            Weighted mean of the trustworthy updated RFs after their update
            (0 if none), output units.

        Raises
        ------
        ValueError, TypeError
            On a bad shape, type or non-finite value; the model is unchanged.
        """
        p = self._validated()
        X, Y = self._check_xy(x, y)
        return self._learn_rows(X, Y)[0]

    def partial_fit(self, X, Y):
        """Learn the rows of (X, Y) in order (identical to repeated :meth:`update`).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in)
            Inputs, input units.
        Y : array_like, shape (n_samples, n_out) (or (n_samples,) if n_out == 1)
            Targets, output units.

        Returns
        -------
        RFWR
            ``self``.

        Raises
        ------
        ValueError, TypeError
            On bad shapes, types or non-finite values (the whole batch is checked
            first); the model is unchanged.
        """
        p = self._validated()
        X, Y = self._check_XY(X, Y)
        self._learn_rows(X, Y)
        return self

    def fit(self, X, Y, n_epochs=1, shuffle=True, seed=0):
        """Reset, then learn ``n_epochs`` passes over (X, Y).

        Epoch e visits the rows in the order
        ``numpy.random.default_rng(seed + e).permutation(n_samples)`` when
        ``shuffle``, else in the given order.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in)
        Y : array_like, shape (n_samples, n_out) (or (n_samples,) if n_out == 1)
        n_epochs : int, default=1
            Number of passes, >= 1.
        shuffle : bool, default=True
        seed : int, default=0
            Seed of the per-epoch orders, >= 0.

        Returns
        -------
        RFWR
            ``self``.
        """
        n_epochs = check_int(n_epochs, "n_epochs", low=1)
        seed = check_int(seed, "seed", low=0)
        if not isinstance(shuffle, (bool, np.bool_)):
            raise TypeError(f"shuffle must be a bool, got {type(shuffle).__name__}")
        p = self._validated()
        X, Y = self._check_XY(X, Y)
        self.reset()
        for e in range(n_epochs):
            order = (np.random.default_rng(seed + e).permutation(X.shape[0]) if shuffle
                     else np.arange(X.shape[0]))
            self._learn_rows(np.ascontiguousarray(X[order]), np.ascontiguousarray(Y[order]))
        return self

    def _learn_rows(self, X, Y):
        p, st = self._require_state()
        self.__dict__.pop("_cache", None)
        Yp = np.empty((X.shape[0], p["nout"]))
        K = _kern()
        t = 0
        while t < X.shape[0]:
            t = K.update_stream(X, Y, t, st["C"], st["M"], st["D"], st["AL"], st["MB"], st["MH"],
                                st["B"], st["P"],
                                st["H"], st["R"], st["MX"], st["VX"], st["E"], st["SSE"],
                                st["S"], st["TR"], st["cnt"], p["par"], p["init_M"], p["init_D"],
                                p["init_alpha"], p["norm_in"], p["norm_out"], Yp)
            if t < X.shape[0]:
                self._grow(st)
        return Yp

    # ------------------------------------------------------------ prediction
    @staticmethod
    def _cutoff(cutoff):
        return check_real(cutoff, "cutoff", low=0.0, high=1.0, high_open=True)

    def _run(self, X, cutoff, want_J, want_conf):
        cutoff = self._cutoff(cutoff)
        if self.__dict__.get("_state") is None:
            # an empty model predicts 0 and stays empty
            p = self._validated()
            st = self._new_state(p, cap=1)
        else:
            p, st = self._require_state()
        Xa, single = self._query(X, fitted=False)
        npt, nout, n = Xa.shape[0], p["nout"], p["n"]
        Y = np.empty((npt, nout))
        J = np.empty((npt, nout, n) if want_J else (1, 1, 1))
        C = np.empty((npt, nout) if want_conf else (1, 1))
        W = np.empty(npt)
        nrf = int(st["cnt"][0])
        K = _kern()
        if want_J and not want_conf and p["par"][K.P_DIAG_ONLY] != 0.0 and npt >= 16:
            # the diagonal-metric case is LWPR's batched blend (bit-for-bit the same sums)
            from ._lwpr_predict import _jacobian_diag_rows

            Cc, Dg, MX, G, B0, T, cnt = self._diag_tables(st, nout, nrf,
                                                          p["par"][K.P_CENTRED] != 0.0)
            _jacobian_diag_rows(Xa, Cc, Dg, MX, G, B0, T, cnt, int(p["par"][K.P_KERNEL]),
                                p["norm_in"], p["norm_out"], cutoff, Y, J)
        else:
            centred = p["par"][K.P_CENTRED] != 0.0
            K.predict_rows(Xa, st["C"], st["D"], st["B"], st["P"], st["E"], st["S"], st["TR"],
                           st["MX"] if centred else st["C"], nrf, int(p["par"][K.P_KERNEL]),
                           p["par"][K.P_DIAG_ONLY] != 0.0, centred, p["norm_in"], p["norm_out"],
                           cutoff, want_J, want_conf, Y, J, C, W)
        if single:
            return Y[0], J[0], C[0], W[:1]
        return Y, J, C, W

    def _diag_tables(self, st, nout, nrf, centred):
        cache = self.__dict__.get("_cache")
        if cache is None:
            cache = {}
            object.__setattr__(self, "_cache", cache)
        if "diag" not in cache:
            n = st["C"].shape[1]
            Cc = np.ascontiguousarray(np.broadcast_to(st["C"][:nrf], (nout, nrf, n)))
            Dg = np.ascontiguousarray(np.broadcast_to(
                np.diagonal(st["D"][:nrf], axis1=1, axis2=2), (nout, nrf, n)))
            G = np.ascontiguousarray(np.transpose(st["B"][:nrf, :n, :], (2, 0, 1)))
            B0 = np.ascontiguousarray(st["B"][:nrf, n, :].T)
            T = np.ascontiguousarray(np.broadcast_to(st["TR"][:nrf] != 0, (nout, nrf)))
            cnt = np.zeros((nout, 3), dtype=np.int64)
            cnt[:, 0] = nrf
            MX = (np.ascontiguousarray(np.broadcast_to(st["MX"][:nrf], (nout, nrf, n)))
                  if centred else Cc)
            cache["diag"] = (Cc, Dg, MX, G, B0, T, cnt)
        return cache["diag"]

    def predict(self, X, cutoff=0.0):
        """Predict outputs (the blend of the trustworthy RFs).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in) or (n_in,)
            Query inputs, input units.
        cutoff : float, default=0.0
            RFs with activation <= cutoff are ignored. In [0, 1); keep 0 for
            derivatives (a positive cutoff makes the prediction discontinuous).

        Returns
        -------
        ndarray, shape (n_samples, n_out) or (n_out,)
            Predictions, output units (0 where no RF contributes).
        """
        return self._run(X, cutoff, False, False)[0]

    def predict_jacobian(self, X, cutoff=0.0):
        """Predict outputs and their exact Jacobian with respect to the inputs.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in) or (n_in,)
            Query inputs, input units.
        cutoff : float, default=0.0
            Activation cutoff in [0, 1), see :meth:`predict`.

        Returns
        -------
        Y : ndarray, shape (n_samples, n_out) or (n_out,)
            Predictions, output units.
        J : ndarray, shape (n_samples, n_out, n_in) or (n_out, n_in)
            J[t, k, j] = dY[t, k] / dX[t, j] (output units per input unit), the
            derivative of exactly what :meth:`predict` returns.
        """
        Y, J, _, _ = self._run(X, cutoff, True, False)
        return Y, J

    def predict_conf(self, X, cutoff=0.0, *, return_w_max=False):
        """Predict outputs with a heuristic one-sigma confidence (module notes, 7).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in) or (n_in,)
            Query inputs, input units.
        cutoff : float, default=0.0
            Activation cutoff in [0, 1).
        return_w_max : bool, default=False
            Also return the largest activation over all RFs (in [0, 1]), repeated
            per output; small values flag queries far from the data.

        Returns
        -------
        Y : ndarray, shape (n_samples, n_out) or (n_out,)
        conf : ndarray, same shape as Y
            Output units; 1e20 * norm_out where no RF contributes.
        w_max : ndarray, same shape as Y
            Only if ``return_w_max``.
        """
        Y, _, C, W = self._run(X, cutoff, False, True)
        if return_w_max:
            return Y, C, np.broadcast_to(W[:, None] if Y.ndim == 2 else W, Y.shape).copy()
        return Y, C

    def max_activation(self, X):
        """Largest RF activation at each query, shape (n_samples, n_out) (repeated per output).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in) or (n_in,)

        Returns
        -------
        ndarray, values in [0, 1]
        """
        return self.predict_conf(X, return_w_max=True)[2]

    # ---------------------------------------------------------- introspection
    @property
    def n_features_in_(self):
        """Input dimension (= ``n_in``), int."""
        self._fitted()
        return int(self.n_in)

    @property
    def n_updates_(self):
        """Number of samples learned, int."""
        return int(self._fitted()["cnt"][2])

    @property
    def n_pruned_(self):
        """Number of pruned RFs, int."""
        return int(self._fitted()["cnt"][1])

    @property
    def num_rfs(self):
        """Number of RFs, repeated per output: ndarray of int, shape (n_out,)."""
        nout = check_int(self.n_out, "n_out", low=1)
        st = self.__dict__.get("_state")
        return np.full(nout, 0 if st is None else int(st["cnt"][0]), dtype=np.int64)

    def receptive_fields(self):
        """Copies of the RF state (normalised units), for inspection and tests.

        Returns
        -------
        dict of ndarray
            With R RFs: ``centre`` (R, N), ``D``/``M``/``alpha`` (R, N, N),
            ``beta`` (R, N + 1, K) (slopes, then the intercept), ``P``
            (R, N + 1, N + 1), ``W``, ``n_data``, ``lambda``, ``w`` (R,),
            ``E``/``SSE`` (R, K), ``trustworthy`` (R,) bool, ``mean_x``/``var_x`` (R, N).
        """
        st = self._fitted()
        r = int(st["cnt"][0])
        out = {"centre": st["C"][:r], "D": st["D"][:r], "M": st["M"][:r], "alpha": st["AL"][:r],
               "log_alpha": st["MB"][:r], "meta_trace": st["MH"][:r],
               "beta": st["B"][:r], "P": st["P"][:r], "W": st["S"][:r, 0],
               "n_data": st["S"][:r, 1], "lambda": st["S"][:r, 2], "w": st["S"][:r, 3],
               "E": st["E"][:r], "SSE": st["SSE"][:r], "trustworthy": st["TR"][:r] != 0,
               "mean_x": st["MX"][:r], "var_x": st["VX"][:r]}
        return {k: np.array(v, copy=True) for k, v in out.items()}

    # -------------------------------------------------------------------- io
    def _compact_state(self):
        st = self.__dict__["_state"]
        r = int(st["cnt"][0])
        out = {k: st[k][:max(r, 1)] for k in _STATE[:-1]}
        out["cnt"] = st["cnt"]
        out["norm"] = st["norm"]
        return out

    _STATE_KEYS = _STATE + ("norm",)

    def _check_state(self, st):
        p = self._validated()
        n, nout = p["n"], p["nout"]
        n1 = n + 1
        shapes = {"C": (None, n), "M": (None, n, n), "D": (None, n, n), "AL": (None, n, n),
                  "MB": (None, n, n), "MH": (None, n, n),
                  "B": (None, n1, nout), "P": (None, n1, n1), "H": (None, n1, nout),
                  "R": (None, n1, n1), "MX": (None, n), "VX": (None, n), "E": (None, nout),
                  "SSE": (None, nout), "S": (None, 4)}
        check_state_arrays(st, {k: (s, "f") for k, s in shapes.items()})
        check_state_arrays(st, {"TR": ((None,), "i"), "cnt": ((3,), "i"),
                                "norm": ((n + nout,), "f")})
        cap = st["C"].shape[0]
        if any(st[k].shape[0] != cap for k in _STATE[:-1]):
            raise ValueError("RF arrays of different lengths")
        if st["cnt"][0] < 0 or st["cnt"][0] > cap or np.any(st["cnt"] < 0):
            raise ValueError(f"RF count {int(st['cnt'][0])} for {cap} slots")
        if not np.array_equal(st["norm"], np.concatenate([p["norm_in"], p["norm_out"]])):
            raise ValueError("stored normalisation differs from norm_in/norm_out")
