r"""The paper's experiment (Section V, Table II), with every assumption stated, and its variants.

What the paper gives: the Table I arm, :math:`q_d = 0.2 + 2\sin 2t` on each joint, "an
uncertainty on masses of the order ±10 %", uniform noise in ±1e-4 on the measured positions
and speeds, a fixed step of 1 ms in Simulink, and the gains β = 3, γ = 1.5, k1 = k2 = 35,
ρ = 0.9. What it does not give, and what we choose (:class:`PaperScenario` defaults):

* **initial state** q(0) = 0, q̇(0) = 0: the arm at rest, horizontal (Simulink's integrators
  start at zero unless told otherwise); the reference starts at 0.2 rad moving at 4 rad/s;
* **duration** 10 s;
* **mass error** +10 % on every link mass (the plant is heavier than the controller's model);
  the J_i of Table I (the motors' inertias) are not scaled;
* **plant**: Pinocchio ABA on :data:`~tsmc_pin.PAPER_URDF` with the scaled masses; the
  controller uses the closed form (19) (``model="closed-form"``, corrected) or Pinocchio on the
  nominal URDF (``model="pinocchio"``);
* **law** "derived" (see :mod:`tsmc_pin.controllers.tsmc`), **integrator** RK4 with
  zero-order-hold control at 1 kHz (see :mod:`tsmc_pin.simulation`), noise seed 0.

:func:`sensitivity` runs the variants of these choices; :func:`comparison` runs the
discontinuous TSMC (14) and computed torque on the same scenario; :func:`fit_initial_position`
finds the initial position at rest that would reproduce Table II.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .._validation import as_finite, as_vector, check_range
from ..controllers import CONTROLLERS, LAWS, Controller, controller_spec
from ..descriptions.resources import PAPER_URDF
from ..errors import ParameterError
from ..models import PaperModel, PinocchioModel
from ..models.base import DynamicsModel, FloatArray
from ..references import PAPER_REFERENCE
from ..result import Result
from ..scenario import Run
from ..simulation import CONTROLS, INTEGRATORS, SimulationOptions

logger = logging.getLogger(__name__)

#: Table II of the paper: IAE of joints 1, 2, 3.
PAPER_IAE: tuple[float, float, float] = (0.05503, 0.05513, 0.05502)
#: The TSMC gains of Section V (the defaults of :class:`~tsmc_pin.TSMC`).
PAPER_GAINS: dict[str, float] = controller_spec("tsmc").default_gains()
#: Gains of every registered controller on the paper arm: the paper's for the TSMC, our choice
#: for the others (the switching gain k of (14) equal to k1, a computed-torque PD critically
#: damped at 10 rad/s).
COMPARISON_GAINS: dict[str, dict[str, float]] = {
    name: spec.default_gains() for name, spec in CONTROLLERS.items()
}
MODELS: tuple[str, ...] = ("closed-form", "pinocchio")
PLANT_MODELS: tuple[str, ...] = ("pinocchio", "printed")

ModelChoice = Literal["closed-form", "pinocchio"]


@dataclass(frozen=True)
class PaperScenario:
    """Section V of the paper as a runnable object; every field is an assumption we state.

    Attributes:
        model: Controller model: ``"closed-form"`` (eq. 19, corrected) or ``"pinocchio"``.
        q0: Initial joint angles in [rad], scalar or per joint.
        v0: Initial joint speeds in [rad/s], scalar or per joint.
        duration: Simulated time in [s].
        dt: Fixed step and control period in [s].
        mass_scale: Factor on each link mass of the plant (scalar or per link).
        noise: Half-width of the uniform noise on measured q and q̇.
        seed: Seed of the noise.
        law: ``"derived"`` or ``"printed"`` form of the |ė| term.
        controller: ``"tsmc"`` (eq. 16), ``"tsmc-discontinuous"`` (eq. 14) or ``"ctc"``.
        integrator: ``"rk4"``, ``"euler"`` or ``"ode3"``.
        control: ``"zoh"`` (digital control held over each step) or ``"continuous"``
            (re-evaluated at every RK4 stage, like a continuous Simulink block).
        gains: Gains replacing the defaults of ``controller`` (name -> value).
        plant_model: ``"pinocchio"`` (default: ABA on the URDF) or ``"printed"``: the paper's
            eq. (19) as printed, typos included, as both plant and controller model (what a
            simulation coded from the paper would run).

    Raises:
        ParameterError: If a field is out of range (InvalidGainError for a gain, at build time).
    """

    model: ModelChoice = "closed-form"
    q0: float | Sequence[float] = 0.0
    v0: float | Sequence[float] = 0.0
    duration: float = 10.0
    dt: float = 1e-3
    mass_scale: float | Sequence[float] = 1.1
    noise: float = 1e-4
    seed: int | None = 0
    law: str = "derived"
    controller: str = "tsmc"
    integrator: str = "rk4"
    gains: dict[str, Any] | None = None
    control: str = "zoh"
    plant_model: str = "pinocchio"

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ParameterError("model", self.model, " or ".join(map(repr, MODELS)))
        if self.law not in LAWS:
            raise ParameterError("law", self.law, " or ".join(map(repr, LAWS)))
        spec = controller_spec(self.controller)
        if self.plant_model not in PLANT_MODELS:
            raise ParameterError("plant_model", self.plant_model, " or ".join(PLANT_MODELS))
        if self.control not in CONTROLS:
            raise ParameterError("control", self.control, " or ".join(CONTROLS))
        if self.integrator not in INTEGRATORS:
            raise ParameterError("integrator", self.integrator, " or ".join(INTEGRATORS))
        as_vector("q0", self.q0, 3, broadcast=True)
        as_vector("v0", self.v0, 3, broadcast=True)
        if as_finite("duration", self.duration) <= 0:
            raise ParameterError("duration", self.duration, "> 0 s")
        if not 0 < as_finite("dt", self.dt) <= self.duration:
            raise ParameterError("dt", self.dt, f"in (0, duration = {self.duration:g}] s")
        check_range("mass_scale", self.mass_scale, 3, low=0.0)
        check_range("noise", self.noise, 3, low=0.0, low_inclusive=True)
        spec.check_gain_names(self.gains or {}, "gains")

    # The pieces.

    @property
    def mass_scales(self) -> FloatArray:
        """The per-link mass factors of the plant."""
        return as_vector("mass_scale", self.mass_scale, 3, broadcast=True)

    def plant(self) -> DynamicsModel:
        """Pinocchio ABA on the paper URDF with the link masses scaled (J_i kept)."""

        if self.plant_model == "printed":
            return PaperModel("printed").with_mass_scale(self.mass_scales)

        return PinocchioModel.from_urdf(PAPER_URDF).with_mass_scale(self.mass_scales)

    def controller_model(self) -> DynamicsModel:
        """The nominal model the controller computes its law on."""

        if self.plant_model == "printed":
            return PaperModel("printed")
        if self.model == "closed-form":
            return PaperModel("corrected")
        return PinocchioModel.from_urdf(PAPER_URDF)

    def build_controller(self, model: DynamicsModel | None = None) -> Controller:
        """The controller with the scenario's gains, on ``model`` (default: the nominal one)."""
        model = self.controller_model() if model is None else model
        spec = controller_spec(self.controller)
        return spec.build(model, self.gains, self.law if spec.laws else None)

    def assumptions(self) -> dict[str, Any]:
        """Everything the run assumes, JSON-friendly (the ``assumptions`` of the replicate JSON)."""
        gains = {**controller_spec(self.controller).default_gains(), **(self.gains or {})}
        return {
            "q0": as_vector("q0", self.q0, 3, broadcast=True).tolist(),
            "v0": as_vector("v0", self.v0, 3, broadcast=True).tolist(),
            "duration": float(self.duration),
            "dt": float(self.dt),
            "mass_scale": self.mass_scales.tolist(),
            "inertia_scaled": False,
            "noise": float(
                np.max(check_range("noise", self.noise, 3, low=0.0, low_inclusive=True))
            ),
            "noise_distribution": "uniform in +-noise on measured q and dq/dt, every step",
            "seed": self.seed,
            "integrator": self.integrator,
            "control": "zero-order hold at 1/dt"
            if self.control == "zoh"
            else "continuous (re-evaluated at every RK4 stage)",
            "plant": "Pinocchio ABA on planar_3dof.urdf with scaled link masses"
            if self.plant_model == "pinocchio"
            else "eq. (19) as printed (typos included) with scaled link masses",
            "controller_model": self.model if self.plant_model == "pinocchio" else "printed",
            "controller": self.controller,
            "law": self.law,
            "gains": gains,
            "reference": "q_d = 0.2 + 2 sin(2t) rad on every joint",
            "iae": "trapezoidal integral of |q - q_d| on the true angles over [0, duration]",
        }

    def replace(self, **changes: Any) -> PaperScenario:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def build(self) -> Run:
        """The scenario as a :class:`~tsmc_pin.scenario.Run` (plant, controller, reference and
        options), like :meth:`tsmc_pin.scenario.Scenario.build` for any arm."""

        options = SimulationOptions(
            duration=float(self.duration),
            dt=float(self.dt),
            integrator=self.integrator,
            control=self.control,
            noise=self.noise,
            seed=self.seed,
            q0=self.q0,
            v0=self.v0,
        )
        return Run(
            scenario=self,
            model=PinocchioModel.from_urdf(PAPER_URDF),
            plant=self.plant(),
            controller=self.build_controller(),
            reference=PAPER_REFERENCE,
            options=options,
            controller_model=self.model if self.plant_model == "pinocchio" else "printed",
            mass_scale=self.mass_scales,
        )

    def run(self, progress: bool | float = False) -> Result:
        """Simulate the scenario. The result's metadata holds :meth:`assumptions`.

        Raises:
            SimulationDiverged: If the run diverges (with the partial result).
        """
        result = self.build().simulate(progress)
        result.metadata["assumptions"] = self.assumptions()
        result.metadata["paper_iae"] = list(PAPER_IAE)
        return result

    #: The name :class:`~tsmc_pin.scenario.Scenario` uses.
    simulate = run


def paper_scenario(model: ModelChoice = "closed-form", **changes: Any) -> PaperScenario:
    """The paper's experiment with our stated assumptions (see :class:`PaperScenario`).

    Args:
        model: Controller model, ``"closed-form"`` or ``"pinocchio"``.
        **changes: Any other field of :class:`PaperScenario` to change.
    """
    return PaperScenario(model=model, **changes)


def iae_ratio(iae: Sequence[float]) -> list[float]:
    """Our IAE divided by Table II's, per joint."""
    return [float(a) / b for a, b in zip(iae, PAPER_IAE)]


def iae_spread(iae: Sequence[float]) -> float:
    """(max − min) / mean of the per-joint IAE: 0.2 % for Table II."""
    values = np.asarray(iae, dtype=np.float64)
    return float((values.max() - values.min()) / values.mean())


#: The variants of the sensitivity table: (group, label, changes to the base scenario).
SENSITIVITY_VARIANTS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("baseline", "q0 = 0, v0 = 0, 10 s, masses +10 %, closed form", {}),
    ("initial state", "q0 = q_d(0) = 0.2, v0 = 0 (at rest on the reference)", {"q0": 0.2}),
    (
        "initial state",
        "q0 = 0.2, v0 = 4 (on the reference, e(0) = ė(0) = 0)",
        {"q0": 0.2, "v0": 4.0},
    ),
    ("initial state", "q0 = 0, v0 = 4 (e(0) = -0.2, ė(0) = 0)", {"v0": 4.0}),
    ("duration", "2 s", {"duration": 2.0}),
    ("duration", "3 s", {"duration": 3.0}),
    ("duration", "5 s", {"duration": 5.0}),
    ("duration", "20 s", {"duration": 20.0}),
    ("mass error", "-10 % on every link", {"mass_scale": 0.9}),
    ("mass error", "+10 %, -10 %, +10 % (links 1, 2, 3)", {"mass_scale": (1.1, 0.9, 1.1)}),
    ("mass error", "none (nominal plant)", {"mass_scale": 1.0}),
    (
        "mass error",
        "none, on the reference (q0 = 0.2, v0 = 4)",
        {"mass_scale": 1.0, "q0": 0.2, "v0": 4.0},
    ),
    ("controller model", "Pinocchio instead of the closed form", {"model": "pinocchio"}),
    ("law", "printed |ė|^(2-γ) term", {"law": "printed"}),
    (
        "model as printed",
        "eq. (19) with its typos as plant and controller model",
        {"plant_model": "printed"},
    ),
    ("model as printed", "same, printed law too", {"plant_model": "printed", "law": "printed"}),
    ("integrator", "semi-implicit Euler", {"integrator": "euler"}),
    (
        "integrator",
        "control re-evaluated at every RK4 stage (continuous block)",
        {"control": "continuous"},
    ),
    ("integrator", "Bogacki-Shampine (Simulink's ode3), torque held", {"integrator": "ode3"}),
    (
        "integrator",
        "ode3, control re-evaluated at every stage",
        {"integrator": "ode3", "control": "continuous"},
    ),
    ("combination", "q0 = 0.2, v0 = 0, 5 s (closest natural match)", {"q0": 0.2, "duration": 5.0}),
    ("noise", "noise seed 1", {"seed": 1}),
    ("noise", "no noise", {"noise": 0.0}),
    # What decides the spread: only a nominal plant with the law at every stage reaches 0.2 %.
    (
        "spread",
        "nominal plant, q0 = 0.1379 at rest (fit of the mean)",
        {"mass_scale": 1.0, "q0": 0.1379},
    ),
    (
        "spread",
        "per-stage control (Simulink continuous block), nominal plant",
        {"control": "continuous", "mass_scale": 1.0},
    ),
    (
        "spread",
        "per-stage control, nominal plant, q0 = 0.1389 at rest (fit of the mean)",
        {"control": "continuous", "mass_scale": 1.0, "q0": 0.1389},
    ),
    (
        "spread",
        "ode3, per-stage control, nominal plant",
        {"integrator": "ode3", "control": "continuous", "mass_scale": 1.0},
    ),
    (
        "spread",
        "semi-implicit Euler (one stage: held = per stage), nominal plant",
        {"integrator": "euler", "mass_scale": 1.0},
    ),
    (
        "spread",
        "per-stage control, masses +0.1 %",
        {"control": "continuous", "mass_scale": 1.001},
    ),
    (
        "spread",
        "per-stage control, masses -10 %, +10 %, +10 % (narrowest +-10 % corner)",
        {"control": "continuous", "mass_scale": (0.9, 1.1, 1.1)},
    ),
)


def sensitivity(
    base: PaperScenario | None = None,
    variants: Sequence[tuple[str, str, dict[str, Any]]] = SENSITIVITY_VARIANTS,
) -> list[dict[str, Any]]:
    """IAE of the paper scenario under each variant of its assumptions.

    Returns:
        One row per variant: ``group``, ``label``, ``changes``, ``iae`` (per joint),
        ``ratio`` (ours / Table II per joint), ``spread`` (:func:`iae_spread`) and
        ``max_abs_error_final``.
    """
    base = paper_scenario() if base is None else base
    rows = []
    for group, label, changes in variants:
        result = base.replace(**changes).run()
        iae = result.iae().tolist()
        rows.append(
            {
                "group": group,
                "label": label,
                "changes": dict(changes),
                "iae": iae,
                "ratio": iae_ratio(iae),
                "spread": iae_spread(iae),
                "max_abs_error_final": result.max_abs_error_final().tolist(),
            }
        )
        logger.info("sensitivity %s / %s: IAE %s", group, label, iae)
    return rows


def fit_initial_position(
    base: PaperScenario | None = None, *, low: float = 0.0, high: float = 0.2, iterations: int = 20
) -> dict[str, Any]:
    """The common initial angle at rest (q0 = c, v0 = 0) whose mean IAE equals Table II's.

    Bisection on ``c`` in [low, high], all else as in ``base`` (default: the nominal plant,
    where the joints' error dynamics decouple, as Table II's near-equal joints suggest).

    Returns:
        ``q0``, the ``iae`` there, and ``bracket`` (the mean IAE at ``low`` and ``high``);
        ``q0`` is None when Table II's mean is outside the bracket.
    """
    base = paper_scenario(mass_scale=1.0) if base is None else base
    target = float(np.mean(PAPER_IAE))

    def mean_iae(c: float) -> float:
        return float(np.mean(base.replace(q0=c, v0=0.0).run().iae()))

    f_low, f_high = mean_iae(low) - target, mean_iae(high) - target
    bracket = [f_low + target, f_high + target]
    if f_low * f_high > 0:
        return {"q0": None, "iae": None, "bracket": bracket}
    a, b = low, high
    for _ in range(iterations):
        mid = 0.5 * (a + b)
        f_mid = mean_iae(mid) - target
        if f_mid * f_low <= 0:
            b = mid
        else:
            a, f_low = mid, f_mid
    c = 0.5 * (a + b)
    return {
        "q0": c,
        "iae": base.replace(q0=c, v0=0.0).run().iae().tolist(),
        "bracket": bracket,
    }


def comparison(
    base: PaperScenario | None = None, settling_tolerance: float = 0.05
) -> list[dict[str, Any]]:
    """TSMC (16), discontinuous TSMC (14) and computed torque on the same scenario.

    Args:
        base: The scenario (default: :func:`paper_scenario`).
        settling_tolerance: Settling band in [rad] (default 2.5 % of the 2 rad amplitude).

    Returns:
        One row per controller with ``iae``, ``settling_time``, ``torque_max``,
        ``chattering`` (total variation of tau over the run), ``chattering_second_half`` (over
        the second half, without the transient) and ``max_abs_error_final``, per joint.
    """
    base = paper_scenario() if base is None else base
    rows = []
    for name in CONTROLLERS:
        result = base.replace(controller=name, gains=None).run()
        rows.append(
            {
                "controller": name,
                "gains": COMPARISON_GAINS[name],
                "iae": result.iae().tolist(),
                "settling_time": result.settling_time(settling_tolerance).tolist(),
                "settling_tolerance": settling_tolerance,
                "torque_max": result.torque_max().tolist(),
                "chattering": result.chattering().tolist(),
                "chattering_second_half": result.chattering(0.5 * result.duration).tolist(),
                "max_abs_error_final": result.max_abs_error_final().tolist(),
            }
        )
    return rows


def sensitivity_study(base: PaperScenario | None = None) -> dict[str, Any]:
    """:func:`sensitivity`, and the initial angle at rest that fits Table II's mean IAE on the
    nominal plant with the torque held and with the law per stage
    (``tsmc-pin replicate --sensitivity``).

    Returns:
        ``{"rows": sensitivity(base), "fit_initial_position": ...,
        "fit_initial_position_continuous": ...}``; each fit as
        :func:`fit_initial_position` returns it, with its ``spread`` when it found one.
    """
    base = paper_scenario() if base is None else base
    study: dict[str, Any] = {"rows": sensitivity(base)}
    for key, control in (
        ("fit_initial_position", "zoh"),
        ("fit_initial_position_continuous", "continuous"),
    ):
        fit = fit_initial_position(base.replace(mass_scale=1.0, control=control))
        if fit["q0"] is not None:
            fit["spread"] = iae_spread(fit["iae"])
        study[key] = fit
    return study
