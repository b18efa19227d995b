r"""MuJoCo as the plant: :class:`MujocoPlant`, for model-plant mismatch beyond mass scales.

The controller computes its law on a rigid-body model (:math:`M\dot v + Cv + G = \tau`); the
MuJoCo plant simulates the same arm with what that model leaves out, when asked:

* viscous **damping** :math:`b\,\dot q` [N m s/rad] (MuJoCo ``dof_damping``);
* Coulomb **friction** [N m] as MuJoCo's ``frictionloss``: a soft constraint solved at every
  stage, which holds a joint (up to a slow creep) while the torque is below the friction
  level and opposes its motion with that torque when it slides;
* **armature** [kg m²] added to the diagonal of M (a rotor's inertia times its gear ratio
  squared);
* **actuator limits** [N m]: the plant's motors clamp the input (the controller does not
  know it, and the recorded torque is the command);
* **contacts** with a floor plane and between links (collision geometry of the
  description), and the joint position limits as MuJoCo limit constraints;
* MuJoCo's integrators: RK4 (``"rk4"``), semi-implicit Euler (``"euler"``, damping
  implicit) and its implicit schemes (``"implicit"``, ``"implicitfast"``).

With none of them (the default), MuJoCo's M and :math:`C\dot q + G` equal Pinocchio's to
round-off, and a closed-loop run gives the trajectory of the Pinocchio plant
(:mod:`tsmc_pin.experiments.mujoco_check` measures both).

**Building.** From a :class:`~tsmc_pin.PinocchioModel` (a URDF or xacro read by tsmc_pin:
its checks, locked and mimic joints, mass scales, ``package://`` folders): the MuJoCo model
is written from the Pinocchio model (:func:`~.mujoco_model.spec_from_pinocchio`), never from
the file by MuJoCo's own URDF reader. From an MJCF file (:meth:`MujocoPlant.from_mjcf`):
MuJoCo compiles the file as the description reader checks it, and the plant's Pinocchio
model is written from the compiled model (:func:`tsmc_pin.descriptions.mjcf.
pinocchio_from_mujoco`), so the controller can use it as its nominal model.

**Inputs within a step.** MuJoCo's RK4 holds ``qfrc_applied`` (and ``ctrl``) over its four
stages: the torque held over the step is the zero-order hold of the loop. A disturbance, or
a control re-evaluated at every stage (``control="continuous"``), must change the input from
stage to stage: it is written at each stage by MuJoCo's control callback (``mjcb_control``,
called before each stage's dynamics), so the plant samples its inputs where the Pinocchio
plant does (:meth:`MujocoPlant.fractions`) and gives the same numbers. The callback is
process-wide in MuJoCo: it is set for the duration of each such step only, under a lock,
and calls only the handler of its own ``MjData`` (see ``_StageHook``). While it is set,
MuJoCo's Python bindings cannot compile a model in another thread; the plant's own builds
wait for the lock, other code should not compile MuJoCo models in a thread while a
disturbed run steps in another. Runs without a disturbance and with the torque held never
set it.

**What stays visible.** MuJoCo's automatic reset of a diverged state is off, so the loop's
divergence check reports it (:class:`~tsmc_pin.errors.SimulationDiverged`); MuJoCo's warnings
go to :mod:`logging` (logger ``tsmc_pin.simulation.mujoco_plant``) instead of a
``MUJOCO_LOG.TXT`` in the current folder.

``mujoco`` is imported when a plant is built, not with this module
(``pip install "tsmc_pin[mujoco]"``).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import as_finite
from ..descriptions import mjcf
from ..descriptions.reading import read_description
from ..errors import ModelError, ParameterError, UrdfError
from ..models.base import FloatArray
from ..models.pinocchio_model import PinocchioModel
from . import mujoco_model
from .integrators import Scheme, StageControl, Stepper, declare_scheme
from .options import SimulationOptions
from .plant import Plant

logger = logging.getLogger(__name__)

#: The plant's integrators and MuJoCo's names for them (``mjtIntegrator``).
MUJOCO_INTEGRATORS: dict[str, str] = {
    "rk4": "mjINT_RK4",
    "euler": "mjINT_EULER",
    "implicit": "mjINT_IMPLICIT",
    "implicitfast": "mjINT_IMPLICITFAST",
}
#: The contacts a plant can be asked for.
CONTACTS: tuple[str, ...] = ("floor", "self")
#: Which MuJoCo dynamics call of a step is which stage of the loop's fractions: RK4 calls the
#: dynamics at t, t + h/2, t + h/2, t + h (fractions 0, 1/2, 1/2, 1); the others once.
_RK4_STAGES = (0, 1, 1, 2)

declare_scheme(
    Scheme(
        "implicit",
        (0.0,),
        1,
        "MuJoCo's implicit-in-velocity Euler (damping, actuators and Coriolis implicit)",
        "MuJoCo plant",
    )
)
declare_scheme(
    Scheme(
        "implicitfast",
        (0.0,),
        1,
        "MuJoCo's implicitfast Euler (damping and actuators implicit, no Coriolis derivative)",
        "MuJoCo plant",
    )
)

#: A value per joint: one for every joint, one per joint in the model's order, or a mapping
#: from joint name to value (the joints not named get the neutral value).
PerJoint = float | Sequence[float] | Mapping[str, float]


def import_mujoco() -> Any:
    """The :mod:`mujoco` module, with MuJoCo's warnings sent to :mod:`logging`.

    Raises:
        ModelError: If mujoco is not installed.
    """
    try:
        import mujoco
    except ImportError as err:
        raise ModelError(
            f"the MuJoCo plant needs the mujoco package, which cannot be imported ({err})",
            hint='pip install "tsmc_pin[mujoco]"',
        ) from None
    _route_warnings(mujoco)
    return mujoco


def _route_warnings(mujoco: Any) -> None:
    """MuJoCo's default warning handler appends to ``MUJOCO_LOG.TXT`` in the current folder;
    send its warnings to logging instead (a process-wide hook: a handler already set by the
    application is kept)."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_log_warning)


def _log_warning(text: str) -> None:
    logger.warning("MuJoCo: %s", text.strip())


@dataclass(frozen=True)
class MujocoOptions:
    """What the MuJoCo plant adds to the rigid-body model the controller knows.

    A per-joint value (:data:`PerJoint`) is one number for every joint, a sequence in the
    model's joint order, or a mapping from joint name to value (other joints: 0, or no limit).

    Attributes:
        damping: Viscous damping added per joint, in [N m s/rad] (or [N s/m]).
        friction: Coulomb friction added per joint, in [N m] (or [N]): MuJoCo's
            ``frictionloss``, a soft constraint (a held joint creeps slowly).
        armature: Inertia added to each joint's diagonal of M, in [kg m²] (a rotor's inertia
            times its gear ratio squared).
        actuator_limits: Largest torque the plant's motors apply, in [N m], per joint
            (``inf``: no limit). None: the description's efforts when ``description`` is
            set, else none. The limit clamps the whole input of the plant (the torque plus
            any disturbance), which the controller does not see.
        description: Also apply the description's own damping and friction (URDF
            ``<dynamics damping friction>``, MJCF ``damping``, ``frictionloss``) and, unless
            ``actuator_limits`` is given, its efforts as actuator limits. The description's
            armature (MJCF) is always applied: it is part of the inertia both engines use.
        contacts: Which contacts to simulate: ``"floor"`` (a plane at ``floor_height``
            that every link touches), ``"self"`` (links with one another, not with their
            parent); none by default.
        floor_height: Height of the floor plane in [m], in the base frame.
        joint_limits: Enforce the description's position limits (MuJoCo limit constraints).
        stage_inputs: Write the inputs that change within a step (a disturbance, a control
            re-evaluated at each stage) at each RK4 stage through MuJoCo's control callback,
            as the Pinocchio plant samples them (the default). False: sample them once per
            step and hold them (no callback: about 9 µs a step less; the disturbance is then
            a zero-order hold, and ``control="continuous"`` is refused).

    Raises:
        ParameterError: If a value is not finite and non-negative (actuator limits: > 0),
            or a contact is not one of :data:`CONTACTS`.
    """

    damping: PerJoint = 0.0
    friction: PerJoint = 0.0
    armature: PerJoint = 0.0
    actuator_limits: PerJoint | None = None
    description: bool = False
    contacts: tuple[str, ...] = ()
    floor_height: float = 0.0
    joint_limits: bool = False
    stage_inputs: bool = True

    def __post_init__(self) -> None:
        for name in ("damping", "friction", "armature", "actuator_limits"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _per_joint_value(name, value))
        contacts = (self.contacts,) if isinstance(self.contacts, str) else self.contacts
        try:
            contacts = tuple(sorted(set(contacts)))
        except TypeError:
            raise ParameterError("contacts", self.contacts, " and ".join(CONTACTS)) from None
        for contact in contacts:
            if contact not in CONTACTS:
                raise ParameterError("contacts", contact, " or ".join(map(repr, CONTACTS)))
        object.__setattr__(self, "contacts", contacts)
        object.__setattr__(self, "floor_height", as_finite("floor_height", self.floor_height))
        for name in ("description", "joint_limits", "stage_inputs"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(name, getattr(self, name), "True or False")

    def per_joint(self, name: str, joints: Sequence[str]) -> FloatArray:
        """The field ``name`` as one value per joint of ``joints``.

        Raises:
            ParameterError: If a sequence has the wrong size or a mapping names no joint.
        """
        value = getattr(self, name)
        neutral = np.inf if name == "actuator_limits" else 0.0
        if value is None:
            return np.full(len(joints), neutral)
        if isinstance(value, Mapping):
            out = np.full(len(joints), neutral)
            for key, item in value.items():
                if key not in joints:
                    raise ParameterError(name, key, "a joint name: " + ", ".join(joints))
                out[list(joints).index(key)] = item
            return out
        array = np.asarray(value, dtype=np.float64)
        if array.ndim == 0:
            return np.full(len(joints), float(array))
        if array.shape != (len(joints),):
            raise ParameterError(name, value, f"one value or {len(joints)} (one per joint)")
        return array.copy()

    @property
    def mismatch(self) -> bool:
        """Whether the plant differs from the rigid-body model (anything asked for)."""
        return (
            any(self._nonzero(n) for n in ("damping", "friction", "armature"))
            or self.actuator_limits is not None
            or self.description
            or bool(self.contacts)
            or self.joint_limits
        )

    def _nonzero(self, name: str) -> bool:
        value = getattr(self, name)
        values = value.values() if isinstance(value, Mapping) else np.ravel(value)
        return any(float(v) != 0.0 for v in values)

    def replace(self, **changes: Any) -> MujocoOptions:
        """A copy with some fields changed (checked again)."""
        return dataclasses.replace(self, **changes)


def _per_joint_value(name: str, value: Any) -> Any:
    """Check a per-joint value (sizes are checked against the arm later)."""
    low = "> 0" if name == "actuator_limits" else ">= 0"
    allowed = f"finite numbers {low} (one, one per joint, or joint name -> value)"
    if name == "actuator_limits":
        allowed = "numbers > 0 (inf: no limit; one, one per joint, or joint name -> value)"

    def check(item: Any) -> float:
        if isinstance(item, bool):
            raise ParameterError(name, value, allowed)
        try:
            number = float(item)
        except (TypeError, ValueError):
            raise ParameterError(name, value, allowed) from None
        ok = number > 0 if name == "actuator_limits" else number >= 0
        finite = np.isfinite(number) or (name == "actuator_limits" and number == np.inf)
        if not (ok and finite):
            raise ParameterError(name, value, allowed)
        return number

    if isinstance(value, Mapping):
        if not all(isinstance(key, str) for key in value):
            raise ParameterError(name, value, "joint names as keys")
        return {key: check(item) for key, item in value.items()}
    if isinstance(value, str):
        raise ParameterError(name, value, allowed)
    array = np.asarray(value, dtype=object)
    if array.ndim == 0:
        return check(value)
    if array.ndim != 1:
        raise ParameterError(name, value, allowed)
    return tuple(check(item) for item in array)


class MujocoPlant(Plant):
    """A MuJoCo model of the arm as the plant of :func:`tsmc_pin.simulate`.

    Args:
        model: The arm as tsmc_pin loaded it (a :class:`~tsmc_pin.PinocchioModel`, masses
            scaled as the plant should have them); it is the plant's :attr:`model` (sizes,
            joint names, configuration space of the run).
        options: What the plant adds (:class:`MujocoOptions`); or give its fields as
            keywords: ``MujocoPlant(model, damping=0.5, friction={"joint1": 1.0})``.

    Raises:
        ModelError: If mujoco is missing, the model is not a PinocchioModel of revolute,
            continuous and prismatic joints, or MuJoCo refuses it.
        ParameterError: If an option is refused (see :class:`MujocoOptions`).
        UrdfError: If contacts are asked for and the collision geometry is refused.
    """

    integrators = tuple(MUJOCO_INTEGRATORS)

    def __init__(
        self, model: PinocchioModel, options: MujocoOptions | None = None, **changes: Any
    ) -> None:
        if not isinstance(model, PinocchioModel):
            raise ModelError(
                f"a MuJoCo plant is built from a PinocchioModel, got {type(model).__name__}"
            )
        settings = _settings(options, changes)
        mujoco = import_mujoco()
        spec = mujoco_model.spec_from_pinocchio(model.model)
        if settings.contacts:
            mujoco_model.add_collision_geometry(spec, model)
        self._build(mujoco, model, spec, settings, model.effort_limits)

    @classmethod
    def from_mjcf(
        cls,
        path: str | Path,
        options: MujocoOptions | None = None,
        *,
        joints: Sequence[str] | None = None,
        package_dirs: Sequence[str | Path] | None = None,
        **changes: Any,
    ) -> MujocoPlant:
        """A plant of an arm described in MJCF; its :attr:`model` is the controller's model.

        MuJoCo compiles the file (its defaults, inertias from geometry, meshes); the plant's
        :class:`~tsmc_pin.PinocchioModel` is written from the compiled model, so both
        engines have the same dynamics. The file's actuators are removed (a position servo
        would add its own forces) and their force ranges kept as the description's efforts.
        The file is read by the description reader (:func:`tsmc_pin.descriptions.mjcf.
        read_mjcf`: its includes and meshes only inside the allowed folders, handed to MuJoCo
        from memory), and its Pinocchio model written by
        :func:`tsmc_pin.descriptions.mjcf.pinocchio_from_mujoco`.

        Args:
            path: The MJCF file.
            options: As for :class:`MujocoPlant`.
            joints: The arm's joints; default: every joint of the file (all must be hinges
                or slides). Other jointed bodies (a scene's objects) move on their own.
            package_dirs: Folders the file's includes and meshes may also be in.
            **changes: Fields of :class:`MujocoOptions`.

        Raises:
            UrdfError: If the description reader refuses the file (see docs/refuses.md).
            ModelError: If MuJoCo refuses the file, it has equality constraints or tendons,
                or a joint that is not a hinge or slide.
        """
        settings = _settings(options, changes)
        mujoco = import_mujoco()
        spec = _read_mjcf(mujoco, path, package_dirs)
        compiled = _compile(spec)
        if compiled.neq or compiled.ntendon:
            raise ModelError(
                f"{path}: the MJCF has {compiled.neq} equality constraints and "
                f"{compiled.ntendon} tendons; the MuJoCo plant simulates a free tree of "
                "hinge and slide joints"
            )
        kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        if joints is None:
            joints = [compiled.joint(i).name for i in range(compiled.njnt)]
            joints = [n for i, n in enumerate(joints) if int(compiled.jnt_type[i]) in kinds]
        joint_type = mujoco.mjtObj.mjOBJ_JOINT
        for name in joints:
            if mujoco.mj_name2id(compiled, joint_type, name) < 0:
                raise ModelError(f"{path}: no joint named {name!r} in the MJCF")
        if not joints:
            raise ModelError(f"{path}: the MJCF has no hinge or slide joint")
        try:
            built = mjcf.pinocchio_from_mujoco(compiled, joints)
        except UrdfError as err:
            raise ModelError(f"{path}: {err.reason}") from None
        pmodel = PinocchioModel(built, urdf_path=Path(path), description_format="mjcf")
        efforts = pmodel.effort_limits  # the actuators' (mjcf.actuator_efforts)
        for actuator in list(spec.actuators):
            spec.delete(actuator)
        plant = cls.__new__(cls)
        plant._build(mujoco, pmodel, spec, settings, efforts)
        return plant

    # Building.

    def _build(
        self,
        mujoco: Any,
        model: PinocchioModel,
        spec: Any,
        settings: MujocoOptions,
        efforts: FloatArray,
    ) -> None:
        self.model = model
        self.options = settings
        self.mujoco_version = str(mujoco.__version__)
        joints = _dof_joints(model)
        if "floor" in settings.contacts:
            mujoco_model.add_floor(spec, settings.floor_height)
        if "self" in settings.contacts:
            mujoco_model.exclude_base_contacts(spec)
        limits = settings.per_joint("actuator_limits", joints)
        if settings.actuator_limits is None and settings.description:
            limits = np.asarray(efforts, dtype=np.float64).copy()
        self.actuator_limits = limits
        actuated = bool(np.any(np.isfinite(limits)))
        if actuated:  # motors (gear 1) in the model's dof order: ctrl[i] is dof i's torque
            for joint in joints:
                motor = spec.add_actuator()
                motor.name = f"tsmc_motor_{joint}"
                motor.target = joint
                motor.trntype = mujoco.mjtTrn.mjTRN_JOINT
                motor.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        m = _compile(spec)
        # Passive forces are what the options say: none of the description's unless asked.
        pm = model.model
        description_damping = np.array(pm.damping) if settings.description else 0.0
        description_friction = np.array(pm.friction) if settings.description else 0.0
        coordinates = _Coordinates(mujoco, m, model)
        dofs = coordinates.dof_index
        m.body_gravcomp[:] = 0.0
        m.jnt_stiffness[:] = 0.0
        m.dof_damping[:] = 0.0
        if hasattr(m, "dof_dampingpoly"):
            m.dof_dampingpoly[:] = 0.0
        m.dof_frictionloss[:] = 0.0
        if not settings.description and hasattr(m, "jnt_actfrclimited"):
            m.jnt_actfrclimited[:] = 0
        self.damping = description_damping + settings.per_joint("damping", joints)
        self.friction = description_friction + settings.per_joint("friction", joints)
        self.armature = settings.per_joint("armature", joints)
        m.dof_damping[dofs] = self.damping
        m.dof_frictionloss[dofs] = self.friction
        m.dof_armature[dofs] += self.armature
        if actuated:
            for i, limit in enumerate(limits):
                m.actuator_forcelimited[i] = int(np.isfinite(limit))
                m.actuator_forcerange[i] = (-limit, limit) if np.isfinite(limit) else (0.0, 0.0)
        m.opt.gravity[:] = np.array(pm.gravity.linear, dtype=float)
        flags = mujoco.mjtDisableBit
        m.opt.disableflags |= int(flags.mjDSBL_AUTORESET)  # a diverged state stays diverged
        if not settings.contacts:
            m.opt.disableflags |= int(flags.mjDSBL_CONTACT)
        if not settings.joint_limits:
            m.opt.disableflags |= int(flags.mjDSBL_LIMIT)
        _contact_groups(mujoco, m, settings.contacts)
        data = mujoco.MjData(m)
        mujoco.mj_setConst(m, data)  # constants that depend on the armature
        self._mujoco = mujoco
        self._m = m
        self._data = data
        self._coordinates = coordinates
        self._actuated = actuated

    # The seam.

    @property
    def mj_model(self) -> Any:
        """The compiled :class:`mujoco.MjModel` (each run steps its own copy)."""
        return self._m

    def fractions(self, options: SimulationOptions) -> tuple[float, ...]:
        """RK4: the input at t, t + h/2 and t + h (written at each stage by the control
        callback when it changes within the step), unless ``stage_inputs`` is off; the
        others, and RK4 without ``stage_inputs``: at t, held over the step."""
        staged = options.integrator == "rk4" and self.options.stage_inputs
        return (0.0, 0.5, 1.0) if staged else (0.0,)

    def check(self, options: SimulationOptions) -> None:
        """Refuse an integrator the plant does not offer, and per-stage control when the
        inputs are held (``stage_inputs=False``).

        Raises:
            ParameterError: For either.
        """
        super().check(options)
        if options.continuous and not self.options.stage_inputs:
            raise ParameterError(
                "control",
                options.control,
                "'zoh': this MuJoCo plant holds its inputs over each step",
                hint="build the plant with stage_inputs=True to re-evaluate the control at "
                "each RK4 stage",
            )

    def stepper(self, options: SimulationOptions) -> Stepper:
        mujoco = self._mujoco
        m = copy.copy(self._m)
        m.opt.timestep = options.dt
        m.opt.integrator = int(
            getattr(mujoco.mjtIntegrator, MUJOCO_INTEGRATORS[options.integrator])
        )
        d = mujoco.MjData(m)
        stages = _RK4_STAGES if options.integrator == "rk4" else (0,)
        contacts = bool(self.options.contacts)
        return _stepper(mujoco, m, d, self._coordinates, self._actuated, stages, contacts)

    def describe(self) -> dict[str, Any]:
        def listed(values: FloatArray) -> list[float | None]:
            return [float(v) if np.isfinite(v) else None for v in values]

        return {
            "plant": f"MuJoCo {self.mujoco_version} plant of {self.model!r}",
            "plant_masses": [float(m) for m in self.model.masses],
            "plant_engine": {
                "engine": "mujoco",
                "version": self.mujoco_version,
                "damping": listed(self.damping),
                "friction": listed(self.friction),
                "armature_added": listed(self.armature),
                "actuator_limits": listed(self.actuator_limits),
                "description": self.options.description,
                "contacts": list(self.options.contacts),
                "floor_height": self.options.floor_height if self.options.contacts else None,
                "joint_limits": self.options.joint_limits,
                "stage_inputs": self.options.stage_inputs,
            },
        }

    # Dynamics, for the cross-check.

    def mass_and_bias(self, q: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        """MuJoCo's M(q) (with the armature) and bias ``C(q, v) v + G(q)`` (``qfrc_bias``)
        at the model's ``(q, v)``, in its dof order.

        Raises:
            ModelError: If ``q`` or ``v`` has the wrong size.
        """
        self.model.check_state(np.asarray(q), np.asarray(v))
        mujoco, m, d = self._mujoco, self._m, self._data
        coordinates = self._coordinates
        coordinates.load(d, np.asarray(q, dtype=np.float64), np.asarray(v, dtype=np.float64))
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        full = np.zeros((m.nv, m.nv))
        try:
            mujoco.mj_fullM(m, d, full)
        except TypeError:  # mujoco < 4: mj_fullM(m, dst, M)
            mujoco.mj_fullM(m, full, d.qM)
        dofs = coordinates.dof_index
        return full[np.ix_(dofs, dofs)], np.array(d.qfrc_bias[dofs])

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        del state["_mujoco"], state["_data"]  # a module does not pickle; data is rebuilt
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._mujoco = import_mujoco()
        self._data = self._mujoco.MjData(self._m)

    def __repr__(self) -> str:
        return f"MujocoPlant({self.model!r})"


def _settings(options: MujocoOptions | None, changes: Mapping[str, Any]) -> MujocoOptions:
    known = {f.name for f in fields(MujocoOptions)}
    for key in changes:
        if key not in known:
            raise ParameterError("MuJoCo plant option", key, ", ".join(sorted(known)))
    base = MujocoOptions() if options is None else options
    if not isinstance(base, MujocoOptions):
        raise ParameterError("options", options, "a MujocoOptions")
    return base.replace(**changes) if changes else base


def _dof_joints(model: PinocchioModel) -> list[str]:
    """The joint of each degree of freedom, in the model's dof order."""
    names = []
    for joint_id, joint in enumerate(model.model.joints[1:], start=1):
        names.extend([str(model.model.names[joint_id])] * joint.nv)
    return names


def _compile(spec: Any) -> Any:
    try:
        with _HOOK.lock:  # not while a staged step has MuJoCo's callback set
            return spec.compile()
    except (ValueError, RuntimeError) as err:
        raise ModelError(f"MuJoCo refuses the model: {' '.join(str(err).split())}") from None


def _read_mjcf(mujoco: Any, path: str | Path, package_dirs: Any) -> Any:
    """An MjSpec of an MJCF file as the description reader checks it (files from memory).

    Raises:
        UrdfError: If the reader refuses the file, or it is not MJCF.
        ModelError: If MuJoCo refuses it.
    """
    file, root, found = read_description(path, package_dirs)
    if found != "mjcf":
        raise UrdfError(file, f"the file is {found}, not MJCF: build the plant with MujocoPlant")
    files = mjcf.read_mjcf(file, root, package_dirs)
    try:
        return mujoco.MjSpec.from_string(files.text, assets=files.assets)
    except (ValueError, RuntimeError) as err:
        raise ModelError(f"{file}: MuJoCo refuses the MJCF: {' '.join(str(err).split())}") from None


def _contact_groups(mujoco: Any, m: Any, contacts: tuple[str, ...]) -> None:
    """Which geoms collide: with ``"self"`` every pair MuJoCo does not filter; with only
    ``"floor"`` the links touch the floor and not each other (contype 2, conaffinity 1 never
    match one another; the floor's 1, 1 matches both)."""
    if not contacts or "self" in contacts:
        return
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "tsmc_floor")
    for geom in range(m.ngeom):
        if geom != floor:
            m.geom_contype[geom] = 2
            m.geom_conaffinity[geom] = 1


class _Coordinates:
    """The map between the model's state ``(q, v)`` and MuJoCo's ``(qpos, qvel)``.

    Joints are matched by name. A revolute or prismatic joint has ``qpos = q + qpos0``; a
    continuous joint has Pinocchio's ``(cos θ, sin θ)`` and MuJoCo's angle θ. ``identity``
    is set when the two states are the same vectors (no copy through index arrays).
    """

    def __init__(self, mujoco: Any, m: Any, model: PinocchioModel) -> None:
        pm = model.model
        line_q, line_qpos, circle_q, circle_qpos, dof_index = [], [], [], [], []
        for joint_id, joint in enumerate(pm.joints[1:], start=1):
            name = str(pm.names[joint_id])
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise ModelError(f"the MuJoCo model has no joint {name!r}")
            qpos, dof = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
            if joint.nq == 1:
                line_q.append(joint.idx_q)
                line_qpos.append(qpos)
            else:
                circle_q.append(joint.idx_q)
                circle_qpos.append(qpos)
            dof_index.append(dof)
        self.nq, self.nv = model.nq, model.nv
        self.line_q = np.array(line_q, dtype=np.intp)
        self.line_qpos = np.array(line_qpos, dtype=np.intp)
        self.offset = np.array(m.qpos0[self.line_qpos], dtype=np.float64)
        self.circle_q = np.array(circle_q, dtype=np.intp)
        self.circle_qpos = np.array(circle_qpos, dtype=np.intp)
        self.dof_index = np.array(dof_index, dtype=np.intp)
        n = self.nv
        self.identity = bool(
            not circle_q
            and m.nq == n
            and m.nv == n
            and np.array_equal(self.line_q, np.arange(n))
            and np.array_equal(self.line_qpos, np.arange(n))
            and np.array_equal(self.dof_index, np.arange(n))
            and not np.any(self.offset)
        )

    def load(self, d: Any, q: FloatArray, v: FloatArray) -> None:
        """Set MuJoCo's state to the model's ``(q, v)``."""
        qpos = d.qpos
        qpos[self.line_qpos] = q[self.line_q] + self.offset
        if len(self.circle_q):
            qpos[self.circle_qpos] = np.arctan2(q[self.circle_q + 1], q[self.circle_q])
        d.qvel[self.dof_index] = v

    def store(self, d: Any, x: FloatArray) -> None:
        """Write MuJoCo's state into ``x = (q, v)`` of the model."""
        qpos = d.qpos
        x[self.line_q] = qpos[self.line_qpos] - self.offset
        if len(self.circle_q):
            angle = qpos[self.circle_qpos]
            x[self.circle_q] = np.cos(angle)
            x[self.circle_q + 1] = np.sin(angle)
        x[self.nq :] = d.qvel[self.dof_index]


def _warn_initial_contacts(mujoco: Any, m: Any, d: Any) -> None:
    """Log the contacts of the state in ``d`` (a run that starts in contact)."""
    mujoco.mj_forward(m, d)
    if d.ncon == 0:
        return
    depths = [float(-d.contact[i].dist) for i in range(d.ncon)]
    deepest = int(np.argmax(depths))
    contact = d.contact[deepest]
    logger.warning(
        "MuJoCo plant: the initial state has %d contact(s), the deepest %.3g mm between %s "
        "and %s (lower the floor, floor_height, or start elsewhere)",
        d.ncon,
        1e3 * depths[deepest],
        m.geom(contact.geom1).name,
        m.geom(contact.geom2).name,
    )


class _StageHook:
    """MuJoCo's control callback during a staged step: at each dynamics stage of that step
    it calls the step's handler (and, for any other data, the callback the application
    set, if any).

    The callback is process-wide, and while one is set MuJoCo's Python bindings cannot
    compile a model (the compiler's internal data has no Python wrapper to call it with).
    So it is set for the duration of one ``mj_step`` only, under a lock that the plant's
    own compilations take too: staged steps of runs in several threads take turns.
    """

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.target: Any = None
        self.handler: Callable[[], None] | None = None
        self.previous: Any = None

    def __call__(self, m: Any, d: Any) -> None:
        if d is self.target:
            self.handler()  # type: ignore[misc]
        elif self.previous is not None:
            self.previous(m, d)

    def step(self, mujoco: Any, m: Any, d: Any, handler: Callable[[], None]) -> None:
        """``mj_step(m, d)`` with ``handler()`` called before each stage's dynamics."""
        with self.lock:
            current = mujoco.get_mjcb_control()
            self.previous = None if current is self else current
            self.target, self.handler = d, handler
            mujoco.set_mjcb_control(self)
            try:
                mujoco.mj_step(m, d)
            finally:
                mujoco.set_mjcb_control(self.previous)
                self.target = self.handler = self.previous = None


_HOOK = _StageHook()


def _stepper(
    mujoco: Any,
    m: Any,
    d: Any,
    coordinates: _Coordinates,
    actuated: bool,
    stages: tuple[int, ...],
    contacts: bool,
) -> Stepper:
    """The :class:`Stepper` of one run: ``x`` is loaded into MuJoCo, ``mj_step`` advances it
    (RK4's stages inside MuJoCo), and MuJoCo's state is written back into ``x``. With
    contacts, the first step logs the contacts of the initial state, if any."""
    nq, nv = coordinates.nq, coordinates.nv
    x = np.zeros(nq + nv)
    q, v = x[:nq], x[nq:]
    qpos, qvel = d.qpos, d.qvel
    # The input: the motors' controls (in dof order) or the applied joint forces.
    applied = d.ctrl if actuated else d.qfrc_applied
    dofs = coordinates.dof_index
    step_mujoco = mujoco.mj_step
    identity = coordinates.identity
    direct = identity or actuated  # the input is written as it is

    if identity:

        def load() -> None:
            qpos[:] = q
            qvel[:] = v

        def store(x_next: FloatArray) -> None:
            x_next[:nq] = qpos
            x_next[nq:] = qvel
            x[...] = x_next

    else:

        def load() -> None:
            coordinates.load(d, q, v)

        def store(x_next: FloatArray) -> None:
            coordinates.store(d, x_next)
            x[...] = x_next

    if contacts:  # check the initial state once, then step as without contacts
        plain_load = load

        def load() -> None:
            nonlocal load
            plain_load()
            _warn_initial_contacts(mujoco, m, d)
            load = plain_load

    def put(u: FloatArray) -> None:
        if direct:
            applied[:] = u
        else:
            applied[dofs] = u

    # The inputs of the stages of a staged step, and the stage the callback is at.
    stage_inputs: list[Any] = [None, None, None, None]
    count = [0]

    def held_at_stage() -> None:
        i = count[0]
        count[0] = i + 1
        put(stage_inputs[i])

    hook = _HOOK

    def step(x_next: FloatArray, u1: FloatArray, u2: Any = None, u4: Any = None) -> None:
        load()
        if u2 is None:  # one input held over the whole step
            put(u1)
            step_mujoco(m, d)
        else:  # RK4 with inputs at t, t + h/2 (twice) and t + h
            stage_inputs[0], stage_inputs[1], stage_inputs[2], stage_inputs[3] = u1, u2, u2, u4
            count[0] = 0
            hook.step(mujoco, m, d, held_at_stage)
        store(x_next)

    stage_x = np.zeros(nq + nv)
    stage_control: list[Any] = [None]

    def controlled_at_stage() -> None:
        i = count[0]
        count[0] = i + 1
        coordinates.store(d, stage_x)
        put(stage_control[0](stages[i], stage_x[:nq].copy(), stage_x[nq:].copy()))

    def controlled(x_next: FloatArray, control: StageControl) -> None:
        load()
        stage_control[0] = control
        count[0] = 0
        hook.step(mujoco, m, d, controlled_at_stage)
        store(x_next)

    return Stepper(x, step, controlled)
