"""`tsmc-pin simulate` and `tsmc-pin replicate` end to end (short runs)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tsmc_pin import PAPER_URDF
from tsmc_pin.cli import main
from tsmc_pin.experiments.paper import PAPER_IAE, paper_scenario
from tsmc_pin.result import Result


def test_replicate_prints_the_table_and_writes_json_and_figures(tmp_path, capsys):
    out = tmp_path / "rep.json"
    plots = tmp_path / "figs"
    status = main(["replicate", "--duration", "1", "--json", str(out), "--plots", str(plots)])
    assert status == 0
    text = capsys.readouterr().out
    assert "IAE Table II" in text and "0.05503" in text
    report = json.loads(out.read_text())
    expected = paper_scenario(duration=1.0).run().iae()
    np.testing.assert_allclose(report["iae"], expected, rtol=1e-12)
    assert report["paper_iae"] == list(PAPER_IAE)
    for key in ("q0", "v0", "duration", "dt", "mass_scale", "noise", "integrator"):
        assert key in report["assumptions"]
    assert report["assumptions"]["mass_scale"] == [1.1, 1.1, 1.1]
    assert "iae" in report["metrics"]
    names = sorted(p.name for p in plots.iterdir())
    assert names == ["error.png", "sliding.png", "torque.png", "tracking.png"]
    assert all((plots / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)


def test_replicate_options_change_the_scenario(tmp_path):
    out = tmp_path / "rep.json"
    main(
        [
            "replicate",
            "--duration",
            "0.5",
            "--model",
            "pinocchio",
            "--law",
            "printed",
            "--q0",
            "0.2",
            "--v0",
            "4",
            "--control",
            "continuous",
            "--mass-scale",
            "1.1",
            "0.9",
            "1.0",
            "--json",
            str(out),
        ]
    )
    a = json.loads(out.read_text())["assumptions"]
    assert a["controller_model"] == "pinocchio" and a["law"] == "printed"
    assert a["control"].startswith("continuous")
    assert a["q0"] == [0.2] * 3 and a["v0"] == [4.0] * 3 and a["mass_scale"] == [1.1, 0.9, 1.0]


def test_simulate_paper_arm_json_keys(tmp_path, capsys):
    out = tmp_path / "sim.json"
    status = main(["simulate", "--duration", "0.5", "--json", str(out)])
    assert status == 0
    data = json.loads(out.read_text())
    assert data["joint_names"] == ["joint1", "joint2", "joint3"]
    assert data["nq"] == data["nv"] == 3
    for key in ("iae", "rms_error", "max_abs_error_final", "torque_max"):
        assert len(data[key]) == 3
    np.testing.assert_allclose(data["iae"], paper_scenario(duration=0.5).run().iae(), rtol=1e-12)
    assert "IAE" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (["--controller", "ctc", "--kp", "60", "--kd", "15"], "ctc"),
        (
            ["--controller", "tsmc-discontinuous", "--k", "20", "--law", "printed"],
            "tsmc-discontinuous",
        ),
        (["--model", "pinocchio", "--k1", "10", "20", "30", "--integrator", "euler"], "tsmc"),
    ],
)
def test_simulate_controllers_and_gains(tmp_path, args, name):
    out = tmp_path / "sim.json"
    assert main(["simulate", "--duration", "0.3", "--json", str(out), *args]) == 0
    data = json.loads(out.read_text())
    assert data["controller"]["name"] == name
    if "--k1" in args:
        assert data["controller"]["k1"] == [10.0, 20.0, 30.0]
        assert data["metadata"]["integrator"] == "euler"


def test_simulate_urdf_with_lock_and_save(tmp_path):
    save = tmp_path / "run.npz"
    status = main(
        [
            "simulate",
            "--urdf",
            str(PAPER_URDF),
            "--lock",
            "joint3=0.1",
            "--duration",
            "0.3",
            "--noise",
            "1e-4",
            "--mass-scale",
            "10%",
            "--save",
            str(save),
        ]
    )
    assert status == 0
    result = Result.load(save)
    assert result.joint_names == ("joint1", "joint2")
    assert result.complete


def test_simulate_torque_limit_is_reported(tmp_path, capsys):
    out = tmp_path / "sim.json"
    main(["simulate", "--duration", "0.3", "--torque-limit", "50", "--json", str(out)])
    data = json.loads(out.read_text())
    assert max(data["torque_max"]) <= 50.0
    assert "torque limits reached" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--kp", "3"], "--kp"),
        (["--urdf", str(PAPER_URDF), "--model", "closed-form"], "closed-form"),
        (["--lock", "joint3"], "--lock"),
        (["--beta", "-1"], "beta"),
        (["--dt", "0"], "dt"),
        (["--torque-limit", "lots"], "--torque-limit"),
    ],
)
def test_simulate_bad_input_exits_2_with_one_line(args, message, capsys):
    try:
        code = main(["simulate", "--duration", "0.1", *args])
    except SystemExit as stop:  # refused by argparse while parsing
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err
    assert "error" in err and message in err
    assert len(err.strip().splitlines()) == 1


def test_diverged_run_exits_2_says_when_and_saves_the_partial_result(tmp_path, capsys):
    save = tmp_path / "div.npz"
    status = main(
        [
            "simulate",
            "--duration",
            "1",
            "--controller",
            "ctc",
            "--kp",
            "1e9",
            "--kd",
            "1",
            "--save",
            str(save),
        ]
    )
    assert status == 2
    err = capsys.readouterr().err
    assert "diverged at t =" in err and "partial result" in err
    partial = Result.load(save)
    assert not partial.complete
    assert partial.metadata["diverged"]["t"] > 0


def test_simulate_runs_a_config_file_and_writes_html(tmp_path, capsys) -> None:
    import tsmc_pin as tp
    from tsmc_pin.cli import main

    config = tmp_path / "scenario.toml"
    urdf = tp.urdf_dir() / "examples" / "planar_2dof.urdf"
    config.write_text(
        f'[model]\nurdf = "{urdf}"\n[simulation]\nduration = 1.0\n[uncertainty]\nnoise = 0.0\n'
    )
    html = tmp_path / "run.html"
    assert main(["simulate", "--config", str(config), "--html", str(html)]) == 0
    out = capsys.readouterr().out
    assert str(config) in out
    assert html.stat().st_size > 100_000


def test_simulate_refuses_run_options_beside_a_config(tmp_path, capsys) -> None:
    from tsmc_pin.cli import main

    config = tmp_path / "scenario.toml"
    config.write_text("[simulation]\nduration = 1.0\n")
    assert main(["simulate", "--config", str(config), "--dt", "0.01"]) == 2
    err = capsys.readouterr().err
    assert "--dt" in err and len(err.strip().splitlines()) == 1


def test_simulate_warns_when_torque_limits_will_clip(capsys) -> None:
    from tsmc_pin.cli import main

    code = main(["simulate", "--duration", "0.2", "--torque-limit", "5", "--noise", "0"])
    assert code == 0
    assert "warning: the torque limits will clip" in capsys.readouterr().err
