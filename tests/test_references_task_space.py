"""Task-space references: straight lines and slerp of a frame, by IK (pink), refused if
out of reach; and the task-space error of a run."""

from __future__ import annotations

import pickle

import numpy as np
import pinocchio as pin
import pytest
from _references import READY, panda

import tsmc_pin as tp
from tsmc_pin.references import TaskSpaceReference, build_reference, task_space_error
from tsmc_pin.references.task_space import frame_path

TARGETS = [[0.55, 0.1, 0.35], [0.5, -0.12, 0.45], [0.45, 0.0, 0.3]]
ORIENTATIONS = [[np.pi, 0.0, 0.3], [np.pi, 0.25, 0.0], [np.pi - 0.2, 0.0, -0.3]]


@pytest.fixture(scope="module")
def posed() -> TaskSpaceReference:
    return TaskSpaceReference(
        panda(), TARGETS, orientations=ORIENTATIONS, start=READY, linear_speed=0.2
    )


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([np.linalg.norm(pin.log3(x.T @ y)) for x, y in zip(a, b)])


def test_the_frame_follows_the_straight_lines_and_the_slerp(posed) -> None:
    model = panda()
    t = np.arange(0.0, posed.duration, 1e-3)
    x, _, _ = posed.sample(t)
    actual, rotations = frame_path(model, x, posed.frame)  # revolute joints: q = x
    desired, wanted = posed.tool_path(t)
    # The joint spline through IK solutions every 10 ms stays on the Cartesian path.
    assert np.linalg.norm(actual - desired, axis=1).max() < 1e-6
    assert _angle(rotations, wanted).max() < 1e-5
    # The desired path is a straight line per segment, and the targets are reached.
    for segment, target, rpy in zip(posed.segments, TARGETS, ORIENTATIONS):
        inside = (t >= segment.t0) & (t <= segment.t0 + segment.duration)
        p = desired[inside]
        direction = (segment.p1 - segment.p0) / np.linalg.norm(segment.p1 - segment.p0)
        off_line = (p - segment.p0) - np.outer((p - segment.p0) @ direction, direction)
        assert np.abs(off_line).max() < 1e-12
        end_x = posed.sample(np.array([segment.t0 + segment.duration]))[0]
        end_p, end_R = frame_path(model, end_x, posed.frame)
        np.testing.assert_allclose(end_p[0], target, atol=2e-7)
        assert _angle(end_R, pin.rpy.rpyToMatrix(*rpy)[None])[0] < 2e-6


def test_joint_velocity_and_acceleration_within_the_limits_after_slowing_down() -> None:
    model = panda()
    fast = TaskSpaceReference(model, TARGETS, start=READY, linear_speed=2.0)
    slow = TaskSpaceReference(model, TARGETS, start=READY, linear_speed=0.05)
    t = np.linspace(0, fast.duration, 20001)
    _, v, a = fast.sample(t)
    assert np.all(np.abs(v) <= fast.limits.velocity * (1 + 1e-3))
    assert np.all(np.abs(a) <= fast.limits.acceleration * (1 + 1e-3))
    # 2 m/s would be 0.26 s a segment: the joint limits stretch it; at 0.05 m/s they do not.
    assert fast.duration > 3 * len(TARGETS) * 15 / 8 * 0.25 / 2.0
    lengths = np.linalg.norm(np.diff([slow.tool_path(0.0)[0][0], *TARGETS], axis=0), axis=1)
    np.testing.assert_allclose(
        [s.duration for s in slow.segments], 15 / 8 * lengths / 0.05, rtol=1e-12
    )


def test_unreachable_targets_are_refused_with_the_distance() -> None:
    model = panda()
    with pytest.raises(tp.UnreachableTarget) as caught:
        TaskSpaceReference(model, [[1.5, 0.0, 0.5]], start=READY, orientation="free")
    error = caught.value
    assert error.frame == "panda_tcp" and error.angle is None
    # The distance it reports is the shortest: no closer than 20000 random configurations.
    inner = model.model
    q = np.random.default_rng(0).uniform(
        inner.lowerPositionLimit, inner.upperPositionLimit, (20000, model.nq)
    )
    nearest = np.linalg.norm(frame_path(model, q, "panda_tcp")[0] - [1.5, 0.0, 0.5], axis=1)
    assert 0.5 < error.distance <= nearest.min() + 1e-9
    assert str(error).startswith("frame 'panda_tcp' cannot reach target 0 at [1.5 0. 0.5] m")
    assert isinstance(error, tp.ParameterError) and "\n" not in str(error)
    copy = pickle.loads(pickle.dumps(error))
    assert str(copy) == str(error) and copy.distance == error.distance
    # A line between two reachable points that runs into a joint limit on its way.
    with pytest.raises(tp.UnreachableTarget, match=r"% along the line to target 1"):
        TaskSpaceReference(model, [[-0.3, 0.4, 0.4], [-0.3, -0.4, 0.4]], start=READY)


def test_free_orientation_reaches_what_held_orientation_cannot() -> None:
    model = panda()
    with pytest.raises(tp.UnreachableTarget, match="rad short"):
        TaskSpaceReference(model, [[0.0, 0.0, 0.9]], start=READY)
    free = TaskSpaceReference(model, [[0.0, 0.0, 0.9]], start=READY, orientation="free")
    end = frame_path(model, free.sample(np.array([free.duration]))[0], free.frame)[0][0]
    np.testing.assert_allclose(end, [0.0, 0.0, 0.9], atol=2e-7)


def test_bad_frames_models_and_values_are_refused() -> None:
    model = panda()
    with pytest.raises(tp.ParameterError, match=r"frame = 'gripper' .* a frame of the model"):
        TaskSpaceReference(model, TARGETS, frame="gripper")
    with pytest.raises(tp.ParameterError, match="PinocchioModel"):
        TaskSpaceReference(tp.PaperModel("corrected"), TARGETS)
    with pytest.raises(tp.ParameterError, match="one per position"):
        TaskSpaceReference(model, TARGETS, orientations=ORIENTATIONS[:2])
    with pytest.raises(tp.ParameterError, match="3 numbers"):
        TaskSpaceReference(model, [[0.5, 0.0]])
    with pytest.raises(tp.ParameterError, match="linear_speed"):
        TaskSpaceReference(model, TARGETS, linear_speed=0.0)


def test_another_frame_can_be_moved() -> None:
    model = panda()
    reference = TaskSpaceReference(
        model, [[0.4, 0.1, 0.5]], frame="panda_link7", start=READY, orientation="free"
    )
    end = frame_path(model, reference.sample(np.array([reference.duration]))[0], "panda_link7")
    np.testing.assert_allclose(end[0][0], [0.4, 0.1, 0.5], atol=2e-7)


def test_task_space_error_of_a_run(posed) -> None:
    model = panda()
    controller = tp.controllers.controller_spec("tsmc").build(model, arm=True)
    plant = model.with_mass_scale(1.1)
    result = tp.simulate(plant, controller, posed, posed.duration, noise=1e-4, seed=0)
    error = task_space_error(result, model, reference=posed)
    rows = [0, len(result.t) // 3, len(result.t) - 1]
    for k in rows:
        actual = model.frame_position(result.q[k], "panda_tcp")
        desired = posed.tool_path(result.t[k])[0][0]
        assert error.position[k] == pytest.approx(np.linalg.norm(actual - desired), abs=1e-12)
    summary = error.summary()
    # The joint errors of a +10 % mass run are a few 1e-3 rad: a few mm at the tool.
    assert 1e-5 < summary["position_max"] < 1e-2
    assert 0 < summary["position_rms"] < summary["position_max"]
    assert 0 < summary["orientation_max"] < 2e-2
    # Without the reference: the frame at q_ref, the same to the IK's tolerance.
    plain = task_space_error(result, model)
    np.testing.assert_allclose(plain.position, error.position, atol=2e-6)


def test_built_from_a_table() -> None:
    reference = build_reference(
        panda(),
        {
            "kind": "task-space",
            "positions": [TARGETS[0]],
            "start": list(READY),
            "orientation": "free",
            "ik_step": 0.02,
        },
    )
    assert isinstance(reference, TaskSpaceReference) and reference.free


def test_continuous_joints_are_unwrapped_in_tangent_coordinates() -> None:
    # The UR-like arm: wrist joints continuous (nq = 8, nv = 6); turning the tool by 3 rad
    # moves the last joint across +-pi, which the tangent coordinates follow without a jump.
    model = tp.PinocchioModel.from_urdf(
        tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "ur_like.urdf"
    )
    assert (model.nq, model.nv) == (8, 6)
    start = np.array([0.0, -1.2, 1.5, -1.8, -1.57, 0.0])
    p0 = model.frame_position(model.configuration(start), model.end_effector_frame())
    reference = TaskSpaceReference(
        model,
        [p0 + np.array([0.1, 0.1, 0.0]), p0],
        orientations=[[np.pi, 0.0, 0.0], [np.pi, 0.0, 3.0]],
        start=start,
        angular_speed=1.0,
    )
    t = np.arange(0.0, reference.duration, 1e-3)
    x = reference.sample(t)[0]
    assert np.abs(np.diff(x, axis=0)).max() < 5e-3  # no 2 pi jump
    q = np.array([model.configuration(row) for row in x])
    actual, _ = frame_path(model, q, reference.frame)
    assert np.linalg.norm(actual - reference.tool_path(t)[0], axis=1).max() < 1e-6
    controller = tp.controllers.controller_spec("tsmc").build(model, arm=True)
    result = tp.simulate(model, controller, reference, 2.0)
    assert task_space_error(result, model, reference=reference).summary()["position_max"] < 1e-5
