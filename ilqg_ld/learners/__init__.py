"""Online regressors usable as learned internal models.

Every learner implements the :class:`ilqg_ld.Learner` protocol (``update``,
``partial_fit``, ``predict``, ``predict_jacobian``) so that
:class:`ilqg_ld.LearnedDynamics` can plan on it. One file per learner; the
public names are re-exported by :mod:`ilqg_ld` as well. :data:`LEARNER_KINDS`
maps the kind a study names (``learner.kind``) to its class, and
:func:`learner_class` resolves one.
"""
from __future__ import annotations

from ..lazy import lazy_exports

_EXPORTS = {
    "LWPR": "._lwpr",
    "GaussianProcess": "._gp",
    "TwoRateLearner": "._two_rate",
    "InputSubset": "._subset",
    "MappedLearner": "._mapped",
    "LWR": "._lwr",
    "KNNRegressor": "._knn",
    "RBFNetwork": "._rbf",
    "LEARNER_KINDS": "._registry",
    "learner_class": "._registry",
    "available_kinds": "._registry",
    "RFWR": "._rfwr",
    "BayesianLWR": "._blwr",
    "CMAC": "._cmac",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
