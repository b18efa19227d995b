"""Controllers: the continuous TSMC of eq. (16), the discontinuous one of eq. (14), and a
computed-torque baseline, all behind :class:`Controller`."""

from .base import BoundLaw, Controller, InverseDynamicsController, Kernel
from .computed_torque import ComputedTorque
from .tsmc import LAWS, TSMC, DiscontinuousTSMC, TerminalSlidingMode, reaching_law_residual

CONTROLLERS: tuple[str, ...] = ("tsmc", "tsmc-discontinuous", "ctc")

__all__ = [
    "CONTROLLERS",
    "LAWS",
    "TSMC",
    "BoundLaw",
    "ComputedTorque",
    "Controller",
    "DiscontinuousTSMC",
    "InverseDynamicsController",
    "Kernel",
    "TerminalSlidingMode",
    "reaching_law_residual",
]
