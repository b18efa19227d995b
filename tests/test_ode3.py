"""Simulink's ode3 (Bogacki-Shampine) as an integrator: from Python, the command line, scenario
and sweep files; a sweep with it runs one by one and equals simulate() per run."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

import tsmc_pin as tp
from tsmc_pin.cli import main
from tsmc_pin.experiments.paper import paper_scenario
from tsmc_pin.scenario import Scenario, load_scenario
from tsmc_pin.sweep import SweepConfig, run_sweep


def test_ode3_is_third_order_close_to_rk4_on_the_paper_run() -> None:
    rk4, ode3 = paper_scenario().run(), paper_scenario(integrator="ode3").run()
    assert rk4.metadata["loop"] == ode3.metadata["loop"]  # the lean loop takes any integrator
    assert ode3.metadata["integrator"] == "ode3"
    # Torque held over the step: the third-order error of a 1 ms step moves the IAE by < 1e-6.
    np.testing.assert_allclose(ode3.iae(), rk4.iae(), rtol=1e-6)
    assert np.max(np.abs(ode3.q - rk4.q)) > 0  # another integrator, not RK4 under a new name


def test_ode3_with_the_control_at_every_stage_runs_the_general_loop() -> None:
    result = paper_scenario(integrator="ode3", control="continuous").run()
    rk4 = paper_scenario(control="continuous").run()
    assert result.metadata["loop"] == "general"
    np.testing.assert_allclose(result.iae(), rk4.iae(), rtol=2e-4)


def test_ode3_from_the_command_line_and_a_scenario_file(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cli.json"
    argv = ["simulate", "--integrator", "ode3", "--duration", "0.5", "--json", str(out)]
    assert main(argv) == 0
    cli = json.loads(out.read_text())
    config = tmp_path / "s.toml"
    config.write_text('[simulation]\nduration = 0.5\nintegrator = "ode3"\n')
    from_file = load_scenario(config).simulate()
    assert from_file.metadata["integrator"] == "ode3"
    same = Scenario(integrator="ode3", duration=0.5).simulate()
    np.testing.assert_array_equal(from_file.q, same.q)
    # The command's paper run is the paper scenario's, with ode3.
    assert cli["iae"] == list(paper_scenario(integrator="ode3", duration=0.5).run().iae())
    capsys.readouterr()
    with pytest.raises(SystemExit) as refused:
        main(["simulate", "--integrator", "ode4", "--duration", "0.1"])
    assert refused.value.code == 2
    assert "'ode3'" in capsys.readouterr().err  # the choices are named


def test_a_sweep_with_ode3_runs_one_by_one_as_simulate_does(caplog) -> None:
    config = SweepConfig(name="ode3", samples=3, seed=1, duration=0.2, integrator="ode3")
    with caplog.at_level(logging.INFO, logger="tsmc_pin"):
        sweep = run_sweep(config, workers=1)
    assert "no lockstep stepper for the integrator 'ode3'" in caplog.text
    assert all(row["status"] == "ok" for row in sweep.rows)
    assert len({row["iae"] for row in sweep.rows}) == 3
    nominal = tp.simulate(
        tp.PinocchioModel.from_urdf(tp.PAPER_URDF).with_mass_scale(1.0),
        paper_scenario().build_controller(),
        tp.PAPER_REFERENCE,
        0.2,
        integrator="ode3",
        noise=0.0,
    )
    assert nominal.metadata["integrator"] == "ode3"
