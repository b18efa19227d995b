"""The replication record: the mass error as a matched disturbance and its finite-gain equilibrium.

See the module docstring of :mod:`tsmc_pin.experiments.theory` and docs/replication.md ("Why an
error persists", "Why the joints differ").
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from tsmc_pin import PAPER_URDF, PinocchioModel
from tsmc_pin.controllers import TSMC, DiscontinuousTSMC
from tsmc_pin.errors import ParameterError
from tsmc_pin.experiments import paper as scenarios
from tsmc_pin.experiments import theory
from tsmc_pin.references import PAPER_REFERENCE, Sinusoid
from tsmc_pin.simulation import simulate
from tsmc_pin.testing import arms


@pytest.fixture(scope="module")
def arm() -> PinocchioModel:
    return PinocchioModel.from_urdf(PAPER_URDF)


@pytest.fixture(scope="module")
def baseline():
    """The paper's baseline run (seeded noise) and its equilibrium analysis after 3 s."""
    scenario = scenarios.paper_scenario()
    result = scenario.run()
    controller = scenario.build_controller()
    return result, theory.disturbance_equilibrium(result, scenario.plant(), controller, 3.0)


# r⁻¹ of the reaching laws.


def test_reaching_equilibrium_inverts_the_continuous_law(arm):
    rng = np.random.default_rng(3)
    controller = TSMC(arm, k1=[35.0, 2.0, 0.5], k2=[35.0, 80.0, 1.0], rho=[0.9, 0.5, 0.2])
    d = rng.standard_normal((500, 3)) * np.logspace(-6, 3, 500)[:, None]
    d[0] = 0.0
    s = controller.reaching_equilibrium(d)
    np.testing.assert_allclose(controller._reach(s), d, rtol=1e-12, atol=0.0)
    assert np.all(np.sign(s) == np.sign(d))
    # An example by hand: 35 s + 35 s^0.9 = 35 (1 + 1) at s = 1.
    assert float(TSMC(arm).reaching_equilibrium(np.array([70.0, 70.0, 70.0]))[0]) == 1.0


def test_reaching_equilibrium_of_the_switching_law_is_zero_inside_k_and_none_outside(arm):
    controller = DiscontinuousTSMC(arm, k=35.0)
    s = controller.reaching_equilibrium(np.array([[34.9, -20.0, 0.0], [35.0, -40.0, 1e3]]))
    np.testing.assert_array_equal(s[0], 0.0)
    assert np.all(np.isnan(s[1]))


def test_switching_law_follows_the_weighted_law_not_eq_13(arm):
    """(14) gives ṡ = −βγ|ė|^(γ−1) k sign(s), not (13) ṡ = −k sign(s) (docs/errata.md)."""
    controller = DiscontinuousTSMC(arm, k=35.0)
    result = simulate(arm, controller, PAPER_REFERENCE, 1.0, q0=0.0, v0=0.0)
    check = theory.reaching_law_check(result, controller, arm)
    assert check["relative_exact"] < 1e-13
    # Largest at t = 0, where |ė| = 4 rad/s: k (βγ |ė|^(γ−1) − 1) = 35 (4.5 · 2 − 1) = 280.
    assert check["max_residual_unweighted"] == pytest.approx(280.0, rel=1e-9)


def test_verify_lists_the_eq_13_erratum(paper_pinocchio):
    from tsmc_pin.experiments.verification import derivation_errata

    rng = np.random.default_rng(0)
    q, v = rng.uniform(-np.pi, np.pi, (4, 3)), rng.uniform(-5, 5, (4, 3))
    rows = {e.equation: e for e in derivation_errata(paper_pinocchio, q, v)}
    assert "k sign(s)" in rows["(13) vs (14)"].corrected
    assert rows["(13) vs (14)"].found == "derivation"


# d: the plant's acceleration minus the model's.


def _check_disturbance_identity(result, plant, model):
    """d = −M̂⁻¹[(M − M̂) q̈ + (h − ĥ)] at every sample (module docstring of theory)."""
    d = theory.matched_disturbance(result, plant, model)
    worst = 0.0
    for k in range(0, len(d), 7):
        q, v, tau = result.q[k], result.v[k], result.tau[k]
        a = plant.forward_dynamics(q, v, tau)
        mismatch = plant.inverse_dynamics(q, v, a) - model.inverse_dynamics(q, v, a)
        other = -np.linalg.solve(model.mass_matrix(q), mismatch)
        worst = max(worst, float(np.max(np.abs(d[k] - other))) / (1.0 + np.max(np.abs(d[k]))))
    return d, worst


def test_matched_disturbance_is_the_model_error_through_the_inverse_mass_matrix(arm):
    scenario = scenarios.paper_scenario(duration=1.0)
    result = scenario.run()
    d, worst = _check_disturbance_identity(result, scenario.plant(), scenario.controller_model())
    assert d.shape == (len(result.t) - 1, 3)
    assert worst < 1e-10
    assert np.max(np.abs(d)) > 1.0  # a +10 % mass error is not negligible
    nominal = scenario.replace(mass_scale=1.0).run()
    d0 = theory.matched_disturbance(nominal, arm, arm)
    np.testing.assert_array_equal(d0, 0.0)


def test_disturbance_law_holds_exactly_on_a_general_arm():
    """ṡ = −βγ|ė|^(γ−1)(r(s) − d) to rounding, noise-free, 4-DOF spatial chain, masses ×1.2."""
    model = PinocchioModel(pin.buildModelFromXML(arms.serial_chain_urdf(4)))
    plant = model.with_mass_scale([1.2, 0.8, 1.3, 1.1])
    reference = Sinusoid(offset=0.1, amplitude=0.5, omega=1.5)
    controller = TSMC(model, k1=5.0, k2=5.0)
    result = simulate(plant, controller, reference, 1.5, q0=np.zeros(4), v0=np.zeros(4))
    _, worst = _check_disturbance_identity(result, plant, model)
    assert worst < 1e-9
    eq = theory.disturbance_equilibrium(result, plant, controller, start=0.5)
    scale = np.max(np.abs(eq.weight * controller._reach(eq.s)))
    assert np.max(np.abs(eq.law_residual)) < 1e-9 * scale
    assert np.max(np.abs(eq.d)) > 0.1


def test_the_printed_law_breaks_the_disturbance_law(arm):
    """The identity needs sig(ė): the printed |ė| leaves 2ė where ė < 0 (docs/errata.md)."""
    plant = arm.with_mass_scale(1.1)
    controller = TSMC(arm, law="printed")
    result = simulate(plant, controller, PAPER_REFERENCE, 1.0, q0=0.0, v0=0.0)
    eq = theory.disturbance_equilibrium(result, plant, controller, start=0.5)
    negative = eq.law_residual[result.e_dot[:-1] < -1e-3]
    expected = 2 * result.e_dot[:-1][result.e_dot[:-1] < -1e-3]
    np.testing.assert_allclose(negative, expected, rtol=1e-6)


# The baseline: s settles at r⁻¹(d), and e is the error of the shifted surface.


def test_baseline_disturbance_is_what_the_docs_say(baseline):
    _, eq = baseline
    rows = eq.summary()
    np.testing.assert_allclose(
        [r["max_abs_d"] for r in rows], [4.254, 5.518, 1.547], rtol=2e-3
    )  # docs/replication.md: up to 4.3, 5.5 and 1.5 rad/s²
    # The persistent error: 0.015 to 0.031 rad after the transient.
    np.testing.assert_allclose([r["max_abs_e"] for r in rows], [0.0285, 0.0306, 0.0150], rtol=2e-2)


def test_baseline_sliding_variable_settles_at_the_equilibrium_not_at_zero(baseline):
    """s tracks r⁻¹(d); if the weight were the cause (s → 0) the gap would be RMS(s) itself.

    The bound: σ = s − s* obeys σ̇ = −w (r(s) − r(s*)) − ṡ*, with |r(s) − r(s*)| ≥ k1 |σ|
    (r' ≥ k1), so σ is at most a first-order lag of ṡ* with rate k1 w; at the run's mean
    weight its RMS is about RMS(ṡ*) / (k1 mean(w)). The gap must be below that estimate (the
    true slope r' ≈ 80 > k1 = 35 makes it conservative) and far below RMS(s).
    """
    _, eq = baseline
    window = eq.t >= eq.start
    s_star = eq.s_equilibrium[window]
    s_star_dot = np.gradient(s_star, eq.t[window], axis=0)
    rms = lambda x: np.sqrt(np.mean(x**2, axis=0))  # noqa: E731
    lag = rms(s_star_dot) / (35.0 * np.mean(eq.weight[window], axis=0)) / rms(s_star)
    for row, bound in zip(eq.summary(), lag):
        assert row["relative_gap"] < bound < 0.5
        assert row["rms_gap"] < 0.2 * row["rms_s"]
        assert row["correlation"] > 0.98
        # The shifted surface e + β sig(ė)^γ = r⁻¹(d) alone gives the run's error.
        assert row["relative_e_gap"] < 0.1
        assert row["max_abs_e_equilibrium"] == pytest.approx(row["max_abs_e"], rel=0.05)


def test_switching_law_has_its_equilibrium_at_zero_and_no_persistent_error(baseline):
    """With k = 35 > max |d|, r⁻¹(d) = 0: the switching law (14) slides on s = 0."""
    scenario = scenarios.paper_scenario(controller="tsmc-discontinuous")
    result = scenario.run()
    eq = theory.disturbance_equilibrium(result, scenario.plant(), scenario.build_controller(), 3.0)
    np.testing.assert_array_equal(eq.s_equilibrium[eq.t >= 3.0], 0.0)
    rows = eq.summary()
    assert max(r["max_abs_d"] for r in rows) < 35.0
    assert all(np.isnan(r["correlation"]) and np.isnan(r["relative_gap"]) for r in rows)
    # Over the last second: 30 times below the continuous law's error (README, evidence (c)).
    last = max(r["max_abs_e"] for r in eq.summary(start=9.0))
    continuous = max(r["max_abs_e"] for r in baseline[1].summary(start=9.0))
    assert 30 * last < continuous


def test_disturbance_equilibrium_refuses_bad_input(arm):
    result = simulate(arm, TSMC(arm), PAPER_REFERENCE, 0.01, q0=0.0, v0=0.0)
    controller = TSMC(arm)
    with pytest.raises(ParameterError) as info:
        theory.disturbance_equilibrium(result, arm, controller, start=1.0)
    assert info.value.name == "start"
    two = PinocchioModel(pin.buildModelFromXML(arms.planar_2dof_urdf()))
    with pytest.raises(ParameterError) as info:
        theory.matched_disturbance(result, two, arm)
    assert info.value.name == "plant"
    eq = theory.disturbance_equilibrium(result, arm, controller, start=0.0)
    with pytest.raises(ParameterError) as info:
        eq.summary(start=5.0)
    assert info.value.name == "start"


# The spread of the three IAE values.


def test_iae_spread():
    assert scenarios.iae_spread(scenarios.PAPER_IAE) == pytest.approx(0.0019978, rel=1e-4)
    assert scenarios.iae_spread([1.0, 1.0, 1.0]) == 0.0
    assert scenarios.iae_spread([0.9, 1.0, 1.1]) == pytest.approx(0.2)


@pytest.mark.parametrize(
    ("control", "passes"), [("zoh", False), ("continuous", True)], ids=["held", "per-stage"]
)
def test_only_per_stage_control_on_the_nominal_plant_reaches_table_ii_spread(control, passes):
    """10 s: held torque couples the joints (0.52 %), the law per stage does not (0.007 %)."""
    nominal = scenarios.paper_scenario(mass_scale=1.0, control=control)
    spread = scenarios.iae_spread(nominal.run().iae())
    heavy = scenarios.iae_spread(nominal.replace(mass_scale=(0.9, 1.1, 1.1)).run().iae())
    table_ii = scenarios.iae_spread(scenarios.PAPER_IAE)
    assert heavy > 0.05  # a ±10 % mass error spreads the joints with either control
    if passes:
        assert spread < 0.1 * table_ii
    else:
        assert spread > 2 * table_ii
