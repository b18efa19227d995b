"""Two terms the verification's term scales missed, each found by hypothesis in the full suite.

* Pinocchio's ``computeRNEADerivatives`` and ``computeCoriolisMatrix`` express every motion
  and force at the world origin, so their rounding grows with the arm's distance from it, not
  only with the levers between the joints and the bodies. Without the shift a revolute arm
  mounted 1000 m from the origin failed Property II (3.1 times its tolerance), and so did a
  2-link chain whose revolute body sits on its joint, carried off the origin by a prismatic
  joint (1.17 times).
* The bias force's moment v × m v at a body's frame is zero but rounded, ~ε m V²: a light
  body on its revolute joint, carried fast by a prismatic joint, failed the ABA vs CRBA check
  (1.22 times), since every other term of its joint is ~1e-5 of it.

(Which examples hypothesis draws depends on the modules loaded: it mixes the constants of
every non-test module in ``sys.modules`` into its choices, ``derandomize`` or not; so these
arms showed up in the full suite only.)
"""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest

import tsmc_pin as tp

verify_module = importlib.import_module("tsmc_pin.experiments.verification")

PROPERTY_II = "Property II: Ṁ - 2C skew-symmetric (Ṁ from RNEA derivatives)"

#: The examples hypothesis shrank to: every lever from a joint to a body is zero.
CARRIED_OFF = """<?xml version="1.0"?>
<robot name="scaled">
<link name="l0"/>
<link name="l1"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.125" ixy="0" ixz="0" iyy="0.125" iyz="0" izz="0.25"/></inertial></link>
<joint name="j1" type="prismatic"><parent link="l0"/><child link="l1"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="AXIS"/><limit lower="-0.5" upper="0.5" effort="1e12" velocity="1"/></joint>
<link name="l2"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.0625" ixy="0" ixz="0" iyy="0.0625" iyz="0" izz="0.0625"/></inertial></link>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2.5" upper="2.5" effort="1e12" velocity="5"/></joint>
</robot>"""  # noqa: E501


#: A light body (55 g) on its revolute joint, carried by a prismatic joint along y.
CARRIED_FAST = CARRIED_OFF.replace("AXIS", "0 1 0").replace(
    '<mass value="1"/><inertia ixx="0.0625" ixy="0" ixz="0" iyy="0.0625" iyz="0" izz="0.0625"/>',
    '<mass value="0.0546875"/><inertia ixx="0.0078125" ixy="0" ixz="0" iyy="0.0078125" iyz="0"'
    ' izz="0.0078125"/>',
).replace('<origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>',
          '<origin xyz="0 0 0" rpy="0 0 1"/><axis xyz="0 0 1"/>')  # fmt: skip


def _mounted(distance: float, first: str) -> str:
    """A 3-joint arm of ~0.1 m links whose first joint is ``distance`` m from the origin."""
    parts = ['<?xml version="1.0"?>', '<robot name="mounted">', '<link name="l0"/>']
    kinds = (first, "revolute", "revolute")
    for i, (kind, axis) in enumerate(zip(kinds, ("0 0 1", "0 1 0", "1 0 0")), start=1):
        xyz = f"{distance!r} 0 0" if i == 1 else "0.05 0.02 0.01"
        limit = "-0.5" if kind == "prismatic" else "-2.5"
        parts.append(
            f'<link name="l{i}"><inertial><origin xyz="0.02 0.01 0.03"/><mass value="1"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.025"/></inertial>'
            "</link>"
        )
        parts.append(
            f'<joint name="j{i}" type="{kind}"><parent link="l{i - 1}"/><child link="l{i}"/>'
            f'<origin xyz="{xyz}" rpy="0.3 0.2 0.1"/><axis xyz="{axis}"/>'
            f'<limit lower="{limit}" upper="{limit[1:]}" effort="1e12" velocity="5"/></joint>'
        )
    parts.append("</robot>")
    return "\n".join(parts)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    return path


def _property_two(report: tp.VerificationReport) -> tp.Check:
    return next(c for c in report.checks if c.name == PROPERTY_II)


def test_a_body_carried_off_the_origin_by_a_prismatic_joint_passes(tmp_path: Path) -> None:
    path = _write(tmp_path, CARRIED_OFF.replace("AXIS", "0.125 0.125 0.125"))
    report = tp.verify(path, samples=20, seed=2)
    assert [c.name for c in report.checks if not c.passed] == []
    assert _property_two(report).ratio < 0.1


def test_the_axis_length_does_not_matter(tmp_path: Path) -> None:
    """urdfdom normalises the axis: (1, 1, 1) / 8 and (1, 1, 1) give the same figures."""
    figures = []
    for axis in ("0.125 0.125 0.125", "1 1 1"):
        path = _write(tmp_path, CARRIED_OFF.replace("AXIS", axis))
        check = _property_two(tp.verify(path, samples=20, seed=2))
        figures.append((check.max_abs_error, check.tolerance, check.ratio))
    assert figures[0] == figures[1]


@pytest.mark.parametrize("first", ["revolute", "prismatic"])
@pytest.mark.parametrize("distance", [0.0, 1.0, 100.0, 1e3, 1e4])
def test_an_arm_far_from_the_world_origin_passes(
    tmp_path: Path, distance: float, first: str
) -> None:
    report = tp.verify(_write(tmp_path, _mounted(distance, first)), samples=60, seed=1)
    assert [(c.name, c.ratio) for c in report.checks if not c.passed] == []


def test_the_shift_is_twice_the_path_to_a_turning_joint(tmp_path: Path) -> None:
    model = tp.PinocchioModel.from_urdf(_write(tmp_path, _mounted(100.0, "prismatic")))
    scales = verify_module.TermScales(model)
    scales.at(np.zeros(model.nq))  # the slider at 0: the second joint is 100.05... m out
    assert np.all(scales.shift[0] == 0.0)  # a sliding joint's motion has no lever
    path = 100.0 + float(np.linalg.norm([0.05, 0.02, 0.01]))
    assert scales.shift[1, 1:] == pytest.approx(2.0 * path, rel=1e-12)
    assert scales.shift[1, 0] == 0.0 and np.all(scales.shift[2, :2] == 0.0)  # not moved


@pytest.mark.parametrize("distance", [1.0, 1e3])
def test_a_coriolis_fault_still_fails_far_from_the_origin(
    tmp_path: Path, distance: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What the check can see grows with the distance, as the rounding does, linearly."""
    path = _write(tmp_path, _mounted(distance, "revolute"))
    assert _property_two(tp.verify(path, samples=30)).passed
    cmat = tp.PinocchioModel.coriolis_matrix
    fault = 1e-10 * distance

    def faulty(self: tp.PinocchioModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return cmat(self, q, v) * (1 + fault)

    monkeypatch.setattr(tp.PinocchioModel, "coriolis_matrix", faulty)
    assert not _property_two(tp.verify(path, samples=30)).passed


def test_a_light_body_carried_fast_by_a_prismatic_joint_passes(tmp_path: Path) -> None:
    report = tp.verify(_write(tmp_path, CARRIED_FAST), samples=20, seed=2)
    assert [(c.name, c.ratio) for c in report.checks if not c.passed] == []


def test_the_moment_of_the_momentum_is_a_term(tmp_path: Path) -> None:
    """C v at the revolute joint is zero exactly; Pinocchio's rounding of v × m v stays in."""
    model = tp.PinocchioModel.from_urdf(_write(tmp_path, CARRIED_FAST))
    scales = verify_module.TermScales(model)
    q_samples, v_samples = verify_module.sample_states(model, 20, 2)
    q, v = q_samples[1], v_samples[1]  # (0.31, -2.04), (6.59, -0.039): the verdict's sample
    scales.at(q)
    coriolis = model.coriolis(q, v)
    terms = scales.torque(v, np.zeros(2))
    assert coriolis[1] != 0.0  # rounded: ~2e-16 (at these q, v)
    assert abs(coriolis[1]) <= verify_module.rounding_bound(model.nv) * terms[1]
    assert terms[1] >= 0.0546875 * v[0] ** 2  # m V², V at least the slider's speed
