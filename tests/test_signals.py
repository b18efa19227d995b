"""SIGTERM is handled like Ctrl-C, no worker outlives a sweep, a second signal says what is lost
(issue 10, item 8).

The signals are real: ``python -m tsmc_pin`` runs as a subprocess and gets ``kill``'s SIGTERM,
a process group's SIGTERM (what systemd and SLURM send) or SIGKILL. Child processes are found
with psutil when it is installed, else by reading /proc.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from _patching import replace_everywhere

import tsmc_pin as tp
from tsmc_pin.cli import main
from tsmc_pin.sweep import NOMINAL, RunOutput, SweepConfig, SweepResult, SweepTask, read_csv

ROOT = Path(__file__).resolve().parents[1]
TSMC_PIN = [sys.executable, "-m", "tsmc_pin"]
CONFIG = ROOT / "examples" / "paper_monte_carlo.toml"
#: Small but not tiny: 401 runs of 0.5 s, about 5 s of work per worker on an idle machine.
# Small batches: a lockstep batch is the unit of work, and the signals must land mid-sweep.
SWEEP = [
    "sweep",
    "--config",
    str(CONFIG),
    "--samples",
    "400",
    "--duration",
    "0.5",
    "--batch-size",
    "8",
]

#: Two worker processes (with numba, a lockstep sweep's workers would be threads).
PROCESSES = ["--workers", "2", "--parallel", "processes"]
#: Two worker threads (on Pinocchio's ABA without numba; a lockstep batch either way).
THREADS = ["--workers", "2", "--parallel", "threads"]

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="signals and /proc: Linux")


# Processes.


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (workers, the multiprocessing resource tracker)."""
    try:
        import psutil
    except ImportError:  # pragma: no cover - psutil is a test dependency here
        return _children_from_proc(pid)
    try:
        return [child.pid for child in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _children_from_proc(pid: int) -> list[int]:  # pragma: no cover - without psutil
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            parents[int(entry.name)] = int(fields[1])
    found, frontier = [], [pid]
    while frontier:
        parent = frontier.pop()
        kids = [child for child, ppid in parents.items() if ppid == parent]
        found += kids
        frontier += kids
    return found


def _running(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie (a zombie has freed its memory)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def _left_behind(pids: list[int], timeout: float = 20.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        alive = [pid for pid in pids if _running(pid)]
        if not alive:
            return []
        time.sleep(0.2)
    return [pid for pid in pids if _running(pid)]


class Command:
    """``tsmc-pin ARGV`` as a subprocess; its stdout and stderr go to files, read as they grow."""

    def __init__(self, argv: list[str], cwd: Path, **kwargs: object) -> None:
        self.logs = cwd / ".logs"
        self.logs.mkdir(exist_ok=True)
        with open(self.logs / "out", "wb") as out, open(self.logs / "err", "wb") as err:
            self.process = subprocess.Popen(
                [*TSMC_PIN, *argv],
                cwd=cwd,
                stdout=out,
                stderr=err,
                env={**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONFAULTHANDLER": "1"},
                **kwargs,  # type: ignore[arg-type]
            )

    @property
    def stdout(self) -> str:
        return (self.logs / "out").read_bytes().decode("utf-8", errors="replace")

    @property
    def stderr(self) -> str:
        return (self.logs / "err").read_bytes().decode("utf-8", errors="replace")

    def wait_for(self, ready: Callable[[str], bool], timeout: float = 180.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if ready(self.stderr):
                return
            if self.process.poll() is not None:
                raise AssertionError(f"ended with {self.process.returncode}: {self.stderr[-2000:]}")
            time.sleep(0.05)
        raise AssertionError(f"not ready after {timeout} s: {self.stderr[-2000:]}")

    def finish(self, timeout: float = 120.0) -> tuple[int, str, str]:
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:  # pragma: no cover - only when the test fails
            self.process.send_signal(signal.SIGABRT)  # faulthandler prints every thread's stack
            time.sleep(3)
            raise AssertionError(
                f"still running after {timeout} s: {self.stderr[-8000:]}"
            ) from None
        finally:
            if self.process.poll() is None:  # pragma: no cover - only when the test fails
                self.process.kill()
        return self.process.returncode, self.stdout, self.stderr


def _runs_done(text: str) -> int:
    """Runs finished according to the last tqdm update on stderr."""
    counts = re.findall(r"\| *(\d+)/\d+ \[", text)
    return int(counts[-1]) if counts else 0


def _sweep_started(command: Command, workers: int = 2) -> list[int]:
    """Wait until a few runs are done and the workers are up; return the children's pids."""
    command.wait_for(lambda text: _runs_done(text) >= 4)
    children = _children(command.process.pid)
    assert len(children) >= workers, children  # the workers (and the resource tracker)
    return children


def _assert_saved_partial(out: Path, total: int) -> int:
    rows = read_csv(out / "runs.csv")
    report = json.loads((out / "sweep.json").read_text())
    assert report["interrupted"] is True
    nominal = read_csv(out / "nominal.csv") if (out / "nominal.csv").exists() else []
    assert report["runs"] == len(rows) + len(nominal)
    assert 1 <= len(rows) < total
    assert not [name for name in os.listdir(out) if name.startswith(".")]  # no temporary file
    return len(rows)


# SIGTERM like Ctrl-C.


def test_sigterm_to_a_sweep_with_two_workers_saves_and_leaves_no_process(tmp_path: Path) -> None:
    out = tmp_path / "out"
    command = Command([*SWEEP, *PROCESSES, "--output", str(out), "--no-plots"], tmp_path)
    children = _sweep_started(command)
    command.process.send_signal(signal.SIGTERM)  # what kill and docker stop send
    status, _, err = command.finish()
    assert status == 143, err[-2000:]
    assert "Traceback" not in err and "leaked" not in err
    assert "tsmc-pin: terminated (SIGTERM): " in err and "runs finished, saved to" in err
    _assert_saved_partial(out, 400)
    assert _left_behind(children) == []


def test_sigterm_to_the_whole_process_group_is_handled_once_by_the_parent(
    tmp_path: Path,
) -> None:
    # systemd (KillMode=control-group) and SLURM signal every process: the workers ignore it,
    # the parent stops them and saves.
    out = tmp_path / "out"
    argv = [*SWEEP, *PROCESSES, "--output", str(out), "--no-plots"]
    command = Command(argv, tmp_path, start_new_session=True)
    children = _sweep_started(command)
    os.killpg(command.process.pid, signal.SIGTERM)
    status, _, err = command.finish()
    assert status == 143, err[-2000:]
    assert "Traceback" not in err and "BrokenProcessPool" not in err
    _assert_saved_partial(out, 400)
    assert _left_behind(children) == []


def test_workers_do_not_outlive_a_parent_killed_with_sigkill(tmp_path: Path) -> None:
    argv = [*SWEEP, *PROCESSES, "--output", str(tmp_path / "out"), "--no-plots"]
    command = Command(argv, tmp_path)
    children = _sweep_started(command)
    command.process.kill()  # no handler runs: the workers must notice by themselves
    command.finish()
    assert _left_behind(children) == []  # workers and resource tracker gone, ~0.5 s later


def test_sigterm_to_a_long_simulation_saves_the_partial_run(tmp_path: Path) -> None:
    out = tmp_path / "run.npz"
    command = Command(["simulate", "--duration", "1000", "--save", str(out)], tmp_path)
    command.wait_for(lambda text: "simulating" in text)
    time.sleep(0.5)
    command.process.send_signal(signal.SIGTERM)
    status, _, err = command.finish()
    assert status == 143, err[-2000:]
    assert "Traceback" not in err
    assert re.search(r"tsmc-pin: terminated \(SIGTERM\) at t = [\d.]+ s; partial result saved", err)
    partial = tp.Result.load(out)
    assert not partial.complete and 0.0 < partial.t[-1] < 1000.0
    assert sorted(set(os.listdir(tmp_path)) - {".logs"}) == ["run.json", "run.npz"]


def test_a_sigterm_ignored_at_start_stays_ignored(tmp_path: Path) -> None:
    # Under nohup-like launchers SIGTERM may be ignored on purpose: it is not taken over.
    def ignore() -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)

    command = Command(["simulate", "--duration", "20"], tmp_path, preexec_fn=ignore)
    command.wait_for(lambda text: "Simulating" in command.stdout)
    time.sleep(0.2)
    command.process.send_signal(signal.SIGTERM)
    status, out, err = command.finish()
    assert status == 0, err[-2000:]
    assert "IAE" in out


def test_a_second_sigterm_during_the_save_says_what_is_lost(tmp_path: Path) -> None:
    # Kept trajectories make the save long enough to be interrupted; whichever moment the
    # second signal lands, the one line must say what the folder holds.
    out = tmp_path / "out"
    argv = [*SWEEP, *PROCESSES, "--output", str(out), "--trajectories"]
    command = Command(argv, tmp_path)
    children = _sweep_started(command)
    command.process.send_signal(signal.SIGTERM)
    command.wait_for(lambda text: "saving the" in text, timeout=60)
    command.process.send_signal(signal.SIGTERM)
    status, _, err = command.finish()
    assert status == 143, err[-2000:]
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    if "finished runs are lost" in last:
        assert not (out / "runs.csv").exists()
        assert last.startswith("tsmc-pin: interrupted again while saving: the ")
    elif "the figures are lost" in last:
        _assert_saved_partial(out, 400)
        assert not (out / "iae_histogram.png").exists()
    else:  # the second signal came when all was saved
        assert "runs finished, saved to" in last or "after saving" in last, last
        _assert_saved_partial(out, 400)
    assert _left_behind(children) == []


def test_sigterm_to_a_sweep_on_worker_threads_saves_and_leaves_no_thread(tmp_path: Path) -> None:
    out = tmp_path / "out"
    command = Command([*SWEEP, *THREADS, "--output", str(out), "--no-plots"], tmp_path)
    command.wait_for(lambda text: _runs_done(text) >= 4)
    assert _children(command.process.pid) == []  # threads: no worker process
    command.process.send_signal(signal.SIGTERM)
    status, _, err = command.finish()
    assert status == 143, err[-2000:]
    assert "Traceback" not in err and "Exception in thread" not in err
    assert "tsmc-pin: terminated (SIGTERM): " in err and "runs finished, saved to" in err
    _assert_saved_partial(out, 400)


# The same, deterministically: the second interrupt is raised by the save itself.


def _partial_sweep(config: SweepConfig, runs: int) -> SweepResult:
    result = SweepResult(config, interrupted=True)
    for run in range(runs):
        sample = NOMINAL if run == 0 else run - 1
        row = {
            "run": run,
            "point": 0,
            "sample": sample,
            "status": "ok",
            "iae": 1.0,
            "max_abs_e": 0.1,
        }
        (result.nominal if sample == NOMINAL else result.rows).append(row)
    return result


@pytest.mark.parametrize(
    ("where", "message", "files"),
    [
        (
            "data",
            r"interrupted again while saving: the 4 finished runs are lost \(.*out is as it was\)",
            [],
        ),
        (
            "figures",
            r"interrupted again while saving: the 4 finished runs were saved to .*out, "
            "the figures are lost",
            ["nominal.csv", "runs.csv", "sweep.json"],
        ),
    ],
)
def test_a_second_interrupt_while_a_sweep_saves_is_one_line(
    where: str,
    message: str,
    files: list[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import tsmc_pin.sweep as sweep
    import tsmc_pin.sweep.result as sweep_result

    def interrupted(config: SweepConfig, **kwargs: object) -> None:
        raise sweep.SweepInterrupted(_partial_sweep(config, 4))

    def second_ctrl_c(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    replace_everywhere(monkeypatch, sweep, "run_sweep", interrupted)
    if where == "data":
        monkeypatch.setattr(sweep_result, "_write_csv", second_ctrl_c)
    else:
        replace_everywhere(monkeypatch, tp.plots, "sweep_histogram", second_ctrl_c)
    config = tmp_path / "c.toml"
    config.write_text("[sweep]\nname = 'x'\nsamples = 10\n")
    out = tmp_path / "out"
    assert main(["sweep", "--config", str(config), "--output", str(out), "--no-progress"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("tsmc-pin: interrupted: saving the 4 finished runs to")
    assert len(err) == 2 and re.fullmatch("tsmc-pin: " + message, err[1]), err
    assert (sorted(os.listdir(out)) if out.exists() else []) == files


def test_a_second_interrupt_while_simulate_saves_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import tsmc_pin.simulation as simulation
    from tsmc_pin.errors import RunInterrupted

    arm = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    partial = tp.simulate(arm, tp.TSMC(arm), tp.PAPER_REFERENCE, 0.02)
    target = tmp_path / "run.npz"
    partial.save(target)  # an older run is there: it must stay
    old = target.read_bytes()

    def interrupted(*args: object, **kwargs: object) -> None:
        raise RunInterrupted(0.02, partial)

    def second_ctrl_c(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    replace_everywhere(monkeypatch, simulation, "simulate", interrupted)
    monkeypatch.setattr(np.lib.format, "write_array", second_ctrl_c)
    assert main(["simulate", "--duration", "5", "--save", str(target)]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (
        f"tsmc-pin: interrupted again while saving: the partial result is lost ({target} is "
        "as it was)"
    )
    assert "Traceback" not in "\n".join(err)
    assert target.read_bytes() == old and sorted(os.listdir(tmp_path)) == ["run.json", "run.npz"]


def _saving_sweep(
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
    write_csv: Callable[..., None],
    *,
    real_signal: bool = False,
) -> list[str]:
    """The arguments of a sweep stopped after 4 runs (by a real SIGINT when ``real_signal``,
    else by the runner alone) whose save writes runs.csv with ``write_csv``."""
    import tsmc_pin.sweep as sweep
    import tsmc_pin.sweep.result as sweep_result

    def interrupted(config: SweepConfig, **kwargs: object) -> None:
        if not real_signal:
            raise sweep.SweepInterrupted(_partial_sweep(config, 4))
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)
        except KeyboardInterrupt:
            raise sweep.SweepInterrupted(_partial_sweep(config, 4)) from None

    replace_everywhere(monkeypatch, sweep, "run_sweep", interrupted)
    monkeypatch.setattr(sweep_result, "_write_csv", write_csv)
    config = tmp_path / "c.toml"
    config.write_text("[sweep]\nname = 'x'\nsamples = 10\n")
    return ["sweep", "--config", str(config), "--output", str(tmp_path / "out"), "--no-progress"]


def _a_bug_in_the_save(*args: object, **kwargs: object) -> None:
    raise ValueError("a bug in the save")


def _signal_then_clean_up_fails(signum: int) -> Callable[..., None]:
    """A stand-in that sends this process ``signum``, then raises in its clean-up (as numpy's
    savez did) in place of the KeyboardInterrupt the signal raised."""

    def failing(*args: object, **kwargs: object) -> None:
        try:
            os.kill(os.getpid(), signum)
            time.sleep(5)
        finally:
            raise ValueError("clean-up failed")  # in place of the KeyboardInterrupt

    return failing


def test_an_error_raised_in_place_of_the_second_signal_still_says_what_is_lost(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # A real signal lands in the save, and library clean-up raises its own error while the
    # KeyboardInterrupt unwinds (numpy's savez did, see tests/test_fileio.py): the signal counts.
    failing = _signal_then_clean_up_fails(signal.SIGINT)
    assert main(_saving_sweep(monkeypatch, tmp_path, failing)) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "internal error" not in err[1], err
    assert re.fullmatch(
        r"tsmc-pin: interrupted again while saving: the 4 finished runs are lost "
        r"\(.*out is as it was\)",
        err[1],
    ), err
    assert not (tmp_path / "out").exists()


def test_an_error_in_the_save_without_a_second_signal_is_not_taken_for_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_saving_sweep(monkeypatch, tmp_path, _a_bug_in_the_save)) == 1
    err = capsys.readouterr().err
    assert "internal error: ValueError: a bug in the save" in err
    assert "interrupted again" not in err


def test_a_bug_in_the_save_after_a_real_signal_is_an_internal_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The first signal was handled (the command is saving): an error without a second one is
    # the save's own, and must say so (exit 1), not pass for the interrupt.
    argv = _saving_sweep(monkeypatch, tmp_path, _a_bug_in_the_save, real_signal=True)
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "internal error: ValueError: a bug in the save" in err, err


def test_an_error_raised_in_place_of_the_first_signal_is_the_interrupt(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import tsmc_pin.simulation as simulation

    failing = _signal_then_clean_up_fails(signal.SIGTERM)
    replace_everywhere(monkeypatch, simulation, "simulate", failing)
    assert main(["simulate", "--duration", "5"]) == 143
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (
        "tsmc-pin: terminated (SIGTERM) (ValueError while stopping: clean-up failed)"
    ), err


# The library: an interrupted pool leaves no worker.


def slow(config: SweepConfig, task: SweepTask) -> RunOutput:
    """A stand-in run of 0.3 s that leaves a mark when done (module level: the spawned
    workers import it; they find the folder for the marks in their environment)."""
    time.sleep(0.3)
    (Path(os.environ["TSMC_PIN_TEST_MARKS"]) / str(task.run)).touch()
    row = {"run": task.run, "point": task.point, "sample": task.sample, "status": "ok"}
    return RunOutput({**row, "iae": 1.0, "max_abs_e": 0.1})


def _pool_workers() -> list[int]:
    import psutil

    return [
        child.pid
        for child in psutil.Process().children(recursive=True)
        if "spawn_main" in " ".join(child.cmdline()) and _running(child.pid)
    ]


def test_ctrl_c_in_run_sweep_kills_and_reaps_the_workers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("psutil")
    monkeypatch.setenv("TSMC_PIN_TEST_MARKS", str(tmp_path))
    config = SweepConfig(samples=200, duration=0.05)
    seen: list[list[int]] = []

    def ctrl_c_after_a_few_runs() -> None:
        deadline = time.monotonic() + 120
        while len(os.listdir(tmp_path)) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        seen.append(_pool_workers())
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Thread(target=ctrl_c_after_a_few_runs)
    timer.start()
    with pytest.raises(tp.SweepInterrupted) as stop:
        tp.run_sweep(config, workers=2, runner=slow)
    stopped = time.monotonic()
    timer.join()
    assert len(seen[0]) == 2  # both workers were running when Ctrl-C came
    assert 0 < stop.value.result.runs < 201
    assert _left_behind(seen[0], timeout=5) == []
    assert time.monotonic() - stopped < 5  # reaped at once: the runs in progress were killed
    assert _pool_workers() == []


def _sweep_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("tsmc-pin-sweep")]


@pytest.mark.parametrize("dynamics", ["auto", "pinocchio"])
def test_ctrl_c_stops_the_batches_of_worker_threads_within_a_block(dynamics: str) -> None:
    # Two batches of 60 runs of 10 s: over a second of work each, on any machine. Ctrl-C a
    # fifth of a second in stops both at their next block of 64 steps, and joins the threads.
    config = SweepConfig(samples=119, duration=10.0, dynamics=dynamics)
    signalled: list[float] = []

    def ctrl_c() -> None:
        while not _sweep_threads():
            time.sleep(0.01)
        time.sleep(0.2)
        signalled.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Thread(target=ctrl_c)
    timer.start()
    with pytest.raises(tp.SweepInterrupted) as stop:
        tp.run_sweep(config, workers=2, parallel="threads")
    stopped = time.monotonic()
    timer.join()
    result = stop.value.result
    assert result.backend == "threads" and result.interrupted and result.runs == 0
    assert stopped - signalled[0] < 1.0  # not the rest of a batch: the next block
    assert _sweep_threads() == []
