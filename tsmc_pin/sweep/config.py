"""What a sweep runs: :class:`SweepConfig` (from code or a TOML file) and its tasks."""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import schema
from ..controllers import all_gains, controller_spec
from ..descriptions.xacro_files import check_xacro_args
from ..errors import ParameterError
from ..fileio import read_toml
from ..outputs import check_file_name
from ..references import reference_spec
from ..scenario import Scenario, renamed
from ..scenario.files import (
    CONTROLLER_KEYS,
    DESCRIPTION_KEYS,
    SINUSOID_TABLE,
    reference_kind_table,
)
from ..scenario.folders import FileFolders
from ..scenario.plant import PLANT_FIELD_NAMES, PLANT_TABLE, PlantSpec
from ..simulation import MAX_NOISE
from ..simulation.lockstep import DYNAMICS

logger = logging.getLogger(__name__)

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
        "batch_size": ("batch_size", schema.INTEGER),
        "dynamics": ("dynamics", schema.STRING),
    },
    "model": {
        **DESCRIPTION_KEYS,
        "controller_model": ("controller_model", schema.STRING),
        "scale_inertia": ("scale_inertia", schema.BOOLEAN),
    },
    "controller": dict(CONTROLLER_KEYS),
    "simulation": {
        "duration": ("duration", schema.NUMBER),
        "dt": ("dt", schema.NUMBER),
        "integrator": ("integrator", schema.STRING),
        "torque_limits": ("torque_limits", schema.NUMBER),
        "q0": ("q0", schema.NUMBERS),
        "v0": ("v0", schema.NUMBERS),
    },
    "reference": dict(SINUSOID_TABLE),
    "uncertainty": {
        "mass_scale": ("mass_scale", schema.RANGE),
        "noise": ("noise", schema.NUMBER),
        "disturbance": ("disturbance", schema.RANGE),
        "disturbance_omega": ("disturbance_omega", schema.RANGE),
        "damping": ("damping_range", schema.RANGE),
        "friction": ("friction_range", schema.RANGE),
        "armature": ("armature_range", schema.RANGE),
    },
}
#: The MuJoCo plant's options a sweep may draw per sample, as ``[uncertainty]`` keys.
PLANT_DRAWS: tuple[str, ...] = ("damping", "friction", "armature")
#: How a file's messages name the drawn plant options: ``[uncertainty] damping``.
_DRAW_FIELD_NAMES = {f"{name}_range": f"[uncertainty] {name}" for name in PLANT_DRAWS}


def _schema() -> dict[str, Any]:
    """The JSON Schema of a sweep file (:mod:`tsmc_pin.schema`)."""
    tables = {t: {k: kind for k, (_, kind) in keys.items()} for t, keys in _TABLES.items()}
    tables["controller"].update({gain.name: schema.NUMBERS for gain in all_gains()})
    tables["plant"] = PLANT_TABLE
    return schema.table_schema(
        tables, open_tables={"gains": schema.NUMBERS, "grid": schema.NUMBERS}
    )


def _field_name(table: str, key: str) -> str:
    """How the messages call a field of a sweep file: its SweepConfig name, ``gain 'k1'``."""
    if table == "gains" or (table == "controller" and key not in _TABLES["controller"]):
        return f"gain {key!r}"
    if table == "grid":
        return f"grid {key!r}"
    if table == "plant":
        return f"[plant] {key}"
    if table == "uncertainty" and key in PLANT_DRAWS:
        return f"[uncertainty] {key}"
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
        xacro_args: A xacro file's ``<xacro:arg>`` values, name -> value (``NAME:=VALUE``).
        locked_joints: Joints held fixed in every run (a gripper's fingers), name -> position
            in [rad] or [m]; a mimic joint of a locked joint follows it.
        controller: A registered controller (:data:`tsmc_pin.controllers.CONTROLLERS`:
            ``"tsmc"``, ``"tsmc-discontinuous"``, ``"ctc"``).
        controller_model: ``"pinocchio"`` (any arm) or ``"closed-form"`` (eq. 19; paper arm only)
            for the nominal model the law is computed on.
        law: ``"derived"`` or ``"printed"`` form of the TSMC's |ė| term.
        gains: Base gains, by name (scalar or one value per joint); unset gains take the
            controller's defaults as ``simulate`` does: the paper's on the paper arm, its
            ``arm_gains`` on any other (TSMC: β 0.5, k1 = k2 = 300; see
            :mod:`tsmc_pin.scenario.defaults`).
        grid: Gain name -> values; the sweep runs every combination (empty: the base gains only).
        samples: Monte Carlo samples per grid point, >= 0.
        seed: Root seed of every draw.
        duration: Simulated time per run in [s].
        dt: Step (control period) in [s].
        integrator: One of :data:`tsmc_pin.simulation.INTEGRATORS`.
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
        reference: A ``[reference]`` table with a ``kind`` of
            :data:`tsmc_pin.references.REFERENCES` (``{"kind": "task-space", "positions":
            [...]}``), instead of the sinusoid's offset, amplitude, omega and phase; None: the
            sinusoid. Its parameters are checked by the registry when the sweep is checked,
            before any run.
        mass_scale: Range ``(low, high)`` of the uniform per-link mass factor (paper: +-10 %).
        scale_inertia: Also scale each link's rotational inertia with its mass.
        noise: Half-width of the uniform measurement noise on q and q̇ (paper: 1e-4).
        disturbance: Range [N m] of the disturbance amplitude per joint ((0, 0): none).
        disturbance_omega: Range [rad/s] of the disturbance frequency per joint.
        nominal: Also run the nominal plant (no noise, no disturbance) once per grid point.
        keep_trajectories: Send every run's arrays back (memory: see ``docs/performance.md``).
        batch_size: Runs a worker advances together in one lockstep batch
            (:func:`~tsmc_pin.simulation.lockstep.simulate_batch`), or None to choose it under
            the memory limit (see :func:`tsmc_pin.sweep.execution.batch_count`).
        dynamics: The dynamics of the lockstep batches
            (:func:`~tsmc_pin.simulation.lockstep.simulate_batch`): ``"auto"`` (compiled when
            numba is installed and the arm has only revolute and prismatic joints),
            ``"compiled"`` (rows with measurement noise equal to one-by-one runs to about
            1e-13; a noise-free TSMC row moves as much as under any last-bit change, see
            docs/performance.md) or ``"pinocchio"`` (Pinocchio's ABA: the rows of one-by-one
            runs bit for bit).
        plant: The plant's engine and options (a ``[plant]`` table, see
            :class:`~tsmc_pin.scenario.plant.PlantSpec`); None: Pinocchio's ABA. Each sample's
            mass factors scale the description the MuJoCo plant is built from, and its
            disturbance is added to the MuJoCo plant's input as to Pinocchio's.
        damping_range: Range ``(low, high)`` of the MuJoCo plant's viscous damping per joint
            in [N m s/rad] (or [N s/m]), drawn uniformly per joint and sample in place of the
            ``[plant]`` value (which the nominal run keeps); None: not drawn. Needs the MuJoCo
            plant.
        friction_range: The same for its Coulomb friction in [N m] (or [N]).
        armature_range: The same for its armature (added rotor inertia) in [kg m^2].

    Raises:
        ParameterError: If a value is out of range or a gain is unknown to the controller.
    """

    name: str = "sweep"
    urdf: str | None = None
    package_dirs: tuple[str, ...] = ()
    xacro_args: Mapping[str, str] = field(default_factory=dict)
    locked_joints: Mapping[str, float] = field(default_factory=dict)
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
    reference: Mapping[str, Any] | None = None
    mass_scale: tuple[float, float] = (0.9, 1.1)
    scale_inertia: bool = False
    noise: float = 1e-4
    disturbance: tuple[float, float] = (0.0, 0.0)
    disturbance_omega: tuple[float, float] = (1.0, 1.0)
    nominal: bool = True
    keep_trajectories: bool = False
    batch_size: int | None = None
    dynamics: str = "auto"
    plant: Any = None
    damping_range: tuple[float, float] | None = None
    friction_range: tuple[float, float] | None = None
    armature_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "plant", PlantSpec.from_value(self.plant))
        check_file_name("name", self.name)  # it names the default output folder
        spec = controller_spec(self.controller)
        spec.check_gain_names(self.gains, "gain")
        spec.check_gain_names(self.grid, "grid")
        gains = {
            key: tuple(value) if isinstance(value, (list, tuple)) else float(value)
            for key, value in dict(self.gains).items()
        }
        set_(self, "gains", gains)
        grid: dict[str, tuple[float, ...]] = {}
        values: Any
        for key, values in dict(self.grid).items():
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
        if self.batch_size is not None and (
            isinstance(self.batch_size, bool)
            or not isinstance(self.batch_size, int)
            or self.batch_size < 1
        ):
            raise ParameterError("batch_size", self.batch_size, "an integer >= 1")
        if self.dynamics not in DYNAMICS:
            raise ParameterError("dynamics", self.dynamics, " or ".join(map(repr, DYNAMICS)))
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
        if self.reference is not None:
            set_(self, "reference", _reference_table(self))
        set_(self, "mass_scale", _interval("mass_scale", self.mass_scale, low=0.0, strict_low=True))
        if not _is_number(self.noise) or not (0 <= self.noise <= MAX_NOISE):
            raise ParameterError("noise", self.noise, f"a number in [0, {MAX_NOISE:g}]")
        set_(self, "noise", float(self.noise))
        set_(self, "disturbance", _interval("disturbance", self.disturbance, low=0.0))
        set_(
            self,
            "disturbance_omega",
            _interval("disturbance_omega", self.disturbance_omega, low=0.0),
        )
        for name in PLANT_DRAWS:
            value = getattr(self, f"{name}_range")
            if value is None:
                continue
            drawn = _interval(f"{name}_range", value, low=0.0)
            if not self.plant.is_mujoco:
                raise ParameterError(
                    f"{name}_range",
                    value,
                    "the MuJoCo plant beside it ([plant] engine = 'mujoco'): the Pinocchio "
                    "plant has no damping, friction or armature",
                )
            set_(self, f"{name}_range", drawn)
        set_(self, "package_dirs", tuple(str(p) for p in self.package_dirs))
        set_(self, "xacro_args", check_xacro_args(self.xacro_args))
        if self.urdf is not None:
            set_(self, "urdf", str(self.urdf))
        self.scenario().resolved_controller_model()  # the checks a run shares with simulate

    def scenario(self) -> Scenario:
        """The sweep's nominal run as a :class:`~tsmc_pin.scenario.Scenario`: the base gains,
        unit mass factors, no noise and no disturbance (each task perturbs it, see
        :func:`tsmc_pin.sweep.runs.run_simulation`).

        Its reference is the preset's; :func:`tsmc_pin.sweep.runs.base_run` replaces it by the
        sweep's sinusoid and starts the run on the reference unless :attr:`q0` / :attr:`v0`
        are given.
        """
        return Scenario(
            urdf=self.urdf,
            package_dirs=self.package_dirs,
            xacro_args=self.xacro_args,
            locked_joints=dict(self.locked_joints),
            controller=self.controller,
            law=self.law,
            gains=dict(self.gains),  # unset: the preset's (paper or arm defaults)
            controller_model=self.controller_model,
            duration=self.duration,
            dt=self.dt,
            integrator=self.integrator,
            torque_limits=self.torque_limits,
            torque_check="off",  # saturation is what a sweep with torque limits studies
            q0=self.q0,
            v0=self.v0,
            mass_scale=1.0,
            scale_inertia=self.scale_inertia,
            noise=0.0,
            preset="paper" if self.urdf is None else "arm",
            plant=self.plant,
        )

    # Shape of the sweep.

    @property
    def plant_draws(self) -> dict[str, tuple[float, float]]:
        """The MuJoCo plant's options drawn per sample: name -> (low, high), in the order
        :data:`PLANT_DRAWS` (empty: the ``[plant]`` table is every sample's)."""
        ranges = {name: getattr(self, f"{name}_range") for name in PLANT_DRAWS}
        return {name: value for name, value in ranges.items() if value is not None}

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
        tasks: list[SweepTask] = []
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
        data["plant"] = self.plant.to_dict()
        return data

    # Reading TOML.

    @classmethod
    def from_dict(
        cls,
        data: Mapping[str, Any],
        base_dir: str | Path | None = None,
        *,
        folders: FileFolders | None = None,
    ) -> SweepConfig:
        """Build a configuration from the tables of a TOML file (see :meth:`from_toml`).

        Args:
            data: The parsed TOML document.
            base_dir: Folder that relative ``urdf``, ``package_dirs`` and ``[reference]``
                paths are relative to (not checked: the caller wrote the values).
            folders: Instead of ``base_dir``, where the paths may lie (a file's folders, see
                :mod:`tsmc_pin.scenario.folders`).

        Raises:
            ParameterError: If a table or key is unknown, a value is refused, or a path lies
                outside ``folders``.
        """
        if folders is None:
            folders = FileFolders(Path(base_dir) if base_dir is not None else None)
        kind_table = reference_kind_table(data.get("reference"), folders)
        if kind_table is not None:  # checked by the registry's parameter specs
            data = {table: content for table, content in data.items() if table != "reference"}
        schema.validate(data, _schema(), name=_field_name)
        kwargs: dict[str, Any] = {} if kind_table is None else {"reference": kind_table}
        for table, content in data.items():
            if table in ("gains", "grid"):
                kwargs.setdefault(table, {}).update(content)
                continue
            if table == "plant":
                kwargs["plant"] = dict(content)
                continue
            for key, value in content.items():
                if table == "controller" and key not in _TABLES["controller"]:
                    kwargs.setdefault("gains", {})[key] = value
                else:
                    kwargs[_TABLES[table][key][0]] = value
        if kwargs.get("urdf") == "":
            kwargs.pop("urdf")
        elif "urdf" in kwargs:
            kwargs["urdf"] = folders.resolve("[model] urdf", kwargs["urdf"])
        if "package_dirs" in kwargs:
            dirs = kwargs["package_dirs"]
            dirs = [dirs] if isinstance(dirs, str) else dirs
            kwargs["package_dirs"] = tuple(folders.resolve("[model] package_dirs", d) for d in dirs)
        try:
            return cls(**kwargs)
        except ParameterError as err:  # the [plant] table's keys named as in the file
            raise renamed(err, {**PLANT_FIELD_NAMES, **_DRAW_FIELD_NAMES}) from None
        except TypeError as err:  # a wrongly typed value the checks did not anticipate
            raise ParameterError("sweep configuration", kwargs, str(err)) from None

    @classmethod
    def from_toml(cls, path: str | Path, *, allowed_dirs: Sequence[str | Path] = ()) -> SweepConfig:
        """Read a configuration from a TOML file.

        The tables are ``[sweep]`` (name, samples, seed, nominal, keep_trajectories, batch_size,
        dynamics),
        ``[model]`` (urdf, package_dirs, xacro_args, locked_joints, controller_model,
        scale_inertia), ``[plant]`` (engine and the MuJoCo plant's options, see
        :mod:`tsmc_pin.scenario.plant`),
        ``[controller]``
        (name, law and the base gains), ``[grid]`` (gain = [values...]), ``[simulation]``
        (duration, dt, integrator, torque_limits, q0, v0), ``[reference]`` (offset, amplitude,
        omega, phase; or a ``kind`` and its parameters, see ``docs/references.md``) and
        ``[uncertainty]`` (mass_scale, noise, disturbance, disturbance_omega; damping, friction,
        armature of the MuJoCo plant). Relative paths
        are relative to the file's folder, and every path must lie inside that folder, the
        working directory or one of ``allowed_dirs`` (:mod:`tsmc_pin.scenario.folders`). See
        ``examples/paper_monte_carlo.toml``.

        Raises:
            InputError: If the file is missing, not a regular file, too large or not TOML
                (see :func:`tsmc_pin.fileio.read_toml`).
            ParameterError: If :meth:`from_dict` refuses it, or a path lies outside.
        """

        source = Path(path).expanduser()
        folders = FileFolders.of_file(source, allowed_dirs)
        return cls.from_dict(read_toml(source), folders=folders)


def _reference_table(config: SweepConfig) -> dict[str, Any]:
    """The ``reference`` table of a sweep, its kind and keys checked (the values are checked
    by the registry when the reference is built, on the arm)."""
    table = config.reference
    if not isinstance(table, Mapping) or "kind" not in table:
        raise ParameterError("reference", table, "a table with a kind")
    spec = reference_spec(table["kind"], where="[reference] kind")
    unknown = sorted(str(key) for key in table if key != "kind" and key not in spec.parameter_names)
    if unknown:
        raise ParameterError(
            "[reference] key",
            unknown[0] if len(unknown) == 1 else unknown,
            f"keys of the {spec.name} reference: {', '.join(spec.parameter_names)}",
        )
    given = [name for name in ("offset", "amplitude", "omega", "phase") if getattr(config, name)]
    if given:
        raise ParameterError(given[0], getattr(config, given[0]), "unset with a reference kind")
    return {key: str(value) if isinstance(value, Path) else value for key, value in table.items()}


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
