"""The physical parameters of the paper's three-link arm (Table I), in one place."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..errors import ParameterError


@dataclass(frozen=True)
class PaperParameters:
    """Table I of the paper: the planar three-link arm of Ben Romdhane and Damak (2015).

    Link ``i`` turns about joint ``i``; its centre of mass lies on the link, ``Lc_i`` from the
    joint. ``J_i`` is the link's moment of inertia about its centre of mass, about the joint axis
    (Table I calls it the D.C. motor's inertia; the closed form (19) adds it as a rigid part of
    link ``i``, which is how the URDF models it). The paper gives no ``L3``: we take 0.3 m, which
    puts the third link's centre of mass (``Lc3`` = 0.15 m) at its middle, as for link 1. ``L3``
    enters only the tip position, never the dynamics.

    Attributes:
        L1: Length of link 1 in [m].
        L2: Length of link 2 in [m].
        L3: Length of link 3 in [m] (our choice; not in the paper).
        Lc1: Distance from joint 1 to the centre of mass of link 1 in [m].
        Lc2: Distance from joint 2 to the centre of mass of link 2 in [m].
        Lc3: Distance from joint 3 to the centre of mass of link 3 in [m].
        J1: Moment of inertia of link 1 about its centre of mass in [kg m^2].
        J2: Moment of inertia of link 2 about its centre of mass in [kg m^2].
        J3: Moment of inertia of link 3 about its centre of mass in [kg m^2].
        m1: Mass of link 1 in [kg].
        m2: Mass of link 2 in [kg].
        m3: Mass of link 3 in [kg].
        g: Gravitational acceleration in [m/s^2].
    """

    L1: float = 0.5
    L2: float = 0.5
    L3: float = 0.3
    Lc1: float = 0.25
    Lc2: float = 0.35
    Lc3: float = 0.15
    J1: float = 0.12
    J2: float = 0.25
    J3: float = 0.3
    m1: float = 0.5
    m2: float = 1.0
    m3: float = 0.2
    g: float = 9.81

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ParameterError(field.name, value, "a finite number > 0")

    @property
    def masses(self) -> tuple[float, float, float]:
        """The link masses ``(m1, m2, m3)`` in [kg]."""
        return (self.m1, self.m2, self.m3)

    @property
    def inertias(self) -> tuple[float, float, float]:
        """The link inertias ``(J1, J2, J3)`` about their centres of mass in [kg m^2]."""
        return (self.J1, self.J2, self.J3)

    @property
    def lengths(self) -> tuple[float, float, float]:
        """The link lengths ``(L1, L2, L3)`` in [m]."""
        return (self.L1, self.L2, self.L3)

    @property
    def com_distances(self) -> tuple[float, float, float]:
        """The centre-of-mass distances ``(Lc1, Lc2, Lc3)`` in [m]."""
        return (self.Lc1, self.Lc2, self.Lc3)

    def with_mass_scale(self, s1: float, s2: float, s3: float) -> PaperParameters:
        """A copy whose masses are multiplied by ``(s1, s2, s3)``; the ``J_i`` stay as they are."""
        return dataclasses.replace(self, m1=self.m1 * s1, m2=self.m2 * s2, m3=self.m3 * s3)
