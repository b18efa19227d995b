"""Lockstep batches (tsmc_pin.simulation.lockstep): every sample gets simulate()'s numbers.

Each batch is compared with tsmc_pin.simulate() of each of its samples: the metrics, the
divergence (time, joint, reason) and, when kept, the trajectories -- bit for bit on
Pinocchio's ABA (``dynamics="pinocchio"``), to 1e-12 on the compiled dynamics
(``dynamics="compiled"``, the issue's 1e-12; see ``_equal``). Both kinds of sweep
(per-sample masses; one plant with a gain grid and noise seeds), with noise, torque limits,
disturbances and a diverging sample, on the paper arm (Pinocchio and closed-form controller
models) and the 7-DOF Panda-like arm, for TSMC, discontinuous TSMC and computed torque,
with the numpy laws and the compiled ones (skipped without numba).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin import _jit, bounds
from tsmc_pin.controllers import ComputedTorque, Controller, DiscontinuousTSMC
from tsmc_pin.errors import ModelError, ParameterError, ResourceLimitError, SimulationDiverged
from tsmc_pin.simulation import SimulationOptions
from tsmc_pin.simulation.inputs import SineDisturbance
from tsmc_pin.simulation.lockstep import (
    MAX_BATCH,
    BatchSample,
    BatchStopped,
    batch_size,
    lockstep_refusal,
    simulate_batch,
)
from tsmc_pin.simulation.stacked import StackedForward, stacked_model

PANDA = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
_NUMBA = pytest.mark.skipif(not _jit.enabled(True), reason="numba is not installed")
#: (TSMC_PIN_JIT, dynamics): numpy laws on Pinocchio's ABA, numba laws on Pinocchio's ABA
#: (both bit for bit), numba laws on the compiled dynamics (to 1e-12).
KERNELS = [
    pytest.param(("0", "auto"), id="numpy"),
    pytest.param(("1", "pinocchio"), id="numba", marks=_NUMBA),
    pytest.param(("1", "compiled"), id="compiled", marks=_NUMBA),
]


def _kernels(jit, monkeypatch):
    """Set the laws of ``jit`` (a KERNELS value); returns its ``dynamics``."""
    monkeypatch.setenv("TSMC_PIN_JIT", jit[0])
    return jit[1]


def _equal(got, want, label, exact, tolerance=1e-12):
    """Bit for bit, or (compiled dynamics) to ``tolerance``: absolute for arrays of magnitude up
    to 1 (rad, rad s), relative to the largest magnitude of larger ones (rad/s, N m)."""
    if exact:
        np.testing.assert_array_equal(got, want, err_msg=label)
    else:
        scale = max(1.0, float(np.max(np.abs(want), initial=0.0)))
        np.testing.assert_allclose(got, want, rtol=0.0, atol=tolerance * scale, err_msg=label)


#: A diverging sample's last rows come from a loop far beyond stability (k1 dt = 20 to 30),
#: which multiplies a rounding difference of the two ABAs by about its gain at every step: on
#: the compiled dynamics its numbers are held to 1e-10 (measured: 1.7e-12 relative on a torque
#: of 9.6e8 N m one step after the start), its divergence report exactly.
DIVERGED_TOLERANCE = 1e-10


@pytest.fixture(scope="module")
def panda() -> tp.PinocchioModel:
    return tp.PinocchioModel.from_urdf(PANDA)


def _reference(plant):
    if plant.nv == 3:
        return tp.Sinusoid(0.2, 2.0, 2.0)
    from tsmc_pin.references import default_reference

    return default_reference(plant)


def _serial(plant, controller, reference, options, sample, scale_inertia=False):
    """simulate() of one sample: (result, (t, index, joint, reason) or None)."""
    own = plant
    if sample.mass_scale is not None:
        own = plant.with_mass_scale(sample.mass_scale, scale_inertia=scale_inertia)
    law = controller if sample.controller is None else sample.controller

    def pick(name):
        value = getattr(sample, name)
        return getattr(options, name) if value is None else value

    try:
        result = tp.simulate(
            own, law, reference, options.duration, options.dt,
            q0=pick("q0"), v0=pick("v0"), noise=pick("noise"), seed=pick("seed"),
            disturbance=sample.disturbance, torque_limits=options.torque_limits,
            integrator=options.integrator, control=options.control,
        )  # fmt: skip
        return result, None
    except SimulationDiverged as err:
        return err.result, (err.t, len(err.result.t), err.joint, err.reason)


def _assert_same(plant, controller, reference, options, samples, outcomes, **kwargs):
    """Every outcome is its sample's simulate() (bit for bit on Pinocchio's ABA, to 1e-12 on
    the compiled dynamics); returns the statuses."""
    assert len(outcomes) == len(samples)
    for index, (sample, outcome) in enumerate(zip(samples, outcomes)):
        result, divergence = _serial(plant, controller, reference, options, sample, **kwargs)
        label = f"sample {index}"
        exact = outcome.dynamics == "pinocchio"
        tol = 1e-12 if divergence is None else DIVERGED_TOLERANCE
        _equal(outcome.iae, result.iae(), label, exact, tol)
        _equal(outcome.max_abs_e, np.max(np.abs(result.e), axis=0), label, exact, tol)
        _equal(outcome.torque_max, result.torque_max(), label, exact, tol)
        got = outcome.diverged
        assert (None if got is None else (got.t, got.index, got.joint, got.reason)) == divergence
        if outcome.trajectory is not None:
            for name in ("t", "q", "v", "e", "tau"):
                want = getattr(result, name)
                _equal(outcome.trajectory[name], want, f"{label} {name}", exact, tol)
    return [o.status for o in outcomes]


def _disturbance(rng, n):
    return SineDisturbance(
        tuple(rng.uniform(0.0, 2.0, n)), tuple(rng.uniform(1.0, 5.0, n)),
        tuple(rng.uniform(0.0, 2 * np.pi, n)),
    )  # fmt: skip


# Both kinds of sweep, bit for bit.


@pytest.mark.parametrize("jit", KERNELS)
@pytest.mark.parametrize("arm", ["paper-pinocchio", "paper-closed-form", "panda"])
def test_monte_carlo_over_masses_gives_each_sample_its_serial_run(
    jit, arm, paper_pinocchio, paper_closed_form, panda, monkeypatch
):
    """Per-sample masses, noise seeds, torque limits, disturbances on some samples and a
    sample that diverges (k1 dt = 20 is unstable at 1 kHz) while the others go on."""
    dynamics = _kernels(jit, monkeypatch)
    plant = panda if arm == "panda" else paper_pinocchio
    model = paper_closed_form if arm == "paper-closed-form" else plant
    n, rng = plant.nv, np.random.default_rng(11)
    controller = tp.TSMC(model, beta=3.0, gamma=1.5, k1=35.0, k2=35.0, rho=0.9)
    unstable = tp.TSMC(model, beta=3.0, gamma=1.5, k1=2e4, k2=35.0, rho=0.9)
    samples = [
        BatchSample(
            mass_scale=tuple(rng.uniform(0.9, 1.1, n)),
            seed=int(rng.integers(2**62)),
            disturbance=_disturbance(rng, n) if i % 2 else None,
            controller=unstable if i == 2 else None,
        )
        for i in range(5)
    ]
    limits = [1e9] * (n - 1) + [60.0]  # the last joint saturates
    options = SimulationOptions(duration=0.7, noise=1e-4, torque_limits=limits)
    reference = _reference(plant)
    outcomes = simulate_batch(
        plant, controller, reference, options, samples, keep_trajectories=True, dynamics=dynamics
    )
    statuses = _assert_same(plant, controller, reference, options, samples, outcomes)
    assert statuses == ["ok", "ok", "diverged", "ok", "ok"]
    assert {o.engine for o in outcomes} == {"lockstep"}
    assert {o.dynamics for o in outcomes} == {"pinocchio" if dynamics == "auto" else dynamics}
    assert 0 < outcomes[2].diverged.t < 0.1 and outcomes[2].diverged.index % 64 != 1


@pytest.mark.parametrize("jit", KERNELS)
@pytest.mark.parametrize(
    ("arm", "law"),
    [
        ("paper-pinocchio", "tsmc"),
        ("paper-closed-form", "tsmc-printed"),
        ("paper-pinocchio", "tsmc-discontinuous"),
        ("paper-closed-form", "ctc"),
        ("panda", "tsmc"),
        ("panda", "ctc"),
    ],
)
def test_gain_grid_on_one_plant_gives_each_sample_its_serial_run(
    jit, arm, law, paper_pinocchio, paper_closed_form, panda, monkeypatch
):
    """One plant (abaInParallel), a grid of gains, a seed per sample, torque limits that
    saturate, and disturbances (the runs where rounding differences would grow)."""
    dynamics = _kernels(jit, monkeypatch)
    plant = panda if arm == "panda" else paper_pinocchio
    model = paper_closed_form if arm == "paper-closed-form" else plant
    n, rng = plant.nv, np.random.default_rng(12)
    if law.startswith("tsmc-d"):
        grid = [DiscontinuousTSMC(model, beta=b, k=k) for b in (1.0, 3.0) for k in (10.0, 35.0)]
    elif law == "ctc":
        grid = [ComputedTorque(model, kp=kp, kd=kd) for kp in (50.0, 400.0) for kd in (5.0, 40.0)]
    else:
        printed = "printed" if law.endswith("printed") else "derived"
        grid = [
            tp.TSMC(model, beta=b, k1=k1, k2=30.0, law=printed)
            for b in (1.0, 3.0)
            for k1 in (5.0, [10.0 * (j + 1) for j in range(n)])
        ]
    samples = [
        BatchSample(controller=c, seed=int(rng.integers(2**62)), disturbance=_disturbance(rng, n))
        for c in grid
        for _ in range(2)
    ]
    options = SimulationOptions(duration=0.5, noise=2e-4, torque_limits=30.0)
    reference = _reference(plant)
    outcomes = simulate_batch(
        plant, grid[0], reference, options, samples, keep_trajectories=True, dynamics=dynamics
    )
    statuses = _assert_same(plant, grid[0], reference, options, samples, outcomes)
    assert {o.dynamics for o in outcomes} == {"pinocchio" if dynamics == "auto" else dynamics}
    assert set(statuses) == {"ok"}


@pytest.mark.parametrize("jit", KERNELS)
def test_semi_implicit_euler_and_initial_states_per_sample(jit, paper_pinocchio, monkeypatch):
    dynamics = _kernels(jit, monkeypatch)
    plant, rng = paper_pinocchio, np.random.default_rng(13)
    controller = tp.TSMC(plant)
    samples = [
        BatchSample(
            mass_scale=1.0 + 0.05 * i,
            q0=tuple(rng.uniform(-0.5, 0.5, 3)),
            v0=float(rng.uniform(-1, 1)),
            noise=[1e-4, 0.0, 3e-4] if i % 2 else 0.0,  # quiet samples among noisy ones
            seed=i,
        )
        for i in range(4)
    ]
    options = SimulationOptions(duration=0.4, integrator="euler", q0=0.0, v0=0.0)
    reference = _reference(plant)
    outcomes = simulate_batch(
        plant, controller, reference, options, samples, keep_trajectories=True, dynamics=dynamics
    )
    assert set(_assert_same(plant, controller, reference, options, samples, outcomes)) == {"ok"}


@pytest.mark.parametrize("jit", KERNELS)
@pytest.mark.parametrize("arm", ["paper-pinocchio", "paper-closed-form", "panda"])
def test_control_at_every_rk4_stage_in_lockstep(
    jit, arm, paper_pinocchio, paper_closed_form, panda, monkeypatch
):
    """control="continuous": the law at each stage's state and time (simulate()'s general
    loop, with the numpy law and model even when numba is on), with noise, saturating limits,
    disturbances and a diverging sample."""
    dynamics = _kernels(jit, monkeypatch)
    plant = panda if arm == "panda" else paper_pinocchio
    model = paper_closed_form if arm == "paper-closed-form" else plant
    n, rng = plant.nv, np.random.default_rng(18)
    controller = tp.TSMC(model, beta=3.0, gamma=1.5, k1=35.0, k2=35.0, rho=0.9)
    samples = [
        BatchSample(
            mass_scale=tuple(rng.uniform(0.9, 1.1, n)),
            seed=int(rng.integers(2**62)),
            disturbance=_disturbance(rng, n) if i % 2 else None,
            controller=tp.TSMC(model, k1=3e4) if i == 3 else None,
        )
        for i in range(4)
    ]
    options = SimulationOptions(
        duration=0.4, noise=1e-4, control="continuous", torque_limits=[1e9] * (n - 1) + [40.0]
    )
    reference = _reference(plant)
    assert lockstep_refusal(plant, controller, options) is None
    outcomes = simulate_batch(
        plant, controller, reference, options, samples, keep_trajectories=True, dynamics=dynamics
    )
    statuses = _assert_same(plant, controller, reference, options, samples, outcomes)
    assert statuses == ["ok", "ok", "ok", "diverged"]
    assert {o.engine for o in outcomes} == {"lockstep"}


def test_scaled_inertias_and_the_nominal_plant_in_one_batch(paper_pinocchio):
    """A Monte Carlo sample beside the nominal run (no noise, the plant itself)."""
    plant, controller = paper_pinocchio, tp.TSMC(paper_pinocchio)
    samples = [BatchSample(noise=0.0), BatchSample(mass_scale=[0.9, 1.2, 1.05], seed=3)]
    options = SimulationOptions(duration=0.3, noise=1e-4)
    reference = _reference(plant)
    outcomes = simulate_batch(plant, controller, reference, options, samples, scale_inertia=True)
    _assert_same(plant, controller, reference, options, samples, outcomes, scale_inertia=True)
    assert outcomes[0].trajectory is None  # nothing kept unless asked


# Divergence: a sample stops alone, reported as simulate() reports it.


def test_a_sample_diverging_at_its_first_step_has_a_one_sample_run(paper_pinocchio):
    plant, controller = paper_pinocchio, tp.TSMC(paper_pinocchio)
    samples = [BatchSample(seed=1), BatchSample(v0=2e6, seed=2), BatchSample(seed=3)]
    options = SimulationOptions(duration=0.2, noise=1e-4)
    reference = _reference(plant)
    outcomes = simulate_batch(
        plant, controller, reference, options, samples, keep_trajectories=True
    )
    _assert_same(plant, controller, reference, options, samples, outcomes)
    bad = outcomes[1].diverged
    assert bad is not None and bad.index == 1 and bad.t == pytest.approx(1e-3)
    assert "exceeds" in bad.reason and bad.joint in plant.joint_names
    np.testing.assert_array_equal(outcomes[1].iae, np.zeros(3))


def test_the_other_samples_do_not_see_a_diverging_one(paper_pinocchio):
    plant, model = paper_pinocchio, tp.PaperModel("corrected")
    controller = tp.TSMC(model)
    rng = np.random.default_rng(14)
    calm = [BatchSample(mass_scale=tuple(rng.uniform(0.9, 1.1, 3)), seed=i) for i in range(6)]
    wild = BatchSample(mass_scale=1.0, seed=9, controller=tp.TSMC(model, k1=1e300))
    options = SimulationOptions(duration=0.5, noise=1e-4)
    reference = _reference(plant)
    alone = simulate_batch(plant, controller, reference, options, calm)
    mixed = simulate_batch(plant, controller, reference, options, [*calm[:3], wild, *calm[3:]])
    assert mixed[3].status == "diverged" and "not finite" in mixed[3].diverged.reason
    _assert_same(plant, controller, reference, options, [wild], mixed[3:4])
    for a, b in zip(alone, mixed[:3] + mixed[4:]):
        np.testing.assert_array_equal(a.iae, b.iae)
        np.testing.assert_array_equal(a.torque_max, b.torque_max)


def test_results_do_not_depend_on_the_batch_size(paper_pinocchio):
    plant, controller = paper_pinocchio, tp.TSMC(paper_pinocchio)
    rng = np.random.default_rng(15)
    samples = [
        BatchSample(mass_scale=tuple(rng.uniform(0.8, 1.2, 3)), seed=i, disturbance=None)
        for i in range(7)
    ]
    options = SimulationOptions(duration=0.3, noise=1e-4)
    reference = _reference(plant)
    runs = [
        simulate_batch(plant, controller, reference, options, samples, batch_size=size)
        for size in (None, 1, 3, 7)
    ]
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            np.testing.assert_array_equal(a.iae, b.iae)
            np.testing.assert_array_equal(a.max_abs_e, b.max_abs_e)


# What does not run in lockstep runs serially, with the same outcome.


class _Zero(Controller):
    name = "zero"

    def _torque(self, q, v, q_ref, v_ref, a_ref):
        return np.zeros(self.model.nv)


class _HalfCTC(ComputedTorque):
    def _bind(self, jit=False):
        law = super()._bind(jit=False)
        inner = law.acceleration

        def acceleration(a_ref):
            acc = inner(a_ref)
            acc[...] = 0.5 * (acc + a_ref)
            return acc

        return dataclasses.replace(law, acceleration=acceleration)


@pytest.mark.parametrize("case", ["custom", "own-law", "closed-form-plant"])
def test_what_cannot_go_in_lockstep_runs_one_by_one(case, paper_pinocchio, paper_closed_form):
    plant, controller = paper_pinocchio, tp.TSMC(paper_pinocchio)
    options = SimulationOptions(duration=0.2, noise=1e-4)
    if case == "custom":
        controller, expected = _Zero(plant), "not an inverse-dynamics controller"
    elif case == "own-law":
        controller, expected = _HalfCTC(plant), "no acceleration law on rows"
    else:
        plant, expected = paper_closed_form, "not a PinocchioModel"
    assert expected in lockstep_refusal(plant, controller, options)
    samples = [BatchSample(mass_scale=1.05, seed=1), BatchSample(seed=2)]
    reference = _reference(paper_pinocchio)
    outcomes = simulate_batch(
        plant, controller, reference, options, samples, keep_trajectories=True
    )
    assert {o.engine for o in outcomes} == {"serial"}
    _assert_same(plant, controller, reference, options, samples, outcomes)


def test_the_printed_closed_form_has_no_inverse_dynamics_on_rows(paper_pinocchio):
    controller = tp.TSMC(tp.PaperModel("printed"))
    refusal = lockstep_refusal(paper_pinocchio, controller, SimulationOptions(duration=0.1))
    assert "no inverse dynamics on rows" in refusal
    assert (
        lockstep_refusal(paper_pinocchio, tp.TSMC(paper_pinocchio), SimulationOptions(1.0)) is None
    )


# The pieces: laws on rows, stacked ABA, sampled disturbances.


@pytest.mark.parametrize("jit", [False, True])
def test_a_law_on_rows_computes_each_rows_own_law(jit, paper_closed_form):
    if jit and not _jit.enabled(True):
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(16)
    model = paper_closed_form
    controllers = [
        tp.TSMC(
            model, beta=rng.uniform(0.5, 4), gamma=rng.uniform(1.1, 1.9, 3), k1=rng.uniform(5, 50)
        )
        for _ in range(5)
    ]
    rows = controllers[0]._bind_rows(controllers, jit)
    errors = rng.uniform(-2, 2, (5, 6))
    a_ref = rng.uniform(-3, 3, 3)
    rows.error[...] = errors
    batch = rows.acceleration(a_ref).copy()
    for i, c in enumerate(controllers):
        one = c._bind(jit)
        one.error[...] = errors[i]
        np.testing.assert_array_equal(one.acceleration(a_ref), batch[i])
        np.testing.assert_array_equal(one.s, rows.s[i])
    inverse = model._inverse_rows(5, jit)
    q, v, a = (np.ascontiguousarray(rng.uniform(-2, 2, (5, 3))) for _ in range(3))
    out = np.empty((5, 3))
    inverse(q, v, a, out)
    single = model._dynamics_kernels(jit)[1]
    for i in range(5):
        np.testing.assert_array_equal(single(q[i], v[i], a[i]), out[i])


def test_a_batch_of_controllers_must_share_class_model_and_law(paper_pinocchio, paper_closed_form):
    base = tp.TSMC(paper_pinocchio)
    with pytest.raises(ModelError, match="one class on one model"):
        base._bind_rows([base, tp.TSMC(paper_closed_form)])
    with pytest.raises(ModelError, match="share their law"):
        base._bind_rows([base, tp.TSMC(paper_pinocchio, law="printed")])
    options = SimulationOptions(duration=0.1)
    with pytest.raises(ModelError, match=r"samples\[1\]: its controller must be a TSMC"):
        simulate_batch(
            paper_pinocchio, base, _reference(paper_pinocchio), options,
            [BatchSample(), BatchSample(controller=ComputedTorque(paper_pinocchio))],
        )  # fmt: skip


def test_stacked_aba_is_each_arms_own_aba(panda):
    import pinocchio as pin

    rng = np.random.default_rng(17)
    n = panda.nv
    models = [panda._mass_scaled(rng.uniform(0.5, 2.0, n), scale_inertia=True) for _ in range(30)]
    forward = StackedForward(models, chunk_dofs=28)  # 4 arms a chunk: 8 chunks
    assert len(forward.parts) == 8 and stacked_model(models[:2]).nv == 2 * n
    q, v, u = (np.ascontiguousarray(rng.uniform(-2, 2, (30, n))) for _ in range(3))
    out = np.empty((30, n))
    forward(q, v, u, out)
    for i, model in enumerate(models):
        single = pin.aba(model, model.createData(), q[i], v[i], u[i], pin.Convention.WORLD)
        np.testing.assert_array_equal(out[i], single)
    q[4] = np.nan  # one arm's bad state stays its own
    forward(q, v, u, out)
    assert np.all(np.isnan(out[4])) and np.all(np.isfinite(np.delete(out, 4, axis=0)))


def test_a_sine_disturbance_samples_the_numbers_of_its_calls():
    d = SineDisturbance((1.0, 0.5, 2.0), (3.0, 0.7, 11.0), (0.1, 2.0, -1.0))
    t = np.arange(2001) * 1e-3 + 0.5e-3
    np.testing.assert_array_equal(d.sample(t), np.array([d(float(x)) for x in t]))


# Settings, refusals and the memory bound.


def test_bad_samples_are_refused_before_any_step_naming_the_sample(paper_pinocchio):
    plant, controller = paper_pinocchio, tp.TSMC(paper_pinocchio)
    options = SimulationOptions(duration=0.1)
    reference = _reference(plant)
    cases = [
        (BatchSample(mass_scale=[1.0, -1.0, 1.0]), r"samples\[1\]: mass_scale"),
        (BatchSample(mass_scale=[1.0, 1.0]), r"samples\[1\]: mass_scale"),
        (BatchSample(noise=2.0), r"samples\[1\]: noise"),
        (BatchSample(q0=[0.0, np.nan, 0.0]), r"samples\[1\]: q0"),
        (BatchSample(seed=-1), r"samples\[1\]: seed"),
        (BatchSample(disturbance="wind"), r"samples\[1\]: disturbance"),
    ]
    for bad, message in cases:
        with pytest.raises(ParameterError, match=message):
            simulate_batch(plant, controller, reference, options, [BatchSample(), bad])
    with pytest.raises(ParameterError, match="a BatchSample"):
        simulate_batch(plant, controller, reference, options, [{"seed": 1}])
    for size in (0, -3, 2.5, True):
        with pytest.raises(ParameterError, match="batch_size"):
            simulate_batch(plant, controller, reference, options, [BatchSample()], batch_size=size)
    assert simulate_batch(plant, controller, reference, options, []) == []


def test_the_batch_size_follows_the_memory_limit(monkeypatch):
    monkeypatch.delenv(bounds.MEMORY_VARIABLE, raising=False)
    assert batch_size(1000, 10_000, 3, 3) == MAX_BATCH
    assert batch_size(10, 10_000, 3, 3) == 10
    per_sample = bounds.lockstep_bytes_per_sample(10_000, 3, 3, keep_trajectories=True)
    assert per_sample > 10 * bounds.lockstep_bytes_per_sample(10_000, 3, 3, False)
    room = bounds.BASE_BYTES + bounds.lockstep_fixed_bytes(3) + 20.5 * per_sample
    monkeypatch.setenv(bounds.MEMORY_VARIABLE, str(int(room)))
    assert batch_size(1000, 10_000, 3, 3, keep_trajectories=True) == 20
    lean = bounds.lockstep_bytes_per_sample(10_000, 3, 3, keep_trajectories=False)
    assert batch_size(1000, 10_000, 3, 3) == min(MAX_BATCH, int(20.5 * per_sample // lean))


def test_a_batch_too_large_for_the_memory_limit_is_refused(paper_pinocchio, monkeypatch):
    monkeypatch.setenv(bounds.MEMORY_VARIABLE, "64MiB")
    plant, controller = paper_pinocchio, tp.TSMC(paper_pinocchio)
    with pytest.raises(ResourceLimitError, match="batch of simulations"):
        simulate_batch(
            plant, controller, _reference(plant), SimulationOptions(duration=1.0),
            [BatchSample()] * 4, keep_trajectories=True,
        )  # fmt: skip


def test_progress_counts_the_steps_of_every_sample(paper_pinocchio):
    done = []
    plant, controller = paper_pinocchio, tp.TSMC(paper_pinocchio)
    options = SimulationOptions(duration=0.2)
    simulate_batch(
        plant, controller, _reference(plant), options, [BatchSample()] * 3, progress=done.append
    )
    assert sum(done) == 3 * options.steps and len(done) == -(-options.steps // 64)


@pytest.mark.parametrize("dynamics", ["auto", "pinocchio"])
def test_a_stop_event_ends_the_batch_at_its_next_block(dynamics, paper_pinocchio):
    import threading
    import time

    plant, controller = paper_pinocchio, tp.TSMC(paper_pinocchio)
    options = SimulationOptions(duration=100.0)  # 100 000 steps: far more than the test waits
    stop, done = threading.Event(), []

    def progress(steps):
        done.append(steps)
        if len(done) == 3:
            stop.set()  # from the batch's own thread here: the next block must not run

    with pytest.raises(BatchStopped):
        simulate_batch(
            plant, controller, _reference(plant), options, [BatchSample()] * 2,
            progress=progress, dynamics=dynamics, stop=stop,
        )  # fmt: skip
    assert done == [2 * 64] * 3
    # Set from another thread while the batch runs: it ends within a block of steps.
    stop.clear()
    timer = threading.Timer(0.3, stop.set)
    started = time.monotonic()
    timer.start()
    with pytest.raises(BatchStopped):
        simulate_batch(
            plant, controller, _reference(plant), options, [BatchSample()] * 2,
            dynamics=dynamics, stop=stop,
        )  # fmt: skip
    assert 0.3 <= time.monotonic() - started < 2.0  # 100 s of steps would take far longer
    timer.join()


def test_a_set_stop_event_runs_nothing_even_one_by_one(paper_pinocchio, paper_closed_form):
    import threading

    stop = threading.Event()
    stop.set()
    plant = paper_closed_form  # not a Pinocchio plant: the samples go one by one
    controller = tp.TSMC(paper_pinocchio)
    options = SimulationOptions(duration=1.0)
    assert lockstep_refusal(plant, controller, options) is not None
    with pytest.raises(BatchStopped):
        simulate_batch(
            plant, controller, _reference(paper_pinocchio), options, [BatchSample()], stop=stop
        )
