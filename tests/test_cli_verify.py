"""``tsmc-pin verify`` as a user runs it: exit codes, table, JSON, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from _patching import replace_everywhere

import tsmc_pin as tp
from tsmc_pin.cli import main


def test_verify_passes_and_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "deep" / "report.json"
    assert main(["verify", "--samples", "40", "--seed", "1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "passed: all" in printed
    assert "Errata of the printed paper" in printed
    data = json.loads(out.read_text())
    assert data["passed"] is True
    assert set(data) >= {"passed", "checks", "errata"}
    assert all(check["passed"] for check in data["checks"])
    assert any(e["term"] == "G2, cos(q1+q2) term" for e in data["errata"])


def test_verify_with_urdf_runs_model_checks_only(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["verify", "--urdf", str(tp.PAPER_URDF), "--samples", "20"]) == 0
    printed = capsys.readouterr().out
    assert "closed form" not in printed
    assert "Property II" in printed


def test_verify_exits_one_when_a_check_fails(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import importlib

    verify_module = importlib.import_module(
        "tsmc_pin.experiments.verification"
    )  # tp.verify is the function

    original = verify_module.verify

    def drifted(*args: object, **kwargs: object) -> tp.VerificationReport:
        return original(*args, params=tp.PaperParameters(m3=0.25), **kwargs)  # type: ignore[arg-type]

    replace_everywhere(monkeypatch, verify_module, "verify", drifted)
    assert main(["verify", "--samples", "10"]) == 1
    assert "FAILED" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["verify", "--samples", "0"], "--samples"),
        (["verify", "--samples", "many"], "--samples"),
        (["verify", "--seed", "-2"], "--seed"),
        (["verify", "--urdf", "/no/such/arm.urdf"], "no such file"),
        (["verify", "--bogus"], "unrecognized arguments"),
    ],
)
def test_bad_input_is_one_line_and_exit_two(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as raised:
        code = main(argv)
        raise SystemExit(code)
    assert raised.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_console_script_runs_from_another_folder(tmp_path: Path) -> None:
    """The installed entry point works outside the source tree."""
    done = subprocess.run(
        [sys.executable, "-m", "tsmc_pin", "verify", "--samples", "10"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "passed: all" in done.stdout


def test_help_lists_the_commands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as raised:
        main(["--help"])
    assert raised.value.code == 0
    assert "verify" in capsys.readouterr().out
