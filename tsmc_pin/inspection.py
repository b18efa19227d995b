"""What is in a URDF: joints, links, degrees of freedom, meshes, and whether tsmc_pin can load it.

:func:`inspect_urdf` reads the file with the toolkit's hardened parser and its checks, then
yourdfpy (joints and links as written), Pinocchio (degrees of freedom: a continuous joint has
nq = 2, nv = 1) and the mesh resolver (:mod:`tsmc_pin.descriptions.visuals`). Unlike loading a
model, it reports problems instead of raising (a mimic joint not locked), lists every mesh and
texture file that is missing, outside the allowed folders, broken or too large for the viewer
(the dynamics do not need them: a model loads without them), and says what to do about them.
"""

from __future__ import annotations

import dataclasses
import io
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .descriptions.checks import check_urdf_tree
from .descriptions.visuals import MeshReference, quiet_mesh_warnings, references_in_tree
from .descriptions.xml import canonical_text, parse_urdf_xml, read_urdf_text
from .errors import TsmcPinError, UrdfError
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
        problem: Why tsmc_pin cannot load it as asked, or None.
        hint: How to fix that, when known.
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
        }


def inspect_urdf(
    urdf: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    locked_joints: Mapping[str, float] | None = None,
) -> Inspection:
    """Read a URDF and report its joints, links, degrees of freedom and meshes.

    Args:
        urdf: The URDF file.
        package_dirs: Folders that contain the packages of ``package://`` URIs.
        locked_joints: Joints to lock when checking that the toolkit can load it.

    Raises:
        UrdfError: If the file cannot be read at all: missing, not XML, hostile content, a
            broken tree or a floating base (problems of meshes, mimic joints and locks are
            reported in the result instead).
    """
    import pinocchio as pin
    import yourdfpy

    path, text = read_urdf_text(urdf)
    root = parse_urdf_xml(path, text)
    every_joint = frozenset(str(j.get("name")) for j in root.iter("joint"))
    check_urdf_tree(path, root, every_joint)  # mimic joints are reported, not refused
    checked = canonical_text(root)
    try:
        robot = yourdfpy.URDF.load(
            io.BytesIO(checked.encode("utf-8")),
            filename_handler=lambda name: name,
            load_meshes=False,
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as err:  # yourdfpy raises bare exceptions of many kinds
        raise UrdfError(path, f"yourdfpy cannot read it: {' '.join(str(err).split())}") from None
    joints = [_joint_info(joint) for joint in robot.robot.joints]
    mesh_refs = references_in_tree(path, root, package_dirs, contents=True)
    per_link: dict[str, int] = {}
    for ref in mesh_refs:
        if ref.element in ("visual", "collision"):
            per_link[ref.link] = per_link.get(ref.link, 0) + 1
    links = [_link_info(link, per_link.get(link.name, 0)) for link in robot.robot.links]
    counts = {kind: sum(j.type == kind for j in joints) for kind in JOINT_TYPES}
    counts["mimic"] = sum(j.mimic is not None for j in joints)
    full = pin.buildModelFromXML(checked)
    children = {j.child for j in joints}
    root_link = next((link.name for link in links if link.name not in children), "")
    report = Inspection(
        urdf=str(path),
        robot=str(robot.robot.name),
        root_link=root_link,
        joints=joints,
        links=links,
        counts=counts,
        nq=int(full.nq),
        nv=int(full.nv),
        meshes=mesh_refs,
        locked_joints=dict(locked_joints or {}),
    )
    try:
        with quiet_mesh_warnings():  # the report lists them: no warnings on top
            model = PinocchioModel.from_urdf(path, package_dirs, locked_joints)
    except TsmcPinError as err:
        report.problem = getattr(err, "reason", None) or str(err)
        report.hint = err.hint
        return report
    report.locked_joints = dict(model.locked_joints)
    report.loaded_nq, report.loaded_nv = model.nq, model.nv
    report.end_effector = model.end_effector_frame()
    return report


def _optional(value: Any) -> float | None:
    if value is None:
        return None
    number = float(value)
    return number if np.isfinite(number) else None


def _joint_info(joint: Any) -> JointInfo:
    limit = joint.limit
    axis = None
    if joint.type != "fixed" and joint.axis is not None:
        axis = tuple(float(a) for a in joint.axis)
    return JointInfo(
        name=str(joint.name),
        type=str(joint.type),
        parent=str(joint.parent),
        child=str(joint.child),
        axis=axis,  # type: ignore[arg-type]
        lower=_optional(limit.lower) if limit is not None and joint.type != "continuous" else None,
        upper=_optional(limit.upper) if limit is not None and joint.type != "continuous" else None,
        effort=_optional(limit.effort) if limit is not None else None,
        velocity=_optional(limit.velocity) if limit is not None else None,
        mimic=None if joint.mimic is None else str(joint.mimic.joint),
    )


def _link_info(link: Any, meshes: int) -> LinkInfo:
    inertial = link.inertial
    if inertial is None or inertial.mass is None:
        return LinkInfo(str(link.name), None, None, meshes)
    origin = np.eye(4) if inertial.origin is None else np.asarray(inertial.origin)
    com = tuple(float(c) for c in origin[:3, 3])
    return LinkInfo(str(link.name), float(inertial.mass), com, meshes)  # type: ignore[arg-type]
