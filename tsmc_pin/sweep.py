r"""Robustness sweeps: Monte Carlo over the plant's uncertainty and grids over the gains.

A sweep runs one closed-loop simulation per *run*. The runs are the product of

* the **gain grid** (:attr:`SweepConfig.grid`, every combination of the listed values, on top of
  the base gains :attr:`SweepConfig.gains`), one *point* per combination, and
* the **Monte Carlo samples** (:attr:`SweepConfig.samples`): for sample ``j`` a plant whose link
  masses are scaled by factors uniform in :attr:`SweepConfig.mass_scale`, a measurement-noise
  seed, and a sinusoidal disturbance torque per joint
  :math:`d_i(t) = A_i \sin(\omega_i t + \varphi_i)` with :math:`A_i` uniform in
  :attr:`SweepConfig.disturbance` [N m], :math:`\omega_i` uniform in
  :attr:`SweepConfig.disturbance_omega` [rad/s] and :math:`\varphi_i` uniform in
  :math:`[0, 2\pi)`;

plus, per point, one *nominal* run (``sample = -1``): the nominal plant, no noise, no
disturbance.

**Seeding.** Sample ``j`` draws its uncertainty from
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(j,)))``, the ``j``-th child of
``SeedSequence(seed).spawn(...)``, in a fixed order (mass scales, noise seed, disturbance
amplitudes, frequencies, phases). A run's numbers therefore depend only on ``(seed, j)`` and
the gains, never on which process or machine ran it or in which order: one worker, all local
cores and a Dask cluster give identical tables. Every grid point sees the same ``samples``
plants (common random numbers), so gain points are compared on equal terms.

**Where runs execute.** ``workers=1`` runs in this process; more workers use a
:class:`concurrent.futures.ProcessPoolExecutor` (``spawn`` start method; each worker builds its
own Pinocchio models from the configuration, nothing Pinocchio is pickled); a ``scheduler``
address (``tcp://HOST:PORT``) or :class:`distributed.Client` sends the runs to a Dask cluster
(the workers need ``tsmc_pin`` installed). Only a row of summary numbers travels back per run,
unless :attr:`SweepConfig.keep_trajectories` asks for the arrays too.

**Interruption.** Ctrl-C (``tsmc-pin sweep`` treats SIGTERM alike) stops the sweep: the runs not
started are cancelled, the worker processes are killed (a run in progress is lost) and reaped,
and :class:`SweepInterrupted` (a :class:`KeyboardInterrupt`) carries the finished runs as a
partial :class:`SweepResult`; ``tsmc-pin sweep`` saves it and exits with status 130 (143 for
SIGTERM). Workers ignore SIGINT and SIGTERM (the parent decides) and exit by themselves when
the parent is gone, even if it was killed with SIGKILL.

**Pluggable runs.** :func:`run_sweep` calls ``runner(config, task) -> RunOutput`` for every
task; the default :func:`run_simulation` simulates. Any picklable module-level function with
that signature can take its place (for instance a cheaper surrogate).
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import logging
import math
import os
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import schema
from .errors import ParameterError, RunInterrupted, SimulationDiverged
from .models.base import FloatArray

logger = logging.getLogger(__name__)

#: Controllers a sweep can build, with the gains each accepts.
CONTROLLER_GAINS: dict[str, tuple[str, ...]] = {
    "tsmc": ("beta", "gamma", "k1", "k2", "rho"),
    "tsmc-discontinuous": ("beta", "gamma", "k"),
    "ctc": ("kp", "kd"),
}
#: Models the controller can compute its law on.
CONTROLLER_MODELS: tuple[str, ...] = ("pinocchio", "closed-form")
#: Percentiles reported by :meth:`SweepResult.summary`.
PERCENTILES: tuple[float, ...] = (50.0, 90.0, 95.0, 99.0)
#: How long to try to reach a Dask scheduler before giving up.
DASK_CONNECT_TIMEOUT = "10s"
#: Number of the nominal run of each grid point in the ``sample`` column.
NOMINAL = -1
_NOMINAL_KEY = 2**32 - 1

# The keys a TOML configuration may use, per table, as key -> (SweepConfig field, type); the
# tables [gains] and [grid] take any gain name (checked by SweepConfig).
_TABLES: dict[str, dict[str, tuple[str, dict[str, Any]]]] = {
    "sweep": {
        "name": ("name", schema.STRING),
        "samples": ("samples", schema.INTEGER),
        "seed": ("seed", schema.INTEGER),
        "nominal": ("nominal", schema.BOOLEAN),
        "keep_trajectories": ("keep_trajectories", schema.BOOLEAN),
    },
    "model": {
        "urdf": ("urdf", schema.PATH),
        "package_dirs": ("package_dirs", schema.PATHS),
        "controller_model": ("controller_model", schema.STRING),
        "scale_inertia": ("scale_inertia", schema.BOOLEAN),
    },
    "controller": {"name": ("controller", schema.STRING), "law": ("law", schema.STRING)},
    "simulation": {
        "duration": ("duration", schema.NUMBER),
        "dt": ("dt", schema.NUMBER),
        "integrator": ("integrator", schema.STRING),
        "torque_limits": ("torque_limits", schema.NUMBER),
        "q0": ("q0", schema.NUMBERS),
        "v0": ("v0", schema.NUMBERS),
    },
    "reference": {
        "offset": ("offset", schema.NUMBERS),
        "amplitude": ("amplitude", schema.NUMBERS),
        "omega": ("omega", schema.NUMBERS),
        "phase": ("phase", schema.NUMBERS),
    },
    "uncertainty": {
        "mass_scale": ("mass_scale", schema.RANGE),
        "noise": ("noise", schema.NUMBER),
        "disturbance": ("disturbance", schema.RANGE),
        "disturbance_omega": ("disturbance_omega", schema.RANGE),
    },
}


def _schema() -> dict[str, Any]:
    """The JSON Schema of a sweep file (:mod:`tsmc_pin.schema`)."""
    tables = {t: {k: kind for k, (_, kind) in keys.items()} for t, keys in _TABLES.items()}
    tables["controller"].update({gain: schema.NUMBERS for gain in sorted(_all_gains())})
    return schema.table_schema(
        tables, open_tables={"gains": schema.NUMBERS, "grid": schema.NUMBERS}
    )


def _field_name(table: str, key: str) -> str:
    """How the messages call a field of a sweep file: its SweepConfig name, ``gain 'k1'``."""
    if table == "gains" or (table == "controller" and key not in _TABLES["controller"]):
        return f"gain {key!r}"
    if table == "grid":
        return f"grid {key!r}"
    return _TABLES[table][key][0]


def _is_number(value: Any) -> bool:
    """A real number, not a boolean (``True`` is not 1 here)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _interval(
    name: str, value: Any, *, low: float, strict_low: bool = False
) -> tuple[float, float]:
    """A (low, high) range from a number (fixed value) or a two-element list."""
    if _is_number(value):
        pair = (float(value), float(value))
    elif isinstance(value, (list, tuple)) and len(value) == 2:
        try:
            pair = (float(value[0]), float(value[1]))
        except (TypeError, ValueError):
            raise ParameterError(name, value, "a number or [low, high]") from None
    else:
        raise ParameterError(name, value, "a number or [low, high]")
    if not all(math.isfinite(x) for x in pair) or pair[0] > pair[1]:
        raise ParameterError(name, value, "finite [low, high] with low <= high")
    if pair[0] < low or (strict_low and pair[0] <= low):
        raise ParameterError(name, value, f"values {'>' if strict_low else '>='} {low:g}")
    return pair


@dataclass(frozen=True)
class SweepConfig:
    """What a sweep simulates and how it perturbs the plant (all fields have paper defaults).

    Attributes:
        name: A label for the outputs; it names the default output folder, so it must be a
            plain file name (see :func:`tsmc_pin.outputs.check_file_name`).
        urdf: URDF of the arm, or None for the paper's 3-DOF arm.
        package_dirs: Folders holding the packages of ``package://`` URIs.
        controller: ``"tsmc"``, ``"tsmc-discontinuous"`` or ``"ctc"``.
        controller_model: ``"pinocchio"`` (any arm) or ``"closed-form"`` (eq. 19; paper arm only)
            for the nominal model the law is computed on. The plant is always Pinocchio.
        law: ``"derived"`` or ``"printed"`` form of the TSMC's |ė| term.
        gains: Base gains, by name (scalar or one value per joint); unset gains take the
            controller's defaults (the paper's for TSMC).
        grid: Gain name -> values; the sweep runs every combination (empty: the base gains only).
        samples: Monte Carlo samples per grid point, >= 0.
        seed: Root seed of every draw.
        duration: Simulated time per run in [s].
        dt: Step (control period) in [s].
        integrator: ``"rk4"`` or ``"euler"``.
        torque_limits: Largest |tau| in [N m], or None.
        q0: Initial joint positions in [rad] (a scalar or one per joint), or None to start on
            the reference.
        v0: Initial joint speeds in [rad/s], or None to start with the reference's speed.
        offset: Reference offset in [rad]: the reference is ``offset + amplitude sin(omega t +
            phase)`` per joint. Unset values come from the paper's ``0.2 + 2 sin 2t`` on the
            paper arm, and from :func:`tsmc_pin.defaults.default_reference` (inside the joint
            limits) on any other arm.
        amplitude: Reference amplitude in [rad].
        omega: Reference angular frequency in [rad/s].
        phase: Reference phase in [rad].
        mass_scale: Range ``(low, high)`` of the uniform per-link mass factor (paper: +-10 %).
        scale_inertia: Also scale each link's rotational inertia with its mass.
        noise: Half-width of the uniform measurement noise on q and q̇ (paper: 1e-4).
        disturbance: Range [N m] of the disturbance amplitude per joint ((0, 0): none).
        disturbance_omega: Range [rad/s] of the disturbance frequency per joint.
        nominal: Also run the nominal plant (no noise, no disturbance) once per grid point.
        keep_trajectories: Send every run's arrays back (memory: see ``docs/performance.md``).

    Raises:
        ParameterError: If a value is out of range or a gain is unknown to the controller.
    """

    name: str = "sweep"
    urdf: str | None = None
    package_dirs: tuple[str, ...] = ()
    controller: str = "tsmc"
    controller_model: str = "pinocchio"
    law: str = "derived"
    gains: Mapping[str, Any] = field(default_factory=dict)
    grid: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    samples: int = 100
    seed: int = 0
    duration: float = 10.0
    dt: float = 1e-3
    integrator: str = "rk4"
    torque_limits: float | None = None
    q0: float | tuple[float, ...] | None = None
    v0: float | tuple[float, ...] | None = None
    offset: float | tuple[float, ...] | None = None
    amplitude: float | tuple[float, ...] | None = None
    omega: float | tuple[float, ...] | None = None
    phase: float | tuple[float, ...] | None = None
    mass_scale: tuple[float, float] = (0.9, 1.1)
    scale_inertia: bool = False
    noise: float = 1e-4
    disturbance: tuple[float, float] = (0.0, 0.0)
    disturbance_omega: tuple[float, float] = (1.0, 1.0)
    nominal: bool = True
    keep_trajectories: bool = False

    def __post_init__(self) -> None:
        from .outputs import check_file_name

        set_ = object.__setattr__
        check_file_name("name", self.name)  # it names the default output folder
        if self.controller not in CONTROLLER_GAINS:
            raise ParameterError("controller", self.controller, " or ".join(CONTROLLER_GAINS))
        if self.controller_model not in CONTROLLER_MODELS:
            raise ParameterError(
                "controller_model", self.controller_model, " or ".join(CONTROLLER_MODELS)
            )
        if self.controller_model == "closed-form" and self.urdf is not None:
            raise ParameterError(
                "controller_model",
                self.controller_model,
                "'pinocchio' for a URDF other than the paper arm (the closed form is the "
                "paper's 3-DOF arm only)",
            )
        if self.law not in ("derived", "printed"):
            raise ParameterError("law", self.law, "'derived' or 'printed'")
        if self.integrator not in ("rk4", "euler"):
            raise ParameterError("integrator", self.integrator, "'rk4' or 'euler'")
        allowed = CONTROLLER_GAINS[self.controller]
        gains = {}
        for key, value in dict(self.gains).items():
            if key not in allowed:
                raise ParameterError(
                    f"gain {key!r}", value, f"a gain of {self.controller}: {', '.join(allowed)}"
                )
            gains[key] = tuple(value) if isinstance(value, (list, tuple)) else float(value)
        set_(self, "gains", gains)
        grid = {}
        for key, values in dict(self.grid).items():
            if key not in allowed:
                raise ParameterError(
                    f"grid {key!r}", values, f"a gain of {self.controller}: {', '.join(allowed)}"
                )
            if _is_number(values):
                values = (values,)
            if not isinstance(values, (list, tuple)) or not all(_is_number(v) for v in values):
                raise ParameterError(f"grid {key!r}", values, "a list of numbers")
            numbers = tuple(float(v) for v in values)
            if not numbers or not all(math.isfinite(v) for v in numbers):
                raise ParameterError(f"grid {key!r}", values, "a non-empty list of finite numbers")
            grid[key] = numbers
        set_(self, "grid", grid)
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 0:
            raise ParameterError("samples", self.samples, "an integer >= 0")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError("seed", self.seed, "an integer >= 0")
        for name in ("duration", "dt"):
            value = getattr(self, name)
            if not _is_number(value) or not math.isfinite(value) or value <= 0:
                raise ParameterError(name, value, "a finite number > 0 [s]")
            set_(self, name, float(value))
        if self.dt > self.duration:
            raise ParameterError("dt", self.dt, f"<= duration ({self.duration:g} s)")
        if self.torque_limits is not None:
            if not _is_number(self.torque_limits) or not 0 < self.torque_limits < math.inf:
                raise ParameterError("torque_limits", self.torque_limits, "a number > 0 [N m]")
        for name in ("q0", "v0", "offset", "amplitude", "omega", "phase"):
            value = getattr(self, name)
            if isinstance(value, (list, tuple)) and value and all(_is_number(v) for v in value):
                set_(self, name, tuple(float(v) for v in value))
            elif _is_number(value):
                set_(self, name, float(value))
            elif value is not None:
                raise ParameterError(name, value, "a number or a list of numbers")
            numbers = getattr(self, name)
            if numbers is not None and not np.all(np.isfinite(numbers)):
                raise ParameterError(name, value, "finite numbers")
        set_(self, "mass_scale", _interval("mass_scale", self.mass_scale, low=0.0, strict_low=True))
        from .simulation import MAX_NOISE

        if not _is_number(self.noise) or not (0 <= self.noise <= MAX_NOISE):
            raise ParameterError("noise", self.noise, f"a number in [0, {MAX_NOISE:g}]")
        set_(self, "noise", float(self.noise))
        set_(self, "disturbance", _interval("disturbance", self.disturbance, low=0.0))
        set_(
            self,
            "disturbance_omega",
            _interval("disturbance_omega", self.disturbance_omega, low=0.0),
        )
        set_(self, "package_dirs", tuple(str(p) for p in self.package_dirs))
        if self.urdf is not None:
            set_(self, "urdf", str(self.urdf))

    # Shape of the sweep.

    @property
    def point_count(self) -> int:
        """Number of grid points (the product of the grid's lengths), without listing them."""
        return math.prod(len(values) for values in self.grid.values())

    @property
    def run_count(self) -> int:
        """Number of runs, ``len(self.tasks())``, without building them."""
        return self.point_count * (self.samples + (1 if self.nominal else 0))

    @property
    def steps(self) -> int:
        """Steps of each run, ``round(duration / dt)``."""
        return max(1, round(self.duration / self.dt))

    @property
    def points(self) -> list[dict[str, float]]:
        """Every combination of the grid's values, in row-major order of :attr:`grid`."""
        keys = list(self.grid)
        return [dict(zip(keys, combo)) for combo in itertools.product(*self.grid.values())]

    def tasks(self) -> list[SweepTask]:
        """The runs of the sweep: per grid point the nominal run (if asked) and the samples."""
        tasks = []
        samples = ([NOMINAL] if self.nominal else []) + list(range(self.samples))
        for point, gains in enumerate(self.points):
            for sample in samples:
                tasks.append(SweepTask(len(tasks), point, sample, tuple(gains.items())))
        return tasks

    def replace(self, **changes: Any) -> SweepConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The configuration as plain data (JSON-friendly)."""
        data = dataclasses.asdict(self)
        data["gains"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.gains.items()}
        data["grid"] = {k: list(v) for k, v in self.grid.items()}
        return data

    # Reading TOML.

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base_dir: str | Path | None = None) -> SweepConfig:
        """Build a configuration from the tables of a TOML file (see :meth:`from_toml`).

        Args:
            data: The parsed TOML document.
            base_dir: Folder that relative ``urdf`` and ``package_dirs`` paths are relative to.

        Raises:
            ParameterError: If a table or key is unknown, or a value is refused.
        """
        schema.validate(data, _schema(), name=_field_name)
        kwargs: dict[str, Any] = {}
        for table, content in data.items():
            if table in ("gains", "grid"):
                kwargs.setdefault(table, {}).update(content)
                continue
            for key, value in content.items():
                if table == "controller" and key not in _TABLES["controller"]:
                    kwargs.setdefault("gains", {})[key] = value
                else:
                    kwargs[_TABLES[table][key][0]] = value
        base = Path(base_dir) if base_dir is not None else None
        if kwargs.get("urdf") == "":
            kwargs.pop("urdf")
        elif (
            base is not None
            and "urdf" in kwargs
            and not Path(kwargs["urdf"]).expanduser().is_absolute()
        ):
            kwargs["urdf"] = str(base / kwargs["urdf"])
        if "package_dirs" in kwargs:
            dirs = kwargs["package_dirs"]
            dirs = [dirs] if isinstance(dirs, str) else dirs
            kwargs["package_dirs"] = tuple(
                str(base / d) if base is not None and not Path(d).is_absolute() else str(d)
                for d in dirs
            )
        try:
            return cls(**kwargs)
        except TypeError as err:  # a wrongly typed value the checks did not anticipate
            raise ParameterError("sweep configuration", kwargs, str(err)) from None

    @classmethod
    def from_toml(cls, path: str | Path) -> SweepConfig:
        """Read a configuration from a TOML file.

        The tables are ``[sweep]`` (name, samples, seed, nominal, keep_trajectories),
        ``[model]`` (urdf, package_dirs, controller_model, scale_inertia), ``[controller]``
        (name, law and the base gains), ``[grid]`` (gain = [values...]), ``[simulation]``
        (duration, dt, integrator, torque_limits, q0, v0), ``[reference]`` (offset, amplitude,
        omega, phase) and ``[uncertainty]`` (mass_scale, noise, disturbance, disturbance_omega).
        Relative paths are relative to the file's folder. See
        ``examples/paper_monte_carlo.toml``.

        Raises:
            InputError: If the file is missing, not a regular file, too large or not TOML
                (see :func:`tsmc_pin.io.read_toml`).
            ParameterError: If :meth:`from_dict` refuses it.
        """
        from .io import read_toml

        source = Path(path).expanduser()
        return cls.from_dict(read_toml(source), base_dir=source.parent)


def _all_gains() -> set[str]:
    return {g for gains in CONTROLLER_GAINS.values() for g in gains}


@dataclass(frozen=True)
class SweepTask:
    """One run of a sweep.

    Attributes:
        run: Position of the run in :meth:`SweepConfig.tasks`.
        point: Index of the grid point in :attr:`SweepConfig.points`.
        sample: Monte Carlo sample, or :data:`NOMINAL` (-1) for the nominal run.
        gains: The grid point's gains, as ``(name, value)`` pairs.
    """

    run: int
    point: int
    sample: int
    gains: tuple[tuple[str, float], ...] = ()

    def rng(self, seed: int) -> np.random.Generator:
        """The generator of this run's draws: child ``sample`` of ``SeedSequence(seed)``.

        The nominal run (which the default runner does not draw for) gets the child
        ``2**32 - 1``, beyond any sample.
        """
        key = self.sample if self.sample >= 0 else _NOMINAL_KEY
        return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))


@dataclass(frozen=True)
class RunOutput:
    """What a runner sends back for one task.

    Attributes:
        row: Flat summary of the run (str, int, float and bool values only).
        wall_time: Time the run took in [s] (not part of the row: rows are reproducible).
        trajectory: The run's arrays, when :attr:`SweepConfig.keep_trajectories` asks for them.
    """

    row: dict[str, Any]
    wall_time: float = 0.0
    trajectory: dict[str, FloatArray] | None = None


Runner = Callable[[SweepConfig, SweepTask], RunOutput]


# ---------------------------------------------------------------------------------------------
# The default runner: one simulation.

_local = threading.local()


def _models(config: SweepConfig) -> tuple[Any, Any]:
    """The nominal plant and the controller's nominal model, built once per thread."""
    key = (config.urdf, config.package_dirs, config.controller_model)
    cache = getattr(_local, "models", None)
    if cache is None:
        cache = _local.models = {}
    if key not in cache:
        from .descriptions.resources import PAPER_URDF
        from .models import PaperModel, PinocchioModel

        plant = PinocchioModel.from_urdf(
            config.urdf or PAPER_URDF, package_dirs=list(config.package_dirs) or None
        )
        nominal = PaperModel("corrected") if config.controller_model == "closed-form" else plant
        cache.clear()  # one configuration per sweep; do not grow without bound
        cache[key] = (plant, nominal)
    return cache[key]


@dataclass(frozen=True)
class SineDisturbance:
    """d_i(t) = amplitude_i sin(omega_i t + phase_i) in [N m] (picklable)."""

    amplitude: tuple[float, ...]
    omega: tuple[float, ...]
    phase: tuple[float, ...]

    def __call__(self, t: float) -> FloatArray:
        return np.asarray(self.amplitude) * np.sin(
            np.asarray(self.omega) * t + np.asarray(self.phase)
        )


@dataclass(frozen=True)
class Draw:
    """The uncertainty of one run, drawn from its seed.

    Attributes:
        mass_scale: Factor per body of the plant.
        noise_seed: Seed of the measurement noise (None: no noise).
        disturbance: The disturbance torque, or None.
    """

    mass_scale: tuple[float, ...]
    noise_seed: int | None
    disturbance: SineDisturbance | None


def draw(config: SweepConfig, task: SweepTask, bodies: int, nv: int) -> Draw:
    """The uncertainty of ``task``: nominal for the nominal run, else seeded draws.

    The draws are made in a fixed order from :meth:`SweepTask.rng`, so they do not depend on
    what else is drawn or where the run executes.
    """
    if task.sample == NOMINAL:
        return Draw((1.0,) * bodies, None, None)
    rng = task.rng(config.seed)
    low, high = config.mass_scale
    scale = rng.uniform(low, high, bodies)
    noise_seed = int(rng.integers(0, 2**63 - 1))
    amplitude = rng.uniform(*config.disturbance, nv)
    omega = rng.uniform(*config.disturbance_omega, nv)
    phase = rng.uniform(0.0, 2.0 * np.pi, nv)
    disturbance = None
    if np.any(amplitude > 0):
        disturbance = SineDisturbance(
            tuple(amplitude.tolist()), tuple(omega.tolist()), tuple(phase.tolist())
        )
    return Draw(tuple(scale.tolist()), noise_seed if config.noise > 0 else None, disturbance)


def build_controller(config: SweepConfig, model: Any, gains: Mapping[str, Any]) -> Any:
    """The configured controller on ``model`` with the base gains overridden by ``gains``."""
    from .controllers import TSMC, ComputedTorque, DiscontinuousTSMC

    values = {**config.gains, **dict(gains)}
    if config.controller == "tsmc":
        return TSMC(model, law=config.law, **values)
    if config.controller == "tsmc-discontinuous":
        return DiscontinuousTSMC(model, law=config.law, **values)
    return ComputedTorque(model, **values)


def build_reference(config: SweepConfig, model: Any) -> Any:
    """The configured :class:`~tsmc_pin.Sinusoid`; unset parameters from the arm's default."""
    from .references import Sinusoid

    if config.urdf is None:
        base = Sinusoid(0.2, 2.0, 2.0)  # the paper's q_d = 0.2 + 2 sin(2 t)
    else:
        from .references import default_reference

        base = default_reference(model)
    given = {
        name: getattr(config, name)
        for name in ("offset", "amplitude", "omega", "phase")
        if getattr(config, name) is not None
    }
    return dataclasses.replace(base, **given) if given else base


def run_simulation(config: SweepConfig, task: SweepTask) -> RunOutput:
    """The default runner: simulate one task and summarize it.

    The row holds ``run``, ``point``, ``sample``, the grid point's gains, ``mass_scale_<body>``,
    ``disturbance_<joint>`` (amplitude), ``status`` (``"ok"`` or ``"diverged"``), ``iae``
    (summed over the joints) and ``iae_<joint>`` in [rad s], ``max_abs_e`` and
    ``max_abs_e_<joint>`` (largest |e| over the run) in [rad], and ``torque_max`` in [N m].
    A diverged run has infinite ``iae`` and ``max_abs_e``.
    """
    from .simulation import simulate

    started = time.perf_counter()
    plant_nominal, model = _models(config)
    bodies, nv = len(plant_nominal.body_names), plant_nominal.nv
    uncertainty = draw(config, task, bodies, nv)
    plant = (
        plant_nominal
        if task.sample == NOMINAL
        else plant_nominal.with_mass_scale(
            uncertainty.mass_scale, scale_inertia=config.scale_inertia
        )
    )
    controller = build_controller(config, model, dict(task.gains))
    reference = build_reference(config, plant_nominal)
    status = "ok"
    try:
        result = simulate(
            plant,
            controller,
            reference,
            config.duration,
            config.dt,
            noise=config.noise if uncertainty.noise_seed is not None else 0.0,
            seed=uncertainty.noise_seed,
            disturbance=uncertainty.disturbance,
            torque_limits=config.torque_limits,
            integrator=config.integrator,  # type: ignore[arg-type]
            q0=config.q0,
            v0=config.v0,
        )
    except SimulationDiverged as err:
        status = "diverged"
        result = err.result
    joints = _names(plant.joint_names, nv, "dof")
    row: dict[str, Any] = {"run": task.run, "point": task.point, "sample": task.sample}
    row.update(dict(task.gains))
    for body, factor in zip(_names(plant.body_names, bodies, "body"), uncertainty.mass_scale):
        row[f"mass_scale_{body}"] = factor
    amplitudes = uncertainty.disturbance.amplitude if uncertainty.disturbance else (0.0,) * nv
    for joint, amplitude in zip(joints, amplitudes):
        row[f"disturbance_{joint}"] = amplitude
    row["status"] = status
    if status == "ok":
        iae = result.iae()
        max_e = np.max(np.abs(result.e), axis=0)
        torque = float(np.max(result.torque_max()))
    else:
        iae = max_e = np.full(nv, np.inf)
        torque = math.inf
    row["iae"] = float(np.sum(iae))
    row.update({f"iae_{j}": float(x) for j, x in zip(joints, iae)})
    row["max_abs_e"] = float(np.max(max_e))
    row.update({f"max_abs_e_{j}": float(x) for j, x in zip(joints, max_e)})
    row["torque_max"] = torque
    trajectory = None
    if config.keep_trajectories and result is not None:
        trajectory = {name: getattr(result, name) for name in ("t", "q", "e", "tau")}
    return RunOutput(row, time.perf_counter() - started, trajectory)


def _names(names: Sequence[str], count: int, prefix: str) -> list[str]:
    return list(names) if len(names) == count else [f"{prefix}{i + 1}" for i in range(count)]


# ---------------------------------------------------------------------------------------------
# Results.


@dataclass
class SweepResult:
    """The rows of a sweep, with summaries, a table, plots and files.

    Attributes:
        config: The configuration that produced it.
        rows: One flat dict per finished Monte Carlo run, sorted by ``run``.
        nominal: The nominal run of each grid point (those that finished), sorted by ``point``.
        trajectories: Run number -> arrays, when trajectories were kept.
        wall_times: Run number -> time the run took in [s].
        elapsed: Wall-clock time of the whole sweep in [s].
        workers: Number of parallel workers used (Dask: the cluster's threads).
        backend: ``"serial"``, ``"processes"`` or ``"dask"``.
        interrupted: True if the sweep was stopped before every run finished.
    """

    config: SweepConfig
    rows: list[dict[str, Any]] = field(default_factory=list)
    nominal: list[dict[str, Any]] = field(default_factory=list)
    trajectories: dict[int, dict[str, FloatArray]] = field(default_factory=dict)
    wall_times: dict[int, float] = field(default_factory=dict)
    elapsed: float = 0.0
    workers: int = 1
    backend: str = "serial"
    interrupted: bool = False

    @property
    def runs(self) -> int:
        """Number of finished runs (Monte Carlo and nominal)."""
        return len(self.rows) + len(self.nominal)

    @property
    def throughput(self) -> float:
        """Finished simulations per second of wall-clock time."""
        return self.runs / self.elapsed if self.elapsed > 0 else math.nan

    def to_dataframe(self, *, nominal: bool = False) -> Any:
        """The rows as a :class:`pandas.DataFrame` (needs pandas).

        Args:
            nominal: Include the nominal runs (``sample == -1``).

        Raises:
            ImportError: If pandas is not installed (``pip install tsmc_pin[dask]``).
        """
        import pandas as pd

        rows = (self.nominal + self.rows) if nominal else self.rows
        return pd.DataFrame(rows).sort_values("run", ignore_index=True) if rows else pd.DataFrame()

    def summary(self) -> list[dict[str, Any]]:
        """Per grid point: run count, divergences, nominal, mean, percentiles and worst case.

        For ``iae`` and ``max_abs_e``: ``<metric>_nominal``, ``<metric>_mean``,
        ``<metric>_p50/p90/p95/p99`` (linear interpolation, as :func:`numpy.percentile`),
        ``<metric>_worst`` and ``<metric>_worst_sample``. Diverged runs count as infinite.
        """
        out = []
        nominal = {row["point"]: row for row in self.nominal}
        for point, gains in enumerate(self.config.points):
            rows = [row for row in self.rows if row["point"] == point]
            if not rows and point not in nominal:
                continue
            entry: dict[str, Any] = {"point": point, **gains, "runs": len(rows)}
            entry["diverged"] = sum(row["status"] != "ok" for row in rows)
            for metric in ("iae", "max_abs_e"):
                entry[f"{metric}_nominal"] = nominal[point][metric] if point in nominal else None
                values = np.array([row[metric] for row in rows], dtype=np.float64)
                if values.size:
                    finite = values[np.isfinite(values)]
                    entry[f"{metric}_mean"] = float(np.mean(finite)) if finite.size else math.inf
                    with np.errstate(invalid="ignore"):  # inf - inf between diverged runs
                        ranks = np.percentile(values, PERCENTILES)
                    ranks[np.isnan(ranks)] = math.inf
                    for p, value in zip(PERCENTILES, ranks):
                        entry[f"{metric}_p{p:g}"] = float(value)
                    worst = int(np.argmax(values))
                    entry[f"{metric}_worst"] = float(values[worst])
                    entry[f"{metric}_worst_sample"] = int(rows[worst]["sample"])
            out.append(entry)
        return out

    def report(self) -> dict[str, Any]:
        """Configuration, summary, timing and completeness, JSON-friendly."""
        return {
            "config": self.config.to_dict(),
            "summary": self.summary(),
            "runs": self.runs,
            "expected_runs": self.config.run_count,
            "interrupted": self.interrupted,
            "elapsed": self.elapsed,
            "workers": self.workers,
            "backend": self.backend,
            "throughput": self.throughput,
            "environment": _environment(),
        }

    # Plots (matplotlib, Agg backend; files written atomically).

    def plot_histogram(self, path: str | Path, metric: str = "iae") -> Path:
        """Histogram of ``metric`` over the Monte Carlo runs, nominal and worst case marked."""
        return _save(self._histogram(metric), path)

    def _histogram(self, metric: str = "iae") -> Any:
        fig = _figure()
        ax = fig.add_subplot(1, 1, 1)
        values = np.array([row[metric] for row in self.rows], dtype=np.float64)
        finite = values[np.isfinite(values)]
        if finite.size:
            ax.hist(finite, bins=min(50, max(10, finite.size // 20)), color="#3572b0", alpha=0.85)
            ax.axvline(float(np.max(finite)), color="#c0392b", ls="--", label="worst case")
        for row in self.nominal[:1]:
            ax.axvline(row[metric], color="#222222", label="nominal plant")
        diverged = int(values.size - finite.size)
        unit = "rad s" if metric.startswith("iae") else "rad"
        what = {"iae": "IAE summed over the joints", "max_abs_e": "largest |e| over the run"}
        ax.set_xlabel(f"{what.get(metric, metric)} [{unit}]")
        ax.set_ylabel("runs")
        title = f"{self.config.name}: {values.size} runs"
        ax.set_title(title + (f", {diverged} diverged" if diverged else ""), parse_math=False)
        if finite.size or self.nominal:
            ax.legend()
        return fig

    def plot_heatmap(self, path: str | Path, metric: str = "iae", stat: str = "worst") -> Path:
        """Heat map of ``<metric>_<stat>`` over a two-gain grid (a line over a one-gain grid).

        Raises:
            ParameterError: If the grid has no gain or more than two.
        """
        return _save(self._heatmap(metric, stat), path)

    def _heatmap(self, metric: str = "iae", stat: str = "worst") -> Any:
        keys = list(self.config.grid)
        if not 1 <= len(keys) <= 2:
            raise ParameterError("grid", keys, "one or two gains for a heat map")
        summary = {entry["point"]: entry for entry in self.summary()}
        column = f"{metric}_{stat}"
        fig = _figure()
        ax = fig.add_subplot(1, 1, 1)
        points = self.config.points
        values = np.array(
            [summary.get(i, {}).get(column, math.nan) or math.nan for i in range(len(points))],
            dtype=np.float64,
        )
        if len(keys) == 1:
            ax.plot(self.config.grid[keys[0]], values, "o-")
            ax.set_xlabel(keys[0])
            ax.set_ylabel(column)
        else:
            xs, ys = self.config.grid[keys[1]], self.config.grid[keys[0]]
            grid = values.reshape(len(ys), len(xs))
            image = ax.imshow(
                np.where(np.isfinite(grid), grid, np.nan),
                origin="lower",
                aspect="auto",
                cmap="viridis",
            )
            ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
            ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
            ax.set_xlabel(keys[1])
            ax.set_ylabel(keys[0])
            finite = grid[np.isfinite(grid)]
            middle = (finite.min() + finite.max()) / 2 if finite.size else 0.0
            for (i, j), value in np.ndenumerate(grid):
                text = f"{value:.3g}" if np.isfinite(value) else "div."
                color = "k" if np.isfinite(value) and value > middle else "w"  # viridis: light
                ax.text(j, i, text, ha="center", va="center", color=color, fontsize=8)
            fig.colorbar(image, ax=ax, label=column)
        ax.set_title(
            f"{self.config.name}: {column} over {self.config.samples} samples", parse_math=False
        )
        return fig

    # Files.

    def save(self, directory: str | Path, *, plots: bool = True) -> list[Path]:
        """Write ``runs.csv``, ``nominal.csv``, ``sweep.json`` (configuration and summary), if
        kept ``trajectories.npz``, and the plots into ``directory``.

        The folder holds one sweep. The data files are one unit (:func:`tsmc_pin.io.atomic_paths`):
        published together or not at all, and the files of :data:`FILES` that this sweep does
        not write (an older sweep's ``trajectories.npz`` or figures) are removed with them.
        The figures are drawn afterwards from the saved sweep and published together: a figure
        that cannot be drawn never costs the data, and an old figure never stays beside new data.

        Returns:
            The files written.

        Raises:
            OutputError: If a file cannot be written.
        """
        from .io import atomic_paths, json_text

        folder = Path(directory).expanduser()
        report = json_text(self.report())
        writers: dict[str, Callable[[Path], None]] = {}
        for name, rows in (("runs.csv", self.rows), ("nominal.csv", self.nominal)):
            if rows:
                writers[name] = lambda temp, rows=rows: _write_csv(temp, rows)
        writers["sweep.json"] = lambda temp: temp.write_text(report, encoding="utf-8")
        if self.trajectories:
            arrays = {
                f"run{run}_{name}": value
                for run, arrays_ in sorted(self.trajectories.items())
                for name, value in arrays_.items()
            }
            writers["trajectories.npz"] = lambda temp: _write_npz(temp, arrays)
        written = [folder / name for name in writers]
        stale = [folder / name for name in FILES if name not in writers]
        with atomic_paths(written, remove=stale) as temps:
            for temp, write in zip(temps, writers.values()):
                write(temp)
        if plots and self.rows:
            figures = {"iae_histogram.png": self._histogram}
            if 1 <= len(self.config.grid) <= 2:
                figures["gain_heatmap.png"] = self._heatmap
            paths = [folder / name for name in figures]
            with atomic_paths(paths) as temps:
                for temp, draw_figure in zip(temps, figures.values()):
                    draw_figure().savefig(temp, format="png", dpi=FIGURE_DPI)
            written += paths
        return written


#: Every file :meth:`SweepResult.save` may write into its folder: the data, then the figures.
DATA_FILES = ("runs.csv", "nominal.csv", "sweep.json", "trajectories.npz")
FIGURE_FILES = ("iae_histogram.png", "gain_heatmap.png")
FILES = DATA_FILES + FIGURE_FILES
FIGURE_DPI = 120


def _write_npz(path: Path, arrays: Mapping[str, Any]) -> None:
    with open(path, "wb") as stream:
        np.savez_compressed(stream, **arrays)


def _environment() -> dict[str, Any]:
    """Versions that decide the numbers' last bits (see :mod:`tsmc_pin._jit`)."""
    import pinocchio

    from . import __version__, _jit

    numba_version = None
    if _jit.enabled():
        import numba

        numba_version = numba.__version__
    return {
        "tsmc_pin": __version__,
        "numpy": np.__version__,
        "pinocchio": pinocchio.__version__,
        "compiled_laws": numba_version is not None,
        "numba": numba_version,
    }


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    import csv

    columns = list(dict.fromkeys(key for row in rows for key in row))
    with open(path, "w", encoding="utf-8", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read a ``runs.csv`` written by :meth:`SweepResult.save` back into rows (exact floats).

    The file is opened by :func:`tsmc_pin.io.open_input`: a regular file of at most a tenth
    of the memory limit (its rows take about ten times its size in memory).

    Raises:
        InputError: If the file is missing, not a regular file, too large, not UTF-8 or not
            CSV.
    """
    import csv
    import io as text_io

    from . import bounds
    from .errors import InputError
    from .io import open_input

    source = Path(path).expanduser()
    limit = int(min(bounds.max_memory() / 10, 2**62))
    rows = []
    with open_input(source, what="CSV file", max_bytes=limit) as binary:
        stream = text_io.TextIOWrapper(binary, encoding="utf-8", newline="")
        try:
            for record in csv.DictReader(stream):
                rows.append({key: _parse(value) for key, value in record.items()})
        except (csv.Error, UnicodeDecodeError) as err:
            raise InputError(source, f"not a CSV table of runs ({err})") from None
    return rows


def _parse(text: str) -> Any:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _figure() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(figsize=(6.4, 4.4), layout="constrained")


def _save(fig: Any, path: str | Path) -> Path:
    from .io import save_figure

    return save_figure(fig, Path(path).expanduser(), dpi=FIGURE_DPI)


# ---------------------------------------------------------------------------------------------
# Running.


class SweepInterrupted(RunInterrupted):
    """A sweep stopped by Ctrl-C; :attr:`result` holds the runs that had finished.

    Attributes:
        result: The partial :class:`SweepResult` (``interrupted`` is True).
    """

    def __init__(self, result: SweepResult) -> None:
        super().__init__(None, result)
        self.args = (f"sweep interrupted after {result.runs} runs",)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.result,))


def _execute(runner: Runner, config: SweepConfig, task: SweepTask) -> tuple[int, RunOutput]:
    """Run one task (module level, so process pools and Dask can pickle it by reference)."""
    return task.run, runner(config, task)


def _worker_init(parent: int) -> None:
    """Worker initializer: stopping is the parent's business, and no worker outlives it.

    SIGINT (Ctrl-C reaches the whole process group) and SIGTERM (systemd and SLURM signal every
    process of a job) are ignored: the parent stops the sweep, keeps the finished runs and
    kills the workers. A thread ends the worker as soon as its parent is gone (killed with
    SIGKILL, say), where it would otherwise wait for work forever.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    watch = threading.Thread(target=_exit_with, args=(parent,), name="tsmc-pin-parent", daemon=True)
    watch.start()


#: How often a worker checks that its parent is alive, in [s].
PARENT_CHECK_PERIOD = 0.5


def _exit_with(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_PERIOD)
    os._exit(1)


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def check(config: SweepConfig) -> None:
    """Build the arm, a controller for every value of the grid and the reference once, here.

    So that a gain out of range or an unreadable URDF stops the sweep before any worker
    starts, with the toolkit's error naming it. The controllers check each gain on its own,
    so one controller per grid value covers every combination: a 1000 x 1000 grid costs
    2000 controllers here, not a million.

    Raises:
        UrdfError: If the URDF cannot be loaded.
        InvalidGainError: If a gain of the base gains or of a grid point is out of range.
        ParameterError: If the reference does not fit the arm.
    """
    plant, model = _models(config)
    first = {name: values[0] for name, values in config.grid.items()}  # the first point
    build_controller(config, model, first)
    for name, values in config.grid.items():
        for value in values[1:]:
            build_controller(config, model, {**first, name: value})
    reference = build_reference(config, plant)
    try:
        np.broadcast_to(np.asarray(reference(0.0)[0], dtype=np.float64), (plant.nv,))
    except ValueError:
        raise ParameterError(
            "reference", reference, f"scalars or {plant.nv} values per parameter"
        ) from None


def check_size(
    config: SweepConfig,
    workers: int | None = None,
    *,
    local: bool = True,
    runner: Runner | None = None,
) -> None:
    """Refuse a sweep too large for the limits of :mod:`tsmc_pin.bounds`, before any run.

    Counts the runs and the columns of their rows without listing them (a 1000 x 1000 gain
    grid is refused here, not after building a million controllers), and estimates the
    memory of the rows, the worker processes and the kept trajectories, and the time.

    Args:
        config: The sweep.
        workers: Local worker processes (default: all cores), or Dask threads with
            ``local=False``.
        local: The workers are processes of this machine.
        runner: The runner (default :func:`run_simulation`); another one's simulations are
            not estimated, only the rows.

    Raises:
        ParameterError: If a run has more steps than :data:`tsmc_pin.simulation.MAX_STEPS`.
        ResourceLimitError: If the sweep needs more memory or time than the limits allow.
        UrdfError: If the URDF cannot be loaded.
    """
    from . import bounds
    from .simulation import check_run_size

    plant, _ = _models(config)
    check_run_size(plant.nq, plant.nv, config.duration, config.dt)
    runs = config.run_count
    count = int(workers) if workers else default_workers()
    columns = 4 + len(config.grid) + len(plant.body_names) + 3 * plant.nv + 3
    simulates = runner is None or runner is run_simulation
    estimate = bounds.sweep(
        runs,
        config.steps if simulates else 0,
        plant.nq,
        plant.nv,
        columns=columns,
        workers=count,
        local=local,
        keep_trajectories=config.keep_trajectories,
    )
    bounds.check(estimate)


def run_sweep(
    config: SweepConfig,
    *,
    workers: int | None = None,
    scheduler: Any = None,
    progress: bool = False,
    runner: Runner | None = None,
) -> SweepResult:
    """Run every task of ``config`` and collect the rows.

    Args:
        config: The sweep.
        workers: Local worker processes (default: all cores; 1 runs in this process). Ignored
            with ``scheduler``.
        scheduler: A Dask scheduler address (``"tcp://HOST:PORT"``) or a
            :class:`distributed.Client`; runs go to that cluster.
        progress: Show a tqdm progress bar on stderr.
        runner: ``runner(config, task) -> RunOutput``, a picklable module-level function
            (default :func:`run_simulation`).

    Returns:
        The :class:`SweepResult`, rows sorted by run number.

    Raises:
        SweepInterrupted: On Ctrl-C, with the finished runs.
        ParameterError: If ``workers`` < 1, or the scheduler cannot be reached.
        ResourceLimitError: If the sweep is too large for the limits (see :func:`check_size`).
        InvalidGainError: If a gain is out of range (see :func:`check`).
        UrdfError: If the URDF cannot be loaded.
    """
    run_one = runner if runner is not None else run_simulation
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1
    ):
        raise ParameterError("workers", workers, "an integer >= 1")
    if scheduler is None:
        check_size(config, workers, runner=run_one)
    check(config)
    tasks = config.tasks()
    result = SweepResult(config)
    if scheduler is not None:
        backend, stream = "dask", _run_dask(run_one, config, tasks, scheduler, result)
    else:
        count = min(int(workers) if workers else default_workers(), max(1, len(tasks)))
        result.workers = count
        if count == 1:
            backend, stream = "serial", (_execute(run_one, config, task) for task in tasks)
        else:
            backend, stream = "processes", _run_pool(run_one, config, tasks, count)
    result.backend = backend
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), unit="run", desc=config.name, smoothing=0.05)
    by_run = {task.run: task for task in tasks}
    started = time.perf_counter()
    try:
        for run, output in stream:
            task = by_run[run]
            (result.nominal if task.sample == NOMINAL else result.rows).append(output.row)
            result.wall_times[run] = output.wall_time
            if output.trajectory is not None:
                result.trajectories[run] = output.trajectory
            if bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        result.interrupted = True
        close = getattr(stream, "close", None)
        try:
            if close is not None:
                close()  # runs the generators' cleanup: cancel the rest, stop the workers
        except KeyboardInterrupt:  # a second Ctrl-C while the workers stop: the same request
            pass
        raise SweepInterrupted(_finish(result, started, bar)) from None
    return _finish(result, started, bar)


def _finish(result: SweepResult, started: float, bar: Any) -> SweepResult:
    result.elapsed = time.perf_counter() - started
    if bar is not None:
        bar.close()
    result.rows.sort(key=lambda row: row["run"])
    result.nominal.sort(key=lambda row: row["point"])
    logger.info(
        "sweep %s: %d runs in %.2f s (%.2f runs/s, %s, %d workers)%s",
        result.config.name,
        result.runs,
        result.elapsed,
        result.throughput,
        result.backend,
        result.workers,
        " - interrupted" if result.interrupted else "",
    )
    return result


def _run_pool(
    runner: Runner, config: SweepConfig, tasks: list[SweepTask], workers: int
) -> Iterator[tuple[int, RunOutput]]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from .io import deferred_interrupts

    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    finished = False
    try:
        futures = [pool.submit(_execute, runner, config, task) for task in tasks]
        for future in as_completed(futures):
            yield future.result()
        finished = True
    finally:
        with deferred_interrupts():
            if finished:
                pool.shutdown(wait=True)
            else:
                _stop_pool(pool)


def _stop_pool(pool: Any) -> None:
    """Cancel the runs not started, kill the workers (they ignore SIGTERM) and reap them.

    A run in progress is lost either way; waiting for it could take as long as the run. The
    runs are cancelled by the pool itself (``shutdown(cancel_futures=True)``): a future
    cancelled from outside stays among the pool's pending work, and when the killed workers
    break the pool, Python 3.11 fails on it (``InvalidStateError`` in the pool's thread).
    """
    # What is needed below, taken before shutdown() drops the pool's references to it.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    writer = getattr(getattr(pool, "_result_queue", None), "_writer", None)
    pool.shutdown(wait=False, cancel_futures=True)
    kill = getattr(pool, "kill_workers", None)  # Python 3.14
    if kill is not None:
        kill()
    for process in processes:
        with contextlib.suppress(Exception):  # already gone
            process.kill()
    for process in processes:
        process.join(timeout=10)
    # A worker killed while it was sending a result (a kept trajectory is large) leaves half a
    # message in the result pipe, and the pool's manager thread would wait for the rest
    # forever (and the interpreter with it, at exit). With the workers gone, ours is the last
    # write end of that pipe: closing it turns the wait into an end of file, which the pool
    # handles as a broken pool.
    if writer is not None:
        with contextlib.suppress(OSError):
            writer.close()
    if manager is not None:
        manager.join(timeout=30)


def _run_dask(
    runner: Runner,
    config: SweepConfig,
    tasks: list[SweepTask],
    scheduler: Any,
    result: SweepResult,
) -> Iterator[tuple[int, RunOutput]]:
    from distributed import Client, as_completed

    own = not isinstance(scheduler, Client)
    if own:
        try:
            client = Client(scheduler, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as err:
            raise ParameterError(
                "scheduler",
                scheduler,
                "the address of a reachable Dask scheduler, tcp://HOST:PORT",
                hint=f"is 'dask scheduler' running there? ({type(err).__name__}: {err})",
            ) from None
    else:
        client = scheduler
    try:
        result.workers = max(1, sum(client.nthreads().values()))
        check_size(config, result.workers, local=False, runner=runner)
        futures = client.map(
            _execute, [runner] * len(tasks), [config] * len(tasks), tasks, pure=False
        )
        try:
            for _, value in as_completed(futures, with_results=True):
                yield value
        finally:
            client.cancel(futures)
    finally:
        if own:
            client.close()
