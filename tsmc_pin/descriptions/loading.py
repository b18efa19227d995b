"""Loading a checked description into a :class:`pinocchio.Model` (and into yourdfpy).

:func:`load_description` is the one front door of the dynamics: it reads and checks the file,
completes the locks of mimic joints, warns about visual files that cannot be used (they never
block the dynamics) and builds the Pinocchio model from the checked text, turning anything
urdfdom still prints as an error into a :class:`~tsmc_pin.errors.UrdfError`. It returns
Pinocchio's own model: :class:`tsmc_pin.PinocchioModel` is built on top of it, and this package
knows nothing of it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
import threading
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import UrdfError

if TYPE_CHECKING:
    from lxml import etree


import pinocchio as pin

from ._text import one_line
from .checks import check_urdf_tree
from .folders import _unique, lexical_path
from .mesh_files import store
from .visuals import check_meshes, visual_files
from .xml import canonical_text, parse_urdf_xml, read_urdf_text

logger = logging.getLogger(__name__)


def check_urdf_file(
    path: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    locked: frozenset[str] = frozenset(),
) -> tuple[Path, etree._Element, dict[str, Path]]:
    """Read, parse and check a URDF file; the common front of every loader.

    Returns:
        The resolved path, the checked ``<robot>`` element and the resolved meshes.

    Raises:
        UrdfError: If anything is refused.
    """
    urdf_path, text = read_urdf_text(path)
    root = parse_urdf_xml(urdf_path, text)
    check_urdf_tree(urdf_path, root, locked)
    meshes = check_meshes(urdf_path, root, package_dirs)
    return urdf_path, root, meshes


@dataclass(frozen=True, eq=False)
class LoadedDescription:
    """A checked description, built as Pinocchio's model.

    Attributes:
        model: The whole model as described (nothing locked yet).
        path: The description file (absolute, lexical).
        package_dirs: The folders the user named for ``package://`` files.
        locked_joints: The joints to lock, name -> position in [rad] or [m]: the ones asked
            for, with each mimic joint of a locked master added at its position.
    """

    model: pin.Model
    path: Path
    package_dirs: tuple[Path, ...]
    locked_joints: dict[str, float]


def load_description(
    path: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    locked_joints: Mapping[str, float] | None = None,
) -> LoadedDescription:
    """Read, check and build a URDF as a :class:`pinocchio.Model`.

    The dynamics come from the inertials: no mesh is read. Mesh and texture files that are
    missing or outside the allowed folders are logged as warnings, never refused
    (:func:`~tsmc_pin.descriptions.visuals.check_meshes`).

    Args:
        path: The URDF file.
        package_dirs: Folders that contain the packages named in ``package://`` URIs.
        locked_joints: Joints that will be locked (name -> position); a mimic joint whose
            master is locked is added, at ``multiplier * position + offset``.

    Raises:
        UrdfError: If the file is refused (see :mod:`tsmc_pin.descriptions`), a locked name is
            not a joint, a mimic joint moves (its master is not locked), or urdfdom refuses it.
    """
    urdf_path, text = read_urdf_text(path)
    root = parse_urdf_xml(urdf_path, text)
    if locked_joints:
        _check_locked_names(urdf_path, root, locked_joints)
    locks = complete_mimic_locks(urdf_path, root, locked_joints)
    check_urdf_tree(urdf_path, root, frozenset(locks))
    check_meshes(urdf_path, root, package_dirs)
    with native_stderr() as messages:
        try:
            model = pin.buildModelFromXML(canonical_text(root))
        except (RuntimeError, ValueError) as err:
            model = None
            failure = one_line(str(err)) or type(err).__name__
    errors = [m for m in messages if m.startswith("Error:")]
    for message in messages:
        logger.debug("urdfdom: %s", message)
    if errors:  # urdfdom may report an error and still return a (wrong) model
        reason = one_line(errors[0].removeprefix("Error:"))
        raise UrdfError(urdf_path, f"Pinocchio (urdfdom) refuses it: {reason}")
    if model is None:
        raise UrdfError(urdf_path, f"Pinocchio cannot build a model: {failure}")
    dirs = tuple(_unique([lexical_path(d) for d in package_dirs or ()]))
    logger.debug("read %s: %d joints", urdf_path, model.njoints - 1)
    return LoadedDescription(model, urdf_path, dirs, locks)


def _check_locked_names(
    path: Path, root: etree._Element, locked_joints: Mapping[str, float]
) -> None:
    names = {joint.get("name") for joint in root.iter("joint")}
    for name in locked_joints:
        if name not in names:
            raise UrdfError(path, f"cannot lock {name!r}: the URDF has no joint of that name")


def complete_mimic_locks(
    path: Path, root: Any, locked_joints: Mapping[str, float] | None
) -> dict[str, float]:
    """Lock each mimic joint with its master, at ``multiplier * master + offset``.

    Args:
        path: The URDF, for messages.
        root: Its parsed ``<robot>`` element.
        locked_joints: The joints the user locks, name -> position in [rad] or [m].

    Returns:
        The locks with the mimic joints added (the input is not modified).

    Raises:
        UrdfError: If a mimic joint's master is not locked (naming what to lock), or a mimic
            joint is locked at a value that disagrees with its master's.
    """
    mimics: dict[str, tuple[str, float, float]] = {}
    for joint in root.iter("joint"):
        mimic = joint.find("mimic")
        if mimic is None:
            continue
        try:
            multiplier = float(mimic.get("multiplier", "1"))
            offset = float(mimic.get("offset", "0"))
        except ValueError:
            raise UrdfError(
                path, f"joint {joint.get('name')!r}: mimic multiplier or offset is not a number"
            ) from None
        mimics[str(joint.get("name"))] = (str(mimic.get("joint")), multiplier, offset)
    locks = dict(locked_joints or {})
    for _ in range(len(mimics)):  # a chain of mimics settles in at most this many passes
        for name, (master, multiplier, offset) in mimics.items():
            if master in locks and name not in locks:
                locks[name] = multiplier * float(locks[master]) + offset
                logger.info("locked mimic joint %s at %g with %s", name, locks[name], master)
    for name, (master, multiplier, offset) in mimics.items():
        if master not in locks:
            moving = f"is locked while {master!r} moves" if name in locks else "is not locked"
            raise UrdfError(
                path,
                f"joint {name!r} mimics {master!r} and {moving}; tsmc_pin does not simulate "
                "mimic joints",
                hint=f"lock {master!r} and {name!r} follows it: --lock {master}=VALUE "
                f"(or locked_joints={{{master!r}: VALUE}})",
            )
        expected = multiplier * float(locks[master]) + offset
        if abs(float(locks[name]) - expected) > 1e-9 * max(1.0, abs(expected)):
            raise UrdfError(
                path,
                f"joint {name!r} is locked at {float(locks[name]):g} but mimics {master!r} "
                f"locked at {float(locks[master]):g}, which puts it at {expected:g}",
                hint=f"leave {name!r} out of the locked joints; it follows {master!r}",
            )
    return locks


def load_yourdfpy(
    path: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    load_meshes: bool = False,
    build_scene_graph: bool = True,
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

    urdf_path, text = read_urdf_text(path)
    root = parse_urdf_xml(urdf_path, text)
    check_urdf_tree(urdf_path, root, frozenset(j.get("name") for j in root.iter("joint")))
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


@contextlib.contextmanager
def native_stderr() -> Iterator[list[str]]:
    """Capture what C++ code writes to file descriptor 2 (urdfdom's error messages).

    The lines are appended to the yielded list when the block ends. File descriptor 2 is
    process-wide, so another thread's stderr output during the block is captured too, and
    captures are serialized by a lock: two threads redirecting at once would otherwise restore
    each other's temporary file as stderr.
    """
    lines: list[str] = []
    with _STDERR_LOCK:
        try:
            saved = os.dup(2)
        except OSError:  # pragma: no cover - no stderr at all
            yield lines
            return
        try:
            with tempfile.TemporaryFile() as capture:
                sys.stderr.flush()
                os.dup2(capture.fileno(), 2)
                try:
                    yield lines
                finally:
                    os.dup2(saved, 2)
                    capture.seek(0)
                    text = capture.read(1 << 20).decode("utf-8", errors="replace")
                    lines.extend(line.strip() for line in text.splitlines() if line.strip())
        finally:
            os.close(saved)


_STDERR_LOCK = threading.Lock()
