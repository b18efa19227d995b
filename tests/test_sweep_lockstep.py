"""Sweeps in lockstep batches (issue 12): ``run_sweep`` groups its tasks into batches that go
through :func:`tsmc_pin.simulation.lockstep.simulate_batch`; the rows must be the rows of the
same tasks run one by one -- bit for bit on Pinocchio's ABA (``dynamics = "pinocchio"``, or
without numba), to 1e-12 on the compiled dynamics -- and, bit for bit, the same on one
worker, two worker processes and a Dask cluster, whatever the batch size."""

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
from tsmc_pin.models import compiled_tree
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


#: Whether the default (``dynamics = "auto"``) batches run the compiled dynamics here.
COMPILED = compiled_tree.kernels() is not None


#: A nominal run (no noise, no disturbance) tracks to ~1e-7 rad, where the TSMC term
#: sig(ė)^(2-γ) is not Lipschitz (a difference δ in ė becomes ~δ^(1/2) in the acceleration):
#: any last-bit change of the run moves its state by ~1e-10 rad and a torque by ~1e-3 N m.
#: Measured on the Panda-like point-to-point row (test_a_noise_free_run_follows_the_last_bit):
#: compiled vs Pinocchio's dynamics q 1.25e-10 rad, torque_max 1.29e-3 N m (5.6e-5 relative),
#: IAE 1.35e-12 (of 6.5e-7); simulate()'s own numba vs numpy laws, both on Pinocchio's ABA,
#: q 1.04e-10, torque_max 1.29e-3, IAE 1.1e-12. Noise-free rows are held to that spread
#: (1e-4 relative); rows with measurement noise to 1e-12.
NOMINAL_TOLERANCE = 1e-4


def _close(a, b, tolerance=1e-12):
    """The rows of ``a`` are those of ``b``: the same runs, statuses and draws, every number
    within ``tolerance`` of ``b``'s (relative above 1; :data:`NOMINAL_TOLERANCE` for nominal
    runs), infinities equal."""
    for got, want in zip([*a.rows, *a.nominal], [*b.rows, *b.nominal], strict=True):
        assert got.keys() == want.keys()
        tol = NOMINAL_TOLERANCE if want["sample"] == -1 else tolerance
        for key, value in want.items():
            if isinstance(value, float) and math.isfinite(value):
                assert abs(got[key] - value) <= tol * max(1.0, abs(value)), (key, got, want)
            else:
                assert got[key] == value, (key, got, want)
    assert len(a.rows) == len(b.rows) and len(a.nominal) == len(b.nominal)


def _one_by_one_rows(a, b):
    """The lockstep sweep ``a`` has the one-by-one rows ``b``: exactly on Pinocchio's ABA."""
    if COMPILED and a.config.dynamics != "pinocchio":
        _close(a, b)
    else:
        _same(a, b)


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
    _one_by_one_rows(serial, before)
    _same(run_sweep(config.replace(batch_size=5), workers=1), serial)  # 3 batches of 4
    pool = run_sweep(config, workers=2)  # batches of 6, too small for threads
    assert pool.backend == "processes" and pool.workers == 2
    _same(pool, serial)
    threads = run_sweep(config, workers=2, parallel="threads")
    assert threads.backend == "threads" and threads.workers == 2
    _same(threads, serial)
    exact = run_sweep(config.replace(dynamics="pinocchio", batch_size=5), workers=1)
    _same(exact, before)  # Pinocchio's ABA: the one-by-one rows bit for bit
    threads = run_sweep(
        config.replace(dynamics="pinocchio", batch_size=5), workers=2, parallel="threads"
    )
    assert threads.backend == "threads"
    _same(threads, exact)


@pytest.mark.skipif(not COMPILED, reason="numba is not installed")
def test_a_noise_free_run_follows_the_last_bit(monkeypatch):
    """Why noise-free rows get NOMINAL_TOLERANCE: simulate()'s numba and numpy laws (one last
    bit apart, both on Pinocchio's ABA) move the nominal row of this sweep as much as the
    compiled dynamics do, while the noisy rows agree to 1e-12 either way."""
    panda = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
    reference = {
        "kind": "point-to-point",
        "start": [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8],
        "target": [0.8, 0.3, -0.5, -1.5, 0.6, 1.2, -0.4],
    }
    config = SweepConfig(urdf=str(panda), reference=reference, samples=2, seed=4, duration=0.2)
    compiled = run_sweep(config, workers=1)
    pinocchio = run_sweep(config.replace(dynamics="pinocchio"), workers=1)
    monkeypatch.setenv("TSMC_PIN_JIT", "0")
    numpy_laws = run_sweep(config.replace(dynamics="pinocchio"), workers=1)
    for key in ("torque_max", "iae"):
        spread = abs(numpy_laws.nominal[0][key] - pinocchio.nominal[0][key])
        moved = abs(compiled.nominal[0][key] - pinocchio.nominal[0][key])
        assert spread > 1e-13  # the law itself: not determined to the last bit
        assert moved < 10 * spread
        assert moved < NOMINAL_TOLERANCE * abs(pinocchio.nominal[0][key])
    _close(compiled, pinocchio)
    _close(numpy_laws, pinocchio)


def test_lockstep_rows_on_a_dask_cluster(today):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        for name, config in CONFIGS.items():
            dask = run_sweep(config.replace(batch_size=7), scheduler=cluster.scheduler_address)
            assert dask.backend == "dask" and dask.workers == 2
            _same(dask, run_sweep(config, workers=1))
            _one_by_one_rows(dask, today[name])


def test_kept_trajectories_are_the_one_by_one_runs():
    config = CONFIGS["diverging"].replace(samples=2, keep_trajectories=True)
    before = run_sweep(config, workers=1, runner=one_by_one)
    after = run_sweep(config.replace(dynamics="pinocchio"), workers=1)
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


def test_the_dynamics_of_a_sweep_from_its_file_and_the_command_line(tmp_path, capsys):
    """``[sweep] dynamics`` and ``--dynamics`` choose the batches' dynamics; the file's value
    is overridden by the option, recorded in sweep.json, and the Pinocchio rows are the
    one-by-one rows bit for bit."""
    config = tmp_path / "c.toml"
    config.write_text(
        "[sweep]\nname = 'd'\nsamples = 3\ndynamics = 'pinocchio'\n[simulation]\nduration = 0.05\n"
    )
    loaded = SweepConfig.from_toml(config)
    assert loaded.dynamics == "pinocchio"
    argv = ["sweep", "--config", str(config), "--workers", "1", "--no-plots", "--no-progress"]
    assert main([*argv, "--output", str(tmp_path / "file")]) == 0
    report = json.loads((tmp_path / "file" / "sweep.json").read_text())
    assert report["config"]["dynamics"] == "pinocchio"
    assert report["environment"]["compiled_dynamics"] is COMPILED
    run_sweep(loaded, workers=1, runner=one_by_one).save(tmp_path / "again", plots=False)
    assert (tmp_path / "file" / "runs.csv").read_text() == (
        tmp_path / "again" / "runs.csv"
    ).read_text()
    assert main([*argv, "--dynamics", "auto", "--output", str(tmp_path / "auto")]) == 0
    report = json.loads((tmp_path / "auto" / "sweep.json").read_text())
    assert report["config"]["dynamics"] == "auto"
    capsys.readouterr()


@pytest.mark.parametrize(
    ("where", "value"), [("file", "'fast'"), ("file", "1"), ("option", "fast")]
)
def test_a_bad_dynamics_is_exit_2_before_any_run(tmp_path, capsys, where, value):
    config = tmp_path / "c.toml"
    text = "[sweep]\nsamples = 2\n"
    if where == "file":
        text += f"dynamics = {value}\n"
    config.write_text(text)
    argv = ["sweep", "--config", str(config), "--no-plots", "--output", str(tmp_path / "out")]
    if where == "option":  # argparse's choices
        with pytest.raises(SystemExit) as stop:
            main([*argv, "--dynamics", value])
        assert stop.value.code == 2
    else:
        assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "dynamics" in err  # one line naming it
    if "fast" in value:  # and the allowed values
        assert "'auto'" in err and "'compiled'" in err and "'pinocchio'" in err
    else:
        assert "dynamics = 1 is not allowed: expected a string" in err
    assert not (tmp_path / "out").exists()


def test_compiled_dynamics_refused_where_they_cannot_run(tmp_path):
    """``dynamics="compiled"`` on an arm with a continuous joint names the joint kind; an
    unknown value is refused; ``"auto"`` runs it on Pinocchio's ABA, one by one."""
    from tsmc_pin.simulation import SimulationOptions
    from tsmc_pin.simulation.lockstep import BatchSample, simulate_batch

    urdf = tmp_path / "ur.urdf"
    urdf.write_text(ur_like_urdf())
    plant = PinocchioModel.from_urdf(urdf)
    controller = tp.TSMC(plant)
    options = SimulationOptions(duration=0.01)
    reference = tp.Sinusoid(0.1, 1.0, 0.0)
    with pytest.raises(ParameterError, match="not every joint is one revolute or prismatic"):
        simulate_batch(plant, controller, reference, options, [BatchSample()], dynamics="compiled")
    with pytest.raises(ParameterError, match="'auto' or 'compiled' or 'pinocchio'"):
        simulate_batch(plant, controller, reference, options, [BatchSample()], dynamics="fast")
    (outcome,) = simulate_batch(plant, controller, reference, options, [BatchSample()])
    assert outcome.engine == "serial"


def test_a_sweep_asking_for_compiled_dynamics_it_cannot_have_is_refused_up_front(tmp_path):
    urdf = tmp_path / "ur.urdf"
    urdf.write_text(ur_like_urdf())  # continuous joints: one by one, on Pinocchio's ABA
    config = SweepConfig(urdf=str(urdf), samples=2, duration=0.05, dynamics="compiled")
    with pytest.raises(ParameterError, match="the runs cannot go in lockstep: the arm has cont"):
        run_sweep(config, workers=1)
    assert run_sweep(config.replace(dynamics="auto"), workers=1).runs == 3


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
    _one_by_one_rows(batched, run_sweep(config, workers=1, runner=one_by_one))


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


def test_local_workers_are_threads_for_compiled_batches_else_processes(tmp_path):
    """``parallel="auto"``: threads where the batches step in compiled code (they release the
    GIL), processes otherwise; ``"threads"`` is refused, naming why, where runs go one by
    one (a run in progress could not be stopped in a thread)."""
    from tsmc_pin.sweep import local_workers

    paper = SweepConfig(samples=63, duration=0.05)  # two batches of 32 on 2 workers
    assert local_workers(paper, workers=2) == ("threads" if COMPILED else "processes")
    assert local_workers(paper.replace(dynamics="pinocchio"), workers=2) == "processes"
    assert local_workers(paper, parallel="threads") == "threads"
    assert local_workers(paper, parallel="processes") == "processes"
    assert local_workers(paper, one_by_one) == "processes"
    with pytest.raises(ParameterError, match="runs go one by one: a runner of its own"):
        local_workers(paper, one_by_one, "threads")
    # Small batches hold the GIL most of the time: processes.
    assert local_workers(paper.replace(batch_size=4), workers=2) == "processes"
    assert local_workers(paper.replace(samples=29), workers=2) == "processes"  # 15 a batch
    with pytest.raises(ParameterError, match="'auto' or 'threads' or 'processes'"):
        run_sweep(paper, parallel="fork")
    urdf = tmp_path / "ur.urdf"
    urdf.write_text(ur_like_urdf())  # continuous joints: one by one
    ur = SweepConfig(urdf=str(urdf), samples=2, duration=0.05)
    assert local_workers(ur) == "processes"
    with pytest.raises(ParameterError, match="one by one: the arm has continuous joints"):
        run_sweep(ur, workers=2, parallel="threads")


def test_a_refused_parallel_option_is_one_line_and_exit_2_before_any_run(tmp_path, capsys):
    urdf = tmp_path / "ur.urdf"
    urdf.write_text(ur_like_urdf())
    config = tmp_path / "c.toml"
    config.write_text(f"[sweep]\nsamples = 2\n[model]\nurdf = '{urdf}'\n")
    out = tmp_path / "out"
    argv = ["sweep", "--config", str(config), "--no-plots", "--output", str(out)]
    assert main([*argv, "--workers", "2", "--parallel", "threads"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # before the sweep's first line
    (line,) = captured.err.strip().splitlines()
    assert "parallel" in line and "continuous joints" in line, line
    assert not out.exists()
    with pytest.raises(SystemExit) as stop:
        main([*argv, "--parallel", "fork"])
    assert stop.value.code == 2
    assert "--parallel" in capsys.readouterr().err


def test_worker_threads_record_their_backend_in_sweep_json(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text("[sweep]\nname = 't'\nsamples = 5\n[simulation]\nduration = 0.05\n")
    out = tmp_path / "out"
    argv = ["sweep", "--config", str(config), "--workers", "2", "--no-plots", "--no-progress"]
    assert main([*argv, "--parallel", "threads", "--output", str(out)]) == 0
    assert "(threads, 2 worker(s))" in capsys.readouterr().out
    report = json.loads((out / "sweep.json").read_text())
    assert report["backend"] == "threads" and report["workers"] == 2
    assert main([*argv, "--parallel", "processes", "--output", str(tmp_path / "p")]) == 0
    assert (tmp_path / "p" / "runs.csv").read_text() == (out / "runs.csv").read_text()
    capsys.readouterr()


def own_runner(config: SweepConfig, task: SweepTask):
    """A runner of the user's with a batch form of its own (module level: processes import it)."""
    return run_simulation(config, task)


def own_batch(config: SweepConfig, tasks):
    """Its batch form, in the documented two-argument signature (no ``stop``)."""
    return run_batch(config, tasks)


def test_a_users_batch_form_runs_on_processes_never_threads(monkeypatch):
    # It may hold the GIL and cannot be stopped in a thread (nor take the stop event).
    from tsmc_pin.sweep import local_workers

    monkeypatch.setitem(BATCH_RUNNERS, own_runner, own_batch)
    config = SweepConfig(samples=40, duration=0.05)
    assert local_workers(config, own_runner) == "processes"
    with pytest.raises(ParameterError, match="a batch form of its own"):
        local_workers(config, own_runner, "threads")
    assert run_sweep(config, workers=1, runner=own_runner).rows == run_sweep(config).rows


def test_batches_that_finish_while_the_threads_stop_are_kept():
    """A batch in its last block when the sweep is stopped finishes during the join: its rows
    go to the leftovers (run_sweep keeps them in the partial result), not nowhere."""
    import threading

    config = SweepConfig(samples=3, duration=0.05)
    tasks = config.tasks()
    release = threading.Event()

    def batch(config, tasks, *, stop=None):
        if tasks[0].run != 0:  # the second unit: done only once the sweep stops
            assert stop is not None and stop.wait(30)
        return [(task.run, run_simulation(config, task)) for task in tasks]

    leftovers = []
    stream = execution._run_threads(
        run_simulation, batch, config, [tasks[:2], tasks[2:]], 2, leftovers
    )
    first = next(stream)
    assert [run for run, _ in first] == [0, 1]
    release.set()
    stream.close()  # what Ctrl-C in run_sweep does: stop, join, harvest
    assert [[run for run, _ in outputs] for outputs in leftovers] == [[2, 3]]
