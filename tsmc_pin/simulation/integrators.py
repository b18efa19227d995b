r"""Fixed-step integrators of the plant over one control period, each written once.

An integrator advances the state :math:`x = (q, v)` of :math:`M\dot v + Cv + G = u` over one
step :math:`h` from forward-dynamics calls :math:`a = f(q, v, u)`. The input :math:`u` (the
torque plus any disturbance) is sampled at the *fractions* of the step where the integrator's
stages sit (:attr:`Integrator.fractions`): RK4's stages sit at :math:`0, h/2, h/2, h`, so it
takes three inputs (start, middle, end); semi-implicit Euler takes one.

Each integrator provides:

* :meth:`Integrator.stepper`: a :class:`Stepper` on a state array it owns, for inputs *held*
  over the step (the torque of a digital controller, zero-order hold). For arms whose
  configuration is a vector (``nq == nv``) the state is stacked and each stage's
  :math:`x + c\,h\,k` is one operation on ``(q, v)``; on Lie groups (continuous joints)
  configurations are advanced with ``integrate``.
* :meth:`Integrator.controlled_stepper`: the same step with the input recomputed from each
  stage's state (a continuous controller block in a fixed-step Simulink model).

Both compute the same numbers for held inputs (``tests/test_integrators.py``). The final
combination :math:`x + \tfrac{h}{6}(k_1 + 2k_2 + 2k_3 + k_4)` of RK4 is one :func:`numpy.dot`
of the weights with the stacked slopes :math:`k_i = (v_i, a_i)`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..models.base import FloatArray

#: ``(function, model, data, option)`` with ``function(model, data, q, v, u, option) -> a``: the
#: plant's forward dynamics (ABA and its convention) with its bound arguments apart (see
#: ``models.base.bind_forward``).
Forward = tuple[Callable[..., FloatArray], Any, Any, Any]
#: ``integrate(q, dq) -> q'``: the configuration reached along a tangent vector.
Integrate = Callable[[FloatArray, FloatArray], FloatArray]
#: ``control(j, q, v) -> u``: the input at fraction ``j`` of the step, from a stage's state.
StageControl = Callable[[int, FloatArray, FloatArray], FloatArray]


@dataclass(frozen=True, eq=False)
class Stepper:
    """One step of an integrator on a state it owns.

    Attributes:
        x: The state ``(q, v)``, shape ``(nq + nv,)``; ``q = x[:nq]``, ``v = x[nq:]``.
        step: ``step(x_next, *inputs)`` advances :attr:`x` by one step under the inputs at
            the integrator's fractions, each held over its stages (one input alone is held
            over the whole step), and writes the new state into :attr:`x` and ``x_next``.
        controlled: ``controlled(x_next, control)``: the same step with each stage's input
            ``control(j, q, v)`` computed from that stage's state (``j`` indexes
            :attr:`Integrator.fractions`; the first stage's is ``control(0, q, v)`` at the
            step's start).
    """

    x: FloatArray
    step: Callable[..., None]
    controlled: Callable[[FloatArray, StageControl], None]


class Integrator(ABC):
    """A fixed-step integrator (see the module docstring)."""

    #: Name in options, files and the command line.
    name: ClassVar[str]
    #: Where in the step the stages sample the input, as fractions of ``h``.
    fractions: ClassVar[tuple[float, ...]]
    #: Forward-dynamics calls per step.
    stages: ClassVar[int]
    #: One line for help texts.
    summary: ClassVar[str]

    @abstractmethod
    def stepper(
        self, forward: Forward, dt: float, nq: int, nv: int, integrate: Integrate | None = None
    ) -> Stepper:
        """A :class:`Stepper` for ``forward`` at step ``dt``.

        Args:
            forward: The plant's forward dynamics as ``(function, model, data, option)`` (no checks;
                called :attr:`stages` times a step).
            dt: The step in [s].
            nq: Size of the configuration.
            nv: Size of the velocity.
            integrate: How configurations move along tangent vectors; None for vector
                configurations (``nq == nv``, plain addition).
        """


class RK4(Integrator):
    """Classic fourth-order Runge-Kutta: four forward-dynamics calls a step."""

    name = "rk4"
    fractions = (0.0, 0.5, 1.0)
    stages = 4
    summary = "classic Runge-Kutta 4 (four dynamics calls a step)"

    def stepper(
        self, forward: Forward, dt: float, nq: int, nv: int, integrate: Integrate | None = None
    ) -> Stepper:
        sixth = dt / 6.0
        weights = np.array([1.0, sixth, 2.0 * sixth, 2.0 * sixth, sixth])
        if integrate is None:
            return _rk4_vector(forward, dt, nv, weights)
        return _rk4_group(forward, dt, nq, nv, weights[1:], integrate)


def _rk4_vector(forward: Forward, dt: float, n: int, weights: FloatArray) -> Stepper:
    """RK4 on a stacked vector state: each stage ``x + c h k`` is one multiply and one add.

    The four stages live in one array whose row ``i`` is ``(q_i, v_i, a_i)``, so the stage
    state ``(q_i, v_i)`` and the slope ``k_i = (v_i, a_i)`` are two overlapping views and
    nothing is copied between them; with a copy of ``x_k`` in the row above them,
    ``x_k + h/6 (k1 + 2 k2 + 2 k3 + k4)`` is one :func:`numpy.dot`.
    """
    two = 2 * n
    terms = np.zeros((5, 3 * n))
    stages = terms[1:]
    x_copy, slopes = terms[0, n:], terms[:, n:]  # (x_k, k1, .., k4)
    x = stages[0, :two]
    q1, v1, a1 = stages[0, :n], stages[0, n:two], stages[0, two:]
    q2, v2, a2 = stages[1, :n], stages[1, n:two], stages[1, two:]
    q3, v3, a3 = stages[2, :n], stages[2, n:two], stages[2, two:]
    q4, v4, a4 = stages[3, :n], stages[3, n:two], stages[3, two:]
    x2, x3, x4 = stages[1, :two], stages[2, :two], stages[3, :two]
    k1, k2, k3 = stages[0, n:], stages[1, n:], stages[2, n:]
    half, full = np.full(two, 0.5 * dt), np.full(two, dt)
    slope = np.empty(two)
    add, multiply, dot = np.add, np.multiply, np.dot
    aba, model, data, option = forward

    def step(
        x_next: FloatArray, u1: FloatArray, u2: FloatArray | None = None, u4: Any = None
    ) -> None:
        if u2 is None:  # one input held over the whole step
            u2 = u4 = u1
        a1[...] = aba(model, data, q1, v1, u1, option)
        multiply(k1, half, slope)
        add(x, slope, x2)
        a2[...] = aba(model, data, q2, v2, u2, option)
        multiply(k2, half, slope)
        add(x, slope, x3)
        a3[...] = aba(model, data, q3, v3, u2, option)
        multiply(k3, full, slope)
        add(x, slope, x4)
        a4[...] = aba(model, data, q4, v4, u4, option)
        x_copy[...] = x
        dot(weights, slopes, x_next)
        x[...] = x_next

    def controlled(x_next: FloatArray, control: StageControl) -> None:
        a1[...] = aba(model, data, q1, v1, control(0, q1, v1), option)
        multiply(k1, half, slope)
        add(x, slope, x2)
        a2[...] = aba(model, data, q2, v2, control(1, q2, v2), option)
        multiply(k2, half, slope)
        add(x, slope, x3)
        a3[...] = aba(model, data, q3, v3, control(1, q3, v3), option)
        multiply(k3, full, slope)
        add(x, slope, x4)
        a4[...] = aba(model, data, q4, v4, control(2, q4, v4), option)
        x_copy[...] = x
        dot(weights, slopes, x_next)
        x[...] = x_next

    return Stepper(x, step, controlled)


def _rk4_group(
    forward: Forward, dt: float, nq: int, nv: int, weights: FloatArray, integrate: Integrate
) -> Stepper:
    """RK4 on a Lie group: stage configurations ``integrate(q, c h v)``; the weighted slopes
    are combined by one product, then integrated from ``q``."""
    x = np.zeros(nq + nv)
    q, v = x[:nq], x[nq:]
    slopes = np.zeros((4, 2 * nv))  # k_i = (v_i, a_i)
    (v1, a1), (v2, a2), (v3, a3), (v4, a4) = ((row[:nv], row[nv:]) for row in slopes)
    slope = np.empty(2 * nv)
    h, h2 = dt, 0.5 * dt
    dot = np.dot
    aba, model, data, option = forward

    def run(
        x_next: FloatArray, inputs: Callable[[int, FloatArray, FloatArray], FloatArray]
    ) -> None:
        v1[...] = v
        a1[...] = aba(model, data, q, v, inputs(0, q, v), option)
        v2[...] = v + h2 * a1
        q2 = integrate(q, h2 * v)
        a2[...] = aba(model, data, q2, v2, inputs(1, q2, v2), option)
        v3[...] = v + h2 * a2
        q3 = integrate(q, h2 * v2)
        a3[...] = aba(model, data, q3, v3, inputs(1, q3, v3), option)
        v4[...] = v + h * a3
        q4 = integrate(q, h * v3)
        a4[...] = aba(model, data, q4, v4, inputs(2, q4, v4), option)
        dot(weights, slopes, slope)
        x_next[:nq] = integrate(q, slope[:nv])
        x_next[nq:] = v + slope[nv:]
        x[...] = x_next

    def step(
        x_next: FloatArray, u1: FloatArray, u2: FloatArray | None = None, u4: Any = None
    ) -> None:
        held = (u1, u1, u1) if u2 is None else (u1, u2, u4)
        run(x_next, lambda j, q_, v_: held[j])

    return Stepper(x, step, run)


class SemiImplicitEuler(Integrator):
    """Semi-implicit (symplectic) Euler: ``v' = v + h f(q, v, u)``, ``q' = q ⊕ h v'``."""

    name = "euler"
    fractions = (0.0,)
    stages = 1
    summary = "semi-implicit Euler (one dynamics call a step)"

    def stepper(
        self, forward: Forward, dt: float, nq: int, nv: int, integrate: Integrate | None = None
    ) -> Stepper:
        x = np.zeros(nq + nv)
        q, v = x[:nq], x[nq:]
        advance = np.add if integrate is None else integrate
        h = dt
        aba, model, data, option = forward

        def run(x_next: FloatArray, control: StageControl) -> None:
            v_next = v + h * aba(model, data, q, v, control(0, q, v), option)
            x_next[:nq] = advance(q, h * v_next)
            x_next[nq:] = v_next
            x[...] = x_next

        def step(x_next: FloatArray, u1: FloatArray) -> None:
            v_next = v + h * aba(model, data, q, v, u1, option)
            x_next[:nq] = advance(q, h * v_next)
            x_next[nq:] = v_next
            x[...] = x_next

        return Stepper(x, step, run)


class BogackiShampine(Integrator):
    """Bogacki-Shampine's third-order Runge-Kutta at a fixed step, Simulink's ``ode3``: three
    forward-dynamics calls a step at ``0, h/2, 3h/4``,
    ``x' = x + h (2/9 k1 + 1/3 k2 + 4/9 k3)`` (the embedded second-order estimate that the
    variable-step ``ode23`` uses to choose its step is not needed at a fixed step)."""

    name = "ode3"
    fractions = (0.0, 0.5, 0.75)
    stages = 3
    summary = "Bogacki-Shampine 3, Simulink's ode3 (three dynamics calls a step)"

    def stepper(
        self, forward: Forward, dt: float, nq: int, nv: int, integrate: Integrate | None = None
    ) -> Stepper:
        x = np.zeros(nq + nv)
        q, v = x[:nq], x[nq:]
        advance = np.add if integrate is None else integrate
        slopes = np.zeros((3, 2 * nv))  # k_i = (v_i, a_i)
        (v1, a1), (v2, a2), (v3, a3) = ((row[:nv], row[nv:]) for row in slopes)
        weights = dt * np.array([2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0])
        slope = np.empty(2 * nv)
        h2, h34 = 0.5 * dt, 0.75 * dt
        aba, model, data, option = forward

        def run(x_next: FloatArray, control: StageControl) -> None:
            v1[...] = v
            a1[...] = aba(model, data, q, v, control(0, q, v), option)
            q2, v2[...] = advance(q, h2 * v1), v + h2 * a1
            a2[...] = aba(model, data, q2, v2, control(1, q2, v2), option)
            q3, v3[...] = advance(q, h34 * v2), v + h34 * a2
            a3[...] = aba(model, data, q3, v3, control(2, q3, v3), option)
            np.dot(weights, slopes, slope)
            x_next[:nq] = advance(q, slope[:nv])
            x_next[nq:] = v + slope[nv:]
            x[...] = x_next

        def step(
            x_next: FloatArray, u1: FloatArray, u2: FloatArray | None = None, u3: Any = None
        ) -> None:
            held = (u1, u1, u1) if u2 is None else (u1, u2, u3)
            run(x_next, lambda j, q_, v_: held[j])

        return Stepper(x, step, run)


#: tsmc_pin's own integrators by name (those a :class:`~tsmc_pin.simulation.ModelPlant` runs).
INTEGRATOR_CLASSES: dict[str, type[Integrator]] = {
    cls.name: cls for cls in (RK4, SemiImplicitEuler, BogackiShampine)
}
#: Their names, in the order help texts list them.
INTEGRATORS: tuple[str, ...] = tuple(INTEGRATOR_CLASSES)


@dataclass(frozen=True)
class Scheme:
    """An integration scheme as the options and the loop see it, whichever plant runs it.

    Attributes:
        name: Name in options, files and the command line.
        fractions: Where in the step its stages sample the input, as fractions of ``h``.
        stages: Dynamics evaluations a step (more than one: the control can be re-evaluated
            within the step, ``control="continuous"``).
        summary: One line for help texts.
        plants: Which plant offers it, for the hint of a plant that does not.
    """

    name: str
    fractions: tuple[float, ...]
    stages: int
    summary: str
    plants: str = "Pinocchio plant"


#: Every integrator name a plant may offer: tsmc_pin's own first, then those that another
#: engine's plant runs itself, declared by its module with :func:`declare_scheme` (the MuJoCo
#: plant's implicit schemes). A plant lists the ones it offers in ``Plant.integrators`` (the
#: Pinocchio plant all of tsmc_pin's; the MuJoCo plant RK4, Euler and its own).
SCHEMES: dict[str, Scheme] = {
    cls.name: Scheme(cls.name, cls.fractions, cls.stages, cls.summary)
    for cls in INTEGRATOR_CLASSES.values()
}


def declare_scheme(scheme: Scheme) -> None:
    """Make an engine's own integrator a valid ``SimulationOptions.integrator``.

    Declaring a name again is allowed when it describes the same scheme.

    Raises:
        ValueError: If the name is taken by a scheme that samples its inputs elsewhere.
    """
    existing = SCHEMES.get(scheme.name)
    if existing is not None:
        if (existing.fractions, existing.stages) != (scheme.fractions, scheme.stages):
            raise ValueError(f"integrator {scheme.name!r} is already a different scheme")
        return
    SCHEMES[scheme.name] = scheme
