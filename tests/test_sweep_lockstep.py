"""Sweeps in lockstep batches (issue 12): ``run_sweep`` groups its tasks into batches that go
through :func:`tsmc_pin.simulation.lockstep.simulate_batch`; the rows must be, bit for bit, the
rows of the same tasks run one by one, on one worker, two worker processes and a Dask cluster,
whatever the batch size."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import pytest

import tsmc_pin as tp
from tsmc_pin import PAPER_URDF, PinocchioModel, bounds
from tsmc_pin.cli import main
from tsmc_pin.errors import ParameterError
from tsmc_pin.sweep import (
    SweepConfig,
    SweepInterrupted,
    SweepTask,
    check_size,
    execution,
    run_simulation,
    run_sweep,
)
from tsmc_pin.sweep.execution import batch_count
from tsmc_pin.sweep.runs import BATCH_RUNNERS, run_batch
from tsmc_pin.testing.arms import ur_like_urdf

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def one_by_one(config: SweepConfig, task: SweepTask):
    """The default runner behind another name: the sweep then runs its tasks one at a time,
    as before lockstep batches (module level, so worker processes can import it)."""
    return run_simulation(config, task)


#: Saturating torque limits, per-sample masses, disturbances, noise and a gain grid; and a
#: grid point whose every run diverges beside one whose runs do not (closed-form model).
CONFIGS = {
    "limits": SweepConfig(
        name="limits",
        samples=5,
        seed=2,
        duration=0.3,
        mass_scale=(0.7, 1.3),
        torque_limits=4.0,
        disturbance=(0.0, 0.5),
        disturbance_omega=(1.0, 8.0),
        grid={"k1": (5.0, 40.0)},
    ),
    "diverging": SweepConfig(
        name="diverging",
        samples=5,
        seed=3,
        duration=1.0,
        dt=1e-2,
        controller_model="closed-form",
        disturbance=(0.0, 0.3),
        grid={"k1": (5.0, 1e9)},
    ),
}


@pytest.fixture(scope="module")
def today():
    """Each configuration's rows with its tasks run one by one."""
    return {
        name: run_sweep(config, workers=1, runner=one_by_one) for name, config in CONFIGS.items()
    }


def _same(a, b):
    assert a.rows == b.rows  # floats compared exactly
    assert a.nominal == b.nominal


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_lockstep_rows_are_the_one_by_one_rows(name, today, caplog):
    config, before = CONFIGS[name], today[name]
    statuses = {row["status"] for row in before.rows + before.nominal}
    if name == "limits":  # the limits clip: the runs saturate
        assert statuses == {"ok"} and all(row["torque_max"] == 4.0 for row in before.rows)
    else:  # the k1 = 1e9 point diverges, the other does not
        assert statuses == {"ok", "diverged"}
        assert any(math.isinf(row["iae"]) for row in before.rows)
    assert len({row["iae"] for row in before.rows}) > 5  # the samples differ
    with caplog.at_level(logging.INFO, logger="tsmc_pin.sweep"):
        serial = run_sweep(config, workers=1)
    assert "12 runs in 1 lockstep batches of up to 12" in caplog.text
    assert serial.backend == "serial"
    _same(serial, before)
    _same(run_sweep(config.replace(batch_size=5), workers=1), before)  # 3 batches of 4
    pool = run_sweep(config, workers=2)
    assert pool.backend == "processes" and pool.workers == 2
    _same(pool, before)


def test_lockstep_rows_on_a_dask_cluster(today):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        for name, config in CONFIGS.items():
            dask = run_sweep(config.replace(batch_size=7), scheduler=cluster.scheduler_address)
            assert dask.backend == "dask" and dask.workers == 2
            _same(dask, today[name])


def test_kept_trajectories_are_the_one_by_one_runs():
    config = CONFIGS["diverging"].replace(samples=2, keep_trajectories=True)
    before = run_sweep(config, workers=1, runner=one_by_one)
    after = run_sweep(config, workers=1)
    _same(after, before)
    assert sorted(after.trajectories) == sorted(before.trajectories) == list(range(6))
    for run, arrays in before.trajectories.items():
        assert sorted(after.trajectories[run]) == sorted(arrays) == ["e", "q", "t", "tau"]
        for key, values in arrays.items():
            assert after.trajectories[run][key].tobytes() == values.tobytes(), (run, key)


def test_runs_lockstep_cannot_do_run_one_by_one_and_say_why(tmp_path, caplog):
    urdf = tmp_path / "ur.urdf"
    urdf.write_text(ur_like_urdf())
    config = SweepConfig(urdf=str(urdf), samples=2, seed=5, duration=0.05)
    with caplog.at_level(logging.INFO, logger="tsmc_pin.sweep"):
        result = run_sweep(config, workers=1)
    assert "not in lockstep: the arm has continuous joints (nq != nv)" in caplog.text
    assert "lockstep batches" not in caplog.text
    _same(result, run_sweep(config, workers=1, runner=one_by_one))


def test_batch_count_shares_the_runs_among_the_workers_under_the_memory_limit(monkeypatch):
    config = SweepConfig(samples=1000)
    runs = config.run_count
    arm = PinocchioModel.from_urdf(PAPER_URDF)
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", "64GiB")
    assert batch_count(config, runs, 1, arm) == 2  # at most MAX_BATCH = 512 runs a batch
    assert batch_count(config, runs, 2, arm) == 2  # one batch per worker
    assert batch_count(config, runs, 3, arm) == 3
    assert batch_count(config, runs, 4, arm) == 4
    assert batch_count(config, 5, 8, arm) == 5  # never more batches than runs
    assert batch_count(config.replace(batch_size=100), runs, 2, arm) == 11  # as asked
    assert batch_count(config.replace(batch_size=2000), runs, 2, arm) == 1
    # A tight memory limit: smaller batches, still a multiple of the workers, and the sweep
    # with its batches fits the limit (check_size passes) where the whole sweep in two
    # batches would not.
    monkeypatch.setenv("TSMC_PIN_MAX_MEMORY", "400MB")
    count = batch_count(config, runs, 2, arm)
    assert count % 2 == 0 and 2 < count < runs
    check_size(config, 2)
    two = bounds.sweep(runs, config.steps, 3, 3, columns=20, workers=2, batch=501)
    assert two.memory > bounds.max_memory()
    # Kept trajectories come back to this process: less room for the batches.
    kept = config.replace(keep_trajectories=True, duration=1.0)
    assert batch_count(kept, runs, 2, arm) > batch_count(config.replace(duration=1.0), runs, 2, arm)
    # The batches differ by at most one run.
    tasks = config.replace(samples=9).tasks()
    assert [len(b) for b in execution._batches(tasks, 4)] == [2, 3, 2, 3]


@pytest.mark.parametrize("value", [0, -1, True, 2.5, "3"])
def test_batch_size_must_be_a_whole_number_of_at_least_one(value):
    with pytest.raises(ParameterError, match="batch_size"):
        SweepConfig(batch_size=value)


@pytest.mark.parametrize("value", ["0", "-2", "true", "1.5", "'3'"])
def test_a_bad_batch_size_in_the_sweep_file_is_exit_2(tmp_path, capsys, value):
    config = tmp_path / "c.toml"
    config.write_text(f"[sweep]\nsamples = 2\nbatch_size = {value}\n")
    argv = ["sweep", "--config", str(config), "--output", str(tmp_path / "out"), "--no-plots"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "batch_size" in err[0], err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["0", "-1", "x", "2.5"])
def test_a_bad_batch_size_option_is_exit_2(tmp_path, capsys, value):
    config = tmp_path / "c.toml"
    config.write_text("[sweep]\nsamples = 2\n")
    argv = ["sweep", "--config", str(config), "--batch-size", value, "--no-plots"]
    with pytest.raises(SystemExit) as stop:
        main([*argv, "--output", str(tmp_path / "out")])
    assert stop.value.code == 2
    assert "--batch-size" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_batch_size_option_reaches_the_sweep(tmp_path, capsys, caplog):
    config = tmp_path / "c.toml"
    config.write_text(
        "[sweep]\nname = 'b'\nsamples = 4\nbatch_size = 5\n[simulation]\nduration = 0.05\n"
    )
    out = tmp_path / "out"
    argv = ["sweep", "--config", str(config), "--workers", "1", "--no-plots", "--no-progress"]
    with caplog.at_level(logging.INFO, logger="tsmc_pin.sweep"):
        assert main([*argv, "--batch-size", "2", "--output", str(out)]) == 0
    assert "5 runs in 3 lockstep batches of up to 2" in caplog.text
    assert json.loads((out / "sweep.json").read_text())["config"]["batch_size"] == 2
    capsys.readouterr()


def test_ctrl_c_keeps_the_finished_batches(monkeypatch):
    config = CONFIGS["limits"].replace(grid={}, samples=10, duration=0.05, batch_size=3)
    full = run_sweep(config, workers=1)
    calls = []

    def interrupted(config, tasks):  # Ctrl-C while the third batch runs
        calls.append(len(tasks))
        if len(calls) == 3:
            raise KeyboardInterrupt
        return run_batch(config, tasks)

    monkeypatch.setitem(BATCH_RUNNERS, run_simulation, interrupted)
    with pytest.raises(SweepInterrupted) as info:
        run_sweep(config, workers=1)
    partial = info.value.result
    assert calls == [2, 3, 3]  # 11 runs in batches of 2, 3, 3 and 3
    assert partial.interrupted and partial.runs == 5
    assert partial.nominal == full.nominal and partial.rows == full.rows[:4]


def test_progress_advances_per_batch(monkeypatch):
    import tqdm

    updates = []

    class Bar:  # records what the sweep tells its progress bar
        def __init__(self, total, **kwargs):
            updates.append(("total", total))

        def update(self, count):
            updates.append(("update", count))

        def close(self):
            updates.append(("close", None))

    monkeypatch.setattr(tqdm, "tqdm", Bar)
    config = CONFIGS["limits"].replace(grid={}, samples=4, duration=0.05, batch_size=2)
    run_sweep(config, workers=1, progress=True)
    # 5 runs in batches of at most 2: 1, 2 and 2
    assert updates == [("total", 5), ("update", 1), ("update", 2), ("update", 2), ("close", None)]


def test_a_point_to_point_sweep_on_a_7_dof_arm_in_lockstep(caplog):
    panda = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
    reference = {
        "kind": "point-to-point",
        "start": [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8],
        "target": [0.8, 0.3, -0.5, -1.5, 0.6, 1.2, -0.4],
    }
    config = SweepConfig(
        urdf=str(panda), reference=reference, samples=3, seed=4, duration=0.2,
        disturbance=(0.0, 0.5),
    )  # fmt: skip
    with caplog.at_level(logging.INFO, logger="tsmc_pin.sweep"):
        batched = run_sweep(config, workers=1)
    assert "4 runs in 1 lockstep batches" in caplog.text
    _same(batched, run_sweep(config, workers=1, runner=one_by_one))


def test_a_task_space_sweep_runs_one_by_one_and_says_why(caplog):
    config = SweepConfig.from_toml(EXAMPLES / "panda_like_task_space_sweep.toml")
    config = config.replace(samples=1, duration=0.1)
    with caplog.at_level(logging.INFO, logger="tsmc_pin.sweep"):
        result = run_sweep(config, workers=1)
    assert "not in lockstep: a task-space reference: its rows need each run's tool path" in (
        caplog.text
    )
    assert all("tool_position_iae" in row for row in result.rows + result.nominal)
    _same(result, run_sweep(config, workers=1, runner=one_by_one))


def test_an_arm_with_mimic_joints_runs_one_by_one_and_says_why(tmp_path, caplog):
    link = (
        '<link name="{}"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>'
        '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>'
    )
    joint = (
        '<joint name="{}" type="revolute"><parent link="{}"/><child link="{}"/>'
        '<origin xyz="0 0.3 0"/><axis xyz="0 0 1"/>'
        '<limit lower="-3" upper="3" effort="100" velocity="10"/>{}</joint>'
    )
    urdf = tmp_path / "mimic.urdf"
    urdf.write_text(
        '<robot name="mimic"><link name="base"/>'
        + link.format("l1") + link.format("l2") + link.format("l3")
        + joint.format("j1", "base", "l1", "") + joint.format("j2", "l1", "l2", "")
        + joint.format("j3", "l2", "l3", '<mimic joint="j2"/>')
        + "</robot>"
    )  # fmt: skip
    config = SweepConfig(urdf=str(urdf), samples=2, seed=1, duration=0.05, amplitude=0.1)
    with caplog.at_level(logging.INFO, logger="tsmc_pin.sweep"):
        result = run_sweep(config, workers=1)
    assert "not in lockstep: the arm has mimic joints" in caplog.text
    _same(result, run_sweep(config, workers=1, runner=one_by_one))
