"""The command line refuses bad input with exit 2 and one line, and never shows a traceback.

Every hostile URDF of tests/data/hostile goes through ``tsmc-pin verify --urdf`` (and
``tsmc-pin inspect --urdf`` when that command exists) in-process; the cases that matter most
for security (entities, a huge file) also run as real subprocesses under a timeout, so a hang
or a crash would fail the test. Exit statuses: 2 bad input, 1 internal error, 130 Ctrl-C.
"""

from __future__ import annotations

import importlib.util
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _patching import replace_everywhere
from test_urdf_hostile import HOSTILE, REFUSALS

import tsmc_pin as tp
from tsmc_pin.cli import main


def _has_command(name: str) -> bool:
    return importlib.util.find_spec(f"tsmc_pin.cli.{name}") is not None


#: The commands that take --urdf and load it first (view writes an HTML file: no server).
COMMANDS = [name for name in ("verify", "inspect", "simulate", "view") if _has_command(name)]


def _argv(command: str, urdf: Path, folder: Path) -> list[str]:
    extra = ["--html", str(folder / "replay.html")] if command == "view" else []
    return [command, "--urdf", str(urdf), *extra]


TSMC_PIN = [sys.executable, "-m", "tsmc_pin"]


def _assert_one_error_line(stderr: str, pattern: str | None = None) -> str:
    lines = stderr.strip().splitlines()
    assert lines, "nothing on stderr"
    assert lines[0].startswith("tsmc-pin: error: "), stderr
    assert all(line.startswith("hint: ") for line in lines[1:]), stderr
    assert "Traceback" not in stderr
    if pattern is not None:
        import re

        assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


#: URDFs ``inspect`` cannot read at all (it exits 2 on them, like every command).
UNREADABLE = {
    "billion_laughs",
    "external_entity",
    "parameter_entity",
    "undefined_entity",
    "not_xml",
    "truncated_xml",
    "not_utf8",
    "empty",
    "whitespace",
    "wrong_root_element",
}

#: URDFs that ``inspect`` can read and report on: it lists them, says on stdout why tsmc-pin
#: cannot simulate them (every problem), and exits 1 ("a check failed") instead of 2.
INSPECT_REPORTS = set(REFUSALS) - UNREADABLE


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("name", sorted(REFUSALS))
def test_hostile_urdf_exits_2_with_one_line(
    command: str, name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import re

    path = HOSTILE / f"{name}.urdf"
    status = main(_argv(command, path, tmp_path))
    assert list(tmp_path.iterdir()) == []  # nothing written
    captured = capsys.readouterr()
    if command == "inspect" and name in INSPECT_REPORTS:
        assert status == 1
        assert "Traceback" not in captured.out + captured.err
        assert re.search(REFUSALS[name], captured.out), captured.out
        assert "root:" not in captured.out  # the refused mesh is named, never read
        return
    assert status == 2
    line = _assert_one_error_line(captured.err, REFUSALS[name])
    assert str(path.resolve()) in line


@pytest.mark.parametrize("command", COMMANDS)
def test_missing_urdf_and_folder_exit_2(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_argv(command, tmp_path / "none.urdf", tmp_path)) == 2
    _assert_one_error_line(capsys.readouterr().err, "no such file")
    assert main(_argv(command, tmp_path, tmp_path)) == 2
    _assert_one_error_line(capsys.readouterr().err, "it is a folder")


def _run(argv: list[str], **kwargs: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*TSMC_PIN, *argv], capture_output=True, text=True, timeout=60, **kwargs)  # type: ignore[call-overload]


def test_entity_bomb_answers_at_once_in_bounded_memory() -> None:
    # Run under a 3 GiB address-space limit: an expanding parser would need ~3 GB for the
    # billion laughs and die; ours refuses before parsing. The timeout catches a hang.
    def limit_memory() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))

    done = _run(["verify", "--urdf", str(HOSTILE / "billion_laughs.urdf")], preexec_fn=limit_memory)
    assert done.returncode == 2, done.stderr
    _assert_one_error_line(done.stderr, "declares a DOCTYPE or entities")
    assert "lollol" not in done.stdout + done.stderr


def test_external_entity_is_not_read_by_the_cli(tmp_path: Path) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET-41c9e2")
    urdf = tmp_path / "xxe.urdf"
    urdf.write_text(
        f'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY s SYSTEM "file://{secret}">]>'
        '<robot name="&s;"><link name="base"/></robot>'
    )
    for command in COMMANDS:
        done = _run(_argv(command, urdf, tmp_path))
        assert done.returncode == 2
        _assert_one_error_line(done.stderr, "DOCTYPE")
        assert "TOP-SECRET" not in done.stdout + done.stderr


def test_huge_urdf_exits_2(tmp_path: Path) -> None:
    from tsmc_pin.descriptions import MAX_URDF_BYTES

    huge = tmp_path / "huge.urdf"
    with open(huge, "wb") as stream:
        stream.truncate(MAX_URDF_BYTES * 50)  # 1 GB, sparse
    done = _run(["verify", "--urdf", str(huge)])
    assert done.returncode == 2
    _assert_one_error_line(done.stderr, "more than the limit")


def test_hint_line_follows_the_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", "--urdf", str(HOSTILE / "floating_root.urdf")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2
    assert err[1] == 'hint: fix the base to the world (type="fixed") or remove the root joint'


def test_debug_shows_the_traceback() -> None:
    done = _run(["--debug", "verify", "--urdf", str(HOSTILE / "two_roots.urdf")])
    assert done.returncode == 1
    assert "Traceback" in done.stderr and "UrdfError" in done.stderr


def test_unwritable_output_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = blocker / "report.json"  # a file where a folder should be
    assert main(["verify", "--samples", "5", "--json", str(out)]) == 2
    _assert_one_error_line(capsys.readouterr().err, "cannot write")
    assert main(["verify", "--samples", "5", "--json", str(tmp_path)]) == 2
    _assert_one_error_line(capsys.readouterr().err, "it is a folder")


def test_internal_error_exits_1(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import importlib

    verify_module = importlib.import_module("tsmc_pin.experiments.verification")

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("something inside broke")

    replace_everywhere(monkeypatch, verify_module, "verify", broken)
    assert main(["verify", "--samples", "5"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("tsmc-pin: internal error: RuntimeError: something inside broke")
    assert "Traceback" not in err


def test_keyboard_interrupt_exits_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import importlib

    verify_module = importlib.import_module("tsmc_pin.experiments.verification")

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    replace_everywhere(monkeypatch, verify_module, "verify", interrupted)
    assert main(["verify", "--samples", "5"]) == 130
    assert "interrupted" in capsys.readouterr().err


def test_a_multi_line_message_is_printed_on_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import importlib

    import numpy as np

    verify_module = importlib.import_module("tsmc_pin.experiments.verification")

    def refuses(*args: object, **kwargs: object) -> None:
        raise tp.ParameterError("q0", np.eye(3), "3 numbers")

    replace_everywhere(monkeypatch, verify_module, "verify", refuses)
    assert main(["verify", "--samples", "5"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "q0 = [[1. 0. 0.]" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["verify", "--xacro-arg", "x" * 20000],
        ["verify", "--xacro-arg", "a:=" + "\x1b[2J" * 3000],
        ["simulate", "--controller", "y" * 5000],
        ["simulate", "--lock", "a=" + "z" * 9000],
        ["simulate", "--dt", "1" * 4000 + "e"],
        ["verify", "w" * 7000],  # unrecognized arguments, not quoted by argparse
    ],
)
def test_a_long_argument_is_not_echoed_whole(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    (line,) = err.strip().splitlines()
    assert len(line) < 500 and "\x1b" not in line, line  # no raw escape character
    assert line.endswith("--help')"), line
    if "unrecognized arguments" not in line:  # argparse quotes the argument: cut there
        assert re.search(r"\.\.\.' \(\d+ characters\)", line), line


def test_bad_command_line_exits_2() -> None:
    done = _run(["verify", "--samples", "nan"])
    assert done.returncode == 2
    assert "error:" in done.stderr and "Traceback" not in done.stderr


# Ctrl-C: a long run saves what it did and exits 130.


def _interrupt(argv: list[str], ready: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """Start ``tsmc-pin argv``, wait until the regular expression ``ready`` matches its
    stderr, then send SIGINT."""
    import threading

    process = subprocess.Popen(
        [*TSMC_PIN, *argv],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    chunks: list[bytes] = []

    def drain() -> None:
        while data := os.read(process.stderr.fileno(), 4096):  # type: ignore[union-attr]
            chunks.append(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and process.poll() is None:
            if re.search(ready.encode(), b"".join(chunks)):
                break
            time.sleep(0.1)
        time.sleep(0.5)  # let it do some work
        process.send_signal(signal.SIGINT)
        out = process.stdout.read()  # type: ignore[union-attr]
        process.wait(timeout=60)
        reader.join(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
    err = b"".join(chunks).decode("utf-8", errors="replace")
    return subprocess.CompletedProcess(process.args, process.returncode, out.decode(), err)


@pytest.mark.skipif(not _has_command("simulate"), reason="no simulate command")
def test_ctrl_c_during_a_long_simulation_saves_the_partial_run(tmp_path: Path) -> None:
    out = tmp_path / "out.npz"
    done = _interrupt(
        ["simulate", "--duration", "1000", "--save", str(out)], "simulating", tmp_path
    )
    assert done.returncode == 130, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert "partial result saved to" in done.stderr
    from tsmc_pin.result import Result

    partial = Result.load(out)
    assert not partial.complete
    assert 0.0 < partial.t[-1] < 1000.0
    assert partial.metadata["interrupted"]["t"] == pytest.approx(partial.t[-1] + 1e-3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json", "out.npz"]  # no temp


def test_simulate_api_raises_run_interrupted_with_the_partial_result(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import numpy as np

    from tsmc_pin.controllers import Controller
    from tsmc_pin.errors import RunInterrupted
    from tsmc_pin.references import Constant
    from tsmc_pin.simulation import simulate

    arm = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)

    class CtrlC(Controller):
        """Zero torque; 'presses Ctrl-C' at the 301st call."""

        name = "ctrl-c"

        def __init__(self, model: tp.DynamicsModel) -> None:
            super().__init__(model)
            self.calls = 0

        def _torque(self, q, v, q_ref, v_ref, a_ref):  # type: ignore[no-untyped-def]
            self.calls += 1
            if self.calls > 300:
                raise KeyboardInterrupt
            return np.zeros(self.model.nv)

    with pytest.raises(RunInterrupted) as stop:
        simulate(arm, CtrlC(arm), Constant(0.0), 10.0)
    assert stop.value.t == pytest.approx(0.3)
    partial = stop.value.result
    assert len(partial.t) == 300 and not partial.complete
    assert np.all(np.isfinite(partial.q))


@pytest.mark.skipif(not _has_command("sweep"), reason="no sweep command")
def test_ctrl_c_during_a_sweep_saves_the_finished_runs(tmp_path: Path) -> None:
    config = Path(__file__).parents[1] / "examples" / "paper_monte_carlo.toml"
    out = tmp_path / "sweep"
    argv = ["sweep", "--config", str(config), "--samples", "2000", "--duration", "0.5"]
    argv += ["--workers", "1", "--output", str(out), "--no-plots", "--batch-size", "16"]
    # Interrupted once a run has finished (the progress bar counts it), however long the
    # first one takes on a loaded machine.
    done = _interrupt(argv, r"paper-monte-carlo:.*\| *[1-9][0-9]*/[0-9]+", tmp_path)
    assert done.returncode == 130, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert "runs finished, saved to" in done.stderr
    names = sorted(p.name for p in out.iterdir())
    assert "runs.csv" in names and not any(n.startswith(".") for n in names)  # no temp files
    rows = (out / "runs.csv").read_text().strip().splitlines()
    assert 1 < len(rows) < 2001  # a header and some, not all, of the runs


@pytest.mark.skipif(not _has_command("simulate"), reason="no simulate command")
@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (["--dt", "0"], r"dt = 0.0 is not allowed: expected > 0 s"),
        (["--dt", "20"], r"dt = 20.0 is not allowed: expected <= duration \(10 s\)"),
        (["--duration", "-1"], r"duration = -1.0 is not allowed: expected > 0 s"),
        (["--duration", "nan"], r"--duration: 'nan' is not finite"),
        (["--gamma", "2.5"], r"gamma = 2.5 is not allowed: expected \(1, 2\)"),
        (["--gamma", "1.5", "1.5"], r"gamma = .* \(got shape \(2,\)\)"),
        (["--rho", "1"], r"rho = 1.0 is not allowed: expected \(0, 1\)"),
        (["--beta", "-1"], r"beta = -1.0 is not allowed: expected > 0"),
        (["--k1", "inf"], r"--k1: 'inf' is not finite"),
        (["--q0", "1", "2"], r"q0 = \[1. 2.\] is not allowed: expected a scalar or 3 numbers"),
        (["--v0", "inf"], r"--v0: 'inf' is not finite"),
        (["--mass-scale", "0"], r"mass scale = 0.0 is not allowed"),
        (["--noise", "-1"], r"noise = -1.0 is not allowed: expected \[0, 1\]"),
        (["--seed", "-1"], r"--seed: -1 is not >= 0"),
        (["--torque-limit", "nan"], r"--torque-limit = nan is not allowed"),
        (["--lock", "joint1=nan"], r"'nan' in 'joint1=nan' is not finite|joint1 = nan"),
        (["--dt", "1e-9", "--duration", "100"], r"expected at most 20000000 steps"),
    ],
)
def test_simulate_refuses_bad_parameters_in_one_line(
    args: list[str], pattern: str, capsys: pytest.CaptureFixture[str]
) -> None:
    import re

    try:
        status = main(["simulate", *args])
    except SystemExit as stop:  # argparse refuses the value itself
        status = stop.code  # type: ignore[assignment]
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and re.search(pattern, err[0]), err
    assert "Traceback" not in "\n".join(err)


def test_ctrl_c_while_starting_exits_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import tsmc_pin.cli as cli

    def interrupted() -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert main(["verify"]) == 130
    assert capsys.readouterr().err == "tsmc-pin: interrupted\n"


@pytest.mark.parametrize(
    "table",
    [
        '[model]\nurdf = "{long}.urdf"\n',  # a missing file, a name too long for the system
        "[model]\nlocked_joints = {{ {long} = 0.1 }}\n",
        '[reference]\nkind = "point-to-point"\ntarget = [0.1, 0.2, 0.3]\nprofile = "{long}"\n',
    ],
)
def test_an_error_quoting_a_huge_name_from_a_file_is_one_bounded_line(
    table: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tsmc_pin.cli import MAX_MESSAGE

    scenario = tmp_path / "s.toml"
    scenario.write_text(table.format(long="k" * 300_000))
    assert main(["simulate", "--config", str(scenario)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    error = lines[0]
    assert error.startswith("tsmc-pin: error: ") and len(lines) <= 2, lines[:2]
    assert len(error) <= len("tsmc-pin: error: ") + MAX_MESSAGE
    assert all(len(line) <= 2 * MAX_MESSAGE for line in lines)
    if "characters cut" in error:  # the start and the end of the message are kept
        assert re.search(r"\.\.\.\[\d+ characters cut\]\.\.\. ", error)


def test_a_warning_quoting_a_huge_name_is_one_bounded_line(tmp_path: Path) -> None:
    from tsmc_pin.cli import MAX_MESSAGE

    name = "n" * 200_000
    text = tp.PAPER_URDF.read_text().replace(
        "</robot>",
        f'<link name="{name}"><visual><geometry><mesh filename="missing.stl"/></geometry>'
        f'</visual></link><joint name="fix" type="fixed"><parent link="base_link"/>'
        f'<child link="{name}"/></joint></robot>',
    )
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text)
    done = _run(["simulate", "--urdf", str(urdf), "--duration", "0.01"])  # the CLI's logging
    assert done.returncode == 0, done.stderr[-2000:]
    err = done.stderr
    assert "missing.stl" in err and "characters cut" in err
    assert all(len(line) <= MAX_MESSAGE + 200 for line in err.splitlines()), max(
        len(line) for line in err.splitlines()
    )
