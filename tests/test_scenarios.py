"""The paper scenario, its sensitivity and comparison tables, and the finite-time theory."""

from __future__ import annotations

import numpy as np
import pytest

from tsmc_pin import PAPER_URDF, PinocchioModel
from tsmc_pin.controllers import TSMC
from tsmc_pin.errors import InvalidGainError, ParameterError
from tsmc_pin.experiments import paper as scenarios
from tsmc_pin.experiments import theory
from tsmc_pin.references import PAPER_REFERENCE
from tsmc_pin.simulation import simulate


def test_assumptions_state_every_choice():
    scenario = scenarios.paper_scenario()
    a = scenario.assumptions()
    assert a["q0"] == [0.0, 0.0, 0.0] and a["v0"] == [0.0, 0.0, 0.0]
    assert a["duration"] == 10.0 and a["dt"] == 1e-3
    assert a["mass_scale"] == [1.1, 1.1, 1.1] and a["inertia_scaled"] is False
    assert a["noise"] == 1e-4 and a["integrator"] == "rk4"
    assert a["gains"] == {"beta": 3.0, "gamma": 1.5, "k1": 35.0, "k2": 35.0, "rho": 0.9}
    plant = scenario.plant()
    np.testing.assert_allclose(plant.masses, [0.55, 1.1, 0.22])


def test_run_carries_assumptions_and_both_controller_models_agree():
    closed = scenarios.paper_scenario(duration=1.0).run()
    pinocchio = scenarios.paper_scenario("pinocchio", duration=1.0).run()
    assert closed.metadata["assumptions"]["controller_model"] == "closed-form"
    assert closed.metadata["paper_iae"] == list(scenarios.PAPER_IAE)
    np.testing.assert_allclose(closed.iae(), pinocchio.iae(), rtol=1e-9)
    # The plant is heavier than the model: the scenario is not the nominal run.
    nominal = scenarios.paper_scenario(duration=1.0, mass_scale=1.0).run()
    assert np.all(np.abs(closed.iae() - nominal.iae()) > 1e-4)


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"model": "matlab"}, "model"),
        ({"law": "typo"}, "law"),
        ({"controller": "pid"}, "controller"),
        ({"integrator": "ode45"}, "integrator"),
        ({"control": "analog"}, "control"),
        ({"plant_model": "simulink"}, "plant_model"),
        ({"duration": 0.0}, "duration"),
        ({"dt": 0.0}, "dt"),
        ({"mass_scale": [1.1, 0.0, 1.0]}, "mass_scale"),
        ({"noise": -1.0}, "noise"),
        ({"q0": [0.0, 0.0]}, "q0"),
        ({"gains": {"kp": 1.0}}, "gains 'kp'"),
    ],
)
def test_bad_scenarios_are_refused(changes, name):
    with pytest.raises(ParameterError) as info:
        scenarios.paper_scenario(**changes)
    assert info.value.name == name


def test_bad_gain_values_are_refused_when_the_controller_is_built():
    with pytest.raises(InvalidGainError, match="rho"):
        scenarios.paper_scenario(gains={"rho": 1.5}).build_controller()


def test_iae_ratio():
    assert scenarios.iae_ratio(scenarios.PAPER_IAE) == [1.0, 1.0, 1.0]
    assert scenarios.iae_ratio([0.11006, 0.0, 0.0])[0] == pytest.approx(2.0)


def test_sensitivity_rows_and_the_effect_of_starting_on_the_reference():
    base = scenarios.paper_scenario(duration=1.0)
    rows = scenarios.sensitivity(
        base,
        variants=[
            ("baseline", "base", {}),
            ("mass error", "nominal, on the reference", {"mass_scale": 1.0, "q0": 0.2, "v0": 4.0}),
        ],
    )
    assert [r["label"] for r in rows] == ["base", "nominal, on the reference"]
    assert rows[0]["ratio"] == pytest.approx(scenarios.iae_ratio(rows[0]["iae"]))
    assert max(rows[1]["iae"]) < 0.05 * min(rows[0]["iae"])


def test_comparison_has_three_controllers_and_the_switching_law_chatters():
    rows = scenarios.comparison(scenarios.paper_scenario(duration=1.0))
    by_name = {r["controller"]: r for r in rows}
    assert set(by_name) == {"tsmc", "tsmc-discontinuous", "ctc"}
    switching = by_name["tsmc-discontinuous"]["chattering_second_half"]
    assert min(switching) > 10 * max(by_name["tsmc"]["chattering_second_half"])
    assert all(r["settling_tolerance"] == 0.05 for r in rows)


def test_fit_initial_position_matches_table_ii_mean():
    base = scenarios.paper_scenario(duration=3.0, mass_scale=1.0)
    fit = scenarios.fit_initial_position(base, iterations=12)
    assert 0.0 < fit["q0"] < 0.2
    assert np.mean(fit["iae"]) == pytest.approx(np.mean(scenarios.PAPER_IAE), abs=2e-3)
    none = scenarios.fit_initial_position(base, low=0.19, high=0.2, iterations=2)
    assert none["q0"] is None


# Theory: reaching law and finite-time bounds.


@pytest.fixture(scope="module")
def arm():
    return PinocchioModel.from_urdf(PAPER_URDF)


@pytest.mark.parametrize(("law", "passes"), [("derived", True), ("printed", False)])
def test_closed_loop_sdot_follows_the_reaching_law_of_17_only_for_the_derived_law(arm, law, passes):
    controller = TSMC(arm, law=law)
    r = simulate(arm, controller, PAPER_REFERENCE, 1.0, q0=0.0, v0=0.0)
    check = theory.reaching_law_check(r, controller, arm)
    if passes:
        assert check["relative_exact"] < 1e-12
    else:
        assert check["max_residual_exact"] == pytest.approx(8.0, rel=1e-6)  # 2|ė(0)| = 2 * 4


def test_reaching_and_sliding_times_match_eq_6_as_dt_shrinks(arm):
    controller = TSMC(arm)
    errors = []
    for dt in (1e-3, 2e-4):
        r = simulate(arm, controller, PAPER_REFERENCE, 3.0, dt=dt, q0=0.0, v0=0.0)
        rows = theory.finite_time_report(r, controller, eps_s=1e-2, eps_e=1e-2)
        theta = [abs(x["theta_reach_measured"] / x["theta_reach_predicted"] - 1) for x in rows]
        slide = [abs(x["t_slide_measured"] / x["t_slide_predicted"] - 1) for x in rows]
        errors.append((max(theta), max(slide)))
        assert all(x["theta_reach_measured"] <= x["theta_reach_bound"] for x in rows)
    assert errors[1][0] < 0.05 and errors[1][1] < 0.01
    assert errors[1][0] < errors[0][0]


def _integrate_time(rate, x0, dt=1e-6):
    x, t = x0, 0.0
    while x > 0:
        x += dt * rate(x)
        t += dt
    return t


def test_eq_6_times_agree_with_integrating_the_odes():
    fast = theory.fast_tsm_time(0.5, 35.0, 35.0, 0.9)
    numeric = _integrate_time(lambda x: -35.0 * x - 35.0 * x**0.9, 0.5)
    assert float(fast) == pytest.approx(numeric, rel=1e-3)
    slow = theory.tsm_time(0.2, 3.0 ** (-1 / 1.5), 1 / 1.5)
    numeric = _integrate_time(lambda x: -(3.0 ** (-1 / 1.5)) * x ** (1 / 1.5), 0.2, dt=1e-5)
    assert float(slow) == pytest.approx(numeric, rel=1e-3)


def test_eq_8_with_v_half_s_squared_equals_eq_6():
    s0, k1, k2, rho = 24.2, 35.0, 35.0, 0.9
    bound = theory.lyapunov_time_bound(
        0.5 * s0**2, 2 * k1, 2 ** ((1 + rho) / 2) * k2, (1 + rho) / 2
    )
    assert bound == pytest.approx(float(theory.fast_tsm_time(s0, k1, k2, rho)), rel=1e-12)


def test_printed_plant_model_variant_uses_the_printed_closed_form_on_both_sides():
    scenario = scenarios.paper_scenario(plant_model="printed", duration=0.2)
    assert scenario.plant().variant == "printed"
    assert scenario.controller_model().variant == "printed"
    np.testing.assert_allclose(scenario.plant().masses, [0.55, 1.1, 0.22])
    assert scenario.assumptions()["controller_model"] == "printed"
    assert scenario.run().complete


@pytest.mark.parametrize("law", ["derived", "printed"])
def test_finite_differences_of_s_follow_the_reaching_law_only_for_the_derived_law(arm, law):
    controller = TSMC(arm, law=law)
    x0, v0 = theory.surface_start(3.0, 1.5, -0.5, *(np.full(3, c) for c in (0.2, 4.0)))
    r = simulate(arm, controller, PAPER_REFERENCE, 1.0, q0=x0, v0=v0)
    np.testing.assert_allclose(r.s[0], 0.0, atol=1e-12)
    check = theory.reaching_law_check(r, controller, arm)
    two_e_dot = float(np.sqrt(np.mean((2 * np.minimum(r.e_dot, 0.0)) ** 2)))
    if law == "derived":
        assert check["rms_residual_fd"] < 0.1 * two_e_dot
    else:
        assert check["rms_residual_fd"] == pytest.approx(two_e_dot, rel=0.05)
