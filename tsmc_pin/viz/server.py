"""A Meshcat server bound to the loopback interface only, run as a child process.

meshcat's own server (``meshcat.servers.zmqserver``, which ``meshcat.Visualizer()`` starts)
binds its ZeroMQ socket to 127.0.0.1 but its web server to *every* interface: tornado's
``Application.listen(port)`` is called without an address. Anyone on the network could then
watch the scene. This module runs the same bridge with the web server bound to 127.0.0.1 too.

Binding to loopback does not stop a web page from reading the scene through DNS rebinding
(``evil.example`` resolving to 127.0.0.1 makes the page same-origin with the server, so the
browser's own cross-origin rule and tornado's Origin check both pass). So every HTTP request
and websocket upgrade must also name the server by a loopback host and its own port
(``Host: 127.0.0.1:PORT``, ``localhost:PORT`` or ``[::1]:PORT``, see :func:`is_loopback_host`);
anything else is answered ``421 Misdirected Request`` with no scene data.

Run as ``python -m tsmc_pin.viz.server`` it prints ``zmq_url=...`` and ``web_url=...`` and
serves until SIGINT or SIGTERM, or until the process that started it is gone (so that a killed
parent leaves no server behind). :class:`MeshcatServer` starts and stops it.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from types import TracebackType
from typing import Any

from ..errors import ViewerError

logger = logging.getLogger(__name__)

#: The only address the server listens on.
LOOPBACK = "127.0.0.1"
#: Host names a request may give the web server (with its port): no DNS name but localhost.
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")

#: Seconds to wait for the server to print its URLs, and for it to stop.
START_TIMEOUT = 30.0
STOP_TIMEOUT = 5.0


class MeshcatServer:
    """A loopback-only Meshcat server in a child process.

    Use it as a context manager, or call :meth:`close` (idempotent); both stop the process and
    wait for it. The process also exits by itself when this Python process dies.

    Attributes:
        zmq_url: Where Python clients send commands (``tcp://127.0.0.1:PORT``).
        web_url: Where a browser opens the viewer (``http://127.0.0.1:PORT/static/``).
        pid: The server's process id.
    """

    def __init__(self, *, zmq_url: str | None = None, timeout: float = START_TIMEOUT) -> None:
        """Start the server.

        Args:
            zmq_url: ZeroMQ address to bind (default: the first free ``tcp://127.0.0.1`` port
                from 6000). Must be on 127.0.0.1.
            timeout: Seconds to wait for the server to come up, in [s].

        Raises:
            ViewerError: If the address is not on loopback or the server does not start.
        """
        if zmq_url is not None and not _is_loopback_url(zmq_url):
            raise ViewerError(
                f"the Meshcat server binds to {LOOPBACK} only, not {zmq_url!r}",
                hint=f"use tcp://{LOOPBACK}:PORT",
            )
        import tempfile

        args = [sys.executable, "-u", "-m", __name__, "--parent-pid", str(os.getpid())]
        if zmq_url is not None:
            args += ["--zmq-url", zmq_url]
        self._stderr = tempfile.TemporaryFile()  # the server's messages, for errors
        self._process: subprocess.Popen[bytes] | None = subprocess.Popen(
            args,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            start_new_session=True,  # Ctrl-C in a terminal reaches us, and we stop it
        )
        self.pid = self._process.pid
        try:
            self.zmq_url, self.web_url = self._read_urls(timeout)
        except BaseException:
            self.close()
            raise
        logger.info("Meshcat server %d: %s (zmq %s)", self.pid, self.web_url, self.zmq_url)

    def _read_urls(self, timeout: float) -> tuple[str, str]:
        import selectors

        assert self._process is not None and self._process.stdout is not None
        urls: dict[str, str] = {}
        pending = b""
        fd = self._process.stdout.fileno()
        deadline = time.monotonic() + timeout
        with selectors.DefaultSelector() as selector:
            selector.register(fd, selectors.EVENT_READ)
            while len(urls) < 2:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not selector.select(remaining):
                    raise ViewerError(
                        f"the Meshcat server did not start within {timeout:g} s" + self._messages()
                    )
                chunk = os.read(fd, 4096)  # unbuffered: select() sees what is left
                if not chunk:
                    self._process.wait(STOP_TIMEOUT)
                    raise ViewerError(
                        f"the Meshcat server exited with status {self._process.returncode}"
                        + self._messages()
                    )
                pending += chunk
                *lines, pending = pending.split(b"\n")
                for line in lines:
                    key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                    if key in ("zmq_url", "web_url"):
                        urls[key] = value
        return urls["zmq_url"], urls["web_url"]

    def _messages(self, lines: int = 5) -> str:
        self._stderr.seek(0)
        text = self._stderr.read().decode("utf-8", "replace").strip().splitlines()
        return (": " + " | ".join(text[-lines:])) if text else ""

    @property
    def running(self) -> bool:
        """Whether the server process is alive."""
        return self._process is not None and self._process.poll() is None

    def close(self) -> None:
        """Stop the server (SIGTERM, then SIGKILL after :data:`STOP_TIMEOUT`) and reap it."""
        process, self._process = self._process, None
        if process is None:
            return
        if process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                process.terminate()
            try:
                process.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                logger.warning("Meshcat server %d ignored SIGTERM; killing it", process.pid)
                process.kill()
                process.wait()
        if process.stdout is not None:
            process.stdout.close()
        self._stderr.close()
        logger.info("Meshcat server %d stopped", process.pid)

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - safety net; close() is the API
        with contextlib.suppress(Exception):
            self.close()


def import_meshcat() -> Any:
    """Import meshcat, silencing its import-time DeprecationWarning (``zmq.eventloop.ioloop``).

    meshcat 0.3.2 imports a module that pyzmq >= 17 deprecates; the warning is about meshcat's
    code, not the caller's.
    """
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message="zmq.eventloop.ioloop is deprecated", category=DeprecationWarning
        )
        import meshcat
        import meshcat.visualizer
    return meshcat


def is_loopback_host(host: str | None, port: int | None) -> bool:
    """Whether an HTTP ``Host`` header names this server: a loopback name and its port.

    Args:
        host: The ``Host`` header as received (None when missing).
        port: The port the server listens on (None before it listens: nothing is accepted).
    """
    if host is None or port is None:
        return False
    return host.strip().lower() in {f"{name}:{port}" for name in LOOPBACK_HOSTS}


def _is_loopback_url(url: str) -> bool:
    return url.startswith((f"tcp://{LOOPBACK}:", "tcp://localhost:", "ipc://"))


def connect(zmq_url: str, *, timeout: float = 10.0) -> Any:
    """A ``meshcat.Visualizer`` connected to the server at ``zmq_url``.

    Unlike ``meshcat.Visualizer(zmq_url)`` it does not print, and it fails after ``timeout``
    instead of hanging when nothing answers there.

    Args:
        zmq_url: The server's ZeroMQ address.
        timeout: Seconds to wait for each reply, in [s].

    Raises:
        ViewerError: If no Meshcat server answers at ``zmq_url``.
    """
    import zmq

    meshcat = import_meshcat()
    from meshcat.visualizer import ViewerWindow

    class _Window(ViewerWindow):
        def __init__(self) -> None:
            self.server_proc = None
            self.zmq_url = zmq_url
            self.connect_zmq()
            self.web_url = self._request("url")
            self.connect_zmq()  # meshcat does this too: see ViewerWindow.__init__

        def connect_zmq(self) -> None:
            old = getattr(self, "zmq_socket", None)
            if old is not None:
                old.close(linger=0)
            self.zmq_socket = self.context.socket(zmq.REQ)
            self.zmq_socket.setsockopt(zmq.LINGER, 0)
            self.zmq_socket.setsockopt(zmq.RCVTIMEO, int(timeout * 1000))
            self.zmq_socket.setsockopt(zmq.SNDTIMEO, int(timeout * 1000))
            self.zmq_socket.connect(self.zmq_url)

        def _request(self, what: str) -> str:
            try:
                self.zmq_socket.send(what.encode("utf-8"))
                return str(self.zmq_socket.recv().decode("utf-8"))
            except zmq.Again:
                self.zmq_socket.close(linger=0)
                raise ViewerError(
                    f"no Meshcat server answered at {zmq_url} within {timeout:g} s",
                    hint="start one with 'meshcat-server' or leave out --zmq-url",
                ) from None

        def send(self, command: Any) -> None:
            try:
                super().send(command)
            except zmq.Again:
                raise ViewerError(f"the Meshcat server at {zmq_url} stopped answering") from None

        def close(self) -> None:
            self.zmq_socket.close(linger=0)

    return meshcat.Visualizer(window=_Window())


def _serve(zmq_url: str | None, parent_pid: int | None) -> None:
    import tornado.ioloop
    import tornado.web
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class Misdirected(tornado.web.RequestHandler):
        """Any request that does not name the server by a loopback host and its port."""

        def prepare(self) -> None:
            print(f"refused a request for Host {self.request.host!r}", file=sys.stderr)
            self.set_status(421)
            self.set_header("Content-Type", "text/plain; charset=utf-8")
            self.finish("421 Misdirected Request: this viewer answers to 127.0.0.1 only\n")

    class LoopbackBridge(ZMQWebSocketBridge):
        def make_app(self) -> Any:
            app = super().make_app()
            listen, find_handler = app.listen, app.find_handler
            listening: dict[str, int] = {}

            def listen_on_loopback(port: int, **kwargs: Any) -> Any:
                kwargs["address"] = LOOPBACK
                server = listen(port, **kwargs)
                listening["port"] = port  # only once bound: the port the Host must name
                return server

            def find_loopback_handler(request: Any, **kwargs: Any) -> Any:
                # Before routing, so no handler (static files, the scene's websocket) runs.
                if not is_loopback_host(request.headers.get("Host"), listening.get("port")):
                    return app.get_handler_delegate(request, Misdirected)
                return find_handler(request, **kwargs)

            app.listen = listen_on_loopback
            app.find_handler = find_loopback_handler
            return app

    with contextlib.redirect_stdout(sys.stderr):  # the bridge prints; stdout carries the URLs
        bridge = LoopbackBridge(zmq_url=zmq_url, host=LOOPBACK)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    loop = tornado.ioloop.IOLoop.current()

    for signum in (signal.SIGTERM, signal.SIGINT):
        loop.asyncio_loop.add_signal_handler(signum, loop.stop)  # type: ignore[attr-defined]
    if parent_pid is not None:

        def watch_parent() -> None:
            if os.getppid() != parent_pid:
                loop.stop()

        tornado.ioloop.PeriodicCallback(watch_parent, 500).start()
    with contextlib.redirect_stdout(sys.stderr):
        loop.start()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m tsmc_pin.viz.server``."""
    parser = argparse.ArgumentParser(
        prog="python -m tsmc_pin.viz.server",
        description=f"A Meshcat server listening on {LOOPBACK} only.",
    )
    parser.add_argument("--zmq-url", default=None, help=f"ZeroMQ address on {LOOPBACK}")
    parser.add_argument(
        "--parent-pid",
        type=int,
        default=None,
        help="exit when this process is no longer the parent",
    )
    args = parser.parse_args(argv)
    if args.zmq_url is not None and not _is_loopback_url(args.zmq_url):
        parser.error(f"--zmq-url must be on {LOOPBACK}")
    _serve(args.zmq_url, args.parent_pid)
    return 0


if __name__ == "__main__":
    sys.exit(main())
