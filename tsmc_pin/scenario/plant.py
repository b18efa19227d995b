"""The plant of a run as a scenario names it: :class:`PlantSpec` (the engine and its options).

Every way of asking for a run names its plant the same way: ``Scenario(plant=...)`` in Python,
``--plant mujoco --damping 0.5 ...`` on the command line, a ``[plant]`` table in a scenario
or sweep file::

    [plant]
    engine = "mujoco"                  # or "pinocchio" (the default: ABA on the description)
    damping = 0.5                      # added viscous damping [N m s/rad]: one, per joint,
    friction = { joint1 = 1.0 }        #   or { joint = value }; Coulomb friction [N m]
    armature = [0.1, 0.1, 0.05]        # added rotor inertia [kg m^2]
    actuator_limits = "urdf"           # the plant's motors clamp at the efforts, or numbers
    description = true                 # also the description's own damping and friction
    contacts = ["floor"]               # "floor" and/or "self"; none by default
    floor_height = -0.5                # [m], in the base frame
    joint_limits = true                # the position limits as MuJoCo constraints
    stage_inputs = true                # inputs written at each RK4 stage (the default)

The MuJoCo plant is built from the same (mass-scaled) description as the Pinocchio plant would
be (:class:`~tsmc_pin.simulation.MujocoPlant`); with none of the options it is the same arm to
round-off. Options are refused for the Pinocchio plant, which has none of them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .. import schema
from ..errors import ParameterError
from ..models.base import DynamicsModel
from ..models.pinocchio_model import PinocchioModel
from ..simulation import MujocoOptions, MujocoPlant, Plant

#: The engines a run's plant can be simulated by.
ENGINES: tuple[str, ...] = ("pinocchio", "mujoco")
#: The options of the MuJoCo plant, as the keys of a ``[plant]`` table.
MUJOCO_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(MujocoOptions))
#: Every key of a ``[plant]`` table.
PLANT_KEYS: tuple[str, ...] = ("engine", *MUJOCO_KEYS)
_PER_JOINT = schema.one_of(
    "a number, one per joint, or a table of joint = number", schema.NUMBERS, schema.NAMED_NUMBERS
)
#: The types of a ``[plant]`` table's keys (:mod:`tsmc_pin.schema`), for scenario and sweep files.
PLANT_TABLE: dict[str, dict[str, Any]] = {
    "engine": schema.STRING,
    "damping": _PER_JOINT,
    "friction": _PER_JOINT,
    "armature": _PER_JOINT,
    "actuator_limits": schema.one_of(
        "'urdf', a number, one per joint, or a table of joint = number",
        schema.STRING,
        schema.NUMBERS,
        schema.NAMED_NUMBERS,
    ),
    "description": schema.BOOLEAN,
    "contacts": schema.one_of(
        "'floor', 'self' or a list of them",
        schema.STRING,
        {"type": "array", "items": {"type": "string"}},
    ),
    "floor_height": schema.NUMBER,
    "joint_limits": schema.BOOLEAN,
    "stage_inputs": schema.BOOLEAN,
}
assert set(PLANT_TABLE) == set(PLANT_KEYS)
#: How a file's messages name the plant's fields: ``[plant] damping``.
PLANT_FIELD_NAMES: dict[str, str] = {
    "plant": "[plant]",
    "plant key": "[plant] key",
    "plant engine": "[plant] engine",
    **{key: f"[plant] {key}" for key in MUJOCO_KEYS},
}


@dataclass(frozen=True)
class PlantSpec:
    """Which engine simulates the plant, and what the MuJoCo plant adds.

    Attributes:
        engine: ``"pinocchio"`` (ABA on the description, tsmc_pin's integrators) or
            ``"mujoco"`` (:class:`~tsmc_pin.simulation.MujocoPlant`).
        mujoco: The MuJoCo plant's options (None for the Pinocchio plant).
        effort_limits: The MuJoCo plant's motors clamp at the description's efforts
            (``actuator_limits = "urdf"``).

    Raises:
        ParameterError: If the engine is unknown, or MuJoCo options go with the Pinocchio
            plant.
    """

    engine: str = "pinocchio"
    mujoco: MujocoOptions | None = None
    effort_limits: bool = field(default=False)

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise ParameterError("plant engine", self.engine, " or ".join(map(repr, ENGINES)))
        if self.engine == "mujoco" and self.mujoco is None:
            object.__setattr__(self, "mujoco", MujocoOptions())
        if self.engine == "pinocchio" and (self.mujoco is not None or self.effort_limits):
            raise ParameterError(
                "plant engine",
                "pinocchio",
                "'mujoco' for the MuJoCo plant's options (damping, friction, armature, "
                "actuator limits, contacts...)",
            )
        if not isinstance(self.effort_limits, bool):
            raise ParameterError("effort_limits", self.effort_limits, "True or False")

    @classmethod
    def from_value(cls, value: Any) -> PlantSpec:
        """A spec from what a caller gives: None (Pinocchio), an engine's name, a
        :class:`~tsmc_pin.simulation.MujocoOptions` (MuJoCo), a mapping of
        :data:`PLANT_KEYS`, or a spec.

        Raises:
            ParameterError: For an unknown key or engine, or a refused option (named by its
                key: ``damping``, ``contacts``...).
        """
        if value is None:
            return cls()
        if isinstance(value, PlantSpec):
            return value
        if isinstance(value, MujocoOptions):
            return cls("mujoco", value)
        if isinstance(value, str):
            return cls(value)
        if not isinstance(value, Mapping):
            raise ParameterError(
                "plant", value, "an engine name, a MujocoOptions or a table of its options"
            )
        table = dict(value)
        unknown = sorted(str(key) for key in table if key not in PLANT_KEYS)
        if unknown:
            raise ParameterError("plant key", unknown, ", ".join(PLANT_KEYS))
        engine = table.pop("engine", "mujoco" if table else "pinocchio")
        if engine not in ENGINES:
            raise ParameterError("plant engine", engine, " or ".join(map(repr, ENGINES)))
        if engine == "pinocchio":
            if table:
                raise ParameterError(
                    "plant engine",
                    "pinocchio",
                    f"'mujoco' for {', '.join(sorted(table))} (the Pinocchio plant has none)",
                )
            return cls()
        urdf = False
        limits = table.get("actuator_limits")
        if isinstance(limits, str):
            if limits != "urdf":
                raise ParameterError(
                    "actuator_limits", limits, "'urdf', a number, one per joint or joint = value"
                )
            urdf = True
            del table["actuator_limits"]
        if isinstance(table.get("contacts"), list):
            table["contacts"] = tuple(table["contacts"])
        return cls("mujoco", MujocoOptions(**table), urdf)

    @property
    def is_mujoco(self) -> bool:
        return self.engine == "mujoco"

    def build(self, model: DynamicsModel) -> DynamicsModel | Plant:
        """The plant of a run on ``model`` (the arm with the plant's masses): the model itself
        for the Pinocchio plant, a :class:`~tsmc_pin.simulation.MujocoPlant` built from it.

        Raises:
            ModelError: If mujoco is not installed (with how to install it), the model is
                not a Pinocchio model, or MuJoCo refuses it.
            ParameterError: If a per-joint option has the wrong size or names no joint.
        """
        if not self.is_mujoco:
            return model
        if not isinstance(model, PinocchioModel):
            raise ParameterError(
                "plant engine", "mujoco", "'pinocchio' with the closed-form plant model"
            )
        options = self.mujoco or MujocoOptions()
        if self.effort_limits:
            options = options.replace(actuator_limits=tuple(model.effort_limits.tolist()))
        return MujocoPlant(model, options)

    def to_dict(self) -> dict[str, Any]:
        """The spec as a ``[plant]`` table (plain data; what :meth:`from_value` reads)."""
        if not self.is_mujoco:
            return {"engine": "pinocchio"}
        options = self.mujoco or MujocoOptions()
        table: dict[str, Any] = {"engine": "mujoco"}
        for name in MUJOCO_KEYS:
            item = getattr(options, name)
            table[name] = list(item) if isinstance(item, tuple) else item
        if self.effort_limits:
            table["actuator_limits"] = "urdf"
        elif table["actuator_limits"] is None:
            del table["actuator_limits"]
        return table


__all__: Sequence[str] = (
    "ENGINES",
    "MUJOCO_KEYS",
    "PLANT_FIELD_NAMES",
    "PLANT_KEYS",
    "PLANT_TABLE",
    "PlantSpec",
)
