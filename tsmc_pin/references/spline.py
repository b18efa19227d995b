"""A reference given by a piecewise polynomial in time (a scipy spline), and its derivatives.

The recorded-file and task-space references end as one of these: positions are a
:class:`scipy.interpolate.PPoly` (or anything with ``derivative()`` and a vectorised call),
velocity and acceleration its first two derivatives, so the three agree by construction.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..models.base import FloatArray
from .base import FiniteReference, Samples


class SplineReference(FiniteReference):
    """x(t) a spline over ``[0, duration]``; v and a its derivatives.

    Args:
        spline: A scipy spline of the joint positions, ``spline(t)`` of shape
            ``(len(t), nv)``, defined on ``[0, duration]``.
        duration: Where it ends, in [s].
    """

    def __init__(self, spline: Any, duration: float) -> None:
        self.spline = spline
        self._velocity = spline.derivative(1)
        self._acceleration = spline.derivative(2)
        self._duration = float(duration)
        self._size = int(np.shape(spline(0.0))[-1])

    def _evaluate(self, t: FloatArray) -> Samples:
        return (
            np.asarray(self.spline(t), dtype=np.float64).reshape(len(t), self._size),
            np.asarray(self._velocity(t), dtype=np.float64).reshape(len(t), self._size),
            np.asarray(self._acceleration(t), dtype=np.float64).reshape(len(t), self._size),
        )


def as_ppoly(spline: Any) -> Any:
    """A :class:`~scipy.interpolate.BSpline` (of any value shape) as a PPoly on its base
    interval: the Taylor coefficients at each breakpoint (what ``PPoly.from_spline`` does for
    scalar splines only)."""
    from scipy.interpolate import PPoly

    if isinstance(spline, PPoly):
        return spline
    k = spline.k
    knots = spline.t[k : len(spline.t) - k]
    breaks = np.unique(knots)
    coefficients = np.stack(
        [spline(breaks[:-1], nu=k - m) / math.factorial(k - m) for m in range(k + 1)]
    )
    return PPoly(coefficients, breaks, extrapolate=True)


def join_pieces(pieces: list[Any]) -> Any:
    """One :class:`~scipy.interpolate.PPoly` from splines on consecutive, touching intervals.

    Each piece is converted to a PPoly of the highest degree among them; breakpoints at which
    two pieces meet appear once.
    """
    from scipy.interpolate import PPoly

    polys = [as_ppoly(p) for p in pieces]
    degree = max(p.c.shape[0] for p in polys)
    coefficients, breaks = [], [polys[0].x[:1]]
    for p in polys:
        c = p.c
        if c.shape[0] < degree:
            pad = np.zeros((degree - c.shape[0], *c.shape[1:]))
            c = np.concatenate([pad, c], axis=0)
        coefficients.append(c)
        breaks.append(p.x[1:])
    return PPoly(np.concatenate(coefficients, axis=1), np.concatenate(breaks), extrapolate=True)
