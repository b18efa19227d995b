"""Scenario TOML files: reading, refusing bad keys and values, building and running."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin.references import Sinusoid
from tsmc_pin.references import checks as ref_checks
from tsmc_pin.scenario import ScenarioConfig, defaults, load_scenario

REPO = Path(__file__).resolve().parent.parent
HAND = "demo_arm_description/urdf/panda_like_hand.urdf"


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def test_the_shipped_example_runs_and_tracks() -> None:
    scenario = load_scenario(REPO / "examples" / "panda_like_gripper.toml")
    # The example points into the repository's urdf/ folder (resolved next to the file); the
    # installed package ships the same file.
    assert Path(scenario.urdf).resolve() == (REPO / "urdf" / "examples" / HAND).resolve()
    assert Path(scenario.urdf).read_bytes() == (tp.urdf_dir() / "examples" / HAND).read_bytes()
    setup = scenario.build()
    np.testing.assert_array_equal(setup["kwargs"]["torque_limits"], [87] * 4 + [12] * 3)
    assert np.all(np.abs(setup["mass_scale"] - 1) <= 0.1)
    assert setup["controller"].k1[0] == defaults.DEFAULT_GAINS["k1"]
    result = scenario.run()
    assert result.complete and result.max_abs_error_final().max() < 1e-2


def test_relative_paths_gains_and_reference(tmp_path: Path) -> None:
    examples = tp.urdf_dir() / "examples"
    path = _write(
        tmp_path,
        f"""
[model]
urdf = "{examples / HAND}"
locked_joints = {{ panda_finger_joint1 = 0.01 }}
package_dirs = ["pkgs"]
[controller]
name = "tsmc"
k1 = 100.0
[reference]
offset = [0.0, 0.0, 0.0, -1.5, 0.0, 1.8, 0.0]
amplitude = 0.2
omega = 1.5
[simulation]
duration = 1.0
""",
    )
    (tmp_path / "pkgs").mkdir()
    scenario = load_scenario(path)
    assert scenario.package_dirs == (str(tmp_path / "pkgs"),)
    setup = scenario.build()
    assert setup["plant"].locked_joints["panda_finger_joint2"] == 0.01
    assert setup["controller"].k1[0] == 100.0
    assert setup["controller"].k2[0] == defaults.DEFAULT_GAINS["k2"]
    assert isinstance(setup["reference"], Sinusoid)
    assert setup["reference"].omega == 1.5
    assert setup["kwargs"]["duration"] == 1.0
    assert setup["kwargs"]["control"] == "zoh"


def test_reference_leaving_the_limits_is_refused_or_clipped(tmp_path: Path) -> None:
    text = f"""
[model]
urdf = "{tp.urdf_dir() / "examples" / HAND}"
locked_joints = {{ panda_finger_joint1 = 0.02 }}
[reference]
offset = 0.0
amplitude = 0.4
"""
    with pytest.raises(tp.ParameterError, match="panda_joint4"):
        load_scenario(_write(tmp_path, text)).build()
    clipped = load_scenario(_write(tmp_path, text + 'limits = "clip"\n')).build()
    model = clipped["plant"]
    assert ref_checks.reference_limit_violations(model, clipped["reference"], 5.0) == []


def test_torque_limits_that_cannot_be_met_are_explained(tmp_path: Path) -> None:
    text = f"""
[model]
urdf = "{tp.urdf_dir() / "examples" / "planar_2dof.urdf"}"
[simulation]
torque_limits = 2.0
"""
    with pytest.raises(tp.ParameterError, match="torque of joint joint1") as err:
        load_scenario(_write(tmp_path, text)).build()
    assert "needs" in err.value.hint
    setup = load_scenario(_write(tmp_path, text + "check_torques = false\n")).build()
    assert setup["kwargs"]["torque_limits"] == 2.0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[robot]\nname = 1\n", "table"),
        ("[model]\nurdf_path = 'x'\n", r"\[model\] key"),
        ("[controller]\nname = 'pid'\n", "controller"),
        ("[controller]\nname = 'ctc'\nk1 = 3.0\n", "gains of ctc"),
        ("[reference]\nlimits = 'wrap'\n", "limits"),
        ("[simulation]\ndt = 0.0\n", "dt"),
        ("[simulation]\nduration = -1.0\n", "duration"),
        ("[simulation]\nintegrator = 'rk45'\n", "integrator"),
        ("[simulation]\ncontrol = 'foh'\n", "control"),
        ("[uncertainty]\nseed = -3\n", "seed"),
        ("[uncertainty]\nnoise = -1e-4\n", "noise"),
        ("[model]\nlocked_joints = 3\n", "locked_joints"),
    ],
)
def test_bad_files_are_refused(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(tp.ParameterError, match=match):
        load_scenario(_write(tmp_path, text))


def test_missing_and_unparsable_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(tp.InputError, match="no such file"):
        load_scenario(tmp_path / "none.toml")
    with pytest.raises(tp.InputError, match="not valid TOML"):
        load_scenario(_write(tmp_path, "this is = not [toml\n"))


def test_defaults_on_the_paper_urdf() -> None:
    setup = ScenarioConfig(duration=2.0).build()
    assert setup["plant"].nv == 3
    assert setup["kwargs"]["torque_limits"] is None and setup["mass_scale"] == 1.0
