"""Mimic joints of a URDF: which joint each follows, and how they are locked.

A ``<mimic joint="MASTER" multiplier="k" offset="c"/>`` joint is not a degree of freedom: its
position is ``k * q_MASTER + c``. Pinocchio 3+ builds such joints
(``buildModelFromXML(text, mimic=True)``), as long as each follows a joint that is no mimic
itself, of the same configuration size, that it visits first. :func:`mimic_joints` reads
them, follows chains of mimics to the joint that moves them all (composing the factors), and
says what Pinocchio cannot build; :func:`flatten_mimic_chains` rewrites the checked tree so
that every ``<mimic>`` names that joint; :func:`complete_mimic_locks` locks each mimic joint
with its locked master. Nothing here imports Pinocchio.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import UrdfError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Mimic:
    """A mimic joint: ``q_joint = multiplier * q_master + offset``.

    Attributes:
        joint: The mimic joint.
        master: The joint that moves it: no mimic joint itself (a chain of mimics followed).
        multiplier: The composed factor.
        offset: The composed offset in [rad] or [m].
        named: The joint its ``<mimic>`` names (``master`` unless it is a chain).
    """

    joint: str
    master: str
    multiplier: float
    offset: float
    named: str

    def position(self, master: float) -> float:
        """The mimic joint's position when its master is at ``master``."""
        return self.multiplier * float(master) + self.offset


def mimic_joints(path: str | Path, root: Any) -> tuple[dict[str, Mimic], list[UrdfError]]:
    """The mimic joints of a parsed ``<robot>``, chains resolved, and what is wrong with them.

    Returns:
        ``(mimics, problems)``: every mimic joint that can be resolved, by name (file order),
        and a problem for each that cannot (a ``<mimic>`` without ``joint=``, a factor that
        is not a number, a master that does not exist or is fixed, a cycle of mimics).
    """
    joints = {str(j.get("name")): j for j in root if j.tag == "joint"}
    written: dict[str, tuple[str, float, float]] = {}
    problems: list[UrdfError] = []
    for name, joint in joints.items():
        mimic = joint.find("mimic")
        if mimic is None or joint.get("type") == "fixed":  # urdfdom ignores it on fixed joints
            continue
        master = mimic.get("joint")
        if not master:
            problems.append(UrdfError(path, f'the <mimic> of joint {name!r} has no joint="..."'))
            continue
        try:
            multiplier = float(mimic.get("multiplier", "1"))
            offset = float(mimic.get("offset", "0"))
        except ValueError:
            problems.append(
                UrdfError(path, f"joint {name!r}: mimic multiplier or offset is not a number")
            )
            continue
        if not (math.isfinite(multiplier) and math.isfinite(offset)):
            problems.append(
                UrdfError(path, f"joint {name!r}: mimic multiplier or offset is not finite")
            )
            continue
        if master not in joints:
            problems.append(
                UrdfError(path, f"joint {name!r} mimics {master!r}, which is not a joint")
            )
            continue
        if joints[master].get("type") == "fixed":
            problems.append(
                UrdfError(
                    path,
                    f"joint {name!r} mimics {master!r}, which is fixed",
                    hint=f"remove the <mimic> of {name!r} or lock it: --lock {name}=VALUE",
                )
            )
            continue
        written[name] = (master, multiplier, offset)
    mimics: dict[str, Mimic] = {}
    for name, (master, multiplier, offset) in written.items():
        seen = [name]
        while master in written:  # a mimic of a mimic: compose down to the moving joint
            if master in seen:
                cycle = " -> ".join([*seen, master])
                problems.append(UrdfError(path, f"the mimic joints form a cycle: {cycle}"))
                break
            seen.append(master)
            inner, k, c = written[master]
            multiplier, offset = multiplier * k, multiplier * c + offset
            master = inner
        else:
            mimics[name] = Mimic(name, master, multiplier, offset, written[name][0])
    return mimics, problems


def flatten_mimic_chains(root: Any, mimics: Mapping[str, Mimic]) -> None:
    """Rewrite the ``<mimic>`` of each chained mimic joint to name its moving joint, with the
    composed factors (Pinocchio builds a mimic only of a joint that is no mimic). In place."""
    for joint in root:
        if joint.tag != "joint":
            continue
        mimic = mimics.get(str(joint.get("name")))
        element = joint.find("mimic")
        if mimic is None or element is None or mimic.named == mimic.master:
            continue
        element.set("joint", mimic.master)
        element.set("multiplier", repr(mimic.multiplier))
        element.set("offset", repr(mimic.offset))


def complete_mimic_locks(
    path: str | Path,
    mimics: Mapping[str, Mimic],
    locked_joints: Mapping[str, float] | None,
) -> tuple[dict[str, float], list[UrdfError]]:
    """Lock each mimic joint with its master, at ``multiplier * master + offset``.

    A mimic joint whose master moves follows it (it is no degree of freedom); it cannot be
    locked alone, nor at a value its locked master contradicts.

    Returns:
        The locks with the mimic joints of locked masters added (the input is not modified),
        and the problems: a mimic joint locked while its master moves, or locked at a value
        that disagrees with its master's.
    """
    locks = dict(locked_joints or {})
    problems: list[UrdfError] = []
    for name, mimic in mimics.items():
        if mimic.master in locks and name not in locks:
            locks[name] = mimic.position(locks[mimic.master])
            logger.info("locked mimic joint %s at %g with %s", name, locks[name], mimic.master)
    for name, mimic in mimics.items():
        if name not in locks:
            continue
        if mimic.master not in locks:
            problems.append(
                UrdfError(
                    path,
                    f"joint {name!r} mimics {mimic.master!r} and is locked while "
                    f"{mimic.master!r} moves",
                    hint=f"lock {mimic.master!r} and {name!r} follows it: --lock "
                    f"{mimic.master}=VALUE, or leave both free",
                )
            )
            continue
        expected = mimic.position(locks[mimic.master])
        if abs(float(locks[name]) - expected) > 1e-9 * max(1.0, abs(expected)):
            problems.append(
                UrdfError(
                    path,
                    f"joint {name!r} is locked at {float(locks[name]):g} but mimics "
                    f"{mimic.master!r} locked at {float(locks[mimic.master]):g}, which puts it "
                    f"at {expected:g}",
                    hint=f"leave {name!r} out of the locked joints; it follows {mimic.master!r}",
                )
            )
    return locks, problems


def free_mimics(mimics: Mapping[str, Mimic], locks: Mapping[str, float]) -> dict[str, Mimic]:
    """The mimic joints that move (their master is not locked)."""
    return {name: m for name, m in mimics.items() if name not in locks}


def mimic_build_problems(path: str | Path, root: Any, free: Mapping[str, Mimic]) -> list[UrdfError]:
    """What Pinocchio cannot build among the moving mimic joints ``free``.

    Pinocchio's mimic joint shares its master's configuration, so both must be revolute or
    prismatic (a continuous joint's configuration is (cos, sin)), and it must reach the
    master first: a mimic joint on the path from the root to its own master cannot be built
    (siblings are put in a suitable order by :func:`visit_order`).
    """
    joints = {str(j.get("name")): j for j in root if j.tag == "joint"}
    problems: list[UrdfError] = []
    hint = "lock {master!r} and {name!r} follows it: --lock {master}=VALUE"
    paths = _joint_paths(root)
    for name, mimic in free.items():
        kinds = (joints[name].get("type"), joints[mimic.master].get("type"))
        if "continuous" in kinds:
            problems.append(
                UrdfError(
                    path,
                    f"joint {name!r} ({kinds[0]}) mimics {mimic.master!r} ({kinds[1]}): "
                    "Pinocchio builds mimic joints of revolute and prismatic joints only (a "
                    "continuous joint's configuration is (cos, sin))",
                    hint=hint.format(master=mimic.master, name=name),
                )
            )
        elif name in paths.get(mimic.master, ()):
            problems.append(
                UrdfError(
                    path,
                    f"joint {name!r} mimics {mimic.master!r}, which it carries (it is on the "
                    "path from the root to it): Pinocchio cannot build this mimic joint",
                    hint=hint.format(master=mimic.master, name=name),
                )
            )
    return problems


def visit_order(root: Any, free: Mapping[str, Mimic]) -> dict[str, str]:
    """Temporary joint names that make Pinocchio visit every master before its mimic joints.

    urdfdom (and so Pinocchio) visits the tree depth first, the child joints of a link in the
    order of their names; a mimic joint reached before its master (a gripper's
    ``inner_double_joint`` beside its ``joint``) cannot be built. The sibling joints of each
    link are ordered so that the branch holding a master comes before the branch holding its
    mimic joint (otherwise by name), and every joint gets a name with its rank in front.

    Returns:
        Original name -> temporary name for every joint, or an empty mapping when the names
        already give a suitable order (or no order does: :func:`mimic_build_problems`).
    """
    order = _visit_order(root)
    if all(order.get(m.master, -1) < order.get(name, -1) for name, m in free.items()):
        return {}
    paths = _joint_paths(root)
    siblings: dict[str, list[str]] = {}
    parent_link: dict[str, str] = {}
    for joint in root:
        if joint.tag == "joint" and joint.find("parent") is not None:
            link = str(joint.find("parent").get("link"))
            parent_link[str(joint.get("name"))] = link
            siblings.setdefault(link, []).append(str(joint.get("name")))
    before: dict[str, set[str]] = {}  # joint -> siblings that must come before it
    for name, mimic in free.items():
        master_path, mimic_path = paths.get(mimic.master, ()), paths.get(name, ())
        common = 0
        while (
            common < min(len(master_path), len(mimic_path))
            and master_path[common] == mimic_path[common]
        ):
            common += 1
        if common < len(master_path) and common < len(mimic_path):
            before.setdefault(mimic_path[common], set()).add(master_path[common])
    rank: dict[str, int] = {}
    for names in siblings.values():
        left = sorted(names)
        placed: list[str] = []
        while left:
            ready = [n for n in left if not (before.get(n, set()) & set(left))]
            if not ready:  # contradictory constraints: keep the names' order
                placed += left
                break
            placed.append(ready[0])
            left.remove(ready[0])
        rank.update({n: i for i, n in enumerate(placed)})
    width = len(str(max(rank.values(), default=0)))
    return {name: f"{rank[name]:0{width}d}_{name}" for name in rank}


def rename_joints(root: Any, names: Mapping[str, str]) -> None:
    """Rename joints (and the ``<mimic joint>`` that name them) in the tree, in place."""
    for joint in root:
        if joint.tag != "joint":
            continue
        joint.set("name", names.get(str(joint.get("name")), str(joint.get("name"))))
        mimic = joint.find("mimic")
        if mimic is not None and mimic.get("joint") in names:
            mimic.set("joint", names[str(mimic.get("joint"))])


def _joint_paths(root: Any) -> dict[str, tuple[str, ...]]:
    """Each joint's path from the root: the joints above it, then itself."""
    by_child: dict[str, tuple[str, str]] = {}
    for joint in root:
        if joint.tag != "joint" or joint.find("parent") is None or joint.find("child") is None:
            continue
        by_child[str(joint.find("child").get("link"))] = (
            str(joint.get("name")),
            str(joint.find("parent").get("link")),
        )
    paths: dict[str, tuple[str, ...]] = {}
    for joint, _parent in by_child.values():
        chain = [joint]
        link = _parent
        while link in by_child and len(chain) <= len(by_child):
            above, link = by_child[link]
            chain.append(above)
        paths[joint] = tuple(reversed(chain))
    return paths


def _visit_order(root: Any) -> dict[str, int]:
    """The position of each joint in urdfdom's (and so Pinocchio's) depth-first traversal:
    from the root link, each link's child joints in the order of their names."""
    children: dict[str, list[tuple[str, str]]] = {}
    child_links = set()
    for joint in root:
        if joint.tag != "joint":
            continue
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            continue
        children.setdefault(str(parent.get("link")), []).append(
            (str(joint.get("name")), str(child.get("link")))
        )
        child_links.add(str(child.get("link")))
    links = [str(link.get("name")) for link in root if link.tag == "link"]
    stack: list[tuple[str, str]] = []
    for link in reversed([link for link in links if link not in child_links]):
        stack.extend(sorted(children.get(link, []), reverse=True))
    order: dict[str, int] = {}
    while stack:
        name, child = stack.pop()
        if name in order:  # a cycle (refused by the tree checks)
            continue
        order[name] = len(order)
        stack.extend(sorted(children.get(child, []), reverse=True))
    return order


def prepare_mimics(
    root: Any, mimics: Mapping[str, Mimic], locks: Mapping[str, float]
) -> tuple[bool, dict[str, str]]:
    """Make the checked tree what Pinocchio builds, in place.

    Each moving mimic joint's ``<mimic>`` names the joint that moves it, with the composed
    factors (:func:`flatten_mimic_chains`); the ``<mimic>`` of a locked one is removed, so
    that it is a joint of its own, locked with its master by ``buildReducedModel``; and the
    joints are renamed so that Pinocchio visits each master before its mimics
    (:func:`visit_order`; give the renaming to the builder, which restores the names).

    Returns:
        Whether a mimic joint moves, and the renaming (original -> temporary name; empty
        when none is needed).
    """
    flatten_mimic_chains(root, mimics)
    for joint in root:
        if joint.tag == "joint" and str(joint.get("name")) in locks:
            element = joint.find("mimic")
            if element is not None and str(joint.get("name")) in mimics:
                joint.remove(element)
    free = free_mimics(mimics, locks)
    renamed = visit_order(root, free) if free else {}
    rename_joints(root, renamed)
    return bool(free), renamed
