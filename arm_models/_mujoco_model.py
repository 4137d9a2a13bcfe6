"""MJCF model of the MuJoCo arm: parameters, inertial mapping, XML generation.

``assets/mujoco_arm.xml`` is the template; :func:`build_mjcf` rewrites every
parameter-dependent attribute from :class:`MujocoParams` and :func:`load_model`
compiles it with the package's post-compile settings. The model:

- Two hinges about z; gravity along -z is parallel to them, so no gravitational
  torque (horizontal arm). Joint limits are soft MuJoCo constraints (default pyarm's
  shoulder -30..140 deg, elbow 0..160 deg); joint damping 0.1 N m s/rad each (as in
  MuJoCo's arm26): Kawato's B = 0 because its muscles damp even at u = 0, MuJoCo's
  muscles only when active.
- Inertials from :func:`mujoco_inertials` reproduce a1, a2, a3 of M(q) exactly.
- Six fixed tendons of length l_i = -A_i q [m] (A the signed Kawato moment arms,
  flexors positive), so a muscle's pull F_i >= 0 gives the joint torque A_i^T F_i.
- Muscles: ``lengthrange`` = the tendon-length interval over the joint-limit box, given
  explicitly (so MuJoCo 4's length-range computation, which fails to converge on
  arm26, never runs); ``range`` = (0.75, 1.05); peak forces from
  :func:`calibrated_peak_forces`. Activations are clamped to [0, 1] (``actlimited``,
  set after compilation because ``<muscle>`` has no such attribute).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field as dc_field
from importlib import resources

import numpy as np

from ilqg_ld.validation import as_float_array, check_choice

from ._kawato import KawatoArm, KawatoParams
from ._params import ParamsBase
from ._plant import MUSCLE_NAMES
from ._rigid_body import RigidBody2Link

_DEG = math.pi / 180.0
ASSET = "mujoco_arm.xml"
INTEGRATORS = ("Euler", "implicitfast", "implicit")


@dataclass(frozen=True)
class MujocoParams(ParamsBase):
    """Parameters of the MuJoCo arm (SI units; muscle order SF, SE, EF, EE, BF, BE).

    Parameters
    ----------
    kawato : KawatoParams, default=KawatoParams()
        Source of the rigid body (I1, I2, m1, m2, l1, l2, s2), the signed moment arms,
        the standard posture q0 and the single-muscle torques the peak forces are
        calibrated to.
    forearm_com : float or None, default=None
        Elbow to forearm centre of mass in the MJCF [m]. Must lie in the interval of
        :func:`mujoco_inertials` (physically consistent bodies); None = its midpoint
        (0.174 m for the default preset, instead of Kawato's s2 = 0.21 m, which would
        need a negative centroidal inertia).
    upper_arm_com : float, default=0.0
        Shoulder to upper-arm centre of mass [m] (only I1 about the joint matters).
    q_min, q_max : tuple (2,), default=(-30 deg, 0), (140 deg, 160 deg)
        Joint limits [rad], enforced by MuJoCo's soft limit constraints (pyarm's
        limits; they contain the default reach (45, 70) -> (80, 40) deg with margin).
    joint_damping : float, default=0.1
        Viscous damping of each joint [N m s/rad] (arm26's value).
    timestep : float, default=0.005
        Largest MuJoCo substep [s]; ``step(dt)`` takes ceil(dt / timestep) equal
        substeps (2 for dt = 0.01 s). Must be <= 0.005 s so that an Euler activation
        update cannot overshoot (tau_act = 5 ms at a = 0).
    integrator : {"Euler", "implicitfast", "implicit"}, default="Euler"
        MuJoCo integrator (semi-implicit Euler with implicit joint damping by default).
    muscle_range : tuple (2,), default=(0.75, 1.05)
        Operating range of normalised muscle length over ``lengthrange`` (MuJoCo default).
    timeconst : tuple (2,), default=(0.01, 0.04)
        Activation and deactivation time constants [s] (MuJoCo default).
    peak_force : tuple (6,) or None, default=None
        Peak active forces F0 [N]; None = :func:`calibrated_peak_forces`.
    motor_noise : float, default=0.0
        sigma_u of control-multiplicative noise u (1 + sigma_u eps) (``apply_motor_noise``),
        dimensionless (relative to u).
    """

    kawato: KawatoParams = dc_field(default_factory=KawatoParams)
    forearm_com: float | None = None
    upper_arm_com: float = 0.0
    q_min: tuple = (-30.0 * _DEG, 0.0)
    q_max: tuple = (140.0 * _DEG, 160.0 * _DEG)
    joint_damping: float = 0.1
    timestep: float = 0.005
    integrator: str = "Euler"
    muscle_range: tuple = (0.75, 1.05)
    timeconst: tuple = (0.01, 0.04)
    peak_force: tuple | None = None
    motor_noise: float = 0.0

    def __post_init__(self):
        if not isinstance(self.kawato, KawatoParams):
            raise TypeError(f"MujocoParams.kawato must be KawatoParams, "
                            f"got {type(self.kawato).__name__}")
        if self.forearm_com is not None:
            self._coerce_reals(("forearm_com",), low=0.0, low_open=True)
        self._coerce_reals(("upper_arm_com",), low=0.0)
        self._coerce_joint_limits()
        self._coerce_reals(("joint_damping",), low=0.0)
        self._coerce_reals(("timestep",), low=0.0, low_open=True, high=0.005)
        check_choice(self.integrator, "MujocoParams.integrator", INTEGRATORS)
        rng = as_float_array(self.muscle_range, "MujocoParams.muscle_range", shape=(2,))
        if not 0.5 < rng[0] < rng[1] < 1.6:
            raise ValueError(f"MujocoParams.muscle_range must satisfy 0.5 < lo < hi < 1.6 "
                             f"(MuJoCo lmin, lmax), got {tuple(rng)}")
        self._set("muscle_range", tuple(rng.tolist()))
        tc = as_float_array(self.timeconst, "MujocoParams.timeconst", shape=(2,))
        if np.any(tc <= 0):
            raise ValueError(f"MujocoParams.timeconst must be positive, got {tuple(tc)}")
        self._set("timeconst", tuple(tc.tolist()))
        if self.peak_force is not None:
            f0 = as_float_array(self.peak_force, "MujocoParams.peak_force", shape=(6,))
            if np.any(f0 <= 0):
                raise ValueError(f"MujocoParams.peak_force must be positive, got {tuple(f0)}")
            self._set("peak_force", tuple(f0.tolist()))
        self._coerce_reals(("motor_noise",), low=0.0)
        mujoco_inertials(self.kawato.rigid_body(), self.forearm_com, self.upper_arm_com,
                         self.kawato.m1)  # raises if infeasible

    @property
    def q0(self) -> tuple:
        """Standard posture [rad] (from ``kawato``)."""
        return self.kawato.q0

    @property
    def l1(self) -> float:
        """Upper-arm length [m] (from ``kawato``)."""
        return self.kawato.l1

    @property
    def l2(self) -> float:
        """Forearm length to the hand site [m] (from ``kawato``)."""
        return self.kawato.l2

    def rigid_body(self) -> RigidBody2Link:
        """The analytic rigid body whose M(q) and kinematics the MJCF reproduces (B = 0)."""
        kp = self.kawato
        return RigidBody2Link(kp.I1, kp.I2, kp.m2, kp.l1, kp.l2, kp.s2)

    @property
    def preset(self) -> str:
        """Label of the Kawato preset the model is built from."""
        return self.kawato.preset


def mujoco_inertials(rigid_body: RigidBody2Link, forearm_com=None, upper_arm_com=0.0,
                     upper_arm_mass=1.0) -> dict:
    """Body masses, centres of mass and inertias reproducing M(q) of the analytic arm.

    MuJoCo's planar 2-link inertia is M11 = J1 + J2 + m2' (l1^2 + 2 l1 c2 cos q2),
    M12 = J2 + m2' l1 c2 cos q2, M22 = J2 + m2' c2^2 with J the centroidal inertias
    about z (upper arm J1 includes m1' c1^2), so matching a1, a2, a3 needs
    m2' c2 = a2 / l1, J2 = a3 - m2' c2^2 > 0 and J1 = a1 - a3 - m2' l1^2 - m1' c1^2 > 0.
    That holds for a2 l1 / (a1 - a3) < c2 < a3 l1 / a2; Kawato's own s2 = 0.21 m lies
    outside (m2 s2^2 = 0.0635 > I2 = 0.0588), so c2 is chosen inside and m2' follows.

    Parameters
    ----------
    rigid_body : RigidBody2Link
        The analytic rigid body (I1, I2 about the joints, m2, l1, s2).
    forearm_com : float, optional
        c2 [m]; default the midpoint of the feasible interval.
    upper_arm_com : float, default=0.0
        c1 [m].
    upper_arm_mass : float, default=1.0
        m1' [kg] (irrelevant to the dynamics when c1 = 0).

    Returns
    -------
    dict
        ``mass`` (2,) [kg], ``com`` (2,) [m] along each link, ``izz`` (2,) centroidal
        inertias about z [kg m^2], ``forearm_com_interval`` (2,) [m] and ``a`` (a1, a2, a3).

    Raises
    ------
    ValueError
        If the requested centres of mass give a non-positive body inertia.

    Examples
    --------
    >>> import arm_models
    >>> m = mujoco_inertials(arm_models.KawatoParams().rigid_body(), upper_arm_mass=1.59)
    >>> [round(float(v), 4) for v in (*m["forearm_com_interval"], m["com"][1], m["mass"][1])]
    [0.1535, 0.1944, 0.174, 1.7382]
    """
    a1, a2, a3 = rigid_body.inertia_constants
    l1 = rigid_body.l1
    lo, hi = a2 * l1 / (a1 - a3), a3 * l1 / a2
    if not lo < hi:
        raise ValueError(f"no physically consistent MuJoCo forearm exists for a = "
                         f"({a1:.5g}, {a2:.5g}, {a3:.5g}) (need a2^2 < a3 (a1 - a3))")
    c2 = 0.5 * (lo + hi) if forearm_com is None else float(forearm_com)
    if not lo < c2 < hi:
        raise ValueError(f"forearm_com must lie in ({lo:.5f}, {hi:.5f}) m so that both body "
                         f"inertias are positive, got {c2}")
    m2 = a2 / (l1 * c2)
    j2 = a3 - m2 * c2 * c2
    j1 = a1 - a3 - m2 * l1 * l1 - upper_arm_mass * upper_arm_com ** 2
    if j1 <= 0:
        raise ValueError(f"upper_arm_com = {upper_arm_com} m leaves a non-positive upper-arm "
                         f"inertia ({j1:.4g} kg m^2); move it closer to the shoulder")
    return {"mass": np.array([upper_arm_mass, m2]), "com": np.array([upper_arm_com, c2]),
            "izz": np.array([j1, j2]), "forearm_com_interval": np.array([lo, hi]),
            "a": (a1, a2, a3)}


def tendon_length_ranges(moment_arms, q_min, q_max) -> np.ndarray:
    """Fixed-tendon length interval l = -A q over the joint box, (6, 2) [m]."""
    coef = -np.asarray(moment_arms, dtype=np.float64)
    lo = np.minimum(coef * np.asarray(q_min), coef * np.asarray(q_max)).sum(axis=1)
    hi = np.maximum(coef * np.asarray(q_min), coef * np.asarray(q_max)).sum(axis=1)
    return np.stack([lo, hi], axis=1)


def _gain_prm(muscle_range, force):
    # MuJoCo's muscle gain/bias parameters with its defaults for scale, lmin, lmax,
    # vmax, fpmax, fvmax (XMLreference, actuator/muscle)
    return np.array([muscle_range[0], muscle_range[1], force, 200.0, 0.5, 1.6, 1.5, 1.3, 1.2])


def calibrated_peak_forces(params: MujocoParams) -> np.ndarray:
    """Peak forces F0 (6,) [N] matching Kawato's single-muscle torques at q0.

    For muscle i alone at u = 1 the Kawato arm's torque at (q0, qdot = 0) is
    A_i dT_i with dT_i = T_i(e_i) - T_i(0) (the antagonists' resting tensions cancel
    at the equilibrium q0). MuJoCo's fully active isometric muscle gives
    A_i F0_i FL(L_i(q0)) (no passive force below optimal length), so
    F0_i = dT_i / FL(L_i(q0)), with FL evaluated by ``mujoco.mju_muscleGain``.
    """
    import mujoco

    kp = params.kawato
    arm = KawatoArm(kp)
    q0 = np.asarray(kp.q0)
    dT = np.array([arm.muscle_tensions(q0, [0.0, 0.0], np.eye(6)[i])[i] for i in range(6)])
    dT -= arm.muscle_tensions(q0, [0.0, 0.0], np.zeros(6))
    lr = tendon_length_ranges(kp.moment_arms, params.q_min, params.q_max)
    length = -np.asarray(kp.moment_arms) @ q0
    fl = np.array([-mujoco.mju_muscleGain(length[i], 0.0, lr[i], 1.0,
                                          _gain_prm(params.muscle_range, 1.0))
                   for i in range(6)])
    if np.any(dT <= 0) or np.any(fl <= 0):
        raise ValueError("cannot calibrate peak forces: a Kawato muscle gives no pull at q0 "
                         "or q0 is outside the muscles' force-length range; pass peak_force")
    return dT / fl


def build_mjcf(params: MujocoParams) -> str:
    """The shipped MJCF with every parameter-dependent attribute set from ``params``.

    Returns
    -------
    str
        MJCF XML text, loadable with ``mujoco.MjModel.from_xml_string``.
    """
    text = resources.files("arm_models").joinpath("assets", ASSET).read_text()
    root = ET.fromstring(text)
    kp = params.kawato
    rb = kp.rigid_body()
    inert = mujoco_inertials(rb, params.forearm_com, params.upper_arm_com, kp.m1)
    f0 = np.asarray(params.peak_force if params.peak_force is not None
                    else calibrated_peak_forces(params))
    lr = tendon_length_ranges(kp.moment_arms, params.q_min, params.q_max)
    fmt = lambda *vals: " ".join(repr(float(v)) for v in vals)  # noqa: E731

    opt = root.find("option")
    opt.set("timestep", fmt(params.timestep))
    opt.set("integrator", params.integrator)
    root.find("default/muscle").set("timeconst", fmt(*params.timeconst))
    root.find("default/muscle").set("range", fmt(*params.muscle_range))
    upper = root.find(".//body[@name='upper_arm']")
    fore = upper.find("body[@name='forearm']")
    fore.set("pos", fmt(rb.l1, 0, 0))
    for i, (body, length) in enumerate(((upper, rb.l1), (fore, rb.l2))):
        joint = body.find("joint")
        joint.set("range", fmt(params.q_min[i] / _DEG, params.q_max[i] / _DEG))
        joint.set("damping", fmt(params.joint_damping))
        izz = inert["izz"][i]
        # only Izz acts on hinges about z; the other axes just satisfy the triangle rule
        body.find("inertial").set("pos", fmt(inert["com"][i], 0, 0))
        body.find("inertial").set("mass", fmt(inert["mass"][i]))
        body.find("inertial").set("diaginertia", fmt(0.05 * izz, izz, izz))
        body.find("geom").set("fromto", fmt(0, 0, 0, length, 0, 0))
    fore.find("site[@name='hand']").set("pos", fmt(rb.l2, 0, 0))

    A = np.asarray(kp.moment_arms)
    for i, name in enumerate(MUSCLE_NAMES):
        tendon = root.find(f"tendon/fixed[@name='{name}']")
        for child in list(tendon):
            tendon.remove(child)
        if not np.any(A[i]):
            raise ValueError(f"muscle {name} has zero moment arms; a tendon needs a joint")
        for j, joint in enumerate(("shoulder", "elbow")):
            if A[i, j] != 0.0:
                ET.SubElement(tendon, "joint", joint=joint, coef=fmt(-A[i, j]))
        act = root.find(f"actuator/muscle[@name='{name}']")
        act.set("force", fmt(f0[i]))
        act.set("lengthrange", fmt(*lr[i]))
    return ET.tostring(root, encoding="unicode")


def load_model(xml: str):
    """Compile MJCF text to an ``MjModel`` with the package's post-compile settings.

    Activations are clamped to [0, 1] and MuJoCo's auto-reset on divergence is
    switched off, so that a diverging step shows up as non-finite values (which
    :class:`MujocoArm` turns into an error) instead of a silently reset state.
    """
    import mujoco

    model = mujoco.MjModel.from_xml_string(xml)
    model.actuator_actlimited[:] = 1
    model.actuator_actrange[:] = (0.0, 1.0)
    autoreset = getattr(mujoco.mjtDisableBit, "mjDSBL_AUTORESET", None)
    if autoreset is not None:
        model.opt.disableflags |= int(autoreset)
    return model


def passive_muscle_energy(lengths, lengthrange, peak_force, muscle_range):
    """Elastic energy stored in MuJoCo's passive muscle element (..., 6) [J].

    The integral over tendon length of MuJoCo's passive force (zero below optimal
    length, half-quadratic up to b = (1 + lmax)/2, then linear; fpmax = 1.3,
    lmax = 1.6), i.e. the potential whose negative gradient is the passive pull.
    """
    lr = np.asarray(lengthrange)
    L0 = (lr[:, 1] - lr[:, 0]) / (muscle_range[1] - muscle_range[0])
    L = muscle_range[0] + (lengths - lr[:, 0]) / L0
    b, fpmax = 0.5 * (1.0 + 1.6), 1.3
    x = (L - 1.0) / (b - 1.0)
    quad = (b - 1.0) * np.clip(x, 0.0, 1.0) ** 3 / 6.0
    xl = np.maximum(x - 1.0, 0.0)
    lin = (b - 1.0) * (0.5 * xl + 0.5 * xl * xl)
    return np.asarray(peak_force) * fpmax * L0 * (quad + lin)
