"""Real arms as users bring them (issue 11), through every door: Python, the command line, the
scenario and sweep TOML files.

xacro arguments (``xacro_args`` in a ``[model]`` table, ``--xacro-arg NAME:=VALUE`` on every
command that takes ``--urdf``, ``Scenario(xacro_args=...)``) are checked up front; an MJCF or
xacro file goes wherever a URDF does; the viewer checks and loads an arm's meshes once per
command, and sizing a replay reads no mesh at all. Every fixture is generated in ``tmp_path``
(the xacro package of :mod:`test_xacro`, the Panda-like MJCF of :mod:`test_mjcf`).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from _required import require
from test_xacro import make_package

import tsmc_pin as tp
from tsmc_pin import viz
from tsmc_pin.cli import main
from tsmc_pin.errors import ParameterError, UrdfError
from tsmc_pin.scenario import load_scenario
from tsmc_pin.sweep import SweepConfig
from tsmc_pin.viz import visuals as visuals_module

require("xacro")

EXAMPLES = Path(__file__).resolve().parents[1] / "urdf" / "examples"
PANDA_LIKE = EXAMPLES / "demo_arm_description" / "urdf" / "panda_like_hand.urdf"


@pytest.fixture()
def xacro_arm(tmp_path: Path) -> Path:
    """A xacro package (``my_arm``) whose ``dof`` argument sets the number of joints."""
    return make_package(tmp_path / "ws")


def _toml(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines and lines[0].startswith("tsmc-pin: error: "), err
    assert "Traceback" not in err
    return lines[0]


# xacro arguments: Python.


def test_a_scenario_takes_xacro_args_checked_up_front(xacro_arm: Path) -> None:
    run = tp.Scenario(urdf=xacro_arm, xacro_args={"dof": "2"}, duration=0.05).build()
    assert run.plant.nv == 2 and run.plant.xacro_args == {"dof": "2"}
    assert tp.Scenario(urdf=xacro_arm, xacro_args={"dof": 4}).load_model().nv == 4  # a number
    for bad, named in [
        ("dof:=2", "a table of NAME = VALUE"),
        ({"bad name": "1"}, "argument names of letters"),
        ({"dof": [1, 2]}, "values that are strings"),
        ({"dof": "2\n<evil/>"}, "no control characters"),
        ({"dof": float("nan")}, "values that are strings"),
    ]:
        with pytest.raises(ParameterError, match=named) as caught:
            tp.Scenario(urdf=xacro_arm, xacro_args=bad)  # type: ignore[arg-type]
        assert caught.value.name == "xacro_args"


def test_an_argument_the_file_does_not_know_is_refused(xacro_arm: Path) -> None:
    with pytest.raises(UrdfError, match="xacro argument doff is neither declared"):
        tp.PinocchioModel.from_file(xacro_arm, xacro_args={"doff": "2"})
    # Declared and given: used; declared and left out: its default (3).
    assert tp.PinocchioModel.from_file(xacro_arm).nv == 3


# xacro arguments: the scenario and sweep files.


def test_scenario_files_take_xacro_args(xacro_arm: Path, tmp_path: Path) -> None:
    relative = xacro_arm.relative_to(tmp_path)
    path = _toml(
        tmp_path / "run.toml",
        f'[model]\nurdf = "{relative}"\nxacro_args = {{ dof = 4 }}\n'
        "[simulation]\nduration = 0.05\n",
    )
    scenario = load_scenario(path)
    assert scenario.xacro_args == {"dof": "4"}
    assert scenario.load_model().nv == 4
    assert main(["simulate", "--config", str(path)]) == 0


@pytest.mark.parametrize(
    ("line", "expected"),
    [
        ('xacro_args = "dof:=4"', "[model] xacro_args"),
        ("xacro_args = { dof = [1, 2] }", "[model] xacro_args"),
        ('xacro_args = { "bad name" = "1" }', "[model] xacro_args = 'bad name'"),
        ('xacro_args = { doff = "4" }', "xacro argument doff is neither declared"),
    ],
)
def test_bad_xacro_args_in_a_scenario_file_are_one_line_exit_2(
    xacro_arm: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    line: str,
    expected: str,
) -> None:
    path = _toml(tmp_path / "run.toml", f'[model]\nurdf = "{xacro_arm}"\n{line}\n')
    assert main(["simulate", "--config", str(path)]) == 2
    assert expected in _one_line(capsys.readouterr().err)


def test_sweep_files_take_xacro_args(
    xacro_arm: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (
        '[sweep]\nname = "xacro"\nsamples = 1\n'
        f'[model]\nurdf = "{xacro_arm}"\nxacro_args = {{ dof = "2" }}\n'
        "[simulation]\nduration = 0.05\n"
    )
    path = _toml(tmp_path / "sweep.toml", text)
    config = SweepConfig.from_toml(path)
    assert config.xacro_args == {"dof": "2"}
    assert config.scenario().load_model().nv == 2
    out = tmp_path / "out"
    argv = ["sweep", "--config", str(path), "--workers", "1", "--output", str(out)]
    assert main([*argv, "--no-plots", "--no-progress"]) == 0
    record = json.loads((out / "sweep.json").read_text())
    assert record["config"]["xacro_args"] == {"dof": "2"}
    bad = _toml(tmp_path / "bad.toml", text.replace('{ dof = "2" }', '{ "d f" = "2" }'))
    assert main(["sweep", "--config", str(bad), "--output", str(tmp_path / "o2")]) == 2
    assert "xacro_args = 'd f' is not allowed" in _one_line(capsys.readouterr().err)
    with pytest.raises(ParameterError, match="xacro_args"):
        SweepConfig(urdf=str(xacro_arm), xacro_args={"dof": ["2"]})  # type: ignore[dict-item]


# xacro arguments: every command that takes --urdf.


def test_every_command_with_urdf_takes_xacro_arg(
    xacro_arm: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    arm = str(xacro_arm)
    assert main(["simulate", "--urdf", arm, "--xacro-arg", "dof:=2", "--duration", "0.05"]) == 0
    assert "2 DOF" in capsys.readouterr().out
    page = tmp_path / "arm.html"
    assert main(["view", "--description", arm, "--xacro-arg", "dof:=2", "--html", str(page)]) == 0
    assert page.stat().st_size > 0
    assert main(["inspect", "--urdf", arm, "--xacro-arg", "dof:=5"]) == 0
    assert "nq = 5, nv = 5" in capsys.readouterr().out
    assert main(["verify", "--urdf", arm, "--xacro-arg", "dof:=2", "--samples", "10"]) == 0
    capsys.readouterr()
    for command in (["simulate"], ["view", "--html", str(page)], ["inspect"], ["verify"]):
        with pytest.raises(SystemExit) as stopped:
            main([*command, "--urdf", arm, "--xacro-arg", "two words:=2"])
        assert stopped.value.code == 2
        assert "--xacro-arg: 'two words:=2': expected argument names" in capsys.readouterr().err
        assert main([*command, "--urdf", arm, "--xacro-arg", "doff:=2"]) == 2
        assert "neither declared" in _one_line(capsys.readouterr().err)


# MJCF and xacro files wherever a URDF goes.


def test_an_mjcf_arm_in_a_scenario_file_and_on_view(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    require("mujoco")
    from test_mjcf import PACKAGE, PANDA_URDF, urdf_to_mjcf

    arm = tmp_path / "mjcf" / "panda_like.xml"
    arm.parent.mkdir()
    arm.write_text(urdf_to_mjcf(PANDA_URDF, str(PACKAGE / "meshes")))
    path = _toml(
        tmp_path / "run.toml",
        f'[model]\nurdf = "mjcf/panda_like.xml"\npackage_dirs = ["{PACKAGE.parent}"]\n'
        "locked_joints = { panda_joint7 = 0.0 }\n[simulation]\nduration = 0.05\n",
    )
    assert load_scenario(path).load_model().description_format == "mjcf"
    assert main(["simulate", "--config", str(path)]) == 0
    page = tmp_path / "mjcf.html"
    argv = ["view", "--urdf", str(arm), "--package-dir", str(PACKAGE.parent)]
    assert main([*argv, "--lock", "panda_joint7=0", "--html", str(page)]) == 0
    assert "written to" in capsys.readouterr().out
    # MuJoCo's compiled meshes are drawn (from their triangles), not left out.
    model = tp.PinocchioModel.from_file(arm, [PACKAGE.parent], {"panda_joint7": 0.0})
    visuals = viz.load_visuals(model)
    _, scene, _ = viz.record_scene(
        model, viz.Trajectory([0.0, 0.1], [model.neutral()] * 2), visuals=visuals
    )
    assert len(scene.meshes) == visuals.geometry.ngeoms > 0
    assert viz.moving_visual_count(model) == viz.moving_visual_count(model, visuals)


# The viewer's meshes: checked once per command, and none read to size a replay.


@pytest.fixture()
def visual_files_calls(monkeypatch: pytest.MonkeyPatch) -> list[Path]:
    """Every call of the mesh checker the viewer uses (:func:`visual_files`), by file."""
    calls: list[Path] = []
    original = visuals_module.visual_files

    def counted(urdf_path, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(urdf_path)
        return original(urdf_path, *args, **kwargs)

    monkeypatch.setattr(visuals_module, "visual_files", counted)
    return calls


def test_view_and_simulate_check_the_meshes_once(
    tmp_path: Path, visual_files_calls: list[Path]
) -> None:
    urdf = str(PANDA_LIKE)
    lock = ["--lock", "panda_finger_joint1=0.02"]
    assert main(["view", "--urdf", urdf, *lock, "--html", str(tmp_path / "v.html")]) == 0
    assert len(visual_files_calls) == 1
    visual_files_calls.clear()
    argv = ["simulate", "--urdf", urdf, *lock, "--duration", "0.05"]
    assert main([*argv, "--html", str(tmp_path / "s.html")]) == 0
    assert len(visual_files_calls) == 1
    visual_files_calls.clear()
    assert main(argv) == 0  # no --html: no mesh is looked at
    assert visual_files_calls == []


def _robot_data_arms() -> list[tuple[Path, list[Path], dict[str, float] | None]]:
    from test_urdf_arms import _robot_data_share

    share = _robot_data_share()
    if share is None:
        return []
    robots = share / "example-robot-data" / "robots"
    fingers = {"panda_finger_joint1": 0.02}
    return [
        (robots / "ur_description/urdf/ur5_robot.urdf", [share], None),
        (robots / "panda_description/urdf/panda.urdf", [share], fingers),
        (robots / "panda_description/urdf/panda.urdf", [share], None),  # mimic fingers move
    ]


def test_sizing_a_replay_reads_no_mesh_and_counts_what_is_drawn(
    visual_files_calls: list[Path],
) -> None:
    arms = [
        (tp.PAPER_URDF, [], None),
        (PANDA_LIKE, [], None),
        (PANDA_LIKE, [], {"panda_joint7": 0.5, "panda_finger_joint1": 0.02}),
        *_robot_data_arms(),
    ]
    for path, dirs, locks in arms:
        model = tp.PinocchioModel.from_file(path, dirs, locks)
        estimate = viz.check_replay(model, 2.0)
        assert visual_files_calls == [], path
        counted = viz.moving_visual_count(model)
        loaded = viz.load_visuals(model)
        drawn = sum(obj.parentJoint != 0 for obj in loaded.geometry.geometryObjects)
        assert counted == drawn > 0, path
        assert viz.check_replay(model, 2.0, visuals=loaded) == estimate
        visual_files_calls.clear()


def test_visuals_of_another_arm_are_refused(tmp_path: Path) -> None:
    paper = tp.PinocchioModel.from_file(tp.PAPER_URDF)
    panda = tp.PinocchioModel.from_file(PANDA_LIKE)
    t, q = [0.0, 0.1], [panda.neutral()] * 2
    with pytest.raises(tp.ModelError, match="the visuals given are of an arm with nq = 3"):
        viz.export_html(panda, t, q, tmp_path / "x.html", visuals=viz.load_visuals(paper))


def test_links_named_with_a_slash_stay_inside_the_arms_node(tmp_path: Path) -> None:
    # ROS links often carry a tf prefix ("px100/base_link", or "/base_link" when it is empty):
    # meshcat splits paths on "/", and a leading one put the object at the scene's root.
    text = PANDA_LIKE.read_text(encoding="utf-8")
    arm = tmp_path / "prefixed.urdf"
    for link in ("panda_link0", "panda_link3", "panda_hand"):
        text = text.replace(f'"{link}"', f'"/{link}"').replace(f'link="{link}"', f'link="/{link}"')
    text = text.replace('"panda_link5"', '"arm/panda_link5"')
    arm.write_text(text, encoding="utf-8")
    model = tp.PinocchioModel.from_file(arm, [PANDA_LIKE.parents[2]])
    visuals = viz.load_visuals(model)
    names = [obj.name for obj in visuals.geometry.geometryObjects]
    assert all("/" not in name for name in names) and len(set(names)) == len(names)
    assert "panda_link0_0" in names and "arm_panda_link5_0" in names
    q = [model.neutral()] * 2
    recorder, _, _ = viz.record_scene(model, viz.Trajectory([0.0, 0.1], q, q), visuals=visuals)
    drawn = [label.split()[1] for label in recorder.labels if label.startswith("set_object")]
    arm = [path for path in drawn if path.startswith("/meshcat/tsmc_pin/arm/visuals/")]
    ghost = [path for path in drawn if path.startswith("/meshcat/tsmc_pin/reference/visuals/")]
    fixed = sum(obj.parentJoint == 0 for obj in visuals.geometry.geometryObjects)
    assert (len(arm), len(ghost)) == (len(names), len(names) - fixed)
    assert all(path.startswith("/meshcat/tsmc_pin/") and "//" not in path for path in drawn)


def test_xacro_args_given_to_a_plain_urdf_or_mjcf_file_are_warned_about(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level("WARNING", logger="tsmc_pin"):
        assert tp.PinocchioModel.from_file(PANDA_LIKE, xacro_args={"dof": "2"}).nv == 8
    assert "a plain URDF, not xacro: the xacro arguments are not used" in caplog.text
    require("mujoco")
    from test_mjcf import _write, chain

    caplog.clear()
    with caplog.at_level("WARNING", logger="tsmc_pin"):
        assert (
            tp.PinocchioModel.from_file(_write(tmp_path, chain(2)), xacro_args={"a": "1"}).nv == 2
        )
    assert "an MJCF file, not xacro: the xacro arguments are not used" in caplog.text
