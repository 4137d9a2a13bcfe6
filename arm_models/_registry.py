"""Plants by name: the one place that knows every plant class."""
from __future__ import annotations

from ._plant import Plant


def make_plant(name: str, **options) -> Plant:
    """Construct a plant by its CLI name: ``kawato``, ``todorov-li`` or ``mujoco``.

    Parameters
    ----------
    name : str
        One of ``"kawato"``, ``"todorov-li"``, ``"mujoco"``.
    **options
        Passed to the plant's constructor; ``make_plant("mujoco", xml=..., hand_site=...,
        joints=...)`` builds a user's MJCF arm (:class:`arm_models.MjcfArm`).

    Raises
    ------
    ValueError
        If ``name`` is not a known plant.
    """
    key = str(name).lower().replace("_", "-")
    if key == "kawato":
        from ._kawato import KawatoArm

        return KawatoArm(**options)
    if key in ("todorov-li", "todorovli"):
        from ._todorov_li import TodorovLiArm

        return TodorovLiArm(**options)
    if key == "mujoco":
        from ._mujoco import MujocoArm

        return MujocoArm(**options)
    raise ValueError(
        f"plant must be one of 'kawato', 'todorov-li', 'mujoco', got {name!r}"
    )
