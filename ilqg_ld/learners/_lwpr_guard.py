"""LWPR's guard against non-finite states: a checkpoint, a journal, and the rollback.

The update kernels (``_lwpr_kernels``) check every value an update writes (a
check sum per receptive field folded into ``_update_rf``, the raw-input
statistics, the training prediction) and report NONFINITE when one is inf or
NaN (conservatively, also when a signed statistic exceeds ~1e154, whose square
overflows); by then the store has been written.
Rather than back up every receptive field an update touches (which roughly
doubles the cost of an update of a 10-input model), the model keeps

* a **checkpoint**: a full copy of the store taken at some earlier sample, and
* a **journal**: the samples learned since then, one row ``(x, y)`` each,

so that the checkpoint followed by the journal *is* the current state: the
update is deterministic, so replaying the journal onto a copy of the checkpoint
reproduces the state bit for bit (the unused capacity included).  A refused
call restores the checkpoint and replays the journal; the cost of the guard in
the normal case is the check of the written values, one journal row per sample
and one copy of the store every :func:`journal_rows` samples.

Invariant: ``replay(checkpoint, journal) == state`` for the model's current
packed hyperparameters; anything that changes them (``set_params``, attribute
assignment, ``reset``, load, copy) drops the journal, and the next learning
call takes a new checkpoint.  Memory: one more copy of the store plus
``journal_rows`` rows of ``n_in + n_out`` floats.
"""
from __future__ import annotations

import numpy as np

_ARRAYS = ("F", "V", "S", "I", "Q", "cnt", "mstat")


def journal_rows(st):
    """Rows of a journal for store ``st``: at least 512, and the store's size in floats
    / 128, so that the checkpoint taken when the journal is full costs at most one
    copied float per 128 stored floats per sample."""
    floats = sum(st[key].size for key in _ARRAYS)
    return max(512, floats // 128)


def new_journal(st):
    """A checkpoint of ``st`` (copies of its arrays) and an empty journal."""
    n = st["F"].shape[-1]
    nout = st["F"].shape[0]
    return {"ckpt": {key: st[key].copy() for key in _ARRAYS},
            "J": np.empty((journal_rows(st), n + nout)), "n": 0}


def append(jr, X, Y, kernels):
    """Record rows (X, Y) (C-contiguous float64, 2-D) learned after the journal's last
    row; False if they do not fit (the caller then takes a new checkpoint instead).
    ``kernels`` is the kernel module (its compiled copy: no temporary views)."""
    if not kernels.journal_append(jr["J"], jr["n"], X, Y):
        return False
    jr["n"] += X.shape[0]
    return True


def rollback(st, jr, p, kernels, grow):
    """Return store ``st`` to ``checkpoint + journal`` (the state before the refused call).

    ``p`` are the packed hyperparameters the journal was learned with,
    ``kernels`` the kernel module and ``grow`` the store's doubling function.
    """
    for key in _ARRAYS:
        st[key] = jr["ckpt"][key].copy()
    m = jr["n"]
    if m == 0:
        return
    n = st["F"].shape[-1]
    X = np.ascontiguousarray(jr["J"][:m, :n])
    Y = np.ascontiguousarray(jr["J"][:m, n:])
    Yp = np.empty_like(Y)
    t = 0
    while t < m:
        t, code = kernels.update_stream(X, Y, t, st["F"], st["V"], st["S"], st["I"], st["Q"],
                                        st["cnt"], st["mstat"], p["par"], p["init"],
                                        p["norm_in"], p["norm_out"], Yp)
        if code == kernels.FULL:
            grow(st)
        elif code != kernels.OK:  # pragma: no cover - the journal replays accepted samples
            raise RuntimeError("LWPR journal replay failed; the model state is lost")
