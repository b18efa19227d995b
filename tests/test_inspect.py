"""``inspect_urdf`` and ``tsmc-pin inspect`` on the shipped arms and on broken ones."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import tsmc_pin as tp
from tsmc_pin.cli import main
from tsmc_pin.inspection import inspect_urdf
from tsmc_pin.testing import arms

EXAMPLES = tp.urdf_dir() / "examples"
PACKAGE = EXAMPLES / arms.PACKAGE / "urdf"


def test_ur_like_counts_and_limits() -> None:
    report = inspect_urdf(PACKAGE / "ur_like.urdf")
    assert report.ok
    assert report.counts == {"revolute": 4, "continuous": 2, "prismatic": 0, "fixed": 4, "mimic": 0}
    assert (report.nq, report.nv) == (8, 6)
    assert (report.loaded_nq, report.loaded_nv) == (8, 6)
    assert report.end_effector == "tool0" and report.root_link == "world"
    wrist = next(j for j in report.joints if j.name == "wrist_3_joint")
    assert wrist.type == "continuous" and wrist.lower is None and wrist.upper is None
    assert wrist.effort == 28.0 and wrist.axis == (0.0, 0.0, 1.0)
    elbow = next(j for j in report.joints if j.name == "elbow_joint")
    assert elbow.lower == pytest.approx(-3.141592653589793)
    assert report.total_mass == pytest.approx(4.0 + sum(arms._UR_MASS))
    assert len(report.meshes) == 14 and report.mesh_problems == []


def test_scara_prismatic_and_relative_meshes() -> None:
    report = inspect_urdf(EXAMPLES / "scara_like" / "scara_like.urdf")
    assert report.ok and report.counts["prismatic"] == 1
    quill = next(j for j in report.joints if j.type == "prismatic")
    assert (quill.lower, quill.upper, quill.effort) == (0.0, 0.2, 300.0)
    assert all(m.uri.startswith("meshes/") for m in report.meshes)


def test_gripper_mimic_follows_its_master_and_can_be_locked() -> None:
    path = PACKAGE / "panda_like_hand.urdf"
    report = inspect_urdf(path)
    assert report.loadable and report.ok
    assert report.counts["mimic"] == 1 and (report.nq, report.nv) == (9, 9)
    assert (report.loaded_nq, report.loaded_nv) == (8, 8)  # the mimic joint is no DOF
    mimic = next(j for j in report.joints if j.name == "panda_finger_joint2")
    assert mimic.mimic == "panda_finger_joint1"
    locked = inspect_urdf(path, locked_joints={"panda_finger_joint1": 0.01})
    assert locked.ok and (locked.loaded_nq, locked.loaded_nv) == (7, 7)
    assert locked.locked_joints == {"panda_finger_joint1": 0.01, "panda_finger_joint2": 0.01}
    alone = inspect_urdf(path, locked_joints={"panda_finger_joint2": 0.01})
    assert not alone.loadable and "panda_finger_joint2" in alone.problem
    assert "--lock panda_finger_joint1=" in alone.hint


def _with_missing_mesh(tmp_path: Path) -> Path:
    text = arms.planar_2dof_urdf().replace(
        '<cylinder radius="0.03" length="0.4"/>', '<mesh filename="package://gone/link1.stl"/>'
    )
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    return path


def test_missing_meshes_are_reported_not_raised(tmp_path: Path) -> None:
    report = inspect_urdf(_with_missing_mesh(tmp_path))
    assert [m.status for m in report.mesh_problems] == ["missing", "missing"]
    assert report.mesh_problems[0].link == "link1"
    assert not report.ok
    assert report.nv == 2  # the rest is still read


def test_cli_prints_the_tables_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "inspect.json"
    urdf = PACKAGE / "panda_like.urdf"
    assert main(["inspect", "--urdf", str(urdf), "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "panda_joint4" in printed and "-3.0718" in printed
    assert "nq = 7, nv = 7" in printed and "'panda_tcp'" in printed
    data = json.loads(out.read_text())
    assert data["ok"] is True and data["counts"]["revolute"] == 7
    assert len(data["joints"]) == 11 and data["missing_meshes"] == []


def test_cli_lock_and_exit_status(capsys: pytest.CaptureFixture[str]) -> None:
    urdf = str(PACKAGE / "panda_like_hand.urdf")
    assert main(["inspect", "--urdf", urdf, "--lock", "panda_finger_joint2=0.02"]) == 1
    assert "cannot simulate it" in capsys.readouterr().out
    assert main(["inspect", "--urdf", urdf, "--lock", "panda_finger_joint1=0.02"]) == 0
    assert "panda_finger_joint2=0.02 locked" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", "--urdf", urdf, "--lock", "panda_finger_joint1"])
    assert exit_info.value.code == 2
    assert "NAME=VALUE" in capsys.readouterr().err


def test_cli_missing_mesh_exits_one_with_a_hint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["inspect", "--urdf", str(_with_missing_mesh(tmp_path))]) == 1
    printed = capsys.readouterr().out
    assert "2 missing or refused" in printed and "--package-dir" in printed


def test_cli_refuses_unreadable_urdfs_and_lists_broken_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["inspect", "--urdf", str(tmp_path / "none.urdf")]) == 2
    assert "no such file" in capsys.readouterr().err
    floating = tmp_path / "floating.urdf"
    floating.write_text(
        arms.planar_2dof_urdf().replace(
            '<link name="base_link">',
            '<link name="world"/><joint name="float" type="floating"><parent link="world"/>'
            '<child link="base_link"/></joint><link name="base_link">',
        )
    )
    assert main(["inspect", "--urdf", str(floating)]) == 1  # read, listed, not loadable
    printed = capsys.readouterr().out
    assert "fixed-base" in printed and "base_link" in printed
