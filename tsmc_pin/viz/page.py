"""A Meshcat scene recorded offline and written as one self-contained HTML file.

:class:`SceneRecorder` stands in for meshcat's ``ViewerWindow``: a ``meshcat.Visualizer`` built
on it records every command (``set_object``, ``set_transform``, ``set_property``,
``set_animation``, ``delete``) instead of sending it to a server. :func:`scene_html` then
writes the page: Meshcat's viewer script (``main.min.js``, shipped inside the meshcat wheel)
inline, followed by the recorded commands as base64 msgpack strings that the page decodes and
hands to ``viewer.handle_command_bytearray`` synchronously, in the order they were recorded,
each in its own ``try``: a command that throws is reported (the console, a red line in the
page, ``window.tsmcPinScene.failed``) and every later one still runs.

Unlike ``meshcat.Visualizer.static_html`` this needs no server process, keeps the command order
(meshcat's server replays its scene tree parent-first, and its page applies commands through
asynchronous ``fetch`` calls), and packs floats in single precision, which halves the size of a
recorded animation. The page loads nothing from the network: it opens from disk.
"""

from __future__ import annotations

import base64
import html
import json
import logging
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from .server import import_meshcat

logger = logging.getLogger(__name__)


def _viewer_script() -> str:
    """Meshcat's bundled viewer (three.js, msgpack, dat.gui) as JavaScript text."""

    path = Path(import_meshcat().__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
    text = path.read_text(encoding="utf-8")
    # A literal "</script" inside an inline script would end it early.
    return text.replace("</script", "<\\/script")


class SceneRecorder:
    """A stand-in for meshcat's ``ViewerWindow`` that records commands instead of sending them.

    Only the latest command of a kind for a path is kept (the latest transform of a node, the
    latest value of a property, the latest animation), moved to the end of the record so that
    the replayed order respects what depended on what.

    Use it as ``meshcat.Visualizer(window=SceneRecorder())``.
    """

    def __init__(self) -> None:
        self._commands: dict[tuple[str, ...], bytes] = {}
        self.web_url = "file://"  # meshcat.Visualizer.url() reads this
        self.zmq_url = None
        self.server_proc = None

    def send(self, command: Any) -> None:
        """Record one meshcat command (anything with a ``lower()`` that returns its message)."""
        import umsgpack

        data = command.lower()
        kind = str(data["type"])
        path = str(data.get("path", ""))
        if kind == "set_property":
            key: tuple[str, ...] = (kind, path, str(data["property"]))
        elif kind == "set_animation":
            key = (kind,)
        else:
            key = (kind, path)
        if kind == "delete":
            prefix = path.rstrip("/") + "/"
            for old in [k for k in self._commands if len(k) > 1 and k[0] != "delete"]:
                if old[1] == path or old[1].startswith(prefix):
                    del self._commands[old]
        self._commands.pop(key, None)
        self._commands[key] = umsgpack.packb(data, force_float_precision="single")

    @property
    def commands(self) -> list[bytes]:
        """The recorded commands, msgpack-encoded, in replay order."""
        return list(self._commands.values())

    @property
    def labels(self) -> list[str]:
        """What each of :attr:`commands` is (``"set_object /meshcat/..."``), for messages."""
        return [" ".join(key[:3]).strip() for key in self._commands]

    def __len__(self) -> int:
        return len(self._commands)

    # The rest of ViewerWindow's interface, for code that calls it on any window.

    def connect_zmq(self) -> None:  # pragma: no cover - nothing to connect to
        pass

    def open(self) -> SceneRecorder:  # pragma: no cover - nothing to open
        return self

    def wait(self) -> str:  # pragma: no cover - nothing to wait for
        return "ok"

    def get_scene(self) -> str:
        """The scene as a self-contained HTML page (what ``Visualizer.static_html`` returns)."""
        return scene_html(self.commands, labels=self.labels)

    def get_image(self) -> Any:
        """Not available offline: there is no browser to render the scene."""
        raise NotImplementedError("a recorded scene has no browser to capture an image from")


def scene_html(
    commands: Iterable[bytes],
    *,
    labels: Sequence[str] | None = None,
    title: str = "tsmc_pin",
    caption: str | None = None,
    controls: bool = True,
) -> str:
    """A self-contained HTML page that builds a Meshcat scene from recorded commands.

    Args:
        commands: msgpack-encoded meshcat commands, in the order to apply them.
        labels: What each command is, for the report of one that fails
            (:attr:`SceneRecorder.labels`; default ``command N``).
        title: The page title.
        caption: A line of text shown in the top-left corner (the legend), if any.
        controls: Open Meshcat's control panel on its *Animations* folder (play, pause,
            reset, time slider, speed), with the scene tree folded.

    Returns:
        The page, which loads nothing over the network. ``window.viewer`` is the
        ``MeshCat.Viewer``; ``window.tsmcPinScene`` holds ``commands`` (how many there are)
        and ``failed`` (``{index, command, error}`` of each command that threw; the index
        is null for the control panel).
    """
    commands = list(commands)
    encoded = ",\n".join(f'"{base64.b64encode(data).decode("ascii")}"' for data in commands)
    names = list(labels) if labels is not None else []
    if len(names) != len(commands):
        names = [f"command {i}" for i in range(len(commands))]
    # Labels hold names from the description: JSON with every "<" escaped stays data.
    labels_js = json.dumps(names).replace("<", "\\u003c")
    caption_html = f'<div id="tsmc-pin-caption">{html.escape(caption)}</div>' if caption else ""
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="generator" content="tsmc_pin">
<title>{html.escape(title)}</title>
<style>
body {{ margin: 0; overflow: hidden; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#tsmc-pin-caption {{ position: absolute; left: 8px; top: 8px; padding: 4px 8px;
  font: 13px/1.4 sans-serif; color: #222; background: rgba(255, 255, 255, 0.75);
  border-radius: 4px; pointer-events: none; }}
#tsmc-pin-failed {{ position: absolute; left: 8px; bottom: 8px; padding: 4px 8px;
  font: 13px/1.4 sans-serif; color: #a00; background: rgba(255, 255, 255, 0.8);
  border-radius: 4px; pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{caption_html}
<script>
{_viewer_script()}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
window.viewer = viewer;
(function () {{
  var commands = [
{encoded}
  ];
  function decode(text) {{
    var bytes = atob(text);
    var array = new Uint8Array(bytes.length);
    for (var i = 0; i < bytes.length; i++) {{ array[i] = bytes.charCodeAt(i); }}
    return array;
  }}
  var labels = {labels_js};
  var failed = [];
  function report(index, what, error) {{
    failed.push({{index: index, command: what, error: String(error)}});
    console.error("tsmc_pin: " + what + " failed: " + error);
  }}
  // Each command alone: one that throws (a mesh meshcat cannot parse, a property it cannot
  // set) must not stop the poses, the ghost, the paths, the camera and the animation.
  for (var i = 0; i < commands.length; i++) {{
    try {{
      viewer.handle_command_bytearray(decode(commands[i]));
    }} catch (error) {{
      report(i, labels[i] || ("command " + i), error);
    }}
  }}
  if ({"true" if controls else "false"}) {{
    try {{
      viewer.gui.open();
      var folders = viewer.gui.__folders;
      if (folders.Scene) {{ folders.Scene.close(); }}
    }} catch (error) {{
      report(null, "the control panel", error);
    }}
  }}
  if (failed.length) {{
    var note = document.createElement("div");
    note.id = "tsmc-pin-failed";
    note.textContent = failed.length + " of " + commands.length +
      " scene commands failed (see the console); the rest is drawn.";
    document.body.appendChild(note);
  }}
  window.tsmcPinScene = {{ commands: commands.length, failed: failed }};
}})();
</script>
</body>
</html>
"""
