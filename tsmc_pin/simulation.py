r"""Fixed-step closed-loop simulation of a controller on a plant model.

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
study (:mod:`tsmc_pin.scenarios`).

**Coordinates.** Initial positions and references are in tangent coordinates (see
:mod:`tsmc_pin.controllers.base`); the configuration is advanced with
:meth:`DynamicsModel.integrate`, which is plain addition for revolute and prismatic joints.

**Divergence.** A step whose state is not finite, or whose velocity norm exceeds
:data:`DIVERGENCE_LIMIT`, stops the run with :class:`~tsmc_pin.errors.SimulationDiverged`
carrying the time, the bad state, the first bad joint and the partial :class:`Result`.

**Speed.** RK4 with zero-order hold on a model with ``nq == nv`` runs a lean loop
(:meth:`_Setup._run_lean`): the controller's kernel (:meth:`Controller.kernel`, compiled
with numba when it is installed, see :mod:`tsmc_pin._jit`), ABA and RNEA bound to their data,
and the RK4 stages on preallocated arrays. With the numpy kernels it computes exactly what the
general loop computes. ``docs/performance.md`` has the measurements.
"""

from __future__ import annotations

import functools
import itertools
import logging
import time
from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np

from ._validation import as_finite, as_seed, as_vector, check_range
from .controllers.base import Controller, Kernel
from .errors import ModelError, ParameterError, RunInterrupted, SimulationDiverged
from .models.base import DynamicsModel, FloatArray
from .result import Result

logger = logging.getLogger(__name__)

Integrator = Literal["rk4", "euler"]
Control = Literal["zoh", "continuous"]
#: How the control is applied within a step: held (zero-order hold) or re-evaluated per stage.
CONTROLS: tuple[str, ...] = ("zoh", "continuous")
#: The fixed-step integrators: classic Runge-Kutta 4 and semi-implicit (symplectic) Euler.
INTEGRATORS: tuple[str, ...] = ("rk4", "euler")
#: A velocity whose Euclidean norm exceeds this is treated as diverged, in [rad/s] (or [m/s]).
DIVERGENCE_LIMIT = 1e6
#: Largest number of steps of one run (the arrays are preallocated).
MAX_STEPS = 20_000_000

#: Largest half-width of the measurement noise, in [rad] or [m] (and [rad/s] or [m/s]): more
#: is no measurement at all (1e300 only overflows the state).
MAX_NOISE = 1.0

Reference = Callable[[float], tuple[Any, Any, Any]]
Disturbance = Callable[[float], Any]


def simulate(
    plant: DynamicsModel,
    controller: Controller,
    reference: Reference,
    duration: float,
    dt: float = 1e-3,
    q0: Sequence[float] | FloatArray | None = None,
    v0: Sequence[float] | FloatArray | None = None,
    noise: float | Sequence[float] | FloatArray = 0.0,
    seed: int | None = None,
    disturbance: Disturbance | None = None,
    torque_limits: float | Sequence[float] | FloatArray | None = None,
    integrator: Integrator = "rk4",
    progress: bool | float = False,
    control: Control = "zoh",
) -> Result:
    """Simulate ``controller`` driving ``plant`` along ``reference`` for ``duration`` seconds.

    Args:
        plant: The "true" dynamics (for instance Pinocchio ABA on a mass-perturbed copy).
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
        integrator: ``"rk4"`` (default) or ``"euler"`` (semi-implicit).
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
    setup = _Setup(
        plant,
        controller,
        reference,
        duration,
        dt,
        q0,
        v0,
        noise,
        seed,
        disturbance,
        torque_limits,
        integrator,
        control,
    )
    return setup.run(progress)


def check_run_size(nq: int, nv: int, duration: Any, dt: Any, *, continuous: bool = False) -> int:
    """Check a run's duration and step and refuse a run too large, before anything is built.

    :func:`simulate` calls it first; the command line and :class:`~tsmc_pin.ScenarioConfig`
    call it as soon as the arm is known, before the checks that sample the reference.

    Args:
        nq: Configuration size of the plant.
        nv: Its degrees of freedom.
        duration: Simulated time in [s].
        dt: Step in [s].
        continuous: Control re-evaluated at every RK4 stage (twice the time).

    Returns:
        The number of steps, ``max(1, round(duration / dt))``.

    Raises:
        ParameterError: If ``duration`` or ``dt`` is not a finite number > 0, ``dt`` exceeds
            ``duration``, or the run has more than :data:`MAX_STEPS` steps.
        ResourceLimitError: If the run needs more memory or time than the limits of
            :mod:`tsmc_pin.bounds` allow.
    """
    from . import bounds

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
    steps = max(1, round(ratio))
    bounds.check(bounds.simulation(steps, nq, nv, continuous=continuous))
    return steps


class _Setup:
    """Validated inputs and preallocated arrays of one run (built once, outside the loop)."""

    def __init__(
        self,
        plant: DynamicsModel,
        controller: Controller,
        reference: Reference,
        duration: float,
        dt: float,
        q0: Any,
        v0: Any,
        noise: Any,
        seed: int | None,
        disturbance: Disturbance | None,
        torque_limits: Any,
        integrator: str,
        control: str = "zoh",
    ) -> None:
        if not isinstance(plant, DynamicsModel):
            raise ModelError(f"the plant must be a DynamicsModel, got {type(plant).__name__}")
        if not isinstance(controller, Controller):
            raise ModelError(
                f"the controller must be a tsmc_pin Controller, got {type(controller).__name__}"
            )
        cmodel = controller.model
        if (cmodel.nq, cmodel.nv) != (plant.nq, plant.nv):
            raise ModelError(
                f"the controller's model has nq={cmodel.nq}, nv={cmodel.nv} but the plant "
                f"has nq={plant.nq}, nv={plant.nv}"
            )
        if not callable(reference):
            raise ParameterError("reference", reference, "a callable t -> (x, v, a)")
        if integrator not in INTEGRATORS:
            raise ParameterError("integrator", integrator, " or ".join(map(repr, INTEGRATORS)))
        if control not in CONTROLS:
            raise ParameterError("control", control, " or ".join(map(repr, CONTROLS)))
        self.control = control
        steps = check_run_size(plant.nq, plant.nv, duration, dt, continuous=control == "continuous")
        duration, dt = float(duration), float(dt)
        if abs(steps * dt - duration) > 1e-9 * duration:
            logger.warning(
                "duration %g s is not a whole number of steps of %g s; simulating %g s",
                duration,
                dt,
                steps * dt,
            )
        self.plant, self.controller, self.integrator = plant, controller, integrator
        self.dt, self.steps = dt, steps
        nq, nv = plant.nq, plant.nv
        self.euclidean = nq == nv
        self.t = np.arange(steps + 1) * dt

        # The reference at every sample time, checked once.
        self.x_ref, self.v_ref, self.a_ref = _sample_reference(reference, self.t, nv)
        if self.euclidean:
            self.q_ref = plant.neutral() + self.x_ref
        else:
            self.q_ref = np.array([plant.configuration(x) for x in self.x_ref])

        # The reference at the RK4 half steps, for control re-evaluated at every stage.
        self.continuous = control == "continuous" and integrator == "rk4"
        if self.continuous:
            x_h, self.v_ref_half, self.a_ref_half = _sample_reference(
                reference, self.t[:-1] + 0.5 * dt, nv
            )
            if self.euclidean:
                self.q_ref_half = plant.neutral() + x_h
            else:
                self.q_ref_half = np.array([plant.configuration(x) for x in x_h])

        # Initial state.
        if q0 is None:
            x0 = self.x_ref[0].copy()
            q_init = self.q_ref[0].copy()
        else:
            size = np.size(q0)
            if size == nq and nq != nv:
                q_init = as_vector("q0", q0, nq)
                x0 = plant.tangent_coordinates(q_init)
            else:
                x0 = as_vector("q0", q0, nv, broadcast=True)
                q_init = plant.configuration(x0)
        v_init = self.v_ref[0].copy() if v0 is None else as_vector("v0", v0, nv, broadcast=True)
        self.x0, self.q0, self.v0 = x0, q_init, v_init

        # Measurement noise, drawn for the whole run at once.
        noise_vec = check_range(
            "noise", noise, nv, low=0.0, high=MAX_NOISE, low_inclusive=True, high_inclusive=True
        )
        self.noise = noise_vec
        self.seed = seed = as_seed("seed", seed)
        if np.any(noise_vec > 0):
            rng = np.random.default_rng(seed)
            self.noise_q = rng.uniform(-1.0, 1.0, (steps + 1, nv)) * noise_vec
            self.noise_v = rng.uniform(-1.0, 1.0, (steps + 1, nv)) * noise_vec
        else:
            self.noise_q = self.noise_v = None

        # Disturbance at the RK4 stage times.
        self.disturbance = disturbance
        if disturbance is not None:
            if not callable(disturbance):
                raise ParameterError("disturbance", disturbance, "a callable t -> (nv,) torque")
            self.d_full = _sample_disturbance(disturbance, self.t, nv)
            self.d_half = _sample_disturbance(disturbance, self.t[:-1] + 0.5 * dt, nv)
        else:
            self.d_full = self.d_half = None

        if torque_limits is None:
            self.limits = None
        else:
            self.limits = check_range("torque_limits", torque_limits, nv, low=0.0)

    def run(self, progress: bool | float) -> Result:
        if self.euclidean and self.integrator == "rk4" and not self.continuous:
            kernel = self.controller.kernel()
            if kernel is not None:
                return self._run_lean(progress, kernel)
        self.loop = "general"
        return self._run_general(progress)

    def _run_lean(self, progress: bool | float, kernel: Kernel) -> Result:
        """:meth:`_run_general` for RK4 with zero-order hold when ``nq == nv``: the same
        arithmetic in the same order on preallocated arrays (with the numpy kernels, the same
        numbers bit for bit; with compiled laws, equal to the last bits).

        Per step: the measurement (one add), the controller's kernel (one compiled call, or
        ten ufunc calls with ``out=`` and a matrix-vector product, and one inverse-dynamics
        call), four forward-dynamics calls, six ufunc calls for the RK4 stages and one
        product for ``x_{k+1}``; no array is created but the ones the dynamics return.
        The four stages live in one array whose row ``i`` is ``(q_i, v_i, a_i)``, so the stage
        state ``(q_i, v_i)`` and the slope ``k_i = (v_i, a_i)`` are two overlapping views and
        nothing is copied between them; with a copy of ``x_k`` in the row above them,
        ``x_k + h/6 (k1 + 2 k2 + 2 k3 + k4)`` is one :func:`numpy.dot` written straight into
        the history. The sliding variable of a built-in law is computed for the whole run at
        once afterwards (the same operations, so the same numbers). The divergence check runs
        once per block of steps on the recorded velocities (and then reports the same step
        :meth:`_run_general` would).
        """
        plant, controller, steps, dt = self.plant, self.controller, self.steps, self.dt
        n = plant.nv
        two = 2 * n
        x_hist = np.empty((steps + 1, two))  # row k: (q_k, v_k)
        x_hist[0, :n] = self.q0
        x_hist[0, n:] = self.v0
        q_hist, v_hist = x_hist[:, :n], x_hist[:, n:]
        tau_hist = np.empty((steps + 1, n))
        has_s = controller.has_sliding_variable
        s_hist = np.empty((steps + 1, n)) if has_s else None
        law = kernel.law
        error, acceleration, s_buffer = law.error, law.acceleration, law.s
        inverse, inverse_model, inverse_data = (
            kernel.inverse,
            kernel.inverse_model,
            kernel.inverse_data,
        )
        # A law that gives the sliding variable of a whole run at once (the same numbers)
        # spares the loop a copy per step: s_hist is filled from the history.
        sliding = kernel.sliding if has_s else None
        record_s = has_s and sliding is None
        self.loop = "lean, compiled laws" if law.compiled else "lean, numpy"

        x_ref = np.hstack([self.q_ref, self.v_ref])
        a_ref = self.a_ref
        noisy = self.noise_q is not None
        noise = np.hstack([self.noise_q, self.noise_v]) if noisy else x_ref  # x_ref: unused

        def fill_s(rows: int) -> None:  # s_hist[:rows] from the measured states
            if sliding is not None and rows > 0:
                measured_hist = x_hist[:rows] + noise[:rows] if noisy else x_hist[:rows]
                s_hist[:rows] = sliding(measured_hist - x_ref[:rows])  # type: ignore[index]

        d_full, d_half = self.d_full, self.d_half
        disturbed = d_full is not None
        limits = self.limits
        lower = None if limits is None else -limits
        limited = limits is not None
        # Noise without disturbance or limits, s computed afterwards: the usual case runs a
        # copy of the loop without its per-step tests.
        common = noisy and not disturbed and not limited and not record_s
        clip = np.clip

        # Row 0 holds a copy of x_k in its last 2n columns, rows 1-4 the RK4 stages: the
        # last 2n columns are then (x_k, k1, k2, k3, k4) and x_{k+1} is one product.
        terms = np.zeros((5, 3 * n))
        stages = terms[1:]
        x_copy = terms[0, n:]
        x = stages[0, :two]  # the state at t_k; the step's result is written back into it
        x[:] = x_hist[0]
        q1, v1, a1 = stages[0, :n], stages[0, n:two], stages[0, two:]
        q2, v2, a2 = stages[1, :n], stages[1, n:two], stages[1, two:]
        q3, v3, a3 = stages[2, :n], stages[2, n:two], stages[2, two:]
        q4, v4, a4 = stages[3, :n], stages[3, n:two], stages[3, two:]
        x2, x3, x4 = stages[1, :two], stages[2, :two], stages[3, :two]
        k1, k2, k3 = stages[0, n:], stages[1, n:], stages[2, n:]
        half, full = np.full(two, 0.5 * dt), np.full(two, dt)
        slopes = terms[:, n:]  # (x_k, k1, .., k4), k_i = (v_i, a_i)
        weights = _rk4_weights(dt)
        slope = np.empty(two)
        measured = np.empty(two)
        q_m, v_m = measured[:n], measured[n:]
        aba, pin_model, pin_data = _unbind(plant._dynamics_kernels()[0])
        add, subtract, multiply, dot = np.add, np.subtract, np.multiply, np.dot

        limit2 = DIVERGENCE_LIMIT**2
        bar = _progress_bar(progress, steps)
        block = 64  # steps between two divergence checks (and progress updates)
        started = time.perf_counter()
        start = k = 0
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                for start in range(0, steps, block):
                    stop = min(start + block, steps)
                    rows = zip(
                        range(start, stop),
                        x_ref[start:stop],
                        a_ref[start:stop],
                        noise[start:stop],
                        tau_hist[start:stop],
                        x_hist[start + 1 : stop + 1],
                    )
                    try:
                        if common:  # the loop below without its branches
                            for k, x_ref_k, a_ref_k, noise_k, tau_k, x_next in rows:  # noqa: B007
                                add(x, noise_k, measured)
                                subtract(measured, x_ref_k, error)
                                tau = inverse(
                                    inverse_model, inverse_data, q_m, v_m, acceleration(a_ref_k)
                                )
                                tau_k[...] = tau
                                a1[...] = aba(pin_model, pin_data, q1, v1, tau)
                                multiply(k1, half, slope)
                                add(x, slope, x2)
                                a2[...] = aba(pin_model, pin_data, q2, v2, tau)
                                multiply(k2, half, slope)
                                add(x, slope, x3)
                                a3[...] = aba(pin_model, pin_data, q3, v3, tau)
                                multiply(k3, full, slope)
                                add(x, slope, x4)
                                a4[...] = aba(pin_model, pin_data, q4, v4, tau)
                                x_copy[...] = x
                                dot(weights, slopes, x_next)
                                x[...] = x_next
                        else:
                            for k, x_ref_k, a_ref_k, noise_k, tau_k, x_next in rows:
                                if noisy:
                                    add(x, noise_k, measured)
                                    subtract(measured, x_ref_k, error)
                                    tau = inverse(
                                        inverse_model, inverse_data, q_m, v_m,
                                        acceleration(a_ref_k),
                                    )  # fmt: skip
                                else:
                                    subtract(x, x_ref_k, error)
                                    tau = inverse(
                                        inverse_model, inverse_data, q1, v1, acceleration(a_ref_k)
                                    )
                                if limited:
                                    clip(tau, lower, limits, out=tau)
                                tau_k[...] = tau
                                if record_s:
                                    s_hist[k] = s_buffer
                                if disturbed:
                                    u1 = tau + d_full[k]
                                    u2 = tau + d_half[k]
                                    u4 = tau + d_full[k + 1]
                                else:
                                    u1 = u2 = u4 = tau
                                a1[...] = aba(pin_model, pin_data, q1, v1, u1)
                                multiply(k1, half, slope)
                                add(x, slope, x2)
                                a2[...] = aba(pin_model, pin_data, q2, v2, u2)
                                multiply(k2, half, slope)
                                add(x, slope, x3)
                                a3[...] = aba(pin_model, pin_data, q3, v3, u2)
                                multiply(k3, full, slope)
                                add(x, slope, x4)
                                a4[...] = aba(pin_model, pin_data, q4, v4, u4)
                                x_copy[...] = x
                                dot(weights, slopes, x_next)  # x + h/6 (k1 + 2 k2 + 2 k3 + k4)
                                x[...] = x_next
                    except Exception:
                        # Arithmetic on a diverged state may fail (a singular solve...): report
                        # the divergence if there is one, else the error.
                        _check_block(v_hist, start, k, limit2)
                        raise
                    _check_block(v_hist, start, stop, limit2)
                    if bar is not None:
                        bar.update(stop - start)
        except _Diverged as div:
            if bar is not None:
                bar.close()
            fill_s(div.index)
            raise self._diverged(div.index, q_hist, v_hist, tau_hist, s_hist) from None
        except KeyboardInterrupt:  # Ctrl-C: keep the samples whose torques were applied
            if bar is not None:
                bar.close()
            try:  # the per-step check would have stopped at a divergence before this step
                _check_block(v_hist, start, k, limit2)
            except _Diverged as div:
                fill_s(div.index)
                raise self._diverged(div.index, q_hist, v_hist, tau_hist, s_hist) from None
            fill_s(k)
            t_stop = float(self.t[k])
            partial = None
            if k > 0:
                extra = {"interrupted": {"t": t_stop}}
                partial = self._result(k, q_hist, v_hist, tau_hist, s_hist, 0.0, extra=extra)
            raise RunInterrupted(t_stop, partial) from None
        finally:
            elapsed = time.perf_counter() - started
        if bar is not None:
            bar.close()
        fill_s(steps)

        return self._finish(q_hist, v_hist, tau_hist, s_hist, elapsed)

    def _run_general(self, progress: bool | float) -> Result:
        plant, controller, steps, dt = self.plant, self.controller, self.steps, self.dt
        nq, nv = plant.nq, plant.nv
        q_hist = np.empty((steps + 1, nq))
        v_hist = np.empty((steps + 1, nv))
        tau_hist = np.empty((steps + 1, nv))
        has_s = controller.has_sliding_variable
        s_hist = np.empty((steps + 1, nv)) if has_s else None
        q_hist[0] = self.q0
        v_hist[0] = self.v0

        # Everything the loop touches, as locals.
        law = controller._torque
        accel = plant.forward_dynamics
        advance = np.add if self.euclidean else plant.integrate
        q_ref, v_ref, a_ref = self.q_ref, self.v_ref, self.a_ref
        noise_q, noise_v = self.noise_q, self.noise_v
        noisy = noise_q is not None
        d_full, d_half = self.d_full, self.d_half
        disturbed = d_full is not None
        limits = self.limits
        lower = None if limits is None else -limits
        rk4 = self.integrator == "rk4"
        continuous = self.continuous
        if continuous:
            q_half, v_half, a_half = self.q_ref_half, self.v_ref_half, self.a_ref_half
        zero_nv = np.zeros(nv)
        h, h2, h6 = dt, 0.5 * dt, dt / 6.0
        # RK4's final combination as in _run_lean: one product of the weights with
        # (x_k, k1, .., k4) laid out as there (on Lie groups: of the slopes, then integrate).
        slopes = np.zeros((5, 3 * nv))[:, nv:]
        weights, slope = _rk4_weights(dt), np.empty(2 * nv)
        if not self.euclidean:
            slopes, weights = slopes[1:], weights[1:]
        first = 1 if self.euclidean else 0
        limit2 = DIVERGENCE_LIMIT**2
        bar = _progress_bar(progress, steps)
        chunk = max(1, steps // 200)

        started = time.perf_counter()
        k = 0
        try:
            for k in range(steps):
                qk = q_hist[k]
                vk = v_hist[k]
                if noisy:
                    tau = law(
                        advance(qk, noise_q[k]), vk + noise_v[k], q_ref[k], v_ref[k], a_ref[k]
                    )
                else:
                    tau = law(qk, vk, q_ref[k], v_ref[k], a_ref[k])
                if limits is not None:
                    np.clip(tau, lower, limits, out=tau)
                tau_hist[k] = tau
                if has_s:
                    s_hist[k] = controller.s
                if continuous:
                    # The controller at every stage; the step's noise sample is held.
                    nq_k = noise_q[k] if noisy else zero_nv
                    nv_k = noise_v[k] if noisy else zero_nv
                    if disturbed:
                        d1, d2, d4 = d_full[k], d_half[k], d_full[k + 1]
                    else:
                        d1 = d2 = d4 = zero_nv
                    a1 = accel(qk, vk, tau + d1)
                    q2, v2 = advance(qk, h2 * vk), vk + h2 * a1
                    u = law(advance(q2, nq_k), v2 + nv_k, q_half[k], v_half[k], a_half[k])
                    if limits is not None:
                        np.clip(u, lower, limits, out=u)
                    a2 = accel(q2, v2, u + d2)
                    q3, v3 = advance(qk, h2 * v2), vk + h2 * a2
                    u = law(advance(q3, nq_k), v3 + nv_k, q_half[k], v_half[k], a_half[k])
                    if limits is not None:
                        np.clip(u, lower, limits, out=u)
                    a3 = accel(q3, v3, u + d2)
                    q4, v4 = advance(qk, h * v3), vk + h * a3
                    u = law(advance(q4, nq_k), v4 + nv_k, q_ref[k + 1], v_ref[k + 1], a_ref[k + 1])
                    if limits is not None:
                        np.clip(u, lower, limits, out=u)
                    a4 = accel(q4, v4, u + d4)
                    q_hist[k + 1] = advance(qk, h6 * (vk + 2.0 * (v2 + v3) + v4))
                    v_next = vk + h6 * (a1 + 2.0 * (a2 + a3) + a4)
                elif rk4:
                    if disturbed:
                        u1, u2, u4 = tau + d_full[k], tau + d_half[k], tau + d_full[k + 1]
                    else:
                        u1 = u2 = u4 = tau
                    a1 = accel(qk, vk, u1)
                    v2 = vk + h2 * a1
                    a2 = accel(advance(qk, h2 * vk), v2, u2)
                    v3 = vk + h2 * a2
                    a3 = accel(advance(qk, h2 * v2), v3, u2)
                    v4 = vk + h * a3
                    a4 = accel(advance(qk, h * v3), v4, u4)
                    # h/6 (k1 + 2 k2 + 2 k3 + k4) as one product, laid out as in _run_lean
                    # (the same numbers, bit for bit).
                    if first:
                        slopes[0, :nv], slopes[0, nv:] = qk, vk
                    slopes[first, :nv], slopes[first, nv:] = vk, a1
                    slopes[first + 1, :nv], slopes[first + 1, nv:] = v2, a2
                    slopes[first + 2, :nv], slopes[first + 2, nv:] = v3, a3
                    slopes[first + 3, :nv], slopes[first + 3, nv:] = v4, a4
                    np.dot(weights, slopes, slope)
                    if first:  # x_{k+1} = x_k + h/6 (k1 + 2 k2 + 2 k3 + k4)
                        q_hist[k + 1] = slope[:nv]
                        v_next = slope[nv:].copy()
                    else:  # the same combination of the slopes, integrated on the group
                        q_hist[k + 1] = advance(qk, slope[:nv])
                        v_next = vk + slope[nv:]
                else:
                    u1 = tau + d_full[k] if disturbed else tau
                    v_next = vk + h * accel(qk, vk, u1)
                    q_hist[k + 1] = advance(qk, h * v_next)
                v_hist[k + 1] = v_next
                # One dot product: a bad q makes the next step's v bad, so checking v suffices
                # (q itself stays bounded while v does). `not <` also catches NaN.
                if not v_next.dot(v_next) < limit2:
                    raise _Diverged(k + 1)
                if bar is not None and k % chunk == 0:
                    bar.update(min(chunk, steps - k))
        except _Diverged as div:
            if bar is not None:
                bar.close()
            raise self._diverged(div.index, q_hist, v_hist, tau_hist, s_hist) from None
        except KeyboardInterrupt:  # Ctrl-C: keep the samples whose torques were applied
            if bar is not None:
                bar.close()
            t_stop = float(self.t[k])
            partial = None
            if k > 0:
                extra = {"interrupted": {"t": t_stop}}
                partial = self._result(k, q_hist, v_hist, tau_hist, s_hist, 0.0, extra=extra)
            raise RunInterrupted(t_stop, partial) from None
        finally:
            elapsed = time.perf_counter() - started
        if bar is not None:
            bar.update(steps - bar.n)
            bar.close()

        return self._finish(q_hist, v_hist, tau_hist, s_hist, elapsed)

    def _finish(
        self,
        q_hist: FloatArray,
        v_hist: FloatArray,
        tau_hist: FloatArray,
        s_hist: FloatArray | None,
        elapsed: float,
    ) -> Result:
        """Record the control at the final state (not applied, so every row is complete)."""
        steps, controller = self.steps, self.controller
        qn, vn = q_hist[steps], v_hist[steps]
        if self.noise_q is not None:
            advance = np.add if self.euclidean else self.plant.integrate
            qn, vn = advance(qn, self.noise_q[steps]), vn + self.noise_v[steps]
        tau_n = controller._torque(qn, vn, self.q_ref[steps], self.v_ref[steps], self.a_ref[steps])
        if self.limits is not None:
            np.clip(tau_n, -self.limits, self.limits, out=tau_n)
        tau_hist[steps] = tau_n
        if s_hist is not None:
            s_hist[steps] = controller.s
        logger.info(
            "simulated %d steps of %g s in %.3f s (%.2f us/step)",
            steps,
            self.dt,
            elapsed,
            1e6 * elapsed / steps,
        )
        return self._result(steps + 1, q_hist, v_hist, tau_hist, s_hist, elapsed)

    def _result(
        self,
        n: int,
        q_hist: FloatArray,
        v_hist: FloatArray,
        tau_hist: FloatArray,
        s_hist: FloatArray | None,
        elapsed: float,
        extra: dict[str, Any] | None = None,
    ) -> Result:
        plant = self.plant
        q, v = q_hist[:n], v_hist[:n]
        q_ref = self.q_ref[:n]
        if self.euclidean:
            x = q - plant.neutral()
            e = q - q_ref
        else:
            steps_dq = np.array([plant.difference(a, b) for a, b in itertools.pairwise(q)])
            x = (
                np.vstack([self.x0, self.x0 + np.cumsum(steps_dq, axis=0)])
                if n > 1
                else (self.x0[None, :].copy())
            )
            e = np.array([plant.difference(r, c) for r, c in zip(q_ref, q)])
        metadata = self._metadata(n, elapsed)
        if self.limits is not None:
            applied = np.abs(tau_hist[: max(1, n - 1)])
            at_limit = applied >= self.limits * (1.0 - 1e-12)
            metadata["clipped_fraction"] = np.mean(at_limit, axis=0).tolist()
            metadata["clipped"] = bool(at_limit.any())
        if extra:
            metadata.update(extra)
        return Result(
            t=self.t[:n].copy(),
            q=q.copy(),
            v=v.copy(),
            x=x,
            e=e,
            q_ref=q_ref.copy(),
            x_ref=self.x_ref[:n].copy(),
            v_ref=self.v_ref[:n].copy(),
            a_ref=self.a_ref[:n].copy(),
            tau=tau_hist[:n].copy(),
            s=None if s_hist is None else s_hist[:n].copy(),
            joint_names=_joint_names(plant),
            metadata=metadata,
        )

    def _metadata(self, n: int, elapsed: float) -> dict[str, Any]:
        plant = self.plant
        meta: dict[str, Any] = {
            "controller": self.controller.describe(),
            "plant": repr(plant),
            "plant_masses": [float(m) for m in plant.masses],
            "dt": self.dt,
            "duration": self.steps * self.dt,
            "steps": self.steps,
            "loop": getattr(self, "loop", "general"),
            "integrator": self.integrator,
            "control": "continuous (every RK4 stage)" if self.continuous else "zero-order hold",
            "q0": self.x0.tolist(),
            "v0": self.v0.tolist(),
            "noise": self.noise.tolist(),
            "seed": self.seed,
            "disturbance": self.disturbance is not None,
            "torque_limits": None if self.limits is None else self.limits.tolist(),
            "wall_time": elapsed,
        }
        return meta

    def _diverged(
        self,
        index: int,
        q_hist: FloatArray,
        v_hist: FloatArray,
        tau_hist: FloatArray,
        s_hist: FloatArray | None,
    ) -> SimulationDiverged:
        q_bad, v_bad = q_hist[index].copy(), v_hist[index].copy()
        if not (np.all(np.isfinite(q_bad)) and np.all(np.isfinite(v_bad))):
            bad = ~np.isfinite(v_bad)
            reason = "the state is not finite"
        else:
            bad = np.abs(v_bad) >= np.max(np.abs(v_bad))
            reason = f"the joint speed exceeds {DIVERGENCE_LIMIT:g} rad/s"
        names = _joint_names(self.plant)
        joint = names[int(np.flatnonzero(bad)[0])] if bad.any() else None
        t = float(self.t[index])
        # The partial result: samples 0 .. index-1, whose torques were all applied.
        partial = self._result(
            index,
            q_hist,
            v_hist,
            tau_hist,
            s_hist,
            0.0,
            extra={"diverged": {"t": t, "reason": reason, "joint": joint}},
        )
        return SimulationDiverged(t, (q_bad, v_bad), reason, joint, partial)


class _Diverged(Exception):
    def __init__(self, index: int) -> None:
        self.index = index


def _check_block(v_hist: FloatArray, start: int, stop: int, limit2: float) -> None:
    """Raise :class:`_Diverged` at the first sample in ``start + 1 .. stop`` whose velocity
    is bad, by the per-step test of :meth:`_Setup._run_general` (``not v.dot(v) < limit2``).

    The squared norms of the block are computed at once; the rows they flag (or leave within
    rounding of the limit) are then tested one by one exactly as the per-step check does.
    """
    rows = v_hist[start + 1 : stop + 1]
    norms = np.einsum("ij,ij->i", rows, rows)
    if not len(norms) or norms.max() < limit2 * (1.0 - 1e-9):  # NaN fails the test too
        return
    for offset in np.flatnonzero(~(norms < limit2 * (1.0 - 1e-9))):
        row = rows[offset]
        if not row.dot(row) < limit2:
            raise _Diverged(start + 1 + int(offset))


def _unbind(dynamics: Callable[..., FloatArray]) -> tuple[Callable[..., FloatArray], Any, Any]:
    """``(function, model, data)`` with ``function(model, data, q, v, u) == dynamics(q, v, u)``:
    a ``functools.partial(pin.aba, model, data)`` is unwrapped (a direct call to C++ costs
    less than one through the partial), anything else is wrapped."""
    if (
        isinstance(dynamics, functools.partial)
        and len(dynamics.args) == 2
        and not dynamics.keywords
    ):
        return dynamics.func, dynamics.args[0], dynamics.args[1]

    def call(model: Any, data: Any, q: FloatArray, v: FloatArray, u: FloatArray) -> FloatArray:
        return dynamics(q, v, u)

    return call, None, None


def _rk4_weights(dt: float) -> FloatArray:
    """The weights of RK4's final combination ``x + h/6 (k1 + 2 k2 + 2 k3 + k4)`` for
    :func:`numpy.dot` with the rows ``(x, k1, k2, k3, k4)``: ``(1, h/6, h/3, h/3, h/6)``."""
    sixth = dt / 6.0
    return np.array([1.0, sixth, 2.0 * sixth, 2.0 * sixth, sixth])


def _joint_names(model: DynamicsModel) -> tuple[str, ...]:
    names = tuple(model.joint_names)
    return names if len(names) == model.nv else tuple(f"dof{i + 1}" for i in range(model.nv))


def _sample_reference(
    reference: Reference, t: FloatArray, nv: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    sample = getattr(reference, "sample", None)
    try:
        if callable(sample):
            parts = sample(t)
        else:
            values = [reference(float(ti)) for ti in t]
            parts = tuple(
                np.array(
                    [np.broadcast_to(np.asarray(v[i], dtype=np.float64), (nv,)) for v in values]
                )
                for i in range(3)
            )
        if len(parts) != 3:
            raise ValueError("expected three values (x, v, a)")
        arrays = tuple(
            np.ascontiguousarray(
                np.broadcast_to(np.asarray(p, dtype=np.float64).reshape(len(t), -1), (len(t), nv))
            )
            for p in parts
        )
    except (TypeError, ValueError, IndexError) as err:
        raise ParameterError(
            "reference",
            reference,
            f"a callable t -> (x, v, a) with x, v, a scalars or of size {nv} ({err})",
        ) from None
    for name, array in zip(("x_ref", "v_ref", "a_ref"), arrays):
        if not np.all(np.isfinite(array)):
            first = int(np.flatnonzero(~np.all(np.isfinite(array), axis=1))[0])
            raise ParameterError(name, array[first], f"finite values (at t = {t[first]:g} s)")
    return arrays  # type: ignore[return-value]


def _sample_disturbance(disturbance: Disturbance, t: FloatArray, nv: int) -> FloatArray:
    try:
        values = np.array(
            [
                np.broadcast_to(np.asarray(disturbance(float(ti)), dtype=np.float64), (nv,))
                for ti in t
            ]
        )
    except (TypeError, ValueError) as err:
        raise ParameterError(
            "disturbance", disturbance, f"a callable t -> torque of size {nv} ({err})"
        ) from None
    if not np.all(np.isfinite(values)):
        raise ParameterError("disturbance", disturbance, "finite torques")
    return values


def _progress_bar(progress: bool | float, steps: int) -> Any:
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
