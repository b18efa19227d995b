"""Controllers: the continuous TSMC of eq. (16), the discontinuous one of eq. (14), and a
computed-torque baseline, all behind :class:`Controller`, and the registry that names them.

To add a controller: write its module (the class, its :class:`GainSpec` and
:class:`ControllerSpec`) and register the spec below.
"""

from .base import BoundLaw, Controller, InverseDynamicsController, Kernel
from .computed_torque import COMPUTED_TORQUE_SPEC, ComputedTorque
from .registry import (
    CONTROLLERS,
    ControllerSpec,
    GainSpec,
    all_gains,
    controller_spec,
    controllers_with_gain,
    register,
)
from .tsmc import (
    DISCONTINUOUS_TSMC_SPEC,
    LAWS,
    TSMC,
    TSMC_SPEC,
    DiscontinuousTSMC,
    TerminalSlidingMode,
    reaching_law_residual,
)

register(TSMC_SPEC)
register(DISCONTINUOUS_TSMC_SPEC)
register(COMPUTED_TORQUE_SPEC)

__all__ = [
    "CONTROLLERS",
    "LAWS",
    "TSMC",
    "BoundLaw",
    "ComputedTorque",
    "Controller",
    "ControllerSpec",
    "DiscontinuousTSMC",
    "GainSpec",
    "InverseDynamicsController",
    "Kernel",
    "TerminalSlidingMode",
    "all_gains",
    "controller_spec",
    "controllers_with_gain",
    "reaching_law_residual",
    "register",
]
