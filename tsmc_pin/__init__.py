"""tsmc_pin: terminal sliding mode control of URDF robot arms, on Pinocchio.

Typical use::

    import tsmc_pin as tp

    plant = tp.PinocchioModel.from_urdf(tp.PAPER_URDF).with_mass_scale(1.1)
    controller = tp.TSMC(tp.PaperModel("corrected"), beta=3, gamma=1.5, k1=35, k2=35, rho=0.9)
    result = tp.simulate(plant, controller, tp.PAPER_REFERENCE, duration=10.0, noise=1e-4)
    print(result.iae())

    report = tp.verify()            # closed form vs Pinocchio, model checks, errata
"""

from __future__ import annotations

from ._version import __version__
from .controllers import TSMC, ComputedTorque, Controller, DiscontinuousTSMC, reaching_law_residual
from .descriptions.resources import PAPER_URDF, urdf_dir
from .descriptions.visuals import mesh_references
from .errors import (
    InputError,
    InvalidGainError,
    MeshError,
    ModelError,
    OutputError,
    ParameterError,
    ResourceLimitError,
    RunInterrupted,
    SimulationDiverged,
    SimulationError,
    TsmcPinError,
    UnreachableTarget,
    UrdfError,
    UrdfProblems,
)
from .experiments.paper import PAPER_IAE, PaperScenario, paper_scenario
from .experiments.verification import VerificationReport, verify
from .inspection import Inspection, inspect_urdf
from .models import DynamicsModel, PaperModel, PinocchioModel
from .models.paper_parameters import PaperParameters
from .references import (
    PAPER_REFERENCE,
    Constant,
    JointLimits,
    PointToPoint,
    RecordedReference,
    Reference,
    Sinusoid,
    TaskSpaceReference,
    Waypoints,
    build_reference,
    check_reference_limits,
    check_reference_torques,
    default_reference,
    task_space_error,
)
from .result import Result
from .scenario import (
    DEFAULT_GAINS,
    PlantSpec,
    Run,
    Scenario,
    ScenarioConfig,
    default_gains,
    load_scenario,
    mass_scales,
    torque_limits_from_urdf,
)
from .simulation import MujocoOptions, MujocoPlant, simulate
from .sweep import SweepConfig, SweepInterrupted, SweepResult, run_sweep
from .viz import (
    ArmScene,
    LiveViewer,
    MeshcatServer,
    ViewerError,
    ViewerStyle,
    export_html,
    export_result_html,
)

__all__ = [
    "DEFAULT_GAINS",
    "PAPER_IAE",
    "PAPER_REFERENCE",
    "PAPER_URDF",
    "TSMC",
    "ArmScene",
    "ComputedTorque",
    "Constant",
    "Controller",
    "DiscontinuousTSMC",
    "DynamicsModel",
    "InputError",
    "Inspection",
    "InvalidGainError",
    "JointLimits",
    "LiveViewer",
    "MeshError",
    "MeshcatServer",
    "ModelError",
    "MujocoOptions",
    "MujocoPlant",
    "OutputError",
    "PaperModel",
    "PaperParameters",
    "PaperScenario",
    "ParameterError",
    "PinocchioModel",
    "PlantSpec",
    "PointToPoint",
    "RecordedReference",
    "Reference",
    "ResourceLimitError",
    "Result",
    "Run",
    "RunInterrupted",
    "Scenario",
    "ScenarioConfig",
    "SimulationDiverged",
    "SimulationError",
    "Sinusoid",
    "SweepConfig",
    "SweepInterrupted",
    "SweepResult",
    "TaskSpaceReference",
    "TsmcPinError",
    "UnreachableTarget",
    "UrdfError",
    "UrdfProblems",
    "VerificationReport",
    "ViewerError",
    "ViewerStyle",
    "Waypoints",
    "__version__",
    "build_reference",
    "check_reference_limits",
    "check_reference_torques",
    "default_gains",
    "default_reference",
    "export_html",
    "export_result_html",
    "inspect_urdf",
    "load_scenario",
    "mass_scales",
    "mesh_references",
    "paper_scenario",
    "reaching_law_residual",
    "run_sweep",
    "simulate",
    "task_space_error",
    "torque_limits_from_urdf",
    "urdf_dir",
    "verify",
]
