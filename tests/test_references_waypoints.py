"""Joint waypoints by Ruckig: exactly through them, within velocity, acceleration and jerk."""

from __future__ import annotations

import numpy as np
import pytest
import ruckig
from _references import READY, panda

import tsmc_pin as tp
from tsmc_pin.references import JointLimits, Waypoints, build_reference
from tsmc_pin.references.waypoints import _segment

LIMITS = JointLimits(
    lower=np.full(3, -10.0),
    upper=np.full(3, 10.0),
    velocity=np.array([1.0, 2.0, 0.5]),
    acceleration=np.array([2.0, 1.0, 3.0]),
    jerk=np.array([20.0, 5.0, 30.0]),
)


@pytest.mark.parametrize("stop", [False, True])
def test_passes_exactly_through_every_waypoint_within_all_three_limits(stop, rng) -> None:
    for _ in range(20):
        points = rng.uniform(-3, 3, (6, 3))
        path = Waypoints(points, LIMITS, stop=stop)
        np.testing.assert_allclose(path.sample(path.times)[0], points, atol=1e-12)
        t = np.linspace(0, path.duration, 40001)
        _, v, a = path.sample(t)
        assert np.all(np.abs(v) <= LIMITS.velocity * (1 + 1e-9))
        assert np.all(np.abs(a) <= LIMITS.acceleration * (1 + 1e-9))
        jerk = np.diff(a, axis=0) / np.diff(t)[:, None]
        assert np.all(np.abs(jerk) <= LIMITS.jerk * (1 + 1e-6))
        if stop:
            np.testing.assert_array_equal(path.velocities, 0.0)


def test_never_leaves_the_span_of_the_two_waypoints_of_a_segment(rng) -> None:
    # The blend velocities are monotone and small enough to stop within the shorter segment:
    # no joint overshoots a waypoint, so waypoints inside the limits keep it inside them.
    worst = 0.0
    for _ in range(100):
        points = rng.uniform(-3, 3, (6, 3))
        path = Waypoints(points, LIMITS)
        for i in range(len(points) - 1):
            x = path.sample(np.linspace(path.times[i], path.times[i + 1], 300))[0]
            low = np.minimum(points[i], points[i + 1])
            high = np.maximum(points[i], points[i + 1])
            worst = max(worst, float(np.max(np.maximum(low - x, x - high))))
    assert worst < 1e-12


def test_agrees_with_ruckigs_own_evaluation(rng) -> None:
    points = rng.uniform(-3, 3, (4, 3))
    path = Waypoints(points, LIMITS)
    for i in range(3):
        segment = _segment(
            LIMITS, points[i], path.velocities[i], points[i + 1], path.velocities[i + 1]
        )
        assert segment.duration == pytest.approx(path.times[i + 1] - path.times[i], abs=1e-12)
        for tau in rng.uniform(0, segment.duration, 50):
            expected = segment.at_time(tau)
            got = path(path.times[i] + tau)
            for e, g in zip(expected, got):
                np.testing.assert_allclose(g, e, atol=1e-10)


def test_blending_is_never_slower_than_stopping_and_joints_keep_their_direction() -> None:
    # A sweep in which every joint moves one way: blending keeps it moving.
    points = np.linspace([-2.0, -1.0, 0.0], [2.0, 1.0, 1.5], 6)
    stop = Waypoints(points, LIMITS, stop=True)
    blend = Waypoints(points, LIMITS)
    assert blend.duration < 0.8 * stop.duration
    assert np.all(blend.velocities[1:-1] > 0)
    # Where a joint turns back, it passes the waypoint at rest.
    turn = Waypoints([[0.0, 0, 0], [1.0, 1, 1], [0.0, 2, 2]], LIMITS)
    assert turn.velocities[1, 0] == 0.0 and turn.velocities[1, 1] > 0


def test_refuses_bad_points() -> None:
    with pytest.raises(tp.ParameterError, match="between 2 and"):
        Waypoints([[0.0, 0.0, 0.0]], LIMITS)
    with pytest.raises(tp.ParameterError, match="3 numbers per point"):
        Waypoints([[0.0, 0.0], [1.0, 1.0]], LIMITS)
    with pytest.raises(tp.ParameterError, match="finite"):
        Waypoints([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]], LIMITS)
    with pytest.raises(tp.ParameterError, match=r"waypoints of joint panda_joint4 \(point 1\)"):
        build_reference(panda(), {"kind": "waypoints", "points": [list(READY), [0.0] * 7]})


def test_on_the_arm_with_jerk_limits_from_the_registry() -> None:
    model = panda()
    second = READY + np.array([0.5, 0.2, -0.3, 0.4, 0.2, -0.3, 0.5])
    path = build_reference(
        model,
        {
            "kind": "waypoints",
            "points": [list(READY), list(second)],
            "max_jerk": 5.0,
            "jerk_scale": 1.0,
        },
    )
    _, _, a = path.sample(np.linspace(0, path.duration, 20001))
    jerk = np.diff(a, axis=0) / (path.duration / 20000)
    assert np.abs(jerk).max() <= 5.0 * (1 + 1e-6)
    assert np.abs(jerk).max() > 4.9  # the limit is used


def test_ruckig_is_never_asked_for_intermediate_waypoints(monkeypatch) -> None:
    # The community version sends those to a cloud service; every segment must be local.
    seen = []
    original = ruckig.Ruckig.calculate

    def calculate(self, problem, trajectory):
        seen.append(len(problem.intermediate_positions))
        return original(self, problem, trajectory)

    monkeypatch.setattr(ruckig.Ruckig, "calculate", calculate)
    Waypoints(np.linspace([-2.0, -1.0, 0.0], [2.0, 1.0, 1.5], 5), LIMITS)
    assert seen and set(seen) == {0}
