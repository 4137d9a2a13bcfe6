"""CMAC: the Cerebellar Model Articulation Controller (Albus 1975), discrete and continuous.

Albus, "A new approach to manipulator control: the cerebellar model
articulation controller (CMAC)", *J. Dyn. Sys., Meas., Control* 97(3):220-227
(1975). Graded (continuous) receptive fields follow the idea of Lane,
Handelman & Gelfand, "Theory and development of higher-order CMAC neural
networks", *IEEE Control Systems* 12(2):23-30 (1992).

Model (normalised inputs x = raw / norm_in, clipped to [low, high] per input)
-------------------------------------------------------------------------------
rho = ``n_tilings`` tilings; tiling t covers the input box with tiles of width
rho Delta_m (Delta = ``quantum``), shifted by o_tm = (t g_m Delta_m) mod rho Delta_m
(g_m = 1: Albus's uniform diagonal displacement; ``offsets="asymmetric"``:
g_m = 2m + 1). The tile of x in tiling t has the index
i_tm = floor((x_m - low_m + o_tm) / (rho Delta_m)). Its weight (a K-vector) is
stored at the direct table address (t, i_t) or, with ``table_size``, at the
hashed address H(t, i_t) mod table_size, where H is a fixed 64-bit
multiply-xorshift mix (documented in :func:`_hash`; never Python's ``hash``), so a
saved model reproduces exactly.

- **Discrete** (default): y(x) = sum_t W[addr_t(x)]; LMS update of every active
  cell W <- W + (beta / rho)(y_d - y(x)). With beta = 1 a sample is fitted
  exactly in one step. Where two tilings of one sample hash to the same cell,
  rho is replaced by the sum of the multiplicities of the active cells, which
  keeps the one-step fit exact. The output is constant on boxes of width
  Delta, so its derivative is 0 almost everywhere: :meth:`CMAC.predict_jacobian`
  returns the **secant** over one tile, J_j = [y(x + s_j/2 e_j) - y(x - s_j/2 e_j)] / s_j
  with s_j = rho Delta_j (``secant_step="tile"``) or Delta_j (``"quantum"``). This
  J is *not* the derivative of the returned value.
- **Continuous** (``continuous=True``): each active cell has the graded activation
  a_t(x) = prod_m g(u_tm), u_tm = 2 (x_m - centre_tm) / (rho Delta_m) in [-1, 1),
  with g triangular (1 - |u|), smoothstep (1 - 3u^2 + 2|u|^3, default) or cosine
  (cos^2(pi u / 2)); y = sum_t W_t a_t, or with ``normalize`` sum_t W_t a_t / sum_t a_t.
  The update is normalised LMS on (y_d - y)^2 / 2:
  W_t <- W_t + beta (y_d - y) a_t / sum_s a_s^2 (a replaced by a / sum a when
  normalised), so beta = 1 again fits the sample in one step. The Jacobian is
  exact: da_t/dx_m = g'(u_tm)(2 / (rho Delta_m)) prod_{k != m} g(u_tk) (0 where x_m
  is clipped), J = sum_t W_t grad a_t (quotient rule when normalised).

The normalised update divides by sum_s a_s^2, which is small where every active
cell is near its edge; in many dimensions the products of N factors are small
almost everywhere, and the unnormalised output then amplifies the steps (and
hash collisions) into large weights. The normalised output (``normalize=True``)
is the stable choice beyond two or three inputs (figures in the design notes).

Inputs outside [low, high] are clamped (constant extrapolation, J = 0 across the
clamped inputs). Bad input raises before any state changes.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ._base import LearnerBase, check_state_arrays
from ..validation import as_float_array, check_choice, check_int, check_real

__all__ = ["CMAC"]

_SHAPES = ("triangular", "smoothstep", "cosine")
_MAX_DIRECT = 2 ** 22
# fixed constants of the address mix (splitmix64 / Murmur3 finaliser multipliers)
_H0 = np.uint64(0x9E3779B97F4A7C15)
_H1 = np.uint64(0xBF58476D1CE4E5B9)
_H2 = np.uint64(0x94D049BB133111EB)


def _hash(t, idx, table_size):
    """Hashed addresses of tiles ``idx`` (B, T, N) int64 in tilings ``t`` (T,), shape (B, T).

    h = (t + 1) * H0; for each input m: h = ((h xor i_m) * H1) xor ((h xor i_m) * H1 >> 31);
    then h = (h xor h >> 29) * H2, h = h xor h >> 32, address = h mod table_size,
    all in wrapping unsigned 64-bit arithmetic.
    """
    with np.errstate(over="ignore"):
        h = np.broadcast_to((t.astype(np.uint64) + np.uint64(1)) * _H0, idx.shape[:2]).copy()
        for m in range(idx.shape[2]):
            h = (h ^ idx[:, :, m].astype(np.uint64)) * _H1
            h ^= h >> np.uint64(31)
        h ^= h >> np.uint64(29)
        h *= _H2
        h ^= h >> np.uint64(32)
    return (h % np.uint64(table_size)).astype(np.int64)


@njit(cache=True, error_model="numpy")
def _lms(A, G, Yn, W, hits, beta, normalise, Yp):
    """Sequential LMS over rows: y = sum_t W[A_t] a_t (/ sum a); W[A_t] += beta e a_t / ss.

    ss = sum_t a_t sum_{s: A_s = A_t} a_s, which is sum a^2 (discrete: rho) unless two
    tilings share a (hashed) cell; with it beta = 1 fits the row exactly in every case.

    Yp receives the post-update prediction of each row (normalised units).
    """
    npt, ntil = A.shape
    nout = Yn.shape[1]
    y = np.empty(nout)
    for p in range(npt):
        s = 0.0
        for k in range(ntil):
            s += G[p, k]
        scale = 1.0
        if normalise:
            scale = 1.0 / (s if s > 1e-12 else 1e-12)
        ss = 0.0
        for o in range(nout):
            y[o] = 0.0
        for k in range(ntil):
            a = G[p, k] * scale
            # sum_k a_k sum_{j: A_j = A_k} a_j: sum a^2 without collisions, and the exact
            # one-step normaliser when two tilings hash to one cell
            for j in range(ntil):
                if A[p, j] == A[p, k]:
                    ss += a * G[p, j] * scale
            for o in range(nout):
                y[o] += W[A[p, k], o] * a
        if ss > 0.0:
            for k in range(ntil):
                a = G[p, k] * scale
                hits[A[p, k]] += 1
                for o in range(nout):
                    W[A[p, k], o] += beta * (Yn[p, o] - y[o]) * a / ss
        for o in range(nout):
            acc = 0.0
            for k in range(ntil):
                acc += W[A[p, k], o] * G[p, k] * scale
            Yp[p, o] = acc


class CMAC(LearnerBase):
    """Cerebellar Model Articulation Controller (tile coding with LMS), discrete or continuous.

    ``__init__`` only stores the hyperparameters (validated at the first call
    that learns or predicts). The module notes give the model, the update and the
    Jacobian (a secant for the discrete form, exact for the continuous form).

    Parameters
    ----------
    n_in : int
        Number of inputs N >= 1.
    n_out : int
        Number of outputs K >= 1 (each cell stores a K-vector).
    n_tilings : int, default=8
        Generalisation parameter rho (active cells per input, Albus's C), >= 1.
    quantum : float or array_like, shape (n_in,), default=0.1
        Resolution Delta per input, normalised units, > 0. Tiles are rho Delta wide.
    low, high : float or array_like, shape (n_in,), defaults -1.0, 1.0
        Input box in normalised units (high > low); inputs are clamped to it.
    norm_in : float or array_like, shape (n_in,), default=1.0
        Input normalisation (input units), > 0.
    norm_out : float or array_like, shape (n_out,), default=1.0
        Output normalisation (output units), > 0.
    offsets : {"uniform", "asymmetric"}, default="uniform"
        Tiling displacement g_m = 1 (Albus) or 2m + 1.
    table_size : int or None, default=None
        Number of hashed cells; ``None`` stores the direct table of
        rho prod_m (ceil((high_m - low_m) / (rho Delta_m)) + 1) cells (refused
        above 2^22 cells: use hashing).
    learning_rate : float, default=0.5
        beta in (0, 2): 1 fits a sample in one step; >= 2 diverges.
    continuous : bool, default=False
        Graded receptive fields (module notes).
    shape : {"triangular", "smoothstep", "cosine"}, default="smoothstep"
        Shape g of the graded receptive fields (continuous form only).
    normalize : bool, default=False
        Continuous form only: normalised output sum W a / sum a.
    secant_step : {"tile", "quantum"}, default="tile"
        Step of the discrete form's secant Jacobian: rho Delta or Delta.

    Attributes
    ----------
    n_updates_ : int
        Samples learned.
    n_cells_ : int
        Table size (direct or hashed).
    load_factor_ : float
        Fraction of the cells trained at least once (in [0, 1]).
    num_rfs : ndarray of int, shape (n_out,)
        Number of cells trained at least once (repeated per output).

    Examples
    --------
    >>> import numpy as np, ilqg_ld
    >>> X = np.linspace(0, 1, 200)[:, None]; Y = np.sin(2 * np.pi * X)
    >>> m = ilqg_ld.CMAC(1, 1, n_tilings=8, quantum=0.01, low=0.0, high=1.0,
    ...                  continuous=True).fit(X, Y, n_epochs=20)
    >>> bool(np.max(np.abs(m.predict(X) - Y)) < 0.05)
    True
    """

    _FORMAT = "ilqg_ld.CMAC"
    _VERSION = 1
    _KIND = "cmac"
    _CACHES = ("_packed", "_cache")  # validated parameters, prediction tables
    _STRUCTURAL = ("n_in", "n_out", "n_tilings", "quantum", "low", "high", "norm_in",
                   "norm_out", "offsets", "table_size")
    _STATE_KEYS = ("W", "hits", "cnt")

    def __init__(self, n_in, n_out, *, n_tilings=8, quantum=0.1, low=-1.0, high=1.0,
                 norm_in=1.0, norm_out=1.0, offsets="uniform", table_size=None,
                 learning_rate=0.5, continuous=False, shape="smoothstep", normalize=False,
                 secant_step="tile"):
        self.n_in = n_in
        self.n_out = n_out
        self.n_tilings = n_tilings
        self.quantum = quantum
        self.low = low
        self.high = high
        self.norm_in = norm_in
        self.norm_out = norm_out
        self.offsets = offsets
        self.table_size = table_size
        self.learning_rate = learning_rate
        self.continuous = continuous
        self.shape = shape
        self.normalize = normalize
        self.secant_step = secant_step

    # -------------------------------------------------------------- validation
    def _validated(self):
        packed = self.__dict__.get("_packed")
        if packed is not None:
            return packed
        n = check_int(self.n_in, "n_in", low=1)
        nout = check_int(self.n_out, "n_out", low=1)
        rho = check_int(self.n_tilings, "n_tilings", low=1)

        def vec(value, name, positive=False):
            arr = as_float_array(value, name)
            if arr.ndim == 0:
                arr = np.full(n if name not in ("norm_out",) else nout, float(arr))
            want = nout if name == "norm_out" else n
            if arr.shape != (want,):
                raise ValueError(f"{name} must be a scalar or have shape ({want},), got "
                                 f"{arr.shape}")
            if positive and np.any(arr <= 0):
                raise ValueError(f"{name} must be > 0")
            return np.ascontiguousarray(arr)

        delta = vec(self.quantum, "quantum", True)
        lo, hi = vec(self.low, "low"), vec(self.high, "high")
        if np.any(hi <= lo):
            raise ValueError("high must be > low in every input")
        for name in ("continuous", "normalize"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise TypeError(f"{name} must be a bool, got {type(getattr(self, name)).__name__}")
        if self.continuous and rho < 2:
            raise ValueError("n_tilings must be >= 2 with continuous=True (with one tiling the "
                             "graded activations vanish on every tile boundary)")
        check_choice(self.offsets, "offsets", ("uniform", "asymmetric"))
        check_choice(self.shape, "shape", _SHAPES)
        check_choice(self.secant_step, "secant_step", ("tile", "quantum"))
        beta = check_real(self.learning_rate, "learning_rate", low=0.0, high=2.0, low_open=True,
                          high_open=True)
        tile = rho * delta
        ncell = (np.ceil((hi - lo) / tile - 1e-12).astype(np.int64) + 1)
        g = np.ones(n) if self.offsets == "uniform" else 2.0 * np.arange(n) + 1.0
        off = np.mod(np.arange(rho)[:, None] * g[None, :] * delta[None, :], tile[None, :])
        strides = np.ones(n, dtype=np.int64)
        for m in range(n - 2, -1, -1):
            strides[m] = strides[m + 1] * ncell[m + 1]
        direct = float(rho) * float(np.prod(ncell.astype(float)))
        if self.table_size is None:
            if direct > _MAX_DIRECT:
                raise ValueError(f"the direct table would have {direct:.3g} cells (> 2^22); pass "
                                 f"table_size=... to hash the addresses, or coarsen quantum")
            size = int(direct)
        else:
            size = check_int(self.table_size, "table_size", low=1)
        packed = {"n": n, "nout": nout, "rho": rho, "delta": delta, "lo": lo, "hi": hi,
                  "tile": tile, "ncell": ncell, "off": off, "strides": strides, "size": size,
                  "beta": beta, "norm_in": vec(self.norm_in, "norm_in", True),
                  "norm_out": vec(self.norm_out, "norm_out", True)}
        object.__setattr__(self, "_packed", packed)
        return packed

    def _require_state(self):
        p = self._validated()
        st = self.__dict__.get("_state")
        if st is None:
            st = {"W": np.zeros((p["size"], p["nout"])), "hits": np.zeros(p["size"], np.int64),
                  "cnt": np.zeros(1, np.int64)}
            object.__setattr__(self, "_state", st)
        elif st["W"].shape != (p["size"], p["nout"]):
            raise ValueError("the table layout cannot change after the model has learned; "
                             "call reset() first")
        return p, st

    def _check_state(self, st):
        p = self._validated()
        check_state_arrays(st, {"W": ((p["size"], p["nout"]), "f"), "hits": ((p["size"],), "i"),
                                "cnt": ((1,), "i")})
        if np.any(st["hits"] < 0) or st["cnt"][0] < 0:
            raise ValueError("negative counts")

    # --------------------------------------------------------------- features
    def _cells(self, p, Xn):
        """Addresses (B, rho) int64, activations (B, rho) and, for the continuous form, the
        per-input factors g (B, rho, N), g' (B, rho, N) and the clip mask (B, N)."""
        lo, hi, tile = p["lo"], p["hi"], p["tile"]
        xc = np.clip(Xn, lo, hi)
        u = (xc[:, None, :] - lo + p["off"][None]) / tile
        idx = np.clip(np.floor(u).astype(np.int64), 0, p["ncell"] - 1)
        t = np.arange(p["rho"])
        if self.table_size is None:
            A = t[None, :] * int(np.prod(p["ncell"])) + idx @ p["strides"]
        else:
            A = _hash(t, idx, p["size"])
        if not self.continuous:
            return np.ascontiguousarray(A), np.ones(A.shape), None
        v = 2.0 * (u - idx) - 1.0
        g, dg = _shape(self.shape, v)
        G = np.prod(g, axis=2)
        inside = (Xn > lo) & (Xn < hi)
        return np.ascontiguousarray(A), G, (g, dg, inside)

    # ------------------------------------------------------------- learning
    def update(self, x, y):
        """Learn one sample; returns the prediction at x after the update.

        Parameters
        ----------
        x : array_like, shape (n_in,)
        y : array_like, shape (n_out,) (or a scalar when n_out == 1)

        Returns
        -------
        ndarray, shape (n_out,)
            Output units.

        Raises
        ------
        ValueError, TypeError
            On a bad shape, type or non-finite value; the model is unchanged.
        """
        p = self._validated()
        X, Y = self._check_xy(x, y)
        return self._learn_rows(X, Y)[0]

    def partial_fit(self, X, Y):
        """Learn the rows of (X, Y) in order (LMS, identical to repeated :meth:`update`).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in)
        Y : array_like, shape (n_samples, n_out) (or (n_samples,) if n_out == 1)

        Returns
        -------
        CMAC
            ``self``.

        Raises
        ------
        ValueError, TypeError
            On bad shapes, types or non-finite values; the model is unchanged.
        """
        p = self._validated()
        X, Y = self._check_XY(X, Y)
        self._learn_rows(X, Y)
        return self

    def fit(self, X, Y, n_epochs=1, shuffle=True, seed=0):
        """Reset, then learn ``n_epochs`` passes (epoch e in the order
        ``default_rng(seed + e).permutation`` when ``shuffle``).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in)
        Y : array_like, shape (n_samples, n_out) (or (n_samples,) if n_out == 1)
        n_epochs : int, default=1
        shuffle : bool, default=True
        seed : int, default=0

        Returns
        -------
        CMAC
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
            self._learn_rows(X[order], Y[order])
        return self

    def _learn_rows(self, X, Y):
        p, st = self._require_state()
        A, G, _ = self._cells(p, X / p["norm_in"])
        Yn = np.ascontiguousarray(Y / p["norm_out"])
        Yp = np.empty_like(Yn)
        _lms(A, np.ascontiguousarray(G), Yn, st["W"], st["hits"], p["beta"],
             bool(self.continuous and self.normalize), Yp)
        st["cnt"][0] += X.shape[0]
        return Yp * p["norm_out"]

    # ------------------------------------------------------------ prediction
    def _state_or_empty(self):
        if self.__dict__.get("_state") is None:
            p = self._validated()
            return p, {"W": np.zeros((1, p["nout"])), "hits": np.zeros(1, np.int64),
                       "empty": True}
        return self._require_state()

    def _value(self, p, st, Xn):
        if "empty" in st:
            return np.zeros((Xn.shape[0], p["nout"])), None
        A, G, extra = self._cells(p, Xn)
        Wa = st["W"][A]                                  # (B, rho, K)
        y = np.einsum("bt,btk->bk", G, Wa)
        if self.continuous and self.normalize:
            y /= np.maximum(G.sum(1), 1e-12)[:, None]
        return y, (A, G, extra, Wa)

    def predict(self, X):
        """Predict outputs.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in) or (n_in,)
            Query inputs, input units.

        Returns
        -------
        ndarray, shape (n_samples, n_out) or (n_out,)
            Output units.
        """
        p, st = self._state_or_empty()
        Xa, single = self._query(X, fitted=False)
        y = self._value(p, st, Xa / p["norm_in"])[0] * p["norm_out"]
        return y[0] if single else y

    def predict_jacobian(self, X):
        """Predict outputs and their Jacobian with respect to the inputs.

        Discrete form: the secant over one tile (``secant_step``), **not** the
        derivative of the piecewise-constant value. Continuous form: the exact
        derivative of :meth:`predict` (0 across clamped inputs).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in) or (n_in,)
            Query inputs, input units.

        Returns
        -------
        Y : ndarray, shape (n_samples, n_out) or (n_out,)
            Output units.
        J : ndarray, shape (n_samples, n_out, n_in) or (n_out, n_in)
            Output units per input unit.
        """
        p, st = self._state_or_empty()
        Xa, single = self._query(X, fitted=False)
        Xn = Xa / p["norm_in"]
        B, n, nout = Xn.shape[0], p["n"], p["nout"]
        y, parts = self._value(p, st, Xn)
        if parts is None:
            J = np.zeros((B, nout, n))
        elif not self.continuous:
            s = p["tile"] if self.secant_step == "tile" else p["delta"]
            E = np.eye(n) * (0.5 * s)[None, :]
            Q = np.concatenate([Xn[:, None, :] + E[None], Xn[:, None, :] - E[None]], 1)
            yq = self._value(p, st, Q.reshape(-1, n))[0].reshape(B, 2 * n, nout)
            J = np.transpose((yq[:, :n] - yq[:, n:]) / s[None, :, None], (0, 2, 1))
        else:
            A, G, (g, dg, inside), Wa = parts
            # prod_{k != m} g_k by prefix and suffix products (no division by a zero factor)
            pre = np.cumprod(np.concatenate([np.ones(g.shape[:2] + (1,)), g[:, :, :-1]], 2), 2)
            suf = np.cumprod(np.concatenate([np.ones(g.shape[:2] + (1,)), g[:, :, :0:-1]], 2),
                             2)[:, :, ::-1]
            dG = dg * (2.0 / p["tile"]) * pre * suf * inside[:, None, :]   # (B, rho, N)
            J = np.einsum("btk,btm->bkm", Wa, dG)
            if self.normalize:
                S = np.maximum(G.sum(1), 1e-12)
                J = (J - y[:, :, None] * dG.sum(1)[:, None, :]) / S[:, None, None]
        y = y * p["norm_out"]
        J = np.ascontiguousarray(J * p["norm_out"][None, :, None] / p["norm_in"][None, None, :])
        return (y[0], J[0]) if single else (y, J)

    def max_activation(self, X):
        """Coverage: the fraction of the rho active cells trained at least once, per query.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in) or (n_in,)

        Returns
        -------
        ndarray, shape (n_samples, n_out) or (n_out,)
            Values in [0, 1], repeated per output.
        """
        p, st = self._state_or_empty()
        Xa, single = self._query(X, fitted=False)
        if "empty" in st:
            f = np.zeros(Xa.shape[0])
        else:
            A = self._cells(p, Xa / p["norm_in"])[0]
            f = (st["hits"][A] > 0).mean(1)
        out = np.repeat(f[:, None], p["nout"], 1)
        return out[0] if single else out

    # ---------------------------------------------------------- introspection
    @property
    def n_updates_(self):
        """Number of samples learned, int."""
        return int(self._fitted()["cnt"][0])

    @property
    def n_cells_(self):
        """Number of cells in the table (direct or hashed), int."""
        return int(self._validated()["size"])

    @property
    def load_factor_(self):
        """Fraction of the cells trained at least once, float in [0, 1]."""
        return float(np.mean(self._fitted()["hits"] > 0))

    @property
    def num_rfs(self):
        """Cells trained at least once, repeated per output: ndarray of int, shape (n_out,)."""
        nout = check_int(self.n_out, "n_out", low=1)
        st = self.__dict__.get("_state")
        k = 0 if st is None else int(np.count_nonzero(st["hits"]))
        return np.full(nout, k, dtype=np.int64)

    def addresses(self, X):
        """Table addresses of the active cells, shape (n_samples, n_tilings) int64 (for tests).

        Parameters
        ----------
        X : array_like, shape (n_samples, n_in)
            Inputs, input units.
        """
        p = self._validated()
        Xa, _ = self._query(X, fitted=False)
        return self._cells(p, Xa / p["norm_in"])[0]


def _shape(name, v):
    """g(v) and g'(v) of the graded receptive field, v in [-1, 1]."""
    a = np.abs(v)
    if name == "triangular":
        return 1.0 - a, -np.sign(v)
    if name == "smoothstep":
        return 1.0 - 3.0 * v * v + 2.0 * a ** 3, -6.0 * v + 6.0 * v * a
    return np.cos(0.5 * np.pi * v) ** 2, -0.5 * np.pi * np.sin(np.pi * v)
