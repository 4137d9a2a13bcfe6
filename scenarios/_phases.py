"""Phase messages of a study run: what a long first run is doing before its first trial.

The runners log each set-up phase (kernel compilation, analytic references,
babbling, model fitting, exploration, trials) at INFO level on the logger
``scenarios.progress``; Python's default logging shows none of them, and the
``ilqg-ld`` command line prints them on stderr unless ``--quiet``.
"""
from __future__ import annotations

import logging

log = logging.getLogger("scenarios.progress")

#: numba kernel modules a study's learner kind compiles on its first run
_LWPR_MODULES = ("ilqg_ld.learners._lwpr_kernels", "ilqg_ld.learners._lwpr_predict",
                 "ilqg_ld.learners._lwpr_rollout")
KERNEL_MODULES = {"gp-lwpr": _LWPR_MODULES + ("ilqg_ld.learners._gp_rollout",)}


def say(text: str, *args) -> None:
    """Log one phase message (``text % args``) on ``scenarios.progress``."""
    log.info(text, *args)


def announce_compilation(study, plant) -> bool:
    """Say that kernels will be compiled if their on-disk caches are missing.

    Returns
    -------
    bool
        True if a compilation was announced (the caller reports its end).
    """
    from ilqg_ld import uncached_kernels

    missing = uncached_kernels(plant.n_x, plant.n_u,
                               KERNEL_MODULES.get(study.learner.kind, _LWPR_MODULES))
    if missing:
        say("compiling kernels for n_x=%d, n_u=%d, once per machine (%s; later runs load "
            "them from the cache)", plant.n_x, plant.n_u, ", ".join(missing))
    return bool(missing)
