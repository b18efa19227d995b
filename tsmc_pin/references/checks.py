"""Checks of a reference against an arm: its positions inside the joint limits (refused, or
clipped with a warning), and the torque perfect tracking needs against the efforts."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .._validation import as_finite, check_range
from ..errors import ParameterError
from ..models.base import DynamicsModel, FloatArray
from .sinusoid import Sinusoid

logger = logging.getLogger(__name__)

#: Most sample times of the checks along a reference (limits, torques): a long run is sampled
#: more coarsely than every 10 ms rather than allocating without bound.
MAX_CHECK_SAMPLES = 100_000


LimitMode = Literal["refuse", "clip"]
Reference = Callable[[float], tuple[Any, Any, Any]]


@dataclass(frozen=True)
class LimitViolation:
    """Where a reference leaves a joint's range.

    Attributes:
        joint: Name of the joint.
        index: Its index in the tangent space.
        lowest: Lowest position the reference reaches, in [rad] or [m].
        highest: Highest position it reaches.
        lower: The joint's lower limit.
        upper: Its upper limit.
        t: Time in [s] of the worst excursion.
    """

    joint: str
    index: int
    lowest: float
    highest: float
    lower: float
    upper: float
    t: float


def reference_limit_violations(
    model: DynamicsModel, reference: Reference, duration: float, *, dt: float = 1e-3
) -> list[LimitViolation]:
    """The joints whose reference leaves their position limits during ``[0, duration]``.

    Args:
        model: The arm.
        reference: ``ref(t) -> (x, v, a)`` in tangent coordinates.
        duration: Length of the run in [s].
        dt: Sampling step of the check in [s].

    Raises:
        ParameterError: If ``duration`` or ``dt`` is not positive, or the reference is of the
            wrong size.
    """
    t = _times(duration, dt)
    x = _sample_positions(model, reference, t)
    lower, upper = model.position_limits
    slack = 1e-12 * np.maximum(
        1.0,
        np.maximum(
            np.abs(np.where(np.isfinite(lower), lower, 0)),
            np.abs(np.where(np.isfinite(upper), upper, 0)),
        ),
    )
    lowest, highest = x.min(axis=0), x.max(axis=0)
    bad = (lowest < lower - slack) | (highest > upper + slack)
    names = _dof_names(model)
    found = []
    for i in np.flatnonzero(bad):
        excess = np.maximum(lower[i] - x[:, i], x[:, i] - upper[i])
        found.append(
            LimitViolation(
                names[i],
                int(i),
                float(lowest[i]),
                float(highest[i]),
                float(lower[i]),
                float(upper[i]),
                float(t[int(np.argmax(excess))]),
            )
        )
    return found


def check_reference_limits(
    model: DynamicsModel,
    reference: Reference,
    duration: float,
    *,
    mode: LimitMode = "refuse",
    dt: float = 1e-3,
) -> Reference:
    """Make sure a reference stays inside the joint limits: refuse it, or clip it and warn.

    Args:
        model: The arm.
        reference: ``ref(t) -> (x, v, a)`` in tangent coordinates.
        duration: Length of the run in [s].
        mode: ``"refuse"`` raises; ``"clip"`` returns a reference inside the limits and logs
            a warning naming each clipped joint. A :class:`~tsmc_pin.Sinusoid` is clipped by
            shrinking each offending joint's swing to the part of it inside the range (still a
            smooth sinusoid); any other reference is saturated (position held at the limit,
            velocity and acceleration zero while it is).
        dt: Sampling step of the check in [s].

    Returns:
        ``reference`` itself when it fits, else the clipped reference.

    Raises:
        ParameterError: In ``"refuse"`` mode, naming the first joint that leaves its range,
            how far and when; or if ``mode`` is unknown.
    """
    if mode not in ("refuse", "clip"):
        raise ParameterError("mode", mode, "'refuse' or 'clip'")
    violations = reference_limit_violations(model, reference, duration, dt=dt)
    if not violations:
        return reference
    first = violations[0]
    described = "; ".join(
        f"{v.joint} reaches [{v.lowest:.4g}, {v.highest:.4g}] outside [{v.lower:.4g}, "
        f"{v.upper:.4g}] (worst at t = {v.t:.3g} s)"
        for v in violations
    )
    if mode == "refuse":
        raise ParameterError(
            f"reference of joint {first.joint}",
            f"[{first.lowest:.6g}, {first.highest:.6g}]",
            f"positions within its limits [{first.lower:.6g}, {first.upper:.6g}]",
            hint=f"the reference leaves the joint limits: {described}. Reduce its amplitude, "
            "move its offset, or let the toolkit clip it (limits = 'clip', --limits clip)",
        )
    logger.warning("reference clipped to the joint limits: %s", described)
    lower, upper = model.position_limits
    if isinstance(reference, Sinusoid) and reference.size in (None, model.nv):
        offset, amplitude, omega, phase = (
            np.broadcast_to(np.asarray(getattr(reference, k), dtype=np.float64), (model.nv,)).copy()
            for k in ("offset", "amplitude", "omega", "phase")
        )
        for v in violations:
            i = v.index
            a = abs(amplitude[i])
            low = max(offset[i] - a, lower[i])
            high = min(offset[i] + a, upper[i])
            if high < low:  # the whole swing is outside: hold the nearest limit
                low = high = lower[i] if offset[i] < lower[i] else upper[i]
            offset[i] = (low + high) / 2.0
            amplitude[i] = np.copysign((high - low) / 2.0, amplitude[i])
        return Sinusoid(offset=offset, amplitude=amplitude, omega=omega, phase=phase)
    return _Saturated(reference, lower.copy(), upper.copy(), model.nv)


class _Saturated:
    """A reference held inside [lower, upper]: clipped position, zero rates while clipped."""

    def __init__(self, inner: Reference, lower: FloatArray, upper: FloatArray, nv: int) -> None:
        self.inner, self.lower, self.upper, self.nv = inner, lower, upper, nv

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        x, v, a = (
            np.broadcast_to(np.asarray(y, dtype=np.float64), (self.nv,)).copy()
            for y in self.inner(t)
        )
        outside = (x < self.lower) | (x > self.upper)
        x = np.clip(x, self.lower, self.upper)
        v[outside] = 0.0
        a[outside] = 0.0
        return x, v, a


@dataclass(frozen=True)
class TorqueDemand:
    """The torque a reference needs on the nominal model (inverse dynamics along it).

    Attributes:
        peak: Largest |tau| per joint over the run, in [N m] or [N].
        t_peak: Time in [s] of each joint's peak.
        limits: The limits it was compared with (inf: none).
    """

    peak: FloatArray
    t_peak: FloatArray
    limits: FloatArray

    @property
    def ratio(self) -> FloatArray:
        """peak / limit per joint (0 where there is no limit); above 1 the arm cannot follow."""
        limited = np.isfinite(self.limits) & (self.limits > 0)
        ratio = np.divide(self.peak, self.limits, out=np.zeros_like(self.peak), where=limited)
        return np.where(np.isfinite(self.limits) & ~limited, np.inf, ratio)


def reference_torque_demand(
    model: DynamicsModel,
    reference: Reference,
    duration: float,
    *,
    torque_limits: Any = None,
    dt: float = 1e-2,
) -> TorqueDemand:
    """Inverse dynamics along the reference: the torque perfect tracking needs.

    Args:
        model: The arm (the nominal model).
        reference: ``ref(t) -> (x, v, a)`` in tangent coordinates.
        duration: Length of the run in [s].
        torque_limits: Limits per joint (scalar or vector); default the URDF efforts.
        dt: Sampling step in [s].
    """
    if torque_limits is None:
        limits: FloatArray = np.asarray(model.effort_limits, dtype=np.float64)
    else:  # checked first: a limit of 0 (an arm that cannot move) is refused, not divided by
        limits = check_range("torque_limits", torque_limits, model.nv, low=0.0)
    t = _times(duration, dt)
    x, v, a = _sample(model, reference, t)
    tau = np.array(
        [model.inverse_dynamics(model.configuration(xi), vi, ai) for xi, vi, ai in zip(x, v, a)]
    )
    index = np.abs(tau).argmax(axis=0)
    peak = np.abs(tau)[index, np.arange(model.nv)]
    return TorqueDemand(peak=peak, t_peak=t[index], limits=limits)


def check_reference_torques(
    model: DynamicsModel,
    reference: Reference,
    duration: float,
    *,
    torque_limits: Any = None,
    dt: float = 1e-2,
) -> TorqueDemand:
    """Refuse a reference whose perfect tracking needs more torque than the motors have.

    Returns:
        The :class:`TorqueDemand` when it fits.

    Raises:
        ParameterError: Naming every joint whose peak torque exceeds its limit, by how much
            and when.
    """
    demand = reference_torque_demand(model, reference, duration, torque_limits=torque_limits, dt=dt)
    over = np.flatnonzero(demand.ratio > 1.0)
    if over.size:
        names = _dof_names(model)
        described = "; ".join(
            f"{names[i]} needs {demand.peak[i]:.4g} at t = {demand.t_peak[i]:.3g} s, limit "
            f"{demand.limits[i]:.4g}"
            for i in over
        )
        i = int(over[0])
        raise ParameterError(
            f"torque of joint {names[i]}",
            float(demand.peak[i]),
            f"at most its effort limit {demand.limits[i]:.6g}",
            hint=f"the reference asks for more torque than the joints have: {described}. "
            "Slow it down or reduce its amplitude, or simulate without torque limits",
        )
    return demand


# Helpers.


def _dof_names(model: DynamicsModel) -> list[str]:
    """One name per degree of freedom (joints with several DOFs get an index suffix)."""
    names = list(model.joint_names)
    if len(names) == model.nv:
        return names
    return [f"dof {i}" for i in range(model.nv)]  # pragma: no cover - multi-DOF joints


def _times(duration: Any, dt: Any) -> FloatArray:
    duration = as_finite("duration", duration)
    dt = as_finite("dt", dt)
    if duration <= 0:
        raise ParameterError("duration", duration, "> 0 [s]")
    if dt <= 0:
        raise ParameterError("dt", dt, "> 0 [s]")
    # duration / dt overflows to inf for a finite duration of 1e308 s: cap before ceil.
    steps = max(1, math.ceil(min(duration / dt, MAX_CHECK_SAMPLES + 1.0) - 1e-9))
    steps = min(steps, MAX_CHECK_SAMPLES)
    return np.linspace(0.0, duration, steps + 1)


def _sample(
    model: DynamicsModel, reference: Reference, t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    if not callable(reference):
        raise ParameterError("reference", reference, "a callable t -> (x, v, a)")
    sample = getattr(reference, "sample", None)
    if callable(sample):
        values = sample(t)
    else:
        rows = [reference(float(ti)) for ti in t]
        values = tuple(np.array([row[k] for row in rows], dtype=np.float64) for k in range(3))
    out = []
    for name, value in zip(("x", "v", "a"), values):
        array = np.asarray(value, dtype=np.float64)
        if array.ndim == 1:
            array = array[:, None]
        try:
            array = np.broadcast_to(array, (len(t), model.nv))
        except ValueError:
            raise ParameterError(
                f"reference {name}", f"shape {array.shape[1:]}", f"{model.nv} values per time"
            ) from None
        out.append(np.array(array))
    return out[0], out[1], out[2]


def _sample_positions(model: DynamicsModel, reference: Reference, t: FloatArray) -> FloatArray:
    return _sample(model, reference, t)[0]
