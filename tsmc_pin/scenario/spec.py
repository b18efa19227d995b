"""One run, described once: :class:`Scenario` (what to simulate) and :class:`Run` (built).

Every way of asking for a run builds a :class:`Scenario`: the ``simulate`` command's options,
a scenario TOML file (:mod:`tsmc_pin.scenario.files`), the ``view`` command's default run, the
per-sample runs of a sweep (:mod:`tsmc_pin.sweep`). :meth:`Scenario.build` loads the arm and
returns a :class:`Run` (the plant, the controller, the reference, the
:class:`~tsmc_pin.simulation.SimulationOptions`), and :meth:`Run.simulate` runs it. Values left
unset take the defaults of the scenario's *preset*:

========================  ========================================  =====================
unset value               ``preset="paper"`` (the paper's arm)      ``preset="arm"``
========================  ========================================  =====================
controller model          the closed form (eq. 19; Pinocchio when   Pinocchio
                          joints are locked)
reference                 q_d = 0.2 + 2 sin 2t on every joint        the arm's default
                                                                    sinusoid (inside its
                                                                    limits)
gains                     the paper's (Section V)                   ``arm_gains`` of the
                                                                    controller (TSMC: β 0.5,
                                                                    k1 = k2 = 300)
duration                  10 s                                      5 s; a reference that
                                                                    ends (a move, waypoints,
                                                                    a file): its end + 0.5 s
plant mass scale          1.1 on every link                         1
noise                     1e-4                                      0
q0, v0                    0, 0 (for a sinusoid; any other kind of   the reference's start
                          reference: its start)
========================  ========================================  =====================
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import simulation
from .._validation import as_finite, check_range
from ..controllers import controller_spec
from ..controllers.base import Controller
from ..descriptions.resources import PAPER_URDF
from ..descriptions.xacro_files import check_xacro_args
from ..errors import InvalidGainError, ParameterError, TsmcPinError
from ..models import PaperModel, PinocchioModel
from ..models.base import DynamicsModel
from ..references import PAPER_REFERENCE, Reference, Sinusoid, build_reference
from ..references.arm import default_reference
from ..references.checks import check_reference_limits, check_reference_torques
from ..result import Result
from ..simulation import (
    CONTROLS,
    MAX_NOISE,
    Plant,
    SimulationOptions,
    as_plant,
    check_run_size,
    check_step,
)
from ..simulation.integrators import SCHEMES
from . import defaults
from .plant import PlantSpec

#: The presets of unset values (see the module docstring).
PRESETS: tuple[str, ...] = ("arm", "paper")
#: The nominal models a controller can compute its law on.
CONTROLLER_MODELS: tuple[str, ...] = ("pinocchio", "closed-form")
#: How a reference that needs more torque than the limits is met: refused, warned about, or
#: not checked.
TORQUE_CHECKS: tuple[str, ...] = ("refuse", "warn", "off")
#: Keys of a sinusoid reference table.
SINUSOID_KEYS: tuple[str, ...] = ("offset", "amplitude", "omega", "phase")

#: The paper's Section V values of the ``"paper"`` preset.
PAPER_DEFAULTS: Mapping[str, Any] = {
    "duration": 10.0,
    "mass_scale": 1.1,
    "noise": 1e-4,
    "q0": 0.0,
    "v0": 0.0,
}


@dataclass(frozen=True)
class Scenario:
    """What one closed-loop run simulates (see the module docstring for the defaults).

    Attributes:
        urdf: The arm's description file; None for the paper's arm.
        package_dirs: Folders that contain the packages of ``package://`` files.
        xacro_args: A xacro file's ``<xacro:arg>`` values, name -> value (``NAME:=VALUE``).
        locked_joints: Joints to lock, name -> position in [rad] or [m].
        controller: A registered controller (:data:`tsmc_pin.controllers.CONTROLLERS`).
        law: ``"derived"`` or ``"printed"`` (the TSM controllers); None: the controller's own.
        gains: Gains that replace the defaults, by name (scalar or one per joint).
        controller_model: ``"pinocchio"`` or ``"closed-form"`` (the paper's arm only); None:
            the preset's.
        reference: The reference's parameters: ``offset``, ``amplitude``, ``omega``, ``phase`` of
            a :class:`~tsmc_pin.Sinusoid`, or a table with a ``kind`` of
            :data:`tsmc_pin.references.REFERENCES`, or a built
            :class:`~tsmc_pin.references.Reference`; None: the preset's. Any but the paper
            preset's own is checked against the joint limits (:attr:`reference_limits`).
        reference_limits: ``"refuse"`` or ``"clip"`` a reference that leaves the joint limits.
        duration: Simulated time in [s]; None: the preset's.
        dt: Step and control period in [s].
        integrator: ``"rk4"``, ``"euler"`` or ``"ode3"``.
        control: ``"zoh"`` (held over each step, as on a robot) or ``"continuous"``.
        torque_limits: ``"urdf"`` (the description's efforts), a number, one per joint, or None.
        torque_check: With torque limits, a reference whose inverse dynamics needs more is
            ``"refuse"``-d, warned about (``"warn"``: :attr:`Run.warnings`), or not checked.
        q0: Initial joint positions (tangent coordinates); None: the preset's.
        v0: Initial joint speeds; None: the preset's.
        mass_scale: Plant mass factors (:func:`~tsmc_pin.scenario.defaults.mass_scales`:
            a factor, one per link, ``{link: factor}`` or ``"p%"``); None: the preset's.
        scale_inertia: Scale each link's rotational inertia with its mass too.
        noise: Half-width of the uniform measurement noise on q and q̇; None: the preset's.
        seed: Seed of the noise and of random mass factors.
        preset: ``"arm"`` or ``"paper"``: the defaults of unset values.
        plant: The plant's engine and what it adds (:class:`~tsmc_pin.scenario.plant.PlantSpec`,
            or what :meth:`PlantSpec.from_value` reads: ``"mujoco"``, a
            :class:`~tsmc_pin.simulation.MujocoOptions`, a ``[plant]`` table); None: Pinocchio's
            ABA on the description with the plant's mass scales.

    Raises:
        ParameterError: If a value is refused (InvalidGainError for a gain, when built).
    """

    urdf: str | Path | None = None
    package_dirs: tuple[str | Path, ...] = ()
    xacro_args: Mapping[str, str] = field(default_factory=dict)
    locked_joints: Mapping[str, float] = field(default_factory=dict)
    controller: str = "tsmc"
    law: str | None = "derived"
    gains: Mapping[str, Any] = field(default_factory=dict)
    controller_model: str | None = None
    reference: Mapping[str, Any] | Reference | None = None
    reference_limits: str = "refuse"
    duration: float | None = None
    dt: float = 1e-3
    integrator: str = "rk4"
    control: str = "zoh"
    torque_limits: Any = None
    torque_check: str = "refuse"
    q0: Any = None
    v0: Any = None
    mass_scale: Any = None
    scale_inertia: bool = False
    noise: float | None = None
    seed: int = 0
    preset: str = "arm"
    plant: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "plant", PlantSpec.from_value(self.plant))
        spec = controller_spec(self.controller)
        spec.check_gain_names(self.gains, "gain")
        if self.law is not None and spec.laws and self.law not in spec.laws:
            spec.check_law(self.law)
        if self.preset not in PRESETS:
            raise ParameterError("preset", self.preset, " or ".join(map(repr, PRESETS)))
        if self.controller_model not in (None, *CONTROLLER_MODELS):
            raise ParameterError(
                "controller_model", self.controller_model, " or ".join(map(repr, CONTROLLER_MODELS))
            )
        if self.reference_limits not in ("refuse", "clip"):
            raise ParameterError("reference_limits", self.reference_limits, "'refuse' or 'clip'")
        if self.torque_check not in TORQUE_CHECKS:
            raise ParameterError(
                "torque_check", self.torque_check, " or ".join(map(repr, TORQUE_CHECKS))
            )
        if self.preset == "paper" and self.urdf is not None:
            raise ParameterError("preset", "paper", "'arm' for an arm other than the paper's")
        check_step(self.duration, self.dt)
        if self.integrator not in SCHEMES:
            raise ParameterError("integrator", self.integrator, " or ".join(map(repr, SCHEMES)))
        if self.control not in CONTROLS:
            raise ParameterError("control", self.control, " or ".join(map(repr, CONTROLS)))
        if self.noise is not None:
            check_range(
                "noise", self.noise, 1, low=0.0, high=MAX_NOISE, low_inclusive=True,
                high_inclusive=True,
            )  # fmt: skip
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError("seed", self.seed, "an integer >= 0")
        for name, value in self.locked_joints.items():
            as_finite(f"locked joint {name}", value)
        if isinstance(self.package_dirs, (str, bytes)) or not all(
            isinstance(folder, (str, Path)) for folder in self.package_dirs
        ):
            raise ParameterError("package_dirs", self.package_dirs, "a list of folders")
        object.__setattr__(self, "xacro_args", check_xacro_args(self.xacro_args))

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (checked again)."""
        return dataclasses.replace(self, **changes)

    # The values the preset fills in.

    @property
    def description(self) -> Path:
        """The description file (the paper's arm when :attr:`urdf` is None)."""
        return Path(self.urdf) if self.urdf is not None else PAPER_URDF

    def resolved_controller_model(self) -> str:
        """``"pinocchio"`` or ``"closed-form"``: the given one, or the preset's.

        Raises:
            ParameterError: For the closed form on another arm, or with locked joints.
        """
        if self.controller_model is None:
            paper = self.preset == "paper" and not self.locked_joints
            return "closed-form" if paper else "pinocchio"
        if self.controller_model == "closed-form":
            if self.urdf is not None or self.preset != "paper":
                raise ParameterError(
                    "controller_model",
                    "closed-form",
                    "pinocchio for this arm (the closed form is the paper arm's)",
                )
            if self.locked_joints:
                raise ParameterError(
                    "controller_model", "closed-form", "pinocchio when joints are locked"
                )
        return self.controller_model

    def resolved_duration(self) -> float:
        """The simulated time in [s]: the given one, or the preset's."""
        return float(self._or_preset("duration", defaults.DEFAULT_DURATION))

    def _or_preset(self, name: str, arm: Any) -> Any:
        """The field ``name``, or when unset the ``"paper"`` preset's value or ``arm``."""
        value = getattr(self, name)
        if value is not None:
            return value
        return PAPER_DEFAULTS[name] if self.preset == "paper" else arm

    def _start(self, name: str, reference: Reference) -> Any:
        """``q0`` or ``v0``: the field, or when unset the paper preset's rest for a sinusoid
        (the paper's kind of reference), else None: the reference's start. A move, waypoints,
        a task-space path or a recorded file starts where it begins, on any arm."""
        value = getattr(self, name)
        if value is not None or self.preset != "paper" or not isinstance(reference, Sinusoid):
            return value
        return PAPER_DEFAULTS[name]

    # Building.

    def load_model(self) -> PinocchioModel:
        """The arm as described, with its locked joints.

        Raises:
            UrdfError: If the description is refused.
        """
        return PinocchioModel.from_file(
            self.description,
            list(self.package_dirs) or None,
            dict(self.locked_joints) or None,
            dict(self.xacro_args) or None,
        )

    def build(self, model: PinocchioModel | None = None) -> Run:
        """Load the arm (or use ``model``, already loaded from :attr:`urdf`) and assemble the run.

        Raises:
            UrdfError: If the description cannot be loaded as asked.
            ParameterError: If the reference leaves the joint limits (``"refuse"``), needs more
                torque than the limits (``torque_check="refuse"``), or a value is refused.
            ResourceLimitError: If the run needs more memory or time than allowed.
        """
        paper = self.preset == "paper"
        model_choice = self.resolved_controller_model()
        model = self.load_model() if model is None else model
        duration = self.resolved_duration()
        continuous = self.control == "continuous"
        check_run_size(model.nq, model.nv, duration, self.dt, continuous=continuous)
        reference = self._reference(model, duration)
        end = float(getattr(reference, "duration", math.inf))
        if self.duration is None and math.isfinite(end):  # the whole move, and a settling
            try:  # before the ceil: a reference of 1e308 s overflows it
                check_step(end + defaults.SETTLE_TIME, self.dt)
            except ParameterError as err:
                raise ParameterError(
                    "the reference's duration",
                    f"{end:.6g} s",
                    f"a run (it and {defaults.SETTLE_TIME:g} s to settle) of {err.allowed}",
                    hint="shorten the reference (end_time, its limits), or give the duration",
                ) from None
            duration = math.ceil((end + defaults.SETTLE_TIME) / self.dt - 1e-9) * float(self.dt)
            check_run_size(model.nq, model.nv, duration, self.dt, continuous=continuous)
        spec = controller_spec(self.controller)
        cmodel: DynamicsModel = PaperModel("corrected") if model_choice == "closed-form" else model
        controller = spec.build(cmodel, self.gains, self.law if spec.laws else None, arm=not paper)
        scale: Any = PAPER_DEFAULTS["mass_scale"] if paper else 1.0
        if self.mass_scale is not None:
            scale = defaults.mass_scales(model, self.mass_scale, seed=self.seed)
        plant = self.plant.build(model.with_mass_scale(scale, scale_inertia=self.scale_inertia))
        limits = self.torque_limits
        if isinstance(limits, str):
            if limits != "urdf":
                raise ParameterError("torque_limits", limits, "'urdf', a number or one per joint")
            limits = defaults.torque_limits_from_urdf(model)
        warnings: list[str] = []
        if limits is not None and self.torque_check != "off":
            try:
                check_reference_torques(model, reference, duration, torque_limits=limits)
            except ParameterError as err:
                if self.torque_check == "refuse":
                    raise
                warnings.append(f"the torque limits will clip: {err}")
        options = SimulationOptions(
            duration=duration,
            dt=float(self.dt),
            integrator=self.integrator,
            control=self.control,
            noise=float(self._or_preset("noise", 0.0)),
            seed=self.seed,
            torque_limits=limits,
            q0=self._start("q0", reference),
            v0=self._start("v0", reference),
        )
        as_plant(plant).check(options)  # an integrator or control the plant cannot honour
        return Run(
            self, model, plant, controller, reference, options, model_choice, scale,
            warnings=tuple(warnings),
        )  # fmt: skip

    def _reference(self, model: PinocchioModel, duration: float) -> Any:
        if self.reference is None:
            if self.preset == "paper":
                return PAPER_REFERENCE
            return default_reference(model)
        if isinstance(self.reference, Reference):
            try:
                np.broadcast_to(np.asarray(self.reference(0.0)[0], dtype=np.float64), (model.nv,))
            except ValueError:
                raise ParameterError(
                    "reference", self.reference, f"scalars or {model.nv} values per parameter"
                ) from None
            return check_reference_limits(
                model,
                self.reference,
                duration,
                mode=self.reference_limits,  # type: ignore[arg-type]
            )
        table = dict(self.reference)
        if "kind" in table:
            return build_reference(model, table, duration=duration)
        unknown = sorted(set(table) - set(SINUSOID_KEYS))
        if unknown:
            raise ParameterError("reference key", unknown, ", ".join(SINUSOID_KEYS))
        reference = Sinusoid(**table)
        if reference.size not in (None, model.nv):
            raise ParameterError("reference", table, f"scalars or {model.nv} values per key")
        return check_reference_limits(model, reference, duration, mode=self.reference_limits)  # type: ignore[arg-type]

    def simulate(self, progress: bool | float = False) -> Result:
        """Build and simulate (see :meth:`build` and :meth:`Run.simulate`)."""
        return self.build().simulate(progress)

    # The older name of this method, kept: a scenario file's ``run()``.
    run = simulate


@dataclass(frozen=True, eq=False)
class Run:
    """A built :class:`Scenario`: everything :func:`tsmc_pin.simulation.run` takes.

    Attributes:
        scenario: What it was built from (a :class:`Scenario`, or the paper's
            :class:`~tsmc_pin.PaperScenario`).
        model: The arm as described (nominal, locks applied): its names, limits, visuals.
        plant: The "true" dynamics: the model with the plant's mass scales, or a
            :class:`~tsmc_pin.simulation.Plant` of another engine built from it (MuJoCo).
        controller: The controller, on its nominal model.
        reference: ``ref(t) -> (x, v, a)``.
        options: The simulation settings.
        controller_model: ``"pinocchio"`` or ``"closed-form"``.
        mass_scale: The plant's mass factors (1.0 when unscaled).
        disturbance: ``d(t) -> (nv,)`` added to the plant's input, or None.
        warnings: What the user should know before it runs (``torque_check="warn"``).
    """

    scenario: Any
    model: PinocchioModel
    plant: DynamicsModel | Plant
    controller: Controller
    reference: Any
    options: SimulationOptions
    controller_model: str
    mass_scale: Any = 1.0
    disturbance: Callable[[float], Any] | None = None
    warnings: tuple[str, ...] = ()

    def simulate(self, progress: bool | float = False) -> Result:
        """Simulate the run.

        Raises:
            SimulationDiverged: If the run diverges (with the partial result).
            RunInterrupted: On Ctrl-C (with the samples done).
        """
        return simulation.simulate(  # the one entry point (tests and tools may wrap it)
            self.plant,
            self.controller,
            self.reference,
            disturbance=self.disturbance,
            progress=progress,
            **self.kwargs,
        )

    @property
    def plant_model(self) -> DynamicsModel:
        """The plant's model (its sizes, names, masses and description files)."""
        return as_plant(self.plant).model

    def replace(self, **changes: Any) -> Run:
        """A copy with some parts changed (e.g. another plant, controller or options)."""
        return dataclasses.replace(self, **changes)

    @property
    def kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`tsmc_pin.simulate` besides the first three."""
        o = self.options
        return {
            "duration": o.duration,
            "dt": o.dt,
            "q0": o.q0,
            "v0": o.v0,
            "noise": o.noise,
            "seed": o.seed,
            "integrator": o.integrator,
            "control": o.control,
            "torque_limits": o.torque_limits,
        }

    def __getitem__(self, key: str) -> Any:
        """Mapping access to the parts, as :meth:`Scenario.build` returned them before it
        returned a :class:`Run`: ``run["plant"]``, ``run["kwargs"]``, ``run["model"]`` (the
        controller model's name), ``run["mass_scale"]``..."""
        if key == "model":
            return self.controller_model
        if key in ("plant", "controller", "reference", "mass_scale", "kwargs"):
            return getattr(self, key)
        raise KeyError(key)


def renamed(error: TsmcPinError, names: Mapping[str, str]) -> TsmcPinError:
    """``error`` with the field it names renamed for the caller's vocabulary (``"dt"`` ->
    ``"--dt"`` on the command line, ``"[simulation] dt"`` in a file); others as they are."""
    if type(error) in (ParameterError, InvalidGainError) and error.name in names:  # type: ignore[attr-defined]
        error = type(error)(names[error.name], error.value, error.allowed, error.hint)  # type: ignore[attr-defined]
    return error


__all__: Sequence[str] = ("PRESETS", "Run", "Scenario", "renamed")
