"""The live viewer answers only requests that name it by a loopback host and its own port.

A web page can reach a server bound to 127.0.0.1 through DNS rebinding: ``evil.example``
resolves to 127.0.0.1, the page is then same-origin with the server and its requests carry
``Host: evil.example:PORT``. Raw HTTP requests and websocket upgrades against a real server
(``MeshcatServer``, a child process) check that such requests get ``421`` and no scene data,
while the loopback names work.
"""

from __future__ import annotations

import base64
import os
import socket
import sys
import time
from collections.abc import Iterator

import pytest

from tsmc_pin.viz.server import MeshcatServer, connect, import_meshcat, is_loopback_host

SECRET = "scene_object_that_must_not_leak"

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX server process")


@pytest.fixture(scope="module")
def server() -> Iterator[tuple[MeshcatServer, int]]:
    g = import_meshcat().geometry

    with MeshcatServer() as running:
        viewer = connect(running.zmq_url)
        viewer[SECRET].set_object(g.Box([0.1, 0.1, 0.1]))  # the scene a page must not read
        viewer.window.close()
        port = int(running.web_url.rsplit(":", 1)[1].split("/")[0])
        yield running, port


def _request(port: int, head: str, *, wait: float = 1.0) -> bytes:
    """Send raw request bytes to the viewer's port; return what comes back within ``wait``."""
    with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
        sock.sendall(head.encode("latin-1"))
        sock.settimeout(0.2)
        received = b""
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            try:
                chunk = sock.recv(65536)
            except TimeoutError:
                continue
            if not chunk:
                break
            received += chunk
    return received


def _get(port: int, path: str, host: str | None, version: str = "1.1") -> bytes:
    lines = [f"GET {path} HTTP/{version}"]
    if host is not None:
        lines.append(f"Host: {host}")
    lines += ["Connection: close", "", ""]
    return _request(port, "\r\n".join(lines))


def _upgrade(port: int, host: str, origin: str | None) -> bytes:
    key = base64.b64encode(os.urandom(16)).decode()
    lines = [
        "GET / HTTP/1.1",
        f"Host: {host}",
        "Upgrade: websocket",
        "Connection: Upgrade",
        f"Sec-WebSocket-Key: {key}",
        "Sec-WebSocket-Version: 13",
    ]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    return _request(port, "\r\n".join([*lines, "", ""]), wait=1.5)


def _status(response: bytes) -> int:
    return int(response.split(b" ", 2)[1])


GOOD_HOSTS = ["127.0.0.1:{port}", "localhost:{port}", "LOCALHOST:{port}", "[::1]:{port}"]
BAD_HOSTS = [
    "evil.example:{port}",  # DNS rebinding
    "evil.example",
    "127.0.0.1",  # no port
    "localhost",
    "127.0.0.1:1",  # another port
    "127.0.0.1:{port}.evil.example",
    "localhost.evil.example:{port}",
    "127.0.0.2:{port}",  # loopback, but not this server's name
    "0.0.0.0:{port}",
    "[::ffff:127.0.0.1]:{port}",
    "127.0.0.1:{port}@evil.example",
    "",
]


@pytest.mark.parametrize("host", GOOD_HOSTS)
def test_loopback_hosts_get_the_viewer(server: tuple[MeshcatServer, int], host: str) -> None:
    _, port = server
    response = _get(port, "/static/", host.format(port=port))
    assert _status(response) == 200
    assert b"meshcat" in response.lower()


@pytest.mark.parametrize("path", ["/static/", "/static/main.min.js", "/", "/nothing"])
@pytest.mark.parametrize("host", BAD_HOSTS)
def test_other_hosts_are_refused(server: tuple[MeshcatServer, int], host: str, path: str) -> None:
    _, port = server
    response = _get(port, path, host.format(port=port))
    assert _status(response) in (400, 421)  # tornado itself refuses a malformed Host (400)
    assert b"meshcat" not in response.lower() and SECRET.encode() not in response
    assert len(response) < 1000


def test_a_request_without_host_is_refused(server: tuple[MeshcatServer, int]) -> None:
    _, port = server
    response = _get(port, "/static/", None, version="1.0")
    assert _status(response) == 421


def test_two_host_headers_are_refused(server: tuple[MeshcatServer, int]) -> None:
    _, port = server
    head = (
        f"GET /static/ HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nHost: evil.example:{port}\r\n"
        "Connection: close\r\n\r\n"
    )
    response = _request(port, head)
    assert _status(response) in (400, 421)
    assert b"meshcat" not in response.lower()


def test_the_scene_websocket_opens_for_the_viewer_page(server: tuple[MeshcatServer, int]) -> None:
    _, port = server
    host = f"127.0.0.1:{port}"
    response = _upgrade(port, host, origin=f"http://{host}")
    assert _status(response) == 101
    assert SECRET.encode() in response  # the scene is sent on open: the test can see a leak


@pytest.mark.parametrize("host", ["evil.example:{port}", "127.0.0.1", "localhost:1"])
def test_a_rebound_websocket_gets_no_scene(server: tuple[MeshcatServer, int], host: str) -> None:
    _, port = server
    name = host.format(port=port)
    response = _upgrade(port, name, origin=f"http://{name}")  # same-origin, as after rebinding
    assert _status(response) == 421
    assert SECRET.encode() not in response


def test_a_cross_origin_websocket_gets_no_scene(server: tuple[MeshcatServer, int]) -> None:
    _, port = server
    response = _upgrade(port, f"127.0.0.1:{port}", origin="http://evil.example")
    assert _status(response) == 403
    assert SECRET.encode() not in response


def test_a_rebound_page_gets_421(server: tuple[MeshcatServer, int]) -> None:
    _, port = server
    response = _get(port, "/static/", f"evil.example:{port}")
    assert response.startswith(b"HTTP/1.1 421 Misdirected Request")


def test_the_server_keeps_serving_after_refusals(server: tuple[MeshcatServer, int]) -> None:
    running, port = server
    for _ in range(3):
        assert _status(_get(port, "/static/", f"evil.example:{port}")) == 421
    assert running.running
    assert _status(_get(port, "/static/", f"localhost:{port}")) == 200


def test_is_loopback_host() -> None:
    assert is_loopback_host("127.0.0.1:7000", 7000)
    assert is_loopback_host(" Localhost:7000 ", 7000)
    assert is_loopback_host("[::1]:7000", 7000)
    assert not is_loopback_host("127.0.0.1:7000", 7001)
    assert not is_loopback_host("127.0.0.1:7000", None)  # not listening yet
    assert not is_loopback_host(None, 7000)
    assert not is_loopback_host("example.com:7000", 7000)
