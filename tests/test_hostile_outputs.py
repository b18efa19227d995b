"""Hostile outputs (issue 10, items 4 to 7): names from files in paths and on the terminal,
outputs checked before the work, special and protected files, multi-file outputs as one unit.

Every fixture is made here, in tmp_path. The few cases that need root (a device node made with
mknod, files of another owner) skip without it.
"""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _patching import replace_everywhere

import tsmc_pin as tp
from tsmc_pin import fileio as tio
from tsmc_pin._text import printable
from tsmc_pin.cli import main
from tsmc_pin.errors import OutputError, ParameterError
from tsmc_pin.outputs import Output, check_file_name, check_outputs
from tsmc_pin.sweep import NOMINAL, SweepConfig, SweepResult

ROOT = Path(__file__).resolve().parents[1]
TSMC_PIN = [sys.executable, "-m", "tsmc_pin"]
IS_ROOT = os.geteuid() == 0
OTHER_UID = 54321  # a user that owns nothing on the machine


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _one_error(err: str, pattern: str) -> str:
    lines = [line for line in err.strip().splitlines() if not line.startswith("hint:")]
    assert len(lines) == 1, err
    assert lines[0].startswith("tsmc-pin: error: "), err
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in err
    return lines[0]


def _run(argv: list[str], cwd: Path, **kwargs: object) -> subprocess.CompletedProcess[bytes]:
    return subprocess.run([*TSMC_PIN, *argv], cwd=cwd, capture_output=True, timeout=300, **kwargs)  # type: ignore[call-overload]


def _toml(folder: Path, name_line: str = 'name = "small"', samples: int = 2) -> Path:
    path = folder / "sweep.toml"
    path.write_text(
        f"[sweep]\n{name_line}\nsamples = {samples}\n[simulation]\nduration = 0.05\n",
        encoding="utf-8",
    )
    return path


# ---------------------------------------------------------------------------------------------
# 10.4 Names from files: in paths, and on the terminal.


@pytest.mark.parametrize(
    ("raw", "shown"),
    [
        ("\x1b[2J\x1b]0;pwned\x07", "\\x1b[2J\\x1b]0;pwned\\x07"),  # clear screen, set title
        ("a\rb", "a\\x0db"),  # a carriage return overwrites what was printed
        ("a\nfake line", "a\\x0afake line"),
        ("tab\there", "tab\\x09here"),
        ("\x9b31mred", "\\x9b31mred"),  # the one-byte CSI of C1
        ("\x7f", "\\x7f"),
        ("\u202edesrever", "\\u202edesrever"),  # a bidi override reorders the line
        ("zero\u200bwidth", "zero\\u200bwidth"),
        ("nul\x00", "nul\\x00"),
        ("not utf-8 \udcff", "not utf-8 \\udcff"),  # a surrogate-escaped file name
        ("\U000e0041tag", "\\U000e0041tag"),
        ("joint β 1 日本 ±10 % C:\\x", "joint β 1 日本 ±10 % C:\\x"),  # kept as it is
    ],
)
def test_printable_escapes_what_a_terminal_acts_on(raw: str, shown: str) -> None:
    assert printable(raw) == shown
    assert printable(shown) == shown  # idempotent: escaping twice changes nothing
    assert printable(shown).isprintable()


def test_printable_keeps_newlines_only_when_asked() -> None:
    assert printable("a\nb\x1b", keep_newlines=True) == "a\nb\\x1b"
    assert printable(3.5) == "3.5"


@pytest.mark.parametrize(
    "name",
    [
        "x/../../escaped_here",
        "../up",
        "/etc/cron.d/x",
        "a\\b",
        ".",
        "..",
        "",
        "   ",
        "\x1b[31mred",
        "a\x00b",
        "\u202ename",
        "tab\tname",
        "new\nline",
        "n" * 101,
    ],
)
def test_a_sweep_name_that_is_not_one_plain_file_name_is_refused(name: str) -> None:
    with pytest.raises(ParameterError, match="a label usable as a file name") as err:
        SweepConfig(name=name)
    assert err.value.name == "name" and err.value.value == name
    assert str(err.value).isprintable()  # the message itself carries no control character


@pytest.mark.parametrize("value", [5, True, None, ["a"]])
def test_a_sweep_name_must_be_text(value: object) -> None:
    with pytest.raises(ParameterError, match="expected a text"):
        SweepConfig(name=value)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "name", ["paper-monte-carlo", "Monte Carlo ±10 % (β = 3)", "日本語", "a..b"]
)
def test_plain_names_are_kept_as_they_are(name: str) -> None:
    assert SweepConfig(name=name).name == name
    assert check_file_name("name", "n" * 100) == "n" * 100


@pytest.mark.parametrize(
    "line",
    [
        'name = "x/../../escaped_here"',
        'name = "\\u001b[2J\\u001b]0;pwned\\u0007"',
        'name = "a\\u0000b"',
        'name = ".."',
    ],
)
def test_cli_refuses_a_bad_sweep_name_before_any_run_and_writes_nothing(
    line: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    config = _toml(work, line)
    monkeypatch.chdir(work)
    assert main(["sweep", "--config", str(config), "--workers", "1", "--no-progress"]) == 2
    out, err = capsys.readouterr()
    assert "runs of" not in out  # refused before the first run
    _one_error(err, r"name = .* is not allowed: expected a label usable as a file name")
    assert "\x1b" not in err and "\x00" not in err and "\x07" not in err
    assert _files(tmp_path) == ["a"] and _files(tmp_path / "a") == ["b"]
    assert _files(work) == ["sweep.toml"]


def _evil_urdf(folder: Path) -> Path:
    """The 2-DOF example arm with a joint named with a CSI, a carriage return and a bidi
    override (XML allows all three as character references)."""
    source = (ROOT / "urdf" / "examples" / "planar_2dof.urdf").read_text()
    evil = source.replace('name="joint1"', 'name="j&#x9b;2J&#13;&#x202e;x"')
    path = folder / "evil.urdf"
    path.write_text(evil)
    return path


RAW = (b"\xc2\x9b", b"\r", "\u202e".encode())


@pytest.mark.parametrize(
    "argv",
    [
        ["inspect"],
        ["simulate", "--duration", "0.05"],
        ["verify", "--samples", "3"],
    ],
)
def test_names_from_a_urdf_reach_the_terminal_escaped(argv: list[str], tmp_path: Path) -> None:
    urdf = _evil_urdf(tmp_path)
    done = _run([*argv, "--urdf", str(urdf)], tmp_path)
    both = done.stdout + done.stderr
    assert done.returncode == 0, done.stderr.decode()[-1000:]
    assert not [raw for raw in RAW if raw in both]
    if argv[0] != "verify":  # verify's tables have no joint names
        assert b"j\\x9b2J\\x0d\\u202ex" in done.stdout


def test_error_messages_built_from_file_data_are_escaped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A result whose joint names do not match the arm: the message lists them.
    arm = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    run = tp.simulate(arm, tp.TSMC(arm), tp.PAPER_REFERENCE, 0.01)
    names = ("\x1b[2Jj1", "j2\r", "\u202ej3")
    hostile = tp.Result(**{n: getattr(run, n) for n in tp.result.ARRAYS}, joint_names=names)
    saved = hostile.save(tmp_path / "run.npz")
    assert main(["view", "--result", str(saved), "--html", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    line = _one_error(err, r"holds a run of the joints")
    assert "\\x1b[2Jj1, j2\\x0d, \\u202ej3" in line
    assert not any(char in err for char in ("\x1b", "\r", "\u202e"))


def test_errors_keep_the_raw_data_and_show_it_escaped() -> None:
    err = tp.UrdfError("arm\x1b.urdf", "joint 'a\rb' is odd")
    assert err.path == "arm\x1b.urdf" and err.reason == "joint 'a\rb' is odd"
    assert str(err) == "arm\\x1b.urdf: joint 'a\\x0db' is odd"
    assert str(OutputError("o\x9b.json", "x")) == "cannot write o\\x9b.json: x"
    assert str(tp.ModelError("\u202e")) == "\\u202e"
    assert str(ParameterError("[\x1b]", 1, "x")) == "[\\x1b] = 1 is not allowed: expected x"


def test_tables_and_log_lines_of_the_cli_are_escaped() -> None:
    import logging

    from tsmc_pin.cli import _PrintableFormatter
    from tsmc_pin.cli._common import format_table

    table = format_table(["joint\x1b", "x"], [["a\rb", 1.0], ["\u202ec", None]])
    assert "\x1b" not in table and "\r" not in table and "\u202e" not in table
    assert "joint\\x1b" in table and "a\\x0db" in table
    record = logging.LogRecord(
        "tsmc_pin.descriptions", logging.WARNING, "f", 1, "link %s", ("\x1bx\n",), None
    )
    line = _PrintableFormatter(logging.Formatter("%(levelname)s %(message)s")).format(record)
    assert line == "WARNING link \\x1bx\\x0a"


# ---------------------------------------------------------------------------------------------
# 10.5 Every output is checked before the work.


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make each command's first real step fail loudly: a refusal must come before it."""
    import importlib

    view, inspect_module, scenarios, simulation, sweep, verify_module = (
        importlib.import_module(f"tsmc_pin.{name}")
        for name in (
            "cli.view",
            "inspection",
            "experiments.paper",
            "simulation",
            "sweep",
            "experiments.verification",
        )
    )

    def work(*args: object, **kwargs: object) -> None:
        raise AssertionError("the work started before the outputs were checked")

    replace_everywhere(monkeypatch, simulation, "simulate", work)
    monkeypatch.setattr(scenarios.PaperScenario, "run", work)
    monkeypatch.setattr(scenarios.PaperScenario, "simulate", work)
    replace_everywhere(monkeypatch, verify_module, "verify", work)
    replace_everywhere(monkeypatch, inspect_module, "inspect_urdf", work)
    replace_everywhere(monkeypatch, sweep, "run_sweep", work)
    monkeypatch.setattr(view, "default_run", work)
    monkeypatch.setattr(tp.Result, "load", work)


def _cases(tmp: Path) -> dict[str, Path]:
    """Paths of every kind, made fresh in ``tmp``."""
    (tmp / "folder").mkdir()
    (tmp / "afile").write_text("x")
    (tmp / "readonly.json").write_text("{}")
    (tmp / "readonly.json").chmod(0o444)
    os.mkfifo(tmp / "fifo.json")
    (tmp / "dangling.json").symlink_to(tmp / "nowhere" / "x.json")
    return {
        "folder": tmp / "folder",
        "under a file": tmp / "afile" / "x.json",
        "afile": tmp / "afile",
        "readonly": tmp / "readonly.json",
        "fifo": tmp / "fifo.json",
        "dangling": tmp / "dangling.json",
        "html under a file": tmp / "afile" / "x.html",
    }


COMMANDS = {
    "simulate": ["simulate", "--duration", "300"],
    "replicate": ["replicate"],
    "verify": ["verify", "--samples", "5"],
    "inspect": ["inspect", "--urdf", str(tp.PAPER_URDF)],
    "view": ["view"],
}
#: (command, option, case, message)
BAD_OUTPUTS = [
    ("simulate", "--json", "folder", "it is a folder"),
    ("simulate", "--json", "under a file", "afile is not a folder"),
    ("simulate", "--json", "readonly", r"it is read-only \(mode 0444\)"),
    ("simulate", "--json", "fifo", r"it is a FIFO \(named pipe\), not a regular file"),
    ("simulate", "--json", "dangling", "it is a symbolic link to .*, which does not exist"),
    ("simulate", "--save", "folder", "it is a folder"),  # folder.npz is fine, folder is not
    ("simulate", "--save", "fifo", "it is a FIFO"),
    ("simulate", "--plots", "afile", "it is a file, not a folder"),
    ("simulate", "--plots", "under a file", "is not a folder"),
    ("simulate", "--html", "folder", "it is a folder"),
    ("simulate", "--html", "afile", r"the file name must end in \.html or \.htm"),
    ("replicate", "--json", "folder", "it is a folder"),
    ("replicate", "--save", "under a file", "is not a folder"),
    ("replicate", "--plots", "afile", "it is a file, not a folder"),
    ("replicate", "--html", "readonly", r"must end in \.html"),
    ("verify", "--json", "folder", "it is a folder"),
    ("verify", "--json", "readonly", "it is read-only"),
    ("verify", "--json", "fifo", "it is a FIFO"),
    ("inspect", "--json", "folder", "it is a folder"),
    ("inspect", "--json", "dangling", "which does not exist"),
    ("view", "--html", "folder", "it is a folder"),
    ("view", "--html", "html under a file", "afile is not a folder"),
]


@pytest.mark.parametrize(("command", "option", "case", "message"), BAD_OUTPUTS)
def test_every_output_of_every_command_is_checked_before_the_work(
    command: str,
    option: str,
    case: str,
    message: str,
    tmp_path: Path,
    no_work: None,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = _cases(tmp_path)[case]
    before = {p.name: os.lstat(p) for p in tmp_path.iterdir()}
    assert main([*COMMANDS[command], option, str(path)]) == 2
    line = _one_error(capsys.readouterr().err, message)
    assert line.endswith(f"({option})")
    after = {p.name: os.lstat(p) for p in tmp_path.iterdir()}
    assert after.keys() == before.keys()  # nothing created, no temporary file
    for name, info in before.items():  # nothing replaced, no mode changed
        assert (after[name].st_ino, after[name].st_mode) == (info.st_ino, info.st_mode), name


def test_the_issues_two_cases_fail_at_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # `sweep --output afile` used to compute 101 runs first; `simulate --duration 300 --json
    # /tmp` to simulate 9 s first. The real work functions are in place here.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("keep")
    config = ROOT / "examples" / "paper_monte_carlo.toml"
    argv = ["sweep", "--config", str(config), "--samples", "100", "--output", "afile"]
    assert main([*argv, "--no-progress"]) == 2
    out, err = capsys.readouterr()
    assert "runs of" not in out
    _one_error(err, r"cannot write afile: it is a file, not a folder \(--output\)")
    assert (tmp_path / "afile").read_text() == "keep"
    assert main(["simulate", "--duration", "300", "--json", str(tmp_path)]) == 2
    out, err = capsys.readouterr()
    assert "Simulating" not in out
    _one_error(err, r"it is a folder \(--json\)")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--json", "{t}/run.json", "--save", "{t}/run.npz"], r"run\.json: --json writes it too"),
        (["--json", "{t}/run.json", "--save", "{t}/run"], r"--json writes it too \(--save\)"),
        (["--json", "{t}/d.json", "--plots", "{t}/d.json"], r"--json writes it too \(--plots\)"),
        (["--json", "{t}/x.txt"], r"the file name must end in \.json \(--json\)"),
        (["--html", "{t}/x.png"], r"must end in \.html or \.htm \(--html\)"),
        (["--save", "-"], r"only JSON goes to standard output \('-'\).*\(--save\)"),
        (["--html", "-"], r"only JSON goes to standard output"),
        (["--plots", "-"], r"only JSON goes to standard output"),
        (["--save", "/dev/stdout"], r"this output can only go to a file \(--save\)"),
    ],
)
def test_outputs_that_collide_or_have_the_wrong_kind_are_refused(
    argv: list[str],
    message: str,
    tmp_path: Path,
    no_work: None,
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = [a.replace("{t}", str(tmp_path)) for a in argv]
    assert main(["simulate", "--duration", "300", *args]) == 2
    _one_error(capsys.readouterr().err, message)
    assert _files(tmp_path) == []


def test_an_output_may_not_overwrite_an_input(
    tmp_path: Path, no_work: None, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tmp_path / "scenario.json"  # a TOML scenario, oddly named
    urdf = tp.urdf_dir() / "examples" / "planar_2dof.urdf"  # shipped: a file may name it
    scenario.write_text(f'[model]\nurdf = "{urdf}"\n[simulation]\nduration = 300.0\n')
    text = scenario.read_text()
    assert main(["simulate", "--config", str(scenario), "--json", str(scenario)]) == 2
    _one_error(capsys.readouterr().err, r"it is the input file of --config \(--json\)")
    # The sweep's folder: a configuration inside it under the name of one of its files.
    out = tmp_path / "out"
    out.mkdir()
    config = out / "sweep.json"
    config.write_text("[sweep]\nsamples = 1\n")
    assert main(["sweep", "--config", str(config), "--output", str(out)]) == 2
    _one_error(capsys.readouterr().err, r"it is the input file of --config \(--output\)")
    # And through a symbolic link to the input.
    link = tmp_path / "link.json"
    link.symlink_to(scenario)
    assert main(["simulate", "--config", str(scenario), "--json", str(link)]) == 2
    _one_error(capsys.readouterr().err, "it is the input file of --config")
    assert scenario.read_text() == text and config.read_text() == "[sweep]\nsamples = 1\n"


def test_an_output_may_not_overwrite_the_recording_a_reference_follows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    recording = tmp_path / "rec.npz"
    arm = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    tp.simulate(arm, tp.TSMC(arm), tp.PAPER_REFERENCE, 0.5).save(recording)
    before = recording.read_bytes()
    scenario = tmp_path / "s.toml"
    scenario.write_text('[reference]\nkind = "file"\npath = "rec.npz"\n')
    assert main(["simulate", "--config", str(scenario), "--save", str(recording)]) == 2
    _one_error(capsys.readouterr().err, r"it is the input file of the reference's path \(--save\)")
    out = tmp_path / "o"
    out.mkdir()
    (out / "runs.csv").write_text("t,joint1,joint2,joint3\n0,0,0,0\n1,0,0,0\n")
    sweep = tmp_path / "sw.toml"
    sweep.write_text('[sweep]\nsamples = 1\n[reference]\nkind = "file"\npath = "o/runs.csv"\n')
    assert main(["sweep", "--config", str(sweep), "--output", str(out)]) == 2
    _one_error(capsys.readouterr().err, r"input file of the reference's path \(--output\)")
    assert recording.read_bytes() == before and (out / "runs.csv").read_text().startswith("t,")


def test_outputs_are_checked_before_the_arm_is_loaded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from tsmc_pin.scenario.spec import Scenario

    def loaded(*args: object, **kwargs: object) -> None:
        raise AssertionError("the arm was loaded before the outputs were checked")

    monkeypatch.setattr(Scenario, "load_model", loaded)
    config = ROOT / "examples" / "panda_like_task_space.toml"
    assert main(["simulate", "--config", str(config), "--json", str(tmp_path / "x.txt")]) == 2
    _one_error(capsys.readouterr().err, r"the file name must end in \.json")
    sweep = tmp_path / "sw.toml"
    sweep.write_text("[sweep]\nsamples = 1\n")
    (tmp_path / "afile").write_text("x")
    assert main(["sweep", "--config", str(sweep), "--output", str(tmp_path / "afile")]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_the_preflight_check_writes_nothing(tmp_path: Path) -> None:
    outputs = [
        Output.file("--json", tmp_path / "new" / "deep" / "r.json", suffixes=(".json",)),
        Output.directory("--plots", tmp_path / "figs", ["a.png", "b.png"]),
        Output.unit("--save", tmp_path / "run", tp.Result.files(tmp_path / "run")),
        Output.file("--html", None),
    ]
    where = check_outputs(outputs)
    assert where == {
        "--json": tmp_path / "new" / "deep" / "r.json",
        "--plots": tmp_path / "figs",
        "--save": tmp_path / "run",
    }
    assert _files(tmp_path) == []


def test_a_read_only_or_missing_folder_is_refused_before_the_work(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    if IS_ROOT:  # root writes anywhere, except on a read-only file system
        pytest.skip("folder permissions do not bind root")
    locked.chmod(0o555)  # pragma: no cover - runs as a normal user only
    with pytest.raises(OutputError, match="not writable"):
        check_outputs([Output.file("--json", locked / "r.json")])


# ---------------------------------------------------------------------------------------------
# 10.6 Special, protected and linked files; standard streams.


def test_a_fifo_is_refused_and_stays_a_fifo(tmp_path: Path) -> None:
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match=r"it is a FIFO \(named pipe\), not a regular file"):
        tio.write_json(fifo, {"x": 1})  # without the check, opening it would block forever
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert _files(tmp_path) == ["out.json"]


def _device(path: Path) -> Path:
    """A copy of /dev/null made with mknod (root only, and not in every container)."""
    if not IS_ROOT:
        pytest.skip("mknod needs root")
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except PermissionError:  # pragma: no cover - a container without CAP_MKNOD
        pytest.skip("mknod is not allowed here")
    return path


def test_a_device_node_is_refused_and_stays_a_device(tmp_path: Path) -> None:
    device = _device(tmp_path / "null.json")
    npz_device = _device(tmp_path / "null.npz")
    kind = "it is a character device, not a regular file"
    with pytest.raises(OutputError, match=kind):
        tio.write_json(device, {})
    with pytest.raises(OutputError, match=kind):
        tio.save_npz(npz_device, a=np.zeros(3))
    with pytest.raises(OutputError, match=kind):
        _tiny_result().save(npz_device)
    assert stat.S_ISCHR(os.lstat(device).st_mode) and stat.S_ISCHR(os.lstat(npz_device).st_mode)
    assert _files(tmp_path) == ["null.json", "null.npz"]
    done = _run(["verify", "--samples", "3", "--json", str(device)], tmp_path)
    assert done.returncode == 2
    assert b"it is a character device, not a regular file (--json)" in done.stderr
    assert stat.S_ISCHR(os.lstat(device).st_mode)


def test_the_real_dev_null_is_refused_without_being_touched() -> None:
    before = os.lstat("/dev/null")
    with pytest.raises(OutputError, match="character device"):
        tio.check_output_file("/dev/null")  # the check only looks; it never writes
    with pytest.raises(OutputError, match="character device"):
        check_outputs([Output.file("--json", "/dev/null", stream=True)])
    after = os.lstat("/dev/null")
    assert (after.st_ino, after.st_mode, after.st_rdev) == (
        before.st_ino,
        before.st_mode,
        before.st_rdev,
    )


def test_a_read_only_file_is_refused_even_for_root(tmp_path: Path) -> None:
    target = tmp_path / "report.json"
    target.write_text('{"old": true}')
    target.chmod(0o444)
    with pytest.raises(OutputError, match=r"it is read-only \(mode 0444\)") as err:
        tio.write_json(target, {"new": True})
    assert "chmod u+w" in (err.value.hint or "")
    assert target.read_text() == '{"old": true}'
    assert stat.S_IMODE(target.stat().st_mode) == 0o444
    assert _files(tmp_path) == ["report.json"]


@pytest.mark.parametrize("mode", [0o600, 0o640, 0o664, 0o755])
def test_replacing_a_file_keeps_its_mode(tmp_path: Path, mode: int) -> None:
    target = tmp_path / "report.json"
    target.write_text("{}")
    target.chmod(mode)
    tio.write_json(target, {"new": 1})
    assert json.loads(target.read_text()) == {"new": 1}
    assert stat.S_IMODE(target.stat().st_mode) == mode
    tp.Result.save(_tiny_result(), tmp_path / "run.npz")
    (tmp_path / "run.npz").chmod(mode)
    tp.Result.save(_tiny_result(), tmp_path / "run.npz")
    assert stat.S_IMODE((tmp_path / "run.npz").stat().st_mode) == mode


@pytest.mark.skipif(not IS_ROOT, reason="only root can give a file to another user")
def test_replacing_a_file_keeps_its_owner(tmp_path: Path) -> None:
    target = tmp_path / "report.json"
    target.write_text("{}")
    os.chown(target, OTHER_UID, OTHER_UID)
    tio.write_json(target, {"new": 1})
    info = target.stat()
    assert (info.st_uid, info.st_gid) == (OTHER_UID, OTHER_UID)


def test_a_link_to_a_regular_file_is_written_through(tmp_path: Path) -> None:
    real = tmp_path / "data" / "report.json"
    real.parent.mkdir()
    real.write_text("{}")
    real.chmod(0o600)
    link = tmp_path / "report.json"
    link.symlink_to(Path("data") / "report.json")
    tio.write_json(link, {"through": True})
    assert link.is_symlink() and os.readlink(link) == os.path.join("data", "report.json")
    assert json.loads(real.read_text()) == {"through": True}
    assert stat.S_IMODE(real.stat().st_mode) == 0o600
    assert _files(tmp_path) == ["data", "report.json"] and _files(real.parent) == ["report.json"]


def test_dangling_links_and_loops_are_refused(tmp_path: Path) -> None:
    dangling = tmp_path / "d.json"
    dangling.symlink_to(tmp_path / "elsewhere" / "x.json")
    with pytest.raises(OutputError, match="which does not exist"):
        tio.write_json(dangling, {})
    assert not (tmp_path / "elsewhere").exists() and dangling.is_symlink()
    loop = tmp_path / "loop.json"
    loop.symlink_to(tmp_path / "loop.json")
    with pytest.raises(OutputError, match="symbolic link that cannot be followed"):
        tio.write_json(loop, {})
    assert _files(tmp_path) == ["d.json", "loop.json"]


@pytest.mark.skipif(not IS_ROOT, reason="making a link owned by another user needs root")
def test_a_link_planted_by_another_user_in_a_sticky_folder_is_not_followed(
    tmp_path: Path,
) -> None:
    shared = tmp_path / "tmp"
    shared.mkdir()
    shared.chmod(0o1777)  # like /tmp
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    planted = shared / "report.json"
    planted.symlink_to(victim)
    os.lchown(planted, OTHER_UID, OTHER_UID)
    with pytest.raises(OutputError, match=r"owned by another user .* it is not followed"):
        tio.write_json(planted, {"x": 1})
    assert victim.read_text() == "precious"
    own = shared / "mine.json"  # a link of our own in the same folder is followed
    own.symlink_to(victim)
    tio.write_json(own, {"x": 1})
    assert json.loads(victim.read_text()) == {"x": 1}


def test_a_nul_byte_in_a_path_is_an_output_error(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="the path contains a NUL byte"):
        tio.write_json(tmp_path / "a\x00b.json", {})
    with pytest.raises(OutputError, match="NUL byte"):
        check_outputs([Output.directory("--output", tmp_path / "x\x00y", ["runs.csv"])])


def _json_and_report(done: subprocess.CompletedProcess[bytes], where: str) -> None:
    """The JSON alone on one stream, the table on the other."""
    json_stream, text_stream = (
        (done.stdout, done.stderr) if where == "stdout" else (done.stderr, done.stdout)
    )
    assert done.returncode == 0, done.stderr.decode()[-1000:]
    report = json.loads(json_stream.decode())
    assert report["passed"] is True and report["checks"]
    assert b"passed: all" in text_stream and b"report written to" in text_stream


@pytest.mark.parametrize(
    ("target", "where"),
    [
        ("-", "stdout"),
        ("/dev/stdout", "stdout"),
        ("/proc/self/fd/1", "stdout"),
        ("/dev/stderr", "stderr"),
    ],
)
def test_json_goes_to_a_standard_stream_as_a_stream(
    target: str, where: str, tmp_path: Path
) -> None:
    done = _run(["verify", "--samples", "3", "--json", target], tmp_path)
    _json_and_report(done, where)
    assert _files(tmp_path) == []
    assert Path("/dev/stdout").is_symlink()  # nothing replaced /dev/stdout


def test_a_link_to_proc_self_fd_1_is_written_as_a_stream_and_stays_a_link(tmp_path: Path) -> None:
    link = tmp_path / "out.json"
    link.symlink_to("/proc/self/fd/1")
    done = _run(["verify", "--samples", "3", "--json", str(link)], tmp_path)
    _json_and_report(done, "stdout")
    assert link.is_symlink() and os.readlink(link) == "/proc/self/fd/1"
    # With standard output sent to a file, the JSON lands in that file, written as a stream.
    captured = tmp_path / "captured.txt"
    with open(captured, "wb") as stream:
        done = subprocess.run(
            [*TSMC_PIN, "inspect", "--urdf", str(tp.PAPER_URDF), "--json", str(link)],
            cwd=tmp_path,
            stdout=stream,
            stderr=subprocess.PIPE,
            timeout=300,
        )
    assert done.returncode == 0
    assert json.loads(captured.read_text())["robot"]
    assert link.is_symlink()


def test_json_to_standard_output_from_simulate(tmp_path: Path) -> None:
    done = _run(["simulate", "--duration", "0.05", "--json", "-", "--save", "r.npz"], tmp_path)
    assert done.returncode == 0, done.stderr.decode()[-1000:]
    assert json.loads(done.stdout)["iae"]
    assert b"Simulating" in done.stderr and b"run saved to" in done.stderr
    assert _files(tmp_path) == ["r.json", "r.npz"]


# ---------------------------------------------------------------------------------------------
# 10.7 Multi-file outputs are one unit.


def _tiny_result() -> tp.Result:
    t = np.linspace(0.0, 0.01, 3)
    z = np.zeros((3, 2))
    return tp.Result(t, z, z, z, z, z, z, z, z, z, s=z, joint_names=("a", "b"))


def _pair(folder: Path) -> tuple[Path, Path, tuple[bytes, bytes]]:
    npz, sidecar = tp.Result.files(folder / "run.npz")
    _tiny_result().save(npz)
    return npz, sidecar, (npz.read_bytes(), sidecar.read_bytes())


def _other_result() -> tp.Result:
    base = _tiny_result()
    return tp.Result(
        **{n: getattr(base, n) + 1.0 for n in tp.result.ARRAYS}, joint_names=("a", "b")
    )


def test_a_sidecar_that_cannot_be_written_keeps_the_old_pair(tmp_path: Path) -> None:
    npz, sidecar, old = _pair(tmp_path)
    sidecar.chmod(0o444)
    with pytest.raises(OutputError, match=r"run\.json: it is read-only"):
        _other_result().save(npz)
    assert (npz.read_bytes(), sidecar.read_bytes()) == old
    assert _files(tmp_path) == ["run.json", "run.npz"]


def test_a_sidecar_write_that_fails_midway_keeps_the_old_pair(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    npz, sidecar, old = _pair(tmp_path)

    def disk_full(self: Path, *args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_text", disk_full)  # the sidecar is the second file
    with pytest.raises(OutputError, match=r"run\.json: No space left on device"):
        _other_result().save(npz)
    assert (npz.read_bytes(), sidecar.read_bytes()) == old
    assert _files(tmp_path) == ["run.json", "run.npz"]  # no temporary file either


def test_a_rename_that_fails_rolls_the_unit_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    npz, sidecar, old = _pair(tmp_path)
    real_replace = os.replace
    calls: list[str] = []

    def second_fails(src: object, dst: object) -> None:
        calls.append(os.fspath(dst))  # type: ignore[arg-type]
        if len(calls) == 2:  # the .npz is published, the .json rename fails
            raise OSError(5, "Input/output error", os.fspath(src))  # type: ignore[arg-type]
        real_replace(src, dst)  # type: ignore[arg-type]

    monkeypatch.setattr(tio.os, "replace", second_fails)
    with pytest.raises(OutputError, match="Input/output error"):
        _other_result().save(npz)
    monkeypatch.undo()
    assert (npz.read_bytes(), sidecar.read_bytes()) == old  # the .npz was put back
    assert _files(tmp_path) == ["run.json", "run.npz"]


def test_a_new_pair_that_fails_leaves_no_half(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def disk_full(self: Path, *args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_text", disk_full)
    with pytest.raises(OutputError):
        _tiny_result().save(tmp_path / "run.npz")
    assert _files(tmp_path) == []


def test_deferred_interrupts_deliver_ctrl_c_when_the_block_ends() -> None:
    import signal

    reached = []
    with pytest.raises(KeyboardInterrupt):
        with tio.deferred_interrupts():
            signal.raise_signal(signal.SIGINT)  # Ctrl-C: held back
            reached.append("end of the block")
        reached.append("after the block")  # pragma: no cover - the interrupt comes first
    assert reached == ["end of the block"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_ctrl_c_while_the_unit_is_renamed_waits_until_all_are_published(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import signal

    files = [tmp_path / "a.txt", tmp_path / "b.txt"]
    for file in files:
        file.write_text("old")
    real_replace = os.replace

    def interrupted_replace(src: object, dst: object) -> None:
        real_replace(src, dst)  # type: ignore[arg-type]
        signal.raise_signal(signal.SIGINT)  # Ctrl-C right after the first rename

    monkeypatch.setattr(tio.os, "replace", interrupted_replace)
    with pytest.raises(KeyboardInterrupt):
        with tio.atomic_paths(files) as temps:
            for temp in temps:
                temp.write_text("new")
    monkeypatch.undo()
    assert [f.read_text() for f in files] == ["new", "new"]  # both, not one
    assert _files(tmp_path) == ["a.txt", "b.txt"]  # no backup or temporary file left


def test_an_interrupt_while_writing_a_unit_publishes_nothing(tmp_path: Path) -> None:
    npz, sidecar, old = _pair(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        with tio.atomic_paths([npz, sidecar]) as (first, _):
            first.write_bytes(b"half")
            raise KeyboardInterrupt
    assert (npz.read_bytes(), sidecar.read_bytes()) == old
    assert _files(tmp_path) == ["run.json", "run.npz"]


def test_figures_are_one_unit_and_a_stale_figure_goes(tmp_path: Path) -> None:
    from tsmc_pin.plots import plot_result

    arm = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    with_s = tp.simulate(arm, tp.TSMC(arm), tp.PAPER_REFERENCE, 0.05)
    assert len(plot_result(with_s, tmp_path)) == 4
    without_s = tp.Result(**{n: getattr(with_s, n) for n in tp.result.ARRAYS if n != "s"})
    written = plot_result(without_s, tmp_path)
    assert [p.name for p in written] == ["tracking.png", "error.png", "torque.png"]
    assert _files(tmp_path) == ["error.png", "torque.png", "tracking.png"]  # no old sliding.png


def test_a_joint_name_with_matplotlib_math_is_drawn_as_text(tmp_path: Path) -> None:
    from tsmc_pin.plots import plot_result

    base = _tiny_result()
    names = ("$\\undefinedmacro{x}$", "a$b")
    hostile = tp.Result(**{n: getattr(base, n) for n in tp.result.ARRAYS}, joint_names=names)
    assert len(plot_result(hostile, tmp_path, title="$\\alsobad$")) == 4


def _sweep(config: SweepConfig, rows: int, trajectories: bool = False) -> SweepResult:
    result = SweepResult(config)
    for run in range(rows + 1):
        sample = NOMINAL if run == 0 else run - 1
        row = {
            "run": run,
            "point": 0,
            "sample": sample,
            "status": "ok",
            "iae": 1.0 + run,
            "max_abs_e": 0.1,
        }
        (result.nominal if sample == NOMINAL else result.rows).append(row)
        if trajectories:
            result.trajectories[run] = {"e": np.full(3, float(run))}
    return result


def test_a_sweep_folder_holds_one_sweep(tmp_path: Path) -> None:
    out = tmp_path / "out"
    old = _sweep(SweepConfig(name="old", grid={"k1": (10.0, 20.0)}), 3, trajectories=True)
    old.save(out)
    assert _files(out) == [
        "gain_heatmap.png",
        "iae_histogram.png",
        "nominal.csv",
        "runs.csv",
        "sweep.json",
        "trajectories.npz",
    ]
    (out / "notes.txt").write_text("mine")  # not a file of the sweep: left alone
    new = _sweep(SweepConfig(name="new"), 2)
    written = new.save(out, plots=False)
    assert [p.name for p in written] == ["runs.csv", "nominal.csv", "sweep.json"]
    assert _files(out) == ["nominal.csv", "notes.txt", "runs.csv", "sweep.json"]
    assert json.loads((out / "sweep.json").read_text())["config"]["name"] == "new"


def test_a_sweep_whose_data_cannot_be_written_keeps_the_old_folder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    _sweep(SweepConfig(name="old"), 3).save(out, plots=False)
    before = {name: (out / name).read_bytes() for name in _files(out)}
    (out / "sweep.json").chmod(0o444)
    with pytest.raises(OutputError, match=r"sweep\.json: it is read-only"):
        _sweep(SweepConfig(name="new"), 5).save(out, plots=False)
    assert {name: (out / name).read_bytes() for name in _files(out)} == before


def test_a_figure_that_fails_costs_neither_the_data_nor_leaves_an_old_figure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    _sweep(SweepConfig(name="old"), 3).save(out)
    assert "iae_histogram.png" in _files(out)

    def broken(result: SweepResult, *args: object) -> None:
        raise RuntimeError("renderer crashed")

    replace_everywhere(monkeypatch, tp.plots, "sweep_histogram", broken)
    with pytest.raises(RuntimeError, match="renderer crashed"):
        _sweep(SweepConfig(name="new"), 5).save(out)
    assert _files(out) == ["nominal.csv", "runs.csv", "sweep.json"]
    assert json.loads((out / "sweep.json").read_text())["config"]["name"] == "new"


def test_a_sweep_title_with_matplotlib_math_is_drawn_as_text(tmp_path: Path) -> None:
    result = _sweep(SweepConfig(name="$x^$ {$}$", grid={"k1": (1.0, 2.0)}), 4)  # bad mathtext
    names = [p.name for p in result.save(tmp_path / "out")]
    assert names[-2:] == ["iae_histogram.png", "gain_heatmap.png"]


def test_atomic_paths_refuses_the_same_file_twice(tmp_path: Path) -> None:
    link = tmp_path / "b.json"
    link.symlink_to(tmp_path / "a.json")
    (tmp_path / "a.json").write_text("{}")
    with pytest.raises(OutputError, match="the same file would be written twice"):
        with tio.atomic_paths([tmp_path / "a.json", link]):
            pass  # pragma: no cover - refused before
    assert _files(tmp_path) == ["a.json", "b.json"]


@pytest.mark.parametrize("command", ["simulate", "view"])
def test_a_description_named_in_bytes_that_are_not_utf8_exports_its_page(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The page title holds the file's name: its lone surrogate failed the export after the
    # run (UnicodeEncodeError, an internal error); it is written escaped.
    urdf = Path(os.fsdecode(bytes(tmp_path) + b"/bad\xff.urdf"))
    urdf.write_bytes(tp.PAPER_URDF.read_bytes())
    page = tmp_path / "replay.html"
    extra = ["--duration", "0.02"] if command == "simulate" else []
    assert main([command, "--urdf", str(urdf), *extra, "--html", str(page)]) == 0, (
        capsys.readouterr().err
    )
    text = page.read_text(encoding="utf-8")
    assert "<title>tsmc_pin: bad\\udcff</title>" in text
    assert tio.write_text(tmp_path / "t.html", "name \udcff") == tmp_path / "t.html"
    assert (tmp_path / "t.html").read_bytes() == b"name \\udcff"
