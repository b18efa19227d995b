"""``tsmc-pin view``: HTML export from a saved or a fresh run, and the live server's lifecycle."""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from test_viz import _gone, linux_only, listening_addresses

import tsmc_pin as tp
from tsmc_pin.cli import main
from tsmc_pin.experiments.paper import paper_scenario

UR_LIKE = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "ur_like.urdf"


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    result = paper_scenario(duration=1.0).run()
    return result.save(tmp_path_factory.mktemp("run") / "paper.npz")


def test_view_writes_html_from_a_saved_run(saved_run: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "arm.html"
    assert main(["view", "--result", str(saved_run), "--html", str(out), "--speed", "2"]) == 0
    printed = capsys.readouterr().out
    assert f"written to {out}" in printed and "0.5 s" in printed  # 1 s at twice the speed
    page = out.read_text()
    assert "MeshCat.Viewer" in page and "speed x2" in page


def test_view_simulates_the_default_run(tmp_path: Path, capsys) -> None:
    out = tmp_path / "arm.html"
    assert main(["view", "--html", str(out), "--fps", "10"]) == 0
    assert "10 s, 101 frames" in capsys.readouterr().out  # the paper scenario's 10 s


def test_view_refuses_a_run_of_another_arm(saved_run: Path, tmp_path: Path, capsys) -> None:
    code = main(
        [
            "view",
            "--urdf",
            str(UR_LIKE),
            "--result",
            str(saved_run),
            "--html",
            str(tmp_path / "x.html"),
        ]
    )
    assert code == 2
    assert "nq = 3" in capsys.readouterr().err
    assert not (tmp_path / "x.html").exists()


@pytest.mark.parametrize("name", ["arm.png", "folder"])
def test_view_refuses_a_bad_html_path(saved_run: Path, tmp_path: Path, capsys, name) -> None:
    (tmp_path / "folder").mkdir()
    code = main(["view", "--result", str(saved_run), "--html", str(tmp_path / name)])
    assert code == 2
    assert "cannot write" in capsys.readouterr().err


def test_view_refuses_a_bad_lock(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as stop:  # refused while parsing the command line
        main(["view", "--lock", "joint1", "--html", str(tmp_path / "a.html")])
    assert stop.value.code == 2
    assert "NAME=VALUE" in capsys.readouterr().err
    assert not (tmp_path / "a.html").exists()


def _read_until(process: subprocess.Popen, marker: str, timeout: float = 60.0) -> str:
    text = ""
    deadline = time.monotonic() + timeout
    fd = process.stdout.fileno()
    with selectors.DefaultSelector() as selector:
        selector.register(fd, selectors.EVENT_READ)
        while marker not in text:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not selector.select(remaining):
                raise AssertionError(f"no {marker!r} in the output: {text!r}")
            chunk = os.read(fd, 4096)
            if not chunk:
                raise AssertionError(f"the viewer exited: {text!r}")
            text += chunk.decode()
    return text


@linux_only
def test_live_view_serves_on_loopback_until_interrupted(saved_run: Path) -> None:
    process = subprocess.Popen(
        [sys.executable, "-m", "tsmc_pin", "view", "--result", str(saved_run)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        text = _read_until(process, "Ctrl-C")
        url = next(line for line in text.splitlines() if line.startswith("http://"))
        pid = int(text.split("(pid ", 1)[1].split(")", 1)[0])
        assert url.startswith("http://127.0.0.1:")
        assert {address for address, _ in listening_addresses(pid)} == {"127.0.0.1"}
        with urllib.request.urlopen(url, timeout=10) as response:
            assert b"MeshCat" in response.read()
        process.send_signal(signal.SIGINT)  # what Ctrl-C sends
        _, err = process.communicate(timeout=30)
        assert process.returncode == 0, err
        assert "viewer stopped" in err.decode()
        assert _gone(pid)
        with pytest.raises(OSError):
            urllib.request.urlopen(url, timeout=2)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_html_helpers_for_the_other_subcommands(saved_run: Path, tmp_path: Path, capsys) -> None:
    import argparse

    from tsmc_pin.cli.view import add_html_argument, write_html
    from tsmc_pin.result import Result

    parser = argparse.ArgumentParser()
    add_html_argument(parser)
    args = parser.parse_args(["--html", str(tmp_path / "run.html")])
    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    write_html(args.html, Result.load(saved_run), model)
    assert "written to" in capsys.readouterr().out
    assert (tmp_path / "run.html").stat().st_size > 500_000
    write_html(None, Result.load(saved_run), model)  # no --html: nothing
    assert capsys.readouterr().out == ""
    with pytest.raises(tp.OutputError):
        write_html(tmp_path / "run.txt", Result.load(saved_run), model)
