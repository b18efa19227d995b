"""The example arms shipped in urdf/examples: loading, model identities, FK, mimic and locks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lxml import etree

import tsmc_pin as tp
from tsmc_pin.references import arm as ref_arm
from tsmc_pin.references import checks as ref_checks
from tsmc_pin.testing import arms

EXAMPLES = tp.urdf_dir() / "examples"
PACKAGE = EXAMPLES / arms.PACKAGE
HAND_LOCK = {"panda_finger_joint1": 0.02}

#: (id, path, locked joints, nq, nv, number of continuous, number of prismatic joints)
ARMS = [
    ("planar_2dof", EXAMPLES / "planar_2dof.urdf", None, 2, 2, 0, 0),
    ("panda_like", PACKAGE / "urdf" / "panda_like.urdf", None, 7, 7, 0, 0),
    ("panda_like_hand", PACKAGE / "urdf" / "panda_like_hand.urdf", HAND_LOCK, 7, 7, 0, 0),
    ("ur_like", PACKAGE / "urdf" / "ur_like.urdf", None, 8, 6, 2, 0),
    ("scara_like", EXAMPLES / "scara_like" / "scara_like.urdf", None, 4, 4, 0, 1),
]
ARM_IDS = [arm[0] for arm in ARMS]


def test_shipped_files_match_the_generator() -> None:
    assert arms.stale_examples() == []


def test_generator_writes_the_same_files_elsewhere(tmp_path: Path) -> None:
    written = arms.write_examples(tmp_path)
    assert len(written) == len(arms.example_files())
    assert arms.stale_examples(tmp_path) == []
    (tmp_path / "planar_2dof.urdf").write_text("<robot/>")
    assert arms.stale_examples(tmp_path) == ["planar_2dof.urdf"]


@pytest.mark.parametrize(
    ("name", "path", "locked", "nq", "nv", "continuous", "prismatic"), ARMS, ids=ARM_IDS
)
def test_dof_counts_and_joint_types(
    name: str, path: Path, locked: dict | None, nq: int, nv: int, continuous: int, prismatic: int
) -> None:
    model = tp.PinocchioModel.from_urdf(path, locked_joints=locked)
    assert (model.nq, model.nv) == (nq, nv)
    types = model.joint_types
    assert sum(t.startswith("JointModelRUB") for t in types) == continuous
    assert sum(t.startswith("JointModelP") for t in types) == prismatic
    assert np.all(np.isfinite(model.effort_limits))
    assert np.all(model.masses > 0)


@pytest.mark.parametrize(("name", "path", "locked"), [a[:3] for a in ARMS], ids=ARM_IDS)
def test_model_identities_and_fk_against_yourdfpy(
    name: str, path: Path, locked: dict | None
) -> None:
    report = tp.verify(path, locked_joints=locked, samples=60, seed=3)
    names = [check.name for check in report.checks]
    assert any("FK: Pinocchio vs yourdfpy" in n for n in names)
    assert any("Property II" in n for n in names)
    failed = [(c.name, c.max_abs_error, c.tolerance) for c in report.checks if not c.passed]
    assert failed == []


@pytest.mark.parametrize("path", [a[1] for a in ARMS], ids=ARM_IDS)
def test_inertias_are_physically_valid(path: Path) -> None:
    root = etree.parse(str(path)).getroot()
    count = 0
    for inertia in root.iter("inertia"):
        i = {k: float(inertia.get(k)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        tensor = np.array(
            [
                [i["ixx"], i["ixy"], i["ixz"]],
                [i["ixy"], i["iyy"], i["iyz"]],
                [i["ixz"], i["iyz"], i["izz"]],
            ]
        )
        moments = np.linalg.eigvalsh(tensor)
        assert moments.min() > 0
        a, b, c = moments
        assert a + b >= c and b + c >= a and a + c >= b
        count += 1
    assert count >= 2


def test_fixed_tool_mass_is_merged_into_the_last_link() -> None:
    model = tp.PinocchioModel.from_urdf(PACKAGE / "urdf" / "panda_like.urdf")
    assert model.body_names[-1] == "panda_link7"
    assert model.masses[-1] == pytest.approx(0.735522 + 0.73, abs=1e-12)
    assert model.end_effector_frame() == "panda_tcp"
    # The tcp frame is 0.107 + 0.1034 m along the flange axis from joint 7.
    q = model.configuration(np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.8, 0.0]))
    placements = model.frame_placements(q)
    offset = placements["panda_tcp"][:3, 3] - placements["panda_link7"][:3, 3]
    assert np.linalg.norm(offset) == pytest.approx(0.107 + 0.1034, abs=1e-12)


def test_continuous_joints_wrap_in_the_tangent_space() -> None:
    model = tp.PinocchioModel.from_urdf(PACKAGE / "urdf" / "ur_like.urdf")
    lower, upper = model.position_limits
    assert np.isinf(lower[4:]).all() and np.isinf(upper[4:]).all()
    assert np.isfinite(lower[:4]).all()
    x = np.array([0.1, -1.0, 0.5, -1.2, 3.0, -3.0])
    q = model.configuration(x)
    assert q.shape == (8,)
    turned = model.configuration(x + np.array([0, 0, 0, 0, 2 * np.pi, -2 * np.pi]))
    np.testing.assert_allclose(model.difference(q, turned), 0.0, atol=1e-12)
    np.testing.assert_allclose(model.tangent_coordinates(q), x, atol=1e-12)


def test_prismatic_quill_carries_the_weight() -> None:
    model = tp.PinocchioModel.from_urdf(EXAMPLES / "scara_like" / "scara_like.urdf")
    g = model.gravity(model.configuration(np.array([0.3, -0.2, 0.1, 0.5])))
    # Axis -z: gravity pulls the quill and flange (1.4 kg) along the joint: tau = -m g.
    assert g[2] == pytest.approx(-(1.0 + 0.4) * 9.81, rel=1e-12)
    np.testing.assert_allclose(g[[0, 1, 3]], 0.0, atol=1e-12)


def test_hand_locks_its_gripper_with_its_mimic_joint() -> None:
    path = PACKAGE / "urdf" / "panda_like_hand.urdf"
    free = tp.PinocchioModel.from_urdf(path)  # the mimic finger follows the master finger
    assert (free.nq, free.nv) == (8, 8) and free.joint_names[-1] == "panda_finger_joint1"
    with pytest.raises(tp.UrdfError, match=r"is locked while .panda_finger_joint1. moves") as err:
        tp.PinocchioModel.from_urdf(path, locked_joints={"panda_finger_joint2": 0.01})
    assert "--lock panda_finger_joint1=" in err.value.hint
    with pytest.raises(tp.UrdfError, match=r"puts it at 0\.02"):
        tp.PinocchioModel.from_urdf(
            path, locked_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.03}
        )
    with pytest.raises(tp.ParameterError, match=r"\[0, 0.04\]"):
        tp.PinocchioModel.from_urdf(path, locked_joints={"panda_finger_joint1": 0.05})
    model = tp.PinocchioModel.from_urdf(path, locked_joints=HAND_LOCK)
    assert model.locked_joints == {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
    assert model.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert model.end_effector_frame() == "panda_hand_tcp"
    q = model.configuration(np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.8, 0.0]))
    placements = model.frame_placements(q)
    gap = placements["panda_leftfinger"][:3, 3] - placements["panda_rightfinger"][:3, 3]
    assert np.linalg.norm(gap) == pytest.approx(0.04, abs=1e-12)


def test_the_hand_without_its_fingers_is_the_arm_with_a_tool() -> None:
    arm = tp.PinocchioModel.from_urdf(PACKAGE / "urdf" / "panda_like.urdf")
    hand = tp.PinocchioModel.from_urdf(
        PACKAGE / "urdf" / "panda_like_hand.urdf", locked_joints=HAND_LOCK
    )
    q = arm.configuration(np.array([0.3, -0.4, 0.2, -2.0, 0.1, 1.5, -0.3]))
    np.testing.assert_allclose(hand.masses[-1] - arm.masses[-1], 2 * 0.015, atol=1e-12)
    np.testing.assert_allclose(
        hand.frame_position(q, "panda_hand_tcp"), arm.frame_position(q, "panda_tcp"), atol=1e-12
    )


def test_floating_base_is_refused(tmp_path: Path) -> None:
    text = arms.planar_2dof_urdf().replace(
        '<link name="base_link">',
        '<link name="world"/><joint name="float" type="floating"><parent link="world"/>'
        '<child link="base_link"/></joint><link name="base_link">',
    )
    path = tmp_path / "floating.urdf"
    path.write_text(text)
    with pytest.raises(tp.UrdfError, match="fixed-base arms only"):
        tp.PinocchioModel.from_urdf(path)


@pytest.mark.parametrize("dof", [1, 2, 7, 30])
def test_serial_chain_has_the_asked_dof(dof: int) -> None:
    model = tp.PinocchioModel(_chain_model(dof))
    assert model.nv == dof
    assert model.masses.sum() == pytest.approx(6.0)
    tip = model.frame_position(model.neutral(), "tip")
    np.testing.assert_allclose(tip, [0, 0, 1.2], atol=1e-12)


def test_serial_chain_refuses_bad_sizes() -> None:
    with pytest.raises(ValueError, match="dof >= 1"):
        arms.serial_chain_urdf(0)


def _chain_model(dof: int):
    import pinocchio as pin

    return pin.buildModelFromXML(arms.serial_chain_urdf(dof))


def test_end_effector_frame_is_found_by_name(tmp_path: Path) -> None:
    ur = tp.PinocchioModel.from_urdf(PACKAGE / "urdf" / "ur_like.urdf")
    assert ur.end_effector_frame() == "tool0"  # preferred to "flange"
    text = arms.serial_chain_urdf(3).replace(
        '<joint name="tip_joint"',
        '<joint name="ee_joint" type="fixed"><parent link="link2"/><child link="my_ee"/>'
        '</joint><link name="my_ee"/><joint name="tip_joint"',
    )
    path = tmp_path / "chain.urdf"
    path.write_text(text)
    model = tp.PinocchioModel.from_urdf(path)
    assert model.end_effector_frame() == "my_ee"
    plain = tp.PinocchioModel(_chain_model(3))
    assert plain.end_effector_frame() == "tip"


# The default simulation: default reference and gains, nominal plant, from the reference's start.


@pytest.mark.parametrize(("name", "path", "locked"), [a[:3] for a in ARMS], ids=ARM_IDS)
def test_default_simulation_tracks(name: str, path: Path, locked: dict | None) -> None:
    from tsmc_pin.controllers import TSMC
    from tsmc_pin.scenario import defaults
    from tsmc_pin.simulation import simulate

    model = tp.PinocchioModel.from_urdf(path, locked_joints=locked)
    reference = ref_arm.default_reference(model)
    assert ref_checks.reference_limit_violations(model, reference, defaults.DEFAULT_DURATION) == []
    ref_checks.check_reference_torques(model, reference, defaults.DEFAULT_DURATION)
    controller = TSMC(model, **defaults.default_gains(model))
    result = simulate(model, controller, reference, defaults.DEFAULT_DURATION)
    assert result.complete
    assert result.max_abs_error_final().max() < 1e-3
    # Within the URDF efforts, which the default reference is made to respect.
    assert np.all(result.torque_max() <= model.effort_limits)


def test_simulate_cli_on_the_gripper_arm(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    from tsmc_pin.cli import main

    urdf = str(PACKAGE / "urdf" / "panda_like_hand.urdf")
    assert main(["simulate", "--urdf", urdf, "--lock", "panda_finger_joint2=0.01"]) == 2
    assert "--lock panda_finger_joint1=" in capsys.readouterr().err
    out = tmp_path / "run.json"
    args = [
        "simulate",
        "--urdf",
        urdf,
        "--lock",
        "panda_finger_joint1=0.02",
        "--duration",
        "3",
        "--torque-limit",
        "urdf",
        "--json",
        str(out),
    ]
    assert main(args) == 0
    data = json.loads(out.read_text())
    assert (data["nq"], data["nv"]) == (7, 7)
    assert data["joint_names"][-1] == "panda_joint7"
    assert max(data["max_abs_error_final"]) < 1e-3


def test_simulate_cli_on_continuous_joints(tmp_path: Path) -> None:
    import json

    from tsmc_pin.cli import main

    out = tmp_path / "run.json"
    urdf = str(PACKAGE / "urdf" / "ur_like.urdf")
    assert main(["simulate", "--urdf", urdf, "--duration", "3", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert (data["nq"], data["nv"]) == (8, 6)
    assert max(data["max_abs_error_final"]) < 1e-3


def test_the_panda_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    import runpy

    example = Path(__file__).resolve().parent.parent / "examples" / "panda_like_tracking.py"
    runpy.run_path(str(example), run_name="__main__")
    printed = capsys.readouterr().out
    assert "verify: passed" in printed
    nominal = next(line for line in printed.splitlines() if line.startswith("nominal"))
    assert float(nominal.split()[1]) < 1e-3


def test_verify_cli_locks_the_gripper(capsys: pytest.CaptureFixture[str]) -> None:
    from tsmc_pin.cli import main

    urdf = str(PACKAGE / "urdf" / "panda_like_hand.urdf")
    assert main(["verify", "--urdf", urdf, "--samples", "20"]) == 0  # the mimic finger follows
    assert "mimic" in capsys.readouterr().out
    assert (
        main(["verify", "--urdf", urdf, "--samples", "20", "--lock", "panda_finger_joint1=0.02"])
        == 0
    )
    assert "passed: all" in capsys.readouterr().out


# Manufacturer descriptions with their own meshes, when the example-robot-data package is there
# (not a dependency; or point EXAMPLE_ROBOT_DATA_SHARE at its share/ folder).

MANUFACTURER = [
    ("panda_description/urdf/panda.urdf", {"panda_finger_joint1": 0.02}, (7, 7)),
    ("ur_description/urdf/ur5_robot.urdf", None, (6, 6)),
    ("kinova_description/robots/kinova.urdf", None, (9, 6)),
    ("xarm_description/urdf/xarm7.urdf", None, (7, 7)),
]


def _robot_data_share() -> Path | None:
    import importlib.metadata
    import os

    if os.environ.get("EXAMPLE_ROBOT_DATA_SHARE"):
        return Path(os.environ["EXAMPLE_ROBOT_DATA_SHARE"])
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    return share if share.is_dir() else None


@pytest.mark.parametrize(
    ("relative", "locked", "sizes"), MANUFACTURER, ids=[m[0].split("/")[-1] for m in MANUFACTURER]
)
def test_manufacturer_urdfs_load_verify_and_track(
    relative: str, locked: dict | None, sizes: tuple[int, int]
) -> None:
    from tsmc_pin.controllers import TSMC
    from tsmc_pin.scenario import defaults
    from tsmc_pin.simulation import simulate

    share = _robot_data_share()
    if share is None:
        pytest.skip("example-robot-data is not installed")
    path = share / "example-robot-data" / "robots" / relative
    model = tp.PinocchioModel.from_urdf(path, [share], locked)
    assert (model.nq, model.nv) == sizes
    report = tp.verify(path, package_dirs=[share], locked_joints=locked, samples=50)
    assert report.passed
    reference = ref_arm.default_reference(model)
    result = simulate(model, TSMC(model, **defaults.default_gains(model)), reference, 3.0)
    assert result.max_abs_error_final().max() < 1e-3
