"""What a replay shows: :class:`Trajectory` (times, configurations, the reference), resampled
to the display rate, and the size of a replay checked before it is built."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import bounds
from ..errors import ModelError, ParameterError
from .visuals import VisualGeometry, moving_visual_count

if TYPE_CHECKING:
    import pinocchio as pin

    from ..models.base import DynamicsModel
from .._types import FloatArray

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Trajectory:
    """A recorded motion: configurations over time, and optionally the reference.

    Attributes:
        t: Sample times in [s], strictly increasing, shape ``(N,)``.
        q: Configurations, shape ``(N, nq)`` (continuous joints as ``(cos, sin)``).
        q_ref: Reference configurations, shape ``(N, nq)``, or None.
        tool: The actual path of a task-space reference's frame in the world [m], ``(N, 3)``,
            or None (the viewer then draws the end effector's path from ``q``).
        tool_ref: Its desired path, ``(N, 3)``, or None.
    """

    t: FloatArray
    q: FloatArray
    q_ref: FloatArray | None = None
    tool: FloatArray | None = None
    tool_ref: FloatArray | None = None

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64)
        q = np.array(self.q, dtype=np.float64)
        if t.ndim != 1 or t.size == 0:
            raise ParameterError("t", self.t, "a non-empty 1-D array of times [s]")
        if q.ndim != 2 or q.shape[0] != t.size:
            raise ParameterError("q", q.shape, f"an array of shape ({t.size}, nq)")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ParameterError("t", self.t, "finite, strictly increasing times [s]")
        if not np.all(np.isfinite(q)):
            row = int(np.flatnonzero(~np.all(np.isfinite(q), axis=1))[0])
            raise ParameterError(
                "q", q[row], f"finite configurations (row {row}, t = {t[row]:g} s)"
            )
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        if self.q_ref is not None:
            q_ref = np.array(self.q_ref, dtype=np.float64)
            if q_ref.shape != q.shape:
                raise ParameterError("q_ref", q_ref.shape, f"the shape of q, {q.shape}")
            if not np.all(np.isfinite(q_ref)):
                raise ParameterError("q_ref", "non-finite values", "finite configurations")
            object.__setattr__(self, "q_ref", q_ref)
        for name in ("tool", "tool_ref"):
            value = getattr(self, name)
            if value is None:
                continue
            path = np.array(value, dtype=np.float64)
            if path.shape != (t.size, 3) or not np.all(np.isfinite(path)):
                raise ParameterError(name, path.shape, f"finite positions of shape ({t.size}, 3)")
            object.__setattr__(self, name, path)

    @classmethod
    def from_result(cls, result: Any, model: DynamicsModel | None = None) -> Trajectory:
        """The trajectory of a simulation result.

        Args:
            result: A :class:`tsmc_pin.Result` (anything with ``t``, ``q`` and, optionally,
                the reference as ``q_ref``, shape ``(N, nq)``, or as ``x_ref`` in tangent
                coordinates, shape ``(N, nv)``).
            model: The model that turns ``x_ref`` into configurations (needed only when the
                result has ``x_ref`` and no ``q_ref``).
        """
        q_ref = getattr(result, "q_ref", None)
        x_ref = getattr(result, "x_ref", None)
        if q_ref is None and x_ref is not None:
            if model is None:
                raise ParameterError(
                    "model", None, "the model of the result, to place the reference"
                )
            q_ref = np.array([model.configuration(x) for x in np.asarray(x_ref, dtype=float)])
        tool, tool_ref = getattr(result, "tool", None), getattr(result, "tool_ref", None)
        if tool is None or tool_ref is None:
            tool = tool_ref = None
        return cls(np.asarray(result.t), np.asarray(result.q), q_ref, tool, tool_ref)

    @property
    def duration(self) -> float:
        """Time spanned, in [s]."""
        return float(self.t[-1] - self.t[0])

    def resample(self, model: pin.Model, fps: float, speed: float = 1.0) -> Trajectory:
        """The trajectory at ``fps`` frames per second of display time.

        Display time runs ``speed`` times faster than the recorded time. Configurations are
        interpolated on the model's Lie group (:func:`pinocchio.interpolate`), so continuous
        joints take the short way round. The first and last samples are kept.

        Args:
            model: The Pinocchio model the configurations belong to.
            fps: Frames per display second, in [1/s].
            speed: Playback speed factor (2 plays twice as fast).

        Returns:
            A trajectory whose ``t`` is the *display* time from 0, in [s].
        """
        import pinocchio as pin

        _check_rate(fps, speed)
        if self.q.shape[1] != model.nq:
            raise ModelError(f"q has {self.q.shape[1]} columns, the model has nq = {model.nq}")
        display = self.duration / speed
        count = math.floor(display * fps + 1e-9) + 1
        times = np.arange(count) / fps
        if display - times[-1] > 1e-9:
            times = np.append(times, display)
        source = self.t[0] + times * speed
        index = np.clip(np.searchsorted(self.t, source, side="right") - 1, 0, self.t.size - 1)
        upper = np.minimum(index + 1, self.t.size - 1)
        span = self.t[upper] - self.t[index]
        alpha = np.where(span > 0, (source - self.t[index]) / np.where(span > 0, span, 1), 0.0)
        alpha = np.clip(alpha, 0.0, 1.0)

        def at(q: FloatArray) -> FloatArray:
            return np.array(
                [pin.interpolate(model, q[i], q[j], a) for i, j, a in zip(index, upper, alpha)]
            )

        def path(points: FloatArray | None) -> FloatArray | None:
            if points is None:
                return None
            return points[index] + alpha[:, None] * (points[upper] - points[index])

        return Trajectory(
            times,
            at(self.q),
            None if self.q_ref is None else at(self.q_ref),
            path(self.tool),
            path(self.tool_ref),
        )


def _check_rate(fps: float, speed: float) -> None:
    if not (math.isfinite(fps) and 1 <= fps <= 240):
        raise ParameterError("fps", fps, "in [1, 240] frames per second")
    if not (math.isfinite(speed) and 1e-3 <= speed <= 1e3):
        raise ParameterError("speed", speed, "in [0.001, 1000]")


def frame_count(duration: float, fps: float, speed: float = 1.0) -> int:
    """Most frames :meth:`Trajectory.resample` makes of ``duration`` seconds.

    Raises:
        ParameterError: If ``fps``, ``speed`` or ``duration`` is out of range.
    """
    _check_rate(fps, speed)
    if not (math.isfinite(duration) and duration >= 0):
        raise ParameterError("duration", duration, "a finite time >= 0 [s]")
    return math.floor(duration / speed * fps + 1e-9) + 2


def check_replay(
    model: DynamicsModel,
    duration: float,
    *,
    fps: float = 30.0,
    speed: float = 1.0,
    visuals: VisualGeometry | None = None,
) -> Any:
    """Refuse a replay too large for the limits of :mod:`tsmc_pin.bounds`, before a run.

    :meth:`ArmScene.show_trajectory` checks every replay; the command line calls this first,
    so that ``view --fps 240 --speed 0.001`` or ``simulate --duration 5000 --html`` is refused
    before anything is simulated. The objects animated are counted in ``visuals`` when the
    caller has loaded them (:func:`~tsmc_pin.viz.visuals.load_visuals`), else in the
    description, without loading a mesh (:func:`~tsmc_pin.viz.visuals.moving_visual_count`).

    Returns:
        The :class:`~tsmc_pin.bounds.Estimate`.

    Raises:
        ParameterError: If ``fps``, ``speed`` or ``duration`` is out of range.
        ResourceLimitError: If the replay needs more memory or time than the limits allow.
    """

    frames = frame_count(duration, fps, speed)
    moving = moving_visual_count(model, visuals)
    return bounds.check(bounds.replay(frames, 2 * moving))  # the arm and its ghost
