"""ilqg-ld: iLQG trajectory optimisation with learned (LWPR) internal models.

Notation (time-first shapes, SI units throughout)
-------------------------------------------------
T       number of control steps (horizon), so states are indexed 0..T
n_x     state dimension, n_u control dimension
X       (T+1, n_x) state trajectory
U       (T, n_u) control trajectory
K       (T, n_u, n_x) feedback gains, k (T, n_u) feed-forward terms
A       (T, n_x, n_x), B (T, n_x, n_u) dynamics Jacobians of the discrete step
Batch axes lead: (n_batch, T+1, n_x).

Public names are re-exported lazily so that ``import ilqg_ld`` stays cheap
(numpy only); casadi, numba and matplotlib load on first use of the parts
that need them.
"""
from __future__ import annotations

from .lazy import lazy_exports

__version__ = "0.1.0"

# public name -> private module that defines it
_EXPORTS = {
    # solver
    "Problem": "._problem",
    "NoiseModel": "._problem",
    "SolverOptions": "._options",
    "Result": "._result",
    "Status": "._result",
    "ConvergenceWarning": "._result",
    "IterationRecord": "._result",
    "solve": "._ilqg",
    "receding_horizon_step": "._mpc",
    # learners
    "LWPR": ".learners._lwpr",
    "GaussianProcess": ".learners._gp",
    "TwoRateLearner": ".learners._two_rate",
    "InputSubset": ".learners._subset",
    "MappedLearner": ".learners._mapped",
    "LWR": ".learners._lwr",
    "KNNRegressor": ".learners._knn",
    "RBFNetwork": ".learners._rbf",
    "RFWR": ".learners._rfwr",
    "BayesianLWR": ".learners._blwr",
    "CMAC": ".learners._cmac",
    # learned-model adapter
    "Learner": "._learned",
    "LearnedDynamics": "._learned",
    "default_lwpr_options": "._learned",
    "default_fast_lwpr_options": "._learned",
    "TrialRegression": "._trial_regression",
    "limit_threads": "._threads",
    "thread_budget": "._threads",
    "thread_settings": "._threads",
    "uncached_kernels": "._kernel_cache",
    # any MuJoCo model as an iLQG problem
    "MujocoDynamics": "._mujoco_dynamics",
    "HoldControls": "._mujoco_dynamics",
    "mujoco_problem": "._mujoco_dynamics",
    "load_mjcf": "._mujoco_dynamics",
    "SiteReachCost": "._site_costs",
    "JointTargetCost": "._site_costs",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS, ("__version__",))
