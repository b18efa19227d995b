r"""Cross-checks of the MuJoCo plant against Pinocchio, as verification ``Check`` records.

With no mismatch asked for, a :class:`~tsmc_pin.simulation.MujocoPlant` must be the arm the
Pinocchio plant is:

* **dynamics**: MuJoCo's joint-space inertia (``mj_fullM``, armature included) equals
  Pinocchio's CRBA, and its bias ``qfrc_bias`` equals :math:`C(q,\dot q)\dot q + G(q)`
  (RNEA), at seeded random states
  (:func:`tsmc_pin.experiments.verification.sample_states`: positions over the joint ranges,
  speeds up to 50 rad/s). Tolerance: :data:`RTOL` times the largest
  magnitude compared or of the terms summed (round-off, whatever the arm's size);
* **closed loop**: the same controller, reference, noise and step on either plant give the
  same trajectory to :data:`TRAJECTORY_ATOL` (1e-9 rad or m) over 10 s, with MuJoCo's RK4
  against tsmc_pin's and MuJoCo's Euler against tsmc_pin's semi-implicit Euler. A loop
  that does not track (a chaotic run) amplifies round-off and may fail it; the detail gives
  the tracking error of the run.

:func:`mujoco_checks` returns the records; ``tsmc-pin verify --plant mujoco`` prints them.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..controllers import controller_spec
from ..controllers.base import Controller
from ..errors import ParameterError, SimulationDiverged
from ..models.pinocchio_model import PinocchioModel
from ..references.arm import default_reference
from ..scenario.defaults import default_gains
from ..simulation import SimulationOptions, run
from ..simulation.mujoco_plant import MujocoPlant, import_mujoco
from .verification import Check, TermScales, sample_states

logger = logging.getLogger(__name__)

#: Relative tolerance of the dynamics identities (MuJoCo vs Pinocchio).
RTOL = 1e-12
#: Largest difference of the closed-loop trajectories, in [rad] (or [m]).
TRAJECTORY_ATOL = 1e-9


def mujoco_checks(
    model: PinocchioModel,
    *,
    samples: int = 1000,
    seed: int = 0,
    controller: Controller | None = None,
    reference: Any = None,
    duration: float = 10.0,
    dt: float = 1e-3,
    noise: float = 1e-4,
    integrators: Sequence[str] = ("rk4", "euler"),
) -> list[Check]:
    """The MuJoCo plant of ``model`` against Pinocchio: dynamics, then closed loops.

    Args:
        model: The arm (a Pinocchio model as tsmc_pin loads it).
        samples: Number of random states of the dynamics checks.
        seed: Seed of the states (and of the measurement noise of the runs).
        controller: The controller of the runs; default: the TSMC (16) with
            :func:`~tsmc_pin.default_gains` on a copy of ``model``.
        reference: The reference of the runs; default :func:`~tsmc_pin.default_reference`.
        duration: Length of each run in [s].
        dt: Step in [s].
        noise: Measurement noise of the runs (the same draws on both plants).
        integrators: The integrators to compare the runs with (each a closed-loop check).

    Raises:
        ModelError: If mujoco is missing or MuJoCo refuses the model.
        ParameterError: If ``samples`` is not a positive integer.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ParameterError("samples", samples, "an integer >= 1")
    mujoco = import_mujoco()
    plant = MujocoPlant(model)
    version = f"MuJoCo {mujoco.__version__}"
    checks = list(dynamics_checks(plant, model, samples, seed, version))
    if controller is None:
        controller = controller_spec("tsmc").build(model.copy(), default_gains(model), "derived")
    if reference is None:
        reference = default_reference(model)
    for integrator in integrators:
        checks.append(
            closed_loop_check(
                plant, model, controller, reference, duration, dt, noise, seed, integrator
            )
        )
    return checks


def dynamics_checks(
    plant: Any, model: PinocchioModel, samples: int, seed: int, version: str = "MuJoCo"
) -> list[Check]:
    """M and the bias of ``plant`` against CRBA and RNEA of ``model`` at random states.

    The tolerance is :data:`RTOL` times the size of what is compared: the largest magnitude
    of Pinocchio's values or of the terms they sum (:class:`~.verification.TermScales`: T^M
    for M, T at zero acceleration for the bias), whichever is larger, so a bias that is zero
    by cancellation (a joint whose axis is vertical, its body on the axis) is held to the
    size of its terms, not to zero.
    """
    q, v = sample_states(model, samples, seed)
    scales = TermScales(model)
    mj_m, mj_b, pin_m, pin_b = [], [], [], []
    terms_m = terms_b = 0.0
    for qi, vi in zip(q, v):
        mass, bias = plant.mass_and_bias(qi, vi)
        mj_m.append(mass)
        mj_b.append(bias)
        pin_m.append(model.mass_matrix(qi))
        pin_b.append(model.nonlinear_effects(qi, vi))
        scales.at(qi)
        terms_m = max(terms_m, float(np.max(scales.mass_matrix())))
        terms_b = max(terms_b, float(np.max(scales.torque(vi, np.zeros_like(vi)))))
    return [
        _scaled(
            f"{version} vs Pinocchio: M(q) (mj_fullM vs CRBA)",
            np.array(mj_m),
            np.array(pin_m),
            terms_m,
        ),
        _scaled(
            f"{version} vs Pinocchio: C(q,q̇)q̇ + G(q) (qfrc_bias vs RNEA)",
            np.array(mj_b),
            np.array(pin_b),
            terms_b,
        ),
    ]


def _scaled(name: str, value: np.ndarray, reference: np.ndarray, terms: float) -> Check:
    """A check whose tolerance is :data:`RTOL` times the larger of the largest magnitude
    compared and the largest term scale."""
    error = np.abs(value - reference)
    magnitude = float(np.max(np.abs(reference)))
    scale = max(magnitude, terms, np.finfo(float).tiny)
    max_abs = float(np.max(error)) if np.all(np.isfinite(error)) else float("inf")
    tolerance = RTOL * scale
    return Check(
        name,
        max_abs,
        tolerance,
        bool(max_abs <= tolerance),
        max_abs / scale,
        detail=f"{len(value)} states; largest |value| {magnitude:.4g}, of its terms {terms:.4g}",
        error=max_abs,
        ratio=max_abs / tolerance,
    )


def closed_loop_check(
    plant: Any,
    model: PinocchioModel,
    controller: Controller,
    reference: Any,
    duration: float,
    dt: float,
    noise: float,
    seed: int,
    integrator: str,
) -> Check:
    """One run on ``plant`` against the same run on the Pinocchio plant ``model``."""
    name = f"MuJoCo plant vs Pinocchio plant: closed loop, {duration:g} s, {integrator} (max |Δq|)"
    options = SimulationOptions(
        duration=duration, dt=dt, noise=noise, seed=seed, integrator=integrator
    )
    runs = []
    for which in (model, plant):
        try:
            runs.append(run(which, controller, reference, options))
        except SimulationDiverged as err:
            return Check(
                name,
                float("inf"),
                TRAJECTORY_ATOL,
                False,
                detail=f"the run on the {'Pinocchio' if which is model else 'MuJoCo'} plant "
                f"diverged: {err}",
            )
    pinocchio, mujoco = runs
    dq = float(np.max(np.abs(mujoco.x - pinocchio.x)))
    dv = float(np.max(np.abs(mujoco.v - pinocchio.v)))
    dtau = float(np.max(np.abs(mujoco.tau - pinocchio.tau)))
    tracking = float(np.max(np.abs(pinocchio.e)))
    return Check(
        name,
        dq,
        TRAJECTORY_ATOL,
        bool(dq <= TRAJECTORY_ATOL),
        error=dq,
        ratio=dq / TRAJECTORY_ATOL,
        detail=f"max |Δv| {dv:.2g}, max |Δτ| {dtau:.2g} (max |τ| "
        f"{float(np.max(np.abs(pinocchio.tau))):.3g}); tracking max |e| {tracking:.2g}",
    )
