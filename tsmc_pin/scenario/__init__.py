"""One way to assemble a run: a :class:`Scenario` (what to simulate, from code, the command
line or a file) builds a :class:`Run` (plant, controller, reference, options).

* :mod:`.spec`: :class:`Scenario` and :class:`Run`, and the defaults of unset values by preset;
* :mod:`.files`: scenario TOML files (:class:`ScenarioConfig`, :func:`load_scenario`);
* :mod:`.plant`: the plant's engine and options (:class:`PlantSpec`: Pinocchio or MuJoCo);
* :mod:`.defaults`: what works on any arm (duration, TSMC gains, torque limits from the
  description, per-link mass uncertainty).
"""

from .defaults import (
    DEFAULT_DURATION,
    DEFAULT_GAINS,
    PAPER_GAINS,
    default_gains,
    mass_scales,
    torque_limits_from_urdf,
)
from .files import ScenarioConfig, load_scenario
from .plant import ENGINES, PlantSpec
from .spec import PRESETS, Run, Scenario, renamed

__all__ = [
    "DEFAULT_DURATION",
    "DEFAULT_GAINS",
    "ENGINES",
    "PAPER_GAINS",
    "PRESETS",
    "PlantSpec",
    "Run",
    "Scenario",
    "ScenarioConfig",
    "default_gains",
    "load_scenario",
    "mass_scales",
    "renamed",
    "torque_limits_from_urdf",
]
