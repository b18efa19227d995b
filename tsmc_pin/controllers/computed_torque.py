r"""Computed-torque control (inverse dynamics plus PD), the baseline the TSMC is compared with.

.. math::

    \tau = C\dot q + G + M\,(\ddot q_d - K_p e - K_d \dot e)

On the nominal model the error obeys :math:`\ddot e + K_d \dot e + K_p e = 0`: exponential,
not finite-time, convergence; per joint critically damped when :math:`K_d = 2\sqrt{K_p}`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import check_range
from ..models.base import DynamicsModel, FloatArray
from .base import Controller, Kernel, bind_dynamics, gain_to_json
from .tsmc import Gain


class ComputedTorque(Controller):
    """Computed-torque PD controller.

    Args:
        model: Nominal dynamics model the law is computed on.
        kp: Proportional gain Kp > 0 in [1/s^2], scalar or per joint.
        kd: Derivative gain Kd > 0 in [1/s], scalar or per joint.

    Raises:
        InvalidGainError: If a gain is not finite and positive.
    """

    name = "ctc"

    def __init__(self, model: DynamicsModel, kp: Gain = 100.0, kd: Gain = 20.0) -> None:
        super().__init__(model)
        self.kp = check_range("kp", kp, model.nv, low=0.0, gain=True)
        self.kd = check_range("kd", kd, model.nv, low=0.0, gain=True)

    def _torque(
        self,
        q: FloatArray,
        v: FloatArray,
        q_ref: FloatArray,
        v_ref: FloatArray,
        a_ref: FloatArray,
    ) -> FloatArray:
        e = q - q_ref if self._euclidean else self.model.difference(q_ref, q)
        acc = a_ref - self.kp * e - self.kd * (v - v_ref)
        return self.model.inverse_dynamics(q, v, acc)  # M acc + C q̇ + G

    def _kernel(self, jit: bool | None = None) -> tuple[Kernel, FloatArray | None]:
        if not self._euclidean or type(self)._torque is not ComputedTorque._torque:
            return super()._kernel(jit)  # continuous joints, or a subclass's own law
        from .. import _jit

        n = self.model.nv
        kp, kd = self.kp, self.kd
        rnea, pin_model, pin_data = bind_dynamics(self.model._dynamics_kernels(jit)[1])
        if _jit.enabled(jit):
            law, out = _jit.laws()["ctc"], np.empty(n)  # type: ignore[index]

            def compiled(
                x: FloatArray, q: FloatArray, v: FloatArray, x_ref: FloatArray, a_ref: FloatArray
            ) -> FloatArray:
                law(x, x_ref, a_ref, kp, kd, out)
                return rnea(pin_model, pin_data, q, v, out)

            compiled.compiled = True  # type: ignore[attr-defined]
            return compiled, None
        error = np.empty(2 * n)
        e, de = error[:n], error[n:]
        p_term, d_term, acc = np.empty(n), np.empty(n), np.empty(n)
        subtract, multiply = np.subtract, np.multiply

        def kernel(
            x: FloatArray, q: FloatArray, v: FloatArray, x_ref: FloatArray, a_ref: FloatArray
        ) -> FloatArray:
            subtract(x, x_ref, error)
            multiply(kp, e, p_term)
            multiply(kd, de, d_term)
            subtract(a_ref, p_term, acc)
            subtract(acc, d_term, acc)
            return rnea(pin_model, pin_data, q, v, acc)

        return kernel, None

    def parameters(self) -> dict[str, Any]:
        return {"kp": gain_to_json(self.kp), "kd": gain_to_json(self.kd)}
