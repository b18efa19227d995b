"""Everything a run reads, sampled before its first step: :class:`RunInputs`.

The reference, the measurement noise and the disturbance are evaluated for the whole run at
once (at the sample times, and at the stage times of the integrator where it needs them), so
that the loop only indexes arrays. They must therefore depend on ``t`` only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import as_vector, check_range
from ..errors import ParameterError
from ..models.base import DynamicsModel, FloatArray
from ..references.task_space import task_space_reference
from .options import MAX_NOISE, SimulationOptions

#: ``ref(t) -> (x_ref, v_ref, a_ref)`` in tangent coordinates.
Reference = Callable[[float], tuple[Any, Any, Any]]
#: ``d(t) -> (nv,)``: an external torque in [N m] added to the plant's input.
Disturbance = Callable[[float], Any]


@dataclass(frozen=True, eq=False)
class StageValues:
    """Values at one fraction ``c`` of every step: row ``k`` is at ``t_k + c h``.

    Attributes:
        q_ref: Reference configurations, ``(steps, nq)``.
        v_ref: Reference velocities, ``(steps, nv)``.
        a_ref: Reference accelerations, ``(steps, nv)``.
        d: Disturbance torques, ``(steps, nv)``, or None without a disturbance.
    """

    q_ref: FloatArray
    v_ref: FloatArray
    a_ref: FloatArray
    d: FloatArray | None


@dataclass(frozen=True, eq=False)
class RunInputs:
    """The sampled inputs of one run (arrays with one row per sample time ``t``).

    Attributes:
        t: Sample times ``k h``, ``(steps + 1,)``.
        x_ref: Reference in tangent coordinates, ``(steps + 1, nv)``.
        v_ref: Reference velocity, ``(steps + 1, nv)``.
        a_ref: Reference acceleration, ``(steps + 1, nv)``.
        q_ref: Reference configuration, ``(steps + 1, nq)``.
        x0: Initial joint positions in tangent coordinates, ``(nv,)``.
        q0: Initial configuration, ``(nq,)``.
        v0: Initial velocity, ``(nv,)``.
        noise: Half-width of the measurement noise per joint, ``(nv,)``.
        noise_q: Noise added to the measured q (tangent), ``(steps + 1, nv)``, or None.
        noise_v: Noise added to the measured v, ``(steps + 1, nv)``, or None.
        d: The disturbance at the sample times, ``(steps + 1, nv)``, or None.
        stages: The reference and disturbance at each of the integrator's fractions of the
            step (see :class:`StageValues`); fractions 0 and 1 are views of the rows above.
        limits: Torque limits per joint, or None.
        task: The task-space reference the joint reference was made from, or None (the
            result then records the tool's errors, see
            :func:`~tsmc_pin.references.task_space.with_task_space`).
    """

    t: FloatArray
    x_ref: FloatArray
    v_ref: FloatArray
    a_ref: FloatArray
    q_ref: FloatArray
    x0: FloatArray
    q0: FloatArray
    v0: FloatArray
    noise: FloatArray
    noise_q: FloatArray | None
    noise_v: FloatArray | None
    d: FloatArray | None
    stages: tuple[StageValues, ...]
    limits: FloatArray | None
    task: Any = None

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    @classmethod
    def prepare(
        cls,
        model: DynamicsModel,
        reference: Reference,
        options: SimulationOptions,
        disturbance: Disturbance | None = None,
        fractions: tuple[float, ...] = (0.0,),
    ) -> RunInputs:
        """Sample and check everything the run needs on ``model``.

        Args:
            model: The plant's kinematic model (sizes, configuration space).
            reference: ``ref(t) -> (x, v, a)``; a ``sample(t_array)`` method is used if any.
            options: The run's settings.
            disturbance: ``d(t) -> (nv,)``, or None.
            fractions: Where in each step the integrator's stages sample their inputs.

        Raises:
            ParameterError: If the reference, the disturbance or a sized option is refused.
        """
        if not callable(reference):
            raise ParameterError("reference", reference, "a callable t -> (x, v, a)")
        if disturbance is not None and not callable(disturbance):
            raise ParameterError("disturbance", disturbance, "a callable t -> (nv,) torque")
        nq, nv = model.nq, model.nv
        steps, dt = options.steps, options.dt
        t = np.arange(steps + 1) * dt

        x_ref, v_ref, a_ref = sample_reference(reference, t, nv)
        q_ref = _configurations(model, x_ref)

        if options.q0 is None:
            x0, q0 = x_ref[0].copy(), q_ref[0].copy()
        elif np.size(options.q0) == nq and nq != nv:
            q0 = as_vector("q0", options.q0, nq)
            x0 = model.tangent_coordinates(q0)
        else:
            x0 = as_vector("q0", options.q0, nv, broadcast=True)
            q0 = model.configuration(x0)
        v0 = (
            v_ref[0].copy()
            if options.v0 is None
            else as_vector("v0", options.v0, nv, broadcast=True)
        )

        # Measurement noise, drawn for the whole run at once (q first, then v).
        noise = check_range(
            "noise",
            options.noise,
            nv,
            low=0.0,
            high=MAX_NOISE,
            low_inclusive=True,
            high_inclusive=True,
        )
        noise_q = noise_v = None
        if np.any(noise > 0):
            rng = np.random.default_rng(options.seed)
            noise_q = rng.uniform(-1.0, 1.0, (steps + 1, nv)) * noise
            noise_v = rng.uniform(-1.0, 1.0, (steps + 1, nv)) * noise

        d = None if disturbance is None else sample_disturbance(disturbance, t, nv)
        stages = []
        for fraction in fractions:
            if fraction == 0.0:
                rows = slice(0, steps)
            elif fraction == 1.0:
                rows = slice(1, steps + 1)
            else:
                times = t[:-1] + fraction * dt
                d_c = None if disturbance is None else sample_disturbance(disturbance, times, nv)
                if options.continuous:
                    x_c, v_c, a_c = sample_reference(reference, times, nv)
                    stages.append(StageValues(_configurations(model, x_c), v_c, a_c, d_c))
                else:  # the reference between samples is only read by per-stage control
                    stages.append(StageValues(q_ref[:0], v_ref[:0], a_ref[:0], d_c))
                continue
            stages.append(
                StageValues(q_ref[rows], v_ref[rows], a_ref[rows], None if d is None else d[rows])
            )

        limits = None
        if options.torque_limits is not None:
            limits = check_range("torque_limits", options.torque_limits, nv, low=0.0)
        return cls(
            t, x_ref, v_ref, a_ref, q_ref, x0, q0, v0, noise, noise_q, noise_v, d,
            tuple(stages), limits, task_space_reference(reference),
        )  # fmt: skip


def _configurations(model: DynamicsModel, x: FloatArray) -> FloatArray:
    if model.nq == model.nv:
        return model.neutral() + x
    return np.array([model.configuration(row) for row in x]).reshape(len(x), model.nq)


def sample_reference(
    reference: Reference, t: FloatArray, nv: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(x, v, a)`` of ``reference`` at the times ``t``, each ``(len(t), nv)``, checked.

    Raises:
        ParameterError: If the reference does not return three values of the right size, or
            a value is not finite (naming the first time).
    """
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


def sample_disturbance(disturbance: Disturbance, t: FloatArray, nv: int) -> FloatArray:
    """``d`` at the times ``t``, ``(len(t), nv)``, checked.

    A ``sample(t_array)`` method (as on :class:`SineDisturbance`), which must return the
    numbers of the calls ``d(t)`` at once, is used when present.

    Raises:
        ParameterError: If a value has the wrong size or is not finite.
    """
    try:
        sample = getattr(disturbance, "sample", None)
        if callable(sample):
            values = np.ascontiguousarray(
                np.broadcast_to(np.asarray(sample(t), dtype=np.float64), (len(t), nv))
            )
        else:
            values = np.array(
                [
                    np.broadcast_to(np.asarray(disturbance(float(ti)), dtype=np.float64), (nv,))
                    for ti in t
                ]
            ).reshape(len(t), nv)
    except (TypeError, ValueError) as err:
        raise ParameterError(
            "disturbance", disturbance, f"a callable t -> torque of size {nv} ({err})"
        ) from None
    if not np.all(np.isfinite(values)):
        raise ParameterError("disturbance", disturbance, "finite torques")
    return values


@dataclass(frozen=True)
class SineDisturbance:
    """``d_i(t) = amplitude_i sin(omega_i t + phase_i)`` in [N m] (picklable).

    Attributes:
        amplitude: Amplitude per joint in [N m].
        omega: Angular frequency per joint in [rad/s].
        phase: Phase per joint in [rad].
    """

    amplitude: tuple[float, ...]
    omega: tuple[float, ...]
    phase: tuple[float, ...]

    def __call__(self, t: float) -> FloatArray:
        return np.asarray(self.amplitude) * np.sin(
            np.asarray(self.omega) * t + np.asarray(self.phase)
        )

    def sample(self, t: FloatArray) -> FloatArray:
        """``d`` at the times ``t`` as rows ``(len(t), nv)``: the numbers of the calls (the
        same element-wise operations)."""
        times = np.asarray(t, dtype=np.float64)[:, None]
        return np.asarray(self.amplitude) * np.sin(
            np.asarray(self.omega) * times + np.asarray(self.phase)
        )
