"""The browser harness leaves no Chromium process and no profile behind, on any path out.

Each case runs an inner pytest session (a generated test file using ``tests/_chromium.py``)
in a subprocess with its own run mark (``TSMC_PIN_CHROMIUM_RUN``) and temporary folder, then
looks for live processes carrying that mark and for profile folders: a test failing mid-way,
a DevTools timeout, a KeyboardInterrupt in a test, Ctrl-C (SIGINT) during a test, a test
that never closes its browser, and the test process killed outright (SIGKILL).
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from _chromium import (
    INSTANCE_VARIABLE,
    PROFILE_PREFIX,
    RUN_VARIABLE,
    Chromium,
    find_chromium,
    marked_processes,
)

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc"),
    pytest.mark.skipif(find_chromium() is None, reason="no Chromium found"),
]

HERE = Path(__file__).resolve().parent

INNER = """
import time

import pytest
from _chromium import Chromium, find_chromium


@pytest.fixture(scope="module")
def browser():
    with Chromium(find_chromium(), timeout=30) as chromium:
        yield chromium


def test_fails_mid_way(browser):
    page = browser.new_page()
    page.goto("about:blank")
    assert page.evaluate("1 + 1") == 3


def test_times_out(browser):
    browser.new_page().wait_for("false", timeout=0.5)


def test_interrupted(browser):
    browser.new_page()
    raise KeyboardInterrupt


def test_leaks_a_browser():
    Chromium(find_chromium(), timeout=30).new_page()


def test_waits(browser):
    browser.new_page().goto("about:blank")
    print("READY", flush=True)
    time.sleep(120)
"""


@pytest.fixture()
def short_temp() -> Iterator[Path]:
    """A temporary folder with a short path: Chromium's singleton socket lives in TMPDIR, and a
    Unix socket path is at most 107 bytes (pytest's tmp_path is too deep)."""
    folder = Path(tempfile.mkdtemp(prefix="tpc-", dir="/tmp"))
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


class Inner:
    """An inner pytest session with its own run mark and temporary folder."""

    def __init__(self, tmp_path: Path, temp: Path) -> None:
        self.folder = tmp_path
        self.temp = temp
        (tmp_path / "conftest.py").write_text("from _chromium import pytest_sessionfinish\n")
        (tmp_path / "test_inner.py").write_text(INNER)
        (tmp_path / "pytest.ini").write_text("[pytest]\n")
        self.run = f"inner-{secrets.token_hex(8)}"
        self.env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]),
            RUN_VARIABLE: self.run,
            "TMPDIR": str(self.temp),
        }

    def command(self, *select: str) -> list[str]:
        return [sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", *select]

    def run_to_end(self, *select: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            self.command(*select),
            cwd=self.folder,
            env=self.env,
            capture_output=True,
            text=True,
            timeout=180,
            check=False,
        )

    def start(self, *select: str) -> subprocess.Popen[str]:
        process = subprocess.Popen(
            self.command(*select),
            cwd=self.folder,
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        assert process.stdout is not None
        deadline = time.monotonic() + 120
        for line in process.stdout:  # until the test has a browser with a page open
            if "READY" in line or time.monotonic() > deadline:
                break
        return process

    def assert_nothing_left(self, wait: float = 0.0) -> None:
        deadline = time.monotonic() + wait
        while marked_processes(RUN_VARIABLE, self.run) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert marked_processes(RUN_VARIABLE, self.run) == []
        assert [p.name for p in self.temp.iterdir() if p.name.startswith(PROFILE_PREFIX)] == []


def test_failures_and_timeouts_leave_nothing(tmp_path: Path, short_temp: Path) -> None:
    inner = Inner(tmp_path, short_temp)
    done = inner.run_to_end("-k", "fails_mid_way or times_out")
    assert done.returncode == 1, done.stdout
    assert "2 failed" in done.stdout
    assert "tsmc_pin browser harness" not in done.stdout  # the harness had nothing to clean
    inner.assert_nothing_left()


def test_keyboard_interrupt_in_a_test_leaves_nothing(tmp_path: Path, short_temp: Path) -> None:
    inner = Inner(tmp_path, short_temp)
    done = inner.run_to_end("-k", "interrupted")
    assert done.returncode == pytest.ExitCode.INTERRUPTED, done.stdout
    inner.assert_nothing_left()


def test_ctrl_c_during_a_test_leaves_nothing(tmp_path: Path, short_temp: Path) -> None:
    inner = Inner(tmp_path, short_temp)
    process = inner.start("-k", "waits")
    assert marked_processes(RUN_VARIABLE, inner.run), "the inner test did not start a browser"
    process.send_signal(signal.SIGINT)
    output, _ = process.communicate(timeout=120)
    assert process.returncode == pytest.ExitCode.INTERRUPTED, output
    inner.assert_nothing_left()


def test_a_browser_left_open_is_closed_and_fails_the_session(
    tmp_path: Path, short_temp: Path
) -> None:
    inner = Inner(tmp_path, short_temp)
    done = inner.run_to_end("-k", "leaks")
    assert done.returncode == 1, done.stdout
    assert "1 passed" in done.stdout
    assert "tsmc_pin browser harness: 1 Chromium still open" in done.stdout
    inner.assert_nothing_left()


def test_a_killed_test_process_takes_its_browser_along(tmp_path: Path, short_temp: Path) -> None:
    inner = Inner(tmp_path, short_temp)
    process = inner.start("-k", "waits")
    assert marked_processes(RUN_VARIABLE, inner.run)
    process.kill()  # no teardown, no hook: the kernel's parent-death signal does it
    process.communicate(timeout=60)
    deadline = time.monotonic() + 20
    while marked_processes(RUN_VARIABLE, inner.run) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert marked_processes(RUN_VARIABLE, inner.run) == []
    # The profile of a killed run stays (nothing ran to remove it): short_temp removes it.


def test_close_ends_the_processes_outside_the_group() -> None:
    """Chromium's crash handlers double-fork into their own sessions; close() ends them too."""
    executable = find_chromium()
    assert executable is not None
    with Chromium(executable) as chromium:
        chromium.new_page().goto("about:blank")
        marked = marked_processes(INSTANCE_VARIABLE, chromium.instance)
        assert marked, "the browser's processes carry their mark"
        groups = {os.getpgid(pid) for pid in marked}
        profile = Path(chromium._profile)
        assert profile.is_dir()
    assert chromium.leftovers() == []
    assert marked_processes(INSTANCE_VARIABLE, chromium.instance) == []
    assert not profile.exists()
    assert len(groups) >= 1
