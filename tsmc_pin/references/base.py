r"""The reference contract: ``ref(t) -> (x, v, a)`` in tangent coordinates, and ``sample``.

A reference is the desired motion of the joints, :math:`x_d(t)`, with its first two time
derivatives :math:`\dot x_d(t)` and :math:`\ddot x_d(t)`. Every reference of the toolkit
implements the same contract:

* ``ref(t) -> (x, v, a)``: the position in tangent coordinates (a vector of size ``nv``,
  [rad] for revolute and continuous joints, unwrapped, [m] for prismatic ones; see
  :mod:`tsmc_pin.controllers.base`), the velocity :math:`v = \dot x` and the acceleration
  :math:`a = \ddot x` at the time ``t`` in [s]. A reference may return scalars for "every
  joint alike" (:class:`~tsmc_pin.Sinusoid` with scalar parameters does).
* ``sample(t) -> (x, v, a)``: the same at many times at once, each an array of shape
  ``(len(t), size)`` (``size`` 1 for the scalar references). The simulator evaluates the whole
  reference through it before its first step, so it must depend on ``t`` only, be
  deterministic, and agree with ``ref(t)`` row by row.
* The three agree: :math:`v` is the derivative of :math:`x` and :math:`a` that of :math:`v`
  (``tests/test_references_*.py`` check every kind against central finite differences).
* ``duration``: the time in [s] at which the motion ends, ``math.inf`` for a periodic one.
  A reference of finite duration starts at ``t = 0``, holds its initial position before it
  and its final position after ``duration``, with zero velocity and acceleration.
* ``size``: the number of joints, or None for a scalar reference that fits any arm.

The controllers need :math:`\ddot x_d` continuous and bounded (the paper's Assumption 2): the
quintic point-to-point profile, the jerk-limited waypoints, the task-space references and the
splines of recorded files are; the trapezoidal velocity profile is not (its acceleration
jumps, see :mod:`tsmc_pin.references.point_to_point`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..models.base import FloatArray

Samples = tuple[FloatArray, FloatArray, FloatArray]


def as_times(t: Any) -> FloatArray:
    """``t`` as a one-dimensional array of finite times in [s].

    Raises:
        ParameterError: If a time is not a finite number.
    """
    try:
        times = np.atleast_1d(np.asarray(t, dtype=np.float64))
    except (TypeError, ValueError) as err:
        raise ParameterError("t", t, "finite times in [s]") from err
    if times.ndim != 1 or not np.all(np.isfinite(times)):
        raise ParameterError("t", t, "a vector of finite times in [s]")
    return times


class Reference(ABC):
    """A desired joint motion: see the module docstring for the contract."""

    @property
    @abstractmethod
    def size(self) -> int | None:
        """Number of joints, or None when the reference fits any joint count."""

    @property
    def duration(self) -> float:
        """Time in [s] at which the motion ends (``math.inf`` for one that never ends)."""
        return math.inf

    @abstractmethod
    def sample(self, t: FloatArray) -> Samples:
        """Position, velocity and acceleration at the times ``t``, each ``(len(t), size)``."""

    def __call__(self, t: float) -> Samples:
        """Position, velocity and acceleration at the time ``t`` in [s]."""
        x, v, a = self.sample(np.array([float(t)]))
        return x[0], v[0], a[0]


class FiniteReference(Reference):
    """A motion over ``[0, duration]``, held before and after it.

    Subclasses set :attr:`_size` and :attr:`_duration` and implement :meth:`_evaluate` for
    times inside ``[0, duration]``; :meth:`sample` clamps the times and zeroes the velocity and
    acceleration outside, so every kind holds its ends the same way.
    """

    _size: int
    _duration: float

    @property
    def size(self) -> int:
        return self._size

    @property
    def duration(self) -> float:
        return self._duration

    @abstractmethod
    def _evaluate(self, t: FloatArray) -> Samples:
        """``(x, v, a)`` at times ``0 <= t <= duration``, each ``(len(t), size)``."""

    def sample(self, t: FloatArray) -> Samples:
        times = as_times(t)
        x, v, a = self._evaluate(np.clip(times, 0.0, self._duration))
        outside = (times < 0.0) | (times > self._duration)
        if np.any(outside):
            v = np.array(v, copy=True)
            a = np.array(a, copy=True)
            v[outside] = 0.0
            a[outside] = 0.0
        return x, v, a

    @property
    def start(self) -> FloatArray:
        """Position at ``t = 0``, in tangent coordinates."""
        return self.sample(np.array([0.0]))[0][0]

    @property
    def end(self) -> FloatArray:
        """Position held after :attr:`duration`, in tangent coordinates."""
        return self.sample(np.array([self._duration]))[0][0]

    def clipped(self, lower: FloatArray, upper: FloatArray) -> Saturated:
        """This reference held inside ``[lower, upper]`` (see :class:`Saturated`)."""
        return Saturated(self, lower, upper)


class Saturated(FiniteReference):
    """A reference held inside ``[lower, upper]``: clipped positions, zero rates while clipped.

    What :func:`~tsmc_pin.references.checks.check_reference_limits` returns in ``"clip"`` mode, with
    :meth:`sample` and :attr:`duration` kept. Clipping makes the velocity jump to zero where
    the position reaches the limit: a clipped reference no longer meets Assumption 2 there,
    which is why ``"refuse"`` is the default.

    Args:
        inner: The reference to clip.
        lower: Lower position limits, one per joint.
        upper: Upper position limits.
    """

    def __init__(self, inner: FiniteReference, lower: FloatArray, upper: FloatArray) -> None:
        self.inner = inner
        self.lower = np.asarray(lower, dtype=np.float64).copy()
        self.upper = np.asarray(upper, dtype=np.float64).copy()
        self._size = inner.size
        self._duration = inner.duration

    def _evaluate(self, t: FloatArray) -> Samples:
        x, v, a = (np.array(y, dtype=np.float64) for y in self.inner.sample(t))
        outside = (x < self.lower) | (x > self.upper)
        v[outside] = 0.0
        a[outside] = 0.0
        return np.clip(x, self.lower, self.upper), v, a
