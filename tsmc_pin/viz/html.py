"""One self-contained HTML file of a replay: :func:`export_html`, :func:`export_result_html`."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._text import printable
from ..fileio import atomic_open, check_output_file
from .page import SceneRecorder, scene_html
from .scene import ArmScene
from .server import import_meshcat
from .style import ViewerStyle
from .trajectory import Trajectory
from .visuals import VisualGeometry, as_pinocchio

if TYPE_CHECKING:
    from ..models.base import DynamicsModel
from .._types import FloatArray

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class HtmlExport:
    """What :func:`export_html` wrote.

    Attributes:
        path: The HTML file.
        size: Its size in [bytes].
        frames: Animation frames recorded.
        duration: Display duration of the animation, in [s].
        camera_target: Orbit target, world [m].
        camera_position: Camera position, world [m].
    """

    path: Path
    size: int
    frames: int
    duration: float
    camera_target: FloatArray = field(repr=False)
    camera_position: FloatArray = field(repr=False)


def record_scene(
    model: DynamicsModel,
    trajectory: Trajectory,
    *,
    fps: float = 30.0,
    speed: float = 1.0,
    loop: bool = True,
    style: ViewerStyle | None = None,
    visuals: VisualGeometry | None = None,
) -> tuple[Any, ArmScene, Trajectory]:
    """Record the scene of a trajectory offline.

    Returns:
        The :class:`~tsmc_pin.viz.page.SceneRecorder`, the scene, and the recorded frames.
    """

    meshcat = import_meshcat()
    recorder = SceneRecorder()
    scene = ArmScene(
        model,
        meshcat.Visualizer(window=recorder),
        reference=trajectory.q_ref is not None,
        style=style,
        visuals=visuals,
    )
    frames = scene.show_trajectory(trajectory, fps=fps, speed=speed, loop=loop)
    return recorder, scene, frames


def export_html(
    model: DynamicsModel,
    t: FloatArray,
    q: FloatArray,
    path: str | Path,
    *,
    q_ref: FloatArray | None = None,
    fps: float = 30.0,
    speed: float = 1.0,
    loop: bool = True,
    title: str | None = None,
    style: ViewerStyle | None = None,
    controls: bool = True,
    tool: FloatArray | None = None,
    tool_ref: FloatArray | None = None,
    visuals: VisualGeometry | None = None,
) -> HtmlExport:
    """Write a recorded replay as one self-contained HTML file.

    The file embeds Meshcat's viewer and the scene; it opens from disk in a browser with no
    server and no network, already playing, with the camera on the arm.

    Args:
        model: The arm.
        t: Times in [s], shape ``(N,)``.
        q: Configurations, shape ``(N, nq)``.
        path: The file to write (atomically).
        q_ref: Reference configurations, shape ``(N, nq)``, drawn as a translucent ghost.
        fps: Frames per second of the animation (the display rate), in [1/s].
        speed: Playback speed factor.
        loop: Repeat forever (otherwise play once).
        title: Page title (default: the URDF's file name).
        style: Colours and camera placement.
        controls: Show Meshcat's control panel opened on the animation (play, pause, reset,
            time slider, speed).
        tool: For a task-space reference, the actual path of its frame [m], ``(N, 3)``:
            drawn instead of the end effector's path (with ``tool_ref``).
        tool_ref: The desired path of the frame, ``(N, 3)``.
        visuals: The arm's visual geometry, if already loaded
            (:func:`~tsmc_pin.viz.visuals.load_visuals`): its meshes are not checked again.

    Raises:
        ParameterError: If the arrays have wrong shapes or values.
        OutputError: If the file cannot be written.
    """

    trajectory = Trajectory(t, q, q_ref, tool, tool_ref)
    recorder, scene, frames = record_scene(
        model, trajectory, fps=fps, speed=speed, loop=loop, style=style, visuals=visuals
    )
    name = _model_name(model)
    speed_text = "" if speed == 1 else f", speed x{speed:g}"
    caption = f"{name}: {trajectory.duration:g} s{speed_text}. Solid: actual"
    if trajectory.tool is not None:
        caption += ", translucent: reference; red: actual tool path, blue: desired tool path"
    elif trajectory.q_ref is not None:
        caption += ", translucent: reference; red: actual tip path, blue: desired"
    else:
        caption += "; red: tip path"
    text = scene_html(
        recorder.commands,
        labels=recorder.labels,
        title=title or f"tsmc_pin: {name}",
        caption=caption,
        controls=controls,
    )
    target = Path(path).expanduser()
    # backslashreplace: a name that is not UTF-8 (a file name's lone surrogates) is written
    # escaped rather than failing the export after the run.
    with atomic_open(target, "w", encoding="utf-8", errors="backslashreplace") as stream:
        stream.write(text)
    size = target.stat().st_size
    assert scene.camera is not None
    logger.info("wrote %s (%.0f kB, %d frames)", target, size / 1e3, len(frames.t))
    return HtmlExport(
        target, size, len(frames.t), float(frames.t[-1]), scene.camera[0], scene.camera[1]
    )


def export_result_html(
    result: Any, model: DynamicsModel, path: str | Path, **kwargs: Any
) -> HtmlExport:
    """Write the replay of a simulation :class:`~tsmc_pin.Result` as one HTML file.

    The reference (``result.x_ref``, tangent coordinates) becomes the ghost arm. Keyword
    arguments go to :func:`export_html`.
    """
    trajectory = Trajectory.from_result(result, model)
    return export_trajectory_html(model, trajectory, path, **kwargs)


def export_trajectory_html(
    model: DynamicsModel, trajectory: Trajectory, path: str | Path, **kwargs: Any
) -> HtmlExport:
    """Write the replay of a :class:`Trajectory` (its reference ghost and tool paths) as one
    HTML file; keyword arguments go to :func:`export_html`."""
    return export_html(
        model,
        trajectory.t,
        trajectory.q,
        path,
        q_ref=trajectory.q_ref,
        tool=trajectory.tool,
        tool_ref=trajectory.tool_ref,
        **kwargs,
    )


def _model_name(model: DynamicsModel) -> str:
    urdf = getattr(as_pinocchio(model), "urdf_path", None)
    return printable(Path(urdf).stem) if urdf else type(model).__name__


# Live viewing.


def check_output_path(path: str | Path, suffixes: Sequence[str] = (".html", ".htm")) -> Path:
    """Refuse an HTML output path that cannot be written or lacks an HTML suffix.

    The rules are those of every output (:func:`tsmc_pin.fileio.check_output_file`): a folder, a
    FIFO, a device, a read-only file, a dangling link... are refused.

    Raises:
        OutputError: If ``path`` cannot be written or does not end in ``.html``.
    """

    check_output_file(path, suffixes=suffixes)
    return Path(path).expanduser()
