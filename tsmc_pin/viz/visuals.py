"""The visual geometry of an arm for the viewer, from its checked description files
(:mod:`tsmc_pin.descriptions.visuals`): Pinocchio's visual model on the dynamics model's own
joints, and the checked meshes it was loaded from."""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ..descriptions import check_urdf_tree
from ..descriptions.mesh_files import store
from ..descriptions.mjcf import visual_geometry
from ..descriptions.reading import read_urdf
from ..descriptions.resources import PAPER_URDF
from ..descriptions.visuals import VisualFiles, viewer_urdf, visual_files
from ..errors import MeshError, ModelError, UrdfError
from ..models.paper_model import PaperModel
from ..models.pinocchio_model import PinocchioModel
from .meshes import MeshSource

if TYPE_CHECKING:
    import pinocchio as pin

    from ..descriptions.mesh_files import MeshLimits
    from ..descriptions.visuals import VisualFiles
    from ..models.base import DynamicsModel
    from ..models.pinocchio_model import PinocchioModel

logger = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]


def as_pinocchio(model: DynamicsModel) -> PinocchioModel:
    """The Pinocchio model to draw ``model`` with (the paper arm's URDF for a PaperModel)."""

    if isinstance(model, PinocchioModel):
        return model
    if isinstance(model, PaperModel):
        return PinocchioModel.from_urdf(PAPER_URDF)
    raise ModelError(
        f"cannot draw a {type(model).__name__}: the viewer needs a PinocchioModel with a URDF"
    )


def check_visuals(model: DynamicsModel, limits: MeshLimits | None = None) -> VisualFiles:
    """Check the visual meshes of ``model``'s URDF as the viewer will, without drawing.

    What the viewer refuses is refused here, before any other work: a command that will
    write a page calls it first. Missing meshes and the files meshes name that are dropped
    are logged as warnings (:func:`tsmc_pin.descriptions.visuals.visual_files`).

    Raises:
        ModelError: If the model has no URDF to read the geometry from.
        UrdfError: If the URDF is refused.
        MeshError: If a visual mesh is broken or the meshes exceed ``limits``.
    """

    pmodel = as_pinocchio(model)
    if pmodel.description_format == "mjcf":  # MuJoCo's checked and compiled geometry
        _mjcf_visuals(pmodel)
        return VisualFiles()
    pmodel, urdf_path, root = _urdf_of(model)
    return visual_files(urdf_path, root, pmodel.package_dirs, limits)


def _mjcf_visuals(pmodel: PinocchioModel) -> tuple[pin.Model, pin.GeometryModel]:
    """An MJCF arm's model and visible geoms, as MuJoCo compiled them
    (:func:`~tsmc_pin.descriptions.mjcf.visual_geometry`)."""
    assert pmodel.urdf_path is not None
    return visual_geometry(pmodel.urdf_path, pmodel.package_dirs)


def moving_visual_count(model: DynamicsModel, visuals: VisualGeometry | None = None) -> int:
    """How many visual objects move with the arm (what a replay animates, per arm drawn).

    From ``visuals`` when they are loaded already; otherwise from the description without
    reading a mesh: each ``<visual>`` of a link that a moving joint carries in ``model`` (one
    object each, as Pinocchio makes them; locked joints carry nothing). An MJCF arm's visible
    geoms are counted in MuJoCo's compiled model, which :func:`load_visuals` makes.

    Raises:
        ModelError: If the model has no description to read the visuals from.
        UrdfError: If the description is refused.
        MeshError: For an MJCF file whose meshes MuJoCo needs and that are refused.
    """
    if visuals is None and as_pinocchio(model).description_format == "mjcf":
        visuals = load_visuals(model)
    if visuals is not None:
        return sum(1 for obj in visuals.geometry.geometryObjects if obj.parentJoint != 0)
    pmodel, _, root = _urdf_of(model)
    kinematic = pmodel.model
    count = 0
    for link in root.iter("link"):
        name = link.get("name")
        if not name or not kinematic.existFrame(name):
            continue
        if kinematic.frames[kinematic.getFrameId(name)].parentJoint != 0:
            count += sum(1 for child in link if child.tag == "visual")
    return count


def _urdf_of(model: DynamicsModel) -> tuple[PinocchioModel, Path, Any]:
    """The Pinocchio model to draw ``model`` with, its URDF and the checked ``<robot>``."""

    pmodel = as_pinocchio(model)
    if pmodel.urdf_path is None:
        raise ModelError(
            "the model was not loaded from a URDF: there is no geometry to draw",
            hint="load it with PinocchioModel.from_file",
        )
    urdf_path, root = read_urdf(pmodel.urdf_path, pmodel.package_dirs, pmodel.xacro_args)
    check_urdf_tree(urdf_path, root, frozenset(pmodel.locked_joints))
    return pmodel, urdf_path, root


@dataclass(frozen=True)
class VisualGeometry:
    """What the viewer draws an arm with (:func:`load_visuals`).

    Attributes:
        model: The kinematic model: the dynamics model's own (locked joints removed, mimic
            joints following their masters, exactly as in the dynamics).
        geometry: Pinocchio's visual geometry, attached to ``model``'s frames.
        files: The checked visual meshes (:func:`tsmc_pin.descriptions.visuals.visual_files`).
        uris: The description's ``filename`` of each checked copy Pinocchio was given, by the
            ``meshPath`` it was given.
    """

    model: pin.Model
    geometry: pin.GeometryModel
    files: VisualFiles
    uris: dict[str, str]

    def sources(self) -> dict[str, MeshSource]:
        """The checked bytes of each mesh, by ``meshPath``, for :mod:`tsmc_pin.viz.meshes`."""
        return {
            path: MeshSource.from_checked(self.files.meshes[uri], uri)
            for path, uri in self.uris.items()
        }


def load_visuals(model: DynamicsModel, limits: MeshLimits | None = None) -> VisualGeometry:
    """The kinematic model, visual geometry and checked meshes to draw ``model`` with.

    The visual meshes are checked once (:func:`check_visuals`), and Pinocchio is handed a
    URDF that names only their checked copies, by absolute path, with a placeholder box for
    each mesh that cannot be drawn (:func:`tsmc_pin.descriptions.visuals.viewer_urdf`):
    neither its lookup nor meshcat's reads any other file. The geometry is built on the
    dynamics model itself, so it follows whatever joints that model has: locked joints are
    gone at the positions they were locked at, and any joint Pinocchio moves from another
    (a mimic joint) moves here too.

    Raises:
        ModelError: If the model has no URDF to read the geometry from.
        UrdfError: If the URDF is refused, or Pinocchio cannot load the geometry.
        MeshError: If a visual mesh is broken or the meshes exceed ``limits``.
    """
    import pinocchio as pin

    if as_pinocchio(model).description_format == "mjcf":
        pmodel = as_pinocchio(model)
        full, geometry = _locked(*_mjcf_visuals(pmodel), pmodel)
        return VisualGeometry(full, _node_names(geometry), VisualFiles(), {})
    pmodel, urdf_path, root = _urdf_of(model)
    files = visual_files(urdf_path, root, pmodel.package_dirs, limits)
    text = viewer_urdf(root, files)
    kinematic = pin.Model(pmodel.model)  # a copy: the viewer's data never touch the dynamics
    try:
        geometry = pin.buildGeomFromUrdfString(kinematic, text, pin.GeometryType.VISUAL, None, [])
    except (RuntimeError, ValueError, OSError) as err:
        _name_the_mesh_assimp_refuses(urdf_path, files)
        reason = " ".join(str(err).split()) or type(err).__name__
        raise UrdfError(urdf_path, f"cannot load the visual geometry: {reason}") from None
    uris = {str(store(mesh)): uri for uri, mesh in files.meshes.items()}
    return VisualGeometry(kinematic, _node_names(geometry), files, uris)


def _node_names(geometry: pin.GeometryModel) -> pin.GeometryModel:
    """``geometry`` with each object named so that it is one node of a meshcat path.

    Pinocchio names a visual after its link (``{link}_{k}``), and ROS links often carry a
    ``/`` (a tf prefix: ``px100/base_link``; an empty one gives ``/base_link``). Meshcat splits
    paths on ``/``, and a name starting with one puts the object at the root of the scene,
    outside the arm's node: not framed, not shifted, not the arm's. Each ``/`` becomes ``_``
    (a clash gets a number)."""
    taken: set[str] = set()
    for obj in geometry.geometryObjects:
        name = str(obj.name).replace("/", "_").strip("_") or "visual"
        unique, k = name, 1
        while unique in taken:
            unique, k = f"{name}_{k}", k + 1
        taken.add(unique)
        if unique != obj.name:
            obj.name = unique
    return geometry


def visual_model(
    model: DynamicsModel, limits: MeshLimits | None = None
) -> tuple[pin.Model, pin.GeometryModel]:
    """The kinematic model and visual geometry to draw ``model`` with (see
    :func:`load_visuals`, which also returns the checked meshes).

    Raises:
        ModelError: If the model has no URDF to read the geometry from.
        UrdfError: If the URDF is refused, or Pinocchio cannot load the geometry.
        MeshError: If a visual mesh is broken or the meshes exceed ``limits``.
    """
    visuals = load_visuals(model, limits)
    return visuals.model, visuals.geometry


def _locked(
    full: pin.Model, geometry: pin.GeometryModel, pmodel: PinocchioModel
) -> tuple[pin.Model, pin.GeometryModel]:
    """An MJCF arm's viewer model and geometry with ``pmodel``'s joints locked, checked
    against it (a URDF's geometry is built on the dynamics model itself instead)."""
    import pinocchio as pin

    if pmodel.locked_joints:
        reference = pin.neutral(full)
        to_lock = []
        for name, value in pmodel.locked_joints.items():
            joint_id = full.getJointId(name)
            joint = full.joints[joint_id]
            if joint.nq == 2 and joint.nv == 1:
                reference[joint.idx_q : joint.idx_q + 2] = (math.cos(value), math.sin(value))
            elif joint.nq == 1:
                reference[joint.idx_q] = value
            to_lock.append(joint_id)
        full, (geometry,) = pin.buildReducedModel(full, [geometry], to_lock, reference)
    if tuple(full.names) != tuple(pmodel.model.names) or full.nq != pmodel.nq:
        raise ModelError(  # pragma: no cover - both come from the same file
            "the MJCF file's geometry does not match the model's joints",
            hint="was the model modified after loading?",
        )
    return full, geometry


def _name_the_mesh_assimp_refuses(urdf_path: Path, visuals: VisualFiles) -> None:
    """After Pinocchio failed on the checked copies: load each with coal (assimp) alone and
    refuse the first that fails, naming its link and file, with assimp's whole message."""
    import coal

    for uri, mesh in visuals.meshes.items():
        try:
            coal.MeshLoader().load(str(store(mesh)))
        except Exception as err:  # coal raises bare RuntimeErrors (and others) from assimp
            raise MeshError(
                urdf_path,
                f"{visuals.owners.get(uri, 'a link')}: mesh {uri!r}: assimp cannot read it: "
                f"{_assimp_reason(str(err)) or type(err).__name__}",
                mesh=mesh.path,
            ) from None


def _assimp_reason(text: str) -> str:
    """assimp's own reason, out of coal's message (file, function and line of coal's source,
    the copy's name, a hint about mesh folders that does not apply)."""
    found = re.search(r"message:\s*(.*)", text, re.DOTALL)
    body = found.group(1) if found else text
    body = re.sub(r"Could not load resource \S+", "", body)
    body = re.sub(r"Hint: the mesh directory may be wrong\.?", "", body)
    return " ".join(body.split())
