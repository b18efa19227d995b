"""Sweeps: configuration, seeding determinism across executors, summaries, files, interruption."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tsmc_pin.cli import main
from tsmc_pin.errors import InputError, ParameterError
from tsmc_pin.sweep import (
    NOMINAL,
    RunOutput,
    SweepConfig,
    SweepInterrupted,
    SweepResult,
    SweepTask,
    draw,
    read_csv,
    run_simulation,
    run_sweep,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def surrogate(config: SweepConfig, task: SweepTask) -> RunOutput:
    """A cheap stand-in for a simulation: numbers from the task's own draws only."""
    rng = task.rng(config.seed)
    gains = dict(task.gains)
    noise = rng.normal(size=5)
    iae = float(np.sum(noise**2) * gains.get("k1", 1.0))
    row = {
        "run": task.run,
        "point": task.point,
        "sample": task.sample,
        **gains,
        "status": "ok",
        "iae": 0.0 if task.sample == NOMINAL else iae,
        "max_abs_e": 0.0 if task.sample == NOMINAL else float(np.max(np.abs(noise))),
    }
    return RunOutput(row, 0.0, {"e": noise} if config.keep_trajectories else None)


def interrupting(config: SweepConfig, task: SweepTask) -> RunOutput:
    """The surrogate, but Ctrl-C arrives while run 4 is running."""
    if task.run == 4:
        raise KeyboardInterrupt
    return surrogate(config, task)


def _short(**changes):
    """The paper scenario, shortened so that a run takes a few milliseconds."""
    base = SweepConfig(
        samples=3, seed=11, duration=0.05, disturbance=(0.0, 0.3), disturbance_omega=(1.0, 3.0)
    )
    return base.replace(**changes)


# Configuration.


def test_example_configs_load():
    paper = SweepConfig.from_toml(EXAMPLES / "paper_monte_carlo.toml")
    assert paper.samples == 1000
    assert paper.controller_model == "closed-form"
    assert paper.gains == {"beta": 3.0, "gamma": 1.5, "k1": 35.0, "k2": 35.0, "rho": 0.9}
    assert paper.mass_scale == (0.9, 1.1)
    grid = SweepConfig.from_toml(EXAMPLES / "paper_gain_grid.toml")
    assert grid.grid == {"k1": (5.0, 15.0, 35.0, 70.0), "beta": (1.0, 3.0, 6.0)}
    assert len(grid.points) == 12
    # one nominal + 20 samples per point
    assert len(grid.tasks()) == 12 * 21


@pytest.mark.parametrize(
    ("data", "name"),
    [
        ({"sweep": {"sampels": 3}}, "[sweep] key"),
        ({"simulaton": {}}, "table"),
        ({"controller": {"name": "pid"}}, "controller"),
        ({"controller": {"name": "ctc", "k1": 3.0}}, "gain 'k1'"),
        ({"grid": {"rho2": [1, 2]}}, "grid 'rho2'"),
        ({"grid": {"k1": []}}, "grid 'k1'"),
        ({"sweep": {"samples": -1}}, "samples"),
        ({"sweep": {"samples": 2.5}}, "samples"),
        ({"simulation": {"dt": 0}}, "dt"),
        ({"simulation": {"duration": 0.01, "dt": 0.1}}, "dt"),
        ({"uncertainty": {"mass_scale": [1.2, 0.8]}}, "mass_scale"),
        ({"uncertainty": {"mass_scale": [0.0, 1.0]}}, "mass_scale"),
        ({"uncertainty": {"disturbance": [-1.0, 1.0]}}, "disturbance"),
        ({"uncertainty": {"noise": -1e-4}}, "noise"),
        ({"model": {"urdf": "arm.urdf", "controller_model": "closed-form"}}, "controller_model"),
    ],
)
def test_bad_config_names_the_value(data, name):
    with pytest.raises(ParameterError) as info:
        SweepConfig.from_dict(data)
    assert info.value.name == name


def test_bad_toml_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        SweepConfig.from_toml(tmp_path / "missing.toml")
    (tmp_path / "bad.toml").write_text("[sweep\nsamples = 3\n")
    with pytest.raises(InputError, match="not valid TOML"):
        SweepConfig.from_toml(tmp_path / "bad.toml")


def test_relative_urdf_is_relative_to_the_file(tmp_path):
    (tmp_path / "c.toml").write_text('[model]\nurdf = "arms/a.urdf"\n')
    assert SweepConfig.from_toml(tmp_path / "c.toml").urdf == str(tmp_path / "arms" / "a.urdf")


# Seeding.


def test_draws_depend_only_on_seed_and_sample():
    config = _short(mass_scale=(0.5, 1.5))
    a = draw(config, SweepTask(0, 0, 2), 3, 3)
    b = draw(config, SweepTask(99, 5, 2, (("k1", 1.0),)), 3, 3)
    c = draw(config, SweepTask(0, 0, 3), 3, 3)
    assert a == b
    assert a != c
    assert all(0.5 <= s <= 1.5 for s in a.mass_scale)
    # The same numbers as the sample-th child of SeedSequence(seed).spawn(...).
    child = np.random.SeedSequence(config.seed).spawn(3)[2]
    assert a.mass_scale == tuple(np.random.default_rng(child).uniform(0.5, 1.5, 3).tolist())
    nominal = draw(config, SweepTask(0, 0, NOMINAL), 3, 3)
    assert nominal.mass_scale == (1.0, 1.0, 1.0)
    assert nominal.noise_seed is None and nominal.disturbance is None


def test_surrogate_same_rows_serial_processes_and_dask():
    config = SweepConfig(samples=6, seed=3, grid={"k1": (1.0, 2.0)})
    serial = run_sweep(config, workers=1, runner=surrogate)
    pool = run_sweep(config, workers=2, runner=surrogate)
    assert serial.backend == "serial" and pool.backend == "processes"
    assert len(serial.rows) == 12 and len(serial.nominal) == 2
    assert [row["run"] for row in serial.rows] == sorted(row["run"] for row in serial.rows)
    assert pool.rows == serial.rows
    assert pool.nominal == serial.nominal
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        dask = run_sweep(config, scheduler=cluster.scheduler_address, runner=surrogate)
    assert dask.backend == "dask" and dask.workers == 2
    assert dask.rows == serial.rows
    assert dask.nominal == serial.nominal


def test_simulations_same_rows_serial_and_processes():
    config = _short()
    serial = run_sweep(config, workers=1)
    pool = run_sweep(config, workers=2)
    assert pool.rows == serial.rows  # bit-for-bit: floats compared exactly
    assert pool.nominal == serial.nominal
    assert all(row["status"] == "ok" for row in serial.rows)
    # Different samples differ; the nominal run has nominal masses and no disturbance.
    assert len({row["iae"] for row in serial.rows}) == 3
    nominal = serial.nominal[0]
    assert nominal["mass_scale_link1"] == 1.0 and nominal["disturbance_joint2"] == 0.0


def _direct_run(config, task, **initial):
    """The run of ``task`` simulated by hand, without the sweep machinery."""
    import tsmc_pin as tp
    from tsmc_pin.controllers import TSMC
    from tsmc_pin.references import Sinusoid
    from tsmc_pin.simulation import simulate

    uncertainty = draw(config, task, 3, 3)
    plant = tp.PinocchioModel.from_urdf(tp.PAPER_URDF).with_mass_scale(uncertainty.mass_scale)
    result = simulate(
        plant,
        TSMC(tp.PinocchioModel.from_urdf(tp.PAPER_URDF)),
        Sinusoid(0.2, 2.0, 2.0),
        config.duration,
        config.dt,
        noise=config.noise,
        seed=uncertainty.noise_seed,
        disturbance=uncertainty.disturbance,
        **initial,
    )
    return result, uncertainty


def test_simulation_row_matches_a_direct_simulation():
    config = _short()
    task = SweepTask(1, 0, 0)
    row = run_simulation(config, task).row
    result, uncertainty = _direct_run(config, task)
    assert row["iae"] == pytest.approx(float(np.sum(result.iae())), rel=1e-12)
    assert row["max_abs_e_joint2"] == pytest.approx(float(np.max(np.abs(result.e[:, 1]))))
    assert row["mass_scale_link2"] == uncertainty.mass_scale[1]
    assert row["disturbance_joint3"] == uncertainty.disturbance.amplitude[2]


def test_diverged_run_is_a_row_with_infinite_iae():
    config = _short(gains={"k1": 1e9, "k2": 1e9}, samples=1, nominal=False, dt=1e-2, duration=0.5)
    result = run_sweep(config, workers=1)
    (row,) = result.rows
    assert row["status"] == "diverged"
    assert math.isinf(row["iae"])
    (entry,) = result.summary()
    assert entry["diverged"] == 1 and math.isinf(entry["iae_worst"])


# Summaries and files.


def test_summary_percentiles_and_worst_case():
    config = SweepConfig(samples=40, seed=5, grid={"k1": (1.0, 3.0)})
    result = run_sweep(config, workers=1, runner=surrogate)
    summary = result.summary()
    assert [entry["k1"] for entry in summary] == [1.0, 3.0]
    for entry in summary:
        values = np.array([r["iae"] for r in result.rows if r["point"] == entry["point"]])
        assert entry["runs"] == 40
        assert entry["iae_worst"] == values.max()
        assert entry["iae_p95"] == pytest.approx(np.percentile(values, 95))
        assert entry["iae_p50"] <= entry["iae_p90"] <= entry["iae_p99"] <= entry["iae_worst"]
        worst = next(r for r in result.rows if r["iae"] == values.max())
        assert entry["iae_worst_sample"] == worst["sample"]
        assert entry["iae_nominal"] == 0.0
    # Common random numbers: point 1 sees the same draws, scaled by k1 = 3.
    assert summary[1]["iae_worst"] == pytest.approx(3 * summary[0]["iae_worst"])


def test_dataframe_has_one_row_per_run():
    pd = pytest.importorskip("pandas")
    result = run_sweep(SweepConfig(samples=5, grid={"k1": (1.0, 2.0)}), workers=1, runner=surrogate)
    frame = result.to_dataframe()
    assert isinstance(frame, pd.DataFrame)
    assert len(frame) == 10 and {"run", "k1", "iae", "max_abs_e"} <= set(frame.columns)
    assert len(result.to_dataframe(nominal=True)) == 12


def test_save_writes_tables_report_and_plots(tmp_path):
    config = SweepConfig(
        samples=8, seed=2, grid={"k1": (1.0, 2.0), "beta": (1.0, 2.0, 3.0)}, keep_trajectories=True
    )
    result = run_sweep(config, workers=1, runner=surrogate)
    written = result.save(tmp_path / "out")
    names = {p.name for p in written}
    assert names == {
        "runs.csv",
        "nominal.csv",
        "sweep.json",
        "trajectories.npz",
        "iae_histogram.png",
        "gain_heatmap.png",
    }
    assert read_csv(tmp_path / "out" / "runs.csv") == result.rows  # exact round trip
    report = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert report["runs"] == report["expected_runs"] == 6 * 9
    assert report["summary"] == json.loads(json.dumps(result.summary()))
    assert {"numpy", "pinocchio", "compiled_laws"} <= set(report["environment"])
    for png in ("iae_histogram.png", "gain_heatmap.png"):
        assert (tmp_path / "out" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with np.load(tmp_path / "out" / "trajectories.npz") as data:
        assert len(data.files) == 6 * 9
    assert not list((tmp_path / "out").glob(".*.tmp"))  # atomic writes leave no temp file


def test_heatmap_needs_one_or_two_gains(tmp_path):
    result = SweepResult(SweepConfig(samples=1))
    with pytest.raises(ParameterError, match="one or two gains"):
        result.plot_heatmap(tmp_path / "h.png")


def test_workers_must_be_positive():
    with pytest.raises(ParameterError, match="workers"):
        run_sweep(SweepConfig(samples=1), workers=0, runner=surrogate)


# Interruption.


def test_interrupt_keeps_finished_runs():
    config = SweepConfig(samples=10, seed=1)
    with pytest.raises(SweepInterrupted) as info:
        run_sweep(config, workers=1, runner=interrupting)
    partial = info.value.result
    assert isinstance(info.value, KeyboardInterrupt)
    assert partial.interrupted
    assert partial.runs == 4  # runs 0 (nominal) to 3 finished before run 4
    full = run_sweep(config, workers=1, runner=surrogate)
    assert partial.rows == full.rows[:3]


def test_cli_interrupt_saves_and_exits_130(tmp_path, monkeypatch, capsys):
    import tsmc_pin.sweep.execution as execution

    monkeypatch.setattr(execution, "run_simulation", interrupting)
    config = tmp_path / "c.toml"
    config.write_text("[sweep]\nname = 'stop'\nsamples = 10\n")
    status = main(
        [
            "sweep",
            "--config",
            str(config),
            "--workers",
            "1",
            "--output",
            str(tmp_path / "out"),
            "--no-progress",
            "--no-plots",
        ]
    )
    assert status == 130
    assert "interrupted: 4 of 11 runs" in capsys.readouterr().err
    assert len(read_csv(tmp_path / "out" / "runs.csv")) == 3
    report = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert report["interrupted"] is True and report["runs"] == 4


# The command line.


def test_cli_runs_a_small_sweep(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text(
        "[sweep]\nname = 'tiny'\nsamples = 2\nseed = 4\n"
        "[grid]\nk1 = [20.0, 35.0]\n"
        "[simulation]\nduration = 0.05\n"
    )
    out = tmp_path / "out"
    status = main(
        ["sweep", "--config", str(config), "--workers", "1", "--output", str(out), "--no-progress"]
    )
    assert status == 0
    text = capsys.readouterr().out
    assert "IAE worst" in text and "6 simulations" in text
    rows = read_csv(out / "runs.csv")
    assert [row["k1"] for row in rows] == [20.0, 20.0, 35.0, 35.0]
    assert (out / "gain_heatmap.png").exists() and (out / "iae_histogram.png").exists()


def test_cli_bad_config_is_exit_2(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text("[sweep]\nsamples = -3\n")
    assert main(["sweep", "--config", str(config)]) == 2
    assert "samples = -3" in capsys.readouterr().err


def test_reference_defaults_per_arm():
    import tsmc_pin as tp
    from tsmc_pin.references.arm import default_reference
    from tsmc_pin.sweep.runs import sweep_reference as build_reference

    paper = build_reference(SweepConfig(), None)
    assert (paper.offset, paper.amplitude, paper.omega, paper.phase) == (0.2, 2.0, 2.0, 0.0)
    assert build_reference(SweepConfig(omega=1.0), None).omega == 1.0
    urdf = tp.urdf_dir() / "examples" / "planar_2dof.urdf"
    model = tp.PinocchioModel.from_urdf(urdf)
    config = SweepConfig(urdf=str(urdf), amplitude=0.1)
    reference = build_reference(config, model)
    expected = default_reference(model)
    np.testing.assert_array_equal(reference.offset, expected.offset)
    np.testing.assert_array_equal(reference.omega, expected.omega)
    assert reference.amplitude == 0.1
    with pytest.raises(ParameterError, match="offset"):
        SweepConfig(offset="high")


def test_unreachable_scheduler_is_a_parameter_error(monkeypatch):
    import socket

    import tsmc_pin.sweep.execution as execution

    pytest.importorskip("distributed")
    monkeypatch.setattr(execution, "DASK_CONNECT_TIMEOUT", "1s")
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(ParameterError) as info:
        run_sweep(SweepConfig(samples=1), scheduler=f"tcp://127.0.0.1:{port}", runner=surrogate)
    assert info.value.name == "scheduler"


def test_cli_on_a_dask_cluster_matches_local_cores(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    config = tmp_path / "c.toml"
    config.write_text("[sweep]\nname = 'd'\nsamples = 3\nseed = 8\n[simulation]\nduration = 0.05\n")
    local, remote = tmp_path / "local", tmp_path / "dask"
    argv = ["sweep", "--config", str(config), "--no-progress", "--no-plots"]
    assert main([*argv, "--workers", "2", "--output", str(local)]) == 0
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        assert main([*argv, "--scheduler", cluster.scheduler_address, "--output", str(remote)]) == 0
    assert "on Dask scheduler tcp://" in capsys.readouterr().out
    assert (remote / "runs.csv").read_text() == (local / "runs.csv").read_text()
    assert (remote / "nominal.csv").read_text() == (local / "nominal.csv").read_text()


def test_bad_gains_and_urdf_stop_the_sweep_before_it_starts(tmp_path):
    from tsmc_pin.errors import InvalidGainError, UrdfError

    with pytest.raises(InvalidGainError) as info:
        run_sweep(SweepConfig(samples=2, grid={"gamma": (1.5, 2.5)}), runner=surrogate)
    assert info.value.name == "gamma"
    with pytest.raises(InvalidGainError, match="k1"):
        run_sweep(SweepConfig(samples=2, gains={"k1": -1.0}), runner=surrogate)
    with pytest.raises(UrdfError):
        run_sweep(SweepConfig(samples=2, urdf=str(tmp_path / "none.urdf")), runner=surrogate)
    with pytest.raises(ParameterError, match="reference"):
        run_sweep(SweepConfig(samples=1, offset=(0.1, 0.2)), runner=surrogate)


def test_initial_state_reaches_the_simulation():
    config = _short().replace(q0=0.0, v0=[0.0, 0.5, 0.0])
    task = SweepTask(1, 0, 0)
    row = run_simulation(config, task).row
    result, _ = _direct_run(config, task, q0=0.0, v0=[0.0, 0.5, 0.0])
    assert row["iae"] == pytest.approx(float(np.sum(result.iae())), rel=1e-12)
    started_on_reference = run_simulation(_short(), task).row["iae"]
    assert row["iae"] > started_on_reference  # the initial error adds to the IAE


@pytest.mark.parametrize("value", [float("nan"), "zero", [0.0, float("inf"), 0.0]])
def test_bad_initial_state_is_refused(value):
    with pytest.raises(ParameterError):
        SweepConfig(q0=value)


@pytest.mark.parametrize("urdf", [None, "examples/planar_2dof.urdf"])
def test_the_nominal_run_is_the_run_simulate_makes(urdf):
    """Same arm, defaults, gains and reference: the sweep's nominal row equals a Scenario's run."""
    import tsmc_pin as tp
    from tsmc_pin.scenario import Scenario

    path = None if urdf is None else str(tp.urdf_dir() / urdf)
    # Pinocchio's ABA, as simulate(): a noise-free run's last digits follow any last-bit
    # change of its dynamics (tests/test_sweep_lockstep.py, NOMINAL_TOLERANCE).
    config = SweepConfig(urdf=path, samples=0, duration=1.0, amplitude=0.1, dynamics="pinocchio")
    row = run_sweep(config, workers=1).nominal[0]
    model = tp.PinocchioModel.from_urdf(path or tp.PAPER_URDF)
    from tsmc_pin.sweep.runs import sweep_reference

    scenario = Scenario(
        urdf=path,
        preset="paper" if path is None else "arm",
        controller_model="pinocchio",
        reference=sweep_reference(config, model),
        duration=1.0,
        mass_scale=1.0,
        noise=0.0,
    )
    run = scenario.build()
    result = run.replace(options=run.options.replace(q0=None, v0=None)).simulate()
    assert row["sample"] == -1
    assert row["iae"] == pytest.approx(float(np.sum(result.iae())), rel=1e-12)
    if path is not None:  # the arm defaults, not the paper's gains
        assert run.controller.parameters()["k1"] == pytest.approx(300.0)
