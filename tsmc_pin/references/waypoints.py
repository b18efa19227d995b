r"""A jerk-limited motion through joint waypoints, timed by Ruckig.

The trajectory passes *exactly through* every waypoint (to the last digits) and keeps every
joint within its velocity, acceleration and jerk limits
(:class:`~tsmc_pin.references.limits.JointLimits`); its acceleration is continuous and
piecewise linear, its jerk bounded: Assumption 2 of the TSMC holds. Between two waypoints it
is one time-optimal, time-synchronised Ruckig segment (all joints arrive together), from the
state at one waypoint to the state at the next. The state at an inner waypoint is zero
acceleration and, with ``stop=True``, zero velocity; by default a blending velocity: per
joint, the harmonic mean of the average speeds of the two segments beside it when the joint
keeps its direction there (the monotone choice of Fritsch and Carlson), zero where it turns,
bounded by the speed limit and by the speed from which the joint can stop within the shorter
segment. The segments' average speeds come from a first, stop-at-every-waypoint pass.

**Why Ruckig, not TOPP-RA.** Both are MIT-licensed, on PyPI with wheels for Python 3.10 to
3.12. Measured on this machine (``python benchmarks/reference_libraries.py``) on the Panda-like
arm, 7 joints, 20 random waypoints inside half of each joint range, half the URDF speed:

=========================  ================  ================  ==========================
                           Ruckig, blend     Ruckig, stop      TOPP-RA ConstAccel / Spline
=========================  ================  ================  ==========================
computation                7.2 ms            3.2 ms            179 ms / 133 ms
duration                   37.8 s            38.5 s            34.1 s / 34.1 s
max \|v\| / limit          1.0000            1.0000            1.0016 / 1.0037
max \|a\| / limit          1.0000            1.0000            1.0074 / 1.122
largest a jump in 1 ms     0.026 rad/s²      0.026 rad/s²      2.32 / 0.076 rad/s²
=========================  ================  ================  ==========================

Ruckig passes through the waypoints to 1e-15 rad, TOPP-RA's spline through them too. TOPP-RA
is 10 % faster because it is time-optimal along a fixed spline and has no jerk limit; that is
also why its acceleration is bang-bang with jumps (ConstAccel), the discontinuous
:math:`\ddot q_d` that Assumption 2 excludes, and why it keeps the limits at its grid points
only (0.2 to 12 % over between them). Ruckig keeps all three limits exactly, everywhere, 20 to
50 times faster, needs no other package (TOPP-RA needs scipy and matplotlib), and is actively
maintained (commits in 2026, against TOPP-RA's last in 2024 in its repository).
One caveat: in the community version of
Ruckig, trajectories through *intermediate waypoints in one call* are computed by a remote
cloud service (``intermediate_positions``); this module never uses that: it chains
state-to-state segments, which the community version computes locally.
"""

from __future__ import annotations

import itertools
import logging
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..models.base import DynamicsModel, FloatArray
from .base import FiniteReference, Samples
from .limits import (
    ACCELERATION_PARAMETERS,
    JERK_PARAMETERS,
    VELOCITY_PARAMETERS,
    JointLimits,
    limits_from_values,
)
from .registry import ParameterSpec, ReferenceSpec

logger = logging.getLogger(__name__)

#: Largest number of waypoints (each is one Ruckig segment, a few µs to compute).
MAX_WAYPOINTS = 10_000


def _segment(
    limits: JointLimits,
    x0: FloatArray,
    v0: FloatArray,
    x1: FloatArray,
    v1: FloatArray,
) -> Any:
    """One time-synchronised Ruckig trajectory from ``(x0, v0, 0)`` to ``(x1, v1, 0)``."""
    import ruckig

    n = limits.size
    generator = ruckig.Ruckig(n)
    problem = ruckig.InputParameter(n)
    problem.current_position = x0
    problem.current_velocity = v0
    problem.current_acceleration = np.zeros(n)
    problem.target_position = x1
    problem.target_velocity = v1
    problem.target_acceleration = np.zeros(n)
    problem.max_velocity = limits.velocity
    problem.max_acceleration = limits.acceleration
    problem.max_jerk = limits.jerk
    trajectory = ruckig.Trajectory(n)
    try:
        status = generator.calculate(problem, trajectory)
    except (RuntimeError, ruckig.RuckigError) as err:
        # Its message ends with the whole input (" input: inp.current_position = ..."):
        # the reason is what comes before.
        reason = str(err).split(" input:", 1)[0].strip()
        raise ParameterError(
            "waypoints", x1, f"a state Ruckig can reach ({reason}; check the limits)"
        ) from None
    except ValueError:
        # A status the Python enum does not know: -101, the trajectory would last longer
        # than Ruckig computes (its ErrorTrajectoryDuration), with limits far too small.
        raise ParameterError(
            "waypoints",
            x1,
            "a state Ruckig can reach within its longest trajectory (the velocity, "
            "acceleration or jerk limits are too small)",
        ) from None
    if status not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise ParameterError("waypoints", x1, f"a state Ruckig can reach (it returned {status})")
    return trajectory


def blend_velocities(points: FloatArray, durations: FloatArray, limits: JointLimits) -> FloatArray:
    """Velocities at the waypoints: zero at the ends, monotone blends between (module docs).

    Args:
        points: The waypoints, ``(m, nv)``.
        durations: A duration in [s] for each of the ``m - 1`` segments (> 0, or 0 where two
            waypoints coincide).
        limits: The joint limits.
    """
    velocities = np.zeros_like(points)
    steps = np.diff(points, axis=0)
    safe = np.where(durations > 0, durations, np.inf)[:, None]
    speeds = steps / safe
    before, after = speeds[:-1], speeds[1:]
    same = (np.sign(before) == np.sign(after)) & (before != 0)
    total = np.where(same, before + after, 1.0)
    blend = np.where(same, 2.0 * before * after / total, 0.0)
    shorter = np.minimum(np.abs(steps[:-1]), np.abs(steps[1:]))
    stoppable = np.sqrt(2.0 * limits.acceleration * shorter)
    bound = np.minimum(limits.velocity, stoppable)
    velocities[1:-1] = np.clip(blend, -bound, bound)
    return velocities


class Waypoints(FiniteReference):
    """A jerk-limited trajectory through joint waypoints (see the module docstring).

    Args:
        points: The waypoints in tangent coordinates, ``(m, nv)`` with ``m >= 2``; the first
            is where the motion starts.
        limits: Position, velocity, acceleration and jerk limits.
        stop: Stop (zero velocity) at every waypoint instead of blending through it.

    Attributes:
        times: The time in [s] at which each waypoint is reached.
        velocities: The velocity at each waypoint.

    Raises:
        ParameterError: If there are fewer than 2 or more than :data:`MAX_WAYPOINTS` points, a
            point is outside the joint limits or of the wrong size, or a blend between two
            waypoints would leave a joint's range (naming the joint and the segment; the
            hint suggests ``stop=True``).
    """

    def __init__(self, points: Any, limits: JointLimits, *, stop: bool = False) -> None:
        array = limits.check_positions("waypoints", points)
        if array.ndim != 2 or not 2 <= len(array) <= MAX_WAYPOINTS:
            raise ParameterError(
                "waypoints",
                points,
                f"between 2 and {MAX_WAYPOINTS} points of {limits.size} joint positions",
            )
        self.points = array
        self.limits = limits
        self.stop = bool(stop)
        n = limits.size
        zero = np.zeros(n)
        rest = [_segment(limits, a, zero, b, zero) for a, b in itertools.pairwise(array)]
        if self.stop:
            self.velocities = np.zeros_like(array)
            segments = rest
        else:
            durations = np.array([segment.duration for segment in rest])
            self.velocities = blend_velocities(array, durations, limits)
            segments = [
                _segment(limits, array[i], self.velocities[i], array[i + 1], self.velocities[i + 1])
                for i in range(len(array) - 1)
            ]
        self.times = np.concatenate([[0.0], np.cumsum([s.duration for s in segments])])
        self._size = n
        self._duration = float(self.times[-1])
        self._check_extrema(segments)
        self._pieces = [_pieces(segments, self.times, d) for d in range(n)]

    def _check_extrema(self, segments: list[Any]) -> None:
        for i, segment in enumerate(segments):
            for d, extrema in enumerate(segment.position_extrema):
                low, high = self.limits.lower[d], self.limits.upper[d]
                if extrema.min < low - 1e-12 or extrema.max > high + 1e-12:
                    raise ParameterError(
                        f"waypoints of joint {self.limits.names[d]}",
                        [float(extrema.min), float(extrema.max)],
                        f"positions within its limits [{low:.6g}, {high:.6g}]",
                        hint=f"the blend between waypoints {i} and {i + 1} overshoots the "
                        "joint's range: move the waypoints away from the limit, or stop at "
                        "each waypoint (stop = true)",
                    )

    def _evaluate(self, t: FloatArray) -> Samples:
        x = np.empty((len(t), self._size))
        v = np.empty_like(x)
        a = np.empty_like(x)
        for d, (starts, p, vel, acc, jerk) in enumerate(self._pieces):
            index = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)
            tau = t - starts[index]
            j = jerk[index]
            a0 = acc[index]
            v0 = vel[index]
            x[:, d] = p[index] + tau * (v0 + tau * (a0 / 2.0 + tau * j / 6.0))
            v[:, d] = v0 + tau * (a0 + tau * j / 2.0)
            a[:, d] = a0 + tau * j
        return x, v, a

    def __repr__(self) -> str:
        how = "stopping at each" if self.stop else "blending"
        return (
            f"Waypoints({len(self.points)} points, {self._size} joints, {how}, "
            f"{self._duration:.4g} s)"
        )


def _pieces(
    segments: list[Any], starts: FloatArray, dof: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The constant-jerk pieces of one joint: start times, and p, v, a, j at each start.

    Each Ruckig segment holds seven phases of constant jerk per joint (``profile.t`` their
    durations, ``profile.p/v/a`` the state at each phase's start, ``profile.j`` the jerk); a
    piece of zero jerk from the final state follows each segment.
    """
    times, p, v, a, j = [], [], [], [], []
    for segment, t0 in zip(segments, starts):
        (profile,) = segment.profiles  # one section: no intermediate waypoint inside
        phase = profile[dof]
        if phase.brake.duration > 0 or phase.accel.duration > 0:  # pragma: no cover
            raise RuntimeError("unexpected Ruckig brake profile from a state within limits")
        ends = np.cumsum(phase.t)
        offsets = np.concatenate([[0.0], ends[:-1]])
        times.extend(t0 + np.minimum(offsets, segment.duration))
        p.extend(phase.p[:7])
        v.extend(phase.v[:7])
        a.extend(phase.a[:7])
        j.extend(phase.j)
        # The final state, held with zero jerk until the next segment starts (a joint whose
        # profile ends before the synchronised duration; and after the last segment).
        times.append(t0 + min(float(ends[-1]), segment.duration))
        p.append(phase.p[7])
        v.append(phase.v[7])
        a.append(phase.a[7])
        j.append(0.0)
    arrays = tuple(np.array(values, dtype=np.float64) for values in (times, p, v, a, j))
    return arrays  # type: ignore[return-value]


def _build(model: DynamicsModel, values: dict[str, Any]) -> Waypoints:
    return Waypoints(values["points"], limits_from_values(model, values), stop=values["stop"])


WAYPOINTS_SPEC = ReferenceSpec(
    "waypoints",
    "a jerk-limited trajectory (Ruckig) exactly through joint waypoints, the first its start, "
    "within the joints' velocity, acceleration and jerk limits",
    (
        ParameterSpec(
            "points",
            "points",
            "the joint waypoints, the first where the motion starts",
            required=True,
            min_points=2,
            unit="rad or m",
        ),
        ParameterSpec(
            "stop",
            "boolean",
            "stop at every waypoint instead of blending through it",
            default=False,
        ),
        *VELOCITY_PARAMETERS,
        *ACCELERATION_PARAMETERS,
        *JERK_PARAMETERS,
    ),
    _build,
)
