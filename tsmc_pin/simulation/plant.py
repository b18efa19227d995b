"""The plant seam: what the simulator advances over one control period.

A :class:`Plant` is the "true" arm of a run. It has a kinematic :attr:`Plant.model` (sizes,
joint names, configuration space, masses: what the loop and the result need) and gives the
loop a :class:`~tsmc_pin.simulation.integrators.Stepper` that advances its state by one step
under the inputs the loop computes. :class:`ModelPlant` integrates any
:class:`~tsmc_pin.DynamicsModel` (Pinocchio's ABA, or the paper's closed form) with the
integrators of :mod:`tsmc_pin.simulation.integrators`; another physics engine is one more
module with a subclass of :class:`Plant` (its own integrators, its own :meth:`Plant.stepper`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

from ..errors import ModelError, ParameterError
from ..models.base import DynamicsModel, bind_forward
from .integrators import INTEGRATOR_CLASSES, SCHEMES, Stepper
from .options import SimulationOptions


class Plant(ABC):
    """The simulated arm of a run.

    Attributes:
        model: Its kinematic model: sizes, joint and body names, configuration space.
    """

    model: DynamicsModel

    #: Integrators this plant can be advanced with (names as in :class:`SimulationOptions`).
    integrators: tuple[str, ...] = ()

    def fractions(self, options: SimulationOptions) -> tuple[float, ...]:
        """Where in each step the stages sample their input (fractions of ``dt``)."""
        return SCHEMES[options.integrator].fractions

    def check(self, options: SimulationOptions) -> None:
        """Refuse options the plant cannot honour.

        Raises:
            ParameterError: For an integrator the plant does not offer.
        """
        if options.integrator not in self.integrators:
            scheme = SCHEMES[options.integrator]
            raise ParameterError(
                "integrator",
                options.integrator,
                " or ".join(map(repr, self.integrators)),
                hint=f"{options.integrator!r} is offered by the {scheme.plants}",
            )

    @abstractmethod
    def stepper(self, options: SimulationOptions) -> Stepper:
        """A fresh stepper for one run with these options (its state is set by the loop)."""

    def describe(self) -> dict[str, Any]:
        """What the result's metadata says of the plant."""
        return {
            "plant": repr(self.model),
            "plant_masses": [float(m) for m in self.model.masses],
        }


class ModelPlant(Plant):
    """A :class:`~tsmc_pin.DynamicsModel` integrated by tsmc_pin's own integrators.

    Args:
        model: The plant's dynamics; its :meth:`~tsmc_pin.DynamicsModel.forward_dynamics`
            (Pinocchio's ABA for a :class:`~tsmc_pin.PinocchioModel`) is called at every stage.
    """

    integrators = tuple(INTEGRATOR_CLASSES)

    def __init__(self, model: DynamicsModel) -> None:
        self.model = model

    def stepper(self, options: SimulationOptions) -> Stepper:
        model = self.model
        forward = bind_forward(model._dynamics_kernels()[0])
        integrate = None if model.nq == model.nv else model.integrate
        integrator = options.integrator_class()
        return integrator.stepper(forward, options.dt, model.nq, model.nv, integrate)

    def __repr__(self) -> str:
        return f"ModelPlant({self.model!r})"


def as_plant(plant: Plant | DynamicsModel) -> Plant:
    """A :class:`Plant`: ``plant`` itself, or a :class:`ModelPlant` of a model.

    Raises:
        ModelError: If ``plant`` is neither.
    """
    if isinstance(plant, Plant):
        return plant
    if isinstance(plant, DynamicsModel):
        return ModelPlant(plant)

    raise ModelError(f"the plant must be a DynamicsModel, got {type(plant).__name__}")
