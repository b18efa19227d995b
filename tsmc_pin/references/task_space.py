r"""Task-space references: a tool frame moved through Cartesian targets, by inverse kinematics.

**The tool path.** The frame (default :meth:`PinocchioModel.end_effector_frame`, the URDF's
tool frame) starts where the start configuration puts it and visits each target in turn.
Between two poses its position moves on the straight line and its orientation by slerp
(rotation about one fixed axis), both by the same quintic profile :math:`s(t)` (rest to rest:
a straight path with corners must stop at them for its velocity to be continuous; Robotics
Toolbox's ``ctraj`` and MATLAB's ``transformtraj`` do the same):

.. math::

    p(t) = p_i + s(t)\,(p_{i+1} - p_i), \qquad
    R(t) = R_i \exp\!\big(s(t) \log(R_i^\top R_{i+1})\big).

A segment lasts long enough for its peak linear speed ``linear_speed`` and angular speed
``angular_speed`` (peak :math:`\dot s = 15/(8T)`), then longer where a joint would exceed its
velocity or acceleration limit (:class:`~tsmc_pin.references.limits.JointLimits`): the
segment's time axis is stretched by :math:`\lambda = \max(1, |\dot q|/\bar v,
\sqrt{|\ddot q|/\bar a})`, which leaves the path unchanged.

**The joint reference.** The pose is solved by inverse kinematics on a grid of ``ik_step``
seconds of each segment, every solution warm-started from the previous one, to
:data:`POSITION_TOLERANCE` and :data:`ORIENTATION_TOLERANCE`; a quintic spline through the
solutions with zero velocity and acceleration at the segment's ends is the joint reference, so
q, v and a agree and the acceleration is continuous. With ``ik_step = 0.01`` the spline stays
within 1e-6 m of the straight line between the grid points on the Panda-like arm (measured in
``tests/test_references_task_space.py``). Targets may come with an orientation
(``orientations``, roll-pitch-yaw in [rad], URDF convention); without, the orientation of the
start is held (``orientation = "hold"``) or left free (``"free"``: position-only IK, the
redundancy resolved by the least joint motion).

**Why pink, not Pinocchio's own CLIK.** Measured on this machine
(``python benchmarks/reference_libraries.py``) on the Panda-like arm, 200 random reachable
poses solved from the middle of the joint ranges: pink (``pin-pink`` 4.4, Apache-2.0, with the
``daqp`` QP solver), as this module drives it, converges on 185 in 8.4 ms each; damped least
squares (CLIK on Pinocchio's ``computeFrameJacobian`` and ``log6``, joints clamped to their
limits) on 127 with the full Gauss-Newton step, 170 with half of it, in 7 ms. Along a path,
each sample warm-started from the previous one, pink takes 1.2 ms a sample, CLIK 0.2 ms; both
converge in two iterations. Pink is chosen for what matters off-line: it treats the joint
limits as constraints of its QP (CLIK can only clamp, and stalls at a limit), it is the
Pinocchio ecosystem's maintained IK library, and it has room for more tasks (posture, several
frames, collision barriers) without new code here. Of the QP backends that install from PyPI
here (``daqp``, ``proxsuite``, ``quadprog``, ``osqp``, ``clarabel``), ``daqp`` (MIT, no
dependency) is used: ``quadprog`` is GPL, and ``proxqp`` with its default tolerances left 10
of 200 solutions slightly outside the joint limits in a first comparison.

**Refusals.** A target that the frame cannot reach (from the previous target's solution nor
from :data:`RESTARTS` seeded random configurations) raises :class:`~tsmc_pin.errors.
UnreachableTarget` naming the target and the distance the IK could not close; so does a
straight line that leaves the workspace on its way, naming where. A path that would need a
joint :data:`MAX_SLOWDOWN` times faster than its limit (near a singularity) is refused too.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .. import metrics
from .._validation import as_positive
from ..errors import ParameterError, UnreachableTarget
from ..models.base import DynamicsModel, FloatArray
from .base import Saturated
from .limits import (
    ACCELERATION_PARAMETERS,
    VELOCITY_PARAMETERS,
    JointLimits,
    limits_from_values,
)
from .point_to_point import QUINTIC_PEAK_VELOCITY
from .registry import ParameterSpec, ReferenceSpec
from .spline import SplineReference, join_pieces

logger = logging.getLogger(__name__)

#: Position error in [m] at which the IK of a pose has converged.
POSITION_TOLERANCE = 1e-7
#: Orientation error in [rad] at which it has converged.
ORIENTATION_TOLERANCE = 1e-6
#: Largest number of IK iterations for one pose.
MAX_ITERATIONS = 200
#: Seeded random starting configurations tried for a target the warm start cannot reach.
RESTARTS = 8
#: Largest stretch of a segment's time to keep its joints within their limits.
MAX_SLOWDOWN = 20.0
#: Shortest segment in [s] (a target that coincides with the previous one holds this long).
MIN_SEGMENT_TIME = 0.1
#: Largest number of IK samples a reference may need (duration / ik_step).
MAX_IK_SAMPLES = 200_000
#: Default time step in [s] between the IK samples of a line.
DEFAULT_IK_STEP = 0.01
#: Levenberg-Marquardt damping of pink's frame task (scaled by the squared error, so it acts
#: only far from a target): with 1e-6 the best attempt at an unreachable target stops 1.9 m
#: short of [1.5, 0, 0.5] on the Panda-like arm, with 1 it stops 0.569 m short, against
#: 0.566 m for the nearest of 1e5 random configurations; convergence is unchanged.
LM_DAMPING = 1.0
#: The QP solver pink uses.
QP_SOLVER = "daqp"

Orientation = Literal["hold", "free"]


@dataclass(frozen=True, eq=False)
class CartesianSegment:
    """One rest-to-rest straight-line segment of the tool path.

    Attributes:
        t0: Start time in [s].
        duration: Length in [s].
        p0: Start position [m], ``(3,)``.
        p1: End position.
        R0: Start orientation, ``(3, 3)``.
        axis_angle: ``log(R0^T R1)``, the rotation vector from start to end in [rad].
    """

    t0: float
    duration: float
    p0: FloatArray
    p1: FloatArray
    R0: FloatArray
    axis_angle: FloatArray

    def at(self, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Positions ``(len(s), 3)`` and rotations ``(len(s), 3, 3)`` at path parameters s."""
        import pinocchio as pin

        positions = self.p0 + np.outer(s, self.p1 - self.p0)
        rotations = np.array([self.R0 @ pin.exp3(si * self.axis_angle) for si in s])
        return positions, rotations.reshape(len(s), 3, 3)


def _quintic(tau: FloatArray) -> FloatArray:
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))


class TaskSpaceReference(SplineReference):
    """A joint reference that moves a frame along straight lines through Cartesian targets.

    See the module docstring for the path, the timing and the IK.

    Args:
        model: The arm (a :class:`~tsmc_pin.PinocchioModel`).
        positions: Target positions of the frame in the world, ``(m, 3)`` in [m].
        orientations: Target orientations as roll-pitch-yaw in [rad], ``(m, 3)``; default
            none (see ``orientation``).
        orientation: Without ``orientations``: ``"hold"`` the start's orientation or leave it
            ``"free"``.
        frame: Name of the frame; default the model's end-effector frame.
        start: Start configuration in tangent coordinates; default the middle of the ranges.
        limits: Joint limits; default :meth:`JointLimits.from_model`.
        linear_speed: Peak speed of the frame along each line, in [m/s].
        angular_speed: Peak angular speed of the frame, in [rad/s].
        ik_step: Spacing in [s] of the IK solutions the spline goes through.
        seed: Seed of the random restarts.

    Raises:
        ParameterError: If the model has no such frame or is not a Pinocchio model, a value
            is out of range or of the wrong size.
        UnreachableTarget: If a target, or a point on the way to it, cannot be reached.
    """

    def __init__(
        self,
        model: DynamicsModel,
        positions: Any,
        *,
        orientations: Any = None,
        orientation: Orientation = "hold",
        frame: str | None = None,
        start: Any = None,
        limits: JointLimits | None = None,
        linear_speed: float = 0.1,
        angular_speed: float = 0.5,
        ik_step: float = DEFAULT_IK_STEP,
        seed: int = 0,
    ) -> None:
        import pinocchio as pin

        inner = getattr(model, "model", None)
        if not isinstance(inner, pin.Model):
            raise ParameterError(
                "model", type(model).__name__, "a PinocchioModel (task space needs its frames)"
            )
        self.frame = model.end_effector_frame() if frame is None else str(frame)  # type: ignore[attr-defined]
        if not inner.existFrame(self.frame):
            names = [f.name for f in inner.frames]
            shown = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
            raise ParameterError("frame", self.frame, f"a frame of the model: {shown}")
        if orientation not in ("hold", "free"):
            raise ParameterError("orientation", orientation, "'hold' or 'free'")
        self.limits = JointLimits.from_model(model) if limits is None else limits
        points = _points("positions", positions, 3)
        rotations = None
        if orientations is not None:
            rpy = _points("orientations", orientations, 3)
            if len(rpy) != len(points):
                raise ParameterError(
                    "orientations", orientations, f"one per position ({len(points)})"
                )
            rotations = np.array([pin.rpy.rpyToMatrix(*row) for row in rpy])
        self.free = orientations is None and orientation == "free"
        self.linear_speed = as_positive("linear_speed", linear_speed, unit="m/s")
        self.angular_speed = as_positive("angular_speed", angular_speed, unit="rad/s")
        self.ik_step = as_positive("ik_step", ik_step, unit="s")
        x_start = self.limits.check_positions(
            "start", self.limits.centre() if start is None else start
        )
        if x_start.ndim != 1:
            raise ParameterError("start", start, f"{model.nv} joint positions")

        solver = _IK(model, self.frame, self.free, seed)  # not kept: the reference pickles
        q = model.configuration(x_start)
        pose0 = solver.pose(q)
        poses = [(pose0[0], pose0[1])]
        for i, p in enumerate(points):
            poses.append((p, poses[-1][1] if rotations is None else rotations[i]))

        pieces, segments = [], []
        t0, x = 0.0, x_start
        for i in range(len(points)):
            (p0, R0), (p1, R1) = poses[i], poses[i + 1]
            solver.check_reachable(q, p1, R1, target=i)
            rotation = pin.log3(R0.T @ R1)
            linear = QUINTIC_PEAK_VELOCITY * float(np.linalg.norm(p1 - p0)) / self.linear_speed
            angular = (
                0.0
                if self.free
                else QUINTIC_PEAK_VELOCITY * float(np.linalg.norm(rotation)) / self.angular_speed
            )
            length = max(linear, angular, MIN_SEGMENT_TIME)
            samples = max(2.0, length / self.ik_step)  # inf for a speed of 5e-324
            if not samples * (len(points) - i) <= MAX_IK_SAMPLES:
                # Name what makes the line long: a tiny speed, else the IK step.
                name, value = ("ik_step", self.ik_step)
                if length > MAX_IK_SAMPLES * DEFAULT_IK_STEP:
                    name = "linear_speed" if linear >= angular else "angular_speed"
                    value = getattr(self, name)
                raise ParameterError(
                    name,
                    value,
                    f"at most {MAX_IK_SAMPLES} IK samples in all (line {i} would last "
                    f"{length:.3g} s, sampled every {self.ik_step:g} s)",
                )
            count = max(2, math.ceil(samples))
            segment = CartesianSegment(t0, length, p0, p1, R0, rotation)
            s = _quintic(np.linspace(0.0, 1.0, count + 1))
            targets_p, targets_R = segment.at(s)
            xs, q = solver.follow(q, x, targets_p, targets_R, target=i, s=s)
            piece, stretch = _segment_spline(xs, t0, length, self.limits, self.frame, i)
            if stretch > 1.0:
                logger.info(
                    "task-space segment %d slowed down %.3g times for the joint limits", i, stretch
                )
                length *= stretch
                segment = CartesianSegment(t0, length, p0, p1, R0, rotation)
            pieces.append(piece)
            segments.append(segment)
            t0 += length
            x = xs[-1]
        self.segments = tuple(segments)
        self.targets = points
        self.orientations = None if rotations is None else rotations
        super().__init__(join_pieces(pieces), t0)

    def tool_path(self, t: Any) -> tuple[FloatArray, FloatArray]:
        """The desired pose of the frame: positions ``(len(t), 3)`` in [m], rotations
        ``(len(t), 3, 3)``; held before 0 and after :attr:`duration`."""
        times = np.clip(np.atleast_1d(np.asarray(t, dtype=np.float64)), 0.0, self._duration)
        positions = np.empty((len(times), 3))
        rotations = np.empty((len(times), 3, 3))
        starts = np.array([segment.t0 for segment in self.segments])
        index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(starts) - 1)
        for k, segment in enumerate(self.segments):
            rows = index == k
            if np.any(rows):
                tau = np.clip((times[rows] - segment.t0) / segment.duration, 0.0, 1.0)
                positions[rows], rotations[rows] = segment.at(_quintic(tau))
        return positions, rotations

    def __repr__(self) -> str:
        return (
            f"TaskSpaceReference({self.frame!r}, {len(self.targets)} targets, "
            f"{self._duration:.4g} s)"
        )


def _points(name: str, value: Any, width: int) -> FloatArray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ParameterError(name, value, f"a list of points of {width} numbers") from err
    if array.ndim == 1 and array.size == width:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != width or len(array) == 0:
        raise ParameterError(name, value, f"a list of points of {width} numbers")
    if not np.all(np.isfinite(array)):
        raise ParameterError(name, value, "finite numbers")
    return array


def _segment_spline(
    xs: FloatArray, t0: float, length: float, limits: JointLimits, frame: str, index: int
) -> tuple[Any, float]:
    """The quintic spline of one segment's IK solutions, stretched to respect the limits."""
    from scipy.interpolate import make_interp_spline

    s_grid = np.linspace(0.0, 1.0, len(xs))
    ends = ([(1, np.zeros(xs.shape[1])), (2, np.zeros(xs.shape[1]))],) * 2
    unit = make_interp_spline(s_grid, xs, k=5, bc_type=ends)  # on [0, 1]: time / length
    fine = np.linspace(0.0, 1.0, 20 * len(xs) + 1)
    speed = np.max(np.abs(unit.derivative(1)(fine)), axis=0) / length
    acceleration = np.max(np.abs(unit.derivative(2)(fine)), axis=0) / length**2
    stretch = float(
        max(
            1.0,
            np.max(speed / limits.velocity),
            math.sqrt(float(np.max(acceleration / limits.acceleration))),
        )
    )
    if stretch > MAX_SLOWDOWN:
        joint = int(
            np.argmax(np.maximum(speed / limits.velocity, acceleration / limits.acceleration))
        )
        raise ParameterError(
            f"line to target {index} of frame {frame!r}",
            f"joint {limits.names[joint]} at {stretch:.3g} times its limits",
            f"a path every joint follows within {MAX_SLOWDOWN:g} times its velocity and "
            "acceleration limits",
            hint="the straight line passes near a singularity or needs joint flips: move "
            "the targets, add one in between, or lower linear_speed/angular_speed",
        )
    total = length * stretch
    spline = make_interp_spline(t0 + total * s_grid, xs, k=5, bc_type=ends)
    return spline, stretch


class _IK:
    """Pink's IK on one frame of one model (its own Data), with the configuration limits."""

    def __init__(self, model: Any, frame: str, free: bool, seed: int) -> None:
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit
        from pink.tasks import FrameTask

        self.dynamics = model
        self.model = model.model
        self.data = self.model.createData()
        self.frame_id = self.model.getFrameId(frame)
        self.frame = frame
        self.free = free
        self.task = FrameTask(
            frame, position_cost=1.0, orientation_cost=0.0 if free else 1.0, lm_damping=LM_DAMPING
        )
        try:
            self.limits = [ConfigurationLimit(self.model)]
        except pink.exceptions.PinkError:  # pragma: no cover - no bounded joint at all
            self.limits = []
        self.rng = np.random.default_rng(seed)
        self._pink = pink
        self._pin = pin

    def pose(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, q)
        placement = self.data.oMf[self.frame_id]
        return placement.translation.copy(), placement.rotation.copy()

    def errors(self, q: FloatArray, p: FloatArray, R: FloatArray) -> tuple[float, float]:
        """Position error [m] and orientation error [rad] (0 when orientation is free)."""
        position, rotation = self.pose(q)
        distance = float(np.linalg.norm(position - p))
        angle = 0.0 if self.free else float(np.linalg.norm(self._pin.log3(R.T @ rotation)))
        return distance, angle

    def solve(self, q: FloatArray, p: FloatArray, R: FloatArray) -> tuple[FloatArray, float, float]:
        """Iterate pink from ``q`` towards the pose; returns q and the remaining errors."""
        pink, pin = self._pink, self._pin
        self.task.set_target(pin.SE3(R, p))
        configuration = pink.Configuration(self.model, self.data, q, copy_data=False)
        for _ in range(MAX_ITERATIONS):
            distance, angle = self.errors(configuration.q, p, R)
            if distance <= POSITION_TOLERANCE and angle <= ORIENTATION_TOLERANCE:
                return configuration.q.copy(), distance, angle
            configuration.update()
            velocity = pink.solve_ik(
                configuration,
                [self.task],
                1.0,
                solver=QP_SOLVER,
                damping=1e-9,
                limits=self.limits,
                safety_break=False,
            )
            configuration.integrate_inplace(velocity, 1.0)
        distance, angle = self.errors(configuration.q, p, R)
        return configuration.q.copy(), distance, angle

    def _random_configuration(self) -> FloatArray:
        lower = np.where(
            np.isfinite(self.model.lowerPositionLimit), self.model.lowerPositionLimit, -np.pi
        )
        upper = np.where(
            np.isfinite(self.model.upperPositionLimit), self.model.upperPositionLimit, np.pi
        )
        lower = np.maximum(lower, -1e3)
        upper = np.minimum(upper, 1e3)
        q = self.rng.uniform(lower, upper)
        return self._pin.normalize(self.model, q)

    def check_reachable(self, q: FloatArray, p: FloatArray, R: FloatArray, target: int) -> None:
        """Refuse a target pose that no start (``q``, then seeded random ones) reaches."""
        best = None
        for attempt in range(RESTARTS + 1):
            seed_q = q if attempt == 0 else self._random_configuration()
            _, distance, angle = self.solve(seed_q, p, R)
            if distance <= POSITION_TOLERANCE and angle <= ORIENTATION_TOLERANCE:
                return
            if best is None or (distance, angle) < best:
                best = (distance, angle)
        assert best is not None
        raise UnreachableTarget(
            self.frame,
            p,
            best[0],
            None if self.free else best[1],
            where=f"target {target}",
            hint=f"no IK from the previous pose nor from {RESTARTS} random configurations "
            "within the joint limits reaches it: move it closer to the arm's base",
        )

    def follow(
        self,
        q: FloatArray,
        x: FloatArray,
        positions: FloatArray,
        rotations: FloatArray,
        *,
        target: int,
        s: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """IK along sampled poses, each from the previous solution; tangent coordinates."""
        xs = np.empty((len(positions), len(x)))
        xs[0] = x
        for k in range(1, len(positions)):
            q_next, distance, angle = self.solve(q, positions[k], rotations[k])
            if distance > POSITION_TOLERANCE or angle > ORIENTATION_TOLERANCE:
                raise UnreachableTarget(
                    self.frame,
                    positions[k],
                    distance,
                    None if self.free else angle,
                    where=f"the point {100 * s[k]:.0f} % along the line to target {target}",
                    hint="the line leaves the workspace or runs into a joint limit: add a "
                    "target in between, or move the targets",
                )
            xs[k] = xs[k - 1] + self.dynamics.difference(q, q_next)
            q = q_next
        return xs, q


def _build(model: DynamicsModel, values: dict[str, Any]) -> TaskSpaceReference:
    return TaskSpaceReference(
        model,
        values["positions"],
        orientations=values["orientations"],
        orientation=values["orientation"],
        frame=values["frame"],
        start=values["start"],
        limits=limits_from_values(model, values),
        linear_speed=values["linear_speed"],
        angular_speed=values["angular_speed"],
        ik_step=values["ik_step"],
        seed=values["ik_seed"],
    )


TASK_SPACE_SPEC = ReferenceSpec(
    "task-space",
    "a frame (default the tool) moved on straight lines through Cartesian targets, with "
    "slerped orientation, turned into joint positions by inverse kinematics (pink)",
    (
        ParameterSpec(
            "positions",
            "points",
            "target positions of the frame in the world, in order",
            required=True,
            width=3,
            unit="m",
        ),
        ParameterSpec(
            "orientations",
            "points",
            "target orientations, roll pitch yaw, one per position",
            width=3,
            unit="rad",
        ),
        ParameterSpec(
            "orientation",
            "choice",
            "without orientations: hold the start's, or leave it free",
            default="hold",
            choices=("hold", "free"),
        ),
        ParameterSpec("frame", "string", "the frame to move (default the URDF's tool frame)"),
        ParameterSpec(
            "start",
            "joints",
            "initial joint positions (default the middle of the ranges)",
            unit="rad or m",
        ),
        ParameterSpec(
            "linear_speed",
            "number",
            "peak speed of the frame along each line",
            default=0.1,
            low=0.0,
            unit="m/s",
        ),
        ParameterSpec(
            "angular_speed",
            "number",
            "peak angular speed of the frame",
            default=0.5,
            low=0.0,
            unit="rad/s",
        ),
        ParameterSpec(
            "ik_step",
            "number",
            "time between the IK solutions the spline goes through",
            default=0.01,
            low=0.0,
            high=1.0,
            high_inclusive=True,
            unit="s",
        ),
        ParameterSpec(
            "ik_seed",
            "integer",
            "seed of the IK's random restarts",
            default=0,
            low=0,
            low_inclusive=True,
        ),
        *VELOCITY_PARAMETERS,
        *ACCELERATION_PARAMETERS,
    ),
    _build,
)


# The task-space error of a run.


def frame_path(model: Any, q: Any, frame: str | None = None) -> tuple[FloatArray, FloatArray]:
    """World positions ``(N, 3)`` in [m] and rotations ``(N, 3, 3)`` of a frame along
    configurations ``q`` of shape ``(N, nq)`` (a result's ``q`` or ``q_ref``).

    Raises:
        ParameterError: If the model is not a Pinocchio model or has no such frame.
    """
    import pinocchio as pin

    inner = getattr(model, "model", None)
    if not isinstance(inner, pin.Model):
        raise ParameterError("model", type(model).__name__, "a PinocchioModel")
    name = model.end_effector_frame() if frame is None else frame
    if not inner.existFrame(name):
        raise ParameterError("frame", name, "a frame of the model")
    index = inner.getFrameId(name)
    data = inner.createData()
    rows = np.atleast_2d(np.asarray(q, dtype=np.float64))
    positions = np.empty((len(rows), 3))
    rotations = np.empty((len(rows), 3, 3))
    for k, row in enumerate(rows):  # after the run, not in the simulation loop
        pin.forwardKinematics(inner, data, row)
        placement = pin.updateFramePlacement(inner, data, index)
        positions[k] = placement.translation
        rotations[k] = placement.rotation
    return positions, rotations


@dataclass(frozen=True, eq=False)
class TaskSpaceError:
    """How far a frame was from where the reference wanted it, sample by sample.

    Attributes:
        frame: The frame.
        t: Sample times in [s], ``(N,)``.
        position: Distance between the desired and the actual position in [m], ``(N,)``.
        orientation: Angle of the rotation from the desired to the actual orientation in
            [rad], ``(N,)``.
        desired: Desired positions ``(N, 3)`` in [m] (the tool path to draw).
        actual: Actual positions ``(N, 3)``.
    """

    frame: str
    t: FloatArray
    position: FloatArray
    orientation: FloatArray
    desired: FloatArray
    actual: FloatArray

    def summary(self) -> dict[str, float]:
        """Largest and RMS position [m] and orientation [rad] errors."""

        return {
            "position_max": float(np.max(self.position)),
            "position_rms": float(metrics.rms(self.t, self.position[:, None])[0]),
            "orientation_max": float(np.max(self.orientation)),
            "orientation_rms": float(metrics.rms(self.t, self.orientation[:, None])[0]),
        }


def task_space_error(
    result: Any, model: Any, frame: str | None = None, reference: Any = None
) -> TaskSpaceError:
    """The position and orientation error of a frame over a :class:`~tsmc_pin.Result`.

    Args:
        result: The run.
        model: The arm it ran on (a :class:`~tsmc_pin.PinocchioModel`).
        frame: The frame; default that of a task-space ``reference``, else the model's end
            effector.
        reference: The run's reference: a :class:`TaskSpaceReference` gives the desired pose
            itself (its straight lines); otherwise it is the frame at the reference
            configurations ``result.q_ref``.

    Raises:
        ParameterError: If the model is not a Pinocchio model or has no such frame.
    """
    import pinocchio as pin

    if frame is None and isinstance(reference, TaskSpaceReference):
        frame = reference.frame
    name = model.end_effector_frame() if frame is None else frame
    actual, rotations = frame_path(model, result.q, name)
    if isinstance(reference, TaskSpaceReference) and reference.frame == name:
        desired, wanted = reference.tool_path(result.t)
    else:
        desired, wanted = frame_path(model, result.q_ref, name)
    angles = np.array([np.linalg.norm(pin.log3(a.T @ b)) for a, b in zip(wanted, rotations)])
    free = isinstance(reference, TaskSpaceReference) and reference.free
    return TaskSpaceError(
        frame=name,
        t=np.asarray(result.t, dtype=np.float64),
        position=np.linalg.norm(actual - desired, axis=1),
        orientation=np.full(len(angles), np.nan) if free else angles,
        desired=desired,
        actual=actual,
    )


def task_space_reference(reference: Any) -> TaskSpaceReference | None:
    """The task-space reference a run's reference was made from (also through the clipping
    of ``limits = "clip"``), or None for a joint-space one."""
    while isinstance(reference, Saturated):
        reference = reference.inner
    return reference if isinstance(reference, TaskSpaceReference) else None


def with_task_space(result: Any, model: Any, reference: Any) -> Any:
    """``result`` (a :class:`~tsmc_pin.Result`) with the tool arrays of a task-space
    reference: ``tool`` and ``tool_ref`` (the frame's actual and desired positions) and
    ``tool_error`` (its position and orientation errors), and ``metadata["task_space"]``; the
    result unchanged for a joint-space reference or a model without frames.

    The simulator calls it on every result it makes, complete or partial.
    """
    task = task_space_reference(reference)
    if task is None or not hasattr(getattr(model, "model", None), "existFrame"):
        return result
    error = task_space_error(result, model, reference=task)
    metadata = {
        **result.metadata,
        "task_space": {"frame": error.frame, "orientation": "free" if task.free else "tracked"},
    }
    return dataclasses.replace(
        result,
        tool=error.actual,
        tool_ref=error.desired,
        tool_error=np.column_stack([error.position, error.orientation]),
        metadata=metadata,
    )
