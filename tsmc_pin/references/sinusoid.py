"""Periodic and constant references: the paper's sinusoid, and a set point.

Both follow the contract of :mod:`tsmc_pin.references.base` and never end
(``duration = inf``); their parameters are scalars (every joint alike) or one per joint.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import as_finite
from ..errors import ParameterError
from ..models.base import FloatArray
from .base import Reference

Value = float | Sequence[float] | FloatArray


def _as_array(name: str, value: Any) -> FloatArray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ParameterError(name, value, "a number or a vector of numbers") from err
    if array.ndim > 1:
        raise ParameterError(name, value, "a number or a vector of numbers")
    if not np.all(np.isfinite(array)):
        raise ParameterError(name, value, "finite numbers")
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class Sinusoid(Reference):
    """x(t) = offset + amplitude sin(omega t + phase), per joint, with exact derivatives.

    The paper's reference (Section V) is ``Sinusoid(0.2, 2.0, 2.0)``: q_d = 0.2 + 2 sin(2t).

    Args:
        offset: Centre in [rad] (or [m]), scalar or per joint.
        amplitude: Amplitude in [rad] (or [m]), scalar or per joint.
        omega: Angular frequency in [rad/s], scalar or per joint.
        phase: Phase in [rad], scalar or per joint.

    Raises:
        ParameterError: If a value is not finite or the per-joint sizes disagree.
    """

    offset: Value = 0.0
    amplitude: Value = 1.0
    omega: Value = 1.0
    phase: Value = 0.0
    _arrays: tuple[FloatArray, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        arrays = tuple(
            _as_array(name, getattr(self, name))
            for name in ("offset", "amplitude", "omega", "phase")
        )
        try:
            np.broadcast_shapes(*(a.shape for a in arrays))
        except ValueError:
            sizes = {
                name: a.size for name, a in zip(("offset", "amplitude", "omega", "phase"), arrays)
            }
            raise ParameterError(
                "Sinusoid sizes", sizes, "scalars or vectors of one common length"
            ) from None
        _, amplitude, omega, _ = arrays
        with np.errstate(over="ignore"):  # a peak acceleration that overflows is refused
            peak = np.abs(amplitude) * omega * omega
        if not np.all(np.isfinite(peak)):
            raise ParameterError(
                "Sinusoid amplitude * omega^2",
                peak,
                "a finite peak acceleration (amplitude or omega too large)",
            )
        object.__setattr__(self, "_arrays", arrays)

    @property
    def size(self) -> int | None:
        """Number of joints, or None when every parameter is a scalar (any joint count)."""
        shape = np.broadcast_shapes(*(a.shape for a in self._arrays))
        return shape[0] if shape else None

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position, velocity and acceleration at time ``t`` in [s]."""
        offset, amplitude, omega, phase = self._arrays
        angle = omega * t + phase
        sine = np.sin(angle)
        return (
            offset + amplitude * sine,
            amplitude * omega * np.cos(angle),
            -amplitude * omega * omega * sine,
        )

    def sample(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The reference at many times: three arrays of shape ``(len(t), size or 1)``."""
        offset, amplitude, omega, phase = self._arrays
        times = np.asarray(t, dtype=np.float64)[:, None]
        angle = omega * times + phase
        sine = np.sin(angle)
        return (
            offset + amplitude * sine,
            amplitude * omega * np.cos(angle),
            -amplitude * omega * omega * sine,
        )


@dataclass(frozen=True)
class Constant(Reference):
    """A constant set point x(t) = position, with zero velocity and acceleration.

    Args:
        position: Set point in [rad] (or [m]), scalar or per joint.

    Raises:
        ParameterError: If a value is not finite.
    """

    position: Value = 0.0
    _array: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_array", _as_array("position", self.position))

    @property
    def size(self) -> int | None:
        """Number of joints, or None for a scalar set point."""
        return self._array.shape[0] if self._array.ndim else None

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        as_finite("t", t)
        zero = np.zeros_like(self._array)
        return self._array.copy(), zero, zero.copy()

    def sample(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The set point at many times: three arrays of shape ``(len(t), size or 1)``."""
        n = len(np.asarray(t))
        x = np.broadcast_to(np.atleast_1d(self._array), (n, max(self._array.size, 1))).copy()
        return x, np.zeros_like(x), np.zeros_like(x)


#: The paper's reference trajectory (Section V): q_d = 0.2 + 2 sin(2t) on every joint.
PAPER_REFERENCE = Sinusoid(offset=0.2, amplitude=2.0, omega=2.0)
