r"""Point-to-point motion between two joint configurations: quintic or trapezoidal profile.

Every joint follows the same normalised profile :math:`s(t)` from 0 to 1,

.. math::

    x(t) = x_0 + (x_1 - x_0)\,s(t), \quad v = (x_1 - x_0)\,\dot s, \quad a = (x_1 - x_0)\,\ddot s,

so the joints start and arrive together and move along the straight line of joint space
(MATLAB's ``quinticpolytraj``/``trapveltraj`` and Robotics Toolbox's ``jtraj`` do the same).
The duration :math:`T` is the shortest for which no joint exceeds its speed and acceleration
limits (:class:`~tsmc_pin.references.limits.JointLimits`), or the one given, if it is at
least that. With :math:`c_v = \max_j |\Delta_j| / \bar v_j` and
:math:`c_a = \max_j |\Delta_j| / \bar a_j`:

* **quintic** (minimum jerk), :math:`s = 10\tau^3 - 15\tau^4 + 6\tau^5`, :math:`\tau = t/T`:
  starts and stops with zero velocity *and* acceleration, and its acceleration is continuous
  and bounded (Assumption 2 of the TSMC holds). Peak :math:`\dot s = 15/(8T)`, peak
  :math:`|\ddot s| = 10/(\sqrt3\,T^2)`, hence :math:`T = \max(15 c_v / 8,
  \sqrt{10 c_a/\sqrt3})`.
* **trapezoidal** velocity: constant acceleration for :math:`T_a`, cruise, constant
  deceleration. It is the fastest profile under velocity and acceleration limits,
  :math:`T = c_v + c_a/c_v` (:math:`2\sqrt{c_a}`, a triangle, when :math:`c_a \ge c_v^2`),
  **but its acceleration jumps** at :math:`0, T_a, T - T_a, T`: :math:`\ddot x_d` is not
  continuous, which Assumption 2 of the TSMC excludes. Measured on the Panda-like arm
  (``python examples/panda_like_point_to_point.py``, the TSMC with the arm defaults at 1 kHz):
  the tracking error is about the quintic's (max \|e\| 3.0e-4 against 2.8e-4 rad on the
  nominal plant, each at its shortest duration, 1.42 and 1.72 s; 2.2e-4 rad when it takes the
  quintic's 1.72 s), because the law feeds :math:`\ddot q_d` forward; the error bends at each
  jump instead. What jumps is the
  torque: by up to 2.6 N m from one 1 ms sample to the next, against 0.024 N m for the quintic,
  a step a real motor and gearbox feel.
  With a longer duration than the shortest, :math:`T_a` is :math:`T/3` (Robotics Toolbox's
  ``lspb`` default) when the limits allow it, else the nearest value they allow.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from .._validation import as_positive
from ..errors import ParameterError
from ..models.base import DynamicsModel, FloatArray
from .base import FiniteReference, Samples
from .limits import (
    ACCELERATION_PARAMETERS,
    VELOCITY_PARAMETERS,
    JointLimits,
    limits_from_values,
)
from .registry import ParameterSpec, ReferenceSpec

Profile = Literal["quintic", "trapezoidal"]
PROFILES: tuple[Profile, ...] = ("quintic", "trapezoidal")

#: Peak of ds/dt times T for the quintic profile.
QUINTIC_PEAK_VELOCITY = 15.0 / 8.0
#: Peak of |d²s/dt²| times T² for the quintic profile.
QUINTIC_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)


def _spans(limits: JointLimits, delta: FloatArray) -> tuple[float, float]:
    """``c_v = max |Δ|/v`` [s] and ``c_a = max |Δ|/a`` [s²] over the joints."""
    distance = np.abs(delta)
    return float(np.max(distance / limits.velocity)), float(np.max(distance / limits.acceleration))


def shortest_duration(profile: Profile, limits: JointLimits, delta: FloatArray) -> float:
    """The shortest duration in [s] of a synchronised move by ``delta`` within ``limits``."""
    c_v, c_a = _spans(limits, delta)
    if c_v == 0.0:
        return 0.0
    if profile == "quintic":
        return max(QUINTIC_PEAK_VELOCITY * c_v, math.sqrt(QUINTIC_PEAK_ACCELERATION * c_a))
    if c_a >= c_v * c_v:
        return 2.0 * math.sqrt(c_a)
    return c_v + c_a / c_v


class PointToPoint(FiniteReference):
    """A synchronised move from ``start`` to ``target`` (see the module docstring).

    Args:
        start: Initial joint positions in tangent coordinates, size ``nv``.
        target: Final joint positions.
        limits: Position, velocity and acceleration limits (jerk is not used).
        profile: ``"quintic"`` (default, continuous acceleration) or ``"trapezoidal"``.
        end_time: When the move ends (its duration) in [s]; default the shortest the limits
            allow.

    Raises:
        ParameterError: If a position is outside its limits or of the wrong size, the profile
            is unknown, or ``end_time`` is shorter than the limits allow.
    """

    def __init__(
        self,
        start: Any,
        target: Any,
        limits: JointLimits,
        *,
        profile: Profile = "quintic",
        end_time: float | None = None,
    ) -> None:
        if profile not in PROFILES:
            raise ParameterError("profile", profile, " or ".join(repr(p) for p in PROFILES))
        self.limits = limits
        self.profile: Profile = profile
        self.x0 = limits.check_positions("start", start)
        self.x1 = limits.check_positions("target", target)
        if self.x0.ndim != 1 or self.x1.ndim != 1:
            raise ParameterError("start/target", (start, target), f"{limits.size} numbers each")
        self.delta = self.x1 - self.x0
        shortest = shortest_duration(profile, limits, self.delta)
        if end_time is None:
            length = shortest
        else:
            length = as_positive("end_time", end_time, unit="s")
            if length < shortest * (1.0 - 1e-12):
                raise ParameterError(
                    "end_time",
                    length,
                    f">= {shortest:.6g} s, the shortest {profile} move the joints' velocity "
                    "and acceleration limits allow",
                    hint="give a later end_time, or raise the limits (velocity_scale, ...)",
                )
        self._size = limits.size
        self._duration = length
        self.blend = self._blend_time() if profile == "trapezoidal" else 0.0

    def _blend_time(self) -> float:
        """The acceleration time T_a of the trapezoid: T/3 if the limits allow, else nearest."""
        T = self._duration
        c_v, c_a = _spans(self.limits, self.delta)
        if T == 0.0 or c_v == 0.0:
            return T / 3.0
        highest = min(T / 2.0, T - c_v)
        lowest = (T - math.sqrt(max(T * T - 4.0 * c_a, 0.0))) / 2.0
        return float(np.clip(T / 3.0, lowest, max(lowest, highest)))

    def normalised(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The profile ``s``, ``ds/dt`` [1/s] and ``d²s/dt²`` [1/s²] at ``0 <= t <= T``."""
        T = self._duration
        if T == 0.0:
            ones = np.ones_like(t)
            return ones, 0.0 * t, 0.0 * t
        if self.profile == "quintic":
            tau = t / T
            tau2 = tau * tau
            s = tau2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
            ds = tau2 * (30.0 + tau * (-60.0 + 30.0 * tau)) / T
            dds = tau * (60.0 + tau * (-180.0 + 120.0 * tau)) / (T * T)
            return s, ds, dds
        Ta = self.blend
        alpha = 1.0 / (Ta * (T - Ta))
        rising, falling = t < Ta, t > T - Ta
        s = np.where(
            rising,
            0.5 * alpha * t * t,
            np.where(falling, 1.0 - 0.5 * alpha * (T - t) ** 2, alpha * Ta * (t - 0.5 * Ta)),
        )
        ds = np.where(rising, alpha * t, np.where(falling, alpha * (T - t), alpha * Ta))
        dds = np.where(rising, alpha, np.where(falling, -alpha, 0.0))
        return s, ds, dds

    def _evaluate(self, t: FloatArray) -> Samples:
        s, ds, dds = self.normalised(t)
        return (
            self.x0 + np.outer(s, self.delta),
            np.outer(ds, self.delta),
            np.outer(dds, self.delta),
        )

    def __repr__(self) -> str:
        return f"PointToPoint({self.profile}, {self._size} joints, {self._duration:.4g} s)"


def _build(model: DynamicsModel, values: dict[str, Any]) -> PointToPoint:
    limits = limits_from_values(model, values)
    start = limits.centre() if values["start"] is None else values["start"]
    return PointToPoint(
        start, values["target"], limits, profile=values["profile"], end_time=values["end_time"]
    )


POINT_TO_POINT_SPEC = ReferenceSpec(
    "point-to-point",
    "a synchronised move from start to target, quintic (minimum jerk) or trapezoidal "
    "velocity, timed by the joints' velocity and acceleration limits",
    (
        ParameterSpec("target", "joints", "final joint positions", required=True, unit="rad or m"),
        ParameterSpec(
            "start",
            "joints",
            "initial joint positions (default the middle of the ranges)",
            unit="rad or m",
        ),
        ParameterSpec(
            "profile",
            "choice",
            "the velocity profile (trapezoidal: acceleration jumps)",
            default="quintic",
            choices=PROFILES,
        ),
        ParameterSpec(
            "end_time",
            "number",
            "when the move ends, its duration (default the shortest the limits allow)",
            low=0.0,
            unit="s",
        ),
        *VELOCITY_PARAMETERS,
        *ACCELERATION_PARAMETERS,
    ),
    _build,
)
