r"""Performance measures of a tracking run, on sampled time series.

All functions take the sample times ``t`` (shape ``(N,)``) and a series with one row per
sample (shape ``(N, n)``), and return one value per column (joint). Integrals use the
trapezoidal rule on the samples.

* IAE :math:`\int_0^T |e|\,dt` (the paper's Table II), ISE :math:`\int_0^T e^2\,dt`, RMS
  :math:`\sqrt{\mathrm{ISE}/T}`;
* the largest :math:`|e|` over the final ``window`` seconds;
* the settling time: the first time after which :math:`|e|` stays within ``tol``;
* the chattering of a torque: its total variation :math:`\sum_k |\tau_{k+1} - \tau_k|`;
* the largest :math:`|\tau|`.
"""

from __future__ import annotations

import numpy as np

from .models.base import FloatArray

#: Default settling band in [rad] (or [m]): ten times the paper's measurement noise.
SETTLING_TOLERANCE = 1e-3


def _integral(t: FloatArray, y: FloatArray) -> FloatArray:
    if len(t) < 2:
        return np.zeros(y.shape[1:])
    dt = np.diff(t)[:, None]
    return np.sum(0.5 * (y[1:] + y[:-1]) * dt, axis=0)


def iae(t: FloatArray, e: FloatArray) -> FloatArray:
    """Integrated absolute error per joint, in [rad s] (or [m s])."""
    return _integral(t, np.abs(e))


def ise(t: FloatArray, e: FloatArray) -> FloatArray:
    """Integrated squared error per joint, in [rad^2 s]."""
    return _integral(t, e * e)


def rms(t: FloatArray, e: FloatArray) -> FloatArray:
    """Root mean square (time-averaged) error per joint, in [rad]."""
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    if span <= 0:
        return np.abs(e[0]) if len(e) else np.zeros(e.shape[1:])
    return np.sqrt(ise(t, e) / span)


def max_abs_final(t: FloatArray, e: FloatArray, window: float = 1.0) -> FloatArray:
    """Largest |e| per joint over the last ``window`` seconds (the whole run if shorter)."""
    mask = t >= t[-1] - window - 1e-12
    return np.max(np.abs(e[mask]), axis=0)


def settling_time(t: FloatArray, e: FloatArray, tol: float = SETTLING_TOLERANCE) -> FloatArray:
    """Per joint, the first sample time after which |e| <= ``tol`` for the rest of the run.

    Returns ``t[0]`` for a joint that is always inside the band and NaN for one that is
    outside it at the last sample (it has not settled).
    """
    outside = np.abs(e) > tol
    result = np.full(e.shape[1], np.nan)
    for j in range(e.shape[1]):  # once per joint after the run, not in a hot path
        column = outside[:, j]
        if not column.any():
            result[j] = t[0]
        elif not column[-1]:
            last = int(np.flatnonzero(column)[-1])
            result[j] = t[last + 1]
    return result


def total_variation(tau: FloatArray) -> FloatArray:
    """Chattering measure: total variation sum |tau[k+1] - tau[k]| per joint, in [N m]."""
    if len(tau) < 2:
        return np.zeros(tau.shape[1:])
    return np.sum(np.abs(np.diff(tau, axis=0)), axis=0)


def max_abs(y: FloatArray) -> FloatArray:
    """Largest |y| per column."""
    return np.max(np.abs(y), axis=0)
