"""The compiled control laws of :mod:`tsmc_pin._jit` (imported on first use only: this
module imports numba; its functions are defined at module level so that numba's disk cache
finds them again in a new process -- functions made inside a closure were compiled anew by
every process, 0.9 s each time)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

# Each law is written once, for one joint of one sample (inlined into its loops): the
# kernel of one run and the kernel of a batch (rows of samples, each with its own gains)
# perform the same operations on every element, so they compute the same numbers.


@njit(inline="always")
def tsm_one(
    e: Any,
    de: Any,
    a_ref: Any,
    beta: Any,
    gamma: Any,
    two_minus_gamma: Any,
    inv_beta_gamma: Any,
    printed: bool,
    continuous: bool,
    k1: Any,
    k2: Any,
    rho: Any,
) -> Any:  # pragma: no cover - compiled
    ade = abs(de)
    si = e + beta * np.copysign(ade**gamma, de)
    p = ade**two_minus_gamma
    if not printed:
        p = np.copysign(p, de)
    correction = inv_beta_gamma * p
    if continuous:  # k1 s + k2 sig(s)^rho (eq. 16)
        r = k1 * si + k2 * np.copysign(abs(si) ** rho, si)
    else:  # k sign(s) (eq. 14), k in k1
        r = k1 * np.sign(si)
    return si, (a_ref - r) - correction


@njit(cache=True, nogil=True)
def tsm(
    error: Any,
    a_ref: Any,
    beta: Any,
    gamma: Any,
    two_minus_gamma: Any,
    inv_beta_gamma: Any,
    printed: bool,
    continuous: bool,
    k1: Any,
    k2: Any,
    rho: Any,
    s: Any,
    acc: Any,
) -> None:  # pragma: no cover - compiled
    n = a_ref.shape[0]
    for i in range(n):
        s[i], acc[i] = tsm_one(
            error[i], error[n + i], a_ref[i], beta[i], gamma[i], two_minus_gamma[i],
            inv_beta_gamma[i], printed, continuous, k1[i], k2[i], rho[i],
        )  # fmt: skip


@njit(cache=True, nogil=True)
def tsm_rows(
    error: Any,
    a_ref: Any,
    beta: Any,
    gamma: Any,
    two_minus_gamma: Any,
    inv_beta_gamma: Any,
    printed: bool,
    continuous: bool,
    k1: Any,
    k2: Any,
    rho: Any,
    s: Any,
    acc: Any,
) -> None:  # pragma: no cover - compiled
    rows, n = s.shape
    for b in range(rows):
        for i in range(n):
            s[b, i], acc[b, i] = tsm_one(
                error[b, i], error[b, n + i], a_ref[i], beta[b, i], gamma[b, i],
                two_minus_gamma[b, i], inv_beta_gamma[b, i], printed, continuous,
                k1[b, i], k2[b, i], rho[b, i],
            )  # fmt: skip


@njit(inline="always")
def ctc_one(e: Any, de: Any, a_ref: Any, kp: Any, kd: Any) -> Any:  # pragma: no cover
    return (a_ref - kp * e) - kd * de


@njit(cache=True, nogil=True)
def ctc(error: Any, a_ref: Any, kp: Any, kd: Any, acc: Any) -> None:  # pragma: no cover
    n = a_ref.shape[0]
    for i in range(n):
        acc[i] = ctc_one(error[i], error[n + i], a_ref[i], kp[i], kd[i])


@njit(cache=True, nogil=True)
def ctc_rows(error: Any, a_ref: Any, kp: Any, kd: Any, acc: Any) -> None:  # pragma: no cover
    rows, n = acc.shape
    for b in range(rows):
        for i in range(n):
            acc[b, i] = ctc_one(error[b, i], error[b, n + i], a_ref[i], kp[b, i], kd[b, i])


@njit(inline="always")
def paper_one(
    q: Any, v: Any, a: Any, phi: Any, features: Any, out: Any
) -> None:  # pragma: no cover
    # The closed form's tau = Phi f (see PaperModel.__init__), features written in place.
    q1, q2, q3 = q[0], q[1], q[2]
    cosines = (1.0, np.cos(q2), np.cos(q2 + q3), np.cos(q3))
    sines = (np.sin(q2), np.sin(q2 + q3), np.sin(q3))
    for t in range(4):
        for j in range(3):
            features[3 * t + j] = cosines[t] * a[j]
    for t in range(3):
        for j in range(3):
            for k in range(3):
                features[12 + 9 * t + 3 * j + k] = sines[t] * (v[j] * v[k])
    features[39] = np.cos(q1)
    features[40] = np.cos(q1 + q2)
    features[41] = np.cos(q1 + q2 + q3)
    for i in range(3):
        total = 0.0
        for m in range(42):
            total += phi[i, m] * features[m]
        out[i] = total


@njit(cache=True, nogil=True)
def paper_inverse(q: Any, v: Any, a: Any, phi: Any, features: Any) -> Any:  # pragma: no cover
    out = np.empty(3)
    paper_one(q, v, a, phi, features, out)
    return out


@njit(cache=True, nogil=True)
def paper_inverse_rows(
    q: Any, v: Any, a: Any, phi: Any, features: Any, out: Any
) -> None:  # pragma: no cover
    for b in range(q.shape[0]):
        paper_one(q[b], v[b], a[b], phi, features, out[b])


LAWS: dict[str, Any] = {
    "tsm": tsm,
    "tsm_rows": tsm_rows,
    "ctc": ctc,
    "ctc_rows": ctc_rows,
    "paper_inverse": paper_inverse,
    "paper_inverse_rows": paper_inverse_rows,
}
