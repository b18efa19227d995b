"""Meshcat views of an arm: live in the browser, recorded replay, and a self-contained HTML file.

The arm is drawn by Pinocchio's :class:`pinocchio.visualize.MeshcatVisualizer` from the visual
geometry of its description (:mod:`.visuals`: meshes checked by
:mod:`tsmc_pin.descriptions`, or the description's simple shapes). Locked joints are removed
from the geometry exactly as from the dynamics (:func:`pinocchio.buildReducedModel`), and
continuous joints are interpolated on their Lie group. A second, translucent copy of the arm
(the *ghost*) follows the reference, and two lines trace the end-effector path, actual and
desired.

A trajectory (:mod:`.trajectory`: times ``t`` in [s] and configurations ``q``, optionally a
reference ``q_ref``) is resampled at the display rate (30 frames per second by default) and
recorded as a Meshcat animation (:mod:`.scene`): each moving geometry gets a position and
quaternion track, and the page shows a time slider with play, pause and reset controls (open
the panel at the top right, *Animations*).

The camera orbits the centre of the space the arm sweeps, looking at the plane of its motion
from a distance at which the swept volume fills the view. Meshcat 0.3.2 has no command to move
the orbit target, so the scene (the arm under ``/meshcat``, the ``/Grid`` and the ``/Axes``) is
shifted instead, which looks the same.

Entry points: :func:`export_html` and :func:`export_result_html` write a file (:mod:`.html`,
with the recorder and page of :mod:`.page`); :class:`LiveViewer` (:mod:`.live`) serves the
scene from a loopback-only Meshcat server (:mod:`.server`); :class:`ArmScene` draws into any
``meshcat.Visualizer``.
"""

from .html import (
    HtmlExport,
    check_output_path,
    export_html,
    export_result_html,
    export_trajectory_html,
    record_scene,
)
from .live import LiveViewer
from .scene import ArmScene, camera_pose, set_camera
from .server import LOOPBACK, MeshcatServer, ViewerError
from .style import CAMERA_FOV_DEG, ROOT, ViewerStyle
from .trajectory import Trajectory, check_replay, frame_count
from .visuals import (
    VisualGeometry,
    check_visuals,
    load_visuals,
    moving_visual_count,
    visual_model,
)

__all__ = [
    "CAMERA_FOV_DEG",
    "LOOPBACK",
    "ROOT",
    "ArmScene",
    "HtmlExport",
    "LiveViewer",
    "MeshcatServer",
    "Trajectory",
    "ViewerError",
    "ViewerStyle",
    "VisualGeometry",
    "camera_pose",
    "check_output_path",
    "check_replay",
    "check_visuals",
    "export_html",
    "export_result_html",
    "export_trajectory_html",
    "frame_count",
    "load_visuals",
    "moving_visual_count",
    "record_scene",
    "set_camera",
    "visual_model",
]
