"""The integrators: each written once, the same numbers on every path, and their order."""

from __future__ import annotations

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin.models.base import bind_forward
from tsmc_pin.simulation import ModelPlant, Plant, SimulationOptions
from tsmc_pin.simulation.integrators import (
    INTEGRATOR_CLASSES,
    RK4,
    BogackiShampine,
    SemiImplicitEuler,
)


@pytest.fixture(scope="module")
def arm():
    return tp.PinocchioModel.from_urdf(tp.PAPER_URDF)


@pytest.fixture(scope="module")
def wrist():
    """An arm with continuous joints (nq = 8, nv = 6)."""
    path = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "ur_like.urdf"
    return tp.PinocchioModel.from_urdf(path)


def _stepper(model, integrator, group=False):
    forward = bind_forward(model._dynamics_kernels()[0])
    integrate = model.integrate if (group or model.nq != model.nv) else None
    return integrator.stepper(forward, 1e-3, model.nq, model.nv, integrate)


def _state(model, rng):
    q = model.configuration(rng.uniform(-1, 1, model.nv))
    return np.concatenate([q, rng.uniform(-2, 2, model.nv)])


@pytest.mark.parametrize(
    "integrator", [RK4(), SemiImplicitEuler(), BogackiShampine()], ids=lambda i: i.name
)
def test_held_and_controlled_steps_agree_bit_for_bit(arm, integrator):
    rng = np.random.default_rng(5)
    for _ in range(20):
        x0, u = _state(arm, rng), rng.uniform(-5, 5, arm.nv)
        held, controlled = _stepper(arm, integrator), _stepper(arm, integrator)
        held.x[:] = controlled.x[:] = x0
        out_held, out_controlled = np.empty_like(x0), np.empty_like(x0)
        held.step(out_held, u)
        controlled.controlled(out_controlled, lambda j, q, v, u=u: u)
        np.testing.assert_array_equal(out_held, out_controlled)
        np.testing.assert_array_equal(held.x, out_held)


def test_rk4_on_vectors_equals_rk4_on_the_group_of_the_same_arm(arm):
    rng = np.random.default_rng(6)
    for _ in range(20):
        x0, u = _state(arm, rng), rng.uniform(-5, 5, arm.nv)
        vector, group = _stepper(arm, RK4()), _stepper(arm, RK4(), group=True)
        vector.x[:] = group.x[:] = x0
        a, b = np.empty_like(x0), np.empty_like(x0)
        vector.step(a, u, u, u)
        group.step(b, u)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15 * max(1.0, np.max(np.abs(a))))


def test_rk4_uses_the_input_of_each_fraction_of_the_step(arm):
    rng = np.random.default_rng(7)
    x0 = _state(arm, rng)
    inputs = [rng.uniform(-5, 5, arm.nv) for _ in RK4.fractions]
    seen = []
    stepper = _stepper(arm, RK4())
    stepper.x[:] = x0
    out = np.empty_like(x0)

    def control(j, q, v):
        seen.append(j)
        return inputs[j]

    stepper.controlled(out, control)
    assert seen == [0, 1, 1, 2]  # stages at 0, h/2, h/2, h
    again = _stepper(arm, RK4())
    again.x[:] = x0
    out_held = np.empty_like(x0)
    again.step(out_held, *inputs)
    np.testing.assert_array_equal(out, out_held)


def test_ode3_uses_the_input_of_each_fraction_and_its_tableau(arm):
    """Stages at 0, h/2, 3h/4 and x' = x + h (2/9 k1 + 1/3 k2 + 4/9 k3), written out here."""
    rng = np.random.default_rng(9)
    x0 = _state(arm, rng)
    inputs = [rng.uniform(-5, 5, arm.nv) for _ in BogackiShampine.fractions]
    seen = []
    stepper = _stepper(arm, BogackiShampine())
    stepper.x[:] = x0
    out = np.empty_like(x0)

    def control(j, q, v):
        seen.append(j)
        return inputs[j]

    stepper.controlled(out, control)
    assert seen == [0, 1, 2]
    h, n = 1e-3, arm.nv

    def f(x, u):
        return np.concatenate([x[n:], arm.forward_dynamics(x[:n], x[n:], u)])

    k1 = f(x0, inputs[0])
    k2 = f(x0 + 0.5 * h * k1, inputs[1])
    k3 = f(x0 + 0.75 * h * k2, inputs[2])
    expected = x0 + h * (2 / 9 * k1 + 1 / 3 * k2 + 4 / 9 * k3)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-13)


def test_ode3_on_vectors_equals_ode3_on_the_group_of_the_same_arm(arm):
    rng = np.random.default_rng(10)
    for _ in range(20):
        x0, u = _state(arm, rng), rng.uniform(-5, 5, arm.nv)
        vector = _stepper(arm, BogackiShampine())
        group = _stepper(arm, BogackiShampine(), group=True)
        vector.x[:] = group.x[:] = x0
        a, b = np.empty_like(x0), np.empty_like(x0)
        vector.step(a, u)
        group.step(b, u)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15 * max(1.0, np.max(np.abs(a))))


@pytest.mark.parametrize(
    ("integrator", "order"), [(RK4(), 4), (SemiImplicitEuler(), 1), (BogackiShampine(), 3)]
)
def test_global_error_shrinks_with_the_integrators_order(arm, integrator, order):
    rng = np.random.default_rng(8)
    x0, u = _state(arm, rng), np.array([1.0, -0.5, 0.2])

    def end_state(dt, steps):
        forward = bind_forward(arm._dynamics_kernels()[0])
        stepper = integrator.stepper(forward, dt, arm.nq, arm.nv)
        stepper.x[:] = x0
        out = np.empty_like(x0)
        for _ in range(steps):
            stepper.step(out, u)
        return out

    exact = end_state(1e-4, 2000) if order == 1 else end_state(2.5e-3, 80)
    coarse, fine = end_state(0.02, 10), end_state(0.01, 20)
    ratio = np.max(np.abs(coarse - exact)) / np.max(np.abs(fine - exact))
    assert 2**order * 0.7 < ratio < 2**order * 1.4


def test_the_group_stepper_keeps_continuous_joints_on_the_circle(wrist):
    rng = np.random.default_rng(9)
    stepper = _stepper(wrist, RK4())
    stepper.x[:] = _state(wrist, rng)
    out = np.empty(wrist.nq + wrist.nv)
    for _ in range(500):
        stepper.step(out, np.zeros(wrist.nv))
    q = out[: wrist.nq]
    for joint in wrist.model.joints[1:]:
        if joint.nq == 2:
            c, s = q[joint.idx_q : joint.idx_q + 2]
            assert abs(np.hypot(c, s) - 1.0) < 1e-12


def test_a_plant_refuses_an_integrator_it_does_not_offer(arm):
    class OnlyEuler(ModelPlant):
        integrators = ("euler",)

    with pytest.raises(tp.ParameterError, match="'euler'"):
        tp.simulation.run(OnlyEuler(arm), tp.TSMC(arm), tp.PAPER_REFERENCE, SimulationOptions(0.01))


def test_another_engine_plugs_in_as_a_plant(arm):
    """A plant of its own: the model's dynamics, integrated here by explicit Euler."""

    class ExplicitEuler(Plant):
        integrators = ("euler",)

        def __init__(self, model):
            self.model = model

        def stepper(self, options):
            model, h = self.model, options.dt
            x = np.zeros(model.nq + model.nv)
            q, v = x[: model.nq], x[model.nq :]

            def step(x_next, u):
                a = model.forward_dynamics(q, v, u)
                x_next[: model.nq] = q + h * v
                x_next[model.nq :] = v + h * a
                x[...] = x_next

            def controlled(x_next, control):
                step(x_next, control(0, q, v))

            return tp.simulation.Stepper(x, step, controlled)

    result = tp.simulate(
        ExplicitEuler(arm), tp.TSMC(arm), tp.PAPER_REFERENCE, 1.0, integrator="euler"
    )
    reference = tp.simulate(arm, tp.TSMC(arm), tp.PAPER_REFERENCE, 1.0, integrator="euler")
    assert result.metadata["loop"].startswith("lean")
    assert np.max(np.abs(result.e[-100:])) < 1e-2
    assert 0 < np.max(np.abs(result.q - reference.q)) < 1e-2  # another integrator, close
    assert set(INTEGRATOR_CLASSES) == {"rk4", "euler", "ode3"}
