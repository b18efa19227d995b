"""What is in a URDF: joints, links, degrees of freedom, meshes, and whether tsmc_pin can load it.

:func:`inspect_urdf` reads the file with the toolkit's hardened parser and lists its joints and
links as written (from the parsed tree, so that a broken tree is still listed), its degrees of
freedom (a continuous joint has nq = 2, nv = 1; a mimic joint none of its own) and every mesh
and texture file (:mod:`tsmc_pin.descriptions.visuals`). Unlike loading a model, it reports
problems instead of raising: every problem the loader would refuse, in the order every command
reports them (:func:`tsmc_pin.descriptions.loading.description_problems`), the mesh and texture
files that are missing, outside the allowed folders, broken or too large for the viewer (the
dynamics do not need them), and notes (placeholder inertials, zero effort limits). Only a file
that cannot be read at all raises.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .descriptions.checks import placeholder_inertials
from .descriptions.loading import description_problems
from .descriptions.reading import read_description
from .descriptions.visuals import MeshReference, quiet_mesh_warnings, references_in_tree
from .errors import TsmcPinError
from .models.pinocchio_model import PinocchioModel

if TYPE_CHECKING:
    from .descriptions.mesh_files import NamedFile

logger = logging.getLogger(__name__)

#: URDF joint types in the order the counts are listed.
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(frozen=True)
class JointInfo:
    """One ``<joint>`` as written in the URDF.

    Attributes:
        name: Joint name.
        type: ``revolute``, ``continuous``, ``prismatic`` or ``fixed``.
        parent: Parent link.
        child: Child link.
        axis: Unit axis in the joint frame (None for fixed joints).
        lower: Lower position limit in [rad] or [m] (None: none).
        upper: Upper position limit (None: none).
        effort: Effort limit in [N m] or [N] (None: none).
        velocity: Speed limit in [rad/s] or [m/s] (None: none).
        mimic: The joint it mimics, if any.
    """

    name: str
    type: str
    parent: str
    child: str
    axis: tuple[float, float, float] | None
    lower: float | None
    upper: float | None
    effort: float | None
    velocity: float | None
    mimic: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class LinkInfo:
    """One ``<link>``: its mass [kg] and centre of mass [m] in the link frame (None: no
    ``<inertial>``), and the number of ``<mesh>`` elements it uses."""

    name: str
    mass: float | None
    com: tuple[float, float, float] | None
    meshes: int

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class Inspection:
    """Everything :func:`inspect_urdf` found.

    Attributes:
        urdf: The URDF file.
        robot: The ``<robot name>``.
        root_link: The root of the kinematic tree.
        joints: Every joint, in file order.
        links: Every link, in file order.
        counts: Number of joints of each type, and ``"mimic"``.
        nq: Size of the configuration of the whole URDF in Pinocchio (every non-fixed joint).
        nv: Degrees of freedom of the whole URDF.
        meshes: Every mesh reference, resolved.
        locked_joints: The locks the loadability was checked with (mimic followers added).
        loaded_nq: nq of the model tsmc_pin loads (after locking), or None.
        loaded_nv: nv of that model, or None.
        end_effector: Its end-effector frame, or None.
        problem: Why tsmc_pin cannot load it as asked (every problem, in one line), or None.
        hint: How to fix that, when known.
        problems: Each problem as ``{"reason": ..., "hint": ...}``, in the order every
            command reports them.
        notes: Things that do not stop loading but deserve a look (placeholder inertials,
            zero effort limits).
        format: ``"urdf"``, ``"xacro"`` or ``"mjcf"``.
    """

    urdf: str
    robot: str
    root_link: str
    joints: list[JointInfo]
    links: list[LinkInfo]
    counts: dict[str, int]
    nq: int
    nv: int
    meshes: list[MeshReference] = field(default_factory=list)
    locked_joints: dict[str, float] = field(default_factory=dict)
    loaded_nq: int | None = None
    loaded_nv: int | None = None
    end_effector: str | None = None
    problem: str | None = None
    hint: str | None = None
    problems: list[dict[str, str | None]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    format: str = "urdf"

    @property
    def loadable(self) -> bool:
        """True when :meth:`~tsmc_pin.PinocchioModel.from_urdf` accepts it as asked."""
        return self.problem is None

    @property
    def mesh_problems(self) -> list[MeshReference]:
        """Mesh and texture files that are missing, refused, broken, too large or of a format
        the viewer does not draw."""
        return [ref for ref in self.meshes if not ref.ok]

    @property
    def dropped_files(self) -> list[tuple[MeshReference, NamedFile]]:
        """Files named by a visual mesh (images, material libraries) that the viewer drops,
        with the mesh that names them (each mesh file once)."""
        seen: set[str] = set()
        dropped = []
        for ref in self.meshes:
            if ref.uri not in seen:
                seen.add(ref.uri)
                dropped += [(ref, named) for named in ref.dropped]
        return dropped

    @property
    def total_mass(self) -> float:
        """Sum of all link masses in [kg] (fixed base included)."""
        return float(sum(link.mass or 0.0 for link in self.links))

    @property
    def ok(self) -> bool:
        """Loadable, and every file found, inside the allowed folders and valid."""
        return self.loadable and not self.mesh_problems and not self.dropped_files

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "urdf": self.urdf,
            "robot": self.robot,
            "root_link": self.root_link,
            "counts": dict(self.counts),
            "nq": self.nq,
            "nv": self.nv,
            "total_mass": self.total_mass,
            "joints": [j.to_dict() for j in self.joints],
            "links": [link.to_dict() for link in self.links],
            "meshes": [m.to_dict() for m in self.meshes],
            "missing_meshes": [m.to_dict() for m in self.mesh_problems],
            "dropped_files": [
                {"link": ref.link, "mesh": ref.uri, **named.to_dict()}
                for ref, named in self.dropped_files
            ],
            "locked_joints": dict(self.locked_joints),
            "loadable": self.loadable,
            "loaded_nq": self.loaded_nq,
            "loaded_nv": self.loaded_nv,
            "end_effector": self.end_effector,
            "problem": self.problem,
            "hint": self.hint,
            "problems": [dict(p) for p in self.problems],
            "notes": list(self.notes),
            "format": self.format,
        }


def inspect_urdf(
    urdf: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    locked_joints: Mapping[str, float] | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> Inspection:
    """Read a URDF (or xacro, or MJCF) and report its joints, links, degrees of freedom,
    meshes and problems.

    An MJCF file is reported as tsmc_pin loads it: the arm's joints and bodies as MuJoCo
    compiled them (:mod:`tsmc_pin.descriptions.mjcf`), with their actuators' effort limits.

    Args:
        urdf: The URDF or xacro file.
        package_dirs: Folders that contain the packages of ``package://`` URIs.
        locked_joints: Joints to lock when checking that the toolkit can load it.
        xacro_args: Values of a xacro file's ``<xacro:arg>``.

    Raises:
        UrdfError: Only if the file cannot be read at all: missing, too large, not UTF-8,
            not XML, with entities, or not a ``<robot>`` (every other problem is reported in
            the result).
    """
    path, root, found = read_description(urdf, package_dirs, xacro_args)
    if found == "mjcf":
        return _inspect_mjcf(path, package_dirs, locked_joints)
    joints = [_joint_info(joint) for joint in root if joint.tag == "joint"]
    mesh_refs = references_in_tree(path, root, package_dirs, contents=True)
    per_link: dict[str, int] = {}
    for ref in mesh_refs:
        if ref.element in ("visual", "collision"):
            per_link[ref.link] = per_link.get(ref.link, 0) + 1
    links = [_link_info(link, per_link) for link in root if link.tag == "link"]
    counts = {kind: sum(j.type == kind for j in joints) for kind in JOINT_TYPES}
    locks, _, tree_problems = description_problems(path, root, locked_joints)
    problems: list[TsmcPinError] = list(tree_problems)
    counts["mimic"] = sum(j.mimic is not None and j.type != "fixed" for j in joints)
    children = {j.child for j in joints}
    root_link = next((link.name for link in links if link.name not in children), "")
    moving = [j for j in joints if j.type in ("revolute", "continuous", "prismatic")]
    report = Inspection(
        urdf=str(path),
        robot=str(root.get("name") or ""),
        root_link=root_link,
        joints=joints,
        links=links,
        counts=counts,
        nq=sum(2 if j.type == "continuous" else 1 for j in moving),
        nv=len(moving),
        meshes=mesh_refs,
        locked_joints=locks,
        notes=_notes(root, joints),
        format=found,
    )
    if not problems:
        try:
            with quiet_mesh_warnings():  # the report lists them: no warnings on top
                model = PinocchioModel.from_file(path, package_dirs, locked_joints, xacro_args)
        except TsmcPinError as err:
            problems = [err]
        else:
            report.locked_joints = dict(model.locked_joints)
            report.loaded_nq, report.loaded_nv = model.nq, model.nv
            report.end_effector = model.end_effector_frame()
    report.problems = [
        {"reason": getattr(p, "reason", None) or str(p), "hint": p.hint} for p in problems
    ]
    if problems:
        reasons = [str(p["reason"]) for p in report.problems]
        report.problem = (
            reasons[0] if len(reasons) == 1 else (f"{len(reasons)} problems: " + "; ".join(reasons))
        )
        hints = list(dict.fromkeys(str(p["hint"]) for p in report.problems if p["hint"]))
        report.hint = "; ".join(hints) or None
    return report


def _notes(root: Any, joints: list[JointInfo]) -> list[str]:
    notes = []
    placeholder = placeholder_inertials(root)
    if placeholder:
        notes.append(placeholder)
    zero = [j.name for j in joints if j.effort == 0.0 and j.type != "fixed"]
    if zero:
        notes.append(
            f'a zero effort limit (effort="0") on {", ".join(repr(n) for n in zero)}: no usable '
            "torque limit (--torque-limit urdf refuses it; give the motors' torques)"
        )
    return notes


def _number(element: Any, attribute: str) -> float | None:
    """A finite number of the parsed tree, or None (missing or not a number: the problems
    list says why)."""
    if element is None or element.get(attribute) is None:
        return None
    try:
        value = float(str(element.get(attribute)))
    except ValueError:
        return None
    return value if np.isfinite(value) else None


def _limit(limit: Any, attribute: str) -> float | None:
    """A position limit: URDF's default 0 when it is not written."""
    return 0.0 if limit.get(attribute) is None else _number(limit, attribute)


def _numbers(element: Any, attribute: str, count: int) -> tuple[float, ...] | None:
    if element is None or element.get(attribute) is None:
        return None
    try:
        values = tuple(float(token) for token in str(element.get(attribute)).split())
    except ValueError:
        return None
    return values if len(values) == count and all(np.isfinite(values)) else None


def _joint_info(joint: Any) -> JointInfo:
    kind = str(joint.get("type") or "")
    limit = joint.find("limit")
    axis = None
    if kind not in ("fixed", "floating", "planar"):
        axis = _numbers(joint.find("axis"), "xyz", 3) or (1.0, 0.0, 0.0)  # URDF's default
        norm = float(np.linalg.norm(axis))
        axis = tuple(a / norm for a in axis) if norm > 0 else axis
    parent, child = joint.find("parent"), joint.find("child")
    ranged = limit is not None and kind in ("revolute", "prismatic")
    mimic = joint.find("mimic")
    return JointInfo(
        name=str(joint.get("name") or ""),
        type=kind,
        parent=str(parent.get("link") if parent is not None else ""),
        child=str(child.get("link") if child is not None else ""),
        axis=axis,  # type: ignore[arg-type]
        lower=_limit(limit, "lower") if ranged else None,
        upper=_limit(limit, "upper") if ranged else None,
        effort=_number(limit, "effort"),
        velocity=_number(limit, "velocity"),
        mimic=None if mimic is None else str(mimic.get("joint") or ""),
    )


def _link_info(link: Any, meshes: Mapping[str, int]) -> LinkInfo:
    name = str(link.get("name") or "")
    inertial = link.find("inertial")
    mass = None if inertial is None else _number(inertial.find("mass"), "value")
    if mass is None:
        return LinkInfo(name, None, None, meshes.get(name, 0))
    com = _numbers(inertial.find("origin"), "xyz", 3) or (0.0, 0.0, 0.0)
    return LinkInfo(name, mass, com, meshes.get(name, 0))  # type: ignore[arg-type]


def _inspect_mjcf(
    path: Path, package_dirs: Sequence[str | Path] | None, locked: Mapping[str, float] | None
) -> Inspection:
    """An MJCF arm as tsmc_pin loads it (MuJoCo's compiled model): its problem if it does not
    load, else its joints, bodies and meshes."""
    import pinocchio as pin

    report = Inspection(str(path), path.stem, "world", [], [], dict.fromkeys(JOINT_TYPES, 0), 0, 0)
    report.counts["mimic"] = 0
    report.format = "mjcf"
    try:
        with quiet_mesh_warnings():
            full = PinocchioModel.from_file(path, package_dirs)
            model = full.locked(dict(locked)) if locked else full
    except TsmcPinError as err:
        reason = getattr(err, "reason", None) or str(err)
        report.problems = [{"reason": reason, "hint": err.hint}]
        report.problem, report.hint = reason, err.hint
        return report
    m = full.model
    lower, upper = full.position_limits
    efforts = full.effort_limits
    for index in range(1, m.njoints):
        joint = m.joints[index]
        kind = "prismatic" if "Prismatic" in joint.shortname() else "revolute"
        bounded = np.isfinite(lower[joint.idx_v]) and np.isfinite(upper[joint.idx_v])
        if kind == "revolute" and not bounded:
            kind = "continuous"
        axis = tuple(float(a) for a in joint.extract().axis)
        effort = float(efforts[joint.idx_v])
        report.joints.append(
            JointInfo(
                name=str(m.names[index]),
                type=kind,
                parent=_body_of(m, int(m.parents[index])),
                child=_body_of(m, index),
                axis=axis,  # type: ignore[arg-type]
                lower=float(lower[joint.idx_v]) if bounded else None,
                upper=float(upper[joint.idx_v]) if bounded else None,
                effort=effort if np.isfinite(effort) else None,
                velocity=None,
            )
        )
        report.counts[kind] += 1
    for frame in m.frames:
        if frame.type == pin.FrameType.BODY and frame.parentJoint > 0:
            inertia = m.inertias[frame.parentJoint]
            if _body_of(m, frame.parentJoint) == frame.name:
                com = tuple(float(c) for c in inertia.lever)
                report.links.append(LinkInfo(str(frame.name), float(inertia.mass), com, 0))  # type: ignore[arg-type]
    report.nq, report.nv = int(full.nq), int(full.nv)
    report.locked_joints = dict(model.locked_joints)
    report.loaded_nq, report.loaded_nv = model.nq, model.nv
    report.end_effector = model.end_effector_frame()
    missing = [n for n, e in zip(full.joint_names, efforts) if not np.isfinite(e)]
    if missing:
        report.notes.append(
            f"no actuator bounds the effort of {', '.join(repr(n) for n in missing)} "
            "(--torque-limit urdf needs one per joint)"
        )
    return report


def _body_of(model: Any, joint: int) -> str:
    """The first body frame a joint moves (its MuJoCo body), or ``world``."""
    import pinocchio as pin

    if joint == 0:
        return "world"
    for frame in model.frames:
        if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
            return str(frame.name)
    return str(model.names[joint])
