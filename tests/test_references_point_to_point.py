"""Point-to-point moves: synchronised, as short as the limits allow, quintic or trapezoidal."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _references import READY, panda

import tsmc_pin as tp
from tsmc_pin.references import JointLimits, PointToPoint
from tsmc_pin.references.point_to_point import shortest_duration


def _limits(n: int = 3) -> JointLimits:
    return JointLimits(
        lower=np.full(n, -3.0),
        upper=np.full(n, 3.0),
        velocity=np.array([1.0, 2.0, 0.5])[:n],
        acceleration=np.array([2.0, 1.0, 4.0])[:n],
        jerk=np.full(n, 50.0),
    )


@pytest.mark.parametrize("profile", ["quintic", "trapezoidal"])
def test_random_moves_meet_a_limit_exactly_and_never_exceed_one(profile, rng) -> None:
    limits = _limits()
    for _ in range(20):
        start, target = rng.uniform(-2.5, 2.5, (2, 3))
        move = PointToPoint(start, target, limits, profile=profile)
        t = np.linspace(0, move.duration, 20001)
        x, v, a = move.sample(t)
        speed = np.max(np.abs(v) / limits.velocity)
        accel = np.max(np.abs(a) / limits.acceleration)
        assert speed <= 1 + 1e-12 and accel <= 1 + 1e-12
        # The shortest move: one of the two limits is reached (to the sampling's resolution).
        assert max(speed, accel) > 1 - 1e-3
        np.testing.assert_allclose(x[0], start, atol=1e-15)
        np.testing.assert_allclose(x[-1], target, atol=1e-12)


@pytest.mark.parametrize("profile", ["quintic", "trapezoidal"])
def test_every_joint_moves_on_the_same_profile_and_arrives_together(profile, rng) -> None:
    start, target = rng.uniform(-2.5, 2.5, (2, 3))
    move = PointToPoint(start, target, _limits(), profile=profile)
    t = np.linspace(0, move.duration, 501)
    x, _, _ = move.sample(t)
    share = (x - start) / (target - start)  # the normalised profile s(t) of each joint
    np.testing.assert_allclose(share, share[:, :1].repeat(3, axis=1), atol=1e-12)
    assert np.all(np.diff(share[:, 0]) >= 0)  # monotone: no overshoot, so within the limits


def test_shortest_durations_follow_the_closed_forms() -> None:
    limits = _limits(1)
    # quintic: max(15/8 D/v, sqrt(10/sqrt(3) D/a)); trapezoid: D/v + v/a, or 2 sqrt(D/a).
    assert shortest_duration("quintic", limits, np.array([2.0])) == pytest.approx(
        max(15 / 8 * 2.0, math.sqrt(10 / math.sqrt(3) * 1.0))
    )
    assert shortest_duration("trapezoidal", limits, np.array([2.0])) == pytest.approx(2.0 + 0.5)
    assert shortest_duration("trapezoidal", limits, np.array([0.2])) == pytest.approx(
        2 * math.sqrt(0.1)
    )
    assert shortest_duration("quintic", limits, np.array([0.0])) == 0.0


def test_a_longer_duration_is_kept_and_a_shorter_one_refused() -> None:
    limits = _limits()
    start, target = np.zeros(3), np.array([1.0, -0.5, 0.25])
    shortest = PointToPoint(start, target, limits, profile="trapezoidal").duration
    slow = PointToPoint(start, target, limits, profile="trapezoidal", end_time=3 * shortest)
    assert slow.duration == 3 * shortest
    assert slow.blend == pytest.approx(slow.duration / 3)  # lspb's default when allowed
    with pytest.raises(tp.ParameterError, match=r"end_time = .* expected >= .* s, the shortest"):
        PointToPoint(start, target, limits, end_time=0.5 * shortest)


def test_the_trapezoid_jumps_in_acceleration_and_the_quintic_does_not() -> None:
    limits = _limits()
    start, target = np.zeros(3), np.array([1.0, -0.5, 0.25])
    h = 1e-7
    for profile, jumps in (("trapezoidal", True), ("quintic", False)):
        move = PointToPoint(start, target, limits, profile=profile, end_time=4.0)
        t = np.linspace(0, 4.0, 4001)
        _, _, a = move.sample(t)
        _, _, a_next = move.sample(t + h)
        largest_step = np.max(np.abs(a_next - a))
        assert (largest_step > 0.1) == jumps, profile
        np.testing.assert_array_equal(move.sample(np.array([0.0, 4.0]))[1], 0.0)
    # The quintic also starts and stops with zero acceleration.
    quintic = PointToPoint(start, target, limits, end_time=4.0)
    np.testing.assert_allclose(quintic.sample(np.array([0.0, 4.0]))[2], 0.0, atol=1e-15)


def test_positions_outside_the_limits_are_refused_naming_the_joint() -> None:
    limits = JointLimits.from_model(panda())
    target = READY.copy()
    target[3] = 0.5  # panda_joint4 is in [-3.0718, -0.0698]
    with pytest.raises(tp.ParameterError, match=r"target of joint panda_joint4 = 0.5 .*-3.0718"):
        PointToPoint(READY, target, limits)
    with pytest.raises(tp.ParameterError, match="profile"):
        PointToPoint(READY, READY, limits, profile="cubic")  # type: ignore[arg-type]
    with pytest.raises(tp.ParameterError, match="start"):
        PointToPoint(READY[:3], READY, limits)


def test_limits_come_from_the_urdf_scaled() -> None:
    model = panda()
    limits = JointLimits.from_model(model, velocity_scale=1.0, acceleration_scale=0.5)
    np.testing.assert_allclose(limits.velocity, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(limits.acceleration, limits.velocity / 0.5 * 0.5)
    given = JointLimits.from_model(model, velocity=1.0, acceleration=[3.0] * 7, jerk_scale=1.0)
    np.testing.assert_allclose(given.velocity, 0.5)
    np.testing.assert_allclose(given.acceleration, 1.5)
    np.testing.assert_allclose(given.jerk, 3.0 / 0.1)
    with pytest.raises(tp.ParameterError, match="velocity_scale"):
        JointLimits.from_model(model, velocity_scale=1.5)
    with pytest.raises(tp.ParameterError, match="acceleration"):
        JointLimits.from_model(model, acceleration=-1.0)
    # The paper's closed form has no speed limits: the fallback, 1 rad/s.
    paper = JointLimits.from_model(tp.PaperModel("corrected"), velocity_scale=1.0)
    np.testing.assert_allclose(paper.velocity, 1.0)
    np.testing.assert_array_equal(paper.centre(), 0.0)


def test_the_move_runs_on_the_paper_model_too() -> None:
    model = tp.PaperModel("corrected")
    move = PointToPoint([0, 0, 0], [0.5, -0.2, 0.1], JointLimits.from_model(model))
    controller = tp.controllers.controller_spec("tsmc").build(model, arm=True)
    result = tp.simulate(model, controller, move, move.duration)
    assert np.abs(result.e).max() < 1e-3
