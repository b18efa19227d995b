"""Headless Chromium driven over the Chrome DevTools Protocol, for the browser tests.

No browser-automation package is needed: Chromium is started with
``--remote-debugging-port=0``, writes the port it chose to ``DevToolsActivePort`` in its
profile folder, and is driven through a websocket with tornado's client (tornado is a
dependency of meshcat). Debian's ``chromium`` package is enough.

WebGL runs on SwiftShader (software), so the tests need no GPU and no display.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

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
        self._profile = tempfile.mkdtemp(prefix="tsmc-pin-chromium-")
        self._log = open(Path(self._profile) / "chromium.log", "wb")
        self.process = subprocess.Popen(
            [executable, *FLAGS, f"--user-data-dir={self._profile}", "about:blank"],
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=self._log,
            start_new_session=True,  # its own process group: close() ends all its children
        )
        self._loop = asyncio.new_event_loop()
        self._next_id = 0
        self.events: list[dict[str, Any]] = []
        try:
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

    def call(self, method: str, session: str | None = None, **params: Any) -> dict[str, Any]:
        """Send one DevTools command and return its result (events are kept in ``events``)."""
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params}
        if session is not None:
            message["sessionId"] = session
        self._run(lambda: self._ws.write_message(json.dumps(message)))
        while True:
            reply = self._receive()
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
        """Close the browser and end every process it started; remove its profile."""
        with contextlib.suppress(Exception):
            self.call("Browser.close")
        if self.process.poll() is None:
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                pass
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.process.pid, signal.SIGKILL)  # the group of the browser we started
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(10)
        with contextlib.suppress(Exception):
            self._ws.close()
        self._loop.close()
        self._log.close()
        shutil.rmtree(self._profile, ignore_errors=True)

    def leftovers(self) -> list[int]:
        """Process ids still in the browser's process group (none after :meth:`close`)."""
        found = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            with contextlib.suppress(OSError, IndexError, ValueError):
                fields = stat.read_text().rsplit(") ", 1)[1].split()
                if int(fields[2]) == self.process.pid and fields[0] != "Z":
                    found.append(int(stat.parent.name))
        return found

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
