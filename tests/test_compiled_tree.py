"""The compiled dynamics of lockstep batches (tsmc_pin.models.compiled_tree) against Pinocchio.

ABA and RNEA of every row against ``pin.aba`` / ``pin.rnea`` on random states of the paper arm,
the Panda-like arm, generated trees with unaligned and prismatic joints, armature and a tilted
gravity, and every example-robot-data description the kernels take; the RK4 and Euler steps
against the same steps written with Pinocchio's ABA; a row's numbers independent of its place
in the batch and of the other rows (a NaN stays in its row); what the kernels refuse.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import tsmc_pin as tp
from tsmc_pin.models import compiled_tree as ct

pytestmark = pytest.mark.skipif(ct.kernels(True) is None, reason="numba is not installed")

PANDA = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"


def _kernels():
    kernels = ct.kernels(True)
    assert kernels is not None
    return kernels


def _random_tree(seed: int, joints: int = 7) -> pin.Model:
    """A branching tree of revolute (aligned and unaligned) and prismatic (aligned and
    unaligned) joints with random placements, inertias, armature and gravity."""
    rng = np.random.default_rng(seed)
    model = pin.Model()
    kinds = [
        lambda axis: pin.JointModelRevoluteUnaligned(axis),
        lambda axis: pin.JointModelRY(),
        lambda axis: pin.JointModelPrismaticUnaligned(axis),
        lambda axis: pin.JointModelRZ(),
        lambda axis: pin.JointModelPX(),
        lambda axis: pin.JointModelRX(),
    ]
    for i in range(joints):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        parent = int(rng.integers(0, i + 1))  # any earlier joint, or the universe
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.4)
        joint = model.addJoint(parent, kinds[i % len(kinds)](axis), placement, f"j{i}")
        model.appendBodyToJoint(joint, pin.Inertia.Random(), pin.SE3.Identity())
    model.armature = rng.uniform(0.0, 0.2, model.nv)
    model.gravity = pin.Motion(np.array([0.5, -1.0, -9.5]), np.zeros(3))
    return model


def _erd_models() -> list[tuple[str, pin.Model]]:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return []
    robots = Path(str(dist.locate_file("cmeel.prefix/share"))) / "example-robot-data" / "robots"
    out = []
    for path in sorted(robots.glob("*/*/*.urdf")):
        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception:  # urdfdom refuses a few files (no robot name)
            continue
        if ct.unsupported(model) is None:
            out.append((path.name, model))
    return out


def _models() -> list[tuple[str, pin.Model]]:
    paper = tp.PinocchioModel.from_urdf(tp.PAPER_URDF).model
    armed = paper.copy()
    armed.armature = np.array([0.05, 0.1, 0.02])
    return [
        ("paper", paper),
        ("paper+armature", armed),
        ("panda-like", tp.PinocchioModel.from_urdf(PANDA).model),
        ("sample manipulator", pin.buildSampleModelManipulator()),
        *[(f"random tree {seed}", _random_tree(seed)) for seed in range(4)],
    ]


def _states(model: pin.Model, rows: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    shape = (rows, model.nv)
    return rng.uniform(-3, 3, shape), rng.uniform(-3, 3, shape), rng.uniform(-20, 20, shape)


def _check_against_pinocchio(model: pin.Model, rows: int = 23) -> float:
    """Largest relative difference of the compiled ABA and RNEA from Pinocchio's."""
    kernels, data = _kernels(), model.createData()
    tree = ct.tree_of(model)
    bodies, armature = ct.bodies_of([model])
    plant = np.zeros(rows, dtype=np.int64)
    q, v, tau = _states(model, rows)
    acc = np.empty_like(q)
    kernels["forward"](*tree.arrays(), bodies, armature, plant, q, v, tau, acc)
    want = np.array([pin.aba(model, data, q[b], v[b], tau[b]) for b in range(rows)])
    worst = np.max(np.abs(acc - want)) / np.max(np.abs(want))
    back = np.empty_like(q)
    kernels["inverse"](*tree.arrays(), bodies, armature, plant, q, v, acc, back)
    want = np.array([pin.rnea(model, data, q[b], v[b], acc[b]) for b in range(rows)])
    return float(max(worst, np.max(np.abs(back - want)) / np.max(np.abs(want))))


@pytest.mark.parametrize(("name", "model"), _models(), ids=[name for name, _ in _models()])
def test_aba_and_rnea_are_pinocchios(name, model):
    # Pinocchio's own ABA and RNEA disagree with each other by up to ~1e-14 relative on these
    # states (the sample manipulator's inertias span four decades).
    assert _check_against_pinocchio(model) < 1e-13, name


def _residual(model, data, q, v, tau, acc):
    """Largest |RNEA(q, v, acc) - tau| over the rows."""
    return max(
        np.abs(pin.rnea(model, data, q[b], v[b], acc[b]) - tau[b]).max() for b in range(len(q))
    )


def test_every_example_robot_data_arm_the_kernels_take():
    """As accurate as Pinocchio's own ABA in the same (world) convention: the residual
    RNEA(q, v, ABA(q, v, tau)) - tau at most 4 times Pinocchio's (measured: 3.5 times at
    worst, on icub_reduced; icub itself, whose ABA is ill-conditioned, 2.9e-7 against
    Pinocchio's 2.8e-7), and the same accelerations to 1e-12 where Pinocchio's residual is
    below 1e-10."""
    models = _erd_models()
    if not models:
        pytest.skip("example-robot-data is not installed")
    assert len(models) >= 50  # 59 of its URDFs (v6): arms, hands, legged robots, humanoids
    kernels, world = _kernels(), pin.Convention.WORLD
    for name, model in models:
        data, rows = model.createData(), 9
        tree = ct.tree_of(model)
        bodies, armature = ct.bodies_of([model])
        q, v, tau = _states(model, rows)
        acc = np.empty_like(q)
        kernels["forward"](
            *tree.arrays(), bodies, armature, np.zeros(rows, np.int64), q, v, tau, acc
        )
        want = np.array([pin.aba(model, data, q[b], v[b], tau[b], world) for b in range(rows)])
        if not np.all(np.isfinite(want)):  # romeo's: a singular articulated inertia
            assert not np.all(np.isfinite(acc)), name
            continue

        ours, theirs = (_residual(model, data, q, v, tau, a) for a in (acc, want))
        assert ours <= 4 * theirs + 1e-14 * np.abs(tau).max(), (name, ours, theirs)
        if theirs < 1e-10:
            assert np.abs(acc - want).max() <= 1e-12 * np.abs(want).max(), name


def test_each_row_has_its_own_plant():
    """Rows on per-sample inertias: each row the ABA of its own mass-scaled plant."""
    plant = tp.PinocchioModel.from_urdf(PANDA)
    rng = np.random.default_rng(3)
    models = [plant._mass_scaled(rng.uniform(0.7, 1.3, plant.nv)) for _ in range(5)]
    tree = ct.tree_of(models[0])
    bodies, armature = ct.bodies_of(models)
    rows = np.array([3, 0, 4, 4, 1, 2], dtype=np.int64)
    q, v, tau = _states(models[0], len(rows), seed=5)
    out = np.empty_like(q)
    _kernels()["forward"](*tree.arrays(), bodies, armature, rows, q, v, tau, out)
    for b, p in enumerate(rows):
        want = pin.aba(models[p], models[p].createData(), q[b], v[b], tau[b])
        np.testing.assert_allclose(out[b], want, rtol=0, atol=1e-13 * np.max(np.abs(want)))


def test_a_rows_numbers_do_not_depend_on_the_batch():
    """Bit for bit the same row wherever it sits, whatever shares its batch (NaN included)."""
    model = _random_tree(7)
    kernels, tree = _kernels(), ct.tree_of(model)
    bodies, armature = ct.bodies_of([model])
    q, v, tau = _states(model, 16, seed=9)
    q[5] = np.nan  # a diverged sample
    alone = np.empty((1, model.nv))
    mixed = np.empty_like(q)
    kernels["forward"](*tree.arrays(), bodies, armature, np.zeros(16, np.int64), q, v, tau, mixed)
    assert np.all(np.isnan(mixed[5])) and np.all(np.isfinite(np.delete(mixed, 5, axis=0)))
    for b in (0, 7, 15):
        kernels["forward"](
            *tree.arrays(), bodies, armature, np.zeros(1, np.int64), q[b : b + 1],
            v[b : b + 1], tau[b : b + 1], alone,
        )  # fmt: skip
        assert alone[0].tobytes() == mixed[b].tobytes()


def _rk4_pinocchio(model, x, u1, u2, u4, h):
    """The lean loop's RK4 with Pinocchio's ABA (world convention), one row."""
    data, n = model.createData(), model.nv

    def slope(state, u):
        a = pin.aba(model, data, state[:n], state[n:], u, pin.Convention.WORLD)
        return np.concatenate([state[n:], a])

    k1 = slope(x, u1)
    k2 = slope(x + 0.5 * h * k1, u2)
    k3 = slope(x + 0.5 * h * k2, u2)
    k4 = slope(x + h * k3, u4)
    return x + h / 6 * k1 + h / 3 * k2 + h / 3 * k3 + h / 6 * k4


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_one_step_of_every_row_in_one_call(integrator):
    model = tp.PinocchioModel.from_urdf(PANDA).model
    n, h = model.nv, 1e-3
    kernels, tree = _kernels(), ct.tree_of(model)
    bodies, armature = ct.bodies_of([model])
    q, v, tau = _states(model, 6, seed=2)
    x = np.concatenate([q, v], axis=1)
    u2, u4 = tau * 0.5, tau * 0.25
    # A strided view, as a lockstep stepper holds its states.
    holder = np.zeros((6, 3, 2 * n))
    holder[:, 1] = x
    view = holder[:, 1]
    plant = np.zeros(6, np.int64)
    if integrator == "rk4":
        kernels["rk4"](*tree.arrays(), bodies, armature, plant, view, tau, u2, u4, h)
        want = np.array([_rk4_pinocchio(model, x[b], tau[b], u2[b], u4[b], h) for b in range(6)])
    else:
        kernels["euler"](*tree.arrays(), bodies, armature, plant, view, tau, h)
        data = model.createData()
        want = np.empty_like(x)
        for b in range(6):
            a = pin.aba(model, data, q[b], v[b], tau[b])
            want[b, n:] = v[b] + h * a
            want[b, :n] = q[b] + h * want[b, n:]
    np.testing.assert_allclose(view, want, rtol=0, atol=1e-13 * np.max(np.abs(want)))
    assert np.array_equal(holder[:, 0], np.zeros((6, 2 * n)))  # nothing else written


def test_what_the_kernels_do_not_take():
    continuous = pin.Model()
    continuous.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "wheel")
    assert "not every joint is one revolute or prismatic" in ct.unsupported(continuous)
    spherical = pin.Model()
    spherical.addJoint(0, pin.JointModelSphericalZYX(), pin.SE3.Identity(), "ball")  # nq == nv
    assert "not every joint is one revolute or prismatic" in ct.unsupported(spherical)
    helical = pin.Model()
    helical.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "a")
    helical.addJoint(1, pin.JointModelHZ(0.1), pin.SE3.Identity(), "screw")
    assert ct.unsupported(helical) == "joint 'screw' is a JointModelHZ"
    assert ct.unsupported(pin.Model()) == "the model has no joint"
    with pytest.raises(ValueError, match="JointModelHZ"):
        ct.tree_of(helical)


def test_without_numba_there_are_no_kernels(monkeypatch):
    monkeypatch.setenv("TSMC_PIN_JIT", "0")
    assert ct.kernels() is None and ct.kernels(False) is None
    assert ct.kernels(True) is not None  # asked for explicitly
