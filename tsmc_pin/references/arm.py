r"""The default reference of any arm: a sinusoid per joint inside its limits.

**The default reference** (:func:`default_reference`) gives each joint a sinusoid centred in
its range, with an amplitude of :data:`AMPLITUDE_FRACTION` of the half-range (capped at
:data:`MAX_AMPLITUDE_REVOLUTE` or :data:`MAX_AMPLITUDE_PRISMATIC`; continuous and unbounded
joints swing :data:`CONTINUOUS_AMPLITUDE` about zero; the amplitudes of the rotating joints add
up to at most :data:`MAX_TOTAL_SWING`, so a long chain's last link turns no faster than a 6-7 DOF
arm's), an angular frequency spread around
:data:`BASE_OMEGA` and a phase spread over the circle (by the golden ratio, so no two joints move
alike), slowed down where the URDF speed limit would be exceeded.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from .._validation import as_finite
from ..errors import ParameterError
from ..models.base import DynamicsModel
from .base import Reference
from .limits import JointLimits, joint_kinds, velocity_limits
from .registry import ParameterSpec, ReferenceSpec
from .sinusoid import Constant, Sinusoid

logger = logging.getLogger(__name__)

#: Share of each joint's half-range that the default reference swings through.
AMPLITUDE_FRACTION = 0.3
#: Largest default amplitude of a revolute joint, in [rad].
MAX_AMPLITUDE_REVOLUTE = 0.8
#: Largest default amplitude of a prismatic joint, in [m].
MAX_AMPLITUDE_PRISMATIC = 0.05
#: Largest sum of the default amplitudes of the rotating joints, in [rad]: a long chain's
#: joints then swing less each, so the last link turns no faster than a 6-7 DOF arm's does.
MAX_TOTAL_SWING = 4.0
#: Amplitude of continuous (and unbounded revolute) joints, in [rad], about zero.
CONTINUOUS_AMPLITUDE = 0.5
#: Central angular frequency of the default reference, in [rad/s].
BASE_OMEGA = 1.0
#: Spread of the frequencies: joint i gets BASE_OMEGA * (1 - spread/2 + spread * u_i),
#: u_i in [0, 1) from the golden-ratio sequence.
OMEGA_SPREAD = 0.5
#: Largest share of the URDF speed limit the default reference's peak speed may use.
VELOCITY_FRACTION = 0.5
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def default_reference(model: DynamicsModel, *, omega: float = BASE_OMEGA) -> Sinusoid:
    """Per-joint sinusoids inside the joint limits, moving each joint differently.

    Args:
        model: The arm.
        omega: Central angular frequency in [rad/s].

    Returns:
        A :class:`~tsmc_pin.Sinusoid` of size ``nv`` in tangent coordinates.

    Raises:
        ParameterError: If ``omega`` is not finite and positive.
    """
    omega = as_finite("omega", omega)
    if omega <= 0:
        raise ParameterError("omega", omega, "> 0 [rad/s]")
    lower, upper = model.position_limits
    kinds = joint_kinds(model)
    n = model.nv
    offset = np.zeros(n)
    amplitude = np.zeros(n)
    rotating = sum(kind != "prismatic" for kind in kinds)
    angle_cap = min(MAX_AMPLITUDE_REVOLUTE, MAX_TOTAL_SWING / max(rotating, 1))
    for i, kind in enumerate(kinds):
        if kind == "continuous":
            amplitude[i] = min(CONTINUOUS_AMPLITUDE, angle_cap)
            continue
        offset[i] = (lower[i] + upper[i]) / 2.0
        cap = MAX_AMPLITUDE_PRISMATIC if kind == "prismatic" else angle_cap
        amplitude[i] = min(AMPLITUDE_FRACTION * (upper[i] - lower[i]) / 2.0, cap)
        if amplitude[i] <= 0:
            logger.warning(
                "joint %s has no range in the URDF (lower = upper = %g): the default reference "
                "holds it there; give it <limit lower=... upper=...> or lock it",
                model.joint_names[i] if len(model.joint_names) == n else i,
                lower[i],
            )
    spread = (np.arange(1, n + 1) * _GOLDEN) % 1.0
    omegas = omega * (1.0 - OMEGA_SPREAD / 2.0 + OMEGA_SPREAD * spread)
    speeds = velocity_limits(model)
    peak = np.where(amplitude > 0, amplitude * omegas, 0.0)
    slow = peak > VELOCITY_FRACTION * speeds
    if np.any(slow):
        omegas[slow] = VELOCITY_FRACTION * speeds[slow] / amplitude[slow]
        logger.info(
            "default reference slowed down for the speed limits of %s",
            ", ".join(model.joint_names[i] for i in np.flatnonzero(slow)),
        )
    phases = 2.0 * np.pi * ((np.arange(n) * _GOLDEN) % 1.0)
    return Sinusoid(offset=offset, amplitude=amplitude, omega=omegas, phase=phases)


# The registry's view of these kinds (registered in references/__init__.py).


def _build_sinusoid(model: DynamicsModel, values: dict[str, Any]) -> Reference:
    given = {k: v for k, v in values.items() if v is not None}
    if not given:
        return default_reference(model)
    return Sinusoid(**given)


def _build_constant(model: DynamicsModel, values: dict[str, Any]) -> Reference:
    position = values["position"]
    if position is None:
        position = JointLimits.from_model(model).centre()
    return Constant(position)


SINUSOID_SPEC = ReferenceSpec(
    "sinusoid",
    "x = offset + amplitude sin(omega t + phase) per joint; without parameters, the arm's "
    "default sinusoid inside its joint limits",
    (
        ParameterSpec("offset", "per-joint", "centre of the swing", unit="rad or m"),
        ParameterSpec("amplitude", "per-joint", "amplitude of the swing", unit="rad or m"),
        ParameterSpec("omega", "per-joint", "angular frequency", unit="rad/s"),
        ParameterSpec("phase", "per-joint", "phase", unit="rad"),
    ),
    _build_sinusoid,
)
CONSTANT_SPEC = ReferenceSpec(
    "constant",
    "a set point, held (default the middle of each joint's range)",
    (ParameterSpec("position", "joints", "the set point", unit="rad or m"),),
    _build_constant,
)
