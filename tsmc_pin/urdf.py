"""Reading URDF files safely: one hardened parser, full checks, then Pinocchio.

A URDF is input from elsewhere, and neither Pinocchio (urdfdom) nor yourdfpy can be trusted
with a broken one: urdfdom prints to stderr and silently drops an inertial whose mass is
``nan`` (a massless link), accepts negative masses, a link with two parents (it builds a
garbage model with two joints of one name) or a zero joint axis, and crashes the process
(stack overflow) on very deep chains; Pinocchio's ``Data`` grows with the cube of the number of
degrees of freedom (1.8 GB at 300); yourdfpy parses with entity expansion on. So, before either
of them sees the text, this module:

1. reads at most :data:`MAX_URDF_BYTES` of a regular, non-empty, UTF-8 file;
2. parses it with lxml with entity resolution, DTD loading and network access off, and refuses
   any DOCTYPE or entity declaration (no external entity is ever read, no entity bomb expands);
3. checks the tree: one ``<robot>`` with a name, unique non-empty link and joint names, every
   joint with one existing parent and child, one root, no cycle, no link with two parents, at
   most :data:`MAX_LINKS` links and :data:`MAX_DOF` degrees of freedom, only fixed-base joint
   types, no unlocked mimic joint;
4. checks every number: finite, the right count (``xyz`` has 3), masses >= 0, inertia tensors
   positive semi-definite (a triangle-inequality violation, common in real URDFs, is logged
   as a warning), non-zero axes, limits with
   ``lower <= upper`` and non-negative effort and velocity, non-negative geometry sizes;
5. resolves every mesh to a file inside the URDF's folder or a given package folder
   (:func:`resolve_mesh_path`); remote URIs and paths that escape those folders are refused.

Pinocchio and yourdfpy then get the re-serialized, checked tree (no comments, no DTD), and
anything urdfdom still prints as an error is turned into a :class:`UrdfError`.
"""

from __future__ import annotations

import contextlib
import contextvars
import logging
import math
import os
import re
import sys
import tempfile
import threading
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal
from urllib.parse import unquote, urlparse

from .errors import ModelError, UrdfError

if TYPE_CHECKING:
    from lxml import etree

    from .models.pinocchio_model import PinocchioModel

logger = logging.getLogger(__name__)

#: Largest URDF file accepted, in bytes. Real arm descriptions are well under 1 MB.
MAX_URDF_BYTES = 20 * 1024 * 1024

#: Most links accepted. urdfdom and Pinocchio walk the tree recursively: a chain of ~5000
#: links overflows the C stack (the process dies), and building slows quadratically with size.
MAX_LINKS = 1000

#: Most degrees of freedom accepted. Pinocchio's ``Data`` holds nv x nv x nv tensors: about
#: 200 MB at 128 degrees of freedom, 1.8 GB at 300.
MAX_DOF = 128

#: Most XML tags (counted as ``<`` characters before parsing) accepted. A real URDF has a few
#: thousand; 20 MiB of tiny elements would make lxml build a tree of half a gigabyte.
MAX_XML_TAGS = 200_000

SUPPORTED_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")

#: Degrees of freedom of each supported joint type.
_JOINT_DOF = {"revolute": 1, "continuous": 1, "prismatic": 1, "fixed": 0}

#: A decimal number as URDF parsers read it (no ``1_000``, no hex, no ``nan``).
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_DECLARATION = re.compile(r"<!\s*(?:DOCTYPE|ENTITY)", re.IGNORECASE)
_NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)

#: Numeric attributes by element tag: attribute -> (number of values, smallest allowed value).
_NUMERIC_ATTRIBUTES: dict[str, dict[str, tuple[int, float | None]]] = {
    "origin": {"xyz": (3, None), "rpy": (3, None)},
    "axis": {"xyz": (3, None)},
    "limit": {"lower": (1, None), "upper": (1, None), "effort": (1, 0.0), "velocity": (1, 0.0)},
    "dynamics": {"damping": (1, None), "friction": (1, None)},
    "calibration": {"rising": (1, None), "falling": (1, None), "reference_position": (1, None)},
    "safety_controller": {
        "soft_lower_limit": (1, None),
        "soft_upper_limit": (1, None),
        "k_position": (1, None),
        "k_velocity": (1, None),
    },
    "mimic": {"multiplier": (1, None), "offset": (1, None)},
    "mass": {"value": (1, 0.0)},
    "inertia": {name: (1, None) for name in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
    "box": {"size": (3, 0.0)},
    "cylinder": {"radius": (1, 0.0), "length": (1, 0.0)},
    "capsule": {"radius": (1, 0.0), "length": (1, 0.0)},
    "sphere": {"radius": (1, 0.0)},
    "mesh": {"scale": (3, None)},
    "color": {"rgba": (4, None)},
}

#: Largest magnitude of a length, angle, mass, inertia, axis or scale. Numbers beyond it are
#: no arm's, and near the float limit they overflow Pinocchio into a NaN mass matrix
#: (xyz="0 0 1e308" does). Limits, damping and friction are exempt: huge means "unbounded".
MAX_MAGNITUDE = 1e9
_UNBOUNDED_TAGS = frozenset({"limit", "safety_controller", "dynamics", "calibration"})

#: Tolerances of the inertia checks: relative (CAD exporters round to about 6 digits) and
#: absolute in [kg m^2] (iCub writes a zero tensor as +-2e-35).
_INERTIA_RTOL = 1e-6
_INERTIA_ATOL = 1e-15

#: A package name as ROS allows it (no path separators, no leading dot).
_PACKAGE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


# Reading and parsing.


def read_urdf_text(path: str | Path) -> tuple[Path, str]:
    """Read a URDF file and return its absolute path (symbolic links kept) and text.

    Raises:
        UrdfError: If the file is missing, not a regular file, empty, larger than
            :data:`MAX_URDF_BYTES`, or not UTF-8 text.
    """
    # The file read is the one whose folder the meshes are looked up from: ``..`` removed
    # lexically from the name as given (see :func:`lexical_path`).
    urdf_path = lexical_path(path)
    try:
        if not urdf_path.exists():
            raise UrdfError(urdf_path, "no such file")
        if urdf_path.is_dir():
            raise UrdfError(urdf_path, "it is a folder, not a URDF file")
        if not urdf_path.is_file():  # a FIFO or device would block or never end
            raise UrdfError(urdf_path, "not a regular file")
        size = urdf_path.stat().st_size
    except UrdfError:
        raise
    except (OSError, ValueError) as err:  # ValueError: a NUL byte in the path
        why = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        raise UrdfError(urdf_path, f"cannot read: {why}") from None
    if size == 0:
        raise UrdfError(urdf_path, "the file is empty")
    if size > MAX_URDF_BYTES:
        raise UrdfError(
            urdf_path,
            f"the file is {size / 2**20:.1f} MiB, more than the limit of "
            f"{MAX_URDF_BYTES / 2**20:.0f} MiB for a URDF",
        )
    try:
        with open(urdf_path, "rb") as stream:
            data = stream.read(MAX_URDF_BYTES + 1)  # the file may grow after the stat
    except OSError as err:
        raise UrdfError(urdf_path, f"cannot read: {err.strerror or err}") from None
    if len(data) > MAX_URDF_BYTES:
        raise UrdfError(urdf_path, f"the file is larger than {MAX_URDF_BYTES} bytes")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise UrdfError(
            urdf_path,
            f"not UTF-8 text (byte {err.start})",
            hint="save the URDF as UTF-8 (tsmc_pin reads no other encoding)",
        ) from None
    if not text.strip():
        raise UrdfError(urdf_path, "the file is empty (only white space)")
    return urdf_path, text


def parse_urdf_xml(path: str | Path, text: str) -> etree._Element:
    """Parse URDF text with a hardened parser and return the ``<robot>`` element.

    Entity resolution, DTD loading and network access are off, and any DOCTYPE or entity
    declaration is refused before parsing, so no external file is ever read and no entity
    expands.

    Raises:
        UrdfError: If the text is not well-formed XML, declares a DTD or entities, or its
            root element is not ``<robot>``.
    """
    from lxml import etree

    if _DECLARATION.search(text):
        raise UrdfError(
            path,
            "the file declares a DOCTYPE or entities, which a URDF never needs",
            hint="remove the <!DOCTYPE ...> block; tsmc_pin does not expand XML entities",
        )
    tags = text.count("<")
    if tags > MAX_XML_TAGS:
        raise UrdfError(
            path, f"the file has {tags} XML tags, more than the limit of {MAX_XML_TAGS} for a URDF"
        )
    parser = etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        load_dtd=False,
        dtd_validation=False,
        huge_tree=False,
        remove_comments=True,
        remove_pis=True,
    )
    try:
        root = etree.fromstring(text.encode("utf-8"), parser)
    except etree.XMLSyntaxError as err:
        message = re.sub(r"\s*\(<string>, line \d+\)$", "", _one_line(str(err)))
        raise UrdfError(path, f"not well-formed XML: {message}") from None
    if root is None:
        raise UrdfError(path, "not XML: no root element")
    if root.getroottree().docinfo.doctype:  # pragma: no cover - refused above
        raise UrdfError(path, "the file declares a DOCTYPE, which a URDF never needs")
    if root.tag != "robot":
        raise UrdfError(path, f"the root element is <{root.tag}>, a URDF needs <robot>")
    # Expanded URDFs often keep xmlns:xacro on <robot>; only xacro elements mean unexpanded.
    xacro_tag = f"{{{_XACRO_NAMESPACE}}}"
    if any(isinstance(e.tag, str) and e.tag.startswith(xacro_tag) for e in root.iter()):
        raise UrdfError(
            path,
            "this is a xacro file (it has xacro: elements), not a plain URDF",
            hint=f"expand it first: xacro {Path(path).name} > robot.urdf",
        )
    return root


#: The namespace of xacro macros; a URDF that still uses it must be expanded first.
_XACRO_NAMESPACE = "http://www.ros.org/wiki/xacro"


def canonical_text(root: etree._Element) -> str:
    """The checked tree as XML text: what Pinocchio and yourdfpy are given."""
    from lxml import etree

    return etree.tostring(root, encoding="unicode")


# Checks of the content.


def check_urdf_tree(
    path: str | Path, root: etree._Element, locked: frozenset[str] = frozenset()
) -> None:
    """Refuse URDF content the toolkit does not support, with a message that says why.

    Checks the names, the kinematic tree, the joint types and every number (see the module
    docstring).

    Args:
        path: The URDF, for messages.
        root: The parsed ``<robot>`` element.
        locked: Names of joints that will be locked (a locked mimic joint is fine).

    Raises:
        UrdfError: Naming the link, joint or attribute that is wrong.
    """
    if not (root.get("name") or "").strip():
        raise UrdfError(path, 'the <robot> element has no name (write <robot name="...">)')
    links = [el for el in root if el.tag == "link"]
    joints = [el for el in root if el.tag == "joint"]
    link_names = _unique_names(path, links, "link")
    _unique_names(path, joints, "joint")
    if not links:
        raise UrdfError(path, "the URDF has no <link>")
    if len(links) > MAX_LINKS:
        raise UrdfError(
            path, f"the URDF has {len(links)} links, more than the limit of {MAX_LINKS}"
        )
    dof = 0
    parent_of: dict[str, tuple[str, str]] = {}  # child link -> (parent link, joint)
    kinds: dict[str, str] = {}  # joint -> type
    for joint in joints:
        name = joint.get("name", "")
        kind = _joint_type(path, joint, locked)
        dof += _JOINT_DOF[kind]
        parent = _joint_link(path, joint, "parent", link_names)
        child = _joint_link(path, joint, "child", link_names)
        if parent == child:
            raise UrdfError(path, f"joint {name!r} connects link {parent!r} to itself")
        if child in parent_of:
            other = parent_of[child][1]
            raise UrdfError(
                path,
                f"link {child!r} has two parents: joints {other!r} and {name!r} both have it "
                "as child (a URDF is a tree)",
            )
        parent_of[child] = (parent, name)
        kinds[name] = kind
        _check_joint_values(path, joint, kind)
    _check_tree_shape(path, link_names, parent_of)
    if dof == 0:
        raise UrdfError(path, "the URDF has no moving joint (every joint is fixed)")
    if dof > MAX_DOF:
        raise UrdfError(
            path, f"the URDF has {dof} degrees of freedom, more than the limit of {MAX_DOF}"
        )
    welded = _welded_to_root(link_names, parent_of, kinds)
    for link in links:
        _check_link_values(path, link, moves=link.get("name") not in welded)
    for material in (el for el in root if el.tag == "material"):
        _check_numbers(path, material, f"material {material.get('name')!r}")


def _unique_names(path: str | Path, elements: list[etree._Element], kind: str) -> list[str]:
    names: list[str] = []
    seen: set[str] = set()
    for index, element in enumerate(elements):
        name = element.get("name")
        if name is None or not name.strip():
            raise UrdfError(path, f"{kind} number {index + 1} has no name")
        if name in seen:
            raise UrdfError(path, f"two {kind}s are named {name!r}; names must be unique")
        seen.add(name)
        names.append(name)
    return names


def _joint_type(path: str | Path, joint: etree._Element, locked: frozenset[str]) -> str:
    name = joint.get("name", "")
    kind = joint.get("type")
    if kind in ("floating", "planar"):
        raise UrdfError(
            path,
            f"joint {name!r} is {kind}: tsmc_pin controls fixed-base arms only",
            hint='fix the base to the world (type="fixed") or remove the root joint',
        )
    if kind not in SUPPORTED_JOINT_TYPES:
        raise UrdfError(
            path,
            f"joint {name!r} has type {kind!r}; supported: " + ", ".join(SUPPORTED_JOINT_TYPES),
        )
    if joint.find("mimic") is not None and name not in locked:
        raise UrdfError(
            path,
            f"joint {name!r} is a mimic joint, which tsmc_pin does not simulate",
            hint=f"lock it: --lock {name}=0 (or locked_joints={{{name!r}: 0.0}})",
        )
    return kind


def _joint_link(path: str | Path, joint: etree._Element, role: str, links: list[str]) -> str:
    name = joint.get("name", "")
    found = [el for el in joint if el.tag == role]
    if len(found) != 1:
        what = f"no <{role}> element" if not found else f"{len(found)} <{role}> elements"
        raise UrdfError(path, f"joint {name!r} has {what}, it needs exactly one")
    link = found[0].get("link")
    if not link:
        raise UrdfError(path, f'the <{role}> of joint {name!r} has no link="..."')
    if link not in links:
        raise UrdfError(path, f"joint {name!r} names {role} link {link!r}, which does not exist")
    return link


def _check_tree_shape(
    path: str | Path, link_names: list[str], parent_of: Mapping[str, tuple[str, str]]
) -> None:
    roots = [name for name in link_names if name not in parent_of]
    if not roots:
        raise UrdfError(path, "the joints form a cycle: every link has a parent, none is the root")
    if len(roots) > 1:
        shown = ", ".join(repr(r) for r in roots[:4]) + (" ..." if len(roots) > 4 else "")
        raise UrdfError(
            path,
            f"the URDF has {len(roots)} root links ({shown}); a URDF is one tree",
            hint="connect every link to the tree with a joint, or remove the stray links",
        )
    children: dict[str, list[str]] = {}
    for child, (parent, _) in parent_of.items():
        children.setdefault(parent, []).append(child)
    reached = {roots[0]}
    stack = [roots[0]]
    while stack:
        for child in children.get(stack.pop(), ()):
            reached.add(child)
            stack.append(child)
    for name in link_names:
        if name not in reached:
            raise UrdfError(
                path,
                f"the joints form a cycle through link {name!r} (joint "
                f"{parent_of[name][1]!r}); a URDF is a tree",
            )


def _check_joint_values(path: str | Path, joint: etree._Element, kind: str) -> None:
    name = joint.get("name", "")
    where = f"joint {name!r}"
    _check_numbers(path, joint, where)
    if kind == "fixed":
        return
    axis = joint.find("axis")
    if axis is not None and axis.get("xyz") is not None:
        xyz = _numbers(path, axis, "xyz", 3, where)
        if math.hypot(*xyz) < 1e-12:
            raise UrdfError(path, f"the axis of {where} is the zero vector")
    limit = joint.find("limit")
    if kind in ("revolute", "prismatic"):
        if limit is None:
            raise UrdfError(
                path, f"{where} is {kind} but has no <limit> (effort and velocity are required)"
            )
        for attribute in ("effort", "velocity"):
            if limit.get(attribute) is None:
                raise UrdfError(path, f'the <limit> of {where} has no {attribute}="..."')
    if limit is not None and kind != "continuous":
        lower = _numbers(path, limit, "lower", 1, where)[0] if limit.get("lower") else 0.0
        upper = _numbers(path, limit, "upper", 1, where)[0] if limit.get("upper") else 0.0
        if lower > upper:
            raise UrdfError(path, f"{where} has lower limit {lower:g} > upper limit {upper:g}")


def _welded_to_root(
    link_names: list[str], parent_of: Mapping[str, tuple[str, str]], kinds: Mapping[str, str]
) -> set[str]:
    """Links attached to the root by fixed joints only: their inertia never enters M(q)."""
    welded: set[str] = set()
    for name in link_names:
        chain = [name]
        while chain[-1] in parent_of and kinds[parent_of[chain[-1]][1]] == "fixed":
            chain.append(parent_of[chain[-1]][0])
        if chain[-1] not in parent_of:  # reached the root through fixed joints only
            welded.update(chain)
    return welded


def _check_link_values(path: str | Path, link: etree._Element, moves: bool = True) -> None:
    import numpy as np

    name = link.get("name", "")
    where = f"link {name!r}"
    _check_numbers(path, link, where)
    inertial = link.find("inertial")
    if inertial is None:
        return
    mass_el = inertial.find("mass")
    if mass_el is None or mass_el.get("value") is None:
        raise UrdfError(path, f'the <inertial> of {where} has no <mass value="..."/>')
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        raise UrdfError(path, f"the <inertial> of {where} has no <inertia .../>")
    values = {}
    for attribute in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
        if inertia_el.get(attribute) is None:
            raise UrdfError(path, f'the <inertia> of {where} has no {attribute}="..."')
        values[attribute] = _numbers(path, inertia_el, attribute, 1, where)[0]
    tensor = np.array(
        [
            [values["ixx"], values["ixy"], values["ixz"]],
            [values["ixy"], values["iyy"], values["iyz"]],
            [values["ixz"], values["iyz"], values["izz"]],
        ]
    )
    moments = np.linalg.eigvalsh(tensor)  # ascending principal moments
    scale = float(np.max(np.abs(moments)))
    tol = _INERTIA_RTOL * scale + _INERTIA_ATOL
    if moments[0] < -tol:
        reason = (
            f"the inertia tensor of {where} is not positive semi-definite (principal moments "
            f"{_fmt(moments)} kg m^2)"
        )
        if not moves:  # fixed to the world (TIAGo's antennas): it never enters the dynamics
            logger.warning("%s: %s; the link never moves, so it is ignored", path, reason)
            return
        raise UrdfError(
            path,
            reason,
            hint="inertias are about the centre of mass; check the signs of ixx, iyy, izz",
        )
    if moments[0] + moments[1] < moments[2] - tol:
        # No rigid body has such an inertia, but many manufacturers' URDFs do (PR2, Allegro,
        # Romeo in example-robot-data) and the dynamics stay well defined: warn, not refuse.
        logger.warning(
            "%s: the inertia tensor of %s violates the triangle inequality: principal moments "
            "%s kg m^2, but %.6g + %.6g < %.6g, which no rigid body has",
            path,
            where,
            _fmt(moments),
            moments[0],
            moments[1],
            moments[2],
        )


def _check_numbers(path: str | Path, element: etree._Element, where: str) -> None:
    """Check every known numeric attribute under ``element`` (count, finite, range)."""
    for child in element.iter():
        spec = _NUMERIC_ATTRIBUTES.get(child.tag) if isinstance(child.tag, str) else None
        if not spec:
            continue
        for attribute, (count, minimum) in spec.items():
            if child.get(attribute) is None:
                continue
            values = _numbers(path, child, attribute, count, where)
            if child.tag not in _UNBOUNDED_TAGS and max(map(abs, values)) > MAX_MAGNITUDE:
                raise UrdfError(
                    path,
                    f'<{child.tag} {attribute}="{_clip(child.get(attribute, ""))}"> of '
                    f"{where} is out of range: no value may exceed {MAX_MAGNITUDE:g} in size",
                )
            if minimum is not None and min(values) < minimum:
                raise UrdfError(
                    path,
                    f'<{child.tag} {attribute}="{child.get(attribute)}"> of {where} is '
                    f"negative; expected >= {minimum:g}",
                )


def _numbers(
    path: str | Path, element: etree._Element, attribute: str, count: int, where: str
) -> list[float]:
    text = element.get(attribute, "")
    tokens = text.split()
    label = f'<{element.tag} {attribute}="{_clip(text)}"> of {where}'
    if len(tokens) != count:
        plural = "number" if count == 1 else "numbers"
        raise UrdfError(path, f"{label} must be {count} {plural}, got {len(tokens)}")
    values = []
    for token in tokens:
        if _NON_FINITE.fullmatch(token):
            raise UrdfError(path, f"{label} is not finite")
        if not _NUMBER.fullmatch(token):
            raise UrdfError(path, f"{label} is not a number")
        value = float(token)
        if not math.isfinite(value):
            raise UrdfError(path, f"{label} is not finite (it overflows a float)")
        values.append(value)
    return values


# Meshes: where a file named by the description may be read from.

#: Files that make a folder a ROS package: ``package.xml`` (catkin, ament), ``manifest.xml``
#: (rosbuild). An ancestor of the description's folder is taken as the package ``NAME`` of
#: ``package://NAME/...`` only when it is named ``NAME`` and holds one of them.
PACKAGE_MARKERS = ("package.xml", "manifest.xml")


def lexical_path(path: str | Path) -> Path:
    """``path`` made absolute with ``.`` and ``..`` removed lexically, symbolic links kept.

    Containment is decided on this path (what the description and the user name), not on
    the target of a symbolic link: a colcon ``--symlink-install`` workspace, where every
    installed file links into ``src/``, is inside its install folder.
    """
    return Path(os.path.abspath(os.path.expanduser(os.fspath(path))))


def ros_package_dirs(environ: Mapping[str, str] | None = None) -> tuple[Path, ...]:
    """Folders of packages named by the ROS environment, in the order ROS searches them.

    Each absolute entry of ``ROS_PACKAGE_PATH`` (ROS 1: a folder of packages, or a package)
    and ``PREFIX/share`` for each absolute entry of ``AMENT_PREFIX_PATH`` (ROS 2). Only
    existing folders; no recursive crawl (pass nested source trees with ``--package-dir``).
    ``CMAKE_PREFIX_PATH`` is not used: it is a build setting that often names ``/usr/local``.
    """
    env = os.environ if environ is None else environ
    found: list[Path] = []
    for variable, suffix in (("ROS_PACKAGE_PATH", ""), ("AMENT_PREFIX_PATH", "share")):
        for entry in env.get(variable, "").split(os.pathsep):
            if not entry or not os.path.isabs(entry):
                continue
            folder = lexical_path(entry) / suffix if suffix else lexical_path(entry)
            with contextlib.suppress(OSError, ValueError):
                if folder.is_dir() and folder not in found:
                    found.append(folder)
    return tuple(found)


def _is_package(folder: Path) -> bool:
    try:
        return any((folder / marker).is_file() for marker in PACKAGE_MARKERS)
    except (OSError, ValueError):
        return False


@dataclass(frozen=True)
class MeshFolders:
    """The folders the files a description names may be read from (all absolute, lexical).

    Attributes:
        description: The description's folder.
        package_dirs: The folders the user named (``--package-dir``, ``package_dirs=``).
        ros_dirs: The ROS package folders of the environment (:func:`ros_package_dirs`).
        enclosing: The nearest of the description's folder and its ancestors that is a ROS
            package (holds a :data:`PACKAGE_MARKERS` file), or None.
    """

    description: Path
    package_dirs: tuple[Path, ...] = ()
    ros_dirs: tuple[Path, ...] = ()
    enclosing: Path | None = None

    @classmethod
    def of(
        cls, urdf_dir: str | Path, package_dirs: Sequence[str | Path] | None = ()
    ) -> MeshFolders:
        """The folders of a description in ``urdf_dir`` with the user's ``package_dirs``."""
        base = lexical_path(urdf_dir)
        enclosing = next((a for a in (base, *base.parents) if _is_package(a)), None)
        dirs = tuple(_unique([lexical_path(d) for d in package_dirs or ()]))
        return cls(base, dirs, ros_package_dirs(), enclosing)

    @property
    def allowed(self) -> tuple[Path, ...]:
        """Every folder a file may lie in: the description's folder, its enclosing package,
        the user's folders and the ROS package folders."""
        first = [self.description] + ([self.enclosing] if self.enclosing else [])
        return tuple(_unique(first + list(self.package_dirs) + list(self.ros_dirs)))

    def contains(self, path: str | Path) -> bool:
        """True when ``path`` (lexically normalised) lies inside an allowed folder."""
        candidate = lexical_path(path)
        return any(_inside(candidate, root) for root in self.allowed)

    def package_roots(self, name: str) -> list[Path]:
        """Where the package ``name`` of ``package://name/...`` may be, in search order.

        ``DIR/name`` (or ``DIR`` itself, when named ``name``) for each user folder, then each
        ROS folder; then the description's own tree: a folder ``name`` next to the
        description, the description's folder when named ``name``, and an ancestor named
        ``name`` that is a ROS package (the layout ``name/urdf/robot.urdf``). Never an
        arbitrary parent: from ``/tmp/robot.urdf``, ``package://etc/passwd`` is not found.
        """
        roots: list[Path] = []
        for folder in (*self.package_dirs, *self.ros_dirs):
            roots.append(folder / name)
            if folder.name == name:
                roots.append(folder)
        roots.append(self.description / name)
        if self.description.name == name:
            roots.append(self.description)
        roots += [a for a in self.description.parents if a.name == name and _is_package(a)]
        return _unique(roots)

    def unmarked_ancestor(self, name: str) -> Path | None:
        """An ancestor named ``name`` that is not taken as a package (no package.xml)."""
        return next(
            (a for a in self.description.parents if a.name == name and not _is_package(a)),
            None,
        )


MeshStatus = Literal["ok", "missing", "refused", "broken", "too large", "unsupported"]


@dataclass(frozen=True)
class Located:
    """Where a file name of a description leads.

    Attributes:
        path: The file (absolute, lexical), or None.
        status: ``"ok"``, ``"missing"`` (no such file where it may be) or ``"refused"``
            (remote, malformed, or outside the allowed folders: never looked at).
        reason: Why, when the status is not ``"ok"``.
        hint: How to fix it, when known.
        root: The package folder a ``package://`` file was found in (the files a mesh
            names may lie in it too), or None.
    """

    path: Path | None
    status: MeshStatus
    reason: str | None = None
    hint: str | None = None
    root: Path | None = None


_PACKAGE_HINT = "pass the folder that contains the package: --package-dir DIR (package_dirs=[DIR])"


def locate_mesh(uri: str, folders: MeshFolders, what: str = "mesh") -> Located:
    """Where the ``filename`` ``uri`` of a ``<mesh>`` (or ``<texture>``) leads, without
    opening anything.

    ``package://NAME/REST`` (or ``package:///NAME/REST``) is ``ROOT/REST`` for the first
    package root of :meth:`MeshFolders.package_roots` that has it, and must stay inside
    that root. A relative path is relative to the description's folder; it, an absolute
    path or a ``file://`` URI must lie inside an allowed folder (:attr:`MeshFolders.allowed`).
    Containment is lexical (:func:`lexical_path`): ``..`` is removed from the path as
    written, symbolic links inside the allowed folders are followed when the file is read.
    Files outside are not even looked up.

    Args:
        uri: The ``filename`` attribute as written.
        folders: The folders of the description.
        what: ``"mesh"`` or ``"texture"``, for messages.
    """
    shown = _clip(uri, 120)
    if not uri or not uri.strip():
        return Located(None, "refused", f"a <{what}> has an empty filename")
    if "\x00" in uri:
        return Located(None, "refused", f"{what} {shown!r} cannot be looked up: embedded null byte")
    try:
        return _locate(uri, folders, what, shown)
    except (OSError, RuntimeError, ValueError) as err:  # a name too long, a NUL byte, a loop
        why = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        return Located(None, "refused", f"{what} {shown!r} cannot be looked up: {why}")


def _locate(uri: str, folders: MeshFolders, what: str, shown: str) -> Located:
    parsed = urlparse(uri)
    scheme = parsed.scheme.lower()
    if scheme == "package":
        package = parsed.netloc
        rest = unquote(parsed.path).lstrip("/")
        if not package:  # package:///NAME/REST (Talos in example-robot-data): the same thing
            package, _, rest = rest.partition("/")
        if not _PACKAGE_NAME.fullmatch(package) or not rest:
            return Located(None, "refused", f"{what} {shown!r} is not a valid package:// URI")
        roots = folders.package_roots(package)
        for root in roots:
            candidate = lexical_path(root / rest)
            if not _inside(candidate, root):
                return Located(
                    None, "refused", f"{what} {shown!r} points outside its package folder"
                )
        for root in roots:
            candidate = lexical_path(root / rest)
            if candidate.is_file():
                return Located(candidate, "ok", root=root)
        existing = [r for r in roots if r.is_dir()]
        looked = ", ".join(str(r) for r in existing[:4]) + (", ..." if len(existing) > 4 else "")
        where = f"looked for in {looked}" if existing else "no such package in the folders"
        hint = _PACKAGE_HINT
        unmarked = folders.unmarked_ancestor(package)
        if unmarked is not None:
            hint = (
                f"{unmarked} is named {package!r} but holds no package.xml, so it is not taken "
                f"as the package; pass --package-dir {unmarked.parent} (or add a package.xml)"
            )
        return Located(
            None,
            "missing",
            f"{what} {shown!r} not found (package {package!r}: {where})",
            hint,
        )
    if scheme in ("", "file") or (len(scheme) == 1 and os.name == "nt"):
        if scheme == "file" and parsed.netloc not in ("", "localhost"):
            return Located(None, "refused", f"{what} {shown!r} is on another host")
        raw = unquote(parsed.path) if scheme == "file" else uri
        candidate = lexical_path(folders.description / Path(raw).expanduser())
        if not folders.contains(candidate):
            return Located(
                None,
                "refused",
                f"{what} {shown!r} points outside the URDF's folder and the package folders",
                "keep meshes next to the URDF or in a folder given as --package-dir",
            )
        if not candidate.is_file():
            return Located(
                None, "missing", f"{what} {shown!r} not found ({candidate} is not a file)"
            )
        return Located(candidate, "ok")
    return Located(
        None,
        "refused",
        f"{what} {shown!r} uses the {scheme}:// scheme; tsmc_pin reads only local files",
    )


def resolve_mesh_path(
    uri: str, urdf_dir: str | Path, package_dirs: Sequence[str | Path] = ()
) -> Path:
    """Resolve a mesh ``filename`` of a URDF to an existing file inside the allowed folders.

    The rules are :func:`locate_mesh`'s, with the folders of :meth:`MeshFolders.of`.

    Returns:
        The file, absolute and lexically normalised (symbolic links not resolved).

    Raises:
        UrdfError: If the URI is remote, empty, malformed, escapes the allowed folders, or
            the file is missing.
    """
    located = locate_mesh(uri, MeshFolders.of(urdf_dir, package_dirs))
    if located.path is None:
        raise UrdfError(lexical_path(urdf_dir) / "<urdf>", str(located.reason), hint=located.hint)
    return located.path


#: What a file named by a URDF is for, by the element that names it.
FileUse = Literal["visual", "collision", "texture", "other"]


def file_elements(root: etree._Element) -> Iterator[tuple[etree._Element, str | None, FileUse]]:
    """Every ``<mesh>`` and ``<texture>`` of the URDF, with its link (None outside a link)
    and its use: ``"visual"`` or ``"collision"`` mesh, ``"texture"`` (of a material), or
    ``"other"`` (a mesh outside a link's visual or collision, e.g. in a ``<gazebo>`` block)."""
    for element in root.iter("mesh", "texture"):
        link = next(element.iterancestors("link"), None)
        name = None if link is None else str(link.get("name"))
        use: FileUse = "other"
        if element.tag == "texture":
            use = "texture"
        else:
            block = next(element.iterancestors("visual", "collision"), None)
            if block is not None and link is not None:
                use = "visual" if block.tag == "visual" else "collision"
        yield element, name, use


def describe_owner(link: str | None) -> str:
    """``link 'NAME'`` or ``a <robot> child``, for messages."""
    return f"link {link!r}" if link is not None else "a <robot> child"


#: What a file that cannot be used means, by use (appended to the warning).
CONSEQUENCE = {
    "visual": "the dynamics do not need it; the viewer draws a placeholder box instead",
    "collision": "the dynamics do not need it and the viewer does not draw collision meshes",
    "texture": "the dynamics do not need it and the viewer does not use URDF textures",
    "other": "tsmc_pin does not use it",
}


def check_meshes(
    path: str | Path, root: etree._Element, package_dirs: Sequence[str | Path] | None = None
) -> dict[str, Path]:
    """Resolve every ``<mesh filename>`` and ``<texture filename>`` with :func:`locate_mesh`.

    Visual files never block the dynamics: one that is missing, remote or outside the
    allowed folders is not looked at, and a warning naming it is logged (once per process),
    saying what it means. Nothing is opened.

    Returns:
        The resolved file of each distinct filename that was found.
    """
    urdf_path = Path(path)
    folders = MeshFolders.of(urdf_path.parent, package_dirs)
    resolved: dict[str, Path] = {}
    seen: set[str] = set()
    problems: list[str] = []
    for element, link, use in file_elements(root):
        uri = element.get("filename") or ""
        if uri in seen or (use == "texture" and not uri.strip()):
            continue  # an empty texture filename means no texture (iCub writes them)
        seen.add(uri)
        located = locate_mesh(uri, folders, "texture" if use == "texture" else "mesh")
        if located.path is not None:
            resolved[uri] = located.path
        else:
            problems.append(unusable_file(link, located, use))
    warn_many(urdf_path, problems, "mesh or texture files cannot be used")
    return resolved


def unusable_file(link: str | None, located: Located, use: FileUse) -> str:
    """The warning about a file that cannot be used: where, why, what it means, the hint."""
    hint = f" (hint: {located.hint})" if located.hint else ""
    return f"{describe_owner(link)}: {located.reason}; {CONSEQUENCE[use]}{hint}"


#: How many problems of one kind are warned about one by one; the rest are counted.
WARN_EACH = 3


def warn_many(path: str | Path, messages: Sequence[str], summary: str) -> None:
    """Warn about the first :data:`WARN_EACH` ``messages`` one by one (:func:`warn_once`) and
    about the others in one line, which says how to list them all."""
    for message in messages[:WARN_EACH]:
        warn_once(path, message)
    if len(messages) > WARN_EACH:
        warn_once(
            path,
            f"and {len(messages) - WARN_EACH} more {summary} "
            f"(tsmc-pin inspect --urdf {path} lists them all)",
        )


_WARNED: set[tuple[str, str]] = set()
_WARNED_LOCK = threading.Lock()


_QUIET: contextvars.ContextVar[bool] = contextvars.ContextVar("quiet_meshes", default=False)


@contextlib.contextmanager
def quiet_mesh_warnings() -> Iterator[None]:
    """Within the block, :func:`warn_once` says nothing (a caller that reports the same
    problems itself, like ``inspect``, uses it)."""
    token = _QUIET.set(True)
    try:
        yield
    finally:
        _QUIET.reset(token)


def warn_once(path: str | Path, message: str) -> None:
    """Log ``path: message`` as a warning, the first time in this process only."""
    if _QUIET.get():
        return
    key = (str(path), message)
    with _WARNED_LOCK:
        if key in _WARNED:
            return
        if len(_WARNED) > 10_000:  # a long session: forget, rather than grow without bound
            _WARNED.clear()
        _WARNED.add(key)
    logger.warning("%s: %s", path, message)


def _inside(candidate: Path, root: Path) -> bool:
    return candidate == root or root in candidate.parents


def _unique(paths: list[Path]) -> list[Path]:
    seen: list[Path] = []
    for p in paths:
        if p not in seen:
            seen.append(p)
    return seen


# Loading.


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


def load_urdf_model(
    cls: type[PinocchioModel],
    path: str | Path,
    package_dirs: Sequence[str | Path] | None,
    locked_joints: Mapping[str, float] | None,
) -> PinocchioModel:
    """Implementation of :meth:`PinocchioModel.from_urdf`.

    The dynamics come from the inertials: no mesh is read. Mesh and texture files that are
    missing or outside the allowed folders are logged as warnings, never refused
    (:func:`check_meshes`).
    """
    import pinocchio as pin

    urdf_path, text = read_urdf_text(path)
    root = parse_urdf_xml(urdf_path, text)
    if locked_joints:
        _check_locked_names(urdf_path, root, locked_joints)
    check_urdf_tree(urdf_path, root, frozenset(locked_joints or ()))
    check_meshes(urdf_path, root, package_dirs)
    with _native_stderr() as messages:
        try:
            model = pin.buildModelFromXML(canonical_text(root))
        except (RuntimeError, ValueError) as err:
            model = None
            failure = _one_line(str(err)) or type(err).__name__
    errors = [m for m in messages if m.startswith("Error:")]
    for message in messages:
        logger.debug("urdfdom: %s", message)
    if errors:  # urdfdom may report an error and still return a (wrong) model
        reason = _one_line(errors[0].removeprefix("Error:"))
        raise UrdfError(urdf_path, f"Pinocchio (urdfdom) refuses it: {reason}")
    if model is None:
        raise UrdfError(urdf_path, f"Pinocchio cannot build a model: {failure}")
    dirs = _unique([lexical_path(d) for d in package_dirs or ()])
    try:
        loaded = cls(model, urdf_path=urdf_path, package_dirs=dirs)
        if locked_joints:
            loaded = loaded.locked(locked_joints)
        _check_finite_dynamics(loaded)
        loaded.check_mass_matrix()
    except ModelError as err:
        raise UrdfError(urdf_path, err.reason, hint=err.hint) from None
    logger.debug("loaded %s: nq=%d nv=%d", urdf_path, loaded.nq, loaded.nv)
    return loaded


def _check_finite_dynamics(model: PinocchioModel) -> None:
    """Refuse a model whose mass matrix or gravity torques are not finite at the neutral q."""
    import numpy as np

    q = model.neutral()
    if not (np.all(np.isfinite(model.mass_matrix(q))) and np.all(np.isfinite(model.gravity(q)))):
        raise ModelError(
            "the mass matrix or the gravity torques are not finite (numbers too large?)"
        )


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
    build_scene_graph: bool = True,
):  # -> yourdfpy.URDF (kept untyped: yourdfpy ships no type hints)
    """Read a URDF with yourdfpy, after the same checks as :func:`load_urdf_model`.

    ``build_scene_graph=False`` skips trimesh's scene graph (``get_transform`` is then not
    available; :mod:`tsmc_pin.verify` composes yourdfpy's joint transforms itself).

    yourdfpy parses with lxml's default parser (entities on) and looks for meshes in every
    parent folder, and trimesh follows the files a mesh names, so yourdfpy is only ever
    handed the checked, re-serialized tree, and its mesh lookup is replaced: with
    ``load_meshes``, each visual mesh is the viewer's checked copy
    (:func:`tsmc_pin.meshes.visual_files`) and a mesh that cannot be drawn is skipped.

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
        from .mesh_files import store
        from .meshes import visual_files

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
        raise UrdfError(urdf_path, f"yourdfpy cannot read it: {_one_line(str(err))}") from None


@contextlib.contextmanager
def _native_stderr() -> Iterator[list[str]]:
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


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _clip(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _fmt(values: Sequence[float]) -> str:
    return "(" + ", ".join(f"{float(v):.6g}" for v in values) + ")"
