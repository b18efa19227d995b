r"""Defaults that work on any arm: a reference inside the joint limits, TSMC gains, torque
limits from the URDF and per-link mass uncertainty.

**Why one set of gains fits every arm, and why it is not the paper's.** The TSMC law (16) is a
feedback linearization: on the nominal model it cancels :math:`M`, :math:`C` and :math:`G`, and
each joint's error obeys the same decoupled law :math:`\ddot e = -r(s) -
(\beta\gamma)^{-1}\mathrm{sig}(\dot e)^{2-\gamma}` whatever the arm, its number of joints or its
masses. In continuous time, gains in joint space are therefore model-independent. A digital
controller holds its torque over a sample (the simulator's zero-order hold), and over that step
:math:`M(q)` and :math:`C\dot q + G` move on while :math:`\tau` does not: each joint sees an
acceleration error of about :math:`\tfrac{1}{2}\,\Delta t\,M^{-1}\tfrac{d}{dt}(\dots)`, largest
on light distal links of fast arms, and the steady tracking error is that error divided by the
reaching gains (measured: proportional to :math:`1/k`; with the control re-evaluated at every
integration stage instead, the paper's gains track 2 to 30 joints alike to about 1e-8 rad). With
the paper's gains (:math:`k_1 = k_2 = 35`, :math:`\beta = 3`) and a 1 ms step, the nominal error
over the last second of the default 5 s run is 8.6e-4 rad on the Panda-like arm and 1.9e-3 to
3.8e-3 rad on chains of 5 to 30 joints; with :data:`DEFAULT_GAINS` (:math:`k_1 = k_2 = 300`,
:math:`\beta = 0.5`) it is 8e-5 rad on the Panda-like arm and at most 4.6e-4 rad on every chain
from 2 to 30 joints, and the error settles (to 1e-3 rad) from a 0.1 rad offset in 0.7 s instead
of 3.3 s. Larger gains lower the error further but amplify measurement noise and, once
:math:`k\beta\gamma|\dot e|^{\gamma-1}\Delta t` approaches 1, destabilize the sampled loop (a
30-joint chain diverges at :math:`k = 3000`, :math:`\beta = 3`); :math:`\beta = 0.5` keeps that
product below 1 up to :math:`|\dot e|` of 20 rad/s. What depends on the arm is (a) the torque
the law asks for, which must stay within the motors' efforts (:func:`check_reference_torques`),
and (b) the model error it must reject. ``tests/test_defaults.py`` checks the tracking on chains
of 2 to 30 joints and on the example arms.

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
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import numpy as np

from ._validation import as_finite, as_vector, check_range
from .controllers.tsmc import TSMC_SPEC
from .errors import ModelError, ParameterError
from .models.base import DynamicsModel, FloatArray
from .references import Sinusoid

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
#: Default duration of a run on the default reference, in [s].
DEFAULT_DURATION = 5.0
#: Most sample times of the checks along a reference (limits, torques): a long run is sampled
#: more coarsely than every 10 ms rather than allocating without bound.
MAX_CHECK_SAMPLES = 100_000

#: TSMC gains for any arm at a 1 ms control step; see the module docstring for the choice.
DEFAULT_GAINS: Mapping[str, float] = MappingProxyType(TSMC_SPEC.arm_gains)
#: The gains of the paper's Section V, for comparison.
PAPER_GAINS: Mapping[str, float] = MappingProxyType(TSMC_SPEC.default_gains())

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0

JointKind = Literal["revolute", "continuous", "prismatic"]
LimitMode = Literal["refuse", "clip"]
Reference = Callable[[float], tuple[Any, Any, Any]]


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


def default_gains(model: DynamicsModel | None = None) -> dict[str, float]:
    """TSMC gains that track on any arm at a 1 ms step (see the module docstring).

    Args:
        model: The arm. The gains do not depend on it (the law is a feedback linearization);
            it is accepted so callers need not know that.

    Returns:
        ``{"beta", "gamma", "k1", "k2", "rho"}``, keyword arguments of :class:`~tsmc_pin.TSMC`.
    """
    del model
    return dict(DEFAULT_GAINS)


def torque_limits_from_urdf(model: DynamicsModel) -> FloatArray:
    """The URDF's ``effort`` limits, one per degree of freedom, in [N m] or [N].

    Raises:
        ModelError: If a joint has no (or a zero) effort limit, naming the joints.
    """
    effort = np.asarray(model.effort_limits, dtype=np.float64)
    missing = [
        name
        for name, value in zip(_dof_names(model), effort)
        if not (np.isfinite(value) and value > 0)
    ]
    if missing:
        raise ModelError(
            f"no effort limit (or a zero one) in the URDF for {', '.join(missing)}",
            hint='give each joint <limit effort="..."/>, or pass the torque limits explicitly',
        )
    return effort.copy()


_PERCENT = re.compile(r"\s*(?:\+-|±|\+/-)?\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*%\s*")


def mass_scales(
    model: DynamicsModel,
    spec: float | str | Sequence[float] | Mapping[str, float] | FloatArray,
    *,
    seed: int | None = 0,
) -> FloatArray:
    """Per-link mass factors for :meth:`~tsmc_pin.DynamicsModel.with_mass_scale`.

    Args:
        model: The arm; one factor per entry of ``model.body_names``.
        spec: One factor for every link (``1.1``); one per link (a sequence, or a string of
            comma-separated numbers ``"1.1,0.9,1.0"``); a mapping from link name to factor
            (others 1); or a percentage ``"10%"`` (also ``"+-10%"``, ``"±10%"``): independent
            factors drawn uniformly in [1 - p/100, 1 + p/100], seeded.
        seed: Seed of the random factors (a percentage only).

    Returns:
        Factors > 0, one per link.

    Raises:
        ParameterError: If the spec is malformed, of the wrong size, names an unknown link,
            gives a factor <= 0 or a percentage of 100 or more.
    """
    names = model.body_names
    n = len(names)
    if isinstance(spec, str):
        match = _PERCENT.fullmatch(spec)
        if match:
            percent = float(match.group(1))
            if not 0 <= percent < 100:
                raise ParameterError("mass uncertainty", spec, "a percentage in [0, 100)")
            rng = np.random.default_rng(seed)
            return 1.0 + rng.uniform(-percent / 100.0, percent / 100.0, n)
        try:
            values = [float(part) for part in spec.split(",")]
        except ValueError:
            raise ParameterError(
                "mass uncertainty", spec, "a factor, comma-separated factors, or a percentage"
            ) from None
        spec = values[0] if len(values) == 1 else values
    if isinstance(spec, Mapping):
        unknown = [key for key in spec if key not in names]
        if unknown:
            raise ParameterError("mass scale link", unknown, f"links of the model: {list(names)}")
        factors = np.array([float(spec.get(name, 1.0)) for name in names])
    else:
        factors = as_vector("mass scale", spec, n, broadcast=True)
    if not np.all(np.isfinite(factors)) or np.any(factors <= 0):
        raise ParameterError("mass scale", spec, "finite factors > 0")
    return factors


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
            "move its offset, or let the toolkit clip it (mode='clip', --clip-reference)",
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
        limits = np.asarray(model.effort_limits, dtype=np.float64)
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
    steps = min(max(1, math.ceil(duration / dt - 1e-9)), MAX_CHECK_SAMPLES)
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
