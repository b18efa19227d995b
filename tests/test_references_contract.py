"""Every kind of reference keeps the contract of tsmc_pin.references.base.

q, v, a agree (central finite differences at seeded random times), ``sample`` agrees with
``ref(t)``, the motion is deterministic, holds its ends, and stays inside the joint limits.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from _references import READY, finite_difference_gaps, panda

import tsmc_pin as tp
from tsmc_pin.references import REFERENCES, FiniteReference, Reference, build_reference

TARGET = [0.8, 0.3, -0.5, -1.5, 0.6, 1.2, -0.4]
POINTS = [
    list(READY),
    TARGET,
    [0.2, 0.0, 0.4, -2.0, -0.5, 1.6, 0.3],
    [-0.4, -0.5, 0.0, -2.4, 0.0, 2.2, 1.0],
]


def _csv(tmp_path, columns: str) -> str:
    """A recorded trajectory from an analytic motion, every 10 ms for 2 s."""
    model = panda()
    t = np.arange(0.0, 2.0 + 1e-9, 0.01)
    phase = np.arange(model.nv)
    q = READY + 0.2 * np.sin(1.5 * t[:, None] + phase) * (1 - np.cos(np.pi * t[:, None] / 2))
    rows = [t, *q.T]
    header = ["t", *model.joint_names]
    if columns != "q":
        v = np.gradient(q, t, axis=0)
        rows += list(v.T)
        header += [f"v:{n}" for n in model.joint_names]
    path = tmp_path / "recorded.csv"
    lines = [",".join(header)] + [",".join(f"{x:.12g}" for x in row) for row in np.array(rows).T]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def _result_file(tmp_path) -> str:
    model = panda()
    reference = build_reference(
        model, {"kind": "point-to-point", "start": list(READY), "target": TARGET}
    )
    controller = tp.controllers.controller_spec("tsmc").build(model, arm=True)
    result = tp.simulate(model, controller, reference, 0.5, dt=2e-3)
    return str(result.save(tmp_path / "run.npz"))


KINDS = {
    "sinusoid": lambda tmp: {"kind": "sinusoid"},
    "constant": lambda tmp: {"kind": "constant"},
    "quintic": lambda tmp: {"kind": "point-to-point", "start": list(READY), "target": TARGET},
    "trapezoidal": lambda tmp: {
        "kind": "point-to-point",
        "start": list(READY),
        "target": TARGET,
        "profile": "trapezoidal",
    },
    "waypoints": lambda tmp: {"kind": "waypoints", "points": POINTS},
    "waypoints-stop": lambda tmp: {"kind": "waypoints", "points": POINTS, "stop": True},
    "task-space": lambda tmp: {
        "kind": "task-space",
        "start": list(READY),
        "positions": [[0.55, 0.1, 0.35], [0.5, -0.1, 0.45]],
        "orientations": [[np.pi, 0.0, 0.3], [np.pi, 0.2, 0.0]],
        "linear_speed": 0.3,
    },
    "file-csv-q": lambda tmp: {"kind": "file", "path": _csv(tmp, "q")},
    "file-csv-qv": lambda tmp: {"kind": "file", "path": _csv(tmp, "qv")},
    "file-npz": lambda tmp: {"kind": "file", "path": _result_file(tmp), "signal": "reference"},
}


@pytest.fixture(scope="module", params=list(KINDS))
def built(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(request.param)
    table = KINDS[request.param](tmp)
    return request.param, table, build_reference(panda(), table)


def test_every_registered_kind_is_covered() -> None:
    kinds = {KINDS[name](None)["kind"] for name in KINDS if not name.startswith("file")}
    assert kinds | {"file"} == set(REFERENCES)


def _times(reference: Reference, rng: np.random.Generator, count: int = 400) -> np.ndarray:
    span = reference.duration if math.isfinite(reference.duration) else 5.0
    t = rng.uniform(1e-3, span - 1e-3, count)
    jumps = getattr(reference, "blend", 0.0)
    if jumps:  # the trapezoid's acceleration jumps: no derivative there
        edges = np.array([0.0, jumps, reference.duration - jumps, reference.duration])
        t = t[np.min(np.abs(t[:, None] - edges), axis=1) > 1e-3]
    return t


def test_position_velocity_and_acceleration_agree(built, rng) -> None:
    name, _, reference = built
    gap_v, gap_a = finite_difference_gaps(reference, _times(reference, rng))
    # Relative to the largest |v| and |a|: O(h^2) for smooth kinds, O(h * jerk) at Ruckig's
    # jerk switches (h = 1e-5 s).
    assert gap_v < 1e-6, name
    assert gap_a < 1e-3, name


def test_sample_agrees_with_the_call_and_is_deterministic(built, rng, tmp_path) -> None:
    name, table, reference = built
    t = _times(reference, rng, 20)
    many = reference.sample(t)
    for k in (0, 7, 19):
        one = reference(t[k])
        for a, b in zip(one, many):
            np.testing.assert_allclose(np.broadcast_to(a, b[k].shape), b[k], rtol=0, atol=1e-12)
    if not name.startswith("file"):  # a file kind reads the same file: rebuilt in its tests
        again = build_reference(panda(), table).sample(t)
        for a, b in zip(again, many):
            np.testing.assert_array_equal(a, b)


def test_pickles_for_the_sweeps_worker_processes(built, rng) -> None:
    _, _, reference = built
    copy = pickle.loads(pickle.dumps(reference))
    t = _times(reference, rng, 50)
    for a, b in zip(copy.sample(t), reference.sample(t)):
        np.testing.assert_array_equal(a, b)


def test_holds_its_ends_and_exposes_its_duration(built) -> None:
    name, _, reference = built
    if not isinstance(reference, FiniteReference):
        assert reference.duration == math.inf
        return
    T = reference.duration
    assert 0 < T < 120, name
    x, v, a = reference.sample(np.array([-1.0, 0.0, T, T + 0.5, T + 100.0]))
    np.testing.assert_array_equal(x[0], x[1])
    np.testing.assert_array_equal(x[2], x[3])
    np.testing.assert_array_equal(x[3], x[4])
    assert np.all(v[[0, 3, 4]] == 0) and np.all(a[[0, 3, 4]] == 0)
    np.testing.assert_array_equal(reference.end, x[2])


def test_stays_inside_the_joint_limits(built) -> None:
    name, _, reference = built
    lower, upper = panda().position_limits
    span = reference.duration if math.isfinite(reference.duration) else 5.0
    x, _, _ = reference.sample(np.linspace(0, span, 20001))
    assert np.all(x >= lower) and np.all(x <= upper), name


def test_the_simulator_tracks_each_kind(built) -> None:
    name, _, reference = built
    model = panda()
    controller = tp.controllers.controller_spec("tsmc").build(model, arm=True)
    span = min(reference.duration, 2.0)
    result = tp.simulate(model, controller, reference, span)
    # Nominal plant, started on the reference: the error is the zero-order hold's.
    assert np.abs(result.e).max() < 2e-3, name
    np.testing.assert_allclose(result.x_ref, reference.sample(result.t)[0], atol=1e-12)
