r"""The paper's closed-form model of the planar three-link arm, eq. (19), printed and corrected.

With :math:`c_2 = \cos q_2`, :math:`c_{23} = \cos(q_2 + q_3)`, :math:`c_3 = \cos q_3` (and
:math:`s` for the sines), the corrected model is

.. math::

    M_{11} &= a_1 + 2 b_1 c_2 + 2 b_2 c_{23} + 2 b_3 c_3, \quad
    M_{12} = a_2 + b_1 c_2 + b_2 c_{23} + 2 b_3 c_3, \quad
    M_{13} = a_3 + b_2 c_{23} + b_3 c_3, \\
    M_{22} &= a_2 + 2 b_3 c_3, \quad M_{23} = a_3 + b_3 c_3, \quad M_{33} = a_3, \\
    C_1 &= -b_1 \dot q_2 (2\dot q_1 + \dot q_2) s_2
           - b_2 (\dot q_2 + \dot q_3)(2\dot q_1 + \dot q_2 + \dot q_3) s_{23}
           - b_3 \dot q_3 (2\dot q_1 + 2\dot q_2 + \dot q_3) s_3, \\
    C_2 &= b_1 \dot q_1^2 s_2 + b_2 \dot q_1^2 s_{23}
           - b_3 \dot q_3 (2\dot q_1 + 2\dot q_2 + \dot q_3) s_3, \\
    C_3 &= b_2 \dot q_1^2 s_{23} + b_3 (\dot q_1 + \dot q_2)^2 s_3, \\
    G_1 &= k_1 \cos q_1 + k_2 \cos(q_1 + q_2) + k_3 \cos(q_1 + q_2 + q_3), \quad
    G_2 = k_2 \cos(q_1 + q_2) + k_3 \cos(q_1 + q_2 + q_3), \quad
    G_3 = k_3 \cos(q_1 + q_2 + q_3),

with :math:`a_2 = J_2 + J_3 + m_2 L_{c2}^2 + m_3 (L_2^2 + L_{c3}^2)` and the paper's other
coefficients. The ``"printed"`` variant evaluates the equations exactly as printed; where the
print is garbled (the last term of :math:`C_2`, printed "``- b2 (2q̇1 + q̇2 + q̇3) + sin(q3)``")
we read the stray "+" as a product: :math:`-b_2 (2\dot q_1 + \dot q_2 + \dot q_3) \sin q_3`.
:mod:`tsmc_pin.experiments.verification` lists every printed term that disagrees with Pinocchio.

Every entry is stored as a sum of *terms*, one per trigonometric factor, so that the
verification can point at the wrong term: :meth:`PaperModel.mass_matrix_terms`,
:meth:`PaperModel.coriolis_terms` and :meth:`PaperModel.gravity_terms`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from .. import _jit
from .._validation import as_vector
from ..errors import ModelError, ParameterError
from .base import DynamicsModel, FloatArray
from .paper_parameters import PaperParameters

Variant = Literal["corrected", "printed"]
VARIANTS: tuple[str, ...] = ("corrected", "printed")

#: Trigonometric factor of each column of the term tables, as the paper writes them.
MASS_FACTORS = ("1", "cos(q2)", "cos(q2+q3)", "cos(q3)")
CORIOLIS_FACTORS = ("sin(q2)", "sin(q2+q3)", "sin(q3)")
GRAVITY_FACTORS = ("cos(q1)", "cos(q1+q2)", "cos(q1+q2+q3)")

# d(phi_t)/dq for the angles phi = (q2, q2 + q3, q3) of the mass matrix's cosines.
_PHI_JACOBIAN = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]])
# Every angle of eq. (19) as a linear map of q: 0 (cos 0 = 1, the constant term), then the
# mass matrix's q2, q2 + q3, q3, then the gravity's q1, q1 + q2, q1 + q2 + q3.
_ANGLES = np.array(
    [[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1], [1, 0, 0], [1, 1, 0], [1, 1, 1]], dtype=np.float64
)
_MASS_ANGLES = _ANGLES[:4]
_GRAVITY_ANGLES = _ANGLES[4:]
_SINE_ANGLES = _ANGLES[1:4]
# The corrected C(q, v) v as quadratic forms: C_i = sum_t sin(phi_t) v^T (b_t Q_it) v, with
# v2 (2 v1 + v2), (2 v1 + v2 + v3)(v2 + v3), v3 (2 v1 + 2 v2 + v3), v1^2 and (v1 + v2)^2:
_Q_A = np.array([[0, 1, 0], [1, 1, 0], [0, 0, 0]], dtype=np.float64)
_Q_B = np.array([[0, 1, 1], [1, 1, 1], [1, 1, 1]], dtype=np.float64)
_Q_C = np.array([[0, 0, 1], [0, 0, 1], [1, 1, 1]], dtype=np.float64)
_Q_11 = np.diag([1.0, 0.0, 0.0])
_Q_D = np.array([[1, 1, 0], [1, 1, 0], [0, 0, 0]], dtype=np.float64)


def coefficients(params: PaperParameters, variant: Variant = "corrected") -> dict[str, float]:
    """The coefficients a1..a3, b1..b3, k1..k3 of eq. (19).

    Args:
        params: The arm's physical parameters.
        variant: ``"printed"`` uses a2 as printed (without J3), ``"corrected"`` the right one.
    """
    p = params
    a2 = p.J2 + p.m2 * p.Lc2**2 + p.m3 * (p.L2**2 + p.Lc3**2)
    if variant == "corrected":
        a2 += p.J3
    return {
        "a1": p.J1
        + p.m1 * p.Lc1**2
        + p.J2
        + p.m2 * (p.L1**2 + p.Lc2**2)
        + p.J3
        + p.m3 * (p.L1**2 + p.L2**2 + p.Lc3**2),
        "a2": a2,
        "a3": p.J3 + p.m3 * p.Lc3**2,
        "b1": p.m2 * p.L1 * p.Lc2 + p.m3 * p.L1 * p.L2,
        "b2": p.m3 * p.L1 * p.Lc3,
        "b3": p.m3 * p.L2 * p.Lc3,
        "k1": (p.m1 * p.Lc1 + p.m2 * p.L1 + p.m3 * p.L1) * p.g,
        "k2": (p.m2 * p.Lc2 + p.m3 * p.L2) * p.g,
        "k3": p.m3 * p.Lc3 * p.g,
    }


class PaperModel(DynamicsModel):
    """The closed-form dynamics of eq. (19) for the paper's planar three-link arm.

    Args:
        variant: ``"corrected"`` (agrees with Pinocchio to machine precision) or ``"printed"``
            (the equations as the paper prints them, typos included).
        params: Physical parameters; Table I by default.

    Raises:
        ParameterError: If ``variant`` is not one of :data:`VARIANTS`.
    """

    nq = 3
    nv = 3
    joint_names = ("joint1", "joint2", "joint3")
    body_names = ("link1", "link2", "link3")

    def __init__(
        self, variant: Variant = "corrected", params: PaperParameters | None = None
    ) -> None:
        if variant not in VARIANTS:
            raise ParameterError("variant", variant, " or ".join(repr(v) for v in VARIANTS))
        self.variant: Variant = variant
        self.params = params if params is not None else PaperParameters()
        c = coefficients(self.params, variant)
        self.coefficients = c
        a1, a2, a3, b1, b2, b3 = (c[k] for k in ("a1", "a2", "a3", "b1", "b2", "b3"))
        # M(q) = constant + sum_t cosine_t(q) * factor_t: the upper triangle as printed.
        upper = np.array(
            [
                [[a1, 2 * b1, 2 * b2, 2 * b3], [a2, b1, b2, 2 * b3], [a3, 0, b2, b3]],
                [[0, 0, 0, 0], [a2, 0, 0, 2 * b3], [a3, 0, 0, b3]],
                [[0, 0, 0, 0], [0, 0, 0, 0], [a3, 0, 0, 0]],
            ]
        )
        lower = np.transpose(np.triu(np.ones((3, 3)), 1)[:, :, None] * upper, (1, 0, 2))
        self._mass_table = upper + lower  # (3, 3, 4): entry (i, j), column = MASS_FACTORS
        k1, k2, k3 = c["k1"], c["k2"], c["k3"]
        printed_g2 = k1 if variant == "printed" else k2  # the paper prints k1 in G2
        self._gravity_table = np.array([[k1, k2, k3], [0.0, printed_g2, k3], [0.0, 0.0, k3]])
        # The corrected inverse dynamics as one matrix product, tau = Phi f, on the features
        # f = (cos(phi_t) a_j, sin(phi_t) v_j v_k, cos(q1), cos(q1 + q2), cos(q1 + q2 + q3)).
        quadratic = np.zeros((3, 3, 9))
        quadratic[0] = [-b1 * _Q_A.ravel(), -b2 * _Q_B.ravel(), -b3 * _Q_C.ravel()]
        quadratic[1] = [b1 * _Q_11.ravel(), b2 * _Q_11.ravel(), -b3 * _Q_C.ravel()]
        quadratic[2, 1:] = [b2 * _Q_11.ravel(), b3 * _Q_D.ravel()]
        self._phi = np.concatenate(
            [
                self._mass_table.transpose(0, 2, 1).reshape(3, 12),
                quadratic.reshape(3, 27),
                self._gravity_table,
            ],
            axis=1,
        )
        self._phi_nle = np.ascontiguousarray(self._phi[:, 12:])
        self._phi_coriolis = np.ascontiguousarray(self._phi[:, 12:39])

    # Term tables: what the verification compares, term by term.

    def mass_matrix_terms(self, q: FloatArray) -> FloatArray:
        """M(q) split by trigonometric factor: shape ``(3, 3, 4)``, columns :data:`MASS_FACTORS`."""
        factors = np.array([1.0, np.cos(q[1]), np.cos(q[1] + q[2]), np.cos(q[2])])
        return self._mass_table * factors

    def coriolis_terms(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """C(q, v) v by factor: shape ``(3, 3)``, row i = C_i, columns :data:`CORIOLIS_FACTORS`."""
        b1, b2, b3 = self.coefficients["b1"], self.coefficients["b2"], self.coefficients["b3"]
        s2, s23, s3 = np.sin(q[1]), np.sin(q[1] + q[2]), np.sin(q[2])
        v1, v2, v3 = v[0], v[1], v[2]
        if self.variant == "printed":
            return np.array(
                [
                    [
                        -b1 * v2 * (2 * v1 + v2) * s2,
                        -b2 * (2 * v1 + v2 + v3) * (v2 + v3) * s23,
                        -b3 * v3 * (2 * v1 + v2 + v3) * s3,
                    ],
                    [-b1 * v1**2 * s2, -b2 * v1**2 * s23, -b2 * (2 * v1 + v2 + v3) * s3],
                    [0.0, -b2 * v1**2 * s23, -b3 * (v1 + v2) ** 2 * s3],
                ]
            )
        return np.array(
            [
                [
                    -b1 * v2 * (2 * v1 + v2) * s2,
                    -b2 * (2 * v1 + v2 + v3) * (v2 + v3) * s23,
                    -b3 * v3 * (2 * v1 + 2 * v2 + v3) * s3,
                ],
                [b1 * v1**2 * s2, b2 * v1**2 * s23, -b3 * v3 * (2 * v1 + 2 * v2 + v3) * s3],
                [0.0, b2 * v1**2 * s23, b3 * (v1 + v2) ** 2 * s3],
            ]
        )

    def gravity_terms(self, q: FloatArray) -> FloatArray:
        """G(q) split by factor: shape ``(3, 3)``, row i = G_i, columns :data:`GRAVITY_FACTORS`."""
        factors = np.cos(np.cumsum(q))
        return self._gravity_table * factors

    # The model interface.

    # The interface methods evaluate eq. (19) with a handful of vectorized operations (a few
    # microseconds): the controller calls them at every step. The term tables above stay the
    # reference that tests and the verification compare against.

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        return self._mass_table @ np.cos(_MASS_ANGLES @ q)

    def coriolis(self, q: FloatArray, v: FloatArray) -> FloatArray:
        if self.variant == "printed":  # one printed term is not quadratic in v: use the terms
            return self.coriolis_terms(q, v).sum(axis=1)
        return self._phi_coriolis @ self._quadratic_features(q, v)

    def gravity(self, q: FloatArray) -> FloatArray:
        return self._gravity_table @ np.cos(_GRAVITY_ANGLES @ q)

    def _quadratic_features(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """sin(phi_t) v_j v_k for t = (q2, q2 + q3, q3) and all j, k: 27 values."""
        velocity = np.asarray(v, dtype=np.float64)
        return np.multiply.outer(
            np.sin(_SINE_ANGLES @ q), np.multiply.outer(velocity, velocity)
        ).ravel()

    def inverse_dynamics(self, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
        if self.variant == "printed":
            return self.mass_matrix(q) @ a + self.nonlinear_effects(q, v)
        angles = _ANGLES @ q
        cosines = np.cos(angles)
        features = np.concatenate(
            [
                np.multiply.outer(cosines[:4], a).ravel(),
                self._quadratic_features(q, v),
                cosines[4:],
            ]
        )
        return self._phi @ features

    def coriolis_matrix(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """The Christoffel matrix of the corrected M(q).

        Raises:
            ModelError: For the printed variant, whose C is printed only as the vector C(q, v) v.
        """
        if self.variant == "printed":
            raise ModelError(
                "the paper prints only the vector C(q, q̇) q̇, no matrix C",
                hint="use PaperModel('corrected') for the Christoffel matrix",
            )
        sines = np.array([np.sin(q[1]), np.sin(q[1] + q[2]), np.sin(q[2])])
        # dM/dq_i = -sum_t factor_t * sin(phi_t) * dphi_t/dq_i, shape (i, k, j).
        d_mass = -np.einsum("kjt,t,ti->ikj", self._mass_table[:, :, 1:], sines, _PHI_JACOBIAN)
        # C_kj = 1/2 sum_i (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) v_i
        return 0.5 * (
            np.einsum("ikj,i->kj", d_mass, v)
            + np.einsum("jki,i->kj", d_mass, v)
            - np.einsum("kij,i->kj", d_mass, v)
        )

    def _dynamics_kernels(self, jit: bool | None = None) -> tuple[Any, Any]:
        if self.variant == "printed":
            return self.forward_dynamics, self.inverse_dynamics
        return self.forward_dynamics, self._inverse_kernel(None, jit)

    def _inverse_rows(self, rows: int, jit: bool | None = None) -> Any:
        if self.variant == "printed":
            return None
        return self._inverse_kernel(rows, jit)

    def _inverse_kernel(self, rows: int | None, jit: bool | None) -> Any:
        """The corrected ``inverse_dynamics`` on scratch arrays owned by the closure (the same
        operations in the same order, so the same numbers; the model itself stays thread-safe
        and picklable): ``inverse(q, v, a) -> tau`` on one row (``rows`` None), or
        ``inverse(q, v, a, out)`` on ``rows`` rows of samples, each row's numbers the one-row
        kernel's (compiled with numba when ``jit`` allows, see :mod:`tsmc_pin._jit`)."""
        lead = () if rows is None else (rows,)
        phi = self._phi
        if _jit.enabled(jit):
            laws, scratch = _jit.laws(), np.empty(42)
            if rows is None:
                compiled = laws["paper_inverse"]  # type: ignore[index]

                def inverse_compiled(q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
                    return compiled(q, v, a, phi, scratch)  # type: ignore[no-any-return]

                return inverse_compiled
            compiled_rows = laws["paper_inverse_rows"]  # type: ignore[index]

            def inverse_compiled_rows(
                q: FloatArray, v: FloatArray, a: FloatArray, out: FloatArray
            ) -> None:
                compiled_rows(q, v, a, phi, scratch, out)

            return inverse_compiled_rows
        angles, features = np.empty((*lead, 7)), np.empty((*lead, 42))
        mass_part = features[..., :12].reshape((*lead, 4, 3))
        coriolis_part = features[..., 12:39].reshape((*lead, 3, 9))
        gravity_part = features[..., 39:]
        cosines, sines, velocities = (
            np.empty((*lead, 4)),
            np.empty((*lead, 3)),
            np.empty((*lead, 3, 3)),
        )
        assert np.shares_memory(mass_part, features) and np.shares_memory(coriolis_part, features)
        cosine_column, sine_column = cosines[..., None], sines[..., None]
        velocity_flat = velocities.reshape((*lead, 1, 9))
        first, angle_gravity, angle_sines = angles[..., :4], angles[..., 4:], angles[..., 1:4]
        matmul, cos, sin, multiply = np.matmul, np.cos, np.sin, np.multiply

        def inverse(q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
            matmul(_ANGLES, q, angles)
            cos(first, cosines)
            cos(angle_gravity, gravity_part)
            sin(angle_sines, sines)
            multiply(cosine_column, a, mass_part)
            multiply(v[:, None], v, velocities)
            multiply(sine_column, velocity_flat, coriolis_part)
            return matmul(phi, features)

        if rows is None:
            return inverse
        # The same operations on rows: each matrix-vector product once per row (a stacked
        # matmul), each element-wise operation on all rows at once.
        angle_column, feature_column = angles[..., None], features[..., None]

        def inverse_rows(q: FloatArray, v: FloatArray, a: FloatArray, out: FloatArray) -> None:
            matmul(_ANGLES, q[..., None], angle_column)
            cos(first, cosines)
            cos(angle_gravity, gravity_part)
            sin(angle_sines, sines)
            multiply(cosine_column, a[..., None, :], mass_part)
            multiply(v[..., :, None], v[..., None, :], velocities)
            multiply(sine_column, velocity_flat, coriolis_part)
            matmul(phi, feature_column, out[..., None])

        return inverse_rows

    def nonlinear_effects(self, q: FloatArray, v: FloatArray) -> FloatArray:
        if self.variant == "printed":
            return self.coriolis(q, v) + self.gravity(q)
        features = np.concatenate([self._quadratic_features(q, v), np.cos(_GRAVITY_ANGLES @ q)])
        return self._phi_nle @ features

    @property
    def masses(self) -> FloatArray:
        return np.array(self.params.masses)

    def with_mass_scale(
        self, scale: float | Sequence[float] | FloatArray, *, scale_inertia: bool = False
    ) -> PaperModel:
        factors = as_vector("mass_scale", scale, 3, broadcast=True)
        if np.any(factors <= 0):
            raise ParameterError("mass_scale", scale, "factors > 0")
        params = self.params.with_mass_scale(*factors)
        if scale_inertia:
            import dataclasses

            p = self.params
            params = dataclasses.replace(
                params, J1=p.J1 * factors[0], J2=p.J2 * factors[1], J3=p.J3 * factors[2]
            )
        return PaperModel(self.variant, params)

    # Kinematics in the arm's plane.

    def joint_positions(self, q: FloatArray) -> FloatArray:
        """World positions in [m] of joint 1, joint 2, joint 3 and the tip, shape ``(4, 3)``.

        The arm moves in the world x-z plane (see ``planar_3dof.urdf``): at angle sum
        ``theta`` a link of length ``L`` advances by ``(L cos theta, 0, L sin theta)``.
        """
        angles = np.cumsum(q)
        lengths = np.array(self.params.lengths)
        steps = np.stack([lengths * np.cos(angles), np.zeros(3), lengths * np.sin(angles)], 1)
        return np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])

    def __repr__(self) -> str:
        return f"PaperModel(variant={self.variant!r})"
