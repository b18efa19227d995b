"""The replay served live from a loopback-only Meshcat server: :class:`LiveViewer`."""

from __future__ import annotations

import contextlib
import logging
from types import TracebackType
from typing import TYPE_CHECKING, Any

from .scene import ArmScene
from .server import MeshcatServer, connect
from .style import ROOT, ViewerStyle
from .trajectory import Trajectory
from .visuals import VisualGeometry

if TYPE_CHECKING:
    from ..models.base import DynamicsModel

logger = logging.getLogger(__name__)


class LiveViewer:
    """A scene served by a Meshcat server, for a browser to watch live.

    Without ``zmq_url`` it starts a :class:`MeshcatServer` bound to 127.0.0.1 and stops it on
    :meth:`close`; with one it attaches to a running server and leaves it running.

    Args:
        model: The arm.
        zmq_url: Address of a running Meshcat server to attach to.
        reference: Draw the ghost arm.
        style: Colours and camera placement.
        visuals: The arm's visual geometry, if already loaded
            (:func:`~tsmc_pin.viz.visuals.load_visuals`).

    Raises:
        ViewerError: If the server cannot be started or reached.
    """

    def __init__(
        self,
        model: DynamicsModel,
        *,
        zmq_url: str | None = None,
        reference: bool = True,
        style: ViewerStyle | None = None,
        visuals: VisualGeometry | None = None,
    ) -> None:

        self.server = MeshcatServer() if zmq_url is None else None
        try:
            self.viewer = connect(zmq_url or self.server.zmq_url)  # type: ignore[union-attr]
            self.viewer[ROOT].delete()
            self.scene = ArmScene(
                model, self.viewer, reference=reference, style=style, visuals=visuals
            )
        except BaseException:
            self.close()
            raise

    @property
    def url(self) -> str:
        """The web address to open in a browser."""
        return str(self.viewer.url())

    def show(self, trajectory: Trajectory, **kwargs: Any) -> Trajectory:
        """Send the trajectory as an animation (see :meth:`ArmScene.show_trajectory`)."""
        return self.scene.show_trajectory(trajectory, **kwargs)

    def open(self) -> None:
        """Open the viewer in the default web browser."""
        import webbrowser

        webbrowser.open(self.url, new=2)

    def close(self) -> None:
        """Disconnect, and stop the server if this viewer started it."""
        viewer = getattr(self, "viewer", None)
        if viewer is not None:
            with contextlib.suppress(Exception):
                viewer.window.close()
        if self.server is not None:
            self.server.close()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()
