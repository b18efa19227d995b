r"""Lockstep batches: many samples of one closed loop advanced together.

A sweep runs the loop of :func:`~tsmc_pin.simulate` for hundreds of samples that differ only
in their plant's masses, their gains, their noise seed, their disturbance or their initial
state. :func:`simulate_batch` advances a batch of them step by step together, so that the
Python cost of a step is paid once per batch instead of once per sample, and every sample
gets the numbers :func:`~tsmc_pin.simulate` computes for it -- to rounding on the compiled
dynamics (the default with numba), bit for bit on Pinocchio's -- whatever the size of the
batch and the sample's place in it (so a sweep's table does not depend on how its samples
were batched or on the number of workers):

* **plants** (``dynamics="compiled"``): the compiled ABA of
  :mod:`tsmc_pin.models.compiled_tree`, every row on its own plant, and the whole RK4 step of
  every row in one call (:class:`~.stacked.CompiledForward`); equal to the serial run to
  ~1e-13 (a noise-free TSMC run follows any last-bit change more, see docs/performance.md);
* **plants** (``dynamics="pinocchio"``, or without numba): one ABA call per chunk of samples on
  a Pinocchio model holding their arms side by side, each with its own inertias, or
  ``pin.abaInParallel`` when they share one plant (:mod:`.stacked`); both are the plant's own
  ABA in the world convention, bit for bit;
* **the law**: the controller's acceleration law on ``(samples, nv)`` arrays with the gains
  of each sample (:meth:`~tsmc_pin.controllers.InverseDynamicsController._bind_rows`: the
  same function as a single run's law, numba's or numpy's as a single run would use), and the
  inverse dynamics of the nominal model for all samples in one call (the compiled RNEA of a
  Pinocchio model, or :meth:`~tsmc_pin.DynamicsModel._inverse_rows`: ``pin.rneaInParallel``,
  or the closed form on rows);
* **RK4**: on the compiled dynamics, the four stages and the combination of every row in one
  compiled call (the lean loop's stage states and weights). On Pinocchio's, each sample's
  four stages are rows of its own ``(5, 3 nv)`` block, as in the lean loop, and
  :math:`x + \tfrac{h}{6}(k_1 + 2k_2 + 2k_3 + k_4)` is one matrix-vector product per sample
  (one ``np.matmul`` over the batch). Never one BLAS call across the batch: BLAS treats the
  last columns of a product apart, so a sample's last bits would depend on its place;
* **inputs**: the reference is shared; the noise is drawn per sample from its seed by blocks
  of rows (``PCG64.advance`` starts the velocity stream where a single run's starts: no
  ``samples x steps`` array is held), the disturbance is sampled by blocks;
* **divergence**: every :data:`~tsmc_pin.simulation.loops.BLOCK` steps each sample's new
  velocities are checked exactly as a single run checks its own; a diverged sample leaves
  the batch, reported at the same time, joint and reason as
  :class:`~tsmc_pin.errors.SimulationDiverged` (with the partial run's metrics), and the
  others go on unchanged;
* **metrics**: IAE, largest |e| and largest |tau| per joint are accumulated per block in the
  order of :mod:`tsmc_pin.metrics` (a sequential sum over time); trajectories are kept only
  when asked for.

What runs in lockstep (:func:`lockstep_refusal` says why anything else does not): a
:class:`~tsmc_pin.PinocchioModel` plant of revolute and prismatic joints (``nq == nv``),
RK4 or semi-implicit Euler, the torque held over the step or re-evaluated at every RK4 stage
(``control="continuous"``), a controller with a law on rows (TSMC, discontinuous TSMC,
computed torque) on a model with inverse dynamics on rows (Pinocchio, the corrected closed
form). Anything else -- continuous joints, mimic joints, another engine as the plant, a
custom controller -- is simulated sample by sample with :func:`~tsmc_pin.simulation.run` by
the same call, with the same outcome. A sweep's runs go through
:func:`tsmc_pin.sweep.runs.run_batch`.
"""

from __future__ import annotations

import copy
import logging
import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import bounds
from .._validation import as_seed, as_vector, check_range
from ..controllers.base import Controller, InverseDynamicsController
from ..errors import ModelError, ParameterError, SimulationDiverged
from ..models import compiled_tree
from ..models.base import FloatArray
from ..models.pinocchio_model import PinocchioModel
from . import run
from .inputs import Disturbance, Reference, sample_disturbance, sample_reference
from .loops import BLOCK
from .options import DIVERGENCE_LIMIT, MAX_NOISE, SimulationOptions
from .recorder import divergence_cause, first_bad_row, joint_names
from .stacked import CompiledForward, PooledForward, StackedForward

logger = logging.getLogger(__name__)

Vector = float | Sequence[float] | FloatArray
#: ``control(j, q, v) -> u``: the input of a stage from its state (``j`` indexes the fractions).
StageControl = Callable[[int, FloatArray, FloatArray], FloatArray]

#: Largest automatic batch size: the cost per sample-step is within 2-3 % of its flat level
#: from 128 samples on (docs/performance.md); larger batches only hold more memory.
MAX_BATCH = 512
#: The values of ``simulate_batch(dynamics=)``.
DYNAMICS = ("auto", "compiled", "pinocchio")
#: Rows of noise drawn at a time per sample (two generator calls per sample and draw).
NOISE_ROWS = 512
_LIMIT2 = DIVERGENCE_LIMIT**2

__all__ = [
    "DYNAMICS",
    "MAX_BATCH",
    "BatchSample",
    "BatchStopped",
    "Divergence",
    "SampleOutcome",
    "batch_size",
    "compiled_steps",
    "lockstep_refusal",
    "simulate_batch",
]


@dataclass(frozen=True)
class BatchSample:
    """What one sample of a batch has of its own; None takes the batch's value.

    Attributes:
        mass_scale: Factors on the plant's body masses (one, or one per body, as
            :meth:`~tsmc_pin.DynamicsModel.with_mass_scale`); None: the batch's plant itself.
        controller: A controller of the batch controller's class on its model (its own
            gains: a point of a gain grid); None: the batch's controller.
        seed: Seed of the measurement noise; None: ``options.seed``.
        noise: Half-width of the measurement noise, scalar or per joint; None:
            ``options.noise``.
        disturbance: ``d(t) -> (nv,)`` torque in [N m]; a ``sample(t_array)`` method (as on
            :class:`~tsmc_pin.simulation.inputs.SineDisturbance`) is used when present.
        q0: Initial joint positions; None: ``options.q0``.
        v0: Initial velocity; None: ``options.v0``.
    """

    mass_scale: Vector | None = None
    controller: Controller | None = None
    seed: int | None = None
    noise: Vector | None = None
    disturbance: Disturbance | None = None
    q0: Vector | None = None
    v0: Vector | None = None


@dataclass(frozen=True)
class Divergence:
    """Where a sample diverged, as :class:`~tsmc_pin.errors.SimulationDiverged` says it.

    Attributes:
        t: Time of the first bad state in [s].
        index: Its sample index (the partial run holds samples ``0 .. index - 1``).
        joint: The first non-finite joint, or the fastest one; None if unknown.
        reason: ``"the state is not finite"`` or ``"the joint speed exceeds ..."``.
    """

    t: float
    index: int
    joint: str | None
    reason: str


@dataclass(frozen=True, eq=False)
class SampleOutcome:
    """What a sweep needs of one sample: the row metrics of its run, or of its partial run.

    The metrics are those of the :class:`~tsmc_pin.Result` :func:`~tsmc_pin.simulate` returns
    for the sample (of ``SimulationDiverged.result`` when it diverged): bit for bit on
    Pinocchio's dynamics, to rounding on the compiled ones (see :attr:`dynamics`).

    Attributes:
        iae: ``Result.iae()``, per joint in [rad s].
        max_abs_e: ``max |e|`` per joint over the run, in [rad].
        torque_max: ``Result.torque_max()``, per joint in [N m].
        diverged: Where the sample diverged, or None.
        trajectory: When asked for, ``t, q, v, e, tau`` as the result holds them.
        engine: ``"lockstep"``, or ``"serial"`` for a batch simulated sample by sample.
        dynamics: The plant's ABA: ``"compiled"`` (:mod:`tsmc_pin.models.compiled_tree`, equal
            to the serial run to rounding) or ``"pinocchio"`` (bit for bit).
    """

    iae: FloatArray
    max_abs_e: FloatArray
    torque_max: FloatArray
    diverged: Divergence | None = None
    trajectory: dict[str, FloatArray] | None = None
    engine: str = "lockstep"
    dynamics: str = "pinocchio"

    @property
    def status(self) -> str:
        """``"ok"`` or ``"diverged"``."""
        return "ok" if self.diverged is None else "diverged"


# ---------------------------------------------------------------------------------------------
# The entry point.


def simulate_batch(
    plant: PinocchioModel,
    controller: Controller,
    reference: Reference,
    options: SimulationOptions,
    samples: Sequence[BatchSample],
    *,
    scale_inertia: bool = False,
    keep_trajectories: bool = False,
    batch_size: int | None = None,
    progress: Callable[[int], None] | None = None,
    dynamics: str = "auto",
    stop: threading.Event | None = None,
) -> list[SampleOutcome]:
    """Simulate every sample of ``samples`` as :func:`~tsmc_pin.simulate` would, in lockstep.

    Sample ``i`` is the run ``simulate(plant.with_mass_scale(mass_scale), controller_i,
    reference, ..., noise=noise_i, seed=seed_i, disturbance=d_i, q0=q0_i, v0=v0_i)`` with the
    batch's duration, step, integrator, control and torque limits (``options``), and its
    outcome holds that run's metrics (see ``dynamics``). The samples are run in batches of
    ``batch_size`` one after the other (a worker's share of a sweep is one call).

    Args:
        plant: The nominal plant; a sample's own masses scale its bodies.
        controller: The law, on its nominal model; samples may bring their own gains.
        reference: ``ref(t) -> (x, v, a)``, shared (see :func:`~tsmc_pin.simulate`).
        options: The shared settings, and the defaults of a sample's seed, noise and state.
        samples: One :class:`BatchSample` per run.
        scale_inertia: Scale the rotational inertias with the masses (as
            :meth:`~tsmc_pin.DynamicsModel.with_mass_scale`).
        keep_trajectories: Return each run's ``t, q, v, e, tau`` (memory grows with the
            steps; without it nothing does).
        batch_size: Samples advanced together; None: :func:`batch_size`, bounded by the
            memory limit of :mod:`tsmc_pin.bounds`.
        progress: Called with the number of steps of samples done after each block.
        dynamics: The dynamics of the batch: ``"compiled"`` -- the plant's ABA, the RK4
            or Euler step and a Pinocchio controller model's RNEA compiled for every row
            (:mod:`tsmc_pin.models.compiled_tree`), equal to ``simulate()`` to rounding
            (about 1e-13, held to 1e-12 by the tests); ``"pinocchio"`` -- Pinocchio's own
            calls, bit for bit ``simulate()``; ``"auto"`` (default) -- compiled when numba is
            installed and ``TSMC_PIN_JIT`` is not 0 and the arm has only revolute and
            prismatic joints, else Pinocchio's.
        stop: An event another thread may set to end the call: checked before each sample
            and each block of :data:`~tsmc_pin.simulation.loops.BLOCK` steps, it raises
            :class:`BatchStopped` (what the samples had done is dropped).

    Returns:
        One :class:`SampleOutcome` per sample, in order.

    Raises:
        ParameterError: If an option or a sample's value is out of range (naming the sample).
        ModelError: If the controllers and the plant do not fit together.
        ResourceLimitError: If a batch needs more memory, or the samples more time, than the
            limits of :mod:`tsmc_pin.bounds` allow.
        BatchStopped: If ``stop`` was set.
    """
    if not isinstance(options, SimulationOptions):
        raise ParameterError("options", options, "a SimulationOptions")
    if not isinstance(controller, Controller):
        raise ModelError(
            f"the controller must be a tsmc_pin Controller, got {type(controller).__name__}"
        )
    samples = list(samples)
    for index, sample in enumerate(samples):
        if not isinstance(sample, BatchSample):
            raise ParameterError(f"samples[{index}]", sample, "a BatchSample")
    if dynamics not in DYNAMICS:
        raise ParameterError("dynamics", dynamics, " or ".join(map(repr, DYNAMICS)))
    compiled = _compiled(plant, dynamics)  # refuses "compiled" where it cannot run
    if not samples:
        return []
    refusal = lockstep_refusal(plant, controller, options)
    nq, nv = int(getattr(plant, "nq", 0)), int(getattr(plant, "nv", 0))
    steps = options.steps
    if refusal is not None:
        logger.info("running %d samples one by one: %s", len(samples), refusal)
        bounds.check(_estimate(len(samples), 1, steps, nq, nv, keep_trajectories, options))
        alone: list[SampleOutcome] = []
        for sample in samples:
            _check_stop(stop)
            alone.append(
                _serial(
                    plant, controller, reference, options, sample, scale_inertia, keep_trajectories
                )
            )
        return alone
    size = batch_size_for(len(samples), steps, nq, nv, keep_trajectories, batch_size)
    bounds.check(_estimate(len(samples), size, steps, nq, nv, keep_trajectories, options))
    assert isinstance(controller, InverseDynamicsController)  # lockstep_refusal checked it
    shared = _Shared.prepare(plant, controller, reference, options, compiled)
    members = [
        _Member.prepare(index, sample, shared, scale_inertia)
        for index, sample in enumerate(samples)
    ]
    outcomes: list[SampleOutcome] = []
    for start in range(0, len(members), size):
        part = members[start : start + size]
        outcomes.extend(_Batch(shared, part, keep_trajectories, progress, stop).run())
    return outcomes


class BatchStopped(Exception):
    """A :func:`simulate_batch` call ended by its ``stop`` event."""


def _check_stop(stop: threading.Event | None) -> None:
    if stop is not None and stop.is_set():
        raise BatchStopped("the batch was stopped")


def lockstep_refusal(plant: Any, controller: Any, options: SimulationOptions) -> str | None:
    """Why these runs cannot advance in lockstep (:func:`simulate_batch` then runs them one by
    one), or None if they can."""
    if not isinstance(plant, PinocchioModel):
        return f"the plant is a {type(plant).__name__}, not a PinocchioModel"
    if plant.nq != plant.nv:
        return "the arm has continuous joints (nq != nv)"
    if plant.mimic is not None:
        return "the arm has mimic joints (Pinocchio's ABA refuses them)"
    if options.integrator not in _STEPPERS:
        return f"no lockstep stepper for the integrator {options.integrator!r}"
    if not isinstance(controller, InverseDynamicsController):
        return f"{type(controller).__name__} is not an inverse-dynamics controller"
    if type(controller)._bind_rows is InverseDynamicsController._bind_rows:
        return f"{type(controller).__name__} has no acceleration law on rows of samples"
    if controller.model._inverse_rows(1) is None:
        return f"the controller's model {controller.model!r} has no inverse dynamics on rows"
    return None


def _compiled(plant: Any, dynamics: str) -> bool:
    """Whether a batch on ``plant`` uses the compiled dynamics (``dynamics="compiled"``
    without numba, or on an arm the kernels do not take, is refused)."""
    if dynamics == "pinocchio":
        return False
    if not isinstance(plant, PinocchioModel):
        reason: str | None = f"the plant is a {type(plant).__name__}, not a PinocchioModel"
    else:
        reason = compiled_tree.unsupported(plant.model)
    if reason is None and compiled_tree.kernels(None if dynamics == "auto" else True) is None:
        reason = "numba is not installed"
    if reason is not None and dynamics == "compiled":
        raise ParameterError("dynamics", dynamics, f"'auto' or 'pinocchio' ({reason})")
    return reason is None


def compiled_steps(
    plant: Any, controller: Any, options: SimulationOptions, dynamics: str = "auto"
) -> bool:
    """Whether a lockstep batch of these runs steps in compiled code that releases the GIL:
    the compiled dynamics (``dynamics``, see :func:`simulate_batch`) with the compiled law and
    inverse dynamics (the torque held over the step; ``control="continuous"`` evaluates the
    law in numpy at every stage). Threads of one process then advance such batches in
    parallel (:func:`tsmc_pin.sweep.run_sweep` runs them so).

    Raises:
        ParameterError: If ``dynamics`` is ``"compiled"`` and the compiled dynamics cannot run.
    """
    if lockstep_refusal(plant, controller, options) is not None or options.continuous:
        return False
    return _compiled(plant, dynamics)


def check_compiled(plant: Any) -> None:
    """Refuse ``dynamics="compiled"`` on ``plant`` if the compiled dynamics cannot run it.

    Raises:
        ParameterError: Naming why (no numba, a joint the kernels do not take, another plant).
    """
    _compiled(plant, "compiled")


def _compiled_inverse(model: Any, rows: int) -> Callable[..., None] | None:
    """The compiled RNEA of a Pinocchio controller model on ``rows`` rows (None for another
    model, or an arm the kernels do not take)."""
    if not isinstance(model, PinocchioModel) or compiled_tree.unsupported(model.model):
        return None
    forward = CompiledForward.build([model.model], rows)
    if forward is None:
        return None
    kernel, arrays = forward.kernels["inverse"], forward._arrays

    def inverse(q: FloatArray, v: FloatArray, a: FloatArray, out: FloatArray) -> None:
        kernel(*arrays, q, v, a, out)

    return inverse


def batch_size(
    count: int,
    steps: int,
    nq: int,
    nv: int,
    keep_trajectories: bool = False,
    *,
    room: float | None = None,
) -> int:
    """The automatic batch size: at most :data:`MAX_BATCH` and ``count``, and as many samples
    as ``room`` bytes (default: the memory limit of :mod:`tsmc_pin.bounds` less a process's
    base) hold besides a batch's fixed part (at least one)."""
    if room is None:
        room = bounds.max_memory() - bounds.BASE_BYTES
    room -= bounds.lockstep_fixed_bytes(nv)
    per_sample = bounds.lockstep_bytes_per_sample(steps, nq, nv, keep_trajectories)
    fits = int(room // per_sample) if math.isfinite(room) else MAX_BATCH
    return max(1, min(MAX_BATCH, count, fits))


def batch_size_for(
    count: int, steps: int, nq: int, nv: int, keep: bool, requested: int | None
) -> int:
    """``requested`` (checked), or :func:`batch_size`."""
    if requested is None:
        return batch_size(count, steps, nq, nv, keep)
    if isinstance(requested, bool) or not isinstance(requested, (int, np.integer)):
        raise ParameterError("batch_size", requested, "a whole number >= 1, or None")
    if requested < 1:
        raise ParameterError("batch_size", requested, "a whole number >= 1, or None")
    return min(int(requested), count)


def _estimate(
    count: int, size: int, steps: int, nq: int, nv: int, keep: bool, options: SimulationOptions
) -> bounds.Estimate:
    return bounds.lockstep(
        count, size, steps, nq, nv, keep_trajectories=keep, continuous=options.continuous
    )


# ---------------------------------------------------------------------------------------------
# What every sample shares, and what each has of its own.


@dataclass(frozen=True, eq=False)
class _Shared:
    """The shared inputs of a batch, sampled once."""

    plant: PinocchioModel
    controller: InverseDynamicsController
    options: SimulationOptions
    t: FloatArray
    x_ref: FloatArray  # (steps + 1, 2, 1, nv): (q_ref, v_ref) at each sample time
    q_ref: FloatArray
    v_ref: FloatArray
    a_ref: FloatArray
    limits: FloatArray | None
    half_times: FloatArray  # t_k + h/2: where RK4's middle stages sample the disturbance
    half_ref: FloatArray | None  # (steps, 2, 1, nv): (q_ref, v_ref) there, control per stage
    half_a_ref: FloatArray | None
    joint_names: tuple[str, ...]
    compiled: bool  # the compiled plant and RNEA (models.compiled_tree)

    @classmethod
    def prepare(
        cls,
        plant: PinocchioModel,
        controller: InverseDynamicsController,
        reference: Reference,
        options: SimulationOptions,
        compiled: bool = False,
    ) -> _Shared:
        if not callable(reference):
            raise ParameterError("reference", reference, "a callable t -> (x, v, a)")
        cmodel = controller.model
        if (cmodel.nq, cmodel.nv) != (plant.nq, plant.nv):
            raise ModelError(
                f"the controller's model has nq={cmodel.nq}, nv={cmodel.nv} but the plant "
                f"has nq={plant.nq}, nv={plant.nv}"
            )
        options.warn_if_rounded()  # the bounds are checked by simulate_batch
        nv, steps, dt = plant.nv, options.steps, options.dt
        t = np.arange(steps + 1) * dt
        x_ref, v_ref, a_ref = sample_reference(reference, t, nv)
        q_ref = plant.neutral() + x_ref
        pairs = np.ascontiguousarray(np.stack([q_ref, v_ref], axis=1)[:, :, None, :])
        limits = None
        if options.torque_limits is not None:
            limits = check_range("torque_limits", options.torque_limits, nv, low=0.0)
        half_times = t[:-1] + 0.5 * dt
        half_ref = half_a_ref = None
        if options.continuous:  # the reference between samples, read by per-stage control
            x_half, v_half, half_a_ref = sample_reference(reference, half_times, nv)
            q_half = plant.neutral() + x_half
            half_ref = np.ascontiguousarray(np.stack([q_half, v_half], axis=1)[:, :, None, :])
        return cls(
            plant, controller, options, t, pairs, q_ref, v_ref, a_ref, limits,
            half_times, half_ref, half_a_ref, joint_names(plant), compiled,
        )  # fmt: skip


@dataclass(eq=False)
class _Member:
    """One sample of a batch: its plant, law, state and inputs, checked before any step."""

    index: int
    scale: FloatArray | None  # factors on its plant's masses (its model is built per batch)
    scale_inertia: bool
    controller: InverseDynamicsController
    x0: FloatArray  # (q0, v0)
    noise: FloatArray  # half-width per joint
    streams: tuple[np.random.Generator, np.random.Generator] | None  # q noise, v noise
    disturbance: Disturbance | None
    outcome: SampleOutcome | None = None  # once it finished or diverged

    @classmethod
    def prepare(
        cls, index: int, sample: BatchSample, shared: _Shared, scale_inertia: bool
    ) -> _Member:
        plant, options, nv = shared.plant, shared.options, shared.plant.nv
        label = f"samples[{index}]"
        try:
            scale = None
            if sample.mass_scale is not None:
                scale = as_vector(
                    "mass_scale", sample.mass_scale, len(plant.body_names), broadcast=True
                )
                if not np.all(scale > 0):
                    raise ParameterError("mass_scale", sample.mass_scale, "factors > 0")
            controller = shared.controller if sample.controller is None else sample.controller
            if not isinstance(controller, InverseDynamicsController) or (
                type(controller) is not type(shared.controller)
                or controller.model is not shared.controller.model
            ):
                raise ModelError(
                    f"{label}: its controller must be a {type(shared.controller).__name__} on "
                    "the batch controller's model object"
                )
            state = _initial_state(plant, shared, sample, options)
            noise = check_range(
                "noise",
                options.noise if sample.noise is None else sample.noise,
                nv,
                low=0.0,
                high=MAX_NOISE,
                low_inclusive=True,
                high_inclusive=True,
            )
            seed = as_seed("seed", options.seed if sample.seed is None else sample.seed)
        except ParameterError as err:
            raise ParameterError(f"{label}: {err.name}", err.value, err.allowed) from None
        streams = None
        if np.any(noise > 0):
            first = np.random.default_rng(seed)  # simulate() draws q's noise, then v's
            bits = copy.deepcopy(first.bit_generator)
            assert isinstance(bits, np.random.PCG64)  # default_rng's
            bits.advance((options.steps + 1) * nv)  # one 64-bit output per uniform double
            streams = (first, np.random.Generator(bits))
        disturbance = sample.disturbance
        if disturbance is not None and not callable(disturbance):
            raise ParameterError(
                f"{label}: disturbance", disturbance, "a callable t -> (nv,) torque"
            )
        return cls(index, scale, scale_inertia, controller, state, noise, streams, disturbance)


def _initial_state(
    plant: PinocchioModel, shared: _Shared, sample: BatchSample, options: SimulationOptions
) -> FloatArray:
    """``(q0, v0)`` as :class:`~tsmc_pin.simulation.inputs.RunInputs` makes them."""
    nv = plant.nv
    q0 = options.q0 if sample.q0 is None else sample.q0
    v0 = options.v0 if sample.v0 is None else sample.v0
    if q0 is None:
        configuration = shared.q_ref[0].copy()
    else:
        configuration = plant.configuration(as_vector("q0", q0, nv, broadcast=True))
    velocity = shared.v_ref[0].copy() if v0 is None else as_vector("v0", v0, nv, broadcast=True)
    return np.concatenate([configuration, velocity])


# ---------------------------------------------------------------------------------------------
# The steppers: the integrators of .integrators on rows of samples.


class _RK4Rows:
    """RK4 (torque held) on ``rows`` samples: the lean loop's ``_rk4_vector`` per row."""

    def __init__(self, rows: int, n: int, dt: float, forward: Any) -> None:
        two = 2 * n
        sixth = dt / 6.0
        self.weights = np.array([1.0, sixth, 2.0 * sixth, 2.0 * sixth, sixth])
        terms = np.zeros((rows, 5, 3 * n))
        self.x = terms[:, 1, :two]
        self.x_copy = terms[:, 0, n:]
        self.slopes = terms[:, :, n:]  # (rows, 5, 2n): (x_k, k1 .. k4) of each row
        self.q = [terms[:, i, :n] for i in range(1, 5)]
        self.v = [terms[:, i, n:two] for i in range(1, 5)]
        self.a = [terms[:, i, two:] for i in range(1, 5)]
        self.stage_x = [terms[:, i, :two] for i in range(1, 5)]
        self.k = [terms[:, i, n:] for i in range(1, 5)]
        self.factors = (np.full(two, 0.5 * dt), np.full(two, 0.5 * dt), np.full(two, dt))
        self.slope, self.x_next = np.empty((rows, two)), np.empty((rows, two))
        self.q_in, self.v_in, self.a_out = (np.empty((rows, n)) for _ in range(3))
        self.forward, self.dt = forward, dt
        self.fused = hasattr(forward, "rk4")

    def step(
        self, u1: FloatArray, u2: FloatArray, u4: FloatArray, control: StageControl | None = None
    ) -> FloatArray:
        """One step under the inputs held at the fractions 0, 1/2, 1 of the step; with
        ``control``, the input of stages 2 to 4 is ``control(j, q, v)`` at the stage's state
        (``j`` the fraction's index, as ``Stepper.controlled``) and ``u1`` the first's."""
        if control is None and self.fused:  # the whole step in one compiled call
            self.forward.rk4(self.x, u1, u2, u4, self.dt)
            return self.x
        add, multiply = np.add, np.multiply
        q_in, v_in, a_out, forward, x = self.q_in, self.v_in, self.a_out, self.forward, self.x
        for i, u in enumerate((u1, u2, u2, u4)):
            if control is not None and i > 0:
                u = control((0, 1, 1, 2)[i], self.q[i], self.v[i])
            if forward.strided:  # it reads and writes the rows where they are
                forward(self.q[i], self.v[i], u, self.a[i])
            else:
                q_in[...] = self.q[i]
                v_in[...] = self.v[i]
                forward(q_in, v_in, u, a_out)
                self.a[i][...] = a_out
            if i < 3:
                multiply(self.k[i], self.factors[i], self.slope)
                add(x, self.slope, self.stage_x[i + 1])
        self.x_copy[...] = x
        np.matmul(self.weights, self.slopes, self.x_next)  # one (5,) @ (5, 2n) per row
        x[...] = self.x_next
        return x


class _EulerRows:
    """Semi-implicit Euler on ``rows`` samples: ``v' = v + h a``, ``q' = q + h v'``."""

    def __init__(self, rows: int, n: int, dt: float, forward: Any) -> None:
        self.x = np.zeros((rows, 2 * n))
        self.q, self.v = self.x[:, :n], self.x[:, n:]
        self.q_in, self.v_in, self.a_out = (np.empty((rows, n)) for _ in range(3))
        self.h, self.forward = dt, forward

    def step(
        self, u1: FloatArray, u2: FloatArray, u4: FloatArray, control: StageControl | None = None
    ) -> FloatArray:
        if hasattr(self.forward, "euler"):  # compiled: the step in one call
            self.forward.euler(self.x, u1, self.h)
            return self.x
        self.q_in[...] = self.q
        self.v_in[...] = self.v
        self.forward(self.q_in, self.v_in, u1, self.a_out)
        v_next = self.v_in + self.h * self.a_out
        self.q[...] = self.q_in + self.h * v_next
        self.v[...] = v_next
        return self.x


_STEPPERS: dict[str, type[_RK4Rows] | type[_EulerRows]] = {"rk4": _RK4Rows, "euler": _EulerRows}


# ---------------------------------------------------------------------------------------------
# One batch.


class _Noise:
    """The measurement noise of every member, drawn by blocks of rows from each sample's own
    two streams: rows ``k`` as ``(2, samples, n)`` (q's, v's); a sample without noise adds
    -0.0, which leaves every number as it is."""

    def __init__(self, members: list[_Member], steps: int, n: int) -> None:
        self.members, self.steps, self.n = members, steps, n
        self.rows = np.empty((0, 2, len(members), n))
        self.first = 0  # sample index of rows[0]

    def block(self, start: int, stop: int, active: list[int]) -> FloatArray:
        """Rows ``start .. stop - 1`` of the ``active`` members, ``(rows, 2, len(active), n)``
        (rows before ``start`` are dropped: blocks come in order)."""
        self.ensure(start, stop)
        offset = start - self.first
        return np.ascontiguousarray(self.rows[offset : offset + stop - start][:, :, active])

    def row(self, k: int, member: int) -> FloatArray:
        """Member ``member``'s noise at sample ``k``, ``(2, n)``."""
        self.ensure(k, k + 1)
        return self.rows[k - self.first, :, member]

    def ensure(self, start: int, stop: int) -> None:
        have = self.first + len(self.rows)
        if stop <= have:
            return
        count = max(stop - have, min(NOISE_ROWS, self.steps + 1 - have))
        fresh = np.full((count, 2, len(self.members), self.n), -0.0)
        multiply = np.multiply
        for b, m in enumerate(self.members):
            if m.streams is not None and m.outcome is None:
                q_stream, v_stream = m.streams
                multiply(q_stream.uniform(-1.0, 1.0, (count, self.n)), m.noise, fresh[:, 0, b])
                multiply(v_stream.uniform(-1.0, 1.0, (count, self.n)), m.noise, fresh[:, 1, b])
        kept = self.rows[max(0, start - self.first) :]
        self.rows = np.concatenate([kept, fresh]) if len(kept) else fresh
        self.first = have - len(kept)


class _Batch:
    """The samples of one batch, advanced block by block until each finishes or diverges.

    Members keep their place (``slot``) in the batch's histories and noise; the samples still
    running (``active``) are the rows of the stepper, the law and the buffers, which are
    rebuilt without a sample that diverges.
    """

    def __init__(
        self,
        shared: _Shared,
        members: list[_Member],
        keep: bool,
        progress: Callable[[int], None] | None,
        stop: threading.Event | None = None,
    ) -> None:
        self.shared, self.members, self.progress, self.stop = shared, members, progress, stop
        n, steps = shared.plant.nv, shared.options.steps
        for m in members:
            m.outcome = None
        # The running samples' metrics so far, rows as the stepper's (see _record).
        self.iae, self.max_e, self.tau_max = (np.zeros((len(members), n)) for _ in range(3))
        self.noise = (
            _Noise(members, steps, n) if any(m.streams is not None for m in members) else None
        )
        self.disturbed = any(m.disturbance is not None for m in members)
        plant = shared.plant
        self.models = [  # each sample's plant, without the Data a PinocchioModel would add
            plant.model
            if m.scale is None
            else plant._mass_scaled(m.scale, scale_inertia=m.scale_inertia)
            for m in members
        ]
        self.rk4 = shared.options.integrator == "rk4"
        self.history: dict[str, FloatArray] | None = None
        if keep:  # (steps + 1, samples, n) each
            size = len(members)
            self.history = {k: np.full((steps + 1, size, n), np.nan) for k in ("q", "v", "tau")}
        self.active: list[int] = []

    def _build(self, active: list[int]) -> None:
        """The stepper, law and buffers of the ``active`` members."""
        shared, n = self.shared, self.shared.plant.nv
        members = [self.members[i] for i in active]
        rows = len(members)
        self.active = active
        own = any(m.scale is not None for m in members)
        forward: Any = None
        if shared.compiled:
            if own:
                forward = CompiledForward.build([self.models[i] for i in active])
            else:
                forward = CompiledForward.build([shared.plant.model], rows)
        if forward is None and own:
            forward = StackedForward([self.models[i] for i in active])
        elif forward is None:
            forward = PooledForward(shared.plant.model)
        self.dynamics = "compiled" if isinstance(forward, CompiledForward) else "pinocchio"
        self.stepper = _STEPPERS[shared.options.integrator](rows, n, shared.options.dt, forward)
        # A single run's lean loop uses the kernels (compiled when numba is on); its general
        # loop, which re-evaluates the control at every stage, Controller._torque (numpy).
        jit = False if shared.options.continuous else None
        law = shared.controller._bind_rows([m.controller for m in members], jit)
        assert law is not None
        self.law = law
        self.law_error = law.error.reshape(rows, 2, n).transpose(1, 0, 2)  # (e, ė) planes
        inverse = None
        if shared.compiled and jit is None:
            inverse = _compiled_inverse(shared.controller.model, rows)
        if inverse is None:
            inverse = shared.controller.model._inverse_rows(rows, jit)
        assert inverse is not None  # lockstep_refusal checked it
        self.inverse: Callable[[FloatArray, FloatArray, FloatArray, FloatArray], None] = inverse
        self.measured = np.empty((2, rows, n))
        self.tau = np.empty((rows, n))
        self.u = np.empty((3, rows, n))
        self.stage_tau, self.stage_u = np.empty((rows, n)), np.empty((rows, n))
        self.x_pairs = self.stepper.x.reshape(rows, 2, n).transpose(1, 0, 2)  # (q, v) planes
        assert np.shares_memory(self.law_error, law.error)
        assert np.shares_memory(self.x_pairs, self.stepper.x)

    def run(self) -> list[SampleOutcome]:
        steps = self.shared.options.steps
        self._build(list(range(len(self.members))))
        self.stepper.x[...] = np.stack([m.x0 for m in self.members])
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for start in range(0, steps, BLOCK):
                _check_stop(self.stop)
                stop = min(start + BLOCK, steps)
                x_block, tau_block = self._block(start, stop)
                running = self._record(start, stop, x_block, tau_block)
                if self.progress is not None:
                    self.progress((stop - start) * len(self.active))
                if not running:
                    break
                if len(running) < len(self.active):  # the others go on without the diverged
                    rows = [self.active.index(i) for i in running]
                    state = self.stepper.x[rows]
                    metrics = self.iae[rows], self.max_e[rows], self.tau_max[rows]
                    self._build(running)
                    self.stepper.x[...] = state
                    self.iae, self.max_e, self.tau_max = metrics
            else:
                for row in range(len(self.active)):
                    self._complete(row)
        outcomes = [m.outcome for m in self.members]
        assert all(o is not None for o in outcomes)
        return outcomes  # type: ignore[return-value]

    def _block(self, start: int, stop: int) -> tuple[FloatArray, FloatArray]:
        """Advance the running samples over steps ``start .. stop - 1``; returns their states
        ``(rows + 1, samples, 2n)`` (row 0: the block's start) and torques
        ``(rows, samples, n)``. Per step, the lean loop's: measure, error, law, inverse
        dynamics, clip, integrate."""
        shared, n = self.shared, self.shared.plant.nv
        rows, count = stop - start, len(self.active)
        x_block = np.empty((rows + 1, count, 2 * n))
        tau_block = np.empty((rows, count, n))
        noise = None if self.noise is None else self.noise.block(start, stop, self.active)
        d_full, d_half = self._disturbance(start, stop) if self.disturbed else (None, None)
        x_ref, a_ref, limits = shared.x_ref, shared.a_ref, shared.limits
        lower = None if limits is None else -limits
        stepper, inverse, acceleration = self.stepper, self.inverse, self.law.acceleration
        law_error, measured, tau, u, x_pairs = (
            self.law_error, self.measured, self.tau, self.u, self.x_pairs
        )  # fmt: skip
        q_m, v_m = measured[0], measured[1]
        add, subtract, clip, step = np.add, np.subtract, np.clip, stepper.step
        continuous = shared.options.continuous
        x_block[0] = stepper.x
        for j in range(rows):
            k = start + j
            if noise is not None:
                add(x_pairs, noise[j], measured)
            else:
                measured[...] = x_pairs
            subtract(measured, x_ref[k], law_error)
            inverse(q_m, v_m, acceleration(a_ref[k]), tau)
            if limits is not None:
                clip(tau, lower, limits, out=tau)
            tau_block[j] = tau
            control = None
            if continuous:
                control = self._stage_control(k, j, noise, d_full, d_half)
            if d_full is not None and d_half is not None:
                add(tau, d_full[j], u[0])
                add(tau, d_half[j], u[1])
                add(tau, d_full[j + 1], u[2])
                x_block[j + 1] = step(u[0], u[1], u[2], control)
            else:
                x_block[j + 1] = step(tau, tau, tau, control)
        return x_block, tau_block

    def _stage_control(
        self,
        k: int,
        j: int,
        noise: FloatArray | None,
        d_full: FloatArray | None,
        d_half: FloatArray | None,
    ) -> StageControl:
        """The input of the later stages of step ``k`` (row ``j`` of the block), as a single
        run's general loop makes it: the law at the stage's state with the step's noise and the
        reference at the stage's time, clipped, plus the disturbance there."""
        shared = self.shared
        measured, tau, u, law_error = self.measured, self.stage_tau, self.stage_u, self.law_error
        acceleration, inverse, limits = self.law.acceleration, self.inverse, shared.limits
        assert shared.half_ref is not None and shared.half_a_ref is not None
        add, subtract = np.add, np.subtract

        def control(stage: int, q: FloatArray, v: FloatArray) -> FloatArray:
            if stage == 1:  # at t_k + h/2
                x_ref, a_ref = shared.half_ref[k], shared.half_a_ref[k]  # type: ignore[index]
                d = None if d_half is None else d_half[j]
            else:  # at t_k + h
                x_ref, a_ref = shared.x_ref[k + 1], shared.a_ref[k + 1]
                d = None if d_full is None else d_full[j + 1]
            if noise is not None:
                add(q, noise[j, 0], measured[0])
                add(v, noise[j, 1], measured[1])
            else:
                measured[0], measured[1] = q, v
            subtract(measured, x_ref, law_error)
            inverse(measured[0], measured[1], acceleration(a_ref), tau)
            if limits is not None:
                np.clip(tau, -limits, limits, out=tau)
            if d is None:
                return tau
            return add(tau, d, u)  # type: ignore[no-any-return]

        return control

    def _disturbance(self, start: int, stop: int) -> tuple[FloatArray, FloatArray]:
        """``d`` at ``t_start .. t_stop`` ``(rows + 1, samples, n)`` and at the half steps
        ``(rows, samples, n)``; -0.0 for a sample without one."""
        shared, n = self.shared, self.shared.plant.nv
        rows, count = stop - start, len(self.active)
        full = np.full((rows + 1, count, n), -0.0)
        half = np.full((rows, count, n), -0.0)
        times, half_times = shared.t[start : stop + 1], shared.half_times[start:stop]
        for b, i in enumerate(self.active):
            d = self.members[i].disturbance
            if d is None:
                continue
            try:
                full[:, b] = sample_disturbance(d, times, n)
                if self.rk4:
                    half[:, b] = sample_disturbance(d, half_times, n)
            except ParameterError as err:
                raise ParameterError(
                    f"samples[{self.members[i].index}]: {err.name}", err.value, err.allowed
                ) from None
        return full, half

    def _record(
        self, start: int, stop: int, x_block: FloatArray, tau_block: FloatArray
    ) -> list[int]:
        """Check the block's new states as a single run checks its own, add the block to the
        metrics of every sample (up to its first bad state) and return the samples still
        running."""
        shared, n = self.shared, self.shared.plant.nv
        rows = stop - start
        velocities = x_block[:, :, n:]
        norms = np.einsum("sbn,sbn->sb", velocities[1:], velocities[1:])
        bad: dict[int, int] = {}
        for b in map(int, np.flatnonzero(~np.all(norms < _LIMIT2 * (1.0 - 1e-9), axis=0))):
            row = first_bad_row(velocities[:, b], 0, rows)  # simulate()'s own test
            if row is not None:
                bad[b] = row  # the sample's run holds rows 0 .. row - 1 of the block
        abs_e = np.abs(x_block[:, :, :n] - shared.x_ref[start : stop + 1, 0])
        widths = np.diff(shared.t[start : stop + 1])[:, None, None]
        trapezoids = 0.5 * (abs_e[1:] + abs_e[:-1]) * widths  # metrics.iae's terms
        magnitudes = np.abs(tau_block)
        if self.history is not None:
            slots = np.asarray(self.active)
            self.history["q"][start : stop + 1, slots] = x_block[:, :, :n]
            self.history["v"][start : stop + 1, slots] = x_block[:, :, n:]
            self.history["tau"][start:stop, slots] = tau_block
        iae, max_e, tau_max = self.iae, self.max_e, self.tau_max
        before = (iae[list(bad)].copy(), max_e[list(bad)].copy(), tau_max[list(bad)].copy())
        # A sequential sum over time, as numpy's axis-0 sum in metrics.iae: the same bits.
        add, maximum = np.add, np.maximum
        for r in range(rows):
            add(iae, trapezoids[r], iae)
        if start == 0:
            maximum(max_e, abs_e[0], out=max_e)
        maximum(max_e, abs_e[1:].max(axis=0), out=max_e)
        maximum(tau_max, magnitudes.max(axis=0), out=tau_max)
        for (b, end), iae_b, max_e_b, tau_max_b in zip(bad.items(), *before):
            # The diverged sample's partial run: its metrics again from before the block, over
            # its rows only; its applied torques are all rows of the result but the last.
            index = start + end
            for r in range(end - 1):
                add(iae_b, trapezoids[r, b], iae_b)
            if start == 0:
                maximum(max_e_b, abs_e[0, b], out=max_e_b)
            if end > 1:
                maximum(max_e_b, abs_e[1:end, b].max(axis=0), out=max_e_b)
            applied = (index - 1 if index > 1 else 1) - start
            if applied > 0:
                maximum(tau_max_b, magnitudes[:applied, b].max(axis=0), out=tau_max_b)
            iae[b], max_e[b], tau_max[b] = iae_b, max_e_b, tau_max_b
            self._diverged(b, index, x_block[end, b])
        return [i for b, i in enumerate(self.active) if b not in bad]

    def _diverged(self, row: int, index: int, state: FloatArray) -> None:
        shared, slot, n = self.shared, self.active[row], self.shared.plant.nv
        reason, joint = divergence_cause(state[:n], state[n:], shared.joint_names)
        divergence = Divergence(float(shared.t[index]), index, joint, reason)
        self.members[slot].outcome = SampleOutcome(
            self.iae[row].copy(),
            self.max_e[row].copy(),
            self.tau_max[row].copy(),
            divergence,
            self._trajectory(slot, index, final=False),
            dynamics=self.dynamics,
        )

    def _complete(self, row: int) -> None:
        slot, steps = self.active[row], self.shared.options.steps
        self.members[slot].outcome = SampleOutcome(
            self.iae[row].copy(),
            self.max_e[row].copy(),
            self.tau_max[row].copy(),
            None,
            self._trajectory(slot, steps + 1, final=True),
            dynamics=self.dynamics,
        )

    def _trajectory(self, slot: int, count: int, final: bool) -> dict[str, FloatArray] | None:
        """The result's ``t, q, v, e, tau`` over the sample's first ``count`` samples;
        ``final``: with the control at the final state (not applied), as a single run records
        it (through the controller's ``_torque``, as the single run does)."""
        if self.history is None:
            return None
        shared, m = self.shared, self.members[slot]
        q, v, tau = (self.history[k][:count, slot].copy() for k in ("q", "v", "tau"))
        if final:
            steps = shared.options.steps
            qn, vn = q[steps], v[steps]
            if m.streams is not None and self.noise is not None:
                noise = self.noise.row(steps, slot)
                qn, vn = qn + noise[0], vn + noise[1]
            tau_n = m.controller._torque(
                qn, vn, shared.q_ref[steps], shared.v_ref[steps], shared.a_ref[steps]
            )
            if shared.limits is not None:
                np.clip(tau_n, -shared.limits, shared.limits, out=tau_n)
            tau[steps] = tau_n
        e = q - shared.q_ref[:count]
        return {"t": shared.t[:count].copy(), "q": q, "v": v, "e": e, "tau": tau}


def _serial(
    plant: Any,
    controller: Controller,
    reference: Reference,
    options: SimulationOptions,
    sample: BatchSample,
    scale_inertia: bool,
    keep: bool,
) -> SampleOutcome:
    """One sample through :func:`~tsmc_pin.simulation.run` (runs that cannot go in
    lockstep)."""
    own = plant
    if sample.mass_scale is not None:
        own = plant.with_mass_scale(sample.mass_scale, scale_inertia=scale_inertia)
    changes = {
        name: getattr(sample, name)
        for name in ("seed", "noise", "q0", "v0")
        if getattr(sample, name) is not None
    }
    run_options = options.replace(**changes) if changes else options
    law = controller if sample.controller is None else sample.controller
    divergence = None
    try:
        result = run(own, law, reference, run_options, disturbance=sample.disturbance)
    except SimulationDiverged as err:
        result = err.result
        divergence = Divergence(err.t, len(result.t) if result else 0, err.joint, err.reason)
    assert result is not None
    trajectory = None
    if keep:
        trajectory = {name: getattr(result, name).copy() for name in ("t", "q", "v", "e", "tau")}
    return SampleOutcome(
        result.iae(),
        np.max(np.abs(result.e), axis=0),
        result.torque_max(),
        divergence,
        trajectory,
        engine="serial",
    )
