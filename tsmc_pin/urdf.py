"""Reading URDF files safely: one parser with entity resolution off, then Pinocchio.

A URDF is input from elsewhere. Before Pinocchio sees it, the text is parsed by lxml with
entity resolution, DTD loading and network access off, and refused if it declares entities,
is not a ``<robot>``, or uses joints the toolkit does not support (floating or planar bases,
mimic joints). Pinocchio then builds the model from the checked text.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import ModelError, UrdfError

if TYPE_CHECKING:
    from lxml import etree

    from .models.pinocchio_model import PinocchioModel

logger = logging.getLogger(__name__)

#: Largest URDF file accepted, in bytes. Real arm descriptions are well under 1 MB.
MAX_URDF_BYTES = 20 * 1024 * 1024

SUPPORTED_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")


def read_urdf_text(path: str | Path) -> tuple[Path, str]:
    """Read a URDF file and return its resolved path and text.

    Raises:
        UrdfError: If the file is missing, a folder, too large, or not UTF-8 text.
    """
    urdf_path = Path(path).expanduser()
    if not urdf_path.exists():
        raise UrdfError(urdf_path, "no such file")
    if not urdf_path.is_file():
        raise UrdfError(urdf_path, "not a file")
    size = urdf_path.stat().st_size
    if size == 0:
        raise UrdfError(urdf_path, "the file is empty")
    if size > MAX_URDF_BYTES:
        raise UrdfError(
            urdf_path, f"the file is {size / 2**20:.1f} MiB, more than the limit of "
            f"{MAX_URDF_BYTES / 2**20:.0f} MiB for a URDF"
        )
    try:
        text = urdf_path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise UrdfError(urdf_path, f"not UTF-8 text (byte {err.start})") from None
    except OSError as err:
        raise UrdfError(urdf_path, f"cannot read: {err.strerror}") from None
    return urdf_path.resolve(), text


def parse_urdf_xml(path: str | Path, text: str) -> etree._Element:
    """Parse URDF text with a hardened parser and return the ``<robot>`` element.

    Raises:
        UrdfError: If the text is not well-formed XML, declares a DTD or entities, or its
            root element is not ``<robot>``.
    """
    from lxml import etree

    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise UrdfError(
            path, "the file declares a DOCTYPE or entities, which a URDF never needs",
            hint="remove the <!DOCTYPE ...> block; tsmc_pin does not expand XML entities",
        )
    parser = etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        load_dtd=False,
        dtd_validation=False,
        huge_tree=False,
        remove_comments=True,
    )
    try:
        root = etree.fromstring(text.encode("utf-8"), parser)
    except etree.XMLSyntaxError as err:
        raise UrdfError(path, f"not well-formed XML: {err}") from None
    if root is None or root.tag != "robot":
        tag = None if root is None else root.tag
        raise UrdfError(path, f"the root element is <{tag}>, a URDF needs <robot>")
    return root


def check_urdf_tree(
    path: str | Path, root: etree._Element, locked: frozenset[str] = frozenset()
) -> None:
    """Refuse URDF content the toolkit does not support, with a message that says why.

    Args:
        path: The URDF, for messages.
        root: The parsed ``<robot>`` element.
        locked: Names of joints that will be locked (a locked mimic joint is fine).

    Raises:
        UrdfError: On unsupported joint types, unlocked mimic joints or a missing joint type.
    """
    for joint in root.iter("joint"):
        name = joint.get("name", "?")
        kind = joint.get("type")
        if kind in ("floating", "planar"):
            raise UrdfError(
                path, f"joint {name!r} is {kind}: tsmc_pin controls fixed-base arms only",
                hint="fix the base to the world (type=\"fixed\") or remove the root joint",
            )
        if kind not in SUPPORTED_JOINT_TYPES:
            raise UrdfError(
                path, f"joint {name!r} has type {kind!r}; supported: "
                + ", ".join(SUPPORTED_JOINT_TYPES)
            )
        if joint.find("mimic") is not None and name not in locked:
            raise UrdfError(
                path, f"joint {name!r} is a mimic joint, which tsmc_pin does not simulate",
                hint=f"lock it: --lock {name}=0 (or locked_joints={{{name!r}: 0.0}})",
            )


def load_urdf_model(
    cls: type[PinocchioModel],
    path: str | Path,
    package_dirs: Sequence[str | Path] | None,
    locked_joints: Mapping[str, float] | None,
) -> PinocchioModel:
    """Implementation of :meth:`PinocchioModel.from_urdf`."""
    import pinocchio as pin

    urdf_path, text = read_urdf_text(path)
    root = parse_urdf_xml(urdf_path, text)
    if locked_joints:
        _check_locked_names(urdf_path, root, locked_joints)
    check_urdf_tree(urdf_path, root, frozenset(locked_joints or ()))
    try:
        model = pin.buildModelFromXML(text)
    except (RuntimeError, ValueError) as err:
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise UrdfError(urdf_path, f"Pinocchio cannot build a model: {reason}") from None
    dirs = [Path(d).expanduser().resolve() for d in package_dirs or ()]
    try:
        loaded = cls(model, urdf_path=urdf_path, package_dirs=dirs)
        if locked_joints:
            loaded = loaded.locked(locked_joints)
        loaded.check_mass_matrix()
    except ModelError as err:
        raise UrdfError(urdf_path, err.reason, hint=err.hint) from None
    logger.debug("loaded %s: nq=%d nv=%d", urdf_path, loaded.nq, loaded.nv)
    return loaded


def _check_locked_names(
    path: Path, root: etree._Element, locked_joints: Mapping[str, float]
) -> None:
    names = {joint.get("name") for joint in root.iter("joint")}
    for name in locked_joints:
        if name not in names:
            raise UrdfError(path, f"cannot lock {name!r}: the URDF has no joint of that name")


def load_yourdfpy(
    path: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    load_meshes: bool = False,
):  # -> yourdfpy.URDF (kept untyped: yourdfpy ships no type hints)
    """Read a URDF with yourdfpy, after the same safety checks as :func:`load_urdf_model`.

    yourdfpy parses with lxml's default parser, so it is only ever handed text that
    :func:`parse_urdf_xml` has accepted (no DOCTYPE, no entities).

    Raises:
        UrdfError: If the file is refused or yourdfpy cannot read it.
    """
    import io

    import yourdfpy

    urdf_path, text = read_urdf_text(path)
    root = parse_urdf_xml(urdf_path, text)
    check_urdf_tree(urdf_path, root, frozenset(j.get("name") for j in root.iter("joint")))
    try:
        return yourdfpy.URDF.load(
            io.BytesIO(text.encode("utf-8")),
            mesh_dir=str(urdf_path.parent),
            load_meshes=load_meshes,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
        )
    except Exception as err:  # yourdfpy raises bare exceptions of many kinds
        raise UrdfError(urdf_path, f"yourdfpy cannot read it: {err}") from None
