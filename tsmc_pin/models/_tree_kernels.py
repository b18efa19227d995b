"""The numba kernels of :mod:`tsmc_pin.models.compiled_tree` (imported on first use only:
this module imports numba; defined at module level so that numba caches them on disk)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

# Written for one sample (inlined into the loops over rows): per joint ~400 floating-point
# operations in the world frame, scratch in flat arrays (one index per access).


@njit(inline="always")
def scratch(n: int) -> Any:  # pragma: no cover - compiled
    # o_r (9), o_p (3), s, vel, bias, force, u_vec, acc (6 each), d_inv, u; inertia (36).
    return np.zeros((n, 50)), np.zeros((n, 36))


@njit(inline="always")
def trig_of(kinds: Any, q: Any, trig: Any) -> None:  # pragma: no cover - compiled
    """``trig[i] = (cos q_i, sin q_i)`` of every revolute joint."""
    for i in range(kinds.shape[0]):
        if kinds[i] == 0:
            trig[i, 0] = np.cos(q[i])
            trig[i, 1] = np.sin(q[i])


@njit(inline="always")
def trig_shifted(kinds: Any, base: Any, q: Any, dq: Any, trig: Any) -> None:  # pragma: no cover
    """``trig`` of ``q = q0 + dq`` from ``base`` = the trig of ``q0``: the angle-addition
    formulas with sin dq and cos dq from their Taylor series when |dq| <= 1e-2 (the terms left
    out are below 3e-24: an RK4 stage moves a joint by h/2 v, 5e-4 rad at 1 rad/s and 1 kHz),
    else (and for a non-finite dq) the library's cos and sin of ``q``. Two library calls per
    joint and RK4 step instead of eight: they were a fifth of the step."""
    for i in range(kinds.shape[0]):
        if kinds[i] != 0:
            continue
        d = dq[i]
        if abs(d) <= 1e-2:
            d2 = d * d
            sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)))
            cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)))
            c0, s0 = base[i, 0], base[i, 1]
            trig[i, 0] = c0 * cd - s0 * sd
            trig[i, 1] = s0 * cd + c0 * sd
        else:
            trig[i, 0] = np.cos(q[i])
            trig[i, 1] = np.sin(q[i])


@njit(inline="always")
def kinematics(
    parents: Any, kinds: Any, axes: Any, rot: Any, trans: Any, body: Any, q: Any, v: Any,
    trig: Any, w: Any, y: Any,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    """Placements, motion subspaces, velocities, velocity-product accelerations, spatial
    inertias and bias forces ``v x* (I v)`` of every body, in the world frame (spatial
    vectors as Pinocchio orders them: linear part first), from ``trig[i] = (cos q_i, sin q_i)``
    of the revolute joints (:func:`trig_of`). Row ``i`` of ``w``: o_r
    ``[0:9]``, o_p ``[9:12]``, S ``[12:18]``, v ``[18:24]``, c ``[24:30]``, the force
    ``[30:36]``; of ``y``: the 6 x 6 inertia."""
    for i in range(parents.shape[0]):
        par = parents[i]
        wi = w[i]
        ax, ay, az = axes[i, 0], axes[i, 1], axes[i, 2]
        r00, r01, r02 = rot[i, 0, 0], rot[i, 0, 1], rot[i, 0, 2]
        r10, r11, r12 = rot[i, 1, 0], rot[i, 1, 1], rot[i, 1, 2]
        r20, r21, r22 = rot[i, 2, 0], rot[i, 2, 1], rot[i, 2, 2]
        p0, p1, p2 = trans[i, 0], trans[i, 1], trans[i, 2]
        qi = q[i]
        if kinds[i] == 0:  # placement times the rotation about the axis by q (Rodrigues)
            c, sn = trig[i, 0], trig[i, 1]
            t = 1.0 - c
            j00, j01, j02 = t * ax * ax + c, t * ax * ay - sn * az, t * ax * az + sn * ay
            j10, j11, j12 = t * ax * ay + sn * az, t * ay * ay + c, t * ay * az - sn * ax
            j20, j21, j22 = t * ax * az - sn * ay, t * ay * az + sn * ax, t * az * az + c
            r00, r01, r02 = (
                r00 * j00 + r01 * j10 + r02 * j20,
                r00 * j01 + r01 * j11 + r02 * j21,
                r00 * j02 + r01 * j12 + r02 * j22,
            )
            r10, r11, r12 = (
                r10 * j00 + r11 * j10 + r12 * j20,
                r10 * j01 + r11 * j11 + r12 * j21,
                r10 * j02 + r11 * j12 + r12 * j22,
            )
            r20, r21, r22 = (
                r20 * j00 + r21 * j10 + r22 * j20,
                r20 * j01 + r21 * j11 + r22 * j21,
                r20 * j02 + r21 * j12 + r22 * j22,
            )
        else:  # the placement, then the translation along the axis by q
            p0 = p0 + (r00 * ax + r01 * ay + r02 * az) * qi
            p1 = p1 + (r10 * ax + r11 * ay + r12 * az) * qi
            p2 = p2 + (r20 * ax + r21 * ay + r22 * az) * qi
        if par >= 0:  # o_M_i = o_M_parent l_M_i
            wp = w[par]
            a00, a01, a02, a10, a11, a12, a20, a21, a22 = (
                wp[0], wp[1], wp[2], wp[3], wp[4], wp[5], wp[6], wp[7], wp[8]
            )  # fmt: skip
            p0, p1, p2 = (
                a00 * p0 + a01 * p1 + a02 * p2 + wp[9],
                a10 * p0 + a11 * p1 + a12 * p2 + wp[10],
                a20 * p0 + a21 * p1 + a22 * p2 + wp[11],
            )
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
                a00 * r00 + a01 * r10 + a02 * r20,
                a00 * r01 + a01 * r11 + a02 * r21,
                a00 * r02 + a01 * r12 + a02 * r22,
                a10 * r00 + a11 * r10 + a12 * r20,
                a10 * r01 + a11 * r11 + a12 * r21,
                a10 * r02 + a11 * r12 + a12 * r22,
                a20 * r00 + a21 * r10 + a22 * r20,
                a20 * r01 + a21 * r11 + a22 * r21,
                a20 * r02 + a21 * r12 + a22 * r22,
            )
        wi[0], wi[1], wi[2], wi[3], wi[4], wi[5], wi[6], wi[7], wi[8] = (
            r00, r01, r02, r10, r11, r12, r20, r21, r22
        )  # fmt: skip
        wi[9], wi[10], wi[11] = p0, p1, p2
        # The axis in the world frame; S = (p x w, w) for a revolute joint, (w, 0) else.
        wx = r00 * ax + r01 * ay + r02 * az
        wy = r10 * ax + r11 * ay + r12 * az
        wz = r20 * ax + r21 * ay + r22 * az
        if kinds[i] == 0:
            s0, s1, s2 = p1 * wz - p2 * wy, p2 * wx - p0 * wz, p0 * wy - p1 * wx
            s3, s4, s5 = wx, wy, wz
        else:
            s0, s1, s2 = wx, wy, wz
            s3 = s4 = s5 = 0.0
        wi[12], wi[13], wi[14], wi[15], wi[16], wi[17] = s0, s1, s2, s3, s4, s5
        # v_i = v_parent + S qd; c_i = v_parent x (S qd).
        qd = v[i]
        m0, m1, m2, m3, m4, m5 = s0 * qd, s1 * qd, s2 * qd, s3 * qd, s4 * qd, s5 * qd
        if par < 0:
            l0, l1, l2, w0, w1, w2 = m0, m1, m2, m3, m4, m5
            wi[24] = wi[25] = wi[26] = wi[27] = wi[28] = wi[29] = 0.0
        else:
            wp = w[par]
            b0, b1, b2, b3, b4, b5 = wp[18], wp[19], wp[20], wp[21], wp[22], wp[23]
            l0, l1, l2, w0, w1, w2 = b0 + m0, b1 + m1, b2 + m2, b3 + m3, b4 + m4, b5 + m5
            wi[24] = (b4 * m2 - b5 * m1) + (b1 * m5 - b2 * m4)
            wi[25] = (b5 * m0 - b3 * m2) + (b2 * m3 - b0 * m5)
            wi[26] = (b3 * m1 - b4 * m0) + (b0 * m4 - b1 * m3)
            wi[27] = b4 * m5 - b5 * m4
            wi[28] = b5 * m3 - b3 * m5
            wi[29] = b3 * m4 - b4 * m3
        wi[18], wi[19], wi[20], wi[21], wi[22], wi[23] = l0, l1, l2, w0, w1, w2
        # The body's spatial inertia about the world origin: m, h = m c, and
        # R Ic R^T + m (|c|^2 I - c c^T) (symmetric: six products of rows).
        bi = body[i]
        mass = bi[0]
        cx = r00 * bi[1] + r01 * bi[2] + r02 * bi[3] + p0
        cy = r10 * bi[1] + r11 * bi[2] + r12 * bi[3] + p1
        cz = r20 * bi[1] + r21 * bi[2] + r22 * bi[3] + p2
        # t = R Ic (rows), then (R Ic) R^T.
        t00 = r00 * bi[4] + r01 * bi[7] + r02 * bi[10]
        t01 = r00 * bi[5] + r01 * bi[8] + r02 * bi[11]
        t02 = r00 * bi[6] + r01 * bi[9] + r02 * bi[12]
        t10 = r10 * bi[4] + r11 * bi[7] + r12 * bi[10]
        t11 = r10 * bi[5] + r11 * bi[8] + r12 * bi[11]
        t12 = r10 * bi[6] + r11 * bi[9] + r12 * bi[12]
        t20 = r20 * bi[4] + r21 * bi[7] + r22 * bi[10]
        t21 = r20 * bi[5] + r21 * bi[8] + r22 * bi[11]
        t22 = r20 * bi[6] + r21 * bi[9] + r22 * bi[12]
        hx, hy, hz = mass * cx, mass * cy, mass * cz
        i00 = (t00 * r00 + t01 * r01 + t02 * r02) + (hy * cy + hz * cz)
        i11 = (t10 * r10 + t11 * r11 + t12 * r12) + (hx * cx + hz * cz)
        i22 = (t20 * r20 + t21 * r21 + t22 * r22) + (hx * cx + hy * cy)
        i01 = (t00 * r10 + t01 * r11 + t02 * r12) - hx * cy
        i02 = (t00 * r20 + t01 * r21 + t02 * r22) - hx * cz
        i12 = (t10 * r20 + t11 * r21 + t12 * r22) - hy * cz
        yi = y[i]
        yi[0], yi[1], yi[2], yi[3], yi[4], yi[5] = mass, 0.0, 0.0, 0.0, hz, -hy
        yi[6], yi[7], yi[8], yi[9], yi[10], yi[11] = 0.0, mass, 0.0, -hz, 0.0, hx
        yi[12], yi[13], yi[14], yi[15], yi[16], yi[17] = 0.0, 0.0, mass, hy, -hx, 0.0
        yi[18], yi[19], yi[20], yi[21], yi[22], yi[23] = 0.0, -hz, hy, i00, i01, i02
        yi[24], yi[25], yi[26], yi[27], yi[28], yi[29] = hz, 0.0, -hx, i01, i11, i12
        yi[30], yi[31], yi[32], yi[33], yi[34], yi[35] = -hy, hx, 0.0, i02, i12, i22
        # The bias force v x* (I v).
        f0 = mass * l0 + (hz * w1 - hy * w2)
        f1 = mass * l1 + (hx * w2 - hz * w0)
        f2 = mass * l2 + (hy * w0 - hx * w1)
        n0 = (hy * l2 - hz * l1) + (i00 * w0 + i01 * w1 + i02 * w2)
        n1 = (hz * l0 - hx * l2) + (i01 * w0 + i11 * w1 + i12 * w2)
        n2 = (hx * l1 - hy * l0) + (i02 * w0 + i12 * w1 + i22 * w2)
        wi[30] = w1 * f2 - w2 * f1
        wi[31] = w2 * f0 - w0 * f2
        wi[32] = w0 * f1 - w1 * f0
        wi[33] = (w1 * n2 - w2 * n1) + (l1 * f2 - l2 * f1)
        wi[34] = (w2 * n0 - w0 * n2) + (l2 * f0 - l0 * f2)
        wi[35] = (w0 * n1 - w1 * n0) + (l0 * f1 - l1 * f0)


@njit(inline="always")
def aba_one(
    parents: Any, kinds: Any, axes: Any, rot: Any, trans: Any, gravity: Any, body: Any,
    armature: Any, q: Any, v: Any, trig: Any, tau: Any, out: Any, offset: int, w: Any, y: Any,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    """ABA of one sample: ``out[offset + i] = qdd_i``. Row ``i`` of ``w`` also holds
    U = I^A S ``[36:42]``, the acceleration ``[42:48]``, 1/D ``[48]`` and u ``[49]``."""
    n = parents.shape[0]
    kinematics(parents, kinds, axes, rot, trans, body, q, v, trig, w, y)
    for i in range(n - 1, -1, -1):
        wi, yi = w[i], y[i]
        s0, s1, s2, s3, s4, s5 = wi[12], wi[13], wi[14], wi[15], wi[16], wi[17]
        d = armature[i]
        sp = 0.0
        for a in range(6):
            r = 6 * a
            ua = (
                yi[r] * s0 + yi[r + 1] * s1 + yi[r + 2] * s2 + yi[r + 3] * s3
                + yi[r + 4] * s4 + yi[r + 5] * s5
            )  # fmt: skip
            wi[36 + a] = ua
            d += wi[12 + a] * ua
            sp += wi[12 + a] * wi[30 + a]
        di = 1.0 / d
        wi[48] = di
        u = tau[i] - sp
        wi[49] = u
        par = parents[i]
        if par >= 0:
            # I^a = I^A - U U^T / D; p^a = p^A + I^a c + U u / D, added to the parent's.
            wp, yp = w[par], y[par]
            c0, c1, c2, c3, c4, c5 = wi[24], wi[25], wi[26], wi[27], wi[28], wi[29]
            ud = u * di
            for a in range(6):
                ua = wi[36 + a] * di
                r = 6 * a
                for b in range(6):
                    yi[r + b] -= ua * wi[36 + b]
                    yp[r + b] += yi[r + b]
                wp[30 + a] += (wi[30 + a] + wi[36 + a] * ud) + (
                    yi[r] * c0 + yi[r + 1] * c1 + yi[r + 2] * c2 + yi[r + 3] * c3
                    + yi[r + 4] * c4 + yi[r + 5] * c5
                )  # fmt: skip
    for i in range(n):
        wi = w[i]
        par = parents[i]
        if par < 0:
            a0, a1, a2 = wi[24] - gravity[0], wi[25] - gravity[1], wi[26] - gravity[2]
            a3, a4, a5 = wi[27], wi[28], wi[29]
        else:
            wp = w[par]
            a0, a1, a2 = wp[42] + wi[24], wp[43] + wi[25], wp[44] + wi[26]
            a3, a4, a5 = wp[45] + wi[27], wp[46] + wi[28], wp[47] + wi[29]
        ua = (
            wi[36] * a0 + wi[37] * a1 + wi[38] * a2 + wi[39] * a3 + wi[40] * a4
            + wi[41] * a5
        )  # fmt: skip
        qdd = wi[48] * (wi[49] - ua)
        out[offset + i] = qdd
        wi[42], wi[43], wi[44] = a0 + wi[12] * qdd, a1 + wi[13] * qdd, a2 + wi[14] * qdd
        wi[45], wi[46], wi[47] = a3 + wi[15] * qdd, a4 + wi[16] * qdd, a5 + wi[17] * qdd


@njit(inline="always")
def rnea_one(
    parents: Any, kinds: Any, axes: Any, rot: Any, trans: Any, gravity: Any, body: Any,
    armature: Any, q: Any, v: Any, trig: Any, a_in: Any, out: Any, w: Any, y: Any,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    n = parents.shape[0]
    kinematics(parents, kinds, axes, rot, trans, body, q, v, trig, w, y)
    for i in range(n):  # a_i = a_parent + S qdd + c_i; f_i = I_i a_i + v_i x* I_i v_i
        wi, yi = w[i], y[i]
        par = parents[i]
        qdd = a_in[i]
        for k in range(6):
            if par < 0:
                base = -gravity[k] if k < 3 else 0.0
            else:
                base = w[par, 42 + k]
            wi[42 + k] = (base + wi[12 + k] * qdd) + wi[24 + k]
        for k in range(6):
            r = 6 * k
            wi[30 + k] += (
                yi[r] * wi[42] + yi[r + 1] * wi[43] + yi[r + 2] * wi[44]
                + yi[r + 3] * wi[45] + yi[r + 4] * wi[46] + yi[r + 5] * wi[47]
            )  # fmt: skip
    for i in range(n - 1, -1, -1):
        wi = w[i]
        t = armature[i] * a_in[i]
        for k in range(6):
            t += wi[12 + k] * wi[30 + k]
        out[i] = t
        par = parents[i]
        if par >= 0:
            for k in range(6):
                w[par, 30 + k] += wi[30 + k]


@njit(cache=True, nogil=True, error_model="numpy")
def forward(
    parents: Any, kinds: Any, axes: Any, rot: Any, trans: Any, gravity: Any, bodies: Any,
    armature: Any, plant: Any, q: Any, v: Any, tau: Any, out: Any,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    n = parents.shape[0]
    w, y = scratch(n)
    trig = np.zeros((n, 2))
    for b in range(q.shape[0]):
        p = plant[b]
        trig_of(kinds, q[b], trig)
        aba_one(
            parents, kinds, axes, rot, trans, gravity, bodies[p], armature[p],
            q[b], v[b], trig, tau[b], out[b], 0, w, y,
        )  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def inverse(
    parents: Any, kinds: Any, axes: Any, rot: Any, trans: Any, gravity: Any, bodies: Any,
    armature: Any, plant: Any, q: Any, v: Any, a: Any, out: Any,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    n = parents.shape[0]
    w, y = scratch(n)
    trig = np.zeros((n, 2))
    for b in range(q.shape[0]):
        p = plant[b]
        trig_of(kinds, q[b], trig)
        rnea_one(
            parents, kinds, axes, rot, trans, gravity, bodies[p], armature[p],
            q[b], v[b], trig, a[b], out[b], w, y,
        )  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def rk4(
    parents: Any, kinds: Any, axes: Any, rot: Any, trans: Any, gravity: Any, bodies: Any,
    armature: Any, plant: Any, x: Any, u1: Any, u2: Any, u4: Any, h: float,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    # The lean loop's RK4: stage states x + (h/2) k1, x + (h/2) k2, x + h k3, then
    # x + (h/6) k1 + (h/3) k2 + (h/3) k3 + (h/6) k4 (its weights, summed in order).
    n = parents.shape[0]
    w, y = scratch(n)
    xs = np.empty(2 * n)
    k = np.empty((4, 2 * n))
    dq = np.empty(n)
    base = np.zeros((n, 2))
    trig = np.zeros((n, 2))
    half, sixth = 0.5 * h, h / 6.0
    third = 2.0 * sixth
    for b in range(x.shape[0]):
        p = plant[b]
        xb = x[b]
        for i in range(2 * n):
            xs[i] = xb[i]
        trig_of(kinds, xs, base)
        for stage in range(4):
            u = u1[b] if stage == 0 else (u2[b] if stage < 3 else u4[b])
            ks = k[stage]
            for i in range(n):
                ks[i] = xs[n + i]
            aba_one(
                parents, kinds, axes, rot, trans, gravity, bodies[p], armature[p],
                xs[:n], xs[n:], base if stage == 0 else trig, u, ks, n, w, y,
            )  # fmt: skip
            if stage < 3:
                factor = h if stage == 2 else half
                for i in range(2 * n):
                    xs[i] = xb[i] + factor * ks[i]
                for i in range(n):
                    dq[i] = factor * ks[i]
                trig_shifted(kinds, base, xs, dq, trig)
        for i in range(2 * n):
            xb[i] = xb[i] + sixth * k[0, i] + third * k[1, i] + third * k[2, i] + sixth * k[3, i]


@njit(cache=True, nogil=True, error_model="numpy")
def euler(
    parents: Any, kinds: Any, axes: Any, rot: Any, trans: Any, gravity: Any, bodies: Any,
    armature: Any, plant: Any, x: Any, u: Any, h: float,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    n = parents.shape[0]
    w, y = scratch(n)
    a = np.empty(n)
    trig = np.zeros((n, 2))
    for b in range(x.shape[0]):
        p = plant[b]
        xb = x[b]
        trig_of(kinds, xb, trig)
        aba_one(
            parents, kinds, axes, rot, trans, gravity, bodies[p], armature[p],
            xb[:n], xb[n:], trig, u[b], a, 0, w, y,
        )  # fmt: skip
        for i in range(n):
            v_next = xb[n + i] + h * a[i]
            xb[i] = xb[i] + h * v_next
            xb[n + i] = v_next


KERNELS: dict[str, Any] = {"forward": forward, "inverse": inverse, "rk4": rk4, "euler": euler}
