"""References: the desired joint motion ``ref(t) -> (x, v, a)``, one kind a module.

:mod:`.base` states the contract every reference keeps; the kinds are :mod:`.sinusoid` (the
paper's sinusoid and a constant set point), :mod:`.point_to_point` (quintic and trapezoidal
moves), :mod:`.waypoints` (jerk-limited, through joint waypoints, by Ruckig),
:mod:`.task_space` (Cartesian targets of a frame, by inverse kinematics with pink) and
:mod:`.from_file` (a recorded CSV or a saved result). :mod:`.limits` holds the joint limits
they are timed by, :mod:`.registry` the specs from which scenario files and the command line
build them by name.

To add a kind: write its module (the class and its :class:`ReferenceSpec`) and register the
spec below.
"""

from .arm import CONSTANT_SPEC, SINUSOID_SPEC, default_reference
from .base import FiniteReference, Reference, Saturated
from .checks import check_reference_limits, check_reference_torques
from .from_file import FILE_SPEC, RecordedReference, csv_reference, result_reference
from .limits import JointLimits, joint_kinds, velocity_limits
from .point_to_point import POINT_TO_POINT_SPEC, PointToPoint
from .registry import (
    REFERENCES,
    ParameterSpec,
    ReferenceSpec,
    build_reference,
    reference_spec,
    register,
)
from .sinusoid import PAPER_REFERENCE, Constant, Sinusoid
from .spline import SplineReference
from .task_space import TASK_SPACE_SPEC, TaskSpaceReference, task_space_error
from .waypoints import WAYPOINTS_SPEC, Waypoints

register(SINUSOID_SPEC)
register(CONSTANT_SPEC)
register(POINT_TO_POINT_SPEC)
register(WAYPOINTS_SPEC)
register(TASK_SPACE_SPEC)
register(FILE_SPEC)

__all__ = [
    "PAPER_REFERENCE",
    "REFERENCES",
    "Constant",
    "FiniteReference",
    "JointLimits",
    "ParameterSpec",
    "PointToPoint",
    "RecordedReference",
    "Reference",
    "ReferenceSpec",
    "Saturated",
    "Sinusoid",
    "SplineReference",
    "TaskSpaceReference",
    "Waypoints",
    "build_reference",
    "check_reference_limits",
    "check_reference_torques",
    "csv_reference",
    "default_reference",
    "joint_kinds",
    "reference_spec",
    "register",
    "result_reference",
    "task_space_error",
    "velocity_limits",
]
