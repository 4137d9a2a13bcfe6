"""Deprecated aliases of renamed public names (kept for one release, then removed).

Renamed after 0.1.0 (issue 13, one spelling per concept): ``rf_centres`` ->
``rf_centers``; ``LWPR.fit(random_state=)`` -> ``seed``; learned counters end in
``_`` (``LearnedDynamics.n_updates`` -> ``n_updates_``, ``LWPR.n_pruned`` ->
``n_pruned_``, ``LWPR.n_refused_adds`` -> ``n_refused_adds_``,
``GaussianProcess.n_points``/``n_fitted``/``hyperparameters`` ->
``n_points_``/``n_fitted_``/``hyperparameters_``). The old names still work
(read-only) and emit a :class:`DeprecationWarning`.
"""
from __future__ import annotations

import warnings


def warn_renamed(old: str, new: str, stacklevel: int = 3) -> None:
    """Emit the DeprecationWarning of a renamed name."""
    warnings.warn(f"{old} is deprecated; use {new}", DeprecationWarning, stacklevel=stacklevel)


def renamed_method(new: str, old: str):
    """A method ``old`` that warns and calls ``self.<new>``."""

    def alias(self, *args, **kwargs):
        warn_renamed(f"{type(self).__name__}.{old}", new)
        return getattr(self, new)(*args, **kwargs)

    alias.__name__ = old
    alias.__doc__ = f"Deprecated alias of :meth:`{new}` (emits a DeprecationWarning)."
    return alias


def renamed_property(new: str, old: str):
    """A read-only property ``old`` that warns and returns ``self.<new>``."""

    def fget(self):
        warn_renamed(f"{type(self).__name__}.{old}", new)
        return getattr(self, new)

    fget.__name__ = old
    fget.__doc__ = f"Deprecated alias of ``{new}`` (emits a DeprecationWarning)."
    return property(fget)


__all__ = ["renamed_method", "renamed_property", "warn_renamed"]
