"""Is a numba kernel already compiled on this machine? (progress messages of first runs)

numba keeps compiled kernels on disk (``cache=True``: an index ``*.nbi`` beside the
module's ``__pycache__``, or numba's user-wide cache folder); the solver's
size-specialised backward-pass kernels are generated modules in
``$ILQG_LD_CACHE_DIR`` (:mod:`ilqg_ld._codegen`). A missing index means the
first call compiles, which takes seconds to tens of seconds per kernel module.
"""
from __future__ import annotations

import glob
import importlib
import os

from ._backward import _MAX_SPECIAL_NU, _MAX_SPECIAL_NX
from ._codegen import _cache_dir

__all__ = ["uncached_kernels"]


def uncached_kernels(n_x: int, n_u: int, modules=()) -> list[str]:
    """Which numba kernels would compile on first use (no on-disk cache yet).

    Parameters
    ----------
    n_x, n_u : int
        State and control dimensions of a problem: is its size-specialised
        backward-pass kernel (``ilqg_ld._backward``) cached?
    modules : sequence of str, default=()
        Kernel modules (e.g. ``"ilqg_ld.learners._lwpr_kernels"``); one counts as
        cached when the cache index of any of its kernels exists (a module's kernels
        compile together on the first run that uses them).

    Returns
    -------
    list of str
        ``"backward_<n_x>x<n_u>"`` and the module names whose caches are missing;
        empty when everything loads from the cache. A heuristic for progress
        messages: it never compiles or imports more than the named modules.
    """
    missing = []
    if n_x <= _MAX_SPECIAL_NX and n_u <= _MAX_SPECIAL_NU:
        pattern = os.path.join(_cache_dir(), "__pycache__",
                               f"backward_{int(n_x)}x{int(n_u)}_*._backward_kernel-*.nbi")
        if not glob.glob(pattern):
            missing.append(f"backward_{int(n_x)}x{int(n_u)}")
    for name in modules:
        mod = importlib.import_module(name)
        paths = []
        for obj in vars(mod).values():
            cache_file = getattr(getattr(obj, "_cache", None), "_cache_file", None)
            path = getattr(cache_file, "_index_path", None)
            if isinstance(path, str):
                paths.append(path)
        if paths and not any(os.path.exists(p) for p in paths):
            missing.append(name)
    return missing
