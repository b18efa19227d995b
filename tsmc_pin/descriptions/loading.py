"""Loading a checked description into a :class:`pinocchio.Model` (and into yourdfpy).

:func:`load_description` is the one front door of the dynamics: it reads and checks the file,
completes the locks of mimic joints, warns about visual files that cannot be used (they never
block the dynamics) and builds the Pinocchio model from the checked text, turning anything
urdfdom still prints as an error into a :class:`~tsmc_pin.errors.UrdfError`. It returns
Pinocchio's own model: :class:`tsmc_pin.PinocchioModel` is built on top of it, and this package
knows nothing of it.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import UrdfError

if TYPE_CHECKING:
    from lxml import etree


import pinocchio as pin

from ._text import one_line
from .built import LoadedDescription, native_stderr, pinocchio_reason
from .checks import check_urdf_tree, placeholder_inertials, raise_problems, urdf_problems
from .folders import _unique, lexical_path
from .mesh_files import store
from .mimic import (
    Mimic,
    complete_mimic_locks,
    flatten_mimic_chains,
    free_mimics,
    mimic_build_problems,
    mimic_joints,
    prepare_mimics,
)
from .mjcf import load_mjcf
from .reading import read_description, read_urdf
from .visuals import check_meshes, visual_files, warn_once
from .xml import canonical_text

logger = logging.getLogger(__name__)


def check_urdf_file(
    path: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    locked: frozenset[str] = frozenset(),
    xacro_args: Mapping[str, str] | None = None,
) -> tuple[Path, etree._Element, dict[str, Path]]:
    """Read, parse and check a URDF (or xacro) file; the common front of every URDF reader.

    Returns:
        The resolved path, the checked ``<robot>`` element and the resolved meshes.

    Raises:
        UrdfError: If anything is refused.
    """
    urdf_path, root = read_urdf(path, package_dirs, xacro_args)
    check_urdf_tree(urdf_path, root, locked)
    meshes = check_meshes(urdf_path, root, package_dirs)
    return urdf_path, root, meshes


def description_problems(
    path: Path, root: etree._Element, locked_joints: Mapping[str, float] | None = None
) -> tuple[dict[str, float], dict[str, Mimic], list[UrdfError]]:
    """Every problem of a parsed URDF loaded with these locks, in the one order all commands
    report them: the tree checks (:func:`~tsmc_pin.descriptions.checks.urdf_problems`), the
    locked names, the mimic joints, the locks of mimic joints, what Pinocchio cannot build.

    Returns:
        The locks with the mimic joints of locked masters added, the mimic joints, and the
        problems (empty when the description loads).
    """
    problems = urdf_problems(path, root)
    names = {joint.get("name") for joint in root.iter("joint")}
    for name in locked_joints or {}:
        if name not in names:
            problems.append(
                UrdfError(path, f"cannot lock {name!r}: the URDF has no joint of that name")
            )
    mimics, found = mimic_joints(path, root)
    problems += found
    locks, found = complete_mimic_locks(path, mimics, locked_joints)
    problems += found
    problems += mimic_build_problems(path, root, free_mimics(mimics, locks))
    return locks, mimics, problems


def load_description(
    path: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    locked_joints: Mapping[str, float] | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> LoadedDescription:
    """Read, check and build a URDF, xacro or MJCF file as a :class:`pinocchio.Model`.

    The format is told by content (:func:`~tsmc_pin.descriptions.reading.read_description`):
    a xacro file is expanded and then read as a URDF; an MJCF file is read by
    :func:`~tsmc_pin.descriptions.mjcf.load_mjcf`.

    The dynamics come from the inertials: no mesh is read. Mesh and texture files that are
    missing or outside the allowed folders are logged as warnings, never refused
    (:func:`~tsmc_pin.descriptions.visuals.check_meshes`). A mimic joint whose master moves
    follows it: the model is built with Pinocchio's mimic joints
    (``buildModelFromXML(..., mimic=True)``), and the same tree without them is built too.

    Args:
        path: The URDF file.
        package_dirs: Folders that contain the packages named in ``package://`` URIs.
        locked_joints: Joints that will be locked (name -> position); a mimic joint whose
            master is locked is added, at ``multiplier * position + offset``.
        xacro_args: Values of a xacro file's ``<xacro:arg>`` (name -> value).

    Raises:
        UrdfError: If the file is refused (see :mod:`tsmc_pin.descriptions`), a locked name is
            not a joint, a mimic joint is locked while its master moves, or urdfdom refuses
            it; every problem at once (:func:`description_problems`).
    """
    urdf_path, root, found = read_description(path, package_dirs, xacro_args)
    if found == "mjcf":
        return load_mjcf(urdf_path, root, package_dirs, locked_joints)
    locks, mimics, problems = description_problems(urdf_path, root, locked_joints)
    raise_problems(urdf_path, problems)
    check_meshes(urdf_path, root, package_dirs)
    placeholder = placeholder_inertials(root)
    if placeholder:
        warn_once(urdf_path, placeholder)
    moving, renamed = prepare_mimics(root, mimics, locks)
    checked = canonical_text(root)
    model = build_model(urdf_path, checked, mimic=moving, renamed=renamed)
    unmimicked = build_model(urdf_path, checked, renamed=renamed) if moving else None
    dirs = tuple(_unique([lexical_path(d) for d in package_dirs or ()]))
    logger.debug("read %s: %d joints", urdf_path, model.njoints - 1)
    args = dict(xacro_args or {}) if found == "xacro" else {}
    return LoadedDescription(model, urdf_path, dirs, locks, unmimicked, found, args)


def build_model(
    path: Path, text: str, *, mimic: bool = False, renamed: Mapping[str, str] | None = None
) -> pin.Model:
    """Pinocchio's model of checked URDF text; urdfdom's errors become a UrdfError.

    Args:
        path: The description, for messages.
        text: The checked URDF text.
        mimic: Build mimic joints as Pinocchio's mimic joints.
        renamed: The temporary joint names the text uses (original -> temporary, see
            :func:`~tsmc_pin.descriptions.mimic.prepare_mimics`): the model's joint and
            frame names are given back their original names.

    Raises:
        UrdfError: If urdfdom reports an error or Pinocchio cannot build the model.
    """
    with native_stderr() as messages:
        try:
            model = (
                pin.buildModelFromXML(text, mimic=True) if mimic else pin.buildModelFromXML(text)
            )
        except (RuntimeError, ValueError) as err:
            model = None
            failure = pinocchio_reason(str(err)) or type(err).__name__
    errors = [m for m in messages if m.startswith("Error:")]
    for message in messages:
        logger.debug("urdfdom: %s", message)
    if errors:  # urdfdom may report an error and still return a (wrong) model
        reason = one_line(errors[0].removeprefix("Error:"))
        raise UrdfError(path, f"Pinocchio (urdfdom) refuses it: {reason}")
    if model is None:
        raise UrdfError(path, f"Pinocchio cannot build a model: {failure}")
    if renamed:
        original = {temporary: name for name, temporary in renamed.items()}
        for index, name in enumerate(model.names):
            model.names[index] = original.get(name, name)
        for frame in model.frames:
            frame.name = original.get(frame.name, frame.name)
    return model


def load_yourdfpy(
    path: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    load_meshes: bool = False,
    build_scene_graph: bool = True,
    xacro_args: Mapping[str, str] | None = None,
) -> Any:  # a yourdfpy.URDF (yourdfpy ships no type hints)
    """Read a URDF with yourdfpy, after the same checks as :func:`load_description`.

    ``build_scene_graph=False`` skips trimesh's scene graph (``get_transform`` is then not
    available; :mod:`tsmc_pin.experiments.verification` composes yourdfpy's joint transforms
    itself).

    yourdfpy parses with lxml's default parser (entities on) and looks for meshes in every
    parent folder, and trimesh follows the files a mesh names, so yourdfpy is only ever
    handed the checked, re-serialized tree, and its mesh lookup is replaced: with
    ``load_meshes``, each visual mesh is the viewer's checked copy
    (:func:`tsmc_pin.descriptions.visuals.visual_files`) and a mesh that cannot be drawn is skipped.

    Raises:
        UrdfError: If the file is refused or yourdfpy cannot read it.
        MeshError: With ``load_meshes``, if a visual mesh is broken or too large.
    """
    import io

    import yourdfpy

    urdf_path, root = read_urdf(path, package_dirs, xacro_args)
    check_urdf_tree(urdf_path, root)
    flatten_mimic_chains(root, mimic_joints(urdf_path, root)[0])
    meshes = {uri: str(path) for uri, path in check_meshes(urdf_path, root, package_dirs).items()}
    if load_meshes:
        checked = visual_files(urdf_path, root, package_dirs)
        meshes = {uri: str(store(mesh)) for uri, mesh in checked.meshes.items()}

    def filename_handler(fname: str) -> str:
        return meshes.get(fname, "")  # "" is no file: yourdfpy skips the mesh

    try:
        return yourdfpy.URDF.load(
            io.BytesIO(canonical_text(root).encode("utf-8")),
            filename_handler=filename_handler,
            load_meshes=load_meshes,
            build_scene_graph=build_scene_graph,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except UrdfError:
        raise
    except Exception as err:  # yourdfpy raises bare exceptions of many kinds
        raise UrdfError(urdf_path, f"yourdfpy cannot read it: {one_line(str(err))}") from None
