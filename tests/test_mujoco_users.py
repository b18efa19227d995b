"""The MuJoCo plant as users reach it: ``simulate --plant mujoco``, ``[plant]`` tables in scenario
and sweep files, ``Scenario(plant=...)``, ``verify --mujoco``, and what happens without mujoco."""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from _required import require

import tsmc_pin as tp
from tsmc_pin.cli import main
from tsmc_pin.errors import ModelError, ParameterError
from tsmc_pin.experiments.mujoco_check import dynamics_checks
from tsmc_pin.scenario.plant import PlantSpec
from tsmc_pin.simulation import MujocoOptions, MujocoPlant
from tsmc_pin.sweep.runs import draw, task_run

ARMS = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf"
PLANAR_2DOF = tp.urdf_dir() / "examples" / "planar_2dof.urdf"


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "out.json"
        assert main([*argv, "--json", str(path)]) == 0
        capsys.readouterr()
        return json.loads(path.read_text())


def _one_line_exit_two(capsys: pytest.CaptureFixture[str], argv: list[str], *needles: str) -> str:
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse's own refusals
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err
    first = err.strip().splitlines()[0]
    for needle in needles:
        assert needle in first, err
    assert "Traceback" not in err
    return err


# Without mujoco (the import made to fail): how to install it, exit 2; verify says it skipped.


@pytest.fixture
def no_mujoco(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` raises ImportError


def test_without_mujoco_simulate_says_how_to_install_it(no_mujoco, capsys):
    err = _one_line_exit_two(
        capsys, ["simulate", "--plant", "mujoco", "--duration", "0.1"], "mujoco package"
    )
    assert 'pip install "tsmc_pin[mujoco]"' in err


def test_without_mujoco_a_scenario_file_says_how_to_install_it(no_mujoco, tmp_path, capsys):
    path = tmp_path / "run.toml"
    path.write_text('[plant]\nengine = "mujoco"\n[simulation]\nduration = 0.1\n')
    err = _one_line_exit_two(capsys, ["simulate", "--config", str(path)], "mujoco package")
    assert 'pip install "tsmc_pin[mujoco]"' in err


def test_without_mujoco_verify_says_it_skipped_the_cross_check(no_mujoco, capsys):
    assert main(["verify", "--samples", "20"]) == 0
    out = capsys.readouterr().out
    assert "MuJoCo cross-check skipped" in out
    assert 'pip install "tsmc_pin[mujoco]"' in out
    assert "MuJoCo plant vs Pinocchio plant" not in out


def test_without_mujoco_verify_mujoco_on_is_refused(no_mujoco, capsys):
    err = _one_line_exit_two(capsys, ["verify", "--samples", "20", "--mujoco", "on"], "mujoco")
    assert 'pip install "tsmc_pin[mujoco]"' in err


def test_the_pinocchio_plant_needs_no_mujoco(no_mujoco, capsys):
    data = _json(capsys, ["simulate", "--duration", "0.2"])
    assert "plant_engine" not in data["metadata"]


# Options checked up front: one line naming the option, exit 2 (with or without mujoco).


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--damping", "1"], "--plant"),  # a MuJoCo option on the Pinocchio plant
        (["--contacts", "floor"], "--plant"),
        (["--joint-limits"], "--plant"),
        (["--integrator", "implicitfast"], "integrator"),  # MuJoCo's integrator
        (["--plant", "mujoco", "--damping", "-1"], "--damping"),
        (["--plant", "mujoco", "--damping", "nan"], "--damping"),
        (["--plant", "mujoco", "--damping", "x"], "--damping"),
        (["--plant", "mujoco", "--friction", "a=1", "a=2"], "--friction"),
        (["--plant", "mujoco", "--armature", "=1"], "--armature"),
        (["--plant", "mujoco", "--actuator-limit", "0"], "--actuator-limit"),
        (["--plant", "mujoco", "--actuator-limit", "many"], "--actuator-limit"),
        (["--plant", "mujoco", "--contacts", "wall"], "--contacts"),
        (["--plant", "bullet"], "--plant"),
        (["--plant", "mujoco", "--floor-height", "inf"], "--floor-height"),
    ],
)
def test_plant_options_are_checked_before_any_work(extra, needle, capsys):
    _one_line_exit_two(capsys, ["simulate", "--duration", "0.1", *extra], needle)


# The rest needs mujoco.


@pytest.fixture(scope="module")
def mujoco_module():
    return require("mujoco")


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--damping", "1", "2"], "--damping"),  # 2 values for 3 joints
        (["--friction", "joint9=1"], "--friction"),  # no such joint
        (["--armature", "1", "2", "3", "4"], "--armature"),
        (["--held-inputs", "--control", "continuous"], "control"),
    ],
)
def test_plant_options_that_need_the_arm_are_checked_before_the_run(
    mujoco_module, extra, needle, capsys
):
    err = _one_line_exit_two(
        capsys, ["simulate", "--duration", "0.1", "--plant", "mujoco", *extra], needle
    )
    assert "Simulating" not in capsys.readouterr().out + err


def test_simulate_on_the_mujoco_plant_is_the_pinocchio_run_without_mismatch(mujoco_module, capsys):
    pinocchio = _json(capsys, ["simulate", "--duration", "2"])
    mujoco = _json(capsys, ["simulate", "--duration", "2", "--plant", "mujoco"])
    # The same numbers to round-off (the paper's scenario: +10 % masses, noise 1e-4).
    np.testing.assert_allclose(mujoco["iae"], pinocchio["iae"], rtol=1e-9)
    np.testing.assert_allclose(mujoco["torque_max"], pinocchio["torque_max"], rtol=1e-9)
    engine = mujoco["metadata"]["plant_engine"]
    assert engine["engine"] == "mujoco"
    assert engine["damping"] == [0.0, 0.0, 0.0]
    assert engine["contacts"] == []
    assert mujoco["metadata"]["plant"].startswith("MuJoCo ")
    # The plant's masses are the scaled ones, as on the Pinocchio plant.
    assert mujoco["metadata"]["plant_masses"] == pinocchio["metadata"]["plant_masses"]


def test_simulate_with_a_mismatch_records_it_and_changes_the_run(mujoco_module, capsys):
    base = ["simulate", "--duration", "2", "--plant", "mujoco"]
    plain = _json(capsys, base)
    damped = _json(
        capsys,
        [*base, "--damping", "joint1=5", "joint3=1", "--friction", "2", "--armature", "0.1",
         "0.2", "0.3", "--actuator-limit", "150"],
    )  # fmt: skip
    engine = damped["metadata"]["plant_engine"]
    assert engine["damping"] == [5.0, 0.0, 1.0]
    assert engine["friction"] == [2.0, 2.0, 2.0]
    assert engine["armature_added"] == [0.1, 0.2, 0.3]
    assert engine["actuator_limits"] == [150.0, 150.0, 150.0]
    assert not np.allclose(damped["iae"], plain["iae"], rtol=1e-3)


def test_the_description_damping_is_honoured_when_asked(mujoco_module, tmp_path, capsys):
    text = PLANAR_2DOF.read_text()
    assert "<dynamics" not in text
    urdf = tmp_path / "damped.urdf"
    urdf.write_text(
        text.replace(
            '<joint name="joint1" type="revolute">',
            '<joint name="joint1" type="revolute">\n    <dynamics damping="1.5" friction="0.25"/>',
        )
    )
    base = ["simulate", "--urdf", str(urdf), "--duration", "1", "--plant", "mujoco"]
    ignored = _json(capsys, base)["metadata"]["plant_engine"]
    honoured = _json(capsys, [*base, "--plant-description"])["metadata"]["plant_engine"]
    assert ignored["damping"] == [0.0, 0.0]
    assert honoured["damping"] == [1.5, 0.0]
    assert honoured["friction"] == [0.25, 0.0]
    assert honoured["description"] is True
    # The efforts become actuator limits with the description (URDF effort values).
    model = tp.PinocchioModel.from_urdf(urdf)
    assert honoured["actuator_limits"] == [float(x) for x in model.effort_limits]


def test_implicit_integrators_and_contacts_on_the_cli(mujoco_module, capsys):
    base = ["simulate", "--urdf", str(ARMS / "panda_like.urdf"), "--duration", "0.5"]
    rk4 = _json(capsys, [*base, "--plant", "mujoco"])
    fast = _json(capsys, [*base, "--plant", "mujoco", "--integrator", "implicitfast"])
    assert fast["settings"]["integrator"] == "implicitfast"
    # A first-order scheme at 1 kHz: it tracks as RK4 does (IAE ~1e-5 rad s), not equally.
    assert max(fast["iae"]) < 1e-4 and max(rk4["iae"]) < 1e-4
    assert fast["iae"] != rk4["iae"]
    floor = _json(
        capsys, [*base, "--plant", "mujoco", "--contacts", "floor", "--floor-height", "-5"]
    )
    assert floor["metadata"]["plant_engine"]["contacts"] == ["floor"]
    assert floor["metadata"]["plant_engine"]["floor_height"] == -5.0
    # The floor 5 m below touches nothing: the run is the contact-free one.
    np.testing.assert_allclose(floor["iae"], rk4["iae"], rtol=1e-9)


def test_html_and_view_of_a_mujoco_run(mujoco_module, tmp_path, capsys):
    page, saved = tmp_path / "run.html", tmp_path / "run.npz"
    argv = ["simulate", "--duration", "0.5", "--plant", "mujoco", "--damping", "1"]
    assert main([*argv, "--html", str(page), "--save", str(saved)]) == 0
    capsys.readouterr()
    assert page.stat().st_size > 1000 and "<html" in page.read_text()[:2000].lower()
    result = tp.Result.load(saved)
    assert result.metadata["plant_engine"]["damping"] == [1.0, 1.0, 1.0]
    again = tmp_path / "again.html"
    assert main(["view", "--result", str(saved), "--html", str(again)]) == 0
    assert again.stat().st_size > 1000


# Scenario files and Python.

SCENARIO = """
[simulation]
duration = 1.0
[plant]
engine = "mujoco"
damping = { joint1 = 2.0 }
friction = [0.5, 0.0, 0.0]
armature = 0.05
actuator_limits = "urdf"
contacts = "self"
joint_limits = true
"""


def test_a_plant_table_in_a_scenario_file(mujoco_module, tmp_path, capsys):
    path = tmp_path / "run.toml"
    path.write_text(SCENARIO)
    scenario = tp.load_scenario(path)
    assert scenario.plant.engine == "mujoco" and scenario.plant.effort_limits
    run = scenario.build()
    assert isinstance(run.plant, MujocoPlant)
    assert list(run.plant.damping) == [2.0, 0.0, 0.0]
    assert list(run.plant.actuator_limits) == [200.0, 200.0, 200.0]  # the URDF's efforts
    engine = _json(capsys, ["simulate", "--config", str(path)])["metadata"]["plant_engine"]
    assert engine["contacts"] == ["self"] and engine["joint_limits"] is True
    assert engine["armature_added"] == [0.05, 0.05, 0.05]


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ('engine = "bullet"', "[plant] engine"),
        ("gravity = 1", "[plant]"),
        ('damping = "much"', "[plant] damping"),
        ("damping = -1", "[plant] damping"),
        ('engine = "pinocchio"\ndamping = 1', "[plant] engine"),
        ('actuator_limits = "max"', "[plant] actuator_limits"),
        ("contacts = [1]", "[plant] contacts"),
        ('contacts = ["wall"]', "[plant] contacts"),
        ("joint_limits = 1", "[plant] joint_limits"),
        ("floor_height = true", "[plant] floor_height"),
    ],
)
def test_a_bad_plant_table_is_one_line(table, needle, tmp_path, capsys):
    path = tmp_path / "run.toml"
    path.write_text(f"[plant]\n{table}\n")
    _one_line_exit_two(capsys, ["simulate", "--config", str(path)], needle)


def test_run_options_beside_a_config_include_the_plant_options(tmp_path, capsys):
    path = tmp_path / "run.toml"
    path.write_text(SCENARIO)
    _one_line_exit_two(
        capsys, ["simulate", "--config", str(path), "--plant", "mujoco"], "--config", "--plant"
    )


def test_scenario_plant_in_python(mujoco_module):
    assert PlantSpec.from_value(None).engine == "pinocchio"
    assert PlantSpec.from_value({"damping": 1.0}).engine == "mujoco"  # options imply MuJoCo
    spec = PlantSpec.from_value(MujocoOptions(friction=0.5))
    assert PlantSpec.from_value(spec.to_dict()) == spec
    run = tp.Scenario(plant="mujoco", duration=0.5).build()
    assert isinstance(run.plant, MujocoPlant)
    assert run.plant_model is run.plant.model
    with pytest.raises(ParameterError, match="integrator"):
        tp.Scenario(integrator="implicit", duration=0.5).build()
    assert tp.Scenario(integrator="implicit", plant="mujoco", duration=0.5).simulate().t[-1] == 0.5
    with pytest.raises(ParameterError, match="plant engine"):
        PlantSpec("pinocchio", MujocoOptions())
    with pytest.raises(ParameterError, match="plant engine"):
        PlantSpec.from_value({"engine": "pinocchio", "armature": 1.0})


# Sweeps: the samples run through MuJoCo, with their mass factors.


def test_a_sweep_with_the_mujoco_plant(mujoco_module, tmp_path):
    common = dict(samples=3, duration=0.5, mass_scale=(0.8, 1.2), disturbance=(0.0, 2.0))
    pinocchio = tp.run_sweep(tp.SweepConfig(**common), workers=1)
    config = tp.SweepConfig(**common, plant={"engine": "mujoco"})
    mujoco = tp.run_sweep(config, workers=1)
    assert [r["mass_scale_link1"] for r in mujoco.rows] == [
        r["mass_scale_link1"] for r in pinocchio.rows
    ]
    # Each sample's mass factors and disturbance reach the MuJoCo plant: the same rows.
    for a, b in zip(mujoco.rows, pinocchio.rows):
        assert a["iae"] == pytest.approx(b["iae"], rel=1e-9)
    task = config.tasks()[1]
    uncertainty = draw(config, task, 3, 3)
    run = task_run(config, task, uncertainty)
    assert isinstance(run.plant, MujocoPlant)
    nominal = tp.PinocchioModel.from_urdf(tp.urdf_dir() / "planar_3dof.urdf").masses
    np.testing.assert_allclose(run.plant.model.masses, nominal * uncertainty.mass_scale)
    # With a mismatch the rows change.
    damped = tp.run_sweep(config.replace(plant={"damping": 3.0}), workers=1)
    assert damped.rows[0]["iae"] != pytest.approx(mujoco.rows[0]["iae"], rel=1e-3)
    assert damped.report()["config"]["plant"]["damping"] == 3.0


def test_a_plant_table_in_a_sweep_file(mujoco_module, tmp_path, capsys):
    path = tmp_path / "sweep.toml"
    path.write_text(
        "[sweep]\nsamples = 2\n[simulation]\nduration = 0.3\n"
        '[plant]\nengine = "mujoco"\nfriction = 0.5\n'
    )
    config = tp.SweepConfig.from_toml(path)
    assert config.plant.engine == "mujoco" and config.plant.mujoco.friction == 0.5
    out = tmp_path / "out"
    assert main(["sweep", "--config", str(path), "--workers", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    report = json.loads((out / "sweep.json").read_text())
    assert report["config"]["plant"]["engine"] == "mujoco"
    bad = tmp_path / "bad.toml"
    bad.write_text('[plant]\nengine = "mujoco"\narmature = "heavy"\n')
    _one_line_exit_two(capsys, ["sweep", "--config", str(bad)], "[plant] armature")


def test_a_sweep_draws_the_mujoco_plants_damping_friction_and_armature(mujoco_module, tmp_path):
    common = dict(samples=4, duration=0.4, disturbance=(0.0, 1.0), plant={"damping": 0.2})
    plain = tp.SweepConfig(**common)
    config = plain.replace(damping_range=[0.0, 1.0], friction_range=(0.5, 2.0),
                           armature_range=(0.01, 0.05))  # fmt: skip
    assert list(config.plant_draws) == ["damping", "friction", "armature"]
    result = tp.run_sweep(config, workers=1)
    before = tp.run_sweep(plain, workers=1)
    joints = ("joint1", "joint2", "joint3")
    for row, old in zip(result.rows, before.rows):
        # The other draws are as they were without the plant's; the plant's are in their ranges.
        for key in ("mass_scale_link1", "mass_scale_link3", "disturbance_joint2"):
            assert row[key] == old[key]
        for name, (low, high) in config.plant_draws.items():
            assert all(low <= row[f"{name}_{j}"] <= high for j in joints), row
            assert name + "_joint1" not in old
    assert len({row["friction_joint2"] for row in result.rows}) == 4  # one draw per sample
    (nominal,) = result.nominal
    assert [nominal[f"damping_{j}"] for j in joints] == [0.2, 0.2, 0.2]  # the [plant] value
    assert [nominal[f"armature_{j}"] for j in joints] == [0.0, 0.0, 0.0]
    # Each sample's plant is built with its draws, and its row is that plant's run.
    task = config.tasks()[2]
    uncertainty = draw(config, task, 3, 3)
    run = task_run(config, task, uncertainty)
    assert isinstance(run.plant, MujocoPlant)
    for name in config.plant_draws:
        np.testing.assert_array_equal(getattr(run.plant, name), uncertainty.plant_options[name])
    row = next(r for r in result.rows if r["run"] == task.run)
    assert row["damping_joint3"] == uncertainty.plant_options["damping"][2]
    assert row["iae"] == pytest.approx(float(np.sum(run.simulate().iae())), rel=1e-12)
    assert row["torque_max"] != pytest.approx(before.rows[1]["torque_max"], rel=1e-3)
    assert max(r["max_abs_e"] for r in result.rows) > max(r["max_abs_e"] for r in before.rows)
    result.save(tmp_path / "out", plots=False)
    written = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert written["config"]["friction_range"] == [0.5, 2.0]
    assert "friction_joint2" in (tmp_path / "out" / "runs.csv").read_text().splitlines()[0]


def test_plant_draws_in_a_sweep_file_and_their_refusals(mujoco_module, tmp_path, capsys):
    path = tmp_path / "sweep.toml"
    path.write_text('[sweep]\nsamples = 2\n[plant]\nengine = "mujoco"\n'
                    "[uncertainty]\ndamping = [0.1, 0.3]\nfriction = 1.5\n")  # fmt: skip
    config = tp.SweepConfig.from_toml(path)
    assert config.damping_range == (0.1, 0.3) and config.friction_range == (1.5, 1.5)
    assert config.armature_range is None
    for text, needle in [
        ("[uncertainty]\ndamping = [0.0, 1.0]\n", "[uncertainty] damping"),  # Pinocchio plant
        ('[plant]\nengine = "mujoco"\n[uncertainty]\nfriction = [2.0, 1.0]\n',
         "[uncertainty] friction = "),
        ('[plant]\nengine = "mujoco"\n[uncertainty]\narmature = [-1.0, 1.0]\n',
         "[uncertainty] armature = "),
        ('[plant]\nengine = "mujoco"\n[uncertainty]\ndamping = "10%"\n',
         "[uncertainty] damping"),
    ]:  # fmt: skip
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        out = tmp_path / "out"
        _one_line_exit_two(capsys, ["sweep", "--config", str(bad), "--output", str(out)], needle)
        assert not out.exists()
    with pytest.raises(ParameterError, match="engine = 'mujoco'"):
        tp.SweepConfig(damping_range=(0.0, 1.0))


def test_the_friction_sweep_example(mujoco_module):
    example = Path(__file__).resolve().parents[1] / "examples" / "paper_friction_sweep.toml"
    config = tp.SweepConfig.from_toml(example)
    assert config.plant.is_mujoco and config.samples == 200
    assert config.plant_draws == {
        "damping": (0.0, 2.0), "friction": (0.0, 2.0), "armature": (0.0, 0.05)
    }  # fmt: skip
    result = tp.run_sweep(config.replace(samples=2, duration=0.2), workers=1)
    assert len(result.rows) == 2 and all(row["status"] == "ok" for row in result.rows)


# verify: MuJoCo's M and bias, and the closed loop, on the arm given.


def test_verify_cross_checks_mujoco_on_the_arm_given(mujoco_module, capsys):
    report = _json(capsys, ["verify", "--urdf", str(ARMS / "ur_like.urdf"), "--samples", "50"])
    names = [c["name"] for c in report["checks"]]
    mujoco = [c for c in report["checks"] if "MuJoCo" in c["name"]]
    assert len(mujoco) == 4, names
    assert all(c["passed"] for c in mujoco)
    assert any("closed loop, 10 s, rk4" in c["name"] for c in mujoco)
    off = _json(capsys, ["verify", "--samples", "50", "--mujoco", "off"])
    assert not [c for c in off["checks"] if "MuJoCo" in c["name"]]


def test_a_mujoco_plant_of_a_closed_form_model_is_refused():
    with pytest.raises((ModelError, ParameterError)):
        PlantSpec("mujoco").build(tp.PaperModel("corrected"))


def test_results_of_both_plants_have_the_same_shape(mujoco_module):
    runs = [tp.Scenario(plant=p, duration=0.3).simulate() for p in (None, "mujoco")]
    assert runs[0].q.shape == runs[1].q.shape
    assert set(runs[0].metadata) | {"plant_engine"} == set(runs[1].metadata)


# The cross-check's tolerances: the size of the terms, not of a result that cancels to zero.


def _turntable(tmp_path) -> tp.PinocchioModel:
    """One vertical revolute joint with its body on the axis: Pinocchio's bias is exactly 0."""
    path = tmp_path / "turntable.urdf"
    path.write_text(
        """<robot name="turntable"><link name="base"/>
  <link name="table"><inertial><mass value="2"/><origin xyz="0 0 0"/>
    <inertia ixx="0.3" iyy="0.3" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="spin" type="revolute"><parent link="base"/><child link="table"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="7" velocity="3"/></joint>
</robot>"""
    )
    return tp.PinocchioModel.from_urdf(path)


def test_a_bias_that_is_zero_is_held_to_its_terms(mujoco_module, tmp_path):
    model = _turntable(tmp_path)
    q, v = np.array([0.4]), np.array([7.0])
    assert not np.any(model.nonlinear_effects(q, v))  # exactly zero
    mass, bias = dynamics_checks(MujocoPlant(model), model, samples=50, seed=0)
    assert mass.passed and bias.passed, (mass, bias)
    assert bias.tolerance > 0.0 and bias.ratio < 1e-2, bias


def test_the_cross_check_catches_a_plant_that_is_not_the_arm(mujoco_module):
    model = tp.PinocchioModel.from_urdf(tp.urdf_dir() / "planar_3dof.urdf")
    # 1e-9 kg m^2 of armature: far below any study's mismatch, far above round-off.
    mass, bias = dynamics_checks(MujocoPlant(model, armature=1e-9), model, 100, 0)
    assert not mass.passed and mass.ratio > 100, mass
    assert bias.passed, bias  # the bias does not depend on the armature
    heavier = model.with_mass_scale(1.0 + 1e-9)
    mass, bias = dynamics_checks(MujocoPlant(heavier), model, 100, 0)
    assert not mass.passed and not bias.passed, (mass, bias)


# Descriptions other than a plain URDF: MJCF (read by the description reader), mimic joints.

MJCF_ARM = """<mujoco model="two">
  <worldbody>
    <body name="l1"><joint name="a" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
      <body name="l2" pos="0.3 0 0"><joint name="b" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.025"/></body></body>
  </worldbody>
  <actuator><motor joint="a" ctrlrange="-5 5"/><motor joint="b" ctrlrange="-5 5"/></actuator>
</mujoco>"""


def test_an_mjcf_arm_on_the_mujoco_plant(mujoco_module, tmp_path, capsys):
    path = tmp_path / "two.xml"
    path.write_text(MJCF_ARM)
    base = ["simulate", "--urdf", str(path), "--duration", "1"]
    pinocchio = _json(capsys, base)
    mujoco = _json(capsys, [*base, "--plant", "mujoco"])
    # Started on the reference without noise the TSMC amplifies round-off (|ė|^(γ-1) at ė = 0,
    # docs/mujoco_plant.md): IAE of ~1e-6 rad s agree to 1e-13, not to 9 digits.
    np.testing.assert_allclose(mujoco["iae"], pinocchio["iae"], rtol=0, atol=1e-12)
    assert mujoco["metadata"]["plant_engine"]["engine"] == "mujoco"
    # Contacts need a URDF's collision shapes; the MJCF's own geoms: MujocoPlant.from_mjcf.
    _one_line_exit_two(capsys, [*base, "--plant", "mujoco", "--contacts", "floor"], "from_mjcf")
    plant = MujocoPlant.from_mjcf(path, contacts=("floor",), floor_height=-1.0)
    assert plant.model.joint_names == ("a", "b")


def test_a_mimic_joint_is_refused_with_what_to_do(mujoco_module, capsys):
    hand = str(ARMS / "panda_like_hand.urdf")
    err = _one_line_exit_two(
        capsys, ["simulate", "--urdf", hand, "--duration", "0.1", "--plant", "mujoco"], "mimics"
    )
    assert "lock the joint it follows" in err
    locked = ["--lock", "panda_finger_joint1=0.02"]
    data = _json(capsys, ["simulate", "--urdf", hand, *locked, "--duration", "0.2", "--plant",
                          "mujoco"])  # fmt: skip
    assert data["metadata"]["plant_engine"]["engine"] == "mujoco"


XACRO_ARM = """<?xml version="1.0"?>
<robot name="xarm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="dof" default="3"/>
  <xacro:arg name="width" default="0.05"/>
  <xacro:property name="n" value="$(arg dof)"/>
  <link name="base"/>
  <xacro:macro name="chain" params="i parent">
    <link name="l${i}">
      <inertial><origin xyz="0 0 0.15"/><mass value="1.0"/>
        <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/></inertial>
      <collision><origin xyz="0 0 0.15"/><geometry><box size="$(arg width) 0.05 0.3"/></geometry>
      </collision></link>
    <joint name="j${i}" type="revolute"><parent link="${parent}"/><child link="l${i}"/>
      <origin xyz="0 0 ${0.3 if i > 1 else 0.1}"/><axis xyz="0 1 0"/>
      <limit lower="-2" upper="2" effort="50" velocity="3"/></joint>
    <xacro:if value="${i &lt; n}"><xacro:chain i="${i+1}" parent="l${i}"/></xacro:if>
  </xacro:macro>
  <xacro:chain i="1" parent="base"/>
</robot>
"""


def test_a_xacro_arm_with_contacts_uses_its_expanded_collision_shapes(mujoco_module, tmp_path):
    require("xacro")
    path = tmp_path / "arm.urdf.xacro"
    path.write_text(XACRO_ARM)
    model = tp.PinocchioModel.from_file(path, xacro_args={"dof": "2", "width": "0.2"})
    assert model.nv == 2
    plant = MujocoPlant(model, contacts=("floor",), floor_height=-5.0)
    geoms = [plant.mj_model.geom(i).name for i in range(plant.mj_model.ngeom)]
    assert sorted(g for g in geoms if g.startswith("l")) == ["l1_collision0", "l2_collision0"]
    # The shapes are those of the file expanded with the arm's arguments (half-width 0.1).
    assert plant.mj_model.geom("l1_collision0").size.tolist() == pytest.approx([0.1, 0.025, 0.15])


def test_verify_skips_the_cross_check_on_an_arm_the_plant_does_not_take(mujoco_module, capsys):
    hand = str(ARMS / "panda_like_hand.urdf")  # a moving mimic finger
    assert main(["verify", "--urdf", hand, "--samples", "10"]) == 0
    out = capsys.readouterr().out
    assert "MuJoCo cross-check skipped: joint 'panda_finger_joint2' mimics another joint" in out
    _one_line_exit_two(
        capsys, ["verify", "--urdf", hand, "--samples", "10", "--mujoco", "on"], "mimics"
    )


def test_ode3_is_the_pinocchio_plants_and_refused_on_mujoco(mujoco_module, capsys):
    err = _one_line_exit_two(
        capsys,
        ["simulate", "--duration", "0.1", "--plant", "mujoco", "--integrator", "ode3"],
        "integrator = 'ode3'",
    )
    assert "'ode3' is offered by the Pinocchio plant" in err
