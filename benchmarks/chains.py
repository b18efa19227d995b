"""Generated serial chains of N revolute joints, for the DOF-scaling benchmark.

Each link is a solid aluminium-like cylinder along its local z axis; lengths shrink from
0.40 m to 0.15 m and masses from 4 kg to 0.3 kg along the chain, like a real arm. The joint
axes alternate y, x (perpendicular to the links), so the chain is spatial and every joint
swings the links after it (an axis along a thin link would move almost no inertia and make the
dynamics stiff).
"""

from __future__ import annotations

import math

#: Joint axes, cycled along the chain.
AXES = ("0 1 0", "1 0 0")
#: Cylinder radius of every link in [m].
RADIUS = 0.04


def link_lengths(n: int) -> list[float]:
    """Link lengths in [m], from 0.40 down to 0.15."""
    if n == 1:
        return [0.4]
    return [0.40 - 0.25 * i / (n - 1) for i in range(n)]


def link_masses(n: int) -> list[float]:
    """Link masses in [kg], from 4 down to 0.3 (geometric)."""
    if n == 1:
        return [4.0]
    ratio = (0.3 / 4.0) ** (1.0 / (n - 1))
    return [4.0 * ratio**i for i in range(n)]


def chain_urdf(n: int, name: str | None = None) -> str:
    """URDF text of an ``n``-joint serial chain (``joint1..jointN``, tip frame ``tip``).

    Args:
        n: Number of revolute joints, >= 1.
        name: Robot name (default ``chain_<n>``).

    Raises:
        ValueError: If ``n`` < 1.
    """
    if n < 1:
        raise ValueError(f"a chain needs at least one joint, got {n}")
    lengths, masses = link_lengths(n), link_masses(n)
    parts = [
        f'<?xml version="1.0"?>\n<robot name="{name or f"chain_{n}"}">',
        '<link name="base_link"/>',
    ]
    parent, offset = "base_link", 0.05
    for i in range(n):
        length, mass = lengths[i], masses[i]
        # Solid cylinder along z about its centre of mass.
        axial = 0.5 * mass * RADIUS**2
        transverse = mass * (3 * RADIUS**2 + length**2) / 12.0
        link = f"link{i + 1}"
        parts.append(
            f'<joint name="joint{i + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{link}"/><origin xyz="0 0 {offset:.6g}" rpy="0 0 0"/>'
            f'<axis xyz="{AXES[i % len(AXES)]}"/>'
            f'<limit lower="{-math.pi}" upper="{math.pi}" effort="500" velocity="10"/></joint>'
        )
        parts.append(
            f'<link name="{link}"><inertial><origin xyz="0 0 {length / 2:.6g}" rpy="0 0 0"/>'
            f'<mass value="{mass:.6g}"/><inertia ixx="{transverse:.6g}" ixy="0" ixz="0" '
            f'iyy="{transverse:.6g}" iyz="0" izz="{axial:.6g}"/></inertial></link>'
        )
        parent, offset = link, length
    parts.append(
        f'<joint name="tip_joint" type="fixed"><parent link="{parent}"/><child link="tip"/>'
        f'<origin xyz="0 0 {offset:.6g}" rpy="0 0 0"/></joint><link name="tip"/>'
    )
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def chain_model(n: int):  # -> tsmc_pin.PinocchioModel
    """The ``n``-joint chain as a :class:`tsmc_pin.PinocchioModel` (built from XML, no file)."""
    import pinocchio as pin

    from tsmc_pin import PinocchioModel

    model = PinocchioModel(pin.buildModelFromXML(chain_urdf(n)))
    model.check_mass_matrix()
    return model
