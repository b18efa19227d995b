"""The lean hot paths compute exactly what the straightforward code computes (no timing here).

* every controller's numpy kernel returns the torque (and sliding variable) of its
  ``_torque``, bit for bit, on seeded random states; the compiled (numba) kernels agree to
  the last bits;
* with the numpy kernels, the lean RK4 loop of ``simulate`` gives the same arrays, bit for bit,
  as the general loop, with noise, disturbances, torque limits, both controller models, and on
  divergence; with the compiled kernels, to rounding;
* the closed form's vectorized M, C, G and inverse dynamics agree with its term tables and with
  Pinocchio.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin.controllers import (
    TSMC,
    ComputedTorque,
    Controller,
    DiscontinuousTSMC,
    TerminalSlidingMode,
)
from tsmc_pin.errors import SimulationDiverged
from tsmc_pin.models.base import bind_forward
from tsmc_pin.references import PAPER_REFERENCE
from tsmc_pin.simulation import SimulationOptions

ARRAYS = ("t", "q", "v", "x", "e", "tau", "s")


class Damper(Controller):
    """A user-defined controller without a kernel of its own: tau = -k v."""

    name = "damper"

    def _torque(self, q, v, q_ref, v_ref, a_ref):
        return -2.0 * v


@pytest.fixture()
def numpy_kernels(monkeypatch):
    """simulate() with the numpy kernels (bit-for-bit comparable with the general loop)."""
    monkeypatch.setenv("TSMC_PIN_JIT", "0")


def _has_jit():
    from tsmc_pin import _jit

    return _jit.laws() is not None


@pytest.fixture(scope="module")
def pinocchio_arm():
    return tp.PinocchioModel.from_urdf(tp.PAPER_URDF)


class SoftTSM(TerminalSlidingMode):
    """A reaching law of its own, r(s) = 2 s, through the generic TSM law."""

    name = "soft-tsm"

    def __init__(self, model):
        super().__init__(model, beta=2.0, gamma=1.4, law="derived")

    def _reach(self, s):
        return 2.0 * s


class HalfCTC(ComputedTorque):
    """A subclass with an acceleration law of its own: half the PD terms."""

    def _bind(self, jit=False):
        law = super()._bind(jit=False)
        inner = law.acceleration

        def acceleration(a_ref):
            acc = inner(a_ref)
            acc[...] = 0.5 * (acc + a_ref)
            return acc

        return dataclasses.replace(law, acceleration=acceleration)


def test_overriding_the_torque_of_an_inverse_dynamics_controller_is_refused():
    with pytest.raises(TypeError, match="overrides _torque"):

        class Shifted(TSMC):
            def _torque(self, q, v, q_ref, v_ref, a_ref):
                return super()._torque(q, v, q_ref, v_ref, a_ref) + 1.0

    with pytest.raises(TypeError, match="overrides _reach"):

        class Soft(TSMC):
            def _reach(self, s):
                return 2.0 * s


def _controllers(model):
    return [
        TSMC(model),
        TSMC(model, law="printed"),
        TSMC(model, beta=[1.0, 2.0, 3.0], k1=[10.0, 20.0, 30.0], rho=[0.5, 0.7, 0.9]),
        DiscontinuousTSMC(model),
        DiscontinuousTSMC(model, law="printed"),
        ComputedTorque(model, kp=[50.0, 60.0, 70.0]),
        Damper(model),
        SoftTSM(model),
        HalfCTC(model),
    ]


def _evaluate(kernel, q, v, q_ref, v_ref, a_ref):
    """One evaluation of a kernel as the simulator's lean loop makes it."""
    law = kernel.law
    law.error[:] = np.concatenate([q - q_ref, v - v_ref])
    acc = law.acceleration(a_ref)
    tau = kernel.inverse(kernel.inverse_model, kernel.inverse_data, q, v, acc)
    return np.array(tau), None if law.s is None else law.s.copy()


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize("variant", ["pinocchio", "corrected", "printed"])
def test_kernels_equal_torque(variant, jit, pinocchio_arm):
    if jit and not _has_jit():
        pytest.skip("numba is not installed")
    model = pinocchio_arm if variant == "pinocchio" else tp.PaperModel(variant)
    rng = np.random.default_rng(61)
    for controller in _controllers(model):
        kernel = controller.kernel(jit=jit)
        if kernel is None:  # a law of its own, through _torque in the general loop
            assert isinstance(controller, Damper)
            continue
        for _ in range(100):
            q, q_ref = rng.uniform(-np.pi, np.pi, (2, 3))
            v, v_ref = rng.uniform(-5, 5, (2, 3))
            a_ref = rng.uniform(-20, 20, 3)
            tau, s = _evaluate(kernel, q, v, q_ref, v_ref, a_ref)
            expected = controller._torque(q, v, q_ref, v_ref, a_ref)
            if jit:  # LLVM's pow may differ from numpy's in the last bit
                scale = 1e-13 * max(1.0, float(np.max(np.abs(expected))))
                np.testing.assert_allclose(tau, expected, rtol=0, atol=scale)
                if s is not None:
                    np.testing.assert_allclose(s, controller.s, rtol=0, atol=1e-13)
                continue
            np.testing.assert_array_equal(tau, expected, err_msg=repr(controller))
            if s is not None:
                np.testing.assert_array_equal(s, controller.s, err_msg=repr(controller))


@pytest.mark.parametrize("variant", ["pinocchio", "corrected"])
def test_public_torque_goes_through_the_kernel_and_returns_its_own_arrays(
    variant, pinocchio_arm, numpy_kernels
):
    model = pinocchio_arm if variant == "pinocchio" else tp.PaperModel(variant)
    rng = np.random.default_rng(62)
    for controller in _controllers(model):
        previous = None
        for _ in range(20):
            q, q_ref, v, v_ref = rng.uniform(-3, 3, (4, 3))
            a_ref = rng.uniform(-20, 20, 3)
            tau = controller.torque(q, v, q_ref, v_ref, a_ref)
            s = controller.s
            expected = controller._torque(q, v, q_ref, v_ref, a_ref)  # sets .s again
            np.testing.assert_array_equal(tau, expected, err_msg=repr(controller))
            if s is not None:
                np.testing.assert_array_equal(s, controller.s, err_msg=repr(controller))
            # Lists and integer arrays are converted; the result does not change.
            as_lists = controller.torque(q.tolist(), v.tolist(), q_ref, v_ref, a_ref.tolist())
            np.testing.assert_array_equal(as_lists, tau)
            if previous is not None:  # a later call does not overwrite an earlier result
                np.testing.assert_array_equal(previous[0], previous[1])
            previous = (tau, tau.copy())


def test_a_used_controller_still_pickles():
    import pickle

    controller = TSMC(tp.PaperModel())
    z = np.zeros(3)
    tau = controller.torque(z + 0.1, z, z, z, z)
    clone = pickle.loads(pickle.dumps(controller))
    np.testing.assert_array_equal(clone.torque(z + 0.1, z, z, z, z), tau)


@pytest.mark.parametrize("position", range(5))
def test_public_torque_refuses_wrong_sizes_by_name(position, pinocchio_arm):
    names = ("q", "v", "q_ref", "v_ref", "a_ref")
    for controller in (TSMC(pinocchio_arm), ComputedTorque(pinocchio_arm), Damper(pinocchio_arm)):
        args = [np.zeros(3) for _ in range(5)]
        args[position] = np.zeros(4)
        with pytest.raises(tp.ModelError, match=rf"^{names[position]} has shape \(4,\)"):
            controller.torque(*args)
        args[position] = [0.0, 0.0]
        with pytest.raises(tp.ModelError, match=rf"^{names[position]} has shape \(2,\)"):
            controller.torque(*args)


def _run_both(plant, controller, duration, **options):
    """The same run through the lean loop (when the controller has a kernel) and the general
    loop, each on a fresh stepper and recorder."""
    from tsmc_pin.simulation import loops
    from tsmc_pin.simulation.inputs import RunInputs
    from tsmc_pin.simulation.plant import ModelPlant
    from tsmc_pin.simulation.recorder import Recorder

    settings = SimulationOptions(
        duration,
        1e-3,
        noise=options.get("noise", 0.0),
        seed=options.get("seed"),
        torque_limits=options.get("torque_limits"),
    )
    the_plant = ModelPlant(plant)
    disturbance = options.get("disturbance")
    inputs = RunInputs.prepare(
        plant, PAPER_REFERENCE, settings, disturbance, the_plant.fractions(settings)
    )
    runs = []
    for lean in (True, False):
        kernel = controller.kernel()
        if lean and kernel is None:
            continue  # a controller without a kernel runs in the general loop only
        recorder = Recorder(
            the_plant, controller, settings, inputs, disturbed=disturbance is not None
        )
        stepper = the_plant.stepper(settings)
        try:
            if lean:
                runs.append(loops.run_lean(recorder, inputs, kernel, stepper, False))
            else:
                runs.append(loops.run_general(recorder, inputs, controller, stepper, False))
        except SimulationDiverged as err:
            runs.append(err)
    return runs


CASES = {
    "noise": dict(noise=1e-4, seed=3),
    "limits": dict(noise=1e-4, seed=1, torque_limits=[20.0, 10.0, 5.0]),
    "disturbance": dict(disturbance=lambda t: np.array([0.5, -0.2, np.sin(3 * t)])),
    "plain": {},
}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("controller_model", ["pinocchio", "closed-form"])
def test_lean_loop_equals_general_loop(case, controller_model, pinocchio_arm, numpy_kernels):
    plant = pinocchio_arm.with_mass_scale([1.1, 0.9, 1.05])
    model = pinocchio_arm if controller_model == "pinocchio" else tp.PaperModel()
    for controller in (TSMC(model), ComputedTorque(model), SoftTSM(model), HalfCTC(model)):
        lean, general = _run_both(plant, controller, 0.7, **CASES[case])
        for name in ARRAYS:
            a, b = getattr(lean, name), getattr(general, name)
            if b is None:
                assert a is None
            else:
                np.testing.assert_array_equal(a, b, err_msg=f"{controller!r} {name}")
        assert lean.metadata["steps"] == general.metadata["steps"]


def test_lean_loop_on_a_closed_form_plant(numpy_kernels):
    plant = tp.PaperModel().with_mass_scale([0.95, 1.05, 1.1])
    lean, general = _run_both(plant, TSMC(tp.PaperModel()), 0.5, noise=1e-4, seed=9)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(lean, name), getattr(general, name))


def test_lean_loop_diverges_at_the_same_step(pinocchio_arm, numpy_kernels):
    plant = pinocchio_arm.with_mass_scale([1.1, 0.9, 1.05])
    lean, general = _run_both(plant, TSMC(pinocchio_arm, k1=1e9, k2=1e9), 0.5)
    assert isinstance(lean, SimulationDiverged) and isinstance(general, SimulationDiverged)
    assert (lean.t, lean.joint, lean.reason) == (general.t, general.joint, general.reason)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(lean.result, name), getattr(general.result, name))
    np.testing.assert_array_equal(lean.state[1], general.state[1])


@pytest.mark.parametrize("controller_model", ["pinocchio", "closed-form"])
def test_lean_loop_with_compiled_kernels_agrees(controller_model, pinocchio_arm, monkeypatch):
    if not _has_jit():
        pytest.skip("numba is not installed")
    monkeypatch.setenv("TSMC_PIN_JIT", "1")
    plant = pinocchio_arm.with_mass_scale([1.1, 0.9, 1.05])
    model = pinocchio_arm if controller_model == "pinocchio" else tp.PaperModel()
    for controller in (TSMC(model), DiscontinuousTSMC(model), ComputedTorque(model)):
        lean, general = _run_both(plant, controller, 1.0, noise=1e-4, seed=4)
        for name in ("q", "v", "e", "s"):
            a, b = getattr(lean, name), getattr(general, name)
            if b is not None:
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-10, err_msg=name)
        np.testing.assert_allclose(lean.tau, general.tau, rtol=0, atol=1e-8)
        np.testing.assert_allclose(lean.iae(), general.iae(), rtol=1e-9)


def test_metadata_names_the_loop(pinocchio_arm, monkeypatch):
    from tsmc_pin.simulation import simulate

    monkeypatch.setenv("TSMC_PIN_JIT", "0")
    run = simulate(pinocchio_arm, TSMC(pinocchio_arm), PAPER_REFERENCE, 0.01)
    assert run.metadata["loop"] == "lean, numpy"
    run = simulate(pinocchio_arm, TSMC(pinocchio_arm), PAPER_REFERENCE, 0.01, integrator="euler")
    assert run.metadata["loop"] == "lean, numpy"  # the lean loop takes any integrator
    run = simulate(pinocchio_arm, TSMC(pinocchio_arm), PAPER_REFERENCE, 0.01, control="continuous")
    assert run.metadata["loop"] == "general"
    if _has_jit():
        monkeypatch.setenv("TSMC_PIN_JIT", "1")
        run = simulate(pinocchio_arm, TSMC(pinocchio_arm), PAPER_REFERENCE, 0.01)
        assert run.metadata["loop"] == "lean, compiled laws"
        run = simulate(pinocchio_arm, HalfCTC(pinocchio_arm), PAPER_REFERENCE, 0.01)
        assert run.metadata["loop"] == "lean, numpy"
    run = simulate(pinocchio_arm, Damper(pinocchio_arm), PAPER_REFERENCE, 0.01)
    assert run.metadata["loop"] == "general"


def test_jit_can_be_switched_off(monkeypatch):
    from tsmc_pin import _jit

    monkeypatch.setenv("TSMC_PIN_JIT", "0")
    assert not _jit.enabled()
    assert not _jit.enabled(False)
    assert _jit.enabled(True) == _has_jit()


def test_closed_form_vectorized_equals_terms_and_pinocchio(pinocchio_arm):
    rng = np.random.default_rng(62)
    model = tp.PaperModel("corrected")
    inverse = model._dynamics_kernels(jit=False)[1]
    compiled = model._dynamics_kernels(jit=True)[1]  # numpy's again without numba
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 3)
        v = rng.uniform(-5, 5, 3)
        a = rng.uniform(-20, 20, 3)
        np.testing.assert_allclose(
            model.coriolis(q, v), model.coriolis_terms(q, v).sum(axis=1), rtol=0, atol=1e-13
        )
        np.testing.assert_allclose(
            model.mass_matrix(q), model.mass_matrix_terms(q).sum(axis=-1), rtol=0, atol=1e-14
        )
        np.testing.assert_allclose(
            model.gravity(q), model.gravity_terms(q).sum(axis=1), rtol=0, atol=1e-13
        )
        np.testing.assert_allclose(
            model.nonlinear_effects(q, v),
            pinocchio_arm.nonlinear_effects(q, v),
            rtol=0,
            atol=1e-12,
        )
        expected = pinocchio_arm.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(model.inverse_dynamics(q, v, a), expected, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(inverse(q, v, a), model.inverse_dynamics(q, v, a))
        np.testing.assert_allclose(compiled(q, v, a), expected, rtol=0, atol=1e-12)


def test_closed_form_is_still_picklable_and_copyable():
    import copy
    import pickle

    model = tp.PaperModel()
    q, v, a = np.array([0.1, 0.2, 0.3]), np.array([1.0, -2.0, 0.5]), np.ones(3)
    for clone in (pickle.loads(pickle.dumps(model)), copy.deepcopy(model)):
        np.testing.assert_array_equal(
            clone.inverse_dynamics(q, v, a), model.inverse_dynamics(q, v, a)
        )


def test_pinocchio_kernels_are_aba_and_rnea(pinocchio_arm):
    # The simulator's ABA is in the world convention (cheaper, and abaInParallel's, so a
    # lockstep batch computes its bits); forward_dynamics keeps Pinocchio's default (local),
    # whose rounding does not grow with the distance from the world origin (verify checks it).
    import pinocchio as pin

    forward, inverse = pinocchio_arm._dynamics_kernels()
    rng = np.random.default_rng(63)
    q, v, tau = rng.uniform(-1, 1, (3, 3))
    model, data = pinocchio_arm.model, pinocchio_arm.data
    world = pin.aba(model, data, q, v, tau, pin.Convention.WORLD)
    np.testing.assert_array_equal(forward(q, v, tau), world)
    np.testing.assert_array_equal(
        pinocchio_arm.forward_dynamics(q, v, tau), pin.aba(model, data, q, v, tau)
    )
    np.testing.assert_allclose(world, pinocchio_arm.forward_dynamics(q, v, tau), rtol=1e-13)
    np.testing.assert_array_equal(inverse(q, v, tau), pinocchio_arm.inverse_dynamics(q, v, tau))
    function, bound_model, bound_data, option = bind_forward(forward)
    assert function is pin.aba and option == pin.Convention.WORLD
    assert bound_model is model and bound_data is data
