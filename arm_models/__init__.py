"""Muscle-actuated planar arm plants and force fields.

Plants implement the small :class:`arm_models.Plant` protocol (see ``_plant.py``):
``KawatoArm`` (Katayama–Kawato, default), ``TodorovLiArm`` (Li & Todorov FLV muscles
with activation dynamics) and ``MujocoArm`` (MuJoCo muscles; ``MujocoArm(xml=...)`` is
``MjcfArm``, any planar two-joint muscle arm from a user's MJCF). Fields map hand
position/velocity to a hand force [N], applied as tau = J(q)^T F.
"""
from __future__ import annotations

from ilqg_ld.lazy import lazy_exports

_EXPORTS = {
    "Plant": "._plant",
    "HandForceMap": "._hand_force",
    "default_hand_force_lwpr_options": "._hand_force",
    "make_plant": "._registry",
    "KawatoArm": "._kawato",
    "KawatoParams": "._kawato",
    "KATAYAMA_REST_OFFSETS": "._kawato",
    "TodorovLiArm": "._todorov_li",
    "TodorovLiParams": "._todorov_li",
    "MujocoArm": "._mujoco",
    "MujocoParams": "._mujoco",
    "MjcfArm": "._mujoco",
    "MjcfArmParams": "._mjcf_arm",
    "Field": "._fields",
    "NoField": "._fields",
    "ConstantField": "._fields",
    "CurlField": "._fields",
    "CustomField": "._fields",
    "SHADMEHR_B": "._fields",
    "PlantPrior": "._prior",
    "MotorNoise": "._motor_noise",
    "NoiseDraws": "._motor_noise",
    "ReachCost": "._cost",
    "plant_problem": "._problem",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
