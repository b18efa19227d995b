"""The controller registry: specs agree with their classes, refuse bad names and values, and a
new controller is one module plus one register() call."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin.controllers import (
    CONTROLLERS,
    ComputedTorque,
    ControllerSpec,
    GainSpec,
    all_gains,
    controller_spec,
    controllers_with_gain,
    register,
)
from tsmc_pin.controllers import registry as registry_module


def test_the_built_in_controllers_are_registered_in_order():
    assert list(CONTROLLERS) == ["tsmc", "tsmc-discontinuous", "ctc"]
    for name, spec in CONTROLLERS.items():
        assert spec.name == name and spec.cls.name == name


@pytest.mark.parametrize("name", ["tsmc", "tsmc-discontinuous", "ctc"])
def test_spec_defaults_are_the_class_defaults(name):
    spec = controller_spec(name)
    signature = inspect.signature(spec.cls)
    for gain in spec.gains:
        assert signature.parameters[gain.name].default == gain.default
    assert ("law" in signature.parameters) == bool(spec.laws)
    controller = spec.build(tp.PaperModel())
    for gain_name, value in spec.default_gains().items():
        np.testing.assert_array_equal(getattr(controller, gain_name), np.full(3, value))


def test_arm_defaults_replace_the_paper_gains_of_the_tsmc_only():
    assert controller_spec("tsmc").default_gains(arm=True) == dict(tp.DEFAULT_GAINS)
    assert controller_spec("tsmc").default_gains() == dict(tp.experiments.paper.PAPER_GAINS)
    for name in ("tsmc-discontinuous", "ctc"):
        spec = controller_spec(name)
        assert spec.default_gains(arm=True) == spec.default_gains()


@pytest.mark.parametrize("name", ["tsmc", "tsmc-discontinuous", "ctc"])
def test_every_gain_refuses_values_outside_its_range_by_name(name):
    spec = controller_spec(name)
    model = tp.PaperModel()
    for gain in spec.gains:
        bad = gain.low - 1.0 if gain.low is not None else gain.high + 1.0
        with pytest.raises(tp.InvalidGainError, match=rf"^{gain.name} = ") as err:
            spec.build(model, {gain.name: bad})
        assert err.value.name == gain.name and gain.allowed in err.value.allowed
        if gain.high is not None:
            with pytest.raises(tp.InvalidGainError):
                spec.build(model, {gain.name: gain.high})


def test_unknown_names_and_laws_are_refused_with_the_allowed_ones():
    with pytest.raises(tp.ParameterError, match="tsmc, tsmc-discontinuous, ctc"):
        controller_spec("pid")
    with pytest.raises(tp.ParameterError, match="gains of ctc: kp, kd"):
        controller_spec("ctc").build(tp.PaperModel(), {"k1": 3.0})
    with pytest.raises(tp.ParameterError, match="'derived' or 'printed'"):
        controller_spec("tsmc").build(tp.PaperModel(), law="guessed")
    with pytest.raises(tp.ParameterError, match="ctc has no law"):
        controller_spec("ctc").build(tp.PaperModel(), law="derived")


def test_gain_range_text():
    assert GainSpec("a", "a", "", 1.0).allowed == "> 0"
    assert GainSpec("a", "a", "", 1.0, low=1.0, high=2.0).allowed == "(1, 2)"
    assert GainSpec("g", "γ", "exponent", 1.5, low=1.0, high=2.0).describe() == (
        "exponent γ in (1, 2) (default 1.5)"
    )
    assert GainSpec("a", "a", "", 1.0, low=0.0, low_inclusive=True).allowed == ">= 0"
    assert GainSpec("a", "a", "", 1.0, low=None).allowed == "any finite number"


def test_gains_are_listed_once_with_the_controllers_that_take_them():
    names = [gain.name for gain in all_gains()]
    assert names == ["beta", "gamma", "k1", "k2", "rho", "k", "kp", "kd"]
    assert controllers_with_gain("beta") == ("tsmc", "tsmc-discontinuous")
    assert controllers_with_gain("kd") == ("ctc",)


class _Damped(ComputedTorque):
    """A controller as a user would add one: a PD on the velocity error only."""

    name = "damped"

    def __init__(self, model, kd=5.0):
        super().__init__(model, kp=1e-9, kd=kd)


@pytest.fixture()
def damped():
    spec = register(
        ControllerSpec("damped", _Damped, "velocity damping", (GainSpec("kd", "Kd", "", 5.0),))
    )
    yield spec
    del registry_module._REGISTRY["damped"]


def test_a_registered_controller_is_built_and_simulated_by_name(damped):
    assert "damped" in CONTROLLERS and controller_spec("damped") is damped
    with pytest.raises(ValueError, match="registered already"):
        register(damped)
    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    controller = controller_spec("damped").build(model, {"kd": 7.0})
    np.testing.assert_array_equal(controller.kd, np.full(3, 7.0))
    result = tp.simulate(model, controller, tp.Constant(0.0), 0.05, q0=0.1)
    assert result.metadata["controller"]["name"] == "damped"


def test_a_spec_whose_arm_gains_are_not_its_gains_is_refused():
    with pytest.raises(ValueError, match="not its gains"):
        ControllerSpec("x", ComputedTorque, "", (GainSpec("kp", "", "", 1.0),), arm_gains={"z": 1})
