"""Generated example arms: the URDFs and STL meshes shipped in ``urdf/examples/``.

The shipped files are written by this module and committed, so tests and examples run offline;
``python -m tsmc_pin.testing.arms`` rewrites them and ``--check`` reports drift. The arms:

* ``planar_2dof.urdf``: two links in a vertical plane, primitive shapes (2 DOF).
* ``demo_arm_description/urdf/panda_like.urdf``: a 7-DOF arm with Franka Panda's kinematics,
  published link masses and centres of mass, its joint limits, efforts and speeds; a fixed
  flange, a fixed tool with mass (merged by Pinocchio) and an end-effector frame
  ``panda_tcp``; meshes as ``package://demo_arm_description/meshes/*.stl``.
* ``demo_arm_description/urdf/panda_like_hand.urdf``: the same arm with a hand and two finger
  joints (prismatic; the second mimics the first): a kinematic tree whose gripper is locked.
* ``demo_arm_description/urdf/ur_like.urdf``: a 6-DOF arm with UR5e kinematics (DH), masses
  and centres of mass; ``wrist_2_joint`` and ``wrist_3_joint`` are continuous (nq = 8, nv = 6).
* ``scara_like/scara_like.urdf``: a 4-DOF SCARA with a prismatic quill; meshes by relative
  path (``meshes/*.stl``, next to the URDF).

:func:`serial_chain_urdf` builds a spatial chain of any number of revolute joints.

Rotational inertias are those of solid cylinders or boxes of the link's mass and rough size
(positive definite and satisfying the triangle inequality by construction); the centres of mass
and masses are the published ones where the docstring of each arm says so. The arms are
"-like": good stand-ins for the real descriptions, not replacements.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._types import FloatArray
from ..descriptions.resources import urdf_dir
from ..fileio import atomic_path

logger = logging.getLogger(__name__)

Vec3 = tuple[float, float, float]

#: Name of the ROS-style package that holds the example meshes.
PACKAGE = "demo_arm_description"

_PI = math.pi


# Inertias of solid shapes, about their centre of mass, in the link frame.


def cylinder_inertia(mass: float, radius: float, length: float, axis: int) -> Vec3:
    """Principal moments (ixx, iyy, izz) in [kg m^2] of a solid cylinder along ``axis``.

    Args:
        mass: Mass in [kg].
        radius: Radius in [m].
        length: Length in [m].
        axis: 0, 1 or 2 for a cylinder along x, y or z.
    """
    along = mass * radius**2 / 2.0
    across = mass * (3.0 * radius**2 + length**2) / 12.0
    moments = [across, across, across]
    moments[axis] = along
    return (moments[0], moments[1], moments[2])


def box_inertia(mass: float, size: Sequence[float]) -> Vec3:
    """Principal moments (ixx, iyy, izz) in [kg m^2] of a solid box of edge lengths ``size`` [m]."""
    x, y, z = size
    return (
        mass * (y * y + z * z) / 12.0,
        mass * (x * x + z * z) / 12.0,
        mass * (x * x + y * y) / 12.0,
    )


# Triangle meshes (binary STL).


def _basis(direction: FloatArray) -> tuple[FloatArray, FloatArray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(direction, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(direction, u)


def cylinder_triangles(
    p0: Sequence[float] | FloatArray,
    p1: Sequence[float] | FloatArray,
    radius: float,
    segments: int = 12,
) -> FloatArray:
    """Triangles (shape ``(4 * segments, 3, 3)``) of a closed cylinder from ``p0`` to ``p1`` [m]."""
    a = np.asarray(p0, dtype=np.float64)
    b = np.asarray(p1, dtype=np.float64)
    axis = b - a
    axis /= np.linalg.norm(axis)
    u, w = _basis(axis)
    angles = 2.0 * np.pi * np.arange(segments) / segments
    ring = radius * (np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * w)
    bottom, top = a + ring, b + ring
    triangles = []
    for i in range(segments):
        j = (i + 1) % segments
        triangles.append((bottom[i], bottom[j], top[j]))
        triangles.append((bottom[i], top[j], top[i]))
        triangles.append((a, bottom[j], bottom[i]))
        triangles.append((b, top[i], top[j]))
    return np.array(triangles)


def box_triangles(center: Sequence[float], size: Sequence[float]) -> FloatArray:
    """Triangles (shape ``(12, 3, 3)``) of an axis-aligned box [m]."""
    c = np.asarray(center, dtype=np.float64)
    h = np.asarray(size, dtype=np.float64) / 2.0
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h + c
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    triangles = []
    for i, j, k, m in quads:
        triangles.append((corners[i], corners[j], corners[k]))
        triangles.append((corners[i], corners[k], corners[m]))
    return np.array(triangles)


def stl_bytes(triangles: FloatArray, name: str = "tsmc_pin") -> bytes:
    """A binary STL file of the given triangles (shape ``(n, 3, 3)``, in [m])."""
    triangles = np.asarray(triangles, dtype=np.float64)
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, lengths, out=np.zeros_like(normals), where=lengths > 0)
    record = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])
    data = np.zeros(len(triangles), dtype=record)
    data["normal"] = normals
    data["vertices"] = triangles
    header = f"binary STL written by {name}".encode("ascii")[:80].ljust(80, b" ")
    return header + np.uint32(len(triangles)).tobytes() + data.tobytes()


# URDF text.


def _f(x: float) -> str:
    value = 0.0 if abs(x) < 5e-13 else float(x)
    return format(value, ".10g")


def _v(values: Sequence[float]) -> str:
    return " ".join(_f(x) for x in values)


def _origin(xyz: Sequence[float] = (0, 0, 0), rpy: Sequence[float] = (0, 0, 0)) -> str:
    return f'<origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>'


@dataclass(frozen=True)
class Inertial:
    """Mass [kg], centre of mass [m] and principal moments [kg m^2] in the link frame."""

    mass: float
    com: Vec3
    moments: Vec3

    def xml(self) -> str:
        ixx, iyy, izz = self.moments
        return (
            "    <inertial>\n"
            f"      {_origin(self.com)}\n"
            f'      <mass value="{_f(self.mass)}"/>\n'
            f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" '
            f'izz="{_f(izz)}"/>\n'
            "    </inertial>\n"
        )


def _link(
    name: str,
    inertial: Inertial | None = None,
    mesh: str | None = None,
    primitives: Sequence[tuple[str, Sequence[float], Sequence[float]]] = (),
    material: str | None = None,
) -> str:
    """A ``<link>``; ``mesh`` is a filename, ``primitives`` (geometry xml, xyz, rpy) tuples."""
    body = inertial.xml() if inertial else ""
    shapes: list[tuple[str, Sequence[float], Sequence[float]]] = []
    if mesh:
        shapes.append((f'<mesh filename="{mesh}"/>', (0, 0, 0), (0, 0, 0)))
    shapes += list(primitives)
    for geometry, xyz, rpy in shapes:
        colour = f'\n      <material name="{material}"/>' if material else ""
        body += (
            f"    <visual>\n      {_origin(xyz, rpy)}\n      <geometry>{geometry}</geometry>"
            f"{colour}\n    </visual>\n"
            f"    <collision>\n      {_origin(xyz, rpy)}\n      <geometry>{geometry}</geometry>\n"
            "    </collision>\n"
        )
    if not body:
        return f'  <link name="{name}"/>\n'
    return f'  <link name="{name}">\n{body}  </link>\n'


@dataclass(frozen=True)
class Limit:
    """Joint limits: position [rad] or [m] (None for a continuous joint), effort, speed."""

    lower: float | None
    upper: float | None
    effort: float
    velocity: float

    def xml(self) -> str:
        bounds = ""
        if self.lower is not None and self.upper is not None:
            bounds = f'lower="{_f(self.lower)}" upper="{_f(self.upper)}" '
        return f'    <limit {bounds}effort="{_f(self.effort)}" velocity="{_f(self.velocity)}"/>\n'


def _joint(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: Sequence[float] = (0, 0, 0),
    rpy: Sequence[float] = (0, 0, 0),
    axis: Sequence[float] | None = None,
    limit: Limit | None = None,
    mimic: str | None = None,
) -> str:
    text = (
        f'  <joint name="{name}" type="{kind}">\n'
        f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        f"    {_origin(xyz, rpy)}\n"
    )
    if axis is not None:
        text += f'    <axis xyz="{_v(axis)}"/>\n'
    if limit is not None:
        text += limit.xml()
    if mimic is not None:
        text += f'    <mimic joint="{mimic}" multiplier="1" offset="0"/>\n'
    return text + "  </joint>\n"


_MATERIALS = {
    "grey": "0.55 0.56 0.58 1",
    "white": "0.92 0.92 0.92 1",
    "blue": "0.20 0.45 0.80 1",
    "orange": "0.93 0.55 0.15 1",
    "dark": "0.15 0.15 0.15 1",
}


def _robot(name: str, comment: str, parts: Sequence[str]) -> str:
    materials = "".join(
        f'  <material name="{key}"><color rgba="{rgba}"/></material>\n'
        for key, rgba in _MATERIALS.items()
    )
    notice = (
        "  Generated by tsmc_pin.testing.arms (python -m tsmc_pin.testing.arms); "
        "do not edit by hand.\n"
    )
    return (
        '<?xml version="1.0"?>\n<!--\n'
        + comment.rstrip()
        + "\n\n"
        + notice
        + f'-->\n<robot name="{name}">\n'
        + materials
        + "".join(parts)
        + "</robot>\n"
    )


def _cylinder_xml(radius: float, length: float) -> str:
    return f'<cylinder radius="{_f(radius)}" length="{_f(length)}"/>'


# The arms.


def planar_2dof_urdf() -> str:
    """Two links in the vertical x-z plane (joint axes -y, as the paper arm), primitive shapes."""
    comment = """\
  A planar two-link arm in the vertical x-z plane: joint axes -y, so a positive angle lifts the
  link (like urdf/planar_3dof.urdf). L1 = 0.4 m, L2 = 0.3 m, m1 = 2.0 kg, m2 = 1.2 kg, links are
  solid cylinders of radius 3 cm. Limits +-2.8 rad, 60 / 30 N m, 3 rad/s."""
    half = _PI / 2
    parts = [
        _link(
            "base_link",
            primitives=[('<box size="0.1 0.1 0.1"/>', (0, 0, -0.05), (0, 0, 0))],
            material="grey",
        ),
    ]
    lengths, masses, efforts = (0.4, 0.3), (2.0, 1.2), (60.0, 30.0)
    parent = "base_link"
    x = 0.0
    for i, (length, mass, effort) in enumerate(zip(lengths, masses, efforts), start=1):
        parts.append(
            _joint(
                f"joint{i}",
                "revolute",
                parent,
                f"link{i}",
                xyz=(x, 0, 0),
                axis=(0, -1, 0),
                limit=Limit(-2.8, 2.8, effort, 3.0),
            )
        )
        inertial = Inertial(mass, (length / 2, 0, 0), cylinder_inertia(mass, 0.03, length, 0))
        parts.append(
            _link(
                f"link{i}",
                inertial,
                primitives=[(_cylinder_xml(0.03, length), (length / 2, 0, 0), (0, half, 0))],
                material="blue" if i == 1 else "orange",
            )
        )
        parent, x = f"link{i}", length
    parts.append(_joint("tip_joint", "fixed", parent, "tip", xyz=(x, 0, 0)))
    parts.append(_link("tip"))
    return _robot("planar_2dof", comment, parts)


# Franka Panda: kinematics, limits, efforts and speeds of franka_description; masses and centres
# of mass identified by Gaz et al., "Dynamic identification of the Franka Emika Panda robot with
# retrieval of feasible parameters using penalty-based optimization", RA-L 2019.
_PANDA_JOINTS = (
    # xyz, rpy, lower, upper, effort [N m], velocity [rad/s]
    ((0, 0, 0.333), (0, 0, 0), -2.8973, 2.8973, 87.0, 2.175),
    ((0, 0, 0), (-_PI / 2, 0, 0), -1.7628, 1.7628, 87.0, 2.175),
    ((0, -0.316, 0), (_PI / 2, 0, 0), -2.8973, 2.8973, 87.0, 2.175),
    ((0.0825, 0, 0), (_PI / 2, 0, 0), -3.0718, -0.0698, 87.0, 2.175),
    ((-0.0825, 0.384, 0), (-_PI / 2, 0, 0), -2.8973, 2.8973, 12.0, 2.61),
    ((0, 0, 0), (_PI / 2, 0, 0), -0.0175, 3.7525, 12.0, 2.61),
    ((0.088, 0, 0), (_PI / 2, 0, 0), -2.8973, 2.8973, 12.0, 2.61),
)
_PANDA_LINKS = (
    # mass [kg], com [m], inertia cylinder (axis, radius, length)
    (4.970684, (0.003875, 0.002081, -0.04762), (2, 0.06, 0.20)),
    (0.646926, (-0.003141, -0.02872, 0.003495), (1, 0.06, 0.15)),
    (3.228604, (0.027518, 0.039252, -0.066502), (2, 0.06, 0.20)),
    (3.587895, (-0.05317, 0.104419, 0.027454), (1, 0.06, 0.20)),
    (1.225946, (-0.011953, 0.041065, -0.038437), (2, 0.06, 0.25)),
    (1.666555, (0.060149, -0.014117, -0.010517), (0, 0.05, 0.10)),
    (0.735522, (0.010517, -0.004252, 0.061597), (2, 0.05, 0.10)),
)
_HAND_SIZE = (0.05, 0.2, 0.07)
_FINGER_SIZE = (0.02, 0.02, 0.05)


def _panda_meshes() -> dict[str, FloatArray]:
    meshes = {"panda_link0": cylinder_triangles((0, 0, 0), (0, 0, 0.26), 0.08)}
    segments: dict[int, list[tuple[Vec3, Vec3, float]]] = {
        1: [((0, 0, -0.2), (0, 0, 0.0), 0.06)],
        2: [((0, 0, -0.06), (0, 0, 0.06), 0.06), ((0, 0, 0), (0, -0.25, 0), 0.055)],
        3: [((0, 0, -0.2), (0, 0, 0.0), 0.06), ((0, 0, 0), (0.0825, 0, 0), 0.05)],
        4: [((0, 0, -0.06), (0, 0, 0.06), 0.06), ((-0.0825, 0, 0), (-0.0825, 0.3, 0), 0.055)],
        5: [((0, 0, -0.25), (0, 0, 0.0), 0.055)],
        6: [((0, 0, -0.05), (0, 0, 0.05), 0.05), ((0, 0, 0), (0.088, 0, 0), 0.045)],
        7: [((0, 0, -0.02), (0, 0, 0.107), 0.045)],
    }
    for i, parts in segments.items():
        meshes[f"panda_link{i}"] = np.concatenate(
            [cylinder_triangles(p0, p1, r) for p0, p1, r in parts]
        )
    meshes["panda_hand"] = box_triangles((0, 0, _HAND_SIZE[2] / 2), _HAND_SIZE)
    meshes["panda_finger"] = box_triangles((0, 0, _FINGER_SIZE[2] / 2), _FINGER_SIZE)
    return meshes


def _mesh_uri(name: str) -> str:
    return f"package://{PACKAGE}/meshes/{name}.stl"


_HAND_NOTE = """A hand on a fixed joint with two prismatic finger joints; panda_finger_joint2 mimics
  panda_finger_joint1, so lock the gripper: locked_joints={'panda_finger_joint1': 0.02} (the
  mimic joint follows), or on the command line: lock panda_finger_joint1=0.02."""
_TOOL_NOTE = """A fixed flange (panda_link8) and a fixed tool of 0.73 kg (Pinocchio merges its
  inertia into panda_link7) with the end-effector frame panda_tcp."""


def panda_like_urdf(hand: bool = False) -> str:
    """A 7-DOF Panda-like arm; with ``hand``, a two-finger gripper (finger 2 mimics finger 1)."""
    comment = f"""\
  A 7-DOF arm with the kinematics, joint limits, efforts and speeds of the Franka Emika Panda
  (franka_description) and the link masses and centres of mass identified by Gaz et al. (RA-L
  2019). Rotational inertias are those of solid cylinders of each link's mass and rough size.
  Meshes: package://{PACKAGE}/meshes/*.stl (small stand-ins, not the real shapes).
  {_HAND_NOTE if hand else _TOOL_NOTE}"""
    parts = [
        _link("world"),
        _joint("world_joint", "fixed", "world", "panda_link0"),
        _link(
            "panda_link0",
            Inertial(2.92, (-0.025, 0, 0.06), cylinder_inertia(2.92, 0.08, 0.26, 2)),
            mesh=_mesh_uri("panda_link0"),
            material="white",
        ),
    ]
    for i, ((xyz, rpy, lo, hi, effort, speed), (mass, com, (axis, r, length))) in enumerate(
        zip(_PANDA_JOINTS, _PANDA_LINKS), start=1
    ):
        parts.append(
            _joint(
                f"panda_joint{i}",
                "revolute",
                f"panda_link{i - 1}",
                f"panda_link{i}",
                xyz,
                rpy,
                (0, 0, 1),
                Limit(lo, hi, effort, speed),
            )
        )
        parts.append(
            _link(
                f"panda_link{i}",
                Inertial(mass, com, cylinder_inertia(mass, r, length, axis)),
                mesh=_mesh_uri(f"panda_link{i}"),
                material="white" if i % 2 else "dark",
            )
        )
    parts.append(_joint("panda_joint8", "fixed", "panda_link7", "panda_link8", (0, 0, 0.107)))
    parts.append(_link("panda_link8"))
    tool = Inertial(0.73, (-0.01, 0, 0.03), box_inertia(0.73, _HAND_SIZE))
    if not hand:
        parts.append(
            _joint("panda_tool_joint", "fixed", "panda_link8", "panda_tool", rpy=(0, 0, -_PI / 4))
        )
        parts.append(_link("panda_tool", tool, mesh=_mesh_uri("panda_hand"), material="grey"))
        parts.append(_joint("panda_tcp_joint", "fixed", "panda_tool", "panda_tcp", (0, 0, 0.1034)))
        parts.append(_link("panda_tcp"))
        return _robot("panda_like", comment, parts)
    parts.append(
        _joint("panda_hand_joint", "fixed", "panda_link8", "panda_hand", rpy=(0, 0, -_PI / 4))
    )
    parts.append(_link("panda_hand", tool, mesh=_mesh_uri("panda_hand"), material="grey"))
    finger_limit = Limit(0.0, 0.04, 100.0, 0.2)
    for side, sign, mimic in (("left", 1, None), ("right", -1, "panda_finger_joint1")):
        index = 1 if side == "left" else 2
        parts.append(
            _joint(
                f"panda_finger_joint{index}",
                "prismatic",
                "panda_hand",
                f"panda_{side}finger",
                (0, 0, 0.0584),
                axis=(0, sign, 0),
                limit=finger_limit,
                mimic=mimic,
            )
        )
        finger = Inertial(0.015, (0, 0.01 * sign, 0.02), box_inertia(0.015, _FINGER_SIZE))
        parts.append(
            _link(f"panda_{side}finger", finger, mesh=_mesh_uri("panda_finger"), material="dark")
        )
    parts.append(
        _joint("panda_hand_tcp_joint", "fixed", "panda_hand", "panda_hand_tcp", (0, 0, 0.1034))
    )
    parts.append(_link("panda_hand_tcp"))
    return _robot("panda_like_hand", comment, parts)


# UR5e: standard DH parameters, masses and centres of mass (in the DH frames) as published by
# Universal Robots; joint limits, efforts and speeds of ur_description.
_UR_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
_UR_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
_UR_ALPHA = (_PI / 2, 0.0, 0.0, _PI / 2, -_PI / 2, 0.0)
_UR_MASS = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)
_UR_COM_DH = (
    (0.0, -0.02561, 0.00193),
    (0.2125, 0.0, 0.11336),
    (0.15, 0.0, 0.0265),
    (0.0, -0.0018, 0.01634),
    (0.0, 0.0018, 0.01634),
    (0.0, 0.0, -0.001159),
)
_UR_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
_UR_LINKS = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
_UR_SHAPE = (
    (0.06, 0.15),
    (0.054, 0.425),
    (0.04, 0.392),
    (0.045, 0.12),
    (0.045, 0.12),
    (0.04, 0.05),
)
#: lower, upper (None: continuous), effort [N m], velocity [rad/s]
_UR_LIMITS = (
    (-2 * _PI, 2 * _PI, 150.0, _PI),
    (-2 * _PI, 2 * _PI, 150.0, _PI),
    (-_PI, _PI, 150.0, _PI),
    (-2 * _PI, 2 * _PI, 28.0, _PI),
    (None, None, 28.0, _PI),
    (None, None, 28.0, _PI),
)


def _rot_x(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ur_meshes() -> dict[str, FloatArray]:
    meshes = {"ur_base": cylinder_triangles((0, 0, 0), (0, 0, 0.09), 0.075)}
    for i, link in enumerate(_UR_LINKS):
        radius, _ = _UR_SHAPE[i]
        tip = np.array([_UR_A[i], 0.0, _UR_D[i]])
        parts = [cylinder_triangles((0, 0, -0.06), (0, 0, 0.06), radius * 1.1)]
        if np.linalg.norm(tip) > 0.02:
            parts.append(cylinder_triangles((0, 0, 0), tip, radius))
        meshes[f"ur_{link}"] = np.concatenate(parts)
    return meshes


def ur_like_urdf() -> str:
    """A 6-DOF UR5e-like arm built from its DH table; the last two wrist joints are continuous."""
    comment = f"""\
  A 6-DOF arm with the standard DH kinematics, link masses and centres of mass of the Universal
  Robots UR5e, and the efforts and speeds of ur_description. wrist_2_joint and wrist_3_joint are
  continuous (Pinocchio stores each as cos/sin: nq = 8, nv = 6). Each joint i+1 sits at
  Tz(d_i) Tx(a_i) Rx(alpha_i) in link i. Rotational inertias are those of solid cylinders.
  A fixed base_link_inertia (4 kg) hangs on the fixed base; flange and tool0 are fixed frames.
  Meshes: package://{PACKAGE}/meshes/ur_*.stl (small stand-ins)."""
    parts = [
        _link("world"),
        _joint("world_joint", "fixed", "world", "base_link"),
        _link("base_link"),
        _joint(
            "base_link-base_link_inertia",
            "fixed",
            "base_link",
            "base_link_inertia",
            rpy=(0, 0, _PI),
        ),
        _link(
            "base_link_inertia",
            Inertial(4.0, (0, 0, 0.045), cylinder_inertia(4.0, 0.075, 0.09, 2)),
            mesh=_mesh_uri("ur_base"),
            material="grey",
        ),
    ]
    parent = "base_link"
    xyz: Sequence[float] = (0.0, 0.0, 0.0)
    rpy: Sequence[float] = (0.0, 0.0, 0.0)
    for i in range(6):
        lo, hi, effort, speed = _UR_LIMITS[i]
        kind = "continuous" if lo is None else "revolute"
        parts.append(
            _joint(
                f"{_UR_NAMES[i]}_joint",
                kind,
                parent,
                _UR_LINKS[i],
                xyz,
                rpy,
                (0, 0, 1),
                Limit(lo, hi, effort, speed),
            )
        )
        tip = np.array([_UR_A[i], 0.0, _UR_D[i]])
        com = tip + _rot_x(_UR_ALPHA[i]) @ np.array(_UR_COM_DH[i])
        radius, length = _UR_SHAPE[i]
        axis = 0 if abs(_UR_A[i]) > abs(_UR_D[i]) else 2
        inertial = Inertial(
            _UR_MASS[i], tuple(com), cylinder_inertia(_UR_MASS[i], radius, length, axis)
        )
        parts.append(
            _link(
                _UR_LINKS[i],
                inertial,
                mesh=_mesh_uri(f"ur_{_UR_LINKS[i]}"),
                material="blue" if i % 2 else "grey",
            )
        )
        parent, xyz, rpy = _UR_LINKS[i], tuple(tip), (_UR_ALPHA[i], 0.0, 0.0)
    parts.append(_joint("wrist_3-flange", "fixed", parent, "flange", xyz, rpy))
    parts.append(_link("flange"))
    parts.append(_joint("flange-tool0", "fixed", "flange", "tool0"))
    parts.append(_link("tool0"))
    return _robot("ur_like", comment, parts)


_SCARA = (
    # joint name, kind, xyz, axis, limit, link, mass, com, inertia (axis, radius, length)
    (
        "scara_joint1",
        "revolute",
        (0, 0, 0.4),
        (0, 0, 1),
        Limit(-2.5, 2.5, 200.0, 3.0),
        "scara_link1",
        5.0,
        (0.16, 0, 0.03),
        (0, 0.05, 0.325),
    ),
    (
        "scara_joint2",
        "revolute",
        (0.325, 0, 0),
        (0, 0, 1),
        Limit(-2.5, 2.5, 100.0, 3.0),
        "scara_link2",
        3.5,
        (0.12, 0, 0.0),
        (0, 0.04, 0.275),
    ),
    (
        "scara_joint3",
        "prismatic",
        (0.275, 0, 0),
        (0, 0, -1),
        Limit(0.0, 0.2, 300.0, 1.0),
        "scara_quill",
        1.0,
        (0, 0, -0.125),
        (2, 0.015, 0.25),
    ),
    (
        "scara_joint4",
        "revolute",
        (0, 0, -0.25),
        (0, 0, 1),
        Limit(-2 * _PI, 2 * _PI, 12.0, 6.0),
        "scara_flange",
        0.4,
        (0, 0, -0.02),
        (2, 0.03, 0.04),
    ),
)


def _scara_meshes() -> dict[str, FloatArray]:
    return {
        "scara_base": cylinder_triangles((0, 0, 0), (0, 0, 0.4), 0.08),
        "scara_link1": np.concatenate(
            [
                cylinder_triangles((0, 0, 0), (0, 0, 0.06), 0.07),
                cylinder_triangles((0, 0, 0.03), (0.325, 0, 0.03), 0.05),
            ]
        ),
        "scara_link2": np.concatenate(
            [
                cylinder_triangles((0, 0, -0.03), (0, 0, 0.03), 0.06),
                cylinder_triangles((0, 0, 0), (0.275, 0, 0), 0.04),
            ]
        ),
        "scara_quill": cylinder_triangles((0, 0, 0.05), (0, 0, -0.25), 0.015),
        "scara_flange": cylinder_triangles((0, 0, 0), (0, 0, -0.04), 0.03),
    }


def scara_like_urdf() -> str:
    """A 4-DOF SCARA: two horizontal revolute joints, a vertical prismatic quill, a roll joint."""
    comment = """\
  A 4-DOF SCARA-type arm: two revolute joints about the vertical (gravity does no work on
  them), a prismatic quill that moves down along -z (0 to 0.2 m, 300 N; it carries the weight
  of the quill and flange), and a roll joint. Meshes by relative path (meshes/scara_*.stl),
  resolved against the URDF's folder."""
    parts = [
        _link(
            "base_link",
            Inertial(8.0, (0, 0, 0.2), cylinder_inertia(8.0, 0.08, 0.4, 2)),
            mesh="meshes/scara_base.stl",
            material="grey",
        ),
    ]
    parent = "base_link"
    for name, kind, xyz, axis, limit, link, mass, com, (k, r, length) in _SCARA:
        parts.append(_joint(name, kind, parent, link, xyz, axis=axis, limit=limit))
        parts.append(
            _link(
                link,
                Inertial(mass, com, cylinder_inertia(mass, r, length, k)),
                mesh=f"meshes/{link}.stl",
                material="orange" if link != "scara_quill" else "dark",
            )
        )
        parent = link
    parts.append(_joint("scara_tool_joint", "fixed", parent, "scara_tool0", (0, 0, -0.04)))
    parts.append(_link("scara_tool0"))
    return _robot("scara_like", comment, parts)


def serial_chain_urdf(
    dof: int,
    *,
    total_length: float = 1.2,
    total_mass: float = 6.0,
    effort: float = 1000.0,
) -> str:
    """A spatial serial chain of ``dof`` revolute joints, alternately about z and y.

    The links are solid cylinders along z of equal length and mass that taper in radius, the
    base joint is vertical, and a fixed ``tip`` frame ends the chain. Joint limits +-2.6 rad.

    Args:
        dof: Number of revolute joints (>= 1).
        total_length: Length of the stretched chain in [m].
        total_mass: Sum of the link masses in [kg].
        effort: Effort limit of every joint in [N m].

    Raises:
        ValueError: If ``dof`` < 1 or a size is not positive.
    """
    if dof < 1 or total_length <= 0 or total_mass <= 0 or effort <= 0:
        raise ValueError("serial_chain_urdf needs dof >= 1 and positive sizes")
    length = total_length / dof
    mass = total_mass / dof
    comment = (
        f"  A spatial serial chain of {dof} revolute joints (axes z, y, z, ...), "
        f"{total_length:g} m and {total_mass:g} kg in all."
    )
    parts = [
        _link(
            "base_link",
            primitives=[('<box size="0.1 0.1 0.05"/>', (0, 0, -0.025), (0, 0, 0))],
            material="grey",
        )
    ]
    parent, z = "base_link", 0.0
    for i in range(1, dof + 1):
        radius = 0.04 - 0.02 * (i - 1) / max(dof - 1, 1)
        axis = (0, 0, 1) if i % 2 else (0, 1, 0)
        parts.append(
            _joint(
                f"joint{i}",
                "revolute",
                parent,
                f"link{i}",
                (0, 0, z),
                axis=axis,
                limit=Limit(-2.6, 2.6, effort, 10.0),
            )
        )
        inertial = Inertial(mass, (0, 0, length / 2), cylinder_inertia(mass, radius, length, 2))
        parts.append(
            _link(
                f"link{i}",
                inertial,
                primitives=[(_cylinder_xml(radius, length), (0, 0, length / 2), (0, 0, 0))],
                material="blue" if i % 2 else "orange",
            )
        )
        parent, z = f"link{i}", length
    parts.append(_joint("tip_joint", "fixed", parent, "tip", (0, 0, z)))
    parts.append(_link("tip"))
    return _robot(f"chain_{dof}dof", comment, parts)


_PACKAGE_XML = f"""<?xml version="1.0"?>
<package format="3">
  <name>{PACKAGE}</name>
  <version>0.1.0</version>
  <description>Example arms of tsmc_pin (Panda-, UR- and SCARA-like) with small STL meshes,
    generated by tsmc_pin.testing.arms.</description>
  <maintainer email="tsmc_pin@example.invalid">tsmc_pin developers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <export><build_type>ament_cmake</build_type></export>
</package>
"""


def example_files() -> dict[str, bytes]:
    """Every shipped example file: path relative to ``urdf/examples`` -> content."""
    files: dict[str, bytes] = {
        "planar_2dof.urdf": planar_2dof_urdf().encode(),
        f"{PACKAGE}/package.xml": _PACKAGE_XML.encode(),
        f"{PACKAGE}/urdf/panda_like.urdf": panda_like_urdf().encode(),
        f"{PACKAGE}/urdf/panda_like_hand.urdf": panda_like_urdf(hand=True).encode(),
        f"{PACKAGE}/urdf/ur_like.urdf": ur_like_urdf().encode(),
        "scara_like/scara_like.urdf": scara_like_urdf().encode(),
    }
    meshes = {**_panda_meshes(), **_ur_meshes()}
    for name, triangles in sorted(meshes.items()):
        files[f"{PACKAGE}/meshes/{name}.stl"] = stl_bytes(triangles, name)
    for name, triangles in sorted(_scara_meshes().items()):
        files[f"scara_like/meshes/{name}.stl"] = stl_bytes(triangles, name)
    return files


def write_examples(root: str | Path | None = None) -> list[Path]:
    """Write the example files under ``root`` (default: the shipped ``urdf/examples``).

    Returns:
        The paths written.
    """

    base = Path(root) if root is not None else urdf_dir() / "examples"
    written = []
    for relative, content in example_files().items():
        path = base / relative
        with atomic_path(path) as temp:
            temp.write_bytes(content)
            temp.chmod(0o644)
        written.append(path)
    logger.info("wrote %d files under %s", len(written), base)
    return written


def stale_examples(root: str | Path | None = None) -> list[str]:
    """Relative paths of shipped example files that are missing or differ from the generator."""

    base = Path(root) if root is not None else urdf_dir() / "examples"
    return [
        relative
        for relative, content in example_files().items()
        if not (base / relative).is_file() or (base / relative).read_bytes() != content
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: write (or ``--check``) the example arms."""
    parser = argparse.ArgumentParser(
        prog="python -m tsmc_pin.testing.arms", description="Write the example URDFs and meshes."
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="folder to write to (default: the shipped urdf/examples)",
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="only report files that differ from the generator; exit 1 if any",
    )
    args = parser.parse_args(argv)
    if args.check:
        stale = stale_examples(args.out)
        for relative in stale:
            print(f"stale: {relative}")
        return 1 if stale else 0
    for path in write_examples(args.out):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
