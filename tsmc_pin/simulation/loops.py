r"""The two loops of a run: one step is measure, control, hold, integrate.

* :func:`run_lean`: a controller that offers a :class:`~tsmc_pin.controllers.base.Kernel`
  (the built-in laws) on an arm whose configuration is a vector, with the torque held over the
  step: the law on preallocated arrays, no per-step object but the ones the dynamics return.
* :func:`run_general`: anything else (continuous joints, control re-evaluated at every
  stage, controllers without a kernel), through :meth:`Controller._torque`.

Both advance the plant with the same :class:`~tsmc_pin.simulation.integrators.Stepper` and
evaluate the same law (a kernel is the law its ``_torque`` evaluates), so with the numpy laws
they give the same numbers bit for bit. Both run in blocks of :data:`BLOCK` steps through
:func:`_drive`, which checks the velocities of each block for divergence, and turns Ctrl-C
into :class:`~tsmc_pin.errors.RunInterrupted` with the partial result.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .._validation import as_finite
from ..controllers.base import Controller, Kernel
from ..errors import ParameterError
from ..models.base import FloatArray
from ..result import Result
from .inputs import RunInputs
from .integrators import Stepper
from .recorder import Recorder, first_bad_row

#: Steps between two divergence checks (and progress updates).
BLOCK = 64


class _Stopped(Exception):
    """Raised from inside a block: step ``k`` was not completed (its cause is the error)."""

    def __init__(self, k: int) -> None:
        self.k = k


def run_lean(
    recorder: Recorder, inputs: RunInputs, kernel: Kernel, stepper: Stepper, progress: Any
) -> Result:
    """The loop for a controller's kernel on a vector configuration, torque held.

    Per step: the measurement (one add), the error (one subtract), the law (its own calls),
    one inverse-dynamics call, and the stepper.
    """
    n = recorder.plant.model.nv
    x_hist, tau_hist, s_hist = recorder.x, recorder.tau, recorder.s
    x = stepper.x
    x[:] = x_hist[0]
    q1, v1 = x[:n], x[n:]
    step = stepper.step
    law = kernel.law
    error, acceleration, s_buffer = law.error, law.acceleration, law.s
    inverse, inverse_model, inverse_data = kernel.inverse, kernel.inverse_model, kernel.inverse_data
    # A law that gives the sliding variable of a whole run at once (the same numbers) spares
    # the loop a copy per step: s_hist is filled from the history afterwards.
    sliding = kernel.sliding if s_hist is not None else None
    record_s = s_hist is not None and sliding is None
    recorder.loop = "lean, compiled laws" if law.compiled else "lean, numpy"

    x_ref = np.hstack([inputs.q_ref, inputs.v_ref])
    a_ref = inputs.a_ref
    noisy = inputs.noise_q is not None
    noise = x_ref  # unused without noise
    if inputs.noise_q is not None and inputs.noise_v is not None:
        noise = np.hstack([inputs.noise_q, inputs.noise_v])
    stage_d = [stage.d for stage in inputs.stages]
    disturbed = inputs.d is not None
    limits = inputs.limits
    lower = None if limits is None else -limits
    limited = limits is not None
    measured = np.empty(2 * n)
    q_m, v_m = measured[:n], measured[n:]
    add, subtract, clip = np.add, np.subtract, np.clip

    def fill_s(rows: int) -> None:  # s_hist[:rows] from the measured states
        if sliding is not None and s_hist is not None and rows > 0:
            measured_hist = x_hist[:rows] + noise[:rows] if noisy else x_hist[:rows]
            s_hist[:rows] = sliding(measured_hist - x_ref[:rows])

    def block(start: int, stop: int) -> None:
        rows = zip(
            range(start, stop),
            x_ref[start:stop],
            a_ref[start:stop],
            noise[start:stop],
            tau_hist[start:stop],
            x_hist[start + 1 : stop + 1],
        )
        k = start
        try:
            for k, x_ref_k, a_ref_k, noise_k, tau_k, x_next in rows:
                if noisy:
                    add(x, noise_k, measured)
                    subtract(measured, x_ref_k, error)
                    tau = inverse(inverse_model, inverse_data, q_m, v_m, acceleration(a_ref_k))
                else:
                    subtract(x, x_ref_k, error)
                    tau = inverse(inverse_model, inverse_data, q1, v1, acceleration(a_ref_k))
                if limited:
                    clip(tau, lower, limits, out=tau)
                tau_k[...] = tau
                if record_s:
                    s_hist[k] = s_buffer  # type: ignore[index]
                if disturbed:
                    step(x_next, *[tau + d[k] for d in stage_d])  # type: ignore[index]
                else:
                    step(x_next, tau)
        except BaseException as err:
            raise _Stopped(k) from err

    elapsed = _drive(recorder, progress, block, fill_s)
    fill_s(recorder.options.steps)
    return recorder.finish(elapsed)


def run_general(
    recorder: Recorder, inputs: RunInputs, controller: Controller, stepper: Stepper, progress: Any
) -> Result:
    """The loop through :meth:`Controller._torque`: any controller, continuous joints, and
    control re-evaluated at every stage of the integrator (``options.continuous``)."""
    model = recorder.plant.model
    nq = model.nq
    x_hist, tau_hist, s_hist = recorder.x, recorder.tau, recorder.s
    x = stepper.x
    x[:] = x_hist[0]
    qk, vk = x[:nq], x[nq:]
    step, controlled = stepper.step, stepper.controlled
    law = controller._torque
    advance = np.add if model.nq == model.nv else model.integrate
    q_ref, v_ref, a_ref = inputs.q_ref, inputs.v_ref, inputs.a_ref
    noise_q, noise_v = inputs.noise_q, inputs.noise_v
    stages = inputs.stages
    disturbed = inputs.d is not None
    limits = inputs.limits
    lower = None if limits is None else -limits
    continuous = recorder.options.continuous

    def measure_and_control(
        k: int, q: FloatArray, v: FloatArray, j: int | None = None
    ) -> FloatArray:
        if noise_q is not None and noise_v is not None:
            q, v = advance(q, noise_q[k]), v + noise_v[k]
        if j is None:  # at t_k
            tau = law(q, v, q_ref[k], v_ref[k], a_ref[k])
        else:  # at stage j of step k
            stage = stages[j]
            tau = law(q, v, stage.q_ref[k], stage.v_ref[k], stage.a_ref[k])
        if limits is not None:
            np.clip(tau, lower, limits, out=tau)
        return tau

    def block(start: int, stop: int) -> None:
        k = start
        try:
            for k in range(start, stop):
                tau = measure_and_control(k, qk, vk)
                tau_hist[k] = tau
                if s_hist is not None:
                    s_hist[k] = controller.s
                x_next = x_hist[k + 1]
                if continuous:
                    controlled(x_next, _stage_control(k, tau, measure_and_control, stages))
                elif disturbed:
                    step(x_next, *[tau + stage.d[k] for stage in stages])  # type: ignore[index]
                else:
                    step(x_next, tau)
        except BaseException as err:
            raise _Stopped(k) from err

    return recorder.finish(_drive(recorder, progress, block, None))


def _stage_control(
    k: int,
    tau: FloatArray,
    control: Callable[..., FloatArray],
    stages: Any,
) -> Callable[[int, FloatArray, FloatArray], FloatArray]:
    """The input of each stage of step ``k``: ``tau`` (plus the disturbance) at the first, the
    law at the stage's state and the reference at its time (the step's noise held) after."""

    def at_stage(j: int, q: FloatArray, v: FloatArray) -> FloatArray:
        u = tau if j == 0 else control(k, q, v, j)
        d = stages[j].d
        return u if d is None else u + d[k]

    return at_stage


def _drive(
    recorder: Recorder,
    progress: Any,
    block: Callable[[int, int], None],
    fill_s: Callable[[int], None] | None,
) -> float:
    """Run ``block(start, stop)`` over the run's steps in blocks of :data:`BLOCK`.

    After each block the new velocities are checked (:func:`first_bad_row`); a bad one stops
    the run with :class:`~tsmc_pin.errors.SimulationDiverged` at the first bad sample. An
    error inside a block is reported as the divergence it follows, if any, and is raised as
    it is otherwise; Ctrl-C raises :class:`~tsmc_pin.errors.RunInterrupted` with the samples
    whose torques were applied. Returns the wall time of the loop in [s].
    """
    steps, v = recorder.options.steps, recorder.v
    bar = _progress_bar(progress, steps)
    started = time.perf_counter()
    done = 0
    bad: int | None = None
    interrupted: int | None = None
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            for start in range(0, steps, BLOCK):
                stop = min(start + BLOCK, steps)
                try:
                    block(start, stop)
                except _Stopped as stopped:
                    bad = first_bad_row(v, start, stopped.k)
                    if bad is not None:
                        break
                    cause = stopped.__cause__
                    if isinstance(cause, KeyboardInterrupt):
                        interrupted = stopped.k
                        break
                    assert cause is not None
                    raise cause from None
                bad = first_bad_row(v, start, stop)
                if bad is not None:
                    break
                done = stop
                if bar is not None:
                    bar.update(stop - start)
    except KeyboardInterrupt:  # between two blocks
        interrupted = done
    finally:
        elapsed = time.perf_counter() - started
        if bar is not None:
            bar.close()
    if bad is not None:
        if fill_s is not None:
            fill_s(bad)
        raise recorder.diverged(bad) from None
    if interrupted is not None:
        if fill_s is not None:
            fill_s(interrupted)
        raise recorder.interrupted(interrupted) from None
    return elapsed


def _progress_bar(progress: bool | float | None, steps: int) -> Any:
    if progress is False or progress is None:
        return None
    from tqdm import tqdm

    if progress is True:
        delay = 0.0
    else:
        delay = as_finite("progress", progress)  # a delay in [s] before the bar shows
        if delay < 0:
            raise ParameterError("progress", progress, "True, False, None or a delay >= 0 [s]")
    return tqdm(
        total=steps, unit="step", desc="simulating", delay=delay, leave=False, mininterval=0.25
    )
