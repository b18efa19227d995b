"""One run of a sweep: the uncertainty drawn for its task, the run derived from the sweep's base
run, and the row of numbers sent back (:func:`run_simulation`, the default runner)."""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..controllers import Controller, controller_spec
from ..errors import SimulationDiverged
from ..models.base import DynamicsModel, FloatArray
from ..references import PAPER_REFERENCE, Sinusoid, default_reference
from ..references.task_space import task_space_reference
from ..scenario import Run
from ..simulation.inputs import SineDisturbance
from ..simulation.lockstep import BatchSample, SampleOutcome, lockstep_refusal, simulate_batch
from .config import NOMINAL, SweepConfig, SweepTask

logger = logging.getLogger(__name__)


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


_local = threading.local()


def base_run(config: SweepConfig) -> Run:
    """The sweep's nominal run, built once per thread from :meth:`SweepConfig.scenario`.

    Its reference is :func:`sweep_reference`; it starts on the reference unless the sweep
    gives ``q0`` / ``v0``. Every task derives its run from this one (:func:`task_run`).

    Raises:
        UrdfError: If the description cannot be loaded.
        ParameterError: If the reference leaves the joint limits, or a value is refused.
    """
    key = json.dumps(config.to_dict(), sort_keys=True, default=str)
    cache = getattr(_local, "runs", None)
    if cache is None:
        cache = _local.runs = {}
    if key not in cache:
        scenario = config.scenario()
        model = scenario.load_model()
        reference = config.reference or sweep_reference(config, model)
        run = scenario.replace(reference=reference).build(model)
        if config.q0 is None or config.v0 is None:  # start on the reference
            run = run.replace(
                options=run.options.replace(
                    q0=run.options.q0 if config.q0 is not None else None,
                    v0=run.options.v0 if config.v0 is not None else None,
                )
            )
        cache.clear()  # one configuration per sweep; do not grow without bound
        cache[key] = run
    return cache[key]


@dataclass(frozen=True)
class Draw:
    """The uncertainty of one run, drawn from its seed.

    Attributes:
        mass_scale: Factor per body of the plant.
        noise_seed: Seed of the measurement noise (None: no noise).
        disturbance: The disturbance torque, or None.
        plant_options: The MuJoCo plant's options drawn for this run, name -> one value per
            dof (:attr:`SweepConfig.plant_draws`; the nominal run: the ``[plant]`` values).
    """

    mass_scale: tuple[float, ...]
    noise_seed: int | None
    disturbance: SineDisturbance | None
    plant_options: Mapping[str, tuple[float, ...]] = dataclasses.field(default_factory=dict)


def draw(config: SweepConfig, task: SweepTask, bodies: int, nv: int) -> Draw:
    """The uncertainty of ``task``: nominal for the nominal run, else seeded draws.

    The draws are made in a fixed order from :meth:`SweepTask.rng`, so they do not depend on
    where the run executes: mass factors, noise seed, disturbance, then the MuJoCo plant's
    damping, friction and armature that the sweep draws (after the others, so that drawing
    them leaves the other draws as they were).
    """
    if task.sample == NOMINAL:
        return Draw((1.0,) * bodies, None, None, nominal_plant_options(config))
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
    options = {
        name: tuple(rng.uniform(*bounds, nv).tolist())
        for name, bounds in config.plant_draws.items()
    }
    return Draw(
        tuple(scale.tolist()), noise_seed if config.noise > 0 else None, disturbance, options
    )


def nominal_plant_options(config: SweepConfig) -> dict[str, tuple[float, ...]]:
    """The ``[plant]`` values, one per dof, of the options the sweep draws (the nominal run's)."""
    if not config.plant_draws:
        return {}
    options, joints = config.plant.mujoco, base_run(config).model.joint_names
    return {name: tuple(options.per_joint(name, joints).tolist()) for name in config.plant_draws}


def build_controller(
    config: SweepConfig, model: DynamicsModel, gains: Mapping[str, Any]
) -> Controller:
    """The configured controller on ``model`` with the base gains overridden by ``gains``."""
    spec = controller_spec(config.controller)
    law = config.law if spec.laws else None
    return spec.build(model, {**config.gains, **dict(gains)}, law, arm=config.urdf is not None)


def sweep_reference(config: SweepConfig, model: DynamicsModel | None) -> Sinusoid:
    """The configured :class:`~tsmc_pin.Sinusoid`; unset parameters from the arm's default
    (the paper's ``0.2 + 2 sin 2t`` on the paper arm, ``model`` None or not)."""
    if config.urdf is None or model is None:
        base = PAPER_REFERENCE
    else:
        base = default_reference(model)
    given = {
        name: getattr(config, name)
        for name in ("offset", "amplitude", "omega", "phase")
        if getattr(config, name) is not None
    }
    return dataclasses.replace(base, **given) if given else base


def task_run(config: SweepConfig, task: SweepTask, uncertainty: Draw) -> Run:
    """The run of ``task``: the base run with its plant, gains, noise and disturbance."""
    base = base_run(config)
    run = base
    if task.sample != NOMINAL:
        spec = config.plant
        if uncertainty.plant_options:
            options = spec.mujoco.replace(**uncertainty.plant_options)
            spec = dataclasses.replace(spec, mujoco=options)
        plant = spec.build(
            base.model.with_mass_scale(uncertainty.mass_scale, scale_inertia=config.scale_inertia)
        )
        noise = config.noise if uncertainty.noise_seed is not None else 0.0
        run = run.replace(
            plant=plant,
            mass_scale=uncertainty.mass_scale,
            disturbance=uncertainty.disturbance,
            options=base.options.replace(noise=noise, seed=uncertainty.noise_seed),
        )
    if task.gains:
        run = run.replace(
            controller=build_controller(config, base.controller.model, dict(task.gains))
        )
    return run


def run_simulation(config: SweepConfig, task: SweepTask) -> RunOutput:
    """The default runner: simulate one task and summarize it.

    The row holds ``run``, ``point``, ``sample``, the grid point's gains, ``mass_scale_<body>``,
    ``disturbance_<joint>`` (amplitude), the MuJoCo plant's drawn ``damping_<joint>``,
    ``friction_<joint>`` and ``armature_<joint>`` (when the sweep draws them), ``status``
    (``"ok"`` or ``"diverged"``), ``iae`` (summed over the joints) and ``iae_<joint>`` in
    [rad s], ``max_abs_e`` and ``max_abs_e_<joint>`` (largest |e| over the run) in [rad], and
    ``torque_max`` in [N m].
    A diverged run has infinite ``iae`` and ``max_abs_e``. With a task-space reference the
    row also has ``tool_position_iae`` [m s], ``tool_position_max`` [m],
    ``tool_orientation_iae`` [rad s] and ``tool_orientation_max`` [rad] (None where the
    orientation is free; infinite for a diverged run).
    """
    started = time.perf_counter()
    base = base_run(config)
    plant_nominal = base.model
    bodies, nv = len(plant_nominal.body_names), plant_nominal.nv
    uncertainty = draw(config, task, bodies, nv)
    run = task_run(config, task, uncertainty)
    plant = run.plant_model
    status = "ok"
    try:
        result = run.simulate()
    except SimulationDiverged as err:
        status = "diverged"
        result = err.result
    iae = max_e = torque = None
    if status == "ok":
        iae, max_e, torque = result.iae(), np.max(np.abs(result.e), axis=0), result.torque_max()
    row = _row(task, uncertainty, plant, iae, max_e, torque)
    if _task_space(run):  # every row of the sweep has the same columns
        row.update(_tool_errors(result if status == "ok" else None))
    trajectory = None
    if config.keep_trajectories and result is not None:
        trajectory = {name: getattr(result, name) for name in TRAJECTORY}
    return RunOutput(row, time.perf_counter() - started, trajectory)


#: The arrays of a run that :attr:`SweepConfig.keep_trajectories` sends back.
TRAJECTORY = ("t", "q", "e", "tau")


def batch_refusal(config: SweepConfig) -> str | None:
    """Why the tasks of ``config`` cannot run in lockstep batches (:func:`run_batch`; the
    sweep then runs them one by one with :func:`run_simulation`), or None if they can."""
    base = base_run(config)
    if _task_space(base):
        return "a task-space reference: its rows need each run's tool path"
    return lockstep_refusal(base.plant, base.controller, base.options)


def run_batch(
    config: SweepConfig, tasks: Sequence[SweepTask], *, stop: threading.Event | None = None
) -> list[tuple[int, RunOutput]]:
    """The default runner on many tasks at once: ``(task.run, run_simulation(config, task))``
    for each, with the tasks advanced together by
    :func:`~tsmc_pin.simulation.lockstep.simulate_batch` (one batch; its numbers do not
    depend on which tasks share it): bit for bit with ``config.dynamics = "pinocchio"``, to
    about 1e-13 on the compiled dynamics (the default with numba).

    Each output's ``wall_time`` is its share of the batch's time. ``stop``, set from another
    thread, ends the batch within a block of steps
    (:class:`~tsmc_pin.simulation.lockstep.BatchStopped`).
    """
    started = time.perf_counter()
    tasks = list(tasks)
    if not tasks:
        return []
    base = base_run(config)
    model = base.model
    bodies, nv = len(model.body_names), model.nv
    draws = [draw(config, task, bodies, nv) for task in tasks]
    samples = [_sample(config, base, task, uncertainty) for task, uncertainty in zip(tasks, draws)]
    outcomes = simulate_batch(
        model,
        base.controller,
        base.reference,
        base.options,
        samples,
        scale_inertia=config.scale_inertia,
        keep_trajectories=config.keep_trajectories,
        batch_size=len(samples),
        dynamics=config.dynamics,
        stop=stop,
    )
    share = (time.perf_counter() - started) / len(tasks)
    return [
        (task.run, _output(config, task, uncertainty, model, outcome, share))
        for task, uncertainty, outcome in zip(tasks, draws, outcomes)
    ]


class BatchRunner(Protocol):
    """``batch(config, tasks, *, stop=None) -> [(run, output)]``, as :func:`run_batch`."""

    def __call__(
        self,
        config: SweepConfig,
        tasks: Sequence[SweepTask],
        *,
        stop: threading.Event | None = None,
    ) -> list[tuple[int, RunOutput]]: ...


#: Runners that have a batch form, ``batch(config, tasks) -> [(run, output)]`` giving the same
#: outputs as the runner on each task: :func:`~tsmc_pin.sweep.run_sweep` sends their tasks
#: in batches (a runner not listed, a wrapper of one included, gets one task at a time). Only
#: :func:`run_batch` is run on worker threads (and given ``stop``); any other batch form runs
#: on worker processes with the two arguments.
BATCH_RUNNERS: dict[Runner, BatchRunner] = {}


def _sample(config: SweepConfig, base: Run, task: SweepTask, uncertainty: Draw) -> BatchSample:
    """The :class:`BatchSample` of ``task``: what :func:`task_run` changes in the base run."""
    controller = None
    if task.gains:
        controller = build_controller(config, base.controller.model, dict(task.gains))
    if task.sample == NOMINAL:  # the base run's plant: the model with the base mass factors
        return BatchSample(
            mass_scale=base.mass_scale, controller=controller, disturbance=base.disturbance
        )
    noise = config.noise if uncertainty.noise_seed is not None else 0.0
    return BatchSample(
        mass_scale=uncertainty.mass_scale,
        controller=controller,
        seed=uncertainty.noise_seed,
        noise=noise,
        disturbance=uncertainty.disturbance,
    )


def _output(
    config: SweepConfig,
    task: SweepTask,
    uncertainty: Draw,
    model: DynamicsModel,
    outcome: SampleOutcome,
    wall_time: float,
) -> RunOutput:
    ok = outcome.diverged is None
    row = _row(
        task,
        uncertainty,
        model,
        outcome.iae if ok else None,
        outcome.max_abs_e if ok else None,
        outcome.torque_max if ok else None,
    )
    trajectory = None
    if config.keep_trajectories and outcome.trajectory is not None:
        trajectory = {name: outcome.trajectory[name] for name in TRAJECTORY}
    return RunOutput(row, wall_time, trajectory)


def _row(
    task: SweepTask,
    uncertainty: Draw,
    plant: DynamicsModel,
    iae: FloatArray | None,
    max_e: FloatArray | None,
    torque_max: FloatArray | None,
) -> dict[str, Any]:
    """The row of a run (see :func:`run_simulation`); None metrics: the run diverged."""
    bodies, nv = len(plant.body_names), plant.nv
    joints = _names(plant.joint_names, nv, "dof")
    row: dict[str, Any] = {"run": task.run, "point": task.point, "sample": task.sample}
    row.update(dict(task.gains))
    for body, factor in zip(_names(plant.body_names, bodies, "body"), uncertainty.mass_scale):
        row[f"mass_scale_{body}"] = factor
    amplitudes = uncertainty.disturbance.amplitude if uncertainty.disturbance else (0.0,) * nv
    for joint, amplitude in zip(joints, amplitudes):
        row[f"disturbance_{joint}"] = amplitude
    for name, values in uncertainty.plant_options.items():
        row.update({f"{name}_{joint}": value for joint, value in zip(joints, values)})
    row["status"] = "ok" if iae is not None else "diverged"
    if iae is None or max_e is None or torque_max is None:
        iae = max_e = np.full(nv, np.inf)
        torque = math.inf
    else:
        torque = float(np.max(torque_max))
    row["iae"] = float(np.sum(iae))
    row.update({f"iae_{j}": float(x) for j, x in zip(joints, iae)})
    row["max_abs_e"] = float(np.max(max_e))
    row.update({f"max_abs_e_{j}": float(x) for j, x in zip(joints, max_e)})
    row["torque_max"] = torque
    return row


def _task_space(run: Run) -> bool:
    return task_space_reference(run.reference) is not None


def _tool_errors(result: Any) -> dict[str, float | None]:
    """The row's tool errors of a task-space run: IAE [m s, rad s] and largest [m, rad] of the
    position and the orientation (None where it is free; infinite for a diverged run)."""
    summary = None if result is None else result.task_space_summary()
    row: dict[str, float | None] = {}
    for name in ("position", "orientation"):
        for key in ("iae", "max"):
            row[f"tool_{name}_{key}"] = math.inf if summary is None else summary[f"{name}_{key}"]
    return row


def _names(names: Sequence[str], count: int, prefix: str) -> list[str]:
    return list(names) if len(names) == count else [f"{prefix}{i + 1}" for i in range(count)]


BATCH_RUNNERS[run_simulation] = run_batch
