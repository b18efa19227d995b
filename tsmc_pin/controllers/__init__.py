"""Controllers: the continuous TSMC of eq. (16), the discontinuous one of eq. (14), and a
computed-torque baseline, all behind :class:`Controller`."""

from .base import Controller
from .computed_torque import ComputedTorque
from .tsmc import LAWS, TSMC, DiscontinuousTSMC, reaching_law_residual

CONTROLLERS: tuple[str, ...] = ("tsmc", "tsmc-discontinuous", "ctc")

__all__ = [
    "CONTROLLERS",
    "LAWS",
    "TSMC",
    "ComputedTorque",
    "Controller",
    "DiscontinuousTSMC",
    "reaching_law_residual",
]
