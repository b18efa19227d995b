r"""Fixed-step closed-loop simulation of a controller on a plant.

The loop, for :math:`k = 0, 1, \dots, N-1` with step :math:`h`:

1. measure: :math:`\tilde q_k = q_k \oplus n_q`, :math:`\tilde v_k = v_k + n_v`, with
   :math:`n_q, n_v` uniform in :math:`\pm` ``noise`` (seeded);
2. control: :math:`\tau_k` = ``controller.torque`` (measured state, reference at :math:`t_k`),
   clipped to the torque limits if any, and **held** over :math:`[t_k, t_k + h)`
   (zero-order hold);
3. integrate the plant :math:`M\dot v + Cv + G = \tau_k + d(t)` (eq. 19) over one step with
   classic RK4 (four forward-dynamics calls, :math:`d` at :math:`t_k`, :math:`t_k + h/2`,
   :math:`t_k + h`) or semi-implicit Euler (one call).

**Why zero-order hold.** The paper simulates "in MATLAB Simulink with fixed step size of
0.001" and says nothing more. A Simulink model whose controller is a continuous block and whose
solver is a fixed-step ``ode`` method would re-evaluate the controller at every solver stage;
a controller built from discrete blocks (or a MATLAB function with sample time 0.001) would
hold its output over each step. We model the controller as what it would be on a robot: a
digital controller running at 1 kHz, reading the sensors once per period and holding its
torque (ZOH), and integrate the continuous plant accurately with RK4 within each period. The
difference between the two readings of the paper is part of the replication's sensitivity
study (:mod:`tsmc_pin.experiments.paper`); ``control="continuous"`` is the other reading.

**Coordinates.** Initial positions and references are in tangent coordinates (see
:mod:`tsmc_pin.controllers.base`); the configuration is advanced with
:meth:`DynamicsModel.integrate`, which is plain addition for revolute and prismatic joints.

**Divergence.** A step whose state is not finite, or whose velocity norm exceeds
:data:`DIVERGENCE_LIMIT`, stops the run with :class:`~tsmc_pin.errors.SimulationDiverged`
carrying the time, the bad state, the first bad joint and the partial :class:`Result`.

**The package.** :mod:`.options` (the settings, checked), :mod:`.inputs` (the reference,
noise and disturbance sampled before the first step), :mod:`.integrators` (RK4 and
semi-implicit Euler, each written once), :mod:`.plant` (the seam for a physics engine:
:class:`Plant`, and :class:`ModelPlant` for any :class:`~tsmc_pin.DynamicsModel`),
:mod:`.loops` (the lean loop for the built-in laws, the general loop for the rest) and
:mod:`.recorder` (the histories, and the :class:`~tsmc_pin.Result` made of them).
``docs/performance.md`` has the measurements of the lean loop.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..controllers.base import Controller
from ..errors import ModelError
from ..models.base import DynamicsModel, FloatArray
from ..result import Result
from .inputs import Disturbance, Reference, RunInputs
from .integrators import INTEGRATORS, Stepper
from .loops import run_general, run_lean
from .mujoco_plant import MujocoOptions, MujocoPlant  # imports no mujoco (declares its schemes)
from .options import (
    CONTROLS,
    DIVERGENCE_LIMIT,
    MAX_NOISE,
    MAX_STEPS,
    Control,
    IntegratorName,
    SimulationOptions,
    check_run_size,
    check_step,
)
from .plant import ModelPlant, Plant, as_plant
from .recorder import Recorder

__all__ = [
    "CONTROLS",
    "DIVERGENCE_LIMIT",
    "INTEGRATORS",
    "MAX_NOISE",
    "MAX_STEPS",
    "ModelPlant",
    "MujocoOptions",
    "MujocoPlant",
    "Plant",
    "SimulationOptions",
    "Stepper",
    "check_run_size",
    "check_step",
    "run",
    "simulate",
]


def simulate(
    plant: DynamicsModel | Plant,
    controller: Controller,
    reference: Reference,
    duration: float,
    dt: float = 1e-3,
    q0: float | Sequence[float] | FloatArray | None = None,
    v0: float | Sequence[float] | FloatArray | None = None,
    noise: float | Sequence[float] | FloatArray = 0.0,
    seed: int | None = None,
    disturbance: Disturbance | None = None,
    torque_limits: float | Sequence[float] | FloatArray | None = None,
    integrator: IntegratorName = "rk4",
    progress: bool | float = False,
    control: Control = "zoh",
) -> Result:
    """Simulate ``controller`` driving ``plant`` along ``reference`` for ``duration`` seconds.

    Args:
        plant: The "true" dynamics (for instance Pinocchio ABA on a mass-perturbed copy), or a
            :class:`Plant` of another engine.
        controller: The feedback law; its model is the nominal one.
        reference: ``ref(t) -> (x_ref, v_ref, a_ref)`` in tangent coordinates, each of size
            ``nv`` or a scalar for every joint. It is evaluated at every sample time before the
            loop starts (it must depend on ``t`` only); a ``sample(t_array)`` method, as on
            :class:`~tsmc_pin.Sinusoid`, is used when present.
        duration: Simulated time in [s]; rounded to a whole number of steps.
        dt: Fixed step in [s] (the control period, 1 kHz by default).
        q0: Initial joint positions in tangent coordinates (size ``nv``), or a configuration
            (size ``nq``, when ``nq != nv``). Default: the reference at ``t = 0``.
        v0: Initial joint velocity in [rad/s] (size ``nv``). Default: the reference's.
        noise: Half-width of the uniform measurement noise on q and q̇, scalar or per joint.
        seed: Seed of the noise (:func:`numpy.random.default_rng`).
        disturbance: ``d(t) -> (nv,)`` external torque in [N m] added to the plant's input.
        torque_limits: Largest |tau| per joint in [N m]; the torque is clipped to it and the
            share of clipped steps is recorded in the metadata.
        integrator: ``"rk4"`` (default), ``"euler"`` (semi-implicit) or ``"ode3"``
            (Bogacki-Shampine, Simulink's ode3).
        progress: Show a tqdm progress bar on stderr: True, or a number of seconds after which
            to show it (so short runs show none).
        control: ``"zoh"`` (default): the torque is computed once per step and held.
            ``"continuous"``: with RK4, the controller is re-evaluated at every stage (at the
            stage's state and reference, with the step's noise sample), as a continuous
            controller block in a fixed-step Simulink model would be. Recorded torques are
            the first stage's.

    Returns:
        The :class:`~tsmc_pin.Result`, with ``N = round(duration / dt) + 1`` samples.

    Raises:
        ParameterError: If a number is out of range, not finite or of the wrong size.
        ModelError: If the controller's model and the plant differ in size.
        SimulationDiverged: If the state becomes non-finite or explodes (carries the partial
            result).
    """
    options = SimulationOptions(
        duration=duration,
        dt=dt,
        integrator=integrator,
        control=control,
        noise=noise,
        seed=seed,
        torque_limits=torque_limits,
        q0=q0,
        v0=v0,
    )
    return run(plant, controller, reference, options, disturbance=disturbance, progress=progress)


def run(
    plant: DynamicsModel | Plant,
    controller: Controller,
    reference: Reference,
    options: SimulationOptions,
    *,
    disturbance: Disturbance | None = None,
    progress: bool | float = False,
) -> Result:
    """:func:`simulate` with its settings as one :class:`SimulationOptions`.

    Raises:
        ParameterError, ModelError, SimulationDiverged: As :func:`simulate`.
    """
    the_plant = as_plant(plant)
    if not isinstance(controller, Controller):
        raise ModelError(
            f"the controller must be a tsmc_pin Controller, got {type(controller).__name__}"
        )
    model, cmodel = the_plant.model, controller.model
    if (cmodel.nq, cmodel.nv) != (model.nq, model.nv):
        raise ModelError(
            f"the controller's model has nq={cmodel.nq}, nv={cmodel.nv} but the plant "
            f"has nq={model.nq}, nv={model.nv}"
        )
    the_plant.check(options)
    options.check_size(model.nq, model.nv)
    options.warn_if_rounded()
    inputs = RunInputs.prepare(model, reference, options, disturbance, the_plant.fractions(options))
    stepper = the_plant.stepper(options)
    recorder = Recorder(the_plant, controller, options, inputs, disturbed=disturbance is not None)
    kernel = None
    if model.nq == model.nv and not options.continuous:
        kernel = controller.kernel()
    if kernel is not None:
        return run_lean(recorder, inputs, kernel, stepper, progress)
    return run_general(recorder, inputs, controller, stepper, progress)
