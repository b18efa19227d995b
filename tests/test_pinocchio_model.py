"""PinocchioModel: loading, perturbation, locking and the model-interface contract."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import tsmc_pin as tp


def test_loads_the_paper_arm(paper_pinocchio: tp.PinocchioModel) -> None:
    assert (paper_pinocchio.nq, paper_pinocchio.nv) == (3, 3)
    assert paper_pinocchio.joint_names == ("joint1", "joint2", "joint3")
    assert paper_pinocchio.body_names == ("link1", "link2", "link3")
    np.testing.assert_array_equal(paper_pinocchio.masses, [0.5, 1.0, 0.2])
    lower, upper = paper_pinocchio.position_limits
    np.testing.assert_allclose(lower, -np.pi)
    np.testing.assert_allclose(upper, np.pi)
    np.testing.assert_array_equal(paper_pinocchio.effort_limits, [200, 200, 200])
    assert paper_pinocchio.end_effector_frame() == "tip"


def test_methods_return_fresh_arrays(paper_pinocchio: tp.PinocchioModel) -> None:
    q = np.array([0.1, 0.2, 0.3])
    first = paper_pinocchio.mass_matrix(q)
    kept = first.copy()
    paper_pinocchio.mass_matrix(np.array([1.0, -1.0, 2.0]))
    np.testing.assert_array_equal(first, kept)


def test_nonlinear_effects_is_coriolis_plus_gravity(
    paper_pinocchio: tp.PinocchioModel, rng: np.random.Generator
) -> None:
    for _ in range(20):
        q = rng.uniform(-3, 3, 3)
        v = rng.uniform(-10, 10, 3)
        np.testing.assert_allclose(
            paper_pinocchio.nonlinear_effects(q, v),
            paper_pinocchio.coriolis(q, v) + paper_pinocchio.gravity(q),
            atol=1e-12,
        )
        np.testing.assert_allclose(
            paper_pinocchio.coriolis_matrix(q, v) @ v, paper_pinocchio.coriolis(q, v), atol=1e-12
        )


def test_mass_scale_per_link_keeps_rotational_inertia(paper_pinocchio: tp.PinocchioModel) -> None:
    scaled = paper_pinocchio.with_mass_scale([1.1, 1.0, 0.9])
    np.testing.assert_allclose(scaled.masses, [0.55, 1.0, 0.18])
    for original, perturbed in zip(paper_pinocchio.model.inertias, scaled.model.inertias):
        np.testing.assert_array_equal(original.inertia, perturbed.inertia)
        np.testing.assert_array_equal(original.lever, perturbed.lever)
    # The original is untouched.
    np.testing.assert_array_equal(paper_pinocchio.masses, [0.5, 1.0, 0.2])


def test_locked_joint_reduces_the_model(paper_pinocchio: tp.PinocchioModel) -> None:
    reduced = paper_pinocchio.locked({"joint3": 0.5})
    assert reduced.joint_names == ("joint1", "joint2")
    q = np.array([0.2, -0.3])
    full_q = np.array([0.2, -0.3, 0.5])
    np.testing.assert_allclose(
        reduced.frame_position(q, "tip"), paper_pinocchio.frame_position(full_q, "tip"), atol=1e-15
    )
    np.testing.assert_allclose(reduced.gravity(q), paper_pinocchio.gravity(full_q)[:2], atol=1e-13)


def test_from_urdf_locks_joints() -> None:
    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF, locked_joints={"joint2": 0.0})
    assert model.joint_names == ("joint1", "joint3")
    assert model.locked_joints == {"joint2": 0.0}


def test_locking_an_unknown_joint_is_refused() -> None:
    with pytest.raises(tp.UrdfError, match="no joint of that name"):
        tp.PinocchioModel.from_urdf(tp.PAPER_URDF, locked_joints={"elbow": 0.0})


def test_locking_every_joint_is_refused(paper_pinocchio: tp.PinocchioModel) -> None:
    with pytest.raises(tp.ParameterError, match="at least one joint"):
        paper_pinocchio.locked({"joint1": 0, "joint2": 0, "joint3": 0})


def test_a_joint_that_moves_no_mass_is_refused(tmp_path: Path) -> None:
    text = tp.PAPER_URDF.read_text()
    start = text.index('<link name="link3">')
    end = text.index("</link>", start)
    massless = text[:start] + '<link name="link3">' + text[end:]
    path = tmp_path / "massless.urdf"
    path.write_text(massless)
    with pytest.raises(tp.UrdfError, match=r"joint3.*moves no mass"):
        tp.PinocchioModel.from_urdf(path)


def test_wraps_a_pinocchio_model() -> None:
    model = tp.PinocchioModel(pin.buildSampleModelManipulator())
    assert model.nv == 6
    q = model.neutral()
    assert model.mass_matrix(q).shape == (6, 6)
    np.testing.assert_allclose(model.difference(q, model.integrate(q, np.ones(6))), np.ones(6))


def test_state_size_check(paper_pinocchio: tp.PinocchioModel) -> None:
    with pytest.raises(tp.ModelError, match="q has shape"):
        paper_pinocchio.check_state(np.zeros(2))
    with pytest.raises(tp.ModelError, match="v has shape"):
        paper_pinocchio.check_state(np.zeros(3), np.zeros(4))
