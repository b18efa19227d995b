"""Joint limits a trajectory is timed against: position, velocity, acceleration and jerk.

A URDF gives each joint a position range and a speed limit (``<limit velocity>``), never an
acceleration or a jerk limit. :meth:`JointLimits.from_model` therefore takes the speed from the
model (:func:`velocity_limits`), falls back to :data:`FALLBACK_VELOCITY`
where the description has none, and derives the acceleration and jerk limits from it: a joint
reaches its top speed in :data:`ACCELERATION_TIME` and its top acceleration in
:data:`JERK_TIME`. Any of the three can be given instead, per joint or for all. The scales
(``velocity_scale``, ..., MoveIt's "scaling factors") then take a share of each limit; the
default, :data:`DEFAULT_SCALE`, is the share the default sinusoid uses
(:data:`tsmc_pin.references.arm.VELOCITY_FRACTION`), which leaves the controller room to correct an
error without saturating the arm.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .._validation import check_range
from ..errors import ParameterError
from ..models.base import DynamicsModel, FloatArray
from .registry import ParameterSpec

#: Speed limit used where the model gives none: [rad/s] for rotating joints, [m/s] prismatic.
FALLBACK_VELOCITY = {"revolute": 1.0, "continuous": 1.0, "prismatic": 0.2}
#: Time in [s] a joint takes to reach its (unscaled) speed limit: acceleration = v / this.
ACCELERATION_TIME = 0.5
#: Time in [s] a joint takes to reach its (unscaled) acceleration limit: jerk = a / this.
JERK_TIME = 0.1
#: Default share of each limit a trajectory uses.
DEFAULT_SCALE = 0.5
#: Largest velocity, acceleration or jerk limit that may be given (in its unit): far beyond any
#: arm, and small enough that the derived limits and Ruckig's arithmetic stay finite.
MAX_LIMIT = 1e9
_BOUND: dict[str, Any] = {"high": MAX_LIMIT, "high_inclusive": True}

PerJoint = float | Sequence[float] | FloatArray


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint limits, in tangent coordinates.

    Attributes:
        lower: Lower position limits in [rad] or [m] (``-inf`` where unbounded).
        upper: Upper position limits (``inf`` where unbounded).
        velocity: Speed limits in [rad/s] or [m/s], finite and > 0.
        acceleration: Acceleration limits in [rad/s²] or [m/s²], finite and > 0.
        jerk: Jerk limits in [rad/s³] or [m/s³], finite and > 0.
        names: The joint names, for messages.

    Raises:
        ParameterError: If the sizes differ, a rate limit is not finite and positive, or a
            lower limit exceeds its upper one.
    """

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = np.asarray(self.velocity).size
        for name in ("velocity", "acceleration", "jerk"):
            object.__setattr__(self, name, check_range(name, getattr(self, name), n, low=0.0))
        for name in ("lower", "upper"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != (n,) or np.any(np.isnan(value)):
                raise ParameterError(name, value, f"{n} position limits")
            object.__setattr__(self, name, value.copy())
        if np.any(self.lower > self.upper):
            raise ParameterError("lower", self.lower, "limits below the upper ones")
        names = tuple(self.names) or tuple(f"dof {i}" for i in range(n))
        if len(names) != n:
            raise ParameterError("names", names, f"{n} joint names")
        object.__setattr__(self, "names", names)

    @property
    def size(self) -> int:
        return int(self.velocity.size)

    @classmethod
    def from_model(
        cls,
        model: DynamicsModel,
        *,
        velocity: PerJoint | None = None,
        acceleration: PerJoint | None = None,
        jerk: PerJoint | None = None,
        velocity_scale: float = DEFAULT_SCALE,
        acceleration_scale: float = DEFAULT_SCALE,
        jerk_scale: float = DEFAULT_SCALE,
    ) -> JointLimits:
        """The limits of ``model``, or those given, times the scales.

        Args:
            model: The arm: position limits, speed limits from the URDF, joint kinds.
            velocity: Speed limits in [rad/s] or [m/s] (scalar or per joint); default the
                URDF's, or :data:`FALLBACK_VELOCITY` where it has none.
            acceleration: Acceleration limits; default ``velocity / ACCELERATION_TIME``
                (with the unscaled velocity).
            jerk: Jerk limits; default ``acceleration / JERK_TIME``.
            velocity_scale: Share of the speed limit to use, in (0, 1].
            acceleration_scale: Share of the acceleration limit, in (0, 1].
            jerk_scale: Share of the jerk limit, in (0, 1].

        Raises:
            ParameterError: If a limit is not finite and positive, or a scale is not in (0, 1].
        """
        n = model.nv
        scales = {
            name: float(check_range(name, value, 1, low=0.0, high=1.0, high_inclusive=True)[0])
            for name, value in (
                ("velocity_scale", velocity_scale),
                ("acceleration_scale", acceleration_scale),
                ("jerk_scale", jerk_scale),
            )
        }
        if velocity is None:
            speeds = velocity_limits(model)
            fallback = np.array([FALLBACK_VELOCITY[kind] for kind in joint_kinds(model)])
            speeds = np.where(np.isfinite(speeds), speeds, fallback)
        else:
            speeds = check_range("velocity", velocity, n, low=0.0, **_BOUND)
        accelerations = (
            speeds / ACCELERATION_TIME
            if acceleration is None
            else check_range("acceleration", acceleration, n, low=0.0, **_BOUND)
        )
        jerks = (
            accelerations / JERK_TIME
            if jerk is None
            else check_range("jerk", jerk, n, low=0.0, **_BOUND)
        )
        lower, upper = model.position_limits
        names = tuple(model.joint_names) if len(model.joint_names) == n else ()
        return cls(
            lower=lower,
            upper=upper,
            velocity=speeds * scales["velocity_scale"],
            acceleration=accelerations * scales["acceleration_scale"],
            jerk=jerks * scales["jerk_scale"],
            names=names,
        )

    def check_positions(self, name: str, positions: Any) -> FloatArray:
        """``positions`` (one configuration, or one per row) as floats inside the range.

        Raises:
            ParameterError: If a value is not finite, of the wrong size, or outside the
                position limits (naming the joint, the value and the range).
        """
        try:
            array = np.array(positions, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ParameterError(name, positions, f"{self.size} numbers per point") from err
        rows = np.atleast_2d(array)
        if array.ndim not in (1, 2) or rows.shape[1] != self.size:
            raise ParameterError(
                name, positions, f"{self.size} numbers per point (got shape {array.shape})"
            )
        if not np.all(np.isfinite(rows)):
            raise ParameterError(name, positions, "finite numbers")
        outside = (rows < self.lower) | (rows > self.upper)
        if np.any(outside):
            row, joint = (int(i) for i in np.argwhere(outside)[0])
            where = f" (point {row})" if array.ndim == 2 else ""
            raise ParameterError(
                f"{name} of joint {self.names[joint]}{where}",
                float(rows[row, joint]),
                f"within its limits [{self.lower[joint]:.6g}, {self.upper[joint]:.6g}]",
            )
        return array

    def centre(self) -> FloatArray:
        """The middle of each joint's range; where a side is unbounded, 0 moved into the range."""
        finite = np.isfinite(self.lower) & np.isfinite(self.upper)
        middle = (np.where(finite, self.lower, 0.0) + np.where(finite, self.upper, 0.0)) / 2.0
        return np.where(finite, middle, np.clip(0.0, self.lower, self.upper))


def _scale(name: str, what: str) -> ParameterSpec:
    return ParameterSpec(
        f"{name}_scale",
        "number",
        f"share of each joint's {what} limit to use",
        default=DEFAULT_SCALE,
        low=0.0,
        high=1.0,
        high_inclusive=True,
    )


#: The limit parameters of the registry's kinds: scales, and limits that replace the model's.
VELOCITY_PARAMETERS = (
    _scale("velocity", "speed"),
    ParameterSpec(
        "max_velocity",
        "per-joint",
        "speed limits instead of the URDF's",
        low=0.0,
        high=MAX_LIMIT,
        high_inclusive=True,
        unit="rad/s or m/s",
    ),
)
ACCELERATION_PARAMETERS = (
    _scale("acceleration", "acceleration"),
    ParameterSpec(
        "max_acceleration",
        "per-joint",
        f"acceleration limits instead of max_velocity / {ACCELERATION_TIME:g} s",
        low=0.0,
        high=MAX_LIMIT,
        high_inclusive=True,
        unit="rad/s² or m/s²",
    ),
)
JERK_PARAMETERS = (
    _scale("jerk", "jerk"),
    ParameterSpec(
        "max_jerk",
        "per-joint",
        f"jerk limits instead of max_acceleration / {JERK_TIME:g} s",
        low=0.0,
        high=MAX_LIMIT,
        high_inclusive=True,
        unit="rad/s³ or m/s³",
    ),
)


def limits_from_values(model: DynamicsModel, values: dict[str, Any]) -> JointLimits:
    """:meth:`JointLimits.from_model` from checked registry values (absent keys: defaults)."""
    return JointLimits.from_model(
        model,
        velocity=values.get("max_velocity"),
        acceleration=values.get("max_acceleration"),
        jerk=values.get("max_jerk"),
        velocity_scale=values.get("velocity_scale", DEFAULT_SCALE),
        acceleration_scale=values.get("acceleration_scale", DEFAULT_SCALE),
        jerk_scale=values.get("jerk_scale", DEFAULT_SCALE),
    )


JointKind = Literal["revolute", "continuous", "prismatic"]


def joint_kinds(model: DynamicsModel) -> tuple[JointKind, ...]:
    """The kind of each degree of freedom: ``"revolute"``, ``"continuous"`` or ``"prismatic"``.

    A revolute joint without finite limits counts as continuous. Models that do not name
    their joint types (the paper's closed form) have revolute joints.
    """
    lower, upper = model.position_limits
    types = getattr(model, "joint_types", None)
    kinds: list[JointKind] = []
    if types is not None and len(types) == model.nv:
        for shortname, lo, hi in zip(types, lower, upper):
            if shortname.startswith("JointModelP"):
                kinds.append("prismatic")
            elif shortname.startswith("JointModelRUB") or not (np.isfinite(lo) and np.isfinite(hi)):
                kinds.append("continuous")
            else:
                kinds.append("revolute")
        return tuple(kinds)
    return tuple(
        "revolute" if np.isfinite(lo) and np.isfinite(hi) else "continuous"
        for lo, hi in zip(lower, upper)
    )


def velocity_limits(model: DynamicsModel) -> FloatArray:
    """Joint speed limits from the URDF in [rad/s] or [m/s] (inf where unknown)."""
    inner = getattr(model, "model", None)
    limits = getattr(inner, "velocityLimit", None)
    if limits is None or len(limits) != model.nv:
        return np.full(model.nv, np.inf)
    speeds = np.array(limits, dtype=np.float64)
    speeds[(speeds <= 0) | (speeds >= 1e300)] = np.inf
    return speeds
