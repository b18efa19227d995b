"""Meshcat views of an arm: live in the browser, recorded replay, and a self-contained HTML file.

The arm is drawn by Pinocchio's :class:`pinocchio.visualize.MeshcatVisualizer` from the visual
geometry of its URDF (meshes found through the model's package folders, or the URDF's simple
shapes: boxes, cylinders, spheres). Locked joints are removed from the geometry exactly as from
the dynamics (:func:`pinocchio.buildReducedModel`), and continuous joints are interpolated on
their Lie group. A second, translucent copy of the arm (the *ghost*) follows the reference, and
two lines trace the end-effector path, actual and desired.

A trajectory (times ``t`` in [s] and configurations ``q``, optionally a reference ``q_ref``) is
resampled at the display rate (30 frames per second by default) and recorded as a Meshcat
animation: each moving geometry gets a position and quaternion track, and the page shows a time
slider with play, pause and reset controls (open the panel at the top right, *Animations*).

The camera orbits the centre of the space the arm sweeps, looking at the plane of its motion
from a distance at which the swept volume fills the view. Meshcat 0.3.2 has no command to move
the orbit target, so the scene (the arm under ``/meshcat``, the ``/Grid`` and the ``/Axes``) is
shifted instead, which looks the same.

Entry points: :func:`export_html` and :func:`export_result_html` write a file;
:class:`LiveViewer` serves the scene from a loopback-only Meshcat server; :class:`ArmScene`
draws into any ``meshcat.Visualizer``.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .errors import ModelError, ParameterError, UrdfError
from .viz_server import LOOPBACK, MeshcatServer, ViewerError, import_meshcat

if TYPE_CHECKING:
    import pinocchio as pin

    from .descriptions.mesh_files import MeshLimits
    from .descriptions.visuals import VisualFiles
    from .models.base import DynamicsModel
    from .models.pinocchio_model import PinocchioModel

logger = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "LOOPBACK",
    "ArmScene",
    "HtmlExport",
    "LiveViewer",
    "MeshcatServer",
    "Trajectory",
    "ViewerError",
    "ViewerStyle",
    "check_visuals",
    "export_html",
    "export_result_html",
    "visual_model",
]

#: Root of everything the toolkit draws, under meshcat's ``/meshcat``.
ROOT = "tsmc_pin"

#: Vertical field of view of Meshcat's default camera, in [deg].
CAMERA_FOV_DEG = 75.0


@dataclass(frozen=True)
class ViewerStyle:
    """How the scene looks.

    Attributes:
        ghost_rgba: Colour and opacity of the reference arm, each in [0, 1].
        actual_path_color: Colour of the actual end-effector path, ``0xRRGGBB``.
        desired_path_color: Colour of the desired end-effector path, ``0xRRGGBB``.
        background: ``(top, bottom)`` RGB colours of the background gradient, in [0, 1].
        fill: Fraction of the smaller side of the view the swept volume spans, in (0, 1].
        elevation_deg: Camera elevation above the plane of motion, in [deg].
        azimuth_deg: Camera rotation about the vertical, off the plane's normal, in [deg].
    """

    ghost_rgba: tuple[float, float, float, float] = (0.2, 0.75, 1.0, 0.35)
    actual_path_color: int = 0xD62728
    desired_path_color: int = 0x1F77B4
    background: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.98, 0.98, 0.98),
        (0.78, 0.80, 0.84),
    )
    fill: float = 0.85
    elevation_deg: float = 20.0
    azimuth_deg: float = 25.0

    def __post_init__(self) -> None:
        rgba = np.asarray(self.ghost_rgba, dtype=float)
        if rgba.shape != (4,) or not np.all((rgba >= 0) & (rgba <= 1)):
            raise ParameterError("ghost_rgba", self.ghost_rgba, "4 numbers in [0, 1]")
        for name in ("actual_path_color", "desired_path_color"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 0 <= value <= 0xFFFFFF:
                raise ParameterError(name, value, "an integer 0xRRGGBB")
        colours = np.asarray(self.background, dtype=float)
        if colours.shape != (2, 3) or not np.all((colours >= 0) & (colours <= 1)):
            raise ParameterError("background", self.background, "two RGB triples in [0, 1]")
        if not 0 < self.fill <= 1:
            raise ParameterError("fill", self.fill, "in (0, 1]")
        if not -89 <= self.elevation_deg <= 89:
            raise ParameterError("elevation_deg", self.elevation_deg, "in [-89, 89]")
        if not math.isfinite(self.azimuth_deg):
            raise ParameterError("azimuth_deg", self.azimuth_deg, "a finite angle")


@dataclass(frozen=True)
class Trajectory:
    """A recorded motion: configurations over time, and optionally the reference.

    Attributes:
        t: Sample times in [s], strictly increasing, shape ``(N,)``.
        q: Configurations, shape ``(N, nq)`` (continuous joints as ``(cos, sin)``).
        q_ref: Reference configurations, shape ``(N, nq)``, or None.
    """

    t: FloatArray
    q: FloatArray
    q_ref: FloatArray | None = None

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=np.float64)
        q = np.array(self.q, dtype=np.float64)
        if t.ndim != 1 or t.size == 0:
            raise ParameterError("t", self.t, "a non-empty 1-D array of times [s]")
        if q.ndim != 2 or q.shape[0] != t.size:
            raise ParameterError("q", q.shape, f"an array of shape ({t.size}, nq)")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ParameterError("t", self.t, "finite, strictly increasing times [s]")
        if not np.all(np.isfinite(q)):
            row = int(np.flatnonzero(~np.all(np.isfinite(q), axis=1))[0])
            raise ParameterError(
                "q", q[row], f"finite configurations (row {row}, t = {t[row]:g} s)"
            )
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        if self.q_ref is not None:
            q_ref = np.array(self.q_ref, dtype=np.float64)
            if q_ref.shape != q.shape:
                raise ParameterError("q_ref", q_ref.shape, f"the shape of q, {q.shape}")
            if not np.all(np.isfinite(q_ref)):
                raise ParameterError("q_ref", "non-finite values", "finite configurations")
            object.__setattr__(self, "q_ref", q_ref)

    @classmethod
    def from_result(cls, result: Any, model: DynamicsModel | None = None) -> Trajectory:
        """The trajectory of a simulation result.

        Args:
            result: A :class:`tsmc_pin.Result` (anything with ``t``, ``q`` and, optionally,
                the reference as ``q_ref``, shape ``(N, nq)``, or as ``x_ref`` in tangent
                coordinates, shape ``(N, nv)``).
            model: The model that turns ``x_ref`` into configurations (needed only when the
                result has ``x_ref`` and no ``q_ref``).
        """
        q_ref = getattr(result, "q_ref", None)
        x_ref = getattr(result, "x_ref", None)
        if q_ref is None and x_ref is not None:
            if model is None:
                raise ParameterError(
                    "model", None, "the model of the result, to place the reference"
                )
            q_ref = np.array([model.configuration(x) for x in np.asarray(x_ref, dtype=float)])
        return cls(np.asarray(result.t), np.asarray(result.q), q_ref)

    @property
    def duration(self) -> float:
        """Time spanned, in [s]."""
        return float(self.t[-1] - self.t[0])

    def resample(self, model: pin.Model, fps: float, speed: float = 1.0) -> Trajectory:
        """The trajectory at ``fps`` frames per second of display time.

        Display time runs ``speed`` times faster than the recorded time. Configurations are
        interpolated on the model's Lie group (:func:`pinocchio.interpolate`), so continuous
        joints take the short way round. The first and last samples are kept.

        Args:
            model: The Pinocchio model the configurations belong to.
            fps: Frames per display second, in [1/s].
            speed: Playback speed factor (2 plays twice as fast).

        Returns:
            A trajectory whose ``t`` is the *display* time from 0, in [s].
        """
        import pinocchio as pin

        _check_rate(fps, speed)
        if self.q.shape[1] != model.nq:
            raise ModelError(f"q has {self.q.shape[1]} columns, the model has nq = {model.nq}")
        display = self.duration / speed
        count = math.floor(display * fps + 1e-9) + 1
        times = np.arange(count) / fps
        if display - times[-1] > 1e-9:
            times = np.append(times, display)
        source = self.t[0] + times * speed
        index = np.clip(np.searchsorted(self.t, source, side="right") - 1, 0, self.t.size - 1)
        upper = np.minimum(index + 1, self.t.size - 1)
        span = self.t[upper] - self.t[index]
        alpha = np.where(span > 0, (source - self.t[index]) / np.where(span > 0, span, 1), 0.0)
        alpha = np.clip(alpha, 0.0, 1.0)

        def at(q: FloatArray) -> FloatArray:
            return np.array(
                [pin.interpolate(model, q[i], q[j], a) for i, j, a in zip(index, upper, alpha)]
            )

        return Trajectory(times, at(self.q), None if self.q_ref is None else at(self.q_ref))


def _check_rate(fps: float, speed: float) -> None:
    if not (math.isfinite(fps) and 1 <= fps <= 240):
        raise ParameterError("fps", fps, "in [1, 240] frames per second")
    if not (math.isfinite(speed) and 1e-3 <= speed <= 1e3):
        raise ParameterError("speed", speed, "in [0.001, 1000]")


def frame_count(duration: float, fps: float, speed: float = 1.0) -> int:
    """Most frames :meth:`Trajectory.resample` makes of ``duration`` seconds.

    Raises:
        ParameterError: If ``fps``, ``speed`` or ``duration`` is out of range.
    """
    _check_rate(fps, speed)
    if not (math.isfinite(duration) and duration >= 0):
        raise ParameterError("duration", duration, "a finite time >= 0 [s]")
    return math.floor(duration / speed * fps + 1e-9) + 2


def check_replay(
    model: DynamicsModel, duration: float, *, fps: float = 30.0, speed: float = 1.0
) -> Any:
    """Refuse a replay too large for the limits of :mod:`tsmc_pin.bounds`, before a run.

    :meth:`ArmScene.show_trajectory` checks every replay; the command line calls this first,
    so that ``view --fps 240 --speed 0.001`` or ``simulate --duration 5000 --html`` is refused
    before anything is simulated.

    Returns:
        The :class:`~tsmc_pin.bounds.Estimate`.

    Raises:
        ParameterError: If ``fps``, ``speed`` or ``duration`` is out of range.
        ResourceLimitError: If the replay needs more memory or time than the limits allow.
    """
    from . import bounds

    frames = frame_count(duration, fps, speed)
    _, geometry = visual_model(model)
    moving = sum(1 for obj in geometry.geometryObjects if obj.parentJoint != 0)
    return bounds.check(bounds.replay(frames, 2 * moving))  # the arm and its ghost


def _as_pinocchio(model: DynamicsModel) -> PinocchioModel:
    """The Pinocchio model to draw ``model`` with (the paper arm's URDF for a PaperModel)."""
    from .models.paper_model import PaperModel
    from .models.pinocchio_model import PinocchioModel

    if isinstance(model, PinocchioModel):
        return model
    if isinstance(model, PaperModel):
        from .descriptions.resources import PAPER_URDF

        return PinocchioModel.from_urdf(PAPER_URDF)
    raise ModelError(
        f"cannot draw a {type(model).__name__}: the viewer needs a PinocchioModel with a URDF"
    )


def check_visuals(model: DynamicsModel, limits: MeshLimits | None = None) -> VisualFiles:
    """Check the visual meshes of ``model``'s URDF as the viewer will, without drawing.

    What the viewer refuses is refused here, before any other work: a command that will
    write a page calls it first. Missing meshes and the files meshes name that are dropped
    are logged as warnings (:func:`tsmc_pin.descriptions.visuals.visual_files`).

    Raises:
        ModelError: If the model has no URDF to read the geometry from.
        UrdfError: If the URDF is refused.
        MeshError: If a visual mesh is broken or the meshes exceed ``limits``.
    """
    from .descriptions.visuals import visual_files

    pmodel, urdf_path, root = _urdf_of(model)
    return visual_files(urdf_path, root, pmodel.package_dirs, limits)


def _urdf_of(model: DynamicsModel) -> tuple[PinocchioModel, Path, Any]:
    """The Pinocchio model to draw ``model`` with, its URDF and the checked ``<robot>``."""
    from .descriptions import check_urdf_tree, parse_urdf_xml, read_urdf_text

    pmodel = _as_pinocchio(model)
    if pmodel.urdf_path is None:
        raise ModelError(
            "the model was not loaded from a URDF: there is no geometry to draw",
            hint="load it with PinocchioModel.from_urdf",
        )
    urdf_path, text = read_urdf_text(pmodel.urdf_path)
    root = parse_urdf_xml(urdf_path, text)
    check_urdf_tree(urdf_path, root, frozenset(pmodel.locked_joints))
    return pmodel, urdf_path, root


def visual_model(
    model: DynamicsModel, limits: MeshLimits | None = None
) -> tuple[pin.Model, pin.GeometryModel]:
    """The kinematic model and visual geometry to draw ``model`` with.

    The visual meshes are checked (:func:`check_visuals`), and Pinocchio is handed a URDF
    that names only their checked copies, by absolute path, with a placeholder box for
    each mesh that cannot be drawn (:func:`tsmc_pin.descriptions.visuals.viewer_urdf`): neither its
    lookup nor meshcat's reads any other file. Locked joints are removed from both with
    :func:`pinocchio.buildReducedModel`, at the positions they were locked at.

    Raises:
        ModelError: If the model has no URDF to read the geometry from.
        UrdfError: If the URDF is refused, or Pinocchio cannot load the geometry.
        MeshError: If a visual mesh is broken or the meshes exceed ``limits``.
    """
    import pinocchio as pin

    from .descriptions.visuals import viewer_urdf, visual_files

    pmodel, urdf_path, root = _urdf_of(model)
    visuals = visual_files(urdf_path, root, pmodel.package_dirs, limits)
    text = viewer_urdf(root, visuals)
    try:
        full = pin.buildModelFromXML(text)
        geometry = pin.buildGeomFromUrdfString(full, text, pin.GeometryType.VISUAL, None, [])
    except (RuntimeError, ValueError, OSError) as err:
        _name_the_mesh_assimp_refuses(urdf_path, visuals)
        reason = " ".join(str(err).split()) or type(err).__name__
        raise UrdfError(urdf_path, f"cannot load the visual geometry: {reason}") from None
    if pmodel.locked_joints:
        reference = pin.neutral(full)
        to_lock = []
        for name, value in pmodel.locked_joints.items():
            joint_id = full.getJointId(name)
            joint = full.joints[joint_id]
            if joint.nq == 2 and joint.nv == 1:
                reference[joint.idx_q : joint.idx_q + 2] = (math.cos(value), math.sin(value))
            else:
                reference[joint.idx_q] = value
            to_lock.append(joint_id)
        full, (geometry,) = pin.buildReducedModel(full, [geometry], to_lock, reference)
    if tuple(full.names) != tuple(pmodel.model.names) or full.nq != pmodel.nq:
        raise ModelError(  # pragma: no cover - both come from the same URDF
            "the URDF's geometry does not match the model's joints",
            hint="was the model modified after loading?",
        )
    return full, geometry


def _name_the_mesh_assimp_refuses(urdf_path: Path, visuals: VisualFiles) -> None:
    """After Pinocchio failed on the checked copies: load each with coal (assimp) alone and
    refuse the first that fails, naming its link and file, with assimp's whole message."""
    import coal

    from .descriptions.mesh_files import store
    from .errors import MeshError

    for uri, mesh in visuals.meshes.items():
        try:
            coal.MeshLoader().load(str(store(mesh)))
        except Exception as err:  # coal raises bare RuntimeErrors (and others) from assimp
            raise MeshError(
                urdf_path,
                f"{visuals.owners.get(uri, 'a link')}: mesh {uri!r}: assimp cannot read it: "
                f"{_assimp_reason(str(err)) or type(err).__name__}",
                mesh=mesh.path,
            ) from None


def _assimp_reason(text: str) -> str:
    """assimp's own reason, out of coal's message (file, function and line of coal's source,
    the copy's name, a hint about mesh folders that does not apply)."""
    found = re.search(r"message:\s*(.*)", text, re.DOTALL)
    body = found.group(1) if found else text
    body = re.sub(r"Could not load resource \S+", "", body)
    body = re.sub(r"Hint: the mesh directory may be wrong\.?", "", body)
    return " ".join(body.split())


class ArmScene:
    """An arm, its reference ghost and its end-effector paths, drawn into a Meshcat viewer.

    Nodes: ``/meshcat/tsmc_pin/arm`` (the arm), ``/meshcat/tsmc_pin/reference`` (the ghost,
    without the geometry fixed to the world), ``/meshcat/tsmc_pin/paths/{actual,desired}``.

    Args:
        model: The arm (a :class:`PinocchioModel` from a URDF, or the paper's model).
        viewer: A ``meshcat.Visualizer`` (connected to a server, or on a
            :class:`~tsmc_pin.viz_html.SceneRecorder`).
        reference: Also draw the ghost arm.
        style: Colours and camera placement.
    """

    def __init__(
        self,
        model: DynamicsModel,
        viewer: Any,
        *,
        reference: bool = True,
        style: ViewerStyle | None = None,
    ) -> None:
        import pinocchio as pin

        import_meshcat()  # before pinocchio.visualize imports it
        from pinocchio.visualize import MeshcatVisualizer

        self.style = style or ViewerStyle()
        self.viewer = viewer
        pmodel = _as_pinocchio(model)
        self.model, geometry = visual_model(pmodel)
        self.end_effector = pmodel.end_effector_frame()
        self._ee_id = self.model.getFrameId(self.end_effector)
        self.camera: tuple[FloatArray, FloatArray] | None = None
        with _quiet_pinocchio():
            self.arm = MeshcatVisualizer(self.model, None, geometry)
            self.arm.initViewer(viewer=viewer)
            self.arm.loadViewerModel(rootNodeName=f"{ROOT}/arm")
        self.ghost = None
        if reference:
            moving = pin.GeometryModel()
            for obj in geometry.geometryObjects:
                if obj.parentJoint != 0:
                    moving.addGeometryObject(obj)
            with _quiet_pinocchio():
                self.ghost = MeshcatVisualizer(self.model, None, moving)
                self.ghost.initViewer(viewer=_ghost_viewer(viewer))
                self.ghost.loadViewerModel(
                    rootNodeName=f"{ROOT}/reference", visual_color=list(self.style.ghost_rgba)
                )
            for obj in moving.geometryObjects:  # also tints meshes that keep their own material
                node = viewer[self.ghost.getViewerNodeName(obj, pin.GeometryType.VISUAL)]
                node.set_property("color", [float(c) for c in self.style.ghost_rgba])
        top, bottom = self.style.background
        viewer["/Background"].set_property("top_color", list(top))
        viewer["/Background"].set_property("bottom_color", list(bottom))
        self._data = self.model.createData()

    # Static drawing.

    def display(self, q: FloatArray, q_ref: FloatArray | None = None) -> None:
        """Place the arm at ``q`` (and the ghost at ``q_ref``)."""
        self.arm.display(np.asarray(q, dtype=np.float64))
        if self.ghost is not None:
            self.ghost.display(np.asarray(q if q_ref is None else q_ref, dtype=np.float64))

    def end_effector_path(self, q: FloatArray) -> FloatArray:
        """World positions in [m] of the end effector along ``q`` (rows), shape ``(N, 3)``."""
        import pinocchio as pin

        out = np.empty((len(q), 3))
        for k, qk in enumerate(q):
            pin.framesForwardKinematics(self.model, self._data, qk)
            out[k] = self._data.oMf[self._ee_id].translation
        return out

    def draw_paths(self, actual: FloatArray, desired: FloatArray | None = None) -> None:
        """Draw the end-effector paths, each an ``(N, 3)`` array of points in [m], as lines."""
        import meshcat.geometry as mg

        for name, points, colour in (
            ("actual", actual, self.style.actual_path_color),
            ("desired", desired, self.style.desired_path_color),
        ):
            node = self.viewer[f"{ROOT}/paths/{name}"]
            if points is None or len(points) < 2:
                node.delete()
                continue
            position = np.ascontiguousarray(np.asarray(points, dtype=np.float32).T)
            node.set_object(
                mg.Line(mg.PointsGeometry(position), mg.LineBasicMaterial(color=colour))
            )

    def frame_camera(self, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Aim the camera so that ``points`` (world, in [m], shape ``(N, 3)``) fill the view.

        The camera looks along the direction in which the points spread least (the normal
        of a planar arm's plane of motion), raised by ``style.elevation_deg`` and turned by
        ``style.azimuth_deg``, from the distance at which every point is in view with the
        swept volume spanning ``style.fill`` of the smaller side of the window.

        Returns:
            The orbit target and the camera position, in world coordinates [m].
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        target, position = camera_pose(points, self.style)
        set_camera(self.viewer, target, position)
        self.camera = (target, position)
        return target, position

    # Motion.

    def _sampled_points(self, frames: Trajectory) -> FloatArray:
        """Corners of every geometry's bounding box at every frame (arm and ghost), world [m]."""
        import pinocchio as pin

        points = []
        for visualizer, qs in ((self.arm, frames.q), (self.ghost, frames.q_ref)):
            if visualizer is None or qs is None:
                continue
            corners = _local_corners(visualizer.visual_model)  # (ngeoms, 8, 3)
            data = visualizer.visual_data
            for q in qs:
                pin.forwardKinematics(self.model, visualizer.data, q)
                pin.updateGeometryPlacements(
                    self.model, visualizer.data, visualizer.visual_model, data
                )
                for box, placement in zip(corners, data.oMg):
                    points.append(box @ placement.rotation.T + placement.translation)
        return np.concatenate(points) if points else np.zeros((0, 3))

    def animation(self, frames: Trajectory, fps: float) -> list[dict[str, Any]]:
        """The Meshcat animation (``SetAnimation``'s lowered clips) of resampled ``frames``.

        Every geometry that moves gets a ``.position`` and a ``.quaternion`` track with one key
        per frame (its scale, from the URDF's mesh scale, stays as :meth:`display` set it).
        """
        import pinocchio as pin

        clips = []
        keys = np.asarray(frames.t, dtype=np.float64) * fps  # in frames, as three.js parses
        for visualizer, qs in ((self.arm, frames.q), (self.ghost, frames.q_ref)):
            if visualizer is None:
                continue
            qs = frames.q if qs is None else qs
            geometry = visualizer.visual_model
            data = visualizer.visual_data
            moving = [i for i, g in enumerate(geometry.geometryObjects) if g.parentJoint != 0]
            positions = np.empty((len(moving), len(qs), 3))
            quaternions = np.empty((len(moving), len(qs), 4))
            for k, q in enumerate(qs):
                pin.forwardKinematics(self.model, visualizer.data, q)
                pin.updateGeometryPlacements(self.model, visualizer.data, geometry, data)
                for slot, index in enumerate(moving):
                    placement = data.oMg[index]
                    positions[slot, k] = placement.translation
                    quaternions[slot, k] = pin.Quaternion(placement.rotation).coeffs()  # x y z w
            for slot, index in enumerate(moving):
                obj = geometry.geometryObjects[index]
                path = self.viewer[
                    visualizer.getViewerNodeName(obj, pin.GeometryType.VISUAL)
                ].path.lower()
                clips.append(
                    {
                        "path": path,
                        "clip": {
                            "fps": float(fps),
                            "name": "default",
                            "tracks": [
                                _track(".position", "vector3", keys, positions[slot]),
                                _track(".quaternion", "quaternion", keys, quaternions[slot]),
                            ],
                        },
                    }
                )
        return clips

    def show_trajectory(
        self,
        trajectory: Trajectory,
        *,
        fps: float = 30.0,
        speed: float = 1.0,
        loop: bool = True,
        play: bool = True,
    ) -> Trajectory:
        """Draw a whole trajectory: start pose, paths, camera framing and the animation.

        Args:
            trajectory: The motion (and reference) to show.
            fps: Frames per second of the recorded animation, in [1/s].
            speed: Playback speed factor.
            loop: Repeat the animation forever (otherwise it plays once).
            play: Start playing as soon as the page has the scene.

        Returns:
            The resampled trajectory (display times from 0 s) that was recorded.
        """
        from meshcat.commands import SetAnimation

        from . import bounds

        moving = sum(1 for g in self.arm.visual_model.geometryObjects if g.parentJoint != 0)
        if self.ghost is not None:
            moving += len(self.ghost.visual_model.geometryObjects)
        bounds.check(bounds.replay(frame_count(trajectory.duration, fps, speed), moving))
        frames = trajectory.resample(self.model, fps, speed)
        self.display(frames.q[0], None if frames.q_ref is None else frames.q_ref[0])
        self.draw_paths(
            self.end_effector_path(frames.q),
            None if frames.q_ref is None else self.end_effector_path(frames.q_ref),
        )
        self.frame_camera(self._sampled_points(frames))
        clips = self.animation(frames, fps)
        self.viewer.window.send(
            SetAnimation(_Lowered(clips), play=play, repetitions=math.inf if loop else 1)
        )
        return frames

    def play(self, trajectory: Trajectory, *, fps: float = 30.0, speed: float = 1.0) -> None:
        """Replay ``trajectory`` by sending poses from Python, in real time times ``speed``.

        Blocks for the duration of the replay; frames that fall behind the clock are skipped.
        """
        frames = trajectory.resample(self.model, fps, speed)
        start = time.perf_counter()
        for k, t in enumerate(frames.t):
            lag = start + t - time.perf_counter()
            if lag > 0:
                time.sleep(lag)
            elif k + 1 < len(frames.t) and start + frames.t[k + 1] < time.perf_counter():
                continue  # behind: skip to the next frame that is still due
            self.display(frames.q[k], None if frames.q_ref is None else frames.q_ref[k])


#: Material settings of the ghost: drawn behind the arm where the two coincide (no z-fighting
#: when the arm tracks its reference), without hiding what lies behind it.
GHOST_MATERIAL = {
    "polygonOffset": True,
    "polygonOffsetFactor": 2.0,
    "polygonOffsetUnits": 2.0,
    "depthWrite": False,
}


def _ghost_viewer(viewer: Any) -> Any:
    """A view of ``viewer`` that gives every material it sends :data:`GHOST_MATERIAL`."""
    meshcat = import_meshcat()
    import meshcat.geometry as mg

    class GhostVisualizer(meshcat.Visualizer):  # type: ignore[misc]
        __slots__ = ()

        def __getitem__(self, path: str) -> GhostVisualizer:
            view = GhostVisualizer(window=self.window)
            view.path = self.path.append(path)
            return view

        def set_object(self, geometry: Any, material: Any = None) -> Any:
            if isinstance(geometry, mg.Object):
                material = None
                geometry.material.properties.update(GHOST_MATERIAL)
            elif material is not None and hasattr(material, "properties"):
                material.properties.update(GHOST_MATERIAL)
            return super().set_object(geometry, material)

    ghost = GhostVisualizer(window=viewer.window)
    ghost.path = viewer.path
    return ghost


def _local_corners(geometry: pin.GeometryModel) -> FloatArray:
    """The 8 corners of each geometry's local bounding box (mesh scale applied), in [m].

    A geometry without a bounding box (a plane, say) counts as its origin.
    """
    signs = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    out = np.zeros((len(geometry.geometryObjects), 8, 3))
    for index, obj in enumerate(geometry.geometryObjects):
        try:
            obj.geometry.computeLocalAABB()
            low = np.asarray(obj.geometry.aabb_local.min_, dtype=float)
            high = np.asarray(obj.geometry.aabb_local.max_, dtype=float)
        except (AttributeError, RuntimeError):  # pragma: no cover - no bounding box
            continue
        if np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high >= low):
            out[index] = (low + signs * (high - low)) * np.asarray(obj.meshScale, dtype=float)
    return out


class _Lowered:
    """Something with a ``lower()``, as ``SetAnimation`` expects of an animation."""

    def __init__(self, clips: list[dict[str, Any]]) -> None:
        self.clips = clips

    def lower(self) -> list[dict[str, Any]]:
        return self.clips


def _track(name: str, kind: str, keys: FloatArray, values: FloatArray) -> dict[str, Any]:
    return {
        "name": name,
        "type": kind,
        "keys": [{"time": float(k), "value": [float(x) for x in v]} for k, v in zip(keys, values)],
    }


@contextlib.contextmanager
def _quiet_pinocchio() -> Any:
    """Turn the UserWarnings of Pinocchio's viewer (unsupported meshes) into log warnings."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for warning in caught:
        if issubclass(warning.category, UserWarning):
            logger.warning("meshcat: %s", warning.message)


def camera_pose(points: FloatArray, style: ViewerStyle) -> tuple[FloatArray, FloatArray]:
    """Orbit target and camera position in [m] that frame ``points`` (see ``frame_camera``)."""
    if points.size == 0:
        return np.zeros(3), np.array([3.0, 0.0, 1.0])
    lower, upper = points.min(axis=0), points.max(axis=0)
    target = (lower + upper) / 2
    centred = points - target
    # The direction of least spread (the normal of a planar motion): the last principal axis.
    spread = centred - centred.mean(axis=0)
    _, axes = np.linalg.eigh(spread.T @ spread)  # ascending eigenvalues
    normal = axes[:, 0] if len(points) >= 3 else np.array([0.0, -1.0, 0.0])
    up = np.array([0.0, 0.0, 1.0])
    if abs(normal @ up) > 0.9:  # motion in a horizontal plane: look from the side, above
        normal = np.array([0.0, -1.0, 0.0])
    normal = normal - (normal @ up) * up
    normal /= np.linalg.norm(normal)
    if normal @ np.array([0.0, -1.0, 0.0]) < -1e-9 or (abs(normal[1]) <= 1e-9 and normal[0] < 0):
        normal = -normal  # look from -y (x to the right), or from +x
    azimuth = math.radians(style.azimuth_deg)
    elevation = math.radians(style.elevation_deg)
    c, s = math.cos(azimuth), math.sin(azimuth)
    horizontal = np.array([c * normal[0] - s * normal[1], s * normal[0] + c * normal[1], 0.0])
    direction = math.cos(elevation) * horizontal + math.sin(elevation) * up
    # Camera axes: back (towards the camera), right and up of the image.
    back = direction / np.linalg.norm(direction)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    image_up = np.cross(back, right)
    half = math.tan(math.radians(CAMERA_FOV_DEG) / 2) * style.fill
    margin = 0.02 * float(np.max(upper - lower)) + 0.01
    u = np.abs(centred @ right) + margin
    v = np.abs(centred @ image_up) + margin
    w = centred @ back
    distance = float(np.max(np.maximum(u, v) / half + w))
    distance = max(distance, 0.2)
    return target, target + distance * back


def set_camera(viewer: Any, target: FloatArray, position: FloatArray) -> None:
    """Put Meshcat's default camera at ``position``, orbiting ``target`` (world, in [m]).

    The scene (``/meshcat``, ``/Grid``, ``/Axes``) is shifted by ``-target`` so that the orbit
    centre, which Meshcat keeps at the origin, falls on ``target``.
    """
    shift = np.eye(4)
    shift[:3, 3] = -np.asarray(target, dtype=np.float64)
    for node in ("/meshcat", "/Grid", "/Axes"):
        viewer[node].set_transform(shift)
    x, y, z = np.asarray(position, dtype=np.float64) - np.asarray(target, dtype=np.float64)
    # The camera hangs under /Cameras/default/rotated, a +90 deg turn about x (three.js is
    # y-up): world (x, y, z) is (x, z, -y) there.
    viewer["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(x), float(z), float(-y)]
    )


# Static export.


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
) -> tuple[Any, ArmScene, Trajectory]:
    """Record the scene of a trajectory offline.

    Returns:
        The :class:`~tsmc_pin.viz_html.SceneRecorder`, the scene, and the recorded frames.
    """
    from .viz_html import SceneRecorder

    meshcat = import_meshcat()
    recorder = SceneRecorder()
    scene = ArmScene(
        model,
        meshcat.Visualizer(window=recorder),
        reference=trajectory.q_ref is not None,
        style=style,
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

    Raises:
        ParameterError: If the arrays have wrong shapes or values.
        OutputError: If the file cannot be written.
    """
    from .io import atomic_open
    from .viz_html import scene_html

    trajectory = Trajectory(t, q, q_ref)
    recorder, scene, frames = record_scene(
        model, trajectory, fps=fps, speed=speed, loop=loop, style=style
    )
    name = _model_name(model)
    speed_text = "" if speed == 1 else f", speed x{speed:g}"
    caption = f"{name}: {trajectory.duration:g} s{speed_text}. Solid: actual"
    if trajectory.q_ref is not None:
        caption += ", translucent: reference; red: actual tip path, blue: desired"
    else:
        caption += "; red: tip path"
    text = scene_html(
        recorder.commands, title=title or f"tsmc_pin: {name}", caption=caption, controls=controls
    )
    target = Path(path).expanduser()
    with atomic_open(target, "w", encoding="utf-8") as stream:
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
    return export_html(model, trajectory.t, trajectory.q, path, q_ref=trajectory.q_ref, **kwargs)


def _model_name(model: DynamicsModel) -> str:
    urdf = getattr(_as_pinocchio(model), "urdf_path", None)
    return Path(urdf).stem if urdf else type(model).__name__


# Live viewing.


class LiveViewer:
    """A scene served by a Meshcat server, for a browser to watch live.

    Without ``zmq_url`` it starts a :class:`MeshcatServer` bound to 127.0.0.1 and stops it on
    :meth:`close`; with one it attaches to a running server and leaves it running.

    Args:
        model: The arm.
        zmq_url: Address of a running Meshcat server to attach to.
        reference: Draw the ghost arm.
        style: Colours and camera placement.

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
    ) -> None:
        from .viz_server import connect

        self.server = MeshcatServer() if zmq_url is None else None
        try:
            self.viewer = connect(zmq_url or self.server.zmq_url)  # type: ignore[union-attr]
            self.viewer[ROOT].delete()
            self.scene = ArmScene(model, self.viewer, reference=reference, style=style)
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


def check_output_path(path: str | Path, suffixes: Sequence[str] = (".html", ".htm")) -> Path:
    """Refuse an HTML output path that cannot be written or lacks an HTML suffix.

    The rules are those of every output (:func:`tsmc_pin.io.check_output_file`): a folder, a
    FIFO, a device, a read-only file, a dangling link... are refused.

    Raises:
        OutputError: If ``path`` cannot be written or does not end in ``.html``.
    """
    from .io import check_output_file

    check_output_file(path, suffixes=suffixes)
    return Path(path).expanduser()
