"""Lazy re-exports for package ``__init__`` modules.

Each package lists ``public name -> private module`` and gets a module-level
``__getattr__``/``__dir__`` pair, so importing the package loads nothing heavy
(casadi, numba, mujoco, matplotlib) until a name that needs it is used.
"""
from __future__ import annotations

import importlib
from typing import Callable


def lazy_exports(package: str, namespace: dict, exports: dict[str, str],
                 extra: tuple[str, ...] = ()) -> tuple[list[str], Callable, Callable]:
    """Build ``__all__``, ``__getattr__`` and ``__dir__`` for a package.

    Parameters
    ----------
    package : str
        The package's ``__name__`` (relative module paths resolve against it).
    namespace : dict
        The package's ``globals()``; resolved names are cached there.
    exports : dict of str to str
        Public name -> module path (e.g. ``"._lwpr"``).
    extra : tuple of str, default=()
        Names defined eagerly in the package that belong in ``__all__``.

    Returns
    -------
    all_names : list of str
        Sorted public names (plus ``extra``).
    getattr_ : callable
        Module ``__getattr__``: imports the defining module on first access;
        unknown names raise AttributeError.
    dir_ : callable
        Module ``__dir__``.
    """
    all_names = sorted(exports) + list(extra)

    def __getattr__(name: str):
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(module, package), name)
        namespace[name] = value
        return value

    def __dir__():
        return all_names

    return all_names, __getattr__, __dir__
