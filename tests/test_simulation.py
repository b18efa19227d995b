"""The simulator: accuracy, noise, disturbance, limits, divergence and bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from tsmc_pin import PAPER_URDF, PaperModel, PinocchioModel
from tsmc_pin.controllers import TSMC, ComputedTorque, Controller
from tsmc_pin.errors import ModelError, ParameterError, SimulationDiverged
from tsmc_pin.references import PAPER_REFERENCE, Constant, Sinusoid
from tsmc_pin.simulation import simulate


@pytest.fixture(scope="module")
def arm():
    return PinocchioModel.from_urdf(PAPER_URDF)


class Passive(Controller):
    """Applies a fixed torque (zero by default)."""

    name = "passive"

    def __init__(self, model, torque=None):
        super().__init__(model)
        self.value = np.zeros(model.nv) if torque is None else np.asarray(torque, float)

    def _torque(self, q, v, q_ref, v_ref, a_ref):
        return self.value.copy()


class Exploding(Controller):
    """A torque that turns NaN (or huge) after a given time index."""

    name = "exploding"

    def __init__(self, model, after, value):
        super().__init__(model)
        self.calls, self.after, self.value = 0, after, value

    def _torque(self, q, v, q_ref, v_ref, a_ref):
        self.calls += 1
        return np.full(self.model.nv, self.value if self.calls > self.after else 0.0)


def _energy(model, q, v):
    pin.computeKineticEnergy(model.model, model.data, q, v)
    pin.computePotentialEnergy(model.model, model.data, q)
    return model.data.kinetic_energy + model.data.potential_energy


def test_rk4_conserves_energy_of_the_free_arm_with_fourth_order_error(arm):
    errors = []
    for dt in (4e-3, 2e-3):
        r = simulate(arm, Passive(arm), Constant(0.0), 1.0, dt=dt, q0=[0.3, -0.5, 0.8], v0=0.5)
        energy = np.array([_energy(arm, q, v) for q, v in zip(r.q, r.v)])
        errors.append(np.max(np.abs(energy - energy[0])))
    assert errors[1] < 1e-6
    assert 10.0 < errors[0] / errors[1] < 40.0  # 2^4 = 16 for a fourth-order method


def test_euler_is_first_order_and_close_to_rk4(arm):
    ref = simulate(arm, Passive(arm), Constant(0.0), 0.5, dt=1e-4, q0=[0.3, -0.5, 0.8])
    ends = []
    for dt in (1e-3, 5e-4):
        r = simulate(
            arm, Passive(arm), Constant(0.0), 0.5, dt=dt, q0=[0.3, -0.5, 0.8], integrator="euler"
        )
        ends.append(np.max(np.abs(r.q[-1] - ref.q[-1])))
    assert ends[1] < 1e-2
    assert 1.5 < ends[0] / ends[1] < 2.5


def test_nominal_computed_torque_tracks_with_a_first_order_zoh_error(arm):
    # Exact in continuous time; holding the torque over each step leaves an O(dt) error.
    r = simulate(arm, ComputedTorque(arm), PAPER_REFERENCE, 2.0)
    half = simulate(arm, ComputedTorque(arm), PAPER_REFERENCE, 2.0, dt=5e-4)
    assert np.max(np.abs(r.e)) < 2e-3
    assert 1.8 < np.max(np.abs(r.e)) / np.max(np.abs(half.e)) < 2.2
    assert r.s is None and r.complete
    assert r.t[-1] == pytest.approx(2.0) and len(r.t) == 2001
    np.testing.assert_allclose(r.x, r.q, atol=0)
    np.testing.assert_allclose(r.x_ref[:, 0], 0.2 + 2 * np.sin(2 * r.t), atol=1e-14)


def test_noise_is_seeded_bounded_and_changes_the_run(arm):
    controller = ComputedTorque(arm)
    a = simulate(arm, controller, PAPER_REFERENCE, 0.5, noise=1e-4, seed=1)
    b = simulate(arm, controller, PAPER_REFERENCE, 0.5, noise=1e-4, seed=1)
    c = simulate(arm, controller, PAPER_REFERENCE, 0.5, noise=1e-4, seed=2)
    np.testing.assert_array_equal(a.q, b.q)
    assert np.max(np.abs(a.q - c.q)) > 0
    assert 0 < np.max(np.abs(a.e)) < 1e-3
    assert a.metadata["noise"] == [1e-4] * 3 and a.metadata["seed"] == 1


def test_disturbance_enters_the_plant_like_a_torque(arm):
    d = np.array([0.5, -0.2, 0.1])
    with_d = simulate(arm, Passive(arm), Constant(0.0), 0.3, q0=0.1, disturbance=lambda t: d)
    as_tau = simulate(arm, Passive(arm, d), Constant(0.0), 0.3, q0=0.1)
    np.testing.assert_allclose(with_d.q, as_tau.q, atol=1e-13)
    assert with_d.metadata["disturbance"] is True
    np.testing.assert_array_equal(with_d.tau, 0.0)  # tau is the controller's output only


def test_time_varying_disturbance_is_sampled_at_rk4_stages(arm):
    base = simulate(
        arm,
        Passive(arm),
        Constant(0.0),
        0.2,
        dt=1e-3,
        q0=0.1,
        disturbance=lambda t: np.full(3, np.sin(20 * t)),
    )
    fine = simulate(
        arm,
        Passive(arm),
        Constant(0.0),
        0.2,
        dt=1e-4,
        q0=0.1,
        disturbance=lambda t: np.full(3, np.sin(20 * t)),
    )
    assert np.max(np.abs(base.q[-1] - fine.q[-1])) < 1e-9


def test_torque_limits_clip_and_are_recorded(arm):
    r = simulate(arm, TSMC(arm), PAPER_REFERENCE, 0.5, q0=0.0, v0=0.0, torque_limits=5.0)
    assert np.max(np.abs(r.tau)) <= 5.0
    assert r.metadata["clipped"] is True
    assert all(0 < f <= 1 for f in r.metadata["clipped_fraction"])
    free = simulate(arm, TSMC(arm), PAPER_REFERENCE, 0.5, q0=0.0, v0=0.0)
    assert np.max(np.abs(free.tau)) > 5.0


@pytest.mark.parametrize(("value", "reason"), [(np.nan, "not finite"), (1e14, "exceeds")])
def test_divergence_raises_with_time_joint_and_partial_result(arm, value, reason):
    controller = Exploding(arm, after=100, value=value)
    with pytest.raises(SimulationDiverged) as info:
        simulate(arm, controller, Constant(0.0), 1.0, dt=1e-3)
    err = info.value
    assert reason in err.reason
    assert 0.1 < err.t < 0.2
    assert err.joint in arm.joint_names
    partial = err.result
    assert not partial.complete
    assert partial.t[-1] < err.t and len(partial.t) == round(err.t / 1e-3)
    assert np.all(np.isfinite(partial.q))
    assert partial.metadata["diverged"]["t"] == err.t
    assert str(err.t)[:4] in str(err) or "diverged" in str(err)


def test_closed_form_and_pinocchio_controllers_give_the_same_run(arm):
    plant = arm.with_mass_scale(1.1)
    a = simulate(plant, TSMC(arm), PAPER_REFERENCE, 1.0, q0=0.0, v0=0.0, noise=1e-4, seed=0)
    b = simulate(
        plant, TSMC(PaperModel()), PAPER_REFERENCE, 1.0, q0=0.0, v0=0.0, noise=1e-4, seed=0
    )
    assert np.max(np.abs(a.q - b.q)) < 1e-9


def test_references_may_be_plain_callables_returning_scalars(arm):
    sinus = Sinusoid(0.2, 2.0, 2.0)
    a = simulate(arm, TSMC(arm), sinus, 0.3, q0=0.0, v0=0.0)
    b = simulate(arm, TSMC(arm), lambda t: sinus(t), 0.3, q0=0.0, v0=0.0)
    np.testing.assert_array_equal(a.q, b.q)


def _continuous_arm():
    model = pin.Model()
    inertia = pin.Inertia(1.0, np.array([0.3, 0.0, 0.0]), np.diag([0.01, 0.02, 0.02]))
    j1 = model.addJoint(0, pin.JointModelRUBY(), pin.SE3.Identity(), "wheel")
    model.appendBodyToJoint(j1, inertia, pin.SE3.Identity())
    placement = pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.0]))
    j2 = model.addJoint(j1, pin.JointModelRY(), placement, "elbow")
    model.appendBodyToJoint(j2, inertia, pin.SE3.Identity())
    return PinocchioModel(model)


def test_continuous_joint_tracks_a_ramp_past_pi_with_unwrapped_positions():
    model = _continuous_arm()
    ramp = lambda t: (np.array([3.0 * t, 0.1]), np.array([3.0, 0.0]), np.zeros(2))  # noqa: E731
    r = simulate(model, ComputedTorque(model), ramp, 2.0)
    assert r.q.shape == (2001, 3) and r.x.shape == (2001, 2)
    np.testing.assert_allclose(r.x[:, 0], 3.0 * r.t, atol=2e-3)  # 6 rad: unwrapped
    assert np.max(np.abs(r.e)) < 2e-3
    r2 = simulate(model, TSMC(model), ramp, 1.0, q0=[0.5, 0.0], v0=0.0)
    assert r2.complete and np.all(np.isfinite(r2.e))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"duration": 0.0}, "duration"),
        ({"duration": -1.0}, "duration"),
        ({"duration": float("inf")}, "duration"),
        ({"dt": 0.0}, "dt"),
        ({"dt": 2.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"q0": [0.0, 0.0]}, "q0"),
        ({"q0": [0.0, np.nan, 0.0]}, "q0"),
        ({"v0": [1.0, np.inf, 0.0]}, "v0"),
        ({"noise": -1e-4}, "noise"),
        ({"noise": np.nan}, "noise"),
        ({"integrator": "rk45"}, "integrator"),
        ({"torque_limits": 0.0}, "torque_limits"),
        ({"reference": lambda t: (np.zeros(2), 0.0, 0.0)}, "reference"),
        ({"reference": lambda t: (np.nan, 0.0, 0.0)}, "x_ref"),
        ({"reference": 3.0}, "reference"),
        ({"disturbance": lambda t: np.zeros(5)}, "disturbance"),
        ({"duration": 1e6, "dt": 1e-6}, "duration / dt"),
    ],
)
def test_bad_parameters_are_refused_with_their_name(arm, kwargs, name):
    args = {"reference": PAPER_REFERENCE, "duration": 1.0, **kwargs}
    with pytest.raises(ParameterError) as info:
        simulate(arm, ComputedTorque(arm), **args)
    assert info.value.name == name


def test_mismatched_models_are_refused(arm):
    with pytest.raises(ModelError):
        simulate(_continuous_arm(), ComputedTorque(arm), PAPER_REFERENCE, 1.0)
    with pytest.raises(ModelError):
        simulate(arm, "ctc", PAPER_REFERENCE, 1.0)


def test_progress_bar_goes_to_stderr(arm, capsys):
    simulate(arm, ComputedTorque(arm), PAPER_REFERENCE, 0.2, progress=True)
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "step" in captured.err


def test_continuous_control_makes_nominal_computed_torque_exact_to_rk4_accuracy(arm):
    r = simulate(arm, ComputedTorque(arm), PAPER_REFERENCE, 2.0, control="continuous")
    half = simulate(arm, ComputedTorque(arm), PAPER_REFERENCE, 2.0, dt=5e-4, control="continuous")
    assert np.max(np.abs(r.e)) < 1e-9
    assert np.max(np.abs(r.e)) / np.max(np.abs(half.e)) > 8.0  # fourth order, not first
    assert r.metadata["control"].startswith("continuous")


def test_continuous_control_with_limits_noise_and_disturbance_runs(arm):
    r = simulate(
        arm,
        TSMC(arm),
        PAPER_REFERENCE,
        0.3,
        q0=0.0,
        v0=0.0,
        noise=1e-4,
        seed=0,
        torque_limits=20.0,
        disturbance=lambda t: np.full(3, 0.1),
        control="continuous",
    )
    assert r.complete and np.max(np.abs(r.tau)) <= 20.0
    with pytest.raises(ParameterError, match="control"):
        simulate(arm, TSMC(arm), PAPER_REFERENCE, 0.3, control="analog")


@pytest.mark.parametrize("progress", ["soon", -1.0, float("nan")])
def test_a_bad_progress_setting_is_a_parameter_error(arm, progress):
    with pytest.raises(ParameterError, match="progress"):
        simulate(arm, TSMC(arm), PAPER_REFERENCE, 0.01, progress=progress)
