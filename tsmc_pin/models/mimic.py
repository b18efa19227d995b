r"""Models with mimic joints: the coupling to the same tree without them, and forward dynamics.

A mimic joint follows its master, ``q_m = k q_master + c``: it is no degree of freedom, and
the model's configuration ``q`` (size ``nq``) and velocity ``v`` (size ``nv``) hold the
masters only. The same tree with every mimic joint a joint of its own (the *full* model,
``nq_f``, ``nv_f``) is reached by a constant linear map,

.. math::

    q_f = Q q + c, \qquad v_f = S v, \qquad \dot v_f = S \dot v,

so by d'Alembert (the constraint forces do no work along ``S``) the model's dynamics are the
full model's projected on ``S``:

.. math::

    M(q) = S^T M_f(q_f) S, \qquad C(q, v) = S^T C_f(q_f, v_f) S, \qquad
    G(q) = S^T G_f(q_f), \qquad \tau = S^T \tau_f.

Pinocchio (3+) computes ``M`` (CRBA) and ``C v + G`` (RNEA) of a mimic model directly; its
ABA, Cholesky, ``computeMinverse`` and RNEA derivatives refuse mimic joints, and its
``computeCoriolisMatrix`` gives a matrix whose product with ``v`` is not ``C v``. So the
forward dynamics are CRBA + RNEA + a LAPACK Cholesky solve (:func:`crba_forward_dynamics`),
and the Coriolis matrix and ``Ṁ`` come from the full model through :class:`MimicCoupling`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .._types import FloatArray
from ..errors import ModelError

#: Pinocchio's short name of a mimic joint model.
MIMIC = "JointModelMimic"

#: LAPACK's Cholesky factorization and solve (scipy's), imported on the first call: importing
#: scipy.linalg costs about half a second, which ``import tsmc_pin`` must not pay.
_potrf: Any = None
_potrs: Any = None


def _load_lapack() -> None:
    global _potrf, _potrs
    from scipy.linalg import lapack

    _potrf, _potrs = lapack.dpotrf, lapack.dpotrs


def has_mimic(model: pin.Model) -> bool:
    """True if the model has a mimic joint."""
    return any(joint.shortname() == MIMIC for joint in model.joints)


def crba_forward_dynamics(
    model: pin.Model, data: pin.Data, q: FloatArray, v: FloatArray, tau: FloatArray
) -> FloatArray:
    """Joint acceleration ``M⁻¹ (τ - C v - G)``: CRBA, RNEA and a Cholesky solve.

    The forward dynamics of models ABA refuses (mimic joints). M is symmetric positive
    definite (:meth:`~tsmc_pin.PinocchioModel.check_mass_matrix`); where its factorization
    fails the result is NaN, which the simulator reports as divergence.
    """
    if _potrf is None:
        _load_lapack()
    mass = pin.crba(model, data, q)
    bias = pin.nonLinearEffects(model, data, q, v)
    factor, info = _potrf(mass, lower=False, clean=False)
    if info != 0:
        return np.full(model.nv, np.nan)
    accel, _ = _potrs(factor, np.subtract(tau, bias), lower=False)
    return accel


@dataclass(frozen=True, eq=False)
class MimicCoupling:
    """The map from a model with mimic joints to the same tree without them (module docstring).

    Attributes:
        full: The full model: the same joints, each mimic joint a joint of its own.
        positions: ``Q``, shape ``(full.nq, nq)``.
        offsets: ``c``, shape ``(full.nq,)``.
        velocities: ``S``, shape ``(full.nv, nv)``.
    """

    full: pin.Model
    positions: FloatArray
    offsets: FloatArray
    velocities: FloatArray

    @classmethod
    def between(cls, model: pin.Model, full: pin.Model) -> MimicCoupling:
        """The coupling of ``model`` (with mimic joints) to ``full`` (the same tree without).

        Raises:
            ModelError: If the two are not the same tree, joint for joint.
        """
        if tuple(model.names) != tuple(full.names):
            raise ModelError(
                "the model with mimic joints and the one without have different joints",
                hint="build both from the same description (PinocchioModel.from_urdf)",
            )
        positions = np.zeros((full.nq, model.nq))
        offsets = np.zeros(full.nq)
        velocities = np.zeros((full.nv, model.nv))
        for index in range(1, model.njoints):
            joint, own = model.joints[index], full.joints[index]
            if joint.shortname() == MIMIC:
                # A mimic joint's indexes are its master's; it has one coordinate.
                mimic = joint.extract()
                if own.nq != 1 or own.nv != 1:
                    raise ModelError(
                        f"mimic joint {model.names[index]!r} has {own.nq} coordinates; "
                        "only one-coordinate joints can mimic"
                    )
                positions[own.idx_q, joint.idx_q] = mimic.scaling
                offsets[own.idx_q] = mimic.offset
                velocities[own.idx_v, joint.idx_v] = mimic.scaling
            else:
                if (own.nq, own.nv) != (joint.nq, joint.nv):
                    raise ModelError(f"joint {model.names[index]!r} differs between the two models")
                for k in range(joint.nq):
                    positions[own.idx_q + k, joint.idx_q + k] = 1.0
                for k in range(joint.nv):
                    velocities[own.idx_v + k, joint.idx_v + k] = 1.0
        return cls(full, positions, offsets, velocities)

    def configuration(self, q: FloatArray) -> FloatArray:
        """The full model's configuration ``Q q + c``."""
        return self.positions @ q + self.offsets

    def velocity(self, v: FloatArray) -> FloatArray:
        """The full model's velocity (or acceleration) ``S v``."""
        return self.velocities @ v

    def project(self, matrix: FloatArray) -> FloatArray:
        """``Sᵀ A S`` of a full model's ``(nv_f, nv_f)`` matrix, or ``Sᵀ x`` of a vector."""
        s = self.velocities
        return s.T @ matrix @ s if np.ndim(matrix) == 2 else s.T @ matrix
