"""A dynamics model of any fixed-base URDF arm, computed by Pinocchio."""

from __future__ import annotations

import functools
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .._validation import as_finite, as_vector
from ..descriptions.loading import load_description
from ..errors import ModelError, ParameterError, UrdfError
from .base import DynamicsModel, FloatArray
from .mimic import MIMIC, MimicCoupling, crba_forward_dynamics, has_mimic

logger = logging.getLogger(__name__)

#: The convention of the simulator's ABA calls (the plant of one run and of a lockstep batch):
#: ``WORLD`` does 11-12 % less work per call than Pinocchio's default ``LOCAL`` and is the one
#: ``pin.abaInParallel`` uses, so a batch on a shared plant computes the same numbers as a
#: single run. The two differ by rounding only (~1e-15 relative; docs/performance.md).
#: :meth:`PinocchioModel.forward_dynamics` keeps ``LOCAL``, whose rounding does not grow with
#: the bodies' distance from the origin (``verify`` checks it with tight tolerances).
ABA_CONVENTION = pin.Convention.WORLD


class PinocchioModel(DynamicsModel):
    """Rigid-body dynamics from Pinocchio's algorithms on a :class:`pinocchio.Model`.

    ``mass_matrix`` is CRBA, ``nonlinear_effects`` and ``gravity`` are RNEA (Pinocchio's
    ``nonLinearEffects`` and ``computeGeneralizedGravity``), ``coriolis_matrix`` is
    ``computeCoriolisMatrix`` and ``forward_dynamics`` is ABA (the simulator's plant calls it in
    the world convention, :data:`ABA_CONVENTION`). Each method calls one algorithm
    (``coriolis`` two) on a private :class:`pinocchio.Data`, so a model is not thread-safe:
    give each thread its own copy (:meth:`copy`).

    **Mimic joints** (a gripper's coupled fingers) follow their master and are no degree of
    freedom: ``nv`` counts the masters only, :attr:`joint_names` names them, and
    :attr:`body_names` still has every body. Pinocchio's ABA refuses mimic joints, so such a
    model's forward dynamics are CRBA + RNEA + a Cholesky solve, and its Coriolis matrix is
    ``Sᵀ C S`` of the same tree without mimic joints (:attr:`mimic`,
    :mod:`tsmc_pin.models.mimic`); models without keep ABA.

    Build one with :meth:`from_file`, or wrap an existing :class:`pinocchio.Model`.

    Attributes:
        model: The Pinocchio model (do not modify it in place; use :meth:`with_mass_scale`).
        urdf_path: The description it was loaded from, if any (URDF, xacro or MJCF: the
            viewer reads meshes through it).
        package_dirs: Folders searched for ``package://`` meshes.
        description_format: ``"urdf"``, ``"xacro"`` or ``"mjcf"``.
        xacro_args: The values a xacro file was expanded with.
        mimic: With mimic joints, the coupling to the same tree without them; else None.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        urdf_path: Path | None = None,
        package_dirs: Sequence[Path] = (),
        locked_joints: Mapping[str, float] | None = None,
        unmimicked: pin.Model | None = None,
        description_format: str = "urdf",
        xacro_args: Mapping[str, str] | None = None,
    ) -> None:
        if model.nv == 0:
            raise ModelError("the model has no degree of freedom")
        self.model = model
        self.data = model.createData()
        self.urdf_path = urdf_path
        self.package_dirs = tuple(package_dirs)
        self.locked_joints = dict(locked_joints or {})
        self.description_format = description_format
        self.xacro_args = dict(xacro_args or {})
        self.mimic: MimicCoupling | None = None
        if has_mimic(model):
            if unmimicked is None:
                raise ModelError(
                    "the model has mimic joints: give the same tree without them as "
                    "unmimicked= (its Coriolis matrix comes from it)",
                    hint="load it with PinocchioModel.from_file",
                )
            self.mimic = MimicCoupling.between(model, unmimicked)
        self._full: PinocchioModel | None = None
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        self.joint_names = tuple(
            str(model.names[j]) for j in range(1, model.njoints) if model.joints[j].nv > 0
        )
        self.body_names = tuple(_body_name(model, j) for j in range(1, model.njoints))
        self._zero_v = np.zeros(self.nv)

    @classmethod
    def from_file(
        cls,
        path: str | Path,
        package_dirs: Sequence[str | Path] | None = None,
        locked_joints: Mapping[str, float] | None = None,
        xacro_args: Mapping[str, str] | None = None,
    ) -> PinocchioModel:
        """Load a fixed-base arm from a URDF, xacro or MJCF file, told apart by content.

        A ``<robot>`` file is a URDF; one with xacro elements (or named ``*.xacro``) is
        expanded in-process with xacro first (:mod:`tsmc_pin.descriptions.xacro_files`); a
        ``<mujoco>`` file is MJCF, compiled by MuJoCo when it is installed
        (:mod:`tsmc_pin.descriptions.mjcf`).

        Args:
            path: The description file.
            package_dirs: Folders that contain the packages named in ``package://`` URIs
                and ``$(find PKG)`` (the folder *containing* the package folder). The ROS
                package paths of the environment and the description's own tree are searched
                too (:class:`~tsmc_pin.descriptions.folders.MeshFolders`). Mesh files are not
                needed for a URDF's dynamics: one that is missing or outside these folders is
                warned about.
            locked_joints: Joints to freeze, as a mapping from joint name to position in
                [rad] or [m]; they are removed with :func:`pinocchio.buildReducedModel`.
            xacro_args: Values of a xacro file's ``<xacro:arg>``, name -> value (the
                ``NAME:=VALUE`` of the xacro command line).

        A mimic joint follows the joint it mimics (no degree of freedom of its own); lock
        that joint and the mimic joint is locked with it, at ``multiplier * position +
        offset`` (a gripper: ``{"finger_joint1": 0.02}``).

        Raises:
            UrdfError: If the file is missing, unreadable, not a description, xacro fails on
                it, or it describes a model the toolkit refuses (floating base, joints that
                move no mass, a mimic joint locked while its master moves, ...).
            ParameterError: If a locked position is not finite or outside the joint's limits.
        """
        loaded = load_description(path, package_dirs, locked_joints, xacro_args)
        try:
            model = cls(
                loaded.model,
                urdf_path=loaded.path,
                package_dirs=loaded.package_dirs,
                unmimicked=loaded.unmimicked,
                description_format=loaded.format,
                xacro_args=loaded.xacro_args,
            )
            if loaded.locked_joints:
                model = model.locked(loaded.locked_joints)
            model.check_loadable()
        except ModelError as err:
            raise UrdfError(loaded.path, err.reason, hint=err.hint) from None
        logger.debug("loaded %s: nq=%d nv=%d", loaded.path, model.nq, model.nv)
        return model

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        package_dirs: Sequence[str | Path] | None = None,
        locked_joints: Mapping[str, float] | None = None,
        xacro_args: Mapping[str, str] | None = None,
    ) -> PinocchioModel:
        """The same as :meth:`from_file` (any format, told apart by content), under the name
        existing code uses."""
        return cls.from_file(path, package_dirs, locked_joints, xacro_args)

    def copy(self) -> PinocchioModel:
        """An independent copy (own ``model`` and ``data``)."""
        return PinocchioModel(
            pin.Model(self.model),
            urdf_path=self.urdf_path,
            package_dirs=self.package_dirs,
            locked_joints=self.locked_joints,
            unmimicked=None if self.mimic is None else pin.Model(self.mimic.full),
            description_format=self.description_format,
            xacro_args=self.xacro_args,
        )

    # Dynamics: one Pinocchio algorithm per call.

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        return pin.crba(self.model, self.data, q)

    def nonlinear_effects(self, q: FloatArray, v: FloatArray) -> FloatArray:
        return pin.nonLinearEffects(self.model, self.data, q, v)

    def gravity(self, q: FloatArray) -> FloatArray:
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def coriolis(self, q: FloatArray, v: FloatArray) -> FloatArray:
        return pin.rnea(self.model, self.data, q, v, self._zero_v) - self.gravity(q)

    def coriolis_matrix(self, q: FloatArray, v: FloatArray) -> FloatArray:
        if self.mimic is not None:  # Pinocchio's is wrong with mimic joints: Sᵀ C_full S
            coupling, full = self.mimic, self.unmimicked()
            assert full is not None
            matrix = full.coriolis_matrix(coupling.configuration(q), coupling.velocity(v))
            return coupling.project(matrix)
        return pin.computeCoriolisMatrix(self.model, self.data, q, v).copy()

    def forward_dynamics(self, q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray:
        if self.mimic is not None:  # ABA refuses mimic joints
            return crba_forward_dynamics(self.model, self.data, q, v, tau)
        return pin.aba(self.model, self.data, q, v, tau)

    def inverse_dynamics(self, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
        return pin.rnea(self.model, self.data, q, v, a)

    def _dynamics_kernels(self, jit: bool | None = None) -> tuple[Any, Any]:
        # ABA and RNEA bound to this model's Data: no Python frame between the caller and C++
        # (models.base.bind_forward passes the convention positionally). With mimic joints
        # (which ABA refuses) CRBA + RNEA + Cholesky, bound the same way.
        forward: Any = functools.partial(pin.aba, self.model, self.data, convention=ABA_CONVENTION)
        if self.mimic is not None:
            forward = functools.partial(crba_forward_dynamics, self.model, self.data)
        return (
            forward,
            functools.partial(pin.rnea, self.model, self.data),
        )

    def unmimicked(self) -> PinocchioModel | None:
        """With mimic joints, the same tree with each of them a joint of its own (its
        configuration is :attr:`mimic` ``.configuration(q)``); None without mimic joints."""
        if self.mimic is None:
            return None
        if self._full is None:
            self._full = PinocchioModel(self.mimic.full)
        return self._full

    def _inverse_rows(self, rows: int, jit: bool | None = None) -> Any:
        # pin.rneaInParallel is pin.rnea on every column, bit for bit; a C-contiguous (rows, nv)
        # array passed as .T is its (nv, rows) column-major matrix, with no copy. One thread:
        # a lockstep batch is one process's work (OpenMP threads spin between calls).
        pool, rnea = pin.ModelPool(self.model, 1), pin.rneaInParallel

        def inverse(q: FloatArray, v: FloatArray, a: FloatArray, out: FloatArray) -> None:
            rnea(1, pool, q.T, v.T, a.T, out.T)

        return inverse

    # Configuration space, on Pinocchio's Lie groups (continuous joints have nq = 2, nv = 1).

    def neutral(self) -> FloatArray:
        return pin.neutral(self.model)

    def difference(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        return pin.difference(self.model, q0, q1)

    def integrate(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        return pin.integrate(self.model, q, dq)

    @property
    def position_limits(self) -> tuple[FloatArray, FloatArray]:
        lower = np.full(self.nv, -np.inf)
        upper = np.full(self.nv, np.inf)
        for joint in self.model.joints[1:]:
            if joint.nq == joint.nv:  # revolute, prismatic: q and v coordinates coincide
                qs = slice(joint.idx_q, joint.idx_q + joint.nq)
                vs = slice(joint.idx_v, joint.idx_v + joint.nv)
                lower[vs] = self.model.lowerPositionLimit[qs]
                upper[vs] = self.model.upperPositionLimit[qs]
        # Pinocchio fills missing limits with +-max float; report those as unbounded.
        lower[lower <= -1e300] = -np.inf
        upper[upper >= 1e300] = np.inf
        return lower, upper

    @property
    def effort_limits(self) -> FloatArray:
        """The URDF's ``effort`` per degree of freedom in [N m] or [N]: inf where the joint
        has no ``<limit>``, 0 where it says ``effort="0"`` (a limit no motor can work with:
        :func:`~tsmc_pin.defaults.torque_limits_from_urdf` refuses it)."""
        effort = np.array(self.model.effortLimit, dtype=np.float64)
        effort[effort >= 1e300] = np.inf
        effort[effort < 0] = np.inf  # pragma: no cover - negative efforts are refused on load
        return effort

    @property
    def masses(self) -> FloatArray:
        return np.array([inertia.mass for inertia in self.model.inertias[1:]])

    @property
    def joint_types(self) -> tuple[str, ...]:
        """Pinocchio's short name of each joint model with a degree of freedom
        (``JointModelRZ``, ``JointModelRUBX``...): mimic joints are left out."""
        return tuple(joint.shortname() for joint in self.model.joints[1:] if joint.nv > 0)

    def with_mass_scale(
        self, scale: float | Sequence[float] | FloatArray, *, scale_inertia: bool = False
    ) -> PinocchioModel:
        factors = self._mass_factors(scale)
        perturbed = _scaled_masses(self.model, factors, scale_inertia)
        full = None
        if self.mimic is not None:
            full = _scaled_masses(self.mimic.full, factors, scale_inertia)
        return PinocchioModel(
            perturbed,
            urdf_path=self.urdf_path,
            package_dirs=self.package_dirs,
            locked_joints=self.locked_joints,
            unmimicked=full,
            description_format=self.description_format,
            xacro_args=self.xacro_args,
        )

    def _mass_factors(self, scale: float | Sequence[float] | FloatArray) -> FloatArray:
        factors = as_vector("mass_scale", scale, len(self.body_names), broadcast=True)
        if np.any(factors <= 0):
            raise ParameterError("mass_scale", scale, "factors > 0")
        return factors

    def _mass_scaled(
        self, scale: float | Sequence[float] | FloatArray, *, scale_inertia: bool = False
    ) -> pin.Model:
        """The :class:`pinocchio.Model` of :meth:`with_mass_scale` (without its Data, which
        a lockstep batch of many plants does not need).

        Raises:
            ParameterError: If a factor is not finite and positive or the count is wrong.
        """
        return _scaled_masses(self.model, self._mass_factors(scale), scale_inertia)

    # Kinematics.

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Names of all frames (links, joints, fixed frames) in model order."""
        return tuple(frame.name for frame in self.model.frames)

    def frame_placements(self, q: FloatArray) -> dict[str, FloatArray]:
        """World placement (4x4 homogeneous matrix) of every body frame at ``q``."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return {
            frame.name: self.data.oMf[index].homogeneous.copy()
            for index, frame in enumerate(self.model.frames)
            if frame.type == pin.FrameType.BODY
        }

    def frame_position(self, q: FloatArray, frame: str) -> FloatArray:
        """World position in [m] of the named frame at ``q``.

        Raises:
            ModelError: If the model has no frame of that name.
        """
        if not self.model.existFrame(frame):
            raise ModelError(f"no frame named {frame!r}; frames: {', '.join(self.frame_names)}")
        index = self.model.getFrameId(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[index].translation.copy()

    def end_effector_frame(self) -> str:
        """Name of the end-effector frame: by name, else the last body frame of the tree.

        Manufacturer descriptions name it: the last body frame whose name contains ``tcp``,
        then ``tool0``, ``end_effector``, ``eef``, ``ee`` (as a word) or ``flange``, in that
        order of preference, is taken. Without one, the last body frame (the tip of a serial
        arm; on a tree, the last link Pinocchio visits).
        """
        import re

        bodies = [str(f.name) for f in self.model.frames if f.type == pin.FrameType.BODY]
        if not bodies:
            raise ModelError("the model has no body frame")  # pragma: no cover
        for pattern in _END_EFFECTOR_NAMES:
            named = [name for name in bodies if re.search(pattern, name.lower())]
            if named:
                return named[-1]
        return bodies[-1]

    def check_loadable(self) -> None:
        """Refuse a model whose dynamics cannot be simulated: a mass matrix or gravity torques
        that are not finite at the neutral configuration, or a singular mass matrix
        (:meth:`check_mass_matrix`).

        Raises:
            ModelError: Saying which.
        """
        q = self.neutral()
        if not (np.all(np.isfinite(self.mass_matrix(q))) and np.all(np.isfinite(self.gravity(q)))):
            raise ModelError(
                "the mass matrix or the gravity torques are not finite (numbers too large?)"
            )
        self.check_mass_matrix()

    def check_mass_matrix(self) -> None:
        """Refuse a model whose mass matrix is singular (a joint that moves no mass).

        The check is made at the neutral configuration and at a seeded random one.

        Raises:
            ModelError: If M(q) is not positive definite there; names the joint.
        """
        rng = np.random.default_rng(0)
        lower, upper = self.position_limits
        bounded = np.isfinite(lower) & np.isfinite(upper)
        x = np.zeros(self.nv)
        x[bounded] = (lower[bounded] + upper[bounded]) / 2
        x = x + rng.uniform(-0.3, 0.3, self.nv)
        for q in (self.neutral(), self.configuration(x)):
            mass = self.mass_matrix(q)
            diagonal = np.diag(mass)
            scale = max(float(np.max(np.abs(diagonal))), 1e-300)
            bad = np.flatnonzero(diagonal <= 1e-12 * scale)
            if bad.size:
                joint = self._joint_of_dof(int(bad[0]))
                raise ModelError(
                    f"joint {joint!r} moves no mass or inertia: the mass matrix is singular",
                    hint="give the links after that joint an <inertial> element, or lock the joint",
                )
            try:
                np.linalg.cholesky(mass)
            except np.linalg.LinAlgError:
                raise ModelError(
                    "the mass matrix is not positive definite (check the link inertias)"
                ) from None

    def _joint_of_dof(self, index: int) -> str:
        for joint_id, joint in enumerate(self.model.joints[1:], start=1):
            if joint.idx_v <= index < joint.idx_v + joint.nv:
                return str(self.model.names[joint_id])
        return f"dof {index}"  # pragma: no cover

    def locked(self, positions: Mapping[str, float]) -> PinocchioModel:
        """A reduced copy with the named joints frozen at the given positions.

        A mimic joint is locked with its master, at ``multiplier * position + offset``.

        Raises:
            ParameterError: If a name is not a joint of the model, a position is not finite
                or outside the joint's limits, a mimic joint is locked while its master
                moves, or every joint would be locked.
        """
        positions = {**positions, **self._mimic_locks(positions)}
        to_lock = []
        reference = pin.neutral(self.model)
        for name, value in positions.items():
            if not self.model.existJointName(name):
                raise ParameterError(
                    "locked joint", name, f"one of the joints {', '.join(self.joint_names)}"
                )
            joint_id = self.model.getJointId(name)
            joint = self.model.joints[joint_id]
            position = as_finite(f"locked joint {name}", value)
            if joint.nq == 1:
                low = float(self.model.lowerPositionLimit[joint.idx_q])
                high = float(self.model.upperPositionLimit[joint.idx_q])
                slack = 1e-9 * max(1.0, abs(low), abs(high))
                if low < high and not low - slack <= position <= high + slack:
                    raise ParameterError(
                        f"locked joint {name}", value, f"a position in [{low:g}, {high:g}]"
                    )
                reference[joint.idx_q] = position
            elif joint.nq == 2 and joint.nv == 1:  # continuous joint: (cos, sin)
                reference[joint.idx_q : joint.idx_q + 2] = (np.cos(position), np.sin(position))
            to_lock.append(joint_id)
        moving = {j for j in range(1, self.model.njoints) if self.model.joints[j].nv > 0}
        if moving <= set(to_lock):
            raise ParameterError(
                "locked joints", sorted(positions), "leave at least one joint free"
            )
        reduced = pin.buildReducedModel(self.model, to_lock, reference)
        full = None
        if self.mimic is not None and has_mimic(reduced):
            full_reference = self.mimic.configuration(reference)
            for name in positions:
                joint = self.mimic.full.joints[self.mimic.full.getJointId(name)]
                if joint.nq == 1:
                    full_reference[joint.idx_q] = float(positions[name])
            full = pin.buildReducedModel(self.mimic.full, to_lock, full_reference)
        return PinocchioModel(
            reduced,
            urdf_path=self.urdf_path,
            package_dirs=self.package_dirs,
            locked_joints={**self.locked_joints, **positions},
            unmimicked=full,
            description_format=self.description_format,
            xacro_args=self.xacro_args,
        )

    def mimic_joints(self) -> dict[str, tuple[str, float, float]]:
        """Each mimic joint of the model: name -> (master, multiplier, offset)."""
        found = {}
        for index in range(1, self.model.njoints):
            joint = self.model.joints[index]
            if joint.shortname() != MIMIC:
                continue
            master = next(
                str(self.model.names[j])
                for j in range(1, self.model.njoints)
                if self.model.joints[j].nv > 0 and self.model.joints[j].idx_v == joint.idx_v
            )
            mimic = joint.extract()
            name = str(self.model.names[index])
            found[name] = (master, float(mimic.scaling), float(mimic.offset))
        return found

    def _mimic_locks(self, positions: Mapping[str, float]) -> dict[str, float]:
        """The mimic joints to lock with the locked masters among ``positions``."""
        added: dict[str, float] = {}
        for name, (master, multiplier, offset) in self.mimic_joints().items():
            if master in positions:
                expected = multiplier * float(positions[master]) + offset
                given = positions.get(name, expected)
                if abs(float(given) - expected) > 1e-9 * max(1.0, abs(expected)):
                    raise ParameterError(
                        f"locked joint {name}",
                        given,
                        f"{expected:g}: it mimics {master!r} locked at {positions[master]:g}",
                    )
                added[name] = expected
            elif name in positions:
                raise ParameterError(
                    f"locked joint {name}",
                    positions[name],
                    f"no lock: it mimics {master!r}, which moves (lock {master!r} instead)",
                )
        return added


#: Patterns of end-effector frame names, most specific first (see ``end_effector_frame``).
_END_EFFECTOR_NAMES = (r"tcp", r"tool0", r"end_?effector", r"eef", r"(^|_)ee($|_)", r"flange")


def _scaled_masses(model: pin.Model, factors: FloatArray, scale_inertia: bool) -> pin.Model:
    """A copy of ``model`` with the mass of body ``k`` (joint ``k + 1``) times ``factors[k]``."""
    perturbed = pin.Model(model)
    for index, factor in enumerate(factors, start=1):
        inertia = perturbed.inertias[index]
        rotational = inertia.inertia * factor if scale_inertia else inertia.inertia
        perturbed.inertias[index] = pin.Inertia(
            inertia.mass * factor, inertia.lever.copy(), rotational.copy()
        )
    return perturbed


def _body_name(model: pin.Model, joint_id: int) -> str:
    """Name of the link that joint ``joint_id`` moves (its first body frame)."""
    for frame in model.frames:
        if frame.parentJoint == joint_id and frame.type == pin.FrameType.BODY:
            return str(frame.name)
    return str(model.names[joint_id])
