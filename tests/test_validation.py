"""Bad parameters are refused with their name and the allowed range, through the public API.

The helpers of tsmc_pin._validation first, then every public entry point that takes numbers:
controllers (gains), the simulator (times, initial state, noise, seed, limits), mass scales,
references. tests/test_simulation.py covers more of the simulator's own arguments.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin._validation import (
    as_finite,
    as_int,
    as_positive,
    as_seed,
    as_vector,
    check_range,
)
from tsmc_pin.controllers import TSMC, ComputedTorque, Controller, DiscontinuousTSMC
from tsmc_pin.references import PAPER_REFERENCE, Constant, Sinusoid
from tsmc_pin.simulation import simulate

NAN, INF = float("nan"), float("inf")


@pytest.fixture(scope="module")
def arm() -> tp.PinocchioModel:
    return tp.PinocchioModel.from_urdf(tp.PAPER_URDF)


# The helpers.


def test_as_vector() -> None:
    np.testing.assert_array_equal(as_vector("q0", [1, 2, 3], 3), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(as_vector("q0", 0.5, 3, broadcast=True), [0.5] * 3)
    with pytest.raises(tp.ParameterError, match=r"q0 = \[1 2\] .* 3 numbers \(got shape"):
        as_vector("q0", [1, 2], 3)
    with pytest.raises(tp.ParameterError, match="expected 3 numbers"):
        as_vector("q0", 0.5, 3)  # a scalar needs broadcast
    with pytest.raises(tp.ParameterError, match="finite numbers"):
        as_vector("q0", [1, NAN, 3], 3)
    with pytest.raises(tp.ParameterError, match="a vector of 3 numbers"):
        as_vector("q0", "abc", 3)
    with pytest.raises(tp.ParameterError, match=r"got shape \(3, 1\)"):
        as_vector("q0", np.zeros((3, 1)), 3)


def test_as_finite_and_as_positive() -> None:
    assert as_finite("t", np.float32(2.5)) == 2.5
    for bad in (NAN, INF, -INF, None, "x", "2.5", True, np.bool_(False), 1j, [1.0]):
        with pytest.raises(tp.ParameterError, match=r"^t = .*a finite number"):
            as_finite("t", bad)
    assert as_positive("dt", 1e-3, unit="s") == 1e-3
    for bad in (0.0, -1.0, NAN, INF, "x"):
        with pytest.raises(tp.ParameterError, match=r"expected a finite number > 0 s$"):
            as_positive("dt", bad, unit="s")


def test_as_int_and_as_seed() -> None:
    assert as_int("samples", np.int64(5), low=1) == 5
    for bad in (0, -3, 2.0, True, "5", None):
        with pytest.raises(tp.ParameterError, match="an integer >= 1"):
            as_int("samples", bad, low=1)
    assert as_seed("seed", None) is None and as_seed("seed", 7) == 7
    for bad in (-1, 1.5, "abc", False):
        with pytest.raises(tp.ParameterError, match="None or an integer >= 0"):
            as_seed("seed", bad)


@pytest.mark.parametrize(
    ("kwargs", "value", "allowed"),
    [
        ({"low": 0.0}, 0.0, "> 0"),
        ({"low": 0.0, "low_inclusive": True}, -1e-9, ">= 0"),
        ({"low": 1.0, "high": 2.0}, 2.0, "(1, 2)"),
        ({"low": 1.0, "high": 2.0, "high_inclusive": True}, 2.5, "(1, 2]"),
        ({"high": 5.0, "high_inclusive": True}, 6.0, "<= 5"),
        ({"low": 0.0}, [1.0, -1.0, 1.0], "> 0"),
        ({"low": 0.0}, NAN, "> 0, finite numbers"),
    ],
)
def test_check_range_names_the_interval(kwargs: dict, value: object, allowed: str) -> None:
    with pytest.raises(tp.ParameterError) as err:
        check_range("k", value, 3, **kwargs)
    assert err.value.name == "k" and err.value.allowed == allowed
    assert not isinstance(err.value, tp.InvalidGainError)
    with pytest.raises(tp.InvalidGainError):
        check_range("k", value, 3, gain=True, **kwargs)


def test_check_range_accepts_the_edges_it_includes() -> None:
    np.testing.assert_array_equal(check_range("n", 0.0, 2, low=0.0, low_inclusive=True), [0, 0])
    np.testing.assert_array_equal(
        check_range("g", [1.5, 2.0], 2, low=1.0, high=2.0, high_inclusive=True), [1.5, 2.0]
    )


# Gains of the controllers: name and allowed range in the error.


@pytest.mark.parametrize(
    ("make", "name", "allowed"),
    [
        (lambda m: TSMC(m, beta=0.0), "beta", "> 0"),
        (lambda m: TSMC(m, beta=-3.0), "beta", "> 0"),
        (lambda m: TSMC(m, gamma=1.0), "gamma", "(1, 2)"),
        (lambda m: TSMC(m, gamma=2.0), "gamma", "(1, 2)"),
        (lambda m: TSMC(m, gamma=[1.5, 1.5, 2.5]), "gamma", "(1, 2)"),
        (lambda m: TSMC(m, gamma=NAN), "gamma", "(1, 2), finite numbers"),
        (lambda m: TSMC(m, k1=0.0), "k1", "> 0"),
        (lambda m: TSMC(m, k1=INF), "k1", "> 0, finite numbers"),
        (lambda m: TSMC(m, k2=-1.0), "k2", "> 0"),
        (lambda m: TSMC(m, k2=[1.0, 2.0]), "k2", "> 0, a scalar or 3 numbers (got shape (2,))"),
        (lambda m: TSMC(m, rho=0.0), "rho", "(0, 1)"),
        (lambda m: TSMC(m, rho=1.0), "rho", "(0, 1)"),
        (lambda m: DiscontinuousTSMC(m, k=0.0), "k", "> 0"),
        (lambda m: DiscontinuousTSMC(m, gamma=0.5), "gamma", "(1, 2)"),
        (lambda m: ComputedTorque(m, kp=-1.0), "kp", "> 0"),
        (lambda m: ComputedTorque(m, kd=NAN), "kd", "> 0, finite numbers"),
    ],
)
def test_gains_outside_their_range_are_refused(
    arm: tp.PinocchioModel, make: object, name: str, allowed: str
) -> None:
    with pytest.raises(tp.InvalidGainError) as err:
        make(arm)  # type: ignore[operator]
    assert (err.value.name, err.value.allowed) == (name, allowed)
    assert str(err.value).startswith(f"{name} = ")


def test_unknown_law_is_refused(arm: tp.PinocchioModel) -> None:
    with pytest.raises(tp.ParameterError, match=r"law = 'typo'.*'derived' or 'printed'"):
        TSMC(arm, law="typo")  # type: ignore[arg-type]


# The simulator.


@pytest.mark.parametrize(
    ("kwargs", "name", "allowed"),
    [
        ({"duration": 0.0}, "duration", "> 0 s"),
        ({"duration": -2.0}, "duration", "> 0 s"),
        ({"duration": NAN}, "duration", "a finite number"),
        ({"dt": 0.0}, "dt", "> 0 s"),
        ({"dt": -1e-3}, "dt", "> 0 s"),
        ({"dt": 0.5}, "dt", "<= duration (0.1 s)"),
        ({"dt": INF}, "dt", "a finite number"),
        ({"q0": [0.0, 0.0]}, "q0", "a scalar or 3 numbers (got shape (2,))"),
        ({"q0": [0.0, INF, 0.0]}, "q0", "finite numbers"),
        ({"v0": NAN}, "v0", "finite numbers"),
        ({"noise": [1e-3, 1e-3]}, "noise", "[0, 1], a scalar or 3 numbers (got shape (2,))"),
        ({"noise": INF}, "noise", "[0, 1], finite numbers"),
        ({"noise": -1e-3}, "noise", "[0, 1]"),
        ({"noise": 1e-3, "seed": -1}, "seed", "None or an integer >= 0"),
        ({"noise": 1e-3, "seed": "abc"}, "seed", "None or an integer >= 0"),
        ({"torque_limits": NAN}, "torque_limits", "> 0, finite numbers"),
        ({"torque_limits": [10.0, -1.0, 10.0]}, "torque_limits", "> 0"),
        ({"disturbance": lambda t: NAN if t > 0.05 else 0.0}, "disturbance", "finite torques"),
    ],
)
def test_simulate_refuses_bad_numbers(
    arm: tp.PinocchioModel, kwargs: dict, name: str, allowed: str
) -> None:
    args = {"duration": 0.1, **kwargs}
    with pytest.raises(tp.ParameterError) as err:
        simulate(arm, ComputedTorque(arm), PAPER_REFERENCE, **args)
    assert (err.value.name, err.value.allowed) == (name, allowed)


def test_mass_scales_are_checked(arm: tp.PinocchioModel) -> None:
    for bad, allowed in [
        (0.0, "factors > 0"),
        (-1.0, "factors > 0"),
        (NAN, "finite numbers"),
        (INF, "finite numbers"),
        ([1.0, 2.0], "a scalar or 3 numbers (got shape (2,))"),
    ]:
        with pytest.raises(tp.ParameterError) as err:
            arm.with_mass_scale(bad)
        assert (err.value.name, err.value.allowed) == ("mass_scale", allowed)


def test_references_refuse_non_finite_numbers_and_mismatched_sizes(
    arm: tp.PinocchioModel,
) -> None:
    with pytest.raises(tp.ParameterError, match="amplitude = inf"):
        Sinusoid(0.0, INF)
    with pytest.raises(tp.ParameterError, match="Sinusoid sizes"):
        Sinusoid([0.0, 0.0], [1.0, 1.0, 1.0])
    with pytest.raises(tp.ParameterError, match="position = nan"):
        Constant(NAN)
    with pytest.raises(tp.ParameterError, match="of size 3"):
        simulate(arm, ComputedTorque(arm), Sinusoid([0.1, 0.2]), 0.1)


def test_locked_joint_positions_are_checked() -> None:
    with pytest.raises(tp.ParameterError, match="locked joint joint1 = nan"):
        tp.PinocchioModel.from_urdf(tp.PAPER_URDF, locked_joints={"joint1": NAN})


# Divergence: the run stops, says when and where, and keeps what it computed.


class _Kick(Controller):
    """Zero torque, then a constant torque on one joint from a given step on."""

    name = "kick"

    def __init__(self, model: tp.DynamicsModel, after: int, joint: int, value: float) -> None:
        super().__init__(model)
        self.calls, self.after, self.joint, self.value = 0, after, joint, value

    def _torque(self, q, v, q_ref, v_ref, a_ref):  # type: ignore[no-untyped-def]
        self.calls += 1
        tau = np.zeros(self.model.nv)
        if self.calls > self.after:
            tau[self.joint] = self.value
        return tau


@pytest.mark.parametrize(("value", "reason"), [(NAN, "not finite"), (1e13, "exceeds")])
def test_divergence_names_time_and_joint_and_keeps_the_partial_result(
    arm: tp.PinocchioModel, value: float, reason: str
) -> None:
    with pytest.raises(tp.SimulationDiverged) as err:
        simulate(arm, _Kick(arm, after=250, joint=2, value=value), Constant(0.0), 2.0)
    diverged = err.value
    assert reason in diverged.reason
    assert 0.25 <= diverged.t < 0.5
    v_bad = diverged.state[1]
    if reason == "exceeds":  # the joint named is the fastest one of the reported state
        assert diverged.joint == arm.joint_names[int(np.argmax(np.abs(v_bad)))]
    else:  # NaN spreads to every joint through M^-1 in one step: the first one is named
        assert np.all(np.isnan(v_bad))
        assert diverged.joint == "joint1"
    assert f"t = {diverged.t:.6g} s" in str(diverged)
    partial = diverged.result
    assert len(partial.t) == round(diverged.t / 1e-3)
    assert np.all(np.isfinite(partial.q)) and np.all(np.isfinite(partial.v))
    assert partial.t[-1] < diverged.t


def test_divergence_partial_result_can_be_saved(arm: tp.PinocchioModel, tmp_path: Path) -> None:
    with pytest.raises(tp.SimulationDiverged) as err:
        simulate(arm, _Kick(arm, after=100, joint=0, value=NAN), Constant(0.0), 1.0)
    written = err.value.result.save(tmp_path / "partial.npz")
    with np.load(written) as saved:
        assert saved["t"].shape == (round(err.value.t / 1e-3),)
        assert np.all(np.isfinite(saved["q"]))
