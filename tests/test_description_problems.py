"""Every problem of a description at once, in the same order in every command (issue 11.8).

``inspect`` lists the joints and links of a broken URDF and all its problems, exits 1 (2 only
when the file cannot be read); the loaders raise all of them in one line, in that order; a zero
effort is named as such; placeholder inertials are warned about.
"""

from __future__ import annotations

import logging
import pickle
from pathlib import Path

import pytest

import tsmc_pin as tp
from tsmc_pin.cli import main
from tsmc_pin.inspection import inspect_urdf
from tsmc_pin.testing import arms

LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="1"/>'


def _link(name: str, mass: str = "1", ixx: str = "0.1") -> str:
    return (
        f'<link name="{name}"><inertial><origin xyz="0.1 0 0"/><mass value="{mass}"/>'
        f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>'
    )


def _joint(name: str, parent: str, child: str, extra: str = LIMIT) -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<axis xyz="0 0 1"/>{extra}</joint>'
    )


def broken_urdf() -> str:
    """Three problems, in file order: j1 has no effort, l2 a negative mass, and (with
    ``--lock j3=...``) the mimic joint j3 is locked while its master j2 moves."""
    return (
        '<robot name="broken"><link name="base"/>'
        + _link("l1")
        + _link("l2", mass="-2")
        + _link("l3")
        + _joint("j1", "base", "l1", '<limit lower="-1" upper="1" velocity="1"/>')
        + _joint("j2", "l1", "l2")
        + _joint("j3", "l2", "l3", LIMIT + '<mimic joint="j2"/>')
        + "</robot>"
    )


EXPECTED = [
    "the <limit> of joint 'j1' has no effort",
    "<mass value=\"-2\"> of link 'l2' is negative",
    "joint 'j3' mimics 'j2' and is locked while 'j2' moves",
]


@pytest.fixture()
def broken(tmp_path: Path) -> Path:
    path = tmp_path / "broken.urdf"
    path.write_text(broken_urdf())
    return path


def _in_order(reasons: list[str]) -> None:
    assert len(reasons) == len(EXPECTED)
    for reason, expected in zip(reasons, EXPECTED):
        assert expected in reason


def test_inspect_lists_the_arm_and_every_problem_in_order(broken: Path) -> None:
    report = inspect_urdf(broken, locked_joints={"j3": 0.1})
    assert not report.loadable and not report.ok
    assert [j.name for j in report.joints] == ["j1", "j2", "j3"]
    assert [link.name for link in report.links] == ["base", "l1", "l2", "l3"]
    assert report.joints[0].effort is None and report.joints[2].mimic == "j2"
    _in_order([str(p["reason"]) for p in report.problems])
    assert report.problem.startswith("3 problems: ")
    assert report.to_dict()["problems"] == report.problems


def test_the_loaders_raise_the_same_problems_in_the_same_order(broken: Path) -> None:
    with pytest.raises(tp.UrdfProblems) as raised:
        tp.PinocchioModel.from_urdf(broken, locked_joints={"j3": 0.1})
    _in_order([p.reason for p in raised.value.problems])
    assert raised.value.reason.startswith("3 problems: " + EXPECTED[0])
    assert "--lock j2=" in str(raised.value.hint)
    copy = pickle.loads(pickle.dumps(raised.value))  # sweeps send errors between processes
    assert copy.reason == raised.value.reason and len(copy.problems) == 3
    assert isinstance(raised.value, tp.UrdfError) and isinstance(raised.value, ValueError)


def test_inspect_exits_1_with_the_tables_simulate_exits_2_with_one_line(
    broken: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["inspect", "--urdf", str(broken), "--lock", "j3=0.1"]) == 1
    out = capsys.readouterr().out
    assert "Joints (3:" in out and "Links (4," in out  # the tables are printed
    assert "(3 problems):" in out
    positions = [out.index(expected) for expected in EXPECTED]
    assert positions == sorted(positions)
    assert main(["simulate", "--urdf", str(broken), "--lock", "j3=0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("tsmc-pin: error: ") and "3 problems: " in err[0]
    positions = [err[0].index(expected) for expected in EXPECTED]
    assert positions == sorted(positions)
    assert all(line.startswith("hint: ") for line in err[1:])


def test_inspect_exits_2_only_when_the_file_cannot_be_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "truncated.urdf"
    broken.write_text(broken_urdf()[:-20])
    assert main(["inspect", "--urdf", str(broken)]) == 2
    assert "not well-formed XML" in capsys.readouterr().err
    two_roots = tmp_path / "two_roots.urdf"
    two_roots.write_text(broken_urdf().replace("</robot>", '<link name="stray"/></robot>'))
    assert main(["inspect", "--urdf", str(two_roots)]) == 1
    out = capsys.readouterr().out
    assert "root links ('base', 'stray')" in out and EXPECTED[0] in out


def test_many_problems_are_counted_in_one_line(tmp_path: Path) -> None:
    links = "".join(_link(f"l{i}", mass="-1") for i in range(1, 9))
    joints = "".join(
        _joint(f"j{i}", f"l{i - 1}" if i > 1 else "base", f"l{i}") for i in range(1, 9)
    )
    path = tmp_path / "many.urdf"
    path.write_text(f'<robot name="many"><link name="base"/>{links}{joints}</robot>')
    with pytest.raises(tp.UrdfProblems) as raised:
        tp.PinocchioModel.from_urdf(path)
    assert len(raised.value.problems) == 8
    assert raised.value.reason.startswith("8 problems: ")
    assert "; and 3 more (tsmc-pin inspect lists them all)" in raised.value.reason
    assert len(inspect_urdf(path).problems) == 8


def test_a_zero_effort_is_named_as_such(tmp_path: Path) -> None:
    path = tmp_path / "zero.urdf"
    path.write_text(arms.planar_2dof_urdf().replace('effort="', 'effort="0" x="', 1))
    model = tp.PinocchioModel.from_urdf(path)
    assert model.effort_limits[0] == 0.0  # the URDF's value, not "unknown"
    with pytest.raises(tp.ModelError) as raised:
        tp.torque_limits_from_urdf(model)
    assert 'a zero effort limit (effort="0")' in raised.value.reason
    assert "no effort limit in" not in raised.value.reason
    assert any('effort="0"' in note for note in inspect_urdf(path).notes)
    continuous = tp.PinocchioModel.from_urdf(
        tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "ur_like.urdf"
    )
    assert tp.torque_limits_from_urdf(continuous).min() > 0


def placeholder_urdf(n: int = 4) -> str:
    """A chain whose every link has mass 1 and a unit inertia, as some KUKA descriptions."""
    links = "".join(_link(f"l{i}", ixx="0.1") for i in range(1, n + 1))
    joints = "".join(
        _joint(f"j{i}", f"l{i - 1}" if i > 1 else "base", f"l{i}") for i in range(1, n + 1)
    )
    return f'<robot name="placeholder"><link name="base"/>{links}{joints}</robot>'


def test_placeholder_inertials_are_warned_about(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "placeholder.urdf"
    path.write_text(placeholder_urdf())
    with caplog.at_level(logging.WARNING, logger="tsmc_pin"):
        tp.PinocchioModel.from_urdf(path)
    assert "look like placeholder values" in caplog.text and "every moving link (4)" in caplog.text
    assert any("placeholder" in note for note in inspect_urdf(path).notes)
    caplog.clear()
    two = tmp_path / "two.urdf"  # two equal links are a symmetric arm, not a placeholder
    two.write_text(placeholder_urdf(2))
    varied = tmp_path / "varied.urdf"
    varied.write_text(placeholder_urdf().replace('<mass value="1"/>', '<mass value="1.5"/>', 1))
    with caplog.at_level(logging.WARNING, logger="tsmc_pin"):
        for arm in (two, varied, tp.PAPER_URDF, tp.urdf_dir() / "examples" / "planar_2dof.urdf"):
            tp.PinocchioModel.from_urdf(arm)
    assert "placeholder" not in caplog.text
