"""Table I lives once in PaperParameters; the shipped URDF must hold exactly those numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin.descriptions import load_yourdfpy

TABLE_I = {
    "L1": 0.5,
    "L2": 0.5,
    "Lc1": 0.25,
    "Lc2": 0.35,
    "Lc3": 0.15,
    "J1": 0.12,
    "J2": 0.25,
    "J3": 0.3,
    "m1": 0.5,
    "m2": 1.0,
    "m3": 0.2,
    "g": 9.81,
}


def test_parameters_are_table_one() -> None:
    params = tp.PaperParameters()
    for name, value in TABLE_I.items():
        assert getattr(params, name) == value, name
    assert params.L3 == 0.3  # our choice: puts Lc3 at the middle of link 3


def test_urdf_holds_table_one() -> None:
    params = tp.PaperParameters()
    robot = load_yourdfpy(tp.PAPER_URDF)
    assert robot.actuated_joint_names == ["joint1", "joint2", "joint3"]
    links = [robot.link_map[f"link{i}"] for i in (1, 2, 3)]
    for i, link in enumerate(links):
        assert link.inertial.mass == params.masses[i]
        np.testing.assert_array_equal(link.inertial.origin[:3, 3], [params.com_distances[i], 0, 0])
        np.testing.assert_array_equal(link.inertial.origin[:3, :3], np.eye(3))
        # J_i about the centre of mass, about the joint axis (y).
        assert link.inertial.inertia[1, 1] == params.inertias[i]
        off_diagonal = link.inertial.inertia - np.diag(np.diag(link.inertial.inertia))
        assert not off_diagonal.any()
    joints = [robot.joint_map[f"joint{i}"] for i in (1, 2, 3)]
    offsets = [0.0, params.L1, params.L2]
    for joint, offset in zip(joints, offsets):
        assert joint.type == "revolute"
        np.testing.assert_array_equal(joint.axis, [0, -1, 0])
        np.testing.assert_array_equal(joint.origin[:3, 3], [offset, 0, 0])
        np.testing.assert_array_equal(joint.origin[:3, :3], np.eye(3))
    tip = robot.joint_map["tip_joint"]
    np.testing.assert_array_equal(tip.origin[:3, 3], [params.L3, 0, 0])


def test_gravity_has_the_paper_form(paper_pinocchio: tp.PinocchioModel) -> None:
    """With Pinocchio's default gravity, G1 = k1 cos q1 + k2 cos(q1+q2) + k3 cos(q1+q2+q3)."""
    p = tp.PaperParameters()
    k1 = (p.m1 * p.Lc1 + p.m2 * p.L1 + p.m3 * p.L1) * p.g
    k2 = (p.m2 * p.Lc2 + p.m3 * p.L2) * p.g
    k3 = p.m3 * p.Lc3 * p.g
    np.testing.assert_array_equal(paper_pinocchio.model.gravity.linear, [0, 0, -p.g])
    for q in ([0.0, 0.0, 0.0], [0.4, -1.1, 2.0], [math.pi / 2, 0.0, 0.0]):
        c = np.cos(np.cumsum(q))
        expected = [k1 * c[0] + k2 * c[1] + k3 * c[2], k2 * c[1] + k3 * c[2], k3 * c[2]]
        np.testing.assert_allclose(paper_pinocchio.gravity(np.array(q)), expected, atol=1e-13)


@pytest.mark.parametrize("name", ["L1", "Lc2", "J3", "m1", "g"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_parameters_refuse_nonpositive_or_nonfinite(name: str, value: float) -> None:
    with pytest.raises(tp.ParameterError, match=name):
        tp.PaperParameters(**{name: value})


def test_mass_scale_keeps_inertias() -> None:
    scaled = tp.PaperParameters().with_mass_scale(1.1, 0.9, 1.0)
    assert scaled.masses == pytest.approx((0.55, 0.9, 0.2))
    assert scaled.inertias == tp.PaperParameters().inertias


def test_paper_urdf_ships_with_the_package() -> None:
    assert tp.PAPER_URDF.is_file()
    assert tp.PAPER_URDF.name == "planar_3dof.urdf"
    assert tp.PAPER_URDF.parent == tp.urdf_dir()
