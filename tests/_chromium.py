"""Headless Chromium driven over the Chrome DevTools Protocol, for the browser tests.

No browser-automation package is needed: Chromium is started with
``--remote-debugging-port=0``, writes the port it chose to ``DevToolsActivePort`` in its
profile folder, and is driven through a websocket with tornado's client (tornado is a
dependency of meshcat). Debian's ``chromium`` package is enough.

WebGL runs on SwiftShader (software), so the tests need no GPU and no display.

Nothing of a browser outlives the test session. Each :class:`Chromium` starts in a new session
(its own process group) under ``setpriv --pdeathsig KILL`` where available (it dies with the
test process, even on SIGKILL), with ``TSMC_PIN_CHROMIUM_RUN`` (this run) and
``TSMC_PIN_CHROMIUM_INSTANCE`` in its environment, which every process it starts inherits,
including those that leave the group (Chromium's crashpad handlers double-fork into their own
sessions). :meth:`Chromium.close` kills the group and every process carrying its instance
mark, then removes the profile; it runs on every path out of a ``with`` block (failures,
timeouts, KeyboardInterrupt), and :func:`pytest_sessionfinish` (imported by
``tests/conftest.py``) closes what is still open at the end of the session, kills any process
of this run still alive and fails the session if it had to.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import json
import os
import secrets
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

#: Marks every browser process of this test run (inherited by all they start).
RUN_VARIABLE = "TSMC_PIN_CHROMIUM_RUN"
#: Marks the processes of one :class:`Chromium`.
INSTANCE_VARIABLE = "TSMC_PIN_CHROMIUM_INSTANCE"
#: This run's mark (an outer test may set it to find what an inner run left).
RUN = os.environ.get(RUN_VARIABLE) or f"{os.getpid()}-{secrets.token_hex(8)}"
#: Prefix of the profile folders (in the temporary folder).
PROFILE_PREFIX = "tsmc-pin-chromium-"
#: Seconds the browser gets to close itself before it is killed.
CLOSE_TIMEOUT = 5.0

_open: set[Chromium] = set()  # started and not closed
_profiles: set[str] = set()  # every profile this run made

#: Executables tried in order (``TSMC_PIN_CHROMIUM`` overrides).
CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")

#: Flags for a headless, sandbox-free, software-WebGL, quiet Chromium.
FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-default-apps",
    "--no-first-run",
    "--no-default-browser-check",
    "--mute-audio",
    "--disable-breakpad",
    "--disable-crash-reporter",
    "--hide-scrollbars",
    "--remote-debugging-address=127.0.0.1",
    "--remote-debugging-port=0",
)


def find_chromium() -> str | None:
    """Path of a Chromium executable, or None."""
    override = os.environ.get("TSMC_PIN_CHROMIUM")
    if override:
        return override
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


class CdpError(RuntimeError):
    """Chromium or the DevTools protocol failed."""


class Chromium:
    """A headless Chromium process and a DevTools connection to it.

    Args:
        executable: The browser to start.
        timeout: Seconds to wait for each step, in [s].
    """

    def __init__(self, executable: str, *, timeout: float = 60.0) -> None:
        from tornado.websocket import websocket_connect

        self.timeout = timeout
        self.instance = f"{RUN}-{secrets.token_hex(4)}"
        self._closed = False
        self._ws: Any = None
        self._profile = tempfile.mkdtemp(prefix=PROFILE_PREFIX)
        _profiles.add(self._profile)
        self._log = open(Path(self._profile) / "chromium.log", "wb")
        env = {
            **os.environ,
            RUN_VARIABLE: RUN,
            INSTANCE_VARIABLE: self.instance,
            # Chromium's crash handler keeps its database under the config folder, not the
            # profile: keep it in the profile too, so that nothing outlives close().
            "XDG_CONFIG_HOME": str(Path(self._profile) / "xdg-config"),
            "XDG_CACHE_HOME": str(Path(self._profile) / "xdg-cache"),
        }
        command = [executable, *FLAGS, f"--user-data-dir={self._profile}", "about:blank"]
        setpriv = shutil.which("setpriv")
        if setpriv is not None:  # the browser dies with this process, however it ends
            command = [setpriv, "--pdeathsig", "KILL", "--", *command]
        self._loop = asyncio.new_event_loop()
        self._next_id = 0
        self.events: list[dict[str, Any]] = []
        try:
            self.process = subprocess.Popen(
                command,
                stdin=subprocess.DEVNULL,
                stdout=self._log,
                stderr=self._log,
                env=env,
                start_new_session=True,  # its own process group: close() ends all its children
            )
            _open.add(self)
            url = self._browser_url()
            self._ws = self._run(lambda: websocket_connect(url, max_message_size=512 * 2**20))
        except BaseException:
            self.close()
            raise

    def _browser_url(self) -> str:
        active = Path(self._profile) / "DevToolsActivePort"
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise CdpError(f"chromium exited with {self.process.returncode}: {self.log()}")
            with contextlib.suppress(FileNotFoundError, ValueError):
                lines = active.read_text().split()
                if len(lines) >= 2:
                    return f"ws://127.0.0.1:{int(lines[0])}{lines[1]}"
            time.sleep(0.05)
        raise CdpError(f"chromium did not open its DevTools port: {self.log()}")

    def log(self) -> str:
        """The last lines Chromium wrote to stdout and stderr."""
        self._log.flush()
        text = (Path(self._profile) / "chromium.log").read_text(errors="replace")
        return "\n".join(text.splitlines()[-20:])

    def _run(self, start: Any, timeout: float | None = None) -> Any:
        """Run ``start()`` (which returns an awaitable) on the private loop, with a timeout."""

        async def wrapped() -> Any:
            return await start()

        return self._loop.run_until_complete(
            asyncio.wait_for(wrapped(), self.timeout if timeout is None else timeout)
        )

    def _receive(self, timeout: float | None = None) -> dict[str, Any]:
        message = self._run(self._ws.read_message, timeout)
        if message is None:
            raise CdpError(f"the DevTools connection closed: {self.log()}")
        return json.loads(message)

    def call(
        self,
        method: str,
        session: str | None = None,
        *,
        wait: float | None = None,
        **params: Any,
    ) -> dict[str, Any]:
        """Send one DevTools command and return its result (events are kept in ``events``).

        ``wait`` is the timeout of this call in [s] (default: the browser's ``timeout``).
        """
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        self._run(lambda: self._ws.write_message(json.dumps(message)), wait)
        while True:
            reply = self._receive(wait)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise CdpError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            if "method" in reply:
                self.events.append(reply)

    def wait_event(self, method: str, session: str | None = None, timeout: float = 30.0) -> dict:
        """Wait for the next event ``method`` (of ``session``), including already received ones."""
        deadline = time.monotonic() + timeout
        while True:
            for event in self.events:
                if event["method"] == method and event.get("sessionId") == session:
                    self.events.remove(event)
                    return event
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise CdpError(f"no {method} within {timeout:g} s")
            try:
                message = self._receive(remaining)
            except asyncio.TimeoutError:
                continue
            if "method" in message:
                self.events.append(message)

    def new_page(self, width: int = 1280, height: int = 720) -> Page:
        """Open a blank tab of the given size and attach to it."""
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        page = Page(self, session)
        for domain in ("Page", "Runtime", "Log", "Network"):
            page.call(f"{domain}.enable")
        page.call(
            "Emulation.setDeviceMetricsOverride",
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )
        return page

    def close(self) -> None:
        """Close the browser and end every process it started; remove its profile.

        Idempotent. The browser is asked to close (for up to :data:`CLOSE_TIMEOUT`), then its
        process group and every process with its instance mark are killed, whatever happened
        before (a second Ctrl-C during the polite part still reaches the kill).
        """
        if self._closed:
            return
        self._closed = True
        try:
            process = getattr(self, "process", None)
            if process is not None and process.poll() is None and self._ws is not None:
                with contextlib.suppress(Exception):
                    self.call("Browser.close", wait=CLOSE_TIMEOUT)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    process.wait(CLOSE_TIMEOUT)
        finally:
            self._kill()
            _open.discard(self)

    def _kill(self) -> None:
        process = getattr(self, "process", None)
        if process is not None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(process.pid, signal.SIGKILL)  # the group of the browser we started
        for pid in marked_processes(INSTANCE_VARIABLE, self.instance):  # those that left it
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
        if process is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(10)
        if self._ws is not None:
            with contextlib.suppress(Exception):
                self._ws.close()
        with contextlib.suppress(Exception):
            self._loop.close()
        self._log.close()
        _remove_profile(self._profile)

    def leftovers(self) -> list[int]:
        """Live processes of this browser: its process group and its marked processes."""
        found = set(marked_processes(INSTANCE_VARIABLE, self.instance))
        process = getattr(self, "process", None)
        if process is not None:
            for stat in Path("/proc").glob("[0-9]*/stat"):
                with contextlib.suppress(OSError, IndexError, ValueError):
                    fields = stat.read_text().rsplit(") ", 1)[1].split()
                    if int(fields[2]) == process.pid and fields[0] != "Z":
                        found.add(int(stat.parent.name))
        return sorted(found)

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Page:
    """One tab: navigation, JavaScript evaluation, errors, requests and screenshots."""

    def __init__(self, browser: Chromium, session: str) -> None:
        self.browser = browser
        self.session = session

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        return self.browser.call(method, self.session, **params)

    def goto(self, url: str, timeout: float = 60.0) -> None:
        """Navigate and wait for the load event."""
        result = self.call("Page.navigate", url=url)
        if result.get("errorText"):
            raise CdpError(f"cannot open {url}: {result['errorText']}")
        self.browser.wait_event("Page.loadEventFired", self.session, timeout)

    def evaluate(self, expression: str, *, await_promise: bool = False) -> Any:
        """The value of a JavaScript expression (JSON-serializable), or raise on an exception."""
        result = self.call(
            "Runtime.evaluate",
            expression=expression,
            returnByValue=True,
            awaitPromise=await_promise,
        )
        if "exceptionDetails" in result:
            raise CdpError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 30.0) -> Any:
        """Poll until ``expression`` is truthy; return its value."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(0.1)
        raise CdpError(f"{expression} stayed false for {timeout:g} s")

    def next_frames(self, count: int = 3) -> None:
        """Wait until the page has rendered ``count`` more animation frames."""
        self.evaluate(
            f"new Promise(done => {{ let n = {int(count)}; const step = () => "
            "(--n <= 0 ? done(true) : requestAnimationFrame(step)); "
            "requestAnimationFrame(step); })",
            await_promise=True,
        )

    def _events(self, method: str) -> list[dict[str, Any]]:
        self.call("Runtime.evaluate", expression="0")  # flush pending events
        return [
            e["params"]
            for e in self.browser.events
            if e["method"] == method and e.get("sessionId") == self.session
        ]

    def errors(self) -> list[str]:
        """Every JavaScript error so far: console.error calls, uncaught exceptions, log errors."""
        found = []
        for params in self._events("Runtime.consoleAPICalled"):
            if params["type"] in ("error", "assert"):
                text = " ".join(
                    str(a.get("value", a.get("description", ""))) for a in params["args"]
                )
                found.append(f"console.{params['type']}: {text}")
        for params in self._events("Runtime.exceptionThrown"):
            details = params["exceptionDetails"]
            found.append(
                f"exception: {details.get('exception', {}).get('description', details['text'])}"
            )
        for params in self._events("Log.entryAdded"):
            entry = params["entry"]
            if entry["level"] == "error":
                found.append(f"log ({entry['source']}): {entry['text']} {entry.get('url', '')}")
        return found

    def requests(self) -> list[str]:
        """URLs of every request the page made."""
        return [p["request"]["url"] for p in self._events("Network.requestWillBeSent")]

    def screenshot(self) -> Any:
        """A PIL image (RGB) of the viewport."""
        from PIL import Image

        data = self.call("Page.captureScreenshot", format="png")["data"]
        return Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB")


def _remove_profile(profile: str) -> None:
    for _ in range(3):  # a process killed a moment ago may still be writing into it
        shutil.rmtree(profile, ignore_errors=True)
        if not os.path.exists(profile):
            return
        time.sleep(0.2)


def marked_processes(variable: str, value: str) -> list[int]:
    """Live (not zombie) processes whose environment has ``variable=value``.

    Reads ``/proc/PID/environ``, so it sees the processes of this user (all, as root); an empty
    list where there is no ``/proc``.
    """
    needle = f"{variable}={value}".encode()
    found = []
    for entry in Path("/proc").glob("[0-9]*"):
        pid = int(entry.name)
        if pid == os.getpid():
            continue
        with contextlib.suppress(OSError, IndexError):
            if (entry / "stat").read_text().rsplit(") ", 1)[1].split()[0] == "Z":
                continue
            if needle in (entry / "environ").read_bytes().split(b"\0"):
                found.append(pid)
    return found


def _describe(pid: int) -> str:
    try:
        command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
    except OSError:
        return str(pid)
    return f"{pid} {command.decode(errors='replace')[:120]}"


def end_of_session(interrupted: bool = False) -> list[str]:
    """Close what the tests left open, kill this run's survivors; say what had to be done.

    Returns:
        One line per problem (empty when the tests cleaned up after themselves): browsers
        still open (not a problem after an interrupted run), processes of this run still alive
        after every browser was closed, profiles not removed.
    """
    problems = []
    still_open = list(_open)
    for browser in still_open:
        browser.close()
    if still_open and not interrupted:
        problems.append(f"{len(still_open)} Chromium still open at the end of the session")
    alive = marked_processes(RUN_VARIABLE, RUN)
    if alive:
        problems.append(
            "Chromium processes of this run still alive (killed now): "
            + "; ".join(_describe(pid) for pid in alive)
        )
        for pid in alive:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
    left = sorted(p for p in _profiles if os.path.exists(p))
    for profile in left:
        _remove_profile(profile)
    if left:
        problems.append("Chromium profiles not removed (removed now): " + ", ".join(left))
    return problems


def pytest_sessionfinish(session: Any, exitstatus: int) -> None:
    """A pytest hook (``tests/conftest.py`` imports it): no browser outlives the session."""
    import pytest

    if not _profiles:
        return  # no browser was started in this session
    problems = end_of_session(interrupted=exitstatus == pytest.ExitCode.INTERRUPTED)
    if not problems:
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.ensure_newline()
    for line in problems:
        if reporter is not None:
            reporter.write_line(f"tsmc_pin browser harness: {line}", red=True, bold=True)
        else:  # pragma: no cover - pytest always has a terminal reporter unless -p no:terminal
            print(f"tsmc_pin browser harness: {line}", flush=True)
    if session.exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
