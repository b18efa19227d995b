"""Controllers: the torque laws against independent evaluations, gains, and the reaching law."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from tsmc_pin import PAPER_URDF, PaperModel, PinocchioModel
from tsmc_pin.controllers import (
    TSMC,
    ComputedTorque,
    Controller,
    DiscontinuousTSMC,
    reaching_law_residual,
)
from tsmc_pin.errors import InvalidGainError, ModelError, ParameterError


@pytest.fixture(scope="module", params=["closed-form", "pinocchio"])
def model(request):
    if request.param == "closed-form":
        return PaperModel("corrected")
    return PinocchioModel.from_urdf(PAPER_URDF)


def _sig(x, p):
    return np.sign(x) * np.abs(x) ** p


def _states(seed, n=50):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (
            rng.uniform(-np.pi, np.pi, 3),
            rng.uniform(-5, 5, 3),
            rng.uniform(-np.pi, np.pi, 3),
            rng.uniform(-5, 5, 3),
            rng.uniform(-20, 20, 3),
        )


def _paper_terms(model, q, v):
    """M and C q̇ + G from the model's own pieces (mass matrix, Coriolis vector, gravity)."""
    return model.mass_matrix(q), model.coriolis(q, v) + model.gravity(q)


@pytest.mark.parametrize("law", ["derived", "printed"])
def test_tsmc_torque_equals_the_law_evaluated_independently(model, law):
    beta, gamma, k1, k2, rho = np.array([3.0, 2.0, 4.0]), 1.5, np.array([35, 20, 50.0]), 35.0, 0.9
    controller = TSMC(model, beta=beta, gamma=gamma, k1=k1, k2=k2, rho=rho, law=law)
    for q, v, q_ref, v_ref, a_ref in _states(1):
        e, de = q - q_ref, v - v_ref
        s = e + beta * _sig(de, gamma)
        term = _sig(de, 2 - gamma) if law == "derived" else np.abs(de) ** (2 - gamma)
        mass, bias = _paper_terms(model, q, v)
        expected = bias + mass @ (a_ref - k1 * s - k2 * _sig(s, rho) - term / (beta * gamma))
        tau = controller.torque(q, v, q_ref, v_ref, a_ref)
        assert np.max(np.abs(tau - expected)) <= 1e-12 * max(1.0, np.max(np.abs(expected)))
        np.testing.assert_allclose(controller.s, s, rtol=0, atol=1e-14)
        np.testing.assert_allclose(
            controller.sliding_variable(q, v, q_ref, v_ref), s, rtol=0, atol=1e-14
        )


def test_discontinuous_and_computed_torque_equal_their_laws(model):
    dtsmc = DiscontinuousTSMC(model, beta=2.0, gamma=1.7, k=12.0)
    ctc = ComputedTorque(model, kp=[100.0, 80.0, 60.0], kd=20.0)
    for q, v, q_ref, v_ref, a_ref in _states(2):
        e, de = q - q_ref, v - v_ref
        mass, bias = _paper_terms(model, q, v)
        s = e + 2.0 * _sig(de, 1.7)
        expected = bias + mass @ (a_ref - 12.0 * np.sign(s) - _sig(de, 0.3) / (2.0 * 1.7))
        tau = dtsmc.torque(q, v, q_ref, v_ref, a_ref)
        assert np.max(np.abs(tau - expected)) <= 1e-12 * max(1.0, np.max(np.abs(expected)))
        expected = bias + mass @ (a_ref - np.array([100.0, 80.0, 60.0]) * e - 20.0 * de)
        tau = ctc.torque(q, v, q_ref, v_ref, a_ref)
        assert np.max(np.abs(tau - expected)) <= 1e-12 * max(1.0, np.max(np.abs(expected)))
        assert ctc.s is None


def test_derived_law_achieves_the_reaching_law_of_17_and_printed_does_not(model):
    derived = reaching_law_residual(model, "derived", samples=200, seed=3)
    printed = reaching_law_residual(model, "printed", samples=200, seed=3)
    assert derived < 1e-9
    assert printed > 1.0


def test_printed_law_leaves_exactly_the_term_e_dot_minus_abs_e_dot(model):
    controller = TSMC(model, law="printed")
    for q, v, q_ref, v_ref, a_ref in _states(4, n=20):
        tau = controller.torque(q, v, q_ref, v_ref, a_ref)
        a = model.forward_dynamics(q, v, tau)
        de = v - v_ref
        residual = controller.sliding_derivative(de, a - a_ref) - controller.reaching_law(
            de, controller.s
        )
        np.testing.assert_allclose(residual, de - np.abs(de), rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "gain", "allowed"),
    [
        ({"beta": 0.0}, "beta", "> 0"),
        ({"beta": -1.0}, "beta", "> 0"),
        ({"gamma": 1.0}, "gamma", "(1, 2)"),
        ({"gamma": 2.0}, "gamma", "(1, 2)"),
        ({"gamma": [1.5, 1.5, 2.5]}, "gamma", "(1, 2)"),
        ({"k1": 0.0}, "k1", "> 0"),
        ({"k2": -3.0}, "k2", "> 0"),
        ({"rho": 1.0}, "rho", "(0, 1)"),
        ({"rho": 0.0}, "rho", "(0, 1)"),
        ({"k1": float("nan")}, "k1", "> 0"),
        ({"beta": [1.0, 2.0]}, "beta", "> 0"),
    ],
)
def test_tsmc_refuses_invalid_gains_naming_gain_and_range(kwargs, gain, allowed):
    with pytest.raises(InvalidGainError) as info:
        TSMC(PaperModel(), **kwargs)
    assert info.value.name == gain
    assert allowed in info.value.allowed
    assert gain in str(info.value) and allowed in str(info.value)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("factory", "gain"),
    [
        (lambda m: DiscontinuousTSMC(m, k=0.0), "k"),
        (lambda m: ComputedTorque(m, kp=-1.0), "kp"),
        (lambda m: ComputedTorque(m, kd=0.0), "kd"),
    ],
)
def test_other_controllers_refuse_invalid_gains(factory, gain):
    with pytest.raises(InvalidGainError) as info:
        factory(PaperModel())
    assert info.value.name == gain


def test_unknown_law_and_bad_inputs_are_refused():
    with pytest.raises(ParameterError, match="law"):
        TSMC(PaperModel(), law="sloppy")
    with pytest.raises(ModelError):
        TSMC("not a model")
    controller = TSMC(PaperModel())
    with pytest.raises(ModelError, match="v_ref"):
        controller.torque(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(3))
    with pytest.raises(ParameterError, match="samples"):
        reaching_law_residual(PaperModel(), samples=0)


def test_parameters_and_describe_are_json_friendly():
    controller = TSMC(PaperModel(), k1=[1.0, 2.0, 3.0])
    params = controller.parameters()
    assert params["beta"] == 3.0 and params["k1"] == [1.0, 2.0, 3.0] and params["law"] == "derived"
    assert controller.describe()["name"] == "tsmc"
    assert isinstance(controller, Controller)
    assert "TSMC(" in repr(controller)


def _continuous_joint_model():
    """A two-link arm whose first joint is continuous (nq = 3, nv = 2)."""
    model = pin.Model()
    inertia = pin.Inertia(1.0, np.array([0.3, 0.0, 0.0]), np.diag([0.01, 0.02, 0.02]))
    j1 = model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "wheel")
    model.appendBodyToJoint(j1, inertia, pin.SE3.Identity())
    placement = pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.0]))
    j2 = model.addJoint(j1, pin.JointModelRY(), placement, "elbow")
    model.appendBodyToJoint(j2, inertia, pin.SE3.Identity())
    return PinocchioModel(model)


@pytest.mark.parametrize("make", [TSMC, DiscontinuousTSMC, ComputedTorque])
def test_continuous_joints_use_the_wrapped_error(make):
    model = _continuous_joint_model()
    assert (model.nq, model.nv) == (3, 2)
    controller = make(model)
    q = model.configuration(np.array([np.pi - 0.05, 0.3]))
    near = model.configuration(np.array([-np.pi + 0.05, 0.2]))  # 0.1 rad away, across +-pi
    v, v_ref, a_ref = np.array([0.2, -0.1]), np.zeros(2), np.zeros(2)
    np.testing.assert_allclose(controller.error(q, near), [-0.1, 0.1], atol=1e-12)
    tau = controller.torque(q, v, near, v_ref, a_ref)
    # The same error expressed with plain angles on a revolute twin gives the same torque.
    e = np.array([-0.1, 0.1])
    if controller.s is not None:
        np.testing.assert_allclose(controller.s, controller.sliding_variable(q, v, near, v_ref))
        assert np.all(np.abs(controller.s) < 2.0)
    mass = model.mass_matrix(q)
    bias = model.nonlinear_effects(q, v)
    if make is ComputedTorque:
        expected = bias + mass @ (-100.0 * e - 20.0 * v)
        np.testing.assert_allclose(tau, expected, atol=1e-12)
