"""Track a custom reference on the paper arm under an external disturbance and torque limits."""

import numpy as np

import tsmc_pin as tp
from tsmc_pin.controllers import TSMC, ComputedTorque
from tsmc_pin.references import Sinusoid
from tsmc_pin.simulation import simulate


def main() -> None:
    nominal = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    plant = nominal.with_mass_scale([1.1, 0.9, 1.05])  # the "true" arm differs per link
    reference = Sinusoid(offset=[0.5, -0.3, 0.2], amplitude=[0.6, 0.4, 0.3], omega=[1.0, 1.5, 2.0])

    def disturbance(t: float) -> np.ndarray:
        """A torque step of 2 N m on joint 1 at t = 2 s, the d of eq. (19)."""
        return np.array([2.0 if t >= 2.0 else 0.0, 0.0, 0.0])

    for controller in (TSMC(nominal), ComputedTorque(nominal, kp=100.0, kd=20.0)):
        result = simulate(
            plant,
            controller,
            reference,
            5.0,
            noise=1e-4,
            seed=0,
            disturbance=disturbance,
            torque_limits=30.0,
        )
        print(
            f"{controller.name:5s} IAE {np.round(result.iae(), 4)}  "
            f"max |e| last s {np.round(result.max_abs_error_final(), 5)}  "
            f"clipped {result.metadata['clipped']}"
        )


if __name__ == "__main__":
    main()
