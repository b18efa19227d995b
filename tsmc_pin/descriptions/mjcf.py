"""MJCF (MuJoCo XML) files: read as untrusted input, compiled by MuJoCo, built as Pinocchio's model.

An MJCF file leaves much to its compiler: inertias computed from the geometry (meshes, capsules
given ``fromto``), defaults classes, frames, gravity in ``<option>``, joints without limits or
efforts (those are the actuators'). Pinocchio's own reader (``pin.buildModelFromMJCF``) does not
do all of it: on dm-control's Jaco, whose inertias come from its meshes, its M is off by 5.6;
on gymnasium's pusher it gives six of seven bodies zero mass and ignores ``gravity="0 0 0"``.
So :func:`load_mjcf` lets MuJoCo compile the file and writes Pinocchio's model from the compiled
``mjModel`` (:func:`pinocchio_from_mujoco`): body placements, joint axes and anchors, inertias,
armature and ranges as MuJoCo resolved them, so both engines hold the same numbers. Without
MuJoCo (``pip install mujoco``), Pinocchio's reader is used only where it is exact: every moving
body with an explicit ``<inertial>``, the default gravity, no ``fromto``-placed inertia; anything
else is refused, saying why and what to install.

The file is untrusted, and MuJoCo reads every file an MJCF names from disk if it is not handed
over (its virtual file system falls back to the disk), so before MuJoCo sees anything:

* the file and every ``<include file>`` (inlined here, at most :data:`MAX_MJCF_FILES`) are read
  with the URDF reader's bounds and parsed with the hardened XML parser (no DTD, no entities);
* every attribute that names a file (``file``, ``fileright``, ... on any element) is resolved
  against ``<compiler meshdir/texturedir/assetdir>`` and must lie in the allowed folders
  (:class:`~tsmc_pin.descriptions.folders.MeshFolders`: the file's folder, its enclosing
  package, ``--package-dir``, the ROS package paths); meshes are checked in Python (STL, OBJ:
  :func:`~tsmc_pin.descriptions.mesh_files.check_mesh`; MuJoCo's MSH: its counts against its
  size) and handed to MuJoCo from memory under generated names; textures, height fields and
  skins (nothing of the dynamics) are dropped, so no image decoder sees them; ``<model>``,
  ``<flexcomp file>`` and ``<plugin>`` are refused;
* a mesh that is missing or refused is dropped with a warning when it cannot change the
  dynamics (its body has an explicit ``<inertial>``), else the file is refused: MuJoCo would
  compute that body's inertia from it.

The arm is the kinematic trees that hold an actuated joint (all hinge and slide trees when the
file has no actuator): a scene's objects and targets are left out. Effort limits come from the
actuators: ``|gear|`` times the ``forcerange`` (or, for a motor, the ``ctrlrange`` times its
gain), capped by the joint's ``actuatorfrcrange``.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import MeshError, UrdfError
from . import mesh_files
from ._text import clip, one_line
from .built import LoadedDescription, native_stderr, pinocchio_reason
from .folders import MeshFolders, _unique, lexical_path, linked_out_hint, linked_out_reason
from .mesh_files import LIMITS, read
from .reading import read_description
from .xml import MAX_XML_TAGS, canonical_text, parse_xml, read_urdf_text

if TYPE_CHECKING:
    import pinocchio as pin
    from lxml import etree

logger = logging.getLogger(__name__)

#: Most files an MJCF file may include or name (meshes, includes).
MAX_MJCF_FILES = 1000
#: Mesh formats MuJoCo reads and tsmc_pin checks before it does.
MESH_FORMATS = (".stl", ".obj", ".msh")
#: Elements whose files tsmc_pin drops: they change nothing of the dynamics.
DROPPED_ASSETS = ("texture", "hfield", "skin")
#: Elements refused: they would make MuJoCo read files or load code tsmc_pin does not check.
REFUSED_ELEMENTS = ("model", "plugin", "extension", "flexcomp")
#: Most elements that ``<replicate>``, ``<composite>`` and ``<flexcomp>`` may make: MuJoCo's
#: compile time grows with the square of a replicate's count (10 000 geoms: 2.9 s; 30 000:
#: 61 s; 1000 x 1000 nested: 7 min and 15 GB, from 300 bytes of XML).
MAX_MJCF_GENERATED = 10_000
#: Elements that make copies of their content, or elements of their own, with ``count``.
_GENERATORS = ("replicate", "composite", "flexcomp")

_MUJOCO_HINT = "pip install mujoco (MuJoCo compiles the file; Pinocchio's MJCF reader cannot)"


@dataclass
class MjcfFiles:
    """An MJCF file ready for MuJoCo: one XML text naming only files handed over in memory.

    Attributes:
        path: The file (absolute, lexical).
        root: The ``<mujoco>`` tree, includes inlined, file names replaced.
        assets: Generated file name -> checked bytes (the meshes).
        meshes: Generated file name -> the mesh file it is.
        dropped: Warnings about the files dropped.
    """

    path: Path
    root: Any
    assets: dict[str, bytes] = field(default_factory=dict)
    meshes: dict[str, Path] = field(default_factory=dict)
    dropped: list[str] = field(default_factory=list)

    @property
    def text(self) -> str:
        return canonical_text(self.root)


def read_mjcf(
    path: Path, root: etree._Element, package_dirs: Sequence[str | Path] | None = None
) -> MjcfFiles:
    """Inline the includes and check, copy or drop every file the MJCF names (module docstring).

    Raises:
        UrdfError: If an include or a mesh MuJoCo would need is outside the allowed folders,
            missing, broken or too large, or the file uses an element that is refused.
    """
    folders = MeshFolders.of(path.parent, package_dirs)
    files = MjcfFiles(path, root)
    count = _inline_includes(path, root, folders, 0)
    _check_expanded_size(path, root)
    for tag in REFUSED_ELEMENTS:
        found = next((e for e in root.iter(tag) if tag != "flexcomp" or e.get("file")), None)
        if found is not None:
            raise UrdfError(
                path,
                f"the MJCF file uses <{tag}>, which tsmc_pin does not read (it would load files "
                "or code that are not checked)",
            )
    compiler = _compiler_dirs(root)
    for element in compiler["elements"]:
        for attribute in ("meshdir", "texturedir", "assetdir"):
            element.attrib.pop(attribute, None)
    for element in list(root.iter()):
        if not isinstance(element.tag, str):
            continue
        named = [a for a in element.attrib if a == "file" or a.startswith("file")]
        if not named:
            continue
        if element.tag in DROPPED_ASSETS:
            _drop(
                root,
                element,
                files,
                "it changes nothing of the dynamics; tsmc_pin does not read it",
            )
            continue
        if element.tag != "mesh" or named != ["file"]:
            raise UrdfError(
                path,
                f"<{element.tag} {named[0]}=...> names a file tsmc_pin does not read",
            )
        count += 1
        if count > MAX_MJCF_FILES:
            raise UrdfError(path, f"the MJCF file names more than {MAX_MJCF_FILES} files")
        _take_mesh(path, root, element, compiler, folders, files, mesh_files)
    logger.debug("read %s: %d meshes handed to MuJoCo", path, len(files.assets))
    return files


def _inline_includes(path: Path, root: Any, folders: MeshFolders, count: int) -> int:
    """Replace every ``<include file>`` by the children of the file's ``<mujoco>``, in place.
    File names are relative to the main file's folder (MuJoCo's rule)."""
    elements = sum(1 for _ in root.iter())
    for _ in range(MAX_MJCF_FILES + 1):
        include = next(root.iter("include"), None)
        if include is None:
            return count
        count += 1
        if count > MAX_MJCF_FILES:
            break
        name = include.get("file") or ""
        candidate = lexical_path(path.parent / name)
        if name and folders.contains_lexically(candidate) and not folders.links_inside(candidate):
            raise UrdfError(
                path,
                f"<include file={clip(name, 120)!r}> {linked_out_reason(candidate)}",
                hint=linked_out_hint(candidate),
            )
        if not name or not folders.contains(candidate):
            raise UrdfError(
                path,
                f"<include file={clip(name, 120)!r}> is outside the file's folder and the "
                "package folders",
                hint="pass the folder that holds it as --package-dir",
            )
        included, text = read_urdf_text(candidate)
        inner = parse_xml(included, text)
        if inner.tag != "mujoco":
            raise UrdfError(included, f"an included MJCF file has root <{inner.tag}>, not <mujoco>")
        elements += sum(1 for _ in inner.iter())  # one file included 1000 times: 1000 copies
        if elements > MAX_XML_TAGS:
            raise UrdfError(
                path, f"the MJCF file and its includes hold more than {MAX_XML_TAGS} elements"
            )
        for child in list(inner):  # addprevious: insert(position) walks the siblings
            include.addprevious(child)
        include.getparent().remove(include)
    raise UrdfError(path, f"the MJCF file includes more than {MAX_MJCF_FILES} files")


def _count(element: Any) -> float:
    """The product of an element's ``count`` (``"1000"``, ``"10 10 10"``); 1 when absent."""
    product = 1.0
    for word in (element.get("count") or "1").split():
        try:
            value = float(word)
        except ValueError:
            return 1.0  # MuJoCo refuses it itself
        product *= max(value, 1.0) if math.isfinite(value) else math.inf
    return product


def _check_expanded_size(path: Path, root: Any) -> None:
    """Refuse a file whose includes, replicates, composites and flexcomps make more elements
    than MuJoCo compiles in reasonable time and memory, before MuJoCo sees it.

    Raises:
        UrdfError: Naming the bound.
    """
    total = 0.0
    generated = 0.0
    stack: list[tuple[Any, float]] = [(root, 1.0)]
    while stack:
        element, copies = stack.pop()
        if not isinstance(element.tag, str):
            continue
        total += copies
        inside = copies
        if element.tag in _GENERATORS:
            count = _count(element)
            inside = copies * count
            subtree = max(sum(1 for _ in element.iter()) - 1, 1)
            made = count - 1 if element.tag == "replicate" else count  # a replicate is 1 copy
            generated += copies * made * subtree
            if generated > MAX_MJCF_GENERATED:
                raise UrdfError(
                    path,
                    f"<{element.tag} count={clip(element.get('count') or '', 40)!r}> makes more "
                    f"than {MAX_MJCF_GENERATED} elements",
                    hint="MuJoCo's compile time grows with the square of the count",
                )
        if total > MAX_XML_TAGS:
            raise UrdfError(
                path, f"the MJCF file and its includes hold more than {MAX_XML_TAGS} elements"
            )
        stack.extend((child, inside) for child in element)


def _compiler_dirs(root: Any) -> dict[str, Any]:
    """The ``<compiler>`` folders (the last one given wins) and its ``strippath``."""
    dirs: dict[str, Any] = {"meshdir": "", "texturedir": "", "strippath": False, "elements": []}
    for compiler in root.iter("compiler"):
        dirs["elements"].append(compiler)
        if compiler.get("assetdir") is not None:
            dirs["meshdir"] = dirs["texturedir"] = compiler.get("assetdir")
        for key in ("meshdir", "texturedir"):
            if compiler.get(key) is not None:
                dirs[key] = compiler.get(key)
        if compiler.get("strippath") is not None:
            dirs["strippath"] = compiler.get("strippath") == "true"
    return dirs


def _take_mesh(
    path: Path,
    root: Any,
    element: Any,
    compiler: Mapping[str, Any],
    folders: MeshFolders,
    files: MjcfFiles,
    mesh_files: Any,
) -> None:
    """Check a ``<mesh file>`` and hand it over in memory, or drop it where it cannot matter."""
    name = str(element.get("file"))
    written = Path(name).name if compiler["strippath"] else name
    if not element.get("name"):
        element.set("name", Path(written).stem)  # MuJoCo's implicit name, before renaming
    candidate = lexical_path(path.parent / str(compiler["meshdir"]) / written)
    suffix = candidate.suffix.lower()
    problem = None
    if not folders.contains(candidate):
        problem = f"mesh {clip(name, 120)!r} is outside the file's folder and the package folders"
    elif not candidate.is_file():
        problem = f"mesh {clip(name, 120)!r} not found ({candidate} is not a file)"
    elif suffix not in MESH_FORMATS:
        problem = f"mesh {clip(name, 120)!r}: MuJoCo reads {', '.join(MESH_FORMATS)} meshes only"
    if problem is None:
        try:
            data = (
                _checked_msh(candidate)
                if suffix == ".msh"
                else mesh_files.check_mesh(candidate, folders).data
            )
        except MeshError as err:
            problem = f"mesh {clip(name, 120)!r}: {err.reason}"
    if problem is not None:
        mesh = str(element.get("name"))
        users = [g for g in root.iter("geom") if g.get("mesh") == mesh]
        bodies = {b for g in users if (b := g.getparent()) is not None}
        computed = [b for b in bodies if b.find("inertial") is None or _inertia_from_geometry(root)]
        if computed:
            body = computed[0].get("name") or "(unnamed)"
            raise UrdfError(
                path,
                f"{problem}, and MuJoCo computes the inertia of body {body!r} from it",
                hint="pass the folder that holds it as --package-dir",
            )
        _drop(
            root,
            element,
            files,
            "its bodies' inertias are explicit, so the dynamics do not need it",
            problem,
        )
        return
    generated = f"mesh{len(files.assets)}{suffix}"
    files.assets[generated] = data
    files.meshes[generated] = candidate
    element.set("file", generated)


def _inertia_from_geometry(root: Any) -> bool:
    """True if the compiler computes every body's inertia from its geoms
    (``inertiafromgeom="true"``)."""
    values = [c.get("inertiafromgeom") for c in root.iter("compiler") if c.get("inertiafromgeom")]
    return bool(values) and values[-1] == "true"


def _drop(root: Any, element: Any, files: MjcfFiles, why: str, problem: str | None = None) -> None:
    """Remove an asset and what refers to it (geoms of a mesh, a material's texture)."""
    tag, name = element.tag, element.get("name") or Path(str(element.get("file", ""))).stem
    if tag == "mesh":
        for geom in [g for g in root.iter("geom") if g.get("mesh") == name]:
            geom.getparent().remove(geom)
    elif tag == "texture":
        for material in root.iter("material"):
            if material.get("texture") == name:
                material.attrib.pop("texture")
    elif tag == "hfield":
        for geom in [g for g in root.iter("geom") if g.get("hfield") == name]:
            geom.getparent().remove(geom)
    elif tag == "skin":
        pass
    element.getparent().remove(element)
    message = f"<{tag} {name!r}> dropped: {problem + '; ' if problem else ''}{why}"
    files.dropped.append(message)
    logger.warning("%s: %s", files.path, message)


def _checked_msh(path: Path) -> bytes:
    """A MuJoCo MSH mesh whose four counts agree with its size (MuJoCo trusts them)."""
    data = read(path, LIMITS.file_bytes, "mesh")
    if len(data) < 16:
        raise MeshError(path, "not a MuJoCo MSH file (shorter than its header)", mesh=path)
    nvert, nnormal, ntex, nface = np.frombuffer(data[:16], dtype="<i4")
    expected = 16 + 12 * int(nvert) + 12 * int(nnormal) + 8 * int(ntex) + 12 * int(nface)
    if min(nvert, nnormal, ntex, nface) < 0 or expected != len(data):
        raise MeshError(
            path, f"its header claims {expected} bytes, the file has {len(data)}", mesh=path
        )
    if int(nface) > LIMITS.file_triangles:
        raise MeshError(path, f"it has {int(nface)} triangles, more than the limit", mesh=path)
    return data


# Compiling with MuJoCo.


def compile_mjcf(files: MjcfFiles) -> Any:
    """The compiled ``mujoco.MjModel`` (MuJoCo opens no file: everything is in memory).

    Raises:
        UrdfError: If MuJoCo is not installed or refuses the file (its message in one line).
    """
    try:
        import mujoco
    except ImportError:
        raise UrdfError(files.path, "MuJoCo is not installed", hint=_MUJOCO_HINT) from None
    with _mujoco_warnings(files.path, mujoco):
        try:
            return mujoco.MjModel.from_xml_string(files.text, files.assets)
        except Exception as err:  # MuJoCo raises ValueError with the compiler's message
            raise UrdfError(
                files.path, f"MuJoCo refuses it: {clip(one_line(str(err)), 400)}"
            ) from None


@contextlib.contextmanager
def _mujoco_warnings(path: Path, mujoco: Any) -> Iterator[None]:
    """MuJoCo's warnings to logging (its default handler writes MUJOCO_LOG.TXT in the cwd)."""
    previous = mujoco.get_mju_user_warning()

    def warn(message: Any) -> None:
        logger.warning("%s: MuJoCo: %s", path, one_line(str(message)))

    mujoco.set_mju_user_warning(warn)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def arm_joints(m: Any) -> list[str]:
    """The joints of the arm: every joint of the kinematic trees that hold an actuated joint
    (all trees of hinge and slide joints when the file has no actuator)."""
    import mujoco

    def tree(body: int) -> int:
        while int(m.body_parentid[body]) != 0:
            body = int(m.body_parentid[body])
        return body

    actuated = {
        int(m.actuator_trnid[a, 0])
        for a in range(m.nu)
        if int(m.actuator_trntype[a]) == mujoco.mjtTrn.mjTRN_JOINT
    }
    if actuated:
        trees = {tree(int(m.jnt_bodyid[j])) for j in actuated}
    else:
        movable = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        trees = {tree(int(m.jnt_bodyid[j])) for j in range(m.njnt) if int(m.jnt_type[j]) in movable}
    return [m.joint(j).name for j in range(m.njnt) if tree(int(m.jnt_bodyid[j])) in trees]


def actuator_efforts(m: Any) -> dict[int, float]:
    """The effort limit of each actuated joint (by MuJoCo joint id) in [N m] or [N].

    Per actuator: ``|gear|`` times its force bound, the ``forcerange`` when it is limited,
    else (for a plain motor, no bias) its gain times the largest ``|ctrlrange|``; several
    actuators on one joint add up; a joint's ``actuatorfrcrange`` caps the sum. Unbounded
    actuators give inf.
    """
    import mujoco

    efforts: dict[int, float] = {}
    for a in range(m.nu):
        if int(m.actuator_trntype[a]) != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        joint = int(m.actuator_trnid[a, 0])
        force = math.inf
        if m.actuator_forcelimited[a]:
            force = float(np.max(np.abs(m.actuator_forcerange[a])))
        elif (
            m.actuator_ctrllimited[a]
            and int(m.actuator_biastype[a]) == mujoco.mjtBias.mjBIAS_NONE
            and int(m.actuator_gaintype[a]) == mujoco.mjtGain.mjGAIN_FIXED
        ):
            force = abs(float(m.actuator_gainprm[a, 0])) * float(
                np.max(np.abs(m.actuator_ctrlrange[a]))
            )
        efforts[joint] = efforts.get(joint, 0.0) + abs(float(m.actuator_gear[a, 0])) * force
    for joint in list(efforts):
        if m.jnt_actfrclimited[joint]:
            cap = float(np.max(np.abs(m.jnt_actfrcrange[joint])))
            efforts[joint] = min(efforts[joint], cap)
    return efforts


def pinocchio_from_mujoco(m: Any, joints: Sequence[str]) -> pin.Model:
    """A Pinocchio model of the hinge and slide trees of a compiled MuJoCo model.

    MuJoCo has resolved defaults, inertias from geometry, fused bodies and frames, so the
    model has MuJoCo's dynamics by construction: body placements, joint anchors and axes,
    inertias, armature, joint ranges and gravity are copied (damping and frictionloss go to
    ``model.damping`` and ``model.friction``, which Pinocchio's algorithms do not use), and the
    actuators' effort limits (:func:`actuator_efforts`) to ``model.effortLimit``. Bodies
    without a joint are merged into their parent's joint; a body with several joints becomes a
    chain. Only the trees that hold ``joints`` are kept (an MJCF scene's objects are not the
    arm); Pinocchio's configuration 0 is MuJoCo's ``qpos0``.

    (From the MuJoCo plant prototype, ``tsmc_pin/simulation/mujoco_model.py`` on the branch
    ``mujoco-arch``: that module should import it from here.)

    Raises:
        UrdfError: If a kept joint is not a hinge or a slide (a free or ball joint).
    """
    import mujoco
    import pinocchio as pin

    model = pin.Model()
    model.name = "mjcf"
    model.gravity = pin.Motion(np.asarray(m.opt.gravity, dtype=float), np.zeros(3))
    efforts = actuator_efforts(m)
    wanted = set(joints)
    parent_joint = {0: 0}  # MuJoCo body -> the Pinocchio joint it moves with
    in_joint = {0: pin.SE3.Identity()}  # the body's frame in that joint's frame
    body_frame = {0: 0}  # MuJoCo body -> its Pinocchio frame (the universe's for the world)
    for b in range(1, m.nbody):
        parent = int(m.body_parentid[b])
        if parent not in parent_joint:  # below a body left out
            continue
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, m.body_quat[b])
        pose = in_joint[parent] * pin.SE3(rotation.reshape(3, 3), m.body_pos[b].copy())
        jid = parent_joint[parent]
        first, count = int(m.body_jntadr[b]), int(m.body_jntnum[b])
        names = [m.joint(first + i).name for i in range(count)]
        if count and not set(names) & wanted:
            continue  # another tree (an object of the scene)
        frame_in_joint = pose
        previous = body_frame[parent]
        for i in range(count):
            j = first + i
            kind = int(m.jnt_type[j])
            if kind not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                what = "free" if kind == mujoco.mjtJoint.mjJNT_FREE else "ball"
                raise UrdfError(
                    "<mjcf>",
                    f"joint {names[i]!r} is a {what} joint: tsmc_pin controls fixed-base arms "
                    "of hinge and slide joints",
                )
            axis = np.asarray(m.jnt_axis[j], dtype=float)
            if i == 0:
                placement = pose * pin.SE3(np.eye(3), m.jnt_pos[j].copy())
            else:  # each further joint of a body in the frame the last one left
                placement = pin.SE3(np.eye(3), (m.jnt_pos[j] - m.jnt_pos[j - 1]).copy())
            joint_model = (
                pin.JointModelRevoluteUnaligned(axis)
                if kind == mujoco.mjtJoint.mjJNT_HINGE
                else pin.JointModelPrismaticUnaligned(axis)
            )
            jid = model.addJoint(jid, joint_model, placement, names[i])
            previous = model.addJointFrame(jid, previous)
            dof, iv, iq = int(m.jnt_dofadr[j]), model.joints[jid].idx_v, model.joints[jid].idx_q
            limit = efforts.get(j, math.inf)
            if math.isfinite(limit):  # else Pinocchio's "no limit" (the largest float)
                model.effortLimit[iv] = limit
                model.lowerEffortLimit[iv] = -limit
            model.armature[iv] = m.dof_armature[dof]
            model.damping[iv] = m.dof_damping[dof]
            model.friction[iv] = m.dof_frictionloss[dof]
            if m.jnt_limited[j]:
                model.lowerPositionLimit[iq] = m.jnt_range[j, 0] - m.qpos0[m.jnt_qposadr[j]]
                model.upperPositionLimit[iq] = m.jnt_range[j, 1] - m.qpos0[m.jnt_qposadr[j]]
            frame_in_joint = pin.SE3(np.eye(3), -m.jnt_pos[j].copy())
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, m.body_iquat[b])
        axes = rotation.reshape(3, 3)
        tensor = axes @ np.diag(m.body_inertia[b]) @ axes.T
        inertia = pin.Inertia(float(m.body_mass[b]), m.body_ipos[b].copy(), tensor)
        if jid:
            model.appendBodyToJoint(jid, frame_in_joint.act(inertia), pin.SE3.Identity())
        body_frame[b] = model.addBodyFrame(m.body(b).name, jid, frame_in_joint, previous)
        parent_joint[b] = jid
        in_joint[b] = frame_in_joint
    return model


# Loading.


def load_mjcf(
    path: Path,
    root: etree._Element,
    package_dirs: Sequence[str | Path] | None = None,
    locked_joints: Mapping[str, float] | None = None,
) -> Any:
    """Read an MJCF file into a :class:`~tsmc_pin.descriptions.loading.LoadedDescription`.

    With MuJoCo installed, MuJoCo compiles it and the model is :func:`pinocchio_from_mujoco`
    of the arm's trees (:func:`arm_joints`); without, Pinocchio's reader where it is exact
    (:func:`pinocchio_exact_reason`), else a refusal.

    Raises:
        UrdfError: If the file is refused (see the module docstring), a locked name is not a
            joint of the arm, or MuJoCo is missing where it is needed.
    """

    files = read_mjcf(path, root, package_dirs)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        model = _pinocchio_reader(files)
    else:
        compiled = compile_mjcf(files)
        joints = arm_joints(compiled)
        if not joints:
            raise UrdfError(path, "the MJCF file has no hinge or slide joint to control")
        try:
            model = pinocchio_from_mujoco(compiled, joints)
        except UrdfError as err:
            raise UrdfError(path, err.reason, hint=err.hint) from None
        left = compiled.njnt - len(joints)
        if left:
            logger.info("%s: %d joints of other bodies (objects of the scene) left out", path, left)
    model.name = str(root.get("model") or path.stem)
    names = set(model.names[1:])
    for name in locked_joints or {}:
        if name not in names:
            raise UrdfError(path, f"cannot lock {name!r}: the arm has no joint of that name")
    dirs = tuple(_unique([lexical_path(d) for d in package_dirs or ()]))
    return LoadedDescription(model, path, dirs, dict(locked_joints or {}), None, "mjcf")


def pinocchio_exact_reason(root: Any) -> str | None:
    """Why Pinocchio's MJCF reader would get this file's dynamics wrong, or None.

    It is exact when every body that moves has an explicit ``<inertial>``, gravity is the
    default, and the compiler does not compute inertias from geometry.
    """
    if _inertia_from_geometry(root):
        return 'its compiler computes every inertia from the geometry (inertiafromgeom="true")'
    settings = [c.get("inertiafromgeom") for c in root.iter("compiler") if c.get("inertiafromgeom")]
    never = bool(settings) and settings[-1] == "false"  # a body without <inertial> is massless
    for option in root.iter("option"):
        gravity = option.get("gravity")
        if gravity is not None and [float(x) for x in gravity.split()] != [0.0, 0.0, -9.81]:
            return f'it sets gravity="{gravity}", which Pinocchio\'s reader ignores'
    worldbody = next(root.iter("worldbody"), None)
    for body in [] if worldbody is None else worldbody.iter("body"):
        moves = any(
            a.find("joint") is not None or a.find("freejoint") is not None
            for a in [body, *body.iterancestors("body")]
        )
        if moves and body.find("inertial") is None and not never:
            return (
                f"body {body.get('name') or '(unnamed)'!r} has no <inertial>: MuJoCo computes its "
                "inertia from its geometry, Pinocchio's reader does not"
            )
    return None


def _pinocchio_reader(files: MjcfFiles) -> pin.Model:
    """Pinocchio's own MJCF reader on the checked text, where it is exact."""
    import os
    import tempfile

    import pinocchio as pin

    reason = pinocchio_exact_reason(files.root)
    if reason is not None:
        raise UrdfError(
            files.path,
            f"MuJoCo is not installed and Pinocchio's MJCF reader cannot read this file: {reason}",
            hint=_MUJOCO_HINT,
        )
    for element in list(files.root.iter("mesh")):  # the dynamics are explicit: no mesh needed
        for geom in [g for g in files.root.iter("geom") if g.get("mesh") == element.get("name")]:
            geom.getparent().remove(geom)
        element.getparent().remove(element)
    from lxml import etree

    for body in files.root.iter("body"):  # inertiafromgeom="false": massless, as MuJoCo has it
        if body.find("inertial") is None:
            inertial = etree.Element("inertial", pos="0 0 0", mass="0", diaginertia="0 0 0")
            body.insert(0, inertial)
    fd, name = tempfile.mkstemp(suffix=".xml", prefix="tsmc-pin-mjcf-")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as stream:
            stream.write(files.text)
        with native_stderr():
            try:
                return pin.buildModelFromMJCF(name)
            except (RuntimeError, ValueError) as err:
                raise UrdfError(
                    files.path, f"Pinocchio's MJCF reader refuses it: {pinocchio_reason(str(err))}"
                ) from None
    finally:
        os.unlink(name)


# The viewer's geometry.

#: MuJoCo's geom groups its viewer shows by default (collision geoms usually sit in 3).
VISIBLE_GROUPS = (0, 1, 2)


def visual_geometry(
    path: str | Path, package_dirs: Sequence[str | Path] | None = None
) -> tuple[pin.Model, pin.GeometryModel]:
    """The arm's model and its visible geoms (groups :data:`VISIBLE_GROUPS`), as MuJoCo
    compiled them: primitives as coal shapes, meshes as coal BVH models of MuJoCo's own vertices
    and faces (already checked and re-centred by MuJoCo), coloured as the file colours them.

    Raises:
        UrdfError: As :func:`load_mjcf`, and if MuJoCo is not installed (the geometry is
            MuJoCo's).
    """
    import coal
    import mujoco
    import pinocchio as pin

    file, root, _ = read_description(path, package_dirs)
    m = compile_mjcf(read_mjcf(file, root, package_dirs))
    model = pinocchio_from_mujoco(m, arm_joints(m))
    model.name = str(root.get("model") or file.stem)
    geometry = pin.GeometryModel()
    frames = {str(f.name): i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY}
    types = mujoco.mjtGeom
    for g in range(m.ngeom):
        body = m.body(int(m.geom_bodyid[g])).name
        if body not in frames or int(m.geom_group[g]) not in VISIBLE_GROUPS:
            continue
        kind, size = int(m.geom_type[g]), m.geom_size[g]
        if kind == types.mjGEOM_SPHERE:
            shape = coal.Sphere(float(size[0]))
        elif kind == types.mjGEOM_CAPSULE:
            shape = coal.Capsule(float(size[0]), 2 * float(size[1]))
        elif kind == types.mjGEOM_CYLINDER:
            shape = coal.Cylinder(float(size[0]), 2 * float(size[1]))
        elif kind == types.mjGEOM_BOX:
            shape = coal.Box(*(2 * np.asarray(size, dtype=float)))
        elif kind == types.mjGEOM_ELLIPSOID:
            shape = coal.Ellipsoid(*np.asarray(size, dtype=float))
        elif kind == types.mjGEOM_MESH:
            mesh = int(m.geom_dataid[g])
            first, count = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
            face, faces = int(m.mesh_faceadr[mesh]), int(m.mesh_facenum[mesh])
            shape = coal.BVHModelOBBRSS()
            shape.beginModel(faces, count)
            shape.addVertices(np.asarray(m.mesh_vert[first : first + count], dtype=float))
            shape.addTriangles(np.asarray(m.mesh_face[face : face + faces], dtype=np.int64))
            shape.endModel()
        else:  # planes and height fields are the scene's, not the arm's
            continue
        frame = model.frames[frames[body]]
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, m.geom_quat[g])
        place = frame.placement * pin.SE3(rotation.reshape(3, 3), m.geom_pos[g].copy())
        name = m.geom(g).name or f"{body}_geom{g}"
        obj = pin.GeometryObject(name, frame.parentJoint, frames[body], place, shape)
        rgba = np.asarray(m.geom_rgba[g], dtype=float)
        material = int(m.geom_matid[g])
        if material >= 0 and np.allclose(rgba, [0.5, 0.5, 0.5, 1.0]):  # MuJoCo's default
            rgba = np.asarray(m.mat_rgba[material], dtype=float)
        obj.meshColor = rgba
        obj.overrideMaterial = True  # the file's colour, on meshes too
        geometry.addGeometryObject(obj)
    return model, geometry
