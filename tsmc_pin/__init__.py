"""tsmc_pin: terminal sliding mode control of URDF robot arms, on Pinocchio.

Typical use::

    import tsmc_pin as tp

    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    report = tp.verify()            # closed form vs Pinocchio, model checks, errata
"""

from __future__ import annotations

from .errors import (
    InvalidGainError,
    ModelError,
    OutputError,
    ParameterError,
    SimulationDiverged,
    SimulationError,
    TsmcPinError,
    UrdfError,
)
from .models import DynamicsModel, PaperModel, PinocchioModel
from .parameters import PaperParameters
from .resources import PAPER_URDF, urdf_dir
from .verify import VerificationReport, verify

__version__ = "0.1.0"

__all__ = [
    "PAPER_URDF",
    "DynamicsModel",
    "InvalidGainError",
    "ModelError",
    "OutputError",
    "PaperModel",
    "PaperParameters",
    "ParameterError",
    "PinocchioModel",
    "SimulationDiverged",
    "SimulationError",
    "TsmcPinError",
    "UrdfError",
    "VerificationReport",
    "__version__",
    "urdf_dir",
    "verify",
]
