"""The learner kinds a study can name: ``kind -> (module, class)``, resolved lazily.

A new learner adds one line to :data:`LEARNER_KINDS` (and its class name to the
``_EXPORTS`` tables of :mod:`ilqg_ld.learners` and :mod:`ilqg_ld`).
"""
from __future__ import annotations

import importlib

#: Learner kind (a study's ``[learner] kind``) -> (module in ``ilqg_ld.learners``, class
#: name), or None for a kind that is planned but not in this version.
LEARNER_KINDS = {
    "lwpr": ("._lwpr", "LWPR"),
    "gp": ("._gp", "GaussianProcess"),
    "lwr": ("._lwr", "LWR"),
    "knn": ("._knn", "KNNRegressor"),
    "rbf": ("._rbf", "RBFNetwork"),
    "rfwr": ("._rfwr", "RFWR"),
    "blwr": ("._blwr", "BayesianLWR"),
    "cmac": ("._cmac", "CMAC"),
}


def available_kinds() -> list[str]:
    """Sorted kinds of :data:`LEARNER_KINDS` that this version implements.

    Returns
    -------
    list of str
    """
    return sorted(k for k, v in LEARNER_KINDS.items() if v is not None)


def learner_class(kind: str):
    """The learner class registered for ``kind`` in :data:`LEARNER_KINDS`.

    Parameters
    ----------
    kind : str
        A key of ``LEARNER_KINDS`` (``"lwpr"``, ``"gp"``, ``"lwr"``, ``"knn"``,
        ``"rbf"``, ...).

    Returns
    -------
    type

    Raises
    ------
    ValueError
        If ``kind`` is unknown, or registered but not available in this version.
    """
    if not isinstance(kind, str) or kind not in LEARNER_KINDS:
        raise ValueError(f"learner kind must be one of {sorted(LEARNER_KINDS)}, got {kind!r}")
    entry = LEARNER_KINDS[kind]
    if entry is None:
        raise ValueError(f"learner kind {kind!r} is not available in this version of ilqg_ld "
                         f"(available: {available_kinds()})")
    module, name = entry
    return getattr(importlib.import_module(module, __package__), name)
