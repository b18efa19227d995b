"""The content checks of a URDF: names, tree, joint types and every number.

urdfdom silently drops an inertial whose mass is ``nan`` (a massless link), accepts negative
masses, a link with two parents (it builds a garbage model with two joints of one name) or a
zero joint axis, and crashes the process (stack overflow) on very deep chains; Pinocchio's
``Data`` grows with the cube of the number of degrees of freedom (1.8 GB at 300). So
:func:`check_urdf_tree` refuses, naming what is wrong: a ``<robot>`` without a name, empty or
duplicate link and joint names, a joint without one existing parent and child, more than one
root, a cycle, a link with two parents, more than :data:`MAX_LINKS` links or :data:`MAX_DOF`
degrees of freedom, a joint type other than :data:`SUPPORTED_JOINT_TYPES`;
and every number that is not finite, of the wrong count (``xyz`` has 3), a negative
mass, an inertia tensor that is not positive semi-definite on a moving link (a
triangle-inequality violation, common in real URDFs, is logged as a warning), a zero axis,
limits with ``lower > upper`` or a negative effort or velocity, a negative geometry size.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import UrdfError, UrdfProblems

if TYPE_CHECKING:
    from lxml import etree

from ._text import clip, fmt

logger = logging.getLogger(__name__)

#: Most links accepted. urdfdom and Pinocchio walk the tree recursively: a chain of ~5000
#: links overflows the C stack (the process dies), and building slows quadratically with size.
MAX_LINKS = 1000

#: Most degrees of freedom accepted. Pinocchio's ``Data`` holds nv x nv x nv tensors: about
#: 200 MB at 128 degrees of freedom, 1.8 GB at 300.
MAX_DOF = 128

SUPPORTED_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")

#: Degrees of freedom of each supported joint type.
_JOINT_DOF = {"revolute": 1, "continuous": 1, "prismatic": 1, "fixed": 0}

#: A decimal number as URDF parsers read it (no ``1_000``, no hex, no ``nan``).
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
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


def check_urdf_tree(
    path: str | Path, root: etree._Element, locked: frozenset[str] = frozenset()
) -> None:
    """Refuse URDF content the toolkit does not support, with a message that says why.

    Checks the names, the kinematic tree, the joint types and every number (see the module
    docstring) and reports every problem found at once (:func:`urdf_problems`).

    Args:
        path: The URDF, for messages.
        root: The parsed ``<robot>`` element.
        locked: Unused (mimic joints are checked with the locks by
            :func:`tsmc_pin.descriptions.loading.description_problems`); kept for callers.

    Raises:
        UrdfError: Naming the link, joint or attribute that is wrong; with several problems,
            a :class:`~tsmc_pin.errors.UrdfProblems` listing them in the order of
            :func:`urdf_problems`.
    """
    del locked
    raise_problems(path, urdf_problems(path, root))


def raise_problems(path: str | Path, problems: Sequence[UrdfError]) -> None:
    """Raise the one problem, or all of them as one :class:`~tsmc_pin.errors.UrdfProblems`.

    Raises:
        UrdfError: If ``problems`` is not empty.
    """
    if len(problems) == 1:
        raise problems[0]
    if problems:
        raise UrdfProblems(path, problems)


def urdf_problems(path: str | Path, root: etree._Element) -> list[UrdfError]:
    """Every problem of the checks of :func:`check_urdf_tree`, in a fixed order.

    The order is the file's: the ``<robot>`` name, the link and joint names, then each joint
    (type, parent and child, numbers) in file order, the shape of the tree, the degrees of
    freedom, each link's numbers in file order, the materials. A problem that makes later
    checks meaningless (no link, too many links) ends the list.
    """
    problems: list[UrdfError] = []

    def attempt(check: Any, *args: Any) -> Any:
        try:
            return check(*args)
        except UrdfError as err:
            problems.append(err)
            return None

    if not (root.get("name") or "").strip():
        problems.append(
            UrdfError(path, 'the <robot> element has no name (write <robot name="...">)')
        )
    links = [el for el in root if el.tag == "link"]
    joints = [el for el in root if el.tag == "joint"]
    link_names = _unique_names(path, links, "link", problems)
    _unique_names(path, joints, "joint", problems)
    if not links:
        problems.append(UrdfError(path, "the URDF has no <link>"))
        return problems
    if len(links) > MAX_LINKS:
        problems.append(
            UrdfError(path, f"the URDF has {len(links)} links, more than the limit of {MAX_LINKS}")
        )
        return problems
    dof = 0
    parent_of: dict[str, tuple[str, str]] = {}  # child link -> (parent link, joint)
    kinds: dict[str, str] = {}  # joint -> type
    complete = True  # every joint names an existing parent and child
    for joint in joints:
        name = joint.get("name", "")
        kind = attempt(_joint_type, path, joint)
        parent = attempt(_joint_link, path, joint, "parent", link_names)
        child = attempt(_joint_link, path, joint, "child", link_names)
        if kind is not None:
            dof += _JOINT_DOF[kind]
            kinds[name] = kind
            attempt(_check_joint_values, path, joint, kind)
        if parent is None or child is None:
            complete = False
            continue
        if parent == child:
            problems.append(UrdfError(path, f"joint {name!r} connects link {parent!r} to itself"))
            complete = False
            continue
        if child in parent_of:
            other = parent_of[child][1]
            problems.append(
                UrdfError(
                    path,
                    f"link {child!r} has two parents: joints {other!r} and {name!r} both have "
                    "it as child (a URDF is a tree)",
                )
            )
            complete = False
            continue
        parent_of[child] = (parent, name)
    if complete:
        attempt(_check_tree_shape, path, link_names, parent_of)
    if dof == 0 and len(kinds) == len(joints):
        problems.append(UrdfError(path, "the URDF has no moving joint (every joint is fixed)"))
    if dof > MAX_DOF:
        problems.append(
            UrdfError(
                path, f"the URDF has {dof} degrees of freedom, more than the limit of {MAX_DOF}"
            )
        )
    welded = _welded_to_root(link_names, parent_of, kinds)
    for link in links:
        attempt(_check_link_values, path, link, link.get("name") not in welded)
    for material in (el for el in root if el.tag == "material"):
        attempt(_check_numbers, path, material, f"material {material.get('name')!r}")
    return problems


def _unique_names(
    path: str | Path, elements: list[etree._Element], kind: str, problems: list[UrdfError]
) -> list[str]:
    names: list[str] = []
    seen: set[str] = set()
    for index, element in enumerate(elements):
        name = element.get("name")
        if name is None or not name.strip():
            problems.append(UrdfError(path, f"{kind} number {index + 1} has no name"))
            continue
        if name in seen:
            reason = f"two {kind}s are named {name!r}; names must be unique"
            problems.append(UrdfError(path, reason))
            continue
        seen.add(name)
        names.append(name)
    return names


def _joint_type(path: str | Path, joint: etree._Element) -> str:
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
    return str(kind)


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
        while chain[-1] in parent_of and kinds.get(parent_of[chain[-1]][1]) == "fixed":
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
            f"{fmt(moments)} kg m^2)"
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
            fmt(moments),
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
                    f'<{child.tag} {attribute}="{clip(child.get(attribute, ""))}"> of '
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
    label = f'<{element.tag} {attribute}="{clip(text)}"> of {where}'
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


#: Fewest moving links with one mass and one inertia that look like placeholder values.
PLACEHOLDER_LINKS = 3


def placeholder_inertials(root: etree._Element) -> str | None:
    """A warning when every moving link has the same mass and the same inertia tensor.

    Some manufacturers' descriptions (several KUKA ones) fill every ``<inertial>`` with one
    placeholder (``mass 1``, a unit or tiny tensor): such an arm loads, but its dynamics are
    not the arm's. Needs :data:`PLACEHOLDER_LINKS` moving links with inertials or more.

    Returns:
        The warning, or None.
    """
    links = [el for el in root if el.tag == "link"]
    kinds: dict[str, str] = {}
    parent_of: dict[str, tuple[str, str]] = {}
    for joint in (el for el in root if el.tag == "joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            return None
        kinds[str(joint.get("name"))] = str(joint.get("type"))
        parent_of[str(child.get("link"))] = (str(parent.get("link")), str(joint.get("name")))
    welded = _welded_to_root([str(link.get("name")) for link in links], parent_of, kinds)
    values = set()
    count = 0
    for link in links:
        inertial = link.find("inertial")
        if link.get("name") in welded or inertial is None:
            continue
        mass, inertia = inertial.find("mass"), inertial.find("inertia")
        if mass is None or inertia is None:
            return None
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        try:
            values.add(
                (float(mass.get("value", "nan")), *(float(inertia.get(k, "nan")) for k in keys))
            )
        except ValueError:
            return None
        count += 1
    if count < PLACEHOLDER_LINKS or len(values) != 1:
        return None
    mass, ixx, ixy, ixz, iyy, iyz, izz = values.pop()
    return (
        f"every moving link ({count}) has mass {mass:g} kg and the same inertia (ixx {ixx:g}, "
        f"iyy {iyy:g}, izz {izz:g}, ixy {ixy:g}, ixz {ixz:g}, iyz {iyz:g} kg m^2): these look "
        "like placeholder values, not the arm's; its dynamics, the controller's model and the "
        "simulated plant will not be the real arm's"
    )
