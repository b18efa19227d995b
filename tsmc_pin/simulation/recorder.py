"""The histories of one run and how they become a :class:`~tsmc_pin.Result`.

The :class:`Recorder` owns the preallocated arrays a loop writes (state ``(q, v)``, torque,
sliding variable), and turns the rows written so far into a result: a complete one, the
partial result of a run that diverged (:class:`~tsmc_pin.errors.SimulationDiverged`) or was
interrupted (:class:`~tsmc_pin.errors.RunInterrupted`).
"""

from __future__ import annotations

import itertools
import logging
from typing import Any

import numpy as np

from ..controllers.base import Controller
from ..errors import RunInterrupted, SimulationDiverged
from ..models.base import FloatArray
from ..references.task_space import with_task_space
from ..result import Result
from .inputs import RunInputs
from .options import DIVERGENCE_LIMIT, SimulationOptions
from .plant import Plant

logger = logging.getLogger(__name__)


class Recorder:
    """Histories of one run, and the :class:`~tsmc_pin.Result` made of them.

    Attributes:
        x: Row ``k`` is the true state ``(q_k, v_k)`` at ``t_k``, ``(steps + 1, nq + nv)``.
        q: The configurations, a view of :attr:`x`.
        v: The velocities, a view of :attr:`x`.
        tau: Row ``k`` is the torque applied over ``[t_k, t_{k+1})``.
        s: The sliding variable (from the measurement at ``t_k``), or None.
        loop: Which loop ran, for the metadata.
    """

    def __init__(
        self,
        plant: Plant,
        controller: Controller,
        options: SimulationOptions,
        inputs: RunInputs,
        *,
        disturbed: bool,
    ) -> None:
        self.plant, self.controller, self.options, self.inputs = plant, controller, options, inputs
        self.disturbed = disturbed
        model = plant.model
        nq, nv, steps = model.nq, model.nv, options.steps
        self.x = np.empty((steps + 1, nq + nv))
        self.x[0, :nq] = inputs.q0
        self.x[0, nq:] = inputs.v0
        self.q, self.v = self.x[:, :nq], self.x[:, nq:]
        self.tau = np.empty((steps + 1, nv))
        self.s = np.empty((steps + 1, nv)) if controller.has_sliding_variable else None
        self.loop = "general"
        self.joint_names = joint_names(model)

    def finish(self, elapsed: float) -> Result:
        """Record the control at the final state (not applied, so every row is complete) and
        return the whole run."""
        inputs, controller, model = self.inputs, self.controller, self.plant.model
        steps = self.options.steps
        qn, vn = self.q[steps], self.v[steps]
        if inputs.noise_q is not None and inputs.noise_v is not None:
            advance = np.add if model.nq == model.nv else model.integrate
            qn, vn = advance(qn, inputs.noise_q[steps]), vn + inputs.noise_v[steps]
        tau_n = controller._torque(
            qn, vn, inputs.q_ref[steps], inputs.v_ref[steps], inputs.a_ref[steps]
        )
        if inputs.limits is not None:
            np.clip(tau_n, -inputs.limits, inputs.limits, out=tau_n)
        self.tau[steps] = tau_n
        if self.s is not None:
            self.s[steps] = controller.s
        logger.info(
            "simulated %d steps of %g s in %.3f s (%.2f us/step)",
            steps,
            self.options.dt,
            elapsed,
            1e6 * elapsed / steps,
        )
        return self.result(steps + 1, elapsed)

    def result(self, n: int, elapsed: float, extra: dict[str, Any] | None = None) -> Result:
        """The first ``n`` samples as a :class:`~tsmc_pin.Result` (arrays copied)."""
        model, inputs = self.plant.model, self.inputs
        q, v = self.q[:n], self.v[:n]
        q_ref = inputs.q_ref[:n]
        if model.nq == model.nv:
            x = q - model.neutral()
            e = q - q_ref
        else:
            steps_dq = np.array([model.difference(a, b) for a, b in itertools.pairwise(q)])
            x = (
                np.vstack([inputs.x0, inputs.x0 + np.cumsum(steps_dq, axis=0)])
                if n > 1
                else inputs.x0[None, :].copy()
            )
            e = np.array([model.difference(r, c) for r, c in zip(q_ref, q)])
        metadata = self.metadata(elapsed)
        if inputs.limits is not None:
            applied = np.abs(self.tau[: max(1, n - 1)])
            at_limit = applied >= inputs.limits * (1.0 - 1e-12)
            metadata["clipped_fraction"] = np.mean(at_limit, axis=0).tolist()
            metadata["clipped"] = bool(at_limit.any())
        if extra:
            metadata.update(extra)
        result = Result(
            t=inputs.t[:n].copy(),
            q=q.copy(),
            v=v.copy(),
            x=x,
            e=e,
            q_ref=q_ref.copy(),
            x_ref=inputs.x_ref[:n].copy(),
            v_ref=inputs.v_ref[:n].copy(),
            a_ref=inputs.a_ref[:n].copy(),
            tau=self.tau[:n].copy(),
            s=None if self.s is None else self.s[:n].copy(),
            joint_names=self.joint_names,
            metadata=metadata,
        )
        return with_task_space(result, model, inputs.task)

    def metadata(self, elapsed: float) -> dict[str, Any]:
        """What produced the run, JSON-friendly."""
        options, inputs = self.options, self.inputs
        stage = "every RK4 stage" if options.integrator == "rk4" else "every stage"
        return {
            "controller": self.controller.describe(),
            **self.plant.describe(),
            "dt": options.dt,
            "duration": options.steps * options.dt,
            "steps": options.steps,
            "loop": self.loop,
            "integrator": options.integrator,
            "control": f"continuous ({stage})" if options.continuous else "zero-order hold",
            "q0": inputs.x0.tolist(),
            "v0": inputs.v0.tolist(),
            "noise": inputs.noise.tolist(),
            "seed": options.seed,
            "disturbance": self.disturbed,
            "torque_limits": None if inputs.limits is None else inputs.limits.tolist(),
            "wall_time": elapsed,
        }

    def diverged(self, index: int) -> SimulationDiverged:
        """The error for a state gone bad at sample ``index``, with the partial result
        (samples ``0 .. index - 1``, whose torques were all applied)."""
        q_bad, v_bad = self.q[index].copy(), self.v[index].copy()
        reason, joint = divergence_cause(q_bad, v_bad, self.joint_names)
        t = float(self.inputs.t[index])
        partial = self.result(
            index, 0.0, extra={"diverged": {"t": t, "reason": reason, "joint": joint}}
        )
        return SimulationDiverged(t, (q_bad, v_bad), reason, joint, partial)

    def interrupted(self, k: int) -> RunInterrupted:
        """The error for a run stopped (Ctrl-C) before step ``k``, with the samples whose
        torques were applied."""
        t_stop = float(self.inputs.t[k])
        partial = None
        if k > 0:
            partial = self.result(k, 0.0, extra={"interrupted": {"t": t_stop}})
        return RunInterrupted(t_stop, partial)


def divergence_cause(
    q_bad: FloatArray, v_bad: FloatArray, names: tuple[str, ...]
) -> tuple[str, str | None]:
    """``(reason, joint)`` of a bad state: the first joint whose speed is not finite, else the
    fastest one (None if the state is bad elsewhere)."""
    if not (np.all(np.isfinite(q_bad)) and np.all(np.isfinite(v_bad))):
        bad = ~np.isfinite(v_bad)
        reason = "the state is not finite"
    else:
        bad = np.abs(v_bad) >= np.max(np.abs(v_bad))
        reason = f"the joint speed exceeds {DIVERGENCE_LIMIT:g} rad/s"
    joint = names[int(np.flatnonzero(bad)[0])] if bad.any() else None
    return reason, joint


def joint_names(model: Any) -> tuple[str, ...]:
    """One name per degree of freedom: the model's joint names, or ``dof1``, ``dof2``..."""
    names = tuple(model.joint_names)
    return names if len(names) == model.nv else tuple(f"dof{i + 1}" for i in range(model.nv))


def first_bad_row(v: FloatArray, start: int, stop: int) -> int | None:
    """The first sample in ``start + 1 .. stop`` whose velocity is not finite or whose norm
    reaches :data:`DIVERGENCE_LIMIT` (``not v.dot(v) < limit**2``), or None.

    The squared norms of the block are computed at once; the rows they flag (or leave within
    rounding of the limit) are then tested one by one exactly as a per-step check would.
    """
    limit2 = DIVERGENCE_LIMIT**2
    rows = v[start + 1 : stop + 1]
    norms = np.einsum("ij,ij->i", rows, rows)
    if not len(norms) or norms.max() < limit2 * (1.0 - 1e-9):  # NaN fails the test too
        return None
    for offset in np.flatnonzero(~(norms < limit2 * (1.0 - 1e-9))):
        row = rows[offset]
        if not row.dot(row) < limit2:
            return start + 1 + int(offset)
    return None
