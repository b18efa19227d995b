"""Input checks shared by the package: sizes, finiteness and ranges; errors name the input."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._types import FloatArray
from .errors import InvalidGainError, ParameterError


def as_vector(name: str, value: Any, size: int, *, broadcast: bool = False) -> FloatArray:
    """Return ``value`` as a finite float vector of length ``size``.

    Args:
        name: Name of the input, for the error message.
        value: A scalar (only with ``broadcast``) or a sequence of numbers.
        size: Required length.
        broadcast: Accept a scalar and repeat it ``size`` times.

    Raises:
        ParameterError: If the value is not numeric (booleans and strings are not numbers),
            is ragged, has the wrong size or is not finite.
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as err:  # ragged nested lists
        raise ParameterError(name, value, f"a vector of {size} numbers") from err
    if raw.dtype.kind not in "iuf":  # bool, str, object (dicts, mixed lists), complex, ...
        raise ParameterError(name, value, f"a vector of {size} numbers")
    array = raw.astype(np.float64)
    if array.ndim == 0 and broadcast:
        array = np.full(size, float(array))
    if array.shape != (size,):
        expected = f"a scalar or {size} numbers" if broadcast else f"{size} numbers"
        raise ParameterError(name, value, f"{expected} (got shape {array.shape})")
    if not np.all(np.isfinite(array)):
        raise ParameterError(name, value, "finite numbers")
    return array


def as_finite(name: str, value: Any) -> float:
    """Return ``value`` as a finite float.

    Raises:
        ParameterError: If the value is not a finite number (booleans and strings are not).
    """
    if isinstance(value, (bool, np.bool_, str, bytes, complex, np.complexfloating)):
        raise ParameterError(name, value, "a finite number")
    try:
        number = float(value)
    except (TypeError, ValueError) as err:
        raise ParameterError(name, value, "a finite number") from err
    if not math.isfinite(number):
        raise ParameterError(name, value, "a finite number")
    return number


def check_range(
    name: str,
    value: Any,
    size: int,
    *,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = False,
    high_inclusive: bool = False,
    gain: bool = False,
) -> FloatArray:
    """Return a per-joint vector whose entries all lie in the given interval.

    Args:
        name: Name of the parameter, for the error message.
        value: A scalar (broadcast to ``size``) or ``size`` numbers.
        size: Number of joints.
        low: Lower bound, or None for unbounded.
        high: Upper bound, or None for unbounded.
        low_inclusive: Whether ``low`` itself is allowed.
        high_inclusive: Whether ``high`` itself is allowed.
        gain: Raise :class:`InvalidGainError` instead of :class:`ParameterError`.

    Raises:
        ParameterError: If a value is outside the interval (InvalidGainError for gains).
    """
    error = InvalidGainError if gain else ParameterError
    allowed = interval(low, high, low_inclusive, high_inclusive)
    try:
        array = as_vector(name, value, size, broadcast=True)
    except ParameterError as err:
        raise error(name, value, f"{allowed}, {err.allowed}") from None
    ok = np.ones(size, dtype=bool)
    if low is not None:
        ok &= array >= low if low_inclusive else array > low
    if high is not None:
        ok &= array <= high if high_inclusive else array < high
    if not np.all(ok):
        raise error(name, value, allowed)
    return array


def interval(low: float | None, high: float | None, low_inc: bool, high_inc: bool) -> str:
    """An interval as the errors write it: ``"(1, 2)"``, ``"> 0"``, ``"<= 5"``."""
    if low is not None and high is not None:
        return f"{'[' if low_inc else '('}{low:g}, {high:g}{']' if high_inc else ')'}"
    if low is not None:
        return f"{'>=' if low_inc else '>'} {low:g}"
    if high is not None:
        return f"{'<=' if high_inc else '<'} {high:g}"
    return "any finite number"


def as_positive(name: str, value: Any, *, unit: str = "") -> float:
    """Return ``value`` as a finite float > 0 (a duration, a step, a scale).

    Args:
        name: Name of the input, for the error message.
        value: The number.
        unit: Unit shown in the allowed range (``"s"``).

    Raises:
        ParameterError: If the value is not a finite number > 0.
    """
    allowed = f"a finite number > 0{' ' + unit if unit else ''}"
    try:
        number = as_finite(name, value)
    except ParameterError:
        raise ParameterError(name, value, allowed) from None
    if number <= 0:
        raise ParameterError(name, value, allowed)
    return number


def as_int(name: str, value: Any, *, low: int | None = None) -> int:
    """Return ``value`` as an int (``True`` and ``2.0`` are refused), at least ``low``.

    Raises:
        ParameterError: If the value is not an integer or is below ``low``.
    """
    allowed = "an integer" + ("" if low is None else f" >= {low}")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ParameterError(name, value, allowed)
    if low is not None and value < low:
        raise ParameterError(name, value, allowed)
    return int(value)


def as_seed(name: str, value: Any) -> int | None:
    """Return a seed for :func:`numpy.random.default_rng`: None or an integer >= 0.

    Raises:
        ParameterError: If the seed is neither None nor a non-negative integer.
    """
    if value is None:
        return None
    try:
        return as_int(name, value, low=0)
    except ParameterError:
        raise ParameterError(name, value, "None or an integer >= 0") from None
