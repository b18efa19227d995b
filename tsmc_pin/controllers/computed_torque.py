r"""Computed-torque control (inverse dynamics plus PD), the baseline the TSMC is compared with.

.. math::

    \tau = C\dot q + G + M\,(\ddot q_d - K_p e - K_d \dot e)

On the nominal model the error obeys :math:`\ddot e + K_d \dot e + K_p e = 0`: exponential,
not finite-time, convergence; per joint critically damped when :math:`K_d = 2\sqrt{K_p}`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import _jit
from ..models.base import DynamicsModel, FloatArray
from .base import BoundLaw, InverseDynamicsController, gain_to_json, stacked_gains
from .registry import ControllerSpec, GainSpec
from .tsmc import Gain

# Our choice of gains: a PD critically damped at 10 rad/s.
KP = GainSpec("kp", "Kp", "proportional gain", 100.0, unit="1/s^2")
KD = GainSpec("kd", "Kd", "derivative gain", 20.0, unit="1/s")


class ComputedTorque(InverseDynamicsController):
    """Computed-torque PD controller.

    Args:
        model: Nominal dynamics model the law is computed on.
        kp: Proportional gain Kp > 0 in [1/s^2], scalar or per joint.
        kd: Derivative gain Kd > 0 in [1/s], scalar or per joint.

    Raises:
        InvalidGainError: If a gain is not finite and positive.
    """

    name = "ctc"

    def __init__(self, model: DynamicsModel, kp: Gain = KP.default, kd: Gain = KD.default) -> None:
        super().__init__(model)
        self.kp = KP.check(kp, model.nv)
        self.kd = KD.check(kd, model.nv)

    #: The attributes the law reads, per joint (stacked per sample in a batch).
    _gains = ("kp", "kd")

    def _bind(self, jit: bool | None = False) -> BoundLaw:
        return self._law(self.kp, self.kd, None, jit)

    def _bind_rows(
        self, controllers: Sequence[InverseDynamicsController], jit: bool | None = False
    ) -> BoundLaw | None:
        gains = stacked_gains(controllers, self._gains)
        return self._law(gains["kp"], gains["kd"], len(controllers), jit)

    def _law(self, kp: FloatArray, kd: FloatArray, rows: int | None, jit: bool | None) -> BoundLaw:
        """The law on one row (gains ``(n,)``) or on ``rows`` rows (gains ``(rows, n)``)."""
        n = self.model.nv
        lead = () if rows is None else (rows,)
        error, acc = np.zeros((*lead, 2 * n)), np.empty((*lead, n))
        if _jit.enabled(jit):
            law = _jit.laws()["ctc" if rows is None else "ctc_rows"]  # type: ignore[index]

            def compiled(a_ref: FloatArray) -> FloatArray:
                law(error, a_ref, kp, kd, acc)
                return acc

            return BoundLaw(error, compiled, acc, compiled=True)
        e, de = error[..., :n], error[..., n:]
        p_term, d_term = np.empty((*lead, n)), np.empty((*lead, n))
        subtract, multiply = np.subtract, np.multiply

        def acceleration(a_ref: FloatArray) -> FloatArray:
            multiply(kp, e, p_term)
            multiply(kd, de, d_term)
            subtract(a_ref, p_term, acc)
            subtract(acc, d_term, acc)
            return acc

        return BoundLaw(error, acceleration, acc)

    def parameters(self) -> dict[str, Any]:
        return {"kp": gain_to_json(self.kp), "kd": gain_to_json(self.kd)}


COMPUTED_TORQUE_SPEC = ControllerSpec(
    "ctc", ComputedTorque, "computed torque with a PD outer loop (baseline)", (KP, KD)
)
