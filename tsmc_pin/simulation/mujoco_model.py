"""MuJoCo models of tsmc_pin arms.

:func:`spec_from_pinocchio` writes a :class:`mujoco.MjSpec` from a :class:`pinocchio.Model`
(what tsmc_pin loaded from a URDF, xacro or MJCF file: locked joints folded, fixed links
merged, masses scaled): one MuJoCo body per Pinocchio joint, at the joint's placement in its
parent, with the joint's axis and the inertia Pinocchio attached to it.
:func:`add_collision_geometry` adds a URDF's ``<collision>`` shapes, attached through
Pinocchio's body frames, when contacts are asked for. The other direction, a
:class:`pinocchio.Model` from a compiled MJCF file, is the description reader's
(:func:`tsmc_pin.descriptions.mjcf.pinocchio_from_mujoco`).

:mod:`mujoco` is imported by the functions that use it (:func:`_mujoco`), not with this
module, so that ``import tsmc_pin`` does not need it.
"""

from __future__ import annotations

import io
import logging
import re
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..descriptions import MeshFolders, check_urdf_file
from ..descriptions._text import clip
from ..descriptions.mesh_files import FORMATS as MESH_FORMATS
from ..descriptions.mesh_files import check_mesh
from ..errors import ModelError, UrdfError
from ..models.pinocchio_model import PinocchioModel

logger = logging.getLogger(__name__)

#: The floor on the mass [kg] and principal inertias [kg m^2] of a moving body: MuJoCo refuses
#: a moving body below ``mjMINVAL`` (1e-15) even when its subtree has mass, Pinocchio does not
#: (a massless intermediate link, a point mass). Changes M by about 1e-15.
TINY_INERTIA = 2e-15
#: Largest collision mesh file read, in bytes.
MAX_MESH_BYTES = 64 * 1024 * 1024
#: Mesh formats MuJoCo reads itself; others (COLLADA, ...) are converted to STL with trimesh.
MUJOCO_MESH_FORMATS = frozenset({".stl", ".obj", ".msh"})


def _mujoco() -> Any:
    """The :mod:`mujoco` module (the optional extra; the plant checks it is importable)."""
    import mujoco

    return mujoco


_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def joint_kind(joint: Any) -> tuple[str, np.ndarray, bool]:
    """``(kind, axis, unbounded)`` of a one-DOF Pinocchio joint model.

    ``kind`` is ``"hinge"`` or ``"slide"``, ``axis`` the axis in the joint frame and
    ``unbounded`` True for a continuous joint (``q = (cos, sin)``).

    Raises:
        ModelError: For a joint MuJoCo has no hinge or slide for.
    """
    short = joint.shortname()
    if short in ("JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned"):
        return "hinge", np.array(joint.extract().axis, dtype=float), "Unbounded" in short
    if short == "JointModelPrismaticUnaligned":
        return "slide", np.array(joint.extract().axis, dtype=float), False
    for prefix, kind, unbounded in (
        ("JointModelRUB", "hinge", True),
        ("JointModelR", "hinge", False),
        ("JointModelP", "slide", False),
    ):
        letter = short[len(prefix) :]
        if short.startswith(prefix) and letter in _AXES:
            return kind, np.array(_AXES[letter]), unbounded
    raise ModelError(f"joint type {short} has no MuJoCo hinge or slide equivalent")


def body_names(model: pin.Model) -> list[str]:
    """The MuJoCo body name of each Pinocchio joint (index 1..): the link it moves, made
    unique (``world`` is MuJoCo's)."""
    taken = {"world"}
    names = []
    for index in range(1, model.njoints):
        name = next(
            (
                str(f.name)
                for f in model.frames
                if f.parentJoint == index and f.type == pin.FrameType.BODY
            ),
            f"body_{model.names[index]}",
        )
        unique, count = name, 1
        while unique in taken:
            count += 1
            unique = f"{name}_{count}"
        taken.add(unique)
        names.append(unique)
    return names


def _quat(rotation: np.ndarray) -> np.ndarray:
    mujoco = _mujoco()
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=float).reshape(-1))
    return quat


def spec_from_pinocchio(model: pin.Model) -> Any:
    """An MjSpec of a fixed-base Pinocchio model: one body per joint.

    Each body sits at the joint's placement in its parent joint's frame, carries one hinge
    (revolute or continuous joint, no range) or slide (prismatic) at its origin along the
    joint's axis, and the inertia Pinocchio attached to the joint (mass, centre of mass,
    rotational inertia about it), given explicitly: MuJoCo computes nothing from geometry.
    The armature is Pinocchio's (both engines add it to M); gravity is the model's. Damping,
    friction, joint ranges and actuators are left out: the plant sets what it is asked to.

    Raises:
        ModelError: For a joint that is not revolute, continuous or prismatic.
    """
    mujoco = _mujoco()
    spec = mujoco.MjSpec()
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.balanceinertia = False
    spec.compiler.boundmass = 0.0
    spec.compiler.boundinertia = 0.0
    spec.compiler.degree = False
    spec.modelname = str(model.name) or "arm"
    spec.option.gravity = np.array(model.gravity.linear, dtype=float)
    bodies: dict[int, Any] = {0: spec.worldbody}
    names = body_names(model)
    for index in range(1, model.njoints):
        joint = model.joints[index]
        if joint.nv == 0 and "Mimic" in joint.shortname():
            raise ModelError(
                f"joint {model.names[index]!r} mimics another joint; the MuJoCo plant has no "
                "mimic joints (a MuJoCo equality constraint would not be the same dynamics)",
                hint="lock the joint it follows (--lock NAME=VALUE, locked_joints=) to simulate "
                "the arm on MuJoCo",
            )
        if joint.nv != 1:
            raise ModelError(
                f"joint {model.names[index]!r} has {joint.nv} degrees of freedom; the MuJoCo "
                "plant takes revolute, continuous and prismatic joints"
            )
        kind, axis, _ = joint_kind(joint)
        placement = model.jointPlacements[index]
        body = bodies[model.parents[index]].add_body()
        body.name = names[index - 1]
        body.pos = np.array(placement.translation, dtype=float)
        body.quat = _quat(placement.rotation)
        _set_inertia(body, model.inertias[index])
        mj_joint = body.add_joint()
        mj_joint.name = str(model.names[index])
        mj_joint.type = (
            mujoco.mjtJoint.mjJNT_HINGE if kind == "hinge" else mujoco.mjtJoint.mjJNT_SLIDE
        )
        mj_joint.axis = axis
        mj_joint.armature = float(model.armature[joint.idx_v])
        lower = float(model.lowerPositionLimit[joint.idx_q])
        upper = float(model.upperPositionLimit[joint.idx_q])
        if joint.nq == 1 and -1e300 < lower < upper < 1e300:
            mj_joint.range = [lower, upper]
            mj_joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        else:
            mj_joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        bodies[index] = body
    return spec


def _set_inertia(body: Any, inertia: pin.Inertia) -> None:
    """The body's inertia, floored at :data:`TINY_INERTIA` where MuJoCo would refuse it."""
    body.explicitinertial = True
    body.mass = max(float(inertia.mass), TINY_INERTIA)
    body.ipos = np.array(inertia.lever, dtype=float)
    tensor = np.array(inertia.inertia, dtype=float)  # about the centre of mass, joint axes
    values, vectors = np.linalg.eigh(tensor)
    if values.min() < TINY_INERTIA:  # principal axes and moments given directly
        if np.linalg.det(vectors) < 0:
            vectors[:, 0] = -vectors[:, 0]
        body.iquat = _quat(vectors)
        body.inertia = np.maximum(values, TINY_INERTIA)
        body.fullinertia = [np.nan, 0, 0, 0, 0, 0]
    else:
        i = tensor
        body.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]


def add_collision_geometry(spec: Any, model: PinocchioModel) -> int:
    """Add the URDF's ``<collision>`` shapes to a spec of :func:`spec_from_pinocchio`.

    The URDF is read again through tsmc_pin's checked reader (its meshes resolved inside the
    allowed folders). Each link is Pinocchio's body frame of that name: its joint is the
    MuJoCo body the shape goes on (the world for links welded to the base), its placement
    composed with the ``<origin>`` places it. Meshes go in from memory (MuJoCo opens no
    file), converted to STL when MuJoCo cannot read the format; MuJoCo collides their convex
    hulls. Returns the number of shapes added.

    Raises:
        ModelError: If the model was not loaded from a URDF file.
        UrdfError: If the URDF or a mesh is refused, or a shape is not one MuJoCo has.
    """
    if model.urdf_path is None:
        raise ModelError(
            "contacts need the collision geometry of the description, and this model was "
            "not loaded from a URDF file"
        )
    if getattr(model, "description_format", "urdf") == "mjcf":
        raise ModelError(
            "contacts need the collision geometry of a URDF or xacro description; for an MJCF "
            "file's own geoms build the plant with MujocoPlant.from_mjcf"
        )
    path, root, meshes = check_urdf_file(
        model.urdf_path,
        model.package_dirs,
        frozenset(model.locked_joints),
        getattr(model, "xacro_args", None) or None,
    )
    pmodel = model.model
    names = body_names(pmodel)
    bodies = {0: spec.worldbody}
    for index in range(1, pmodel.njoints):
        bodies[index] = spec.body(names[index - 1])
    assets: dict[tuple[Path, tuple[float, ...]], str] = {}
    folders = MeshFolders.of(path.parent, model.package_dirs)  # where a mesh's own files may be
    added = 0
    for link in root.iter("link"):
        name = str(link.get("name"))
        if not pmodel.existFrame(name, pin.FrameType.BODY):
            continue
        frame = pmodel.frames[pmodel.getFrameId(name, pin.FrameType.BODY)]
        for number, collision in enumerate(link.findall("collision")):
            origin = collision.find("origin")
            xyz, rpy = np.zeros(3), np.zeros(3)
            if origin is not None:
                xyz, rpy = _floats(origin, "xyz", "0 0 0"), _floats(origin, "rpy", "0 0 0")
            place = frame.placement * pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz)
            shape = collision.find("geometry")
            if shape is None or len(shape) == 0:
                continue
            element = shape[0]
            if element.tag == "mesh" and str(element.get("filename")) not in meshes:
                # Missing, remote or outside the folders: the checker warned, never read it.
                logger.warning(
                    "link %r: collision mesh %r not read, so it is no contact shape of the "
                    "MuJoCo plant",
                    name,
                    clip(str(element.get("filename"))),
                )
                continue
            geom = bodies[frame.parentJoint].add_geom()
            geom.name = f"{name}_collision{number}"
            geom.pos = np.array(place.translation, dtype=float)
            geom.quat = _quat(place.rotation)
            geom.group = 3
            _set_shape(spec, geom, element, path, meshes, assets, name, folders)
            added += 1
    logger.debug("MuJoCo plant: %d collision shapes from %s", added, path)
    return added


def _set_shape(
    spec: Any,
    geom: Any,
    element: Any,
    path: Path,
    meshes: dict[str, Path],
    assets: dict[tuple[Path, tuple[float, ...]], str],
    link: str,
    folders: MeshFolders,
) -> None:
    mujoco = _mujoco()

    def number(key: str) -> float:
        return float(_floats(element, key, "0")[0])

    tag = element.tag
    if tag == "box":
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = _floats(element, "size", "0 0 0") / 2
    elif tag in ("cylinder", "capsule"):
        geom.type = (
            mujoco.mjtGeom.mjGEOM_CYLINDER if tag == "cylinder" else mujoco.mjtGeom.mjGEOM_CAPSULE
        )
        geom.size = [number("radius"), number("length") / 2, 0.0]
    elif tag == "sphere":
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [number("radius"), 0.0, 0.0]
    elif tag == "mesh":
        file = meshes[str(element.get("filename"))]
        scale = tuple(float(x) for x in _floats(element, "scale", "1 1 1"))
        key = (file, scale)
        if key not in assets:
            asset, data = mesh_asset(file, len(assets), folders)
            mesh = spec.add_mesh()
            mesh.name = f"mesh{len(assets)}"
            mesh.file = asset
            mesh.scale = np.array(scale)
            spec.assets[asset] = data
            assets[key] = mesh.name
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = assets[key]
    else:
        raise UrdfError(path, f"link {link!r}: collision geometry <{tag}> has no MuJoCo shape")


def _floats(element: Any, attribute: str, default: str) -> np.ndarray:
    """The numbers of an attribute of the checked tree (counts and values already checked)."""
    return np.array([float(token) for token in element.get(attribute, default).split()])


#: Collision mesh formats trimesh converts from their bytes alone (nothing named, no archive).
SELF_CONTAINED_FORMATS = (".ply", ".off")


def mesh_asset(file: Path, index: int, folders: MeshFolders | None = None) -> tuple[str, bytes]:
    """A mesh file as MuJoCo asset bytes under a generated name (STL if MuJoCo cannot read
    the format).

    A format MuJoCo cannot read goes to trimesh as bytes with a resolver that serves only
    the files the mesh names that passed :func:`~tsmc_pin.descriptions.mesh_files.check_mesh`
    in ``folders`` (default: the mesh's own folder): trimesh opens nothing itself (a
    Collada's images or a glTF's buffers named anywhere on the disk are never read).

    Raises:
        UrdfError: If the file is too large or cannot be read or converted.
    """
    try:
        size = file.stat().st_size
        if size > MAX_MESH_BYTES:
            raise UrdfError(file, f"the collision mesh is {size} bytes, more than {MAX_MESH_BYTES}")
        suffix = file.suffix.lower()
        stem = re.sub(r"[^A-Za-z0-9_-]", "_", file.stem)[:60]  # MuJoCo's messages name it
        if suffix in MUJOCO_MESH_FORMATS:
            with open(file, "rb") as stream:
                data = stream.read(MAX_MESH_BYTES + 1)[:MAX_MESH_BYTES]
            return f"{index}_{stem}{suffix}", data
        import trimesh

        if suffix in MESH_FORMATS:  # the checked copy and the files it names that passed
            checked = check_mesh(file, folders or MeshFolders.of(file.parent))
            data, kind, named = checked.data, checked.format, dict(checked.extras)
        elif suffix in SELF_CONTAINED_FORMATS:  # the bytes, nothing else
            with open(file, "rb") as stream:
                data, kind, named = stream.read(MAX_MESH_BYTES + 1), suffix[1:], {}
        else:  # an archive (.zip, .3mf) could inflate without bound: not converted
            known = sorted({*MUJOCO_MESH_FORMATS, *MESH_FORMATS, *SELF_CONTAINED_FORMATS})
            raise UrdfError(
                file,
                f"a collision mesh of format {clip(suffix, 20)!r} is not converted for MuJoCo",
                hint="use one of " + ", ".join(known),
            )
        resolver = trimesh.resolvers.ZipResolver(named)
        loaded = trimesh.load(io.BytesIO(data), file_type=kind, resolver=resolver, force="mesh")
        buffer = io.BytesIO()
        loaded.export(buffer, file_type="stl")
        return f"{index}_{stem}.stl", buffer.getvalue()
    except UrdfError:
        raise
    except Exception as err:  # trimesh raises many types on broken files
        raise UrdfError(file, f"the collision mesh cannot be read: {err}") from None


def exclude_base_contacts(spec: Any) -> None:
    """Exclude the contacts of each first moving body with the world.

    MuJoCo filters contacts between a body and its parent, except when the parent is the
    world; a first link overlapping the base it turns on would touch it at every step.
    """
    for body in spec.worldbody.bodies:
        if body.first_joint() is not None:
            pair = spec.add_exclude()
            pair.bodyname1, pair.bodyname2 = "world", body.name


def add_floor(spec: Any, height: float) -> str:
    """A plane ``z = height`` on its own static body; returns the geom's name."""
    mujoco = _mujoco()
    holder = spec.worldbody.add_body()
    holder.name = "tsmc_floor"
    holder.mocap = True
    floor = holder.add_geom()
    floor.name = "tsmc_floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [0.0, 0.0, 1.0]
    floor.pos = [0.0, 0.0, float(height)]
    return "tsmc_floor"
