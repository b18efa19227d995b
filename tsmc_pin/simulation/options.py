"""The settings of one run, checked once: :class:`SimulationOptions`."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from .. import bounds
from .._validation import as_finite, as_seed
from ..errors import ParameterError
from ..models.base import FloatArray
from .integrators import INTEGRATOR_CLASSES, INTEGRATORS, SCHEMES, Integrator

logger = logging.getLogger(__name__)

#: tsmc_pin's integrators, and MuJoCo's implicit ones (a MuJoCo plant only; see ``SCHEMES``).
IntegratorName = Literal["rk4", "euler", "ode3", "implicit", "implicitfast"]
Control = Literal["zoh", "continuous"]
#: How the control is applied within a step: held (zero-order hold) or re-evaluated per stage.
CONTROLS: tuple[str, ...] = ("zoh", "continuous")
#: A velocity whose Euclidean norm exceeds this is treated as diverged, in [rad/s] (or [m/s]).
DIVERGENCE_LIMIT = 1e6
#: Largest number of steps of one run (the arrays are preallocated).
MAX_STEPS = 20_000_000
#: Largest half-width of the measurement noise, in [rad] or [m] (and [rad/s] or [m/s]): more
#: is no measurement at all (1e300 only overflows the state).
MAX_NOISE = 1.0

Vector = float | Sequence[float] | FloatArray

__all__ = [
    "CONTROLS",
    "DIVERGENCE_LIMIT",
    "INTEGRATORS",
    "MAX_NOISE",
    "MAX_STEPS",
    "SimulationOptions",
    "check_run_size",
    "check_step",
]


@dataclass(frozen=True)
class SimulationOptions:
    """How one closed-loop run is simulated (see :func:`tsmc_pin.simulate`).

    The values that need the arm's size (``q0``, ``v0``, ``noise``, ``torque_limits``) are
    checked against it when the run is prepared; everything else here.

    Attributes:
        duration: Simulated time in [s]; rounded to a whole number of steps.
        dt: Fixed step in [s] (the control period).
        integrator: ``"rk4"``, ``"euler"`` (semi-implicit) or ``"ode3"`` (Bogacki-Shampine),
            tsmc_pin's, or a scheme an engine's plant runs itself
            (:data:`~.integrators.SCHEMES`: MuJoCo's ``"implicit"`` and ``"implicitfast"``);
            the plant refuses one it does not offer.
        control: ``"zoh"`` (the torque held over each step) or ``"continuous"`` (re-evaluated
            at every stage of the integrator).
        noise: Half-width of the uniform measurement noise on q and q̇, scalar or per joint.
        seed: Seed of the noise.
        torque_limits: Largest |tau| per joint in [N m], scalar or per joint; None for none.
        q0: Initial joint positions in tangent coordinates (size ``nv``), or a configuration
            (size ``nq``, when ``nq != nv``); None: the reference at ``t = 0``.
        v0: Initial joint velocity in [rad/s]; None: the reference's.

    Raises:
        ParameterError: If a value is out of range or not finite.
    """

    duration: float
    dt: float = 1e-3
    integrator: str = "rk4"
    control: str = "zoh"
    noise: Vector = 0.0
    seed: int | None = None
    torque_limits: Vector | None = None
    q0: Vector | None = None
    v0: Vector | None = None

    def __post_init__(self) -> None:
        if self.integrator not in SCHEMES:
            raise ParameterError("integrator", self.integrator, " or ".join(map(repr, SCHEMES)))
        if self.control not in CONTROLS:
            raise ParameterError("control", self.control, " or ".join(map(repr, CONTROLS)))
        duration, dt, _ = _steps(self.duration, self.dt)
        object.__setattr__(self, "duration", duration)
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "seed", as_seed("seed", self.seed))

    def check_size(self, nq: int, nv: int) -> None:
        """Refuse a run too large for the memory and time limits, on an arm of this size.

        Raises:
            ResourceLimitError: See :func:`check_run_size`.
        """
        check_run_size(nq, nv, self.duration, self.dt, continuous=self.continuous)

    @property
    def steps(self) -> int:
        """Number of steps: ``round(duration / dt)``, at least one."""
        return max(1, round(self.duration / self.dt))

    @property
    def integrator_class(self) -> type[Integrator]:
        """tsmc_pin's implementation of :attr:`integrator`.

        Raises:
            ParameterError: For a scheme only another engine's plant runs.
        """
        if self.integrator not in INTEGRATOR_CLASSES:
            raise ParameterError(
                "integrator",
                self.integrator,
                " or ".join(map(repr, INTEGRATORS)),
                hint=f"{self.integrator!r} is offered by the {SCHEMES[self.integrator].plants}",
            )
        return INTEGRATOR_CLASSES[self.integrator]

    @property
    def continuous(self) -> bool:
        """Whether the control is re-evaluated within the step (an integrator with stages)."""
        return self.control == "continuous" and SCHEMES[self.integrator].stages > 1

    def warn_if_rounded(self) -> None:
        """Log a warning when ``duration`` is not a whole number of steps."""
        if abs(self.steps * self.dt - self.duration) > 1e-9 * self.duration:
            logger.warning(
                "duration %g s is not a whole number of steps of %g s; simulating %g s",
                self.duration,
                self.dt,
                self.steps * self.dt,
            )

    def replace(self, **changes: Any) -> SimulationOptions:
        """A copy with some fields changed (checked again)."""
        return dataclasses.replace(self, **changes)


def check_run_size(nq: int, nv: int, duration: Any, dt: Any, *, continuous: bool = False) -> int:
    """Check a run's duration and step and refuse a run too large, before anything is built.

    :func:`~tsmc_pin.simulate` calls it first; the command line and the scenario files call it
    as soon as the arm is known, before the checks that sample the reference.

    Args:
        nq: Configuration size of the plant.
        nv: Its degrees of freedom.
        duration: Simulated time in [s].
        dt: Step in [s].
        continuous: Control re-evaluated at every stage (twice the time).

    Returns:
        The number of steps, ``max(1, round(duration / dt))``.

    Raises:
        ParameterError: If ``duration`` or ``dt`` is not a finite number > 0, ``dt`` exceeds
            ``duration``, or the run has more than :data:`MAX_STEPS` steps.
        ResourceLimitError: If the run needs more memory or time than the limits of
            :mod:`tsmc_pin.bounds` allow.
    """
    _, _, steps = _steps(duration, dt)
    bounds.check(bounds.simulation(steps, nq, nv, continuous=continuous))
    return steps


def check_step(duration: Any, dt: Any) -> None:
    """Check a step ``dt`` and (unless None) a ``duration`` as a run would.

    Raises:
        ParameterError: As :func:`check_run_size`.
    """
    if duration is None:
        if not as_finite("dt", dt) > 0:
            raise ParameterError("dt", dt, "> 0 s")
        return
    _steps(duration, dt)


def _steps(duration: Any, dt: Any) -> tuple[float, float, int]:
    duration = as_finite("duration", duration)
    dt = as_finite("dt", dt)
    if duration <= 0:
        raise ParameterError("duration", duration, "> 0 s")
    if dt <= 0:
        raise ParameterError("dt", dt, "> 0 s")
    if dt > duration:
        raise ParameterError("dt", dt, f"<= duration ({duration:g} s)")
    ratio = duration / dt
    if not ratio <= MAX_STEPS + 0.5:
        raise ParameterError(
            "duration / dt",
            f"{ratio:.6g} steps",
            f"at most {MAX_STEPS} steps",
            hint="use a larger dt or a shorter duration",
        )
    return duration, dt, max(1, round(ratio))
