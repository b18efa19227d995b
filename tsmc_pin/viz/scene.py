"""The arm in a Meshcat scene: :class:`ArmScene` draws it, its reference as a translucent ghost
and the tool paths, records the animation and frames the camera on the motion."""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import bounds
from .._types import FloatArray
from ..errors import ModelError
from .meshes import VisualMesh, convert_geometry, mesh_object_type, meshcat_object
from .server import import_meshcat
from .style import CAMERA_FOV_DEG, ROOT, ViewerStyle
from .trajectory import Trajectory, frame_count
from .visuals import VisualGeometry, as_pinocchio, load_visuals

if TYPE_CHECKING:
    import pinocchio as pin

    from ..models.base import DynamicsModel

logger = logging.getLogger(__name__)


class ArmScene:
    """An arm, its reference ghost and its end-effector paths, drawn into a Meshcat viewer.

    Nodes: ``/meshcat/tsmc_pin/arm`` (the arm), ``/meshcat/tsmc_pin/reference`` (the ghost,
    without the geometry fixed to the world), ``/meshcat/tsmc_pin/paths/{actual,desired}``.

    Args:
        model: The arm (a :class:`PinocchioModel` from a URDF, or the paper's model).
        viewer: A ``meshcat.Visualizer`` (connected to a server, or on a
            :class:`~tsmc_pin.viz.page.SceneRecorder`).
        reference: Also draw the ghost arm.
        style: Colours and camera placement.
        visuals: The arm's visual geometry, if the caller has loaded it already
            (:func:`~tsmc_pin.viz.visuals.load_visuals`: its meshes are then not checked again).
    """

    def __init__(
        self,
        model: DynamicsModel,
        viewer: Any,
        *,
        reference: bool = True,
        style: ViewerStyle | None = None,
        visuals: VisualGeometry | None = None,
    ) -> None:
        import pinocchio as pin

        import_meshcat()  # before pinocchio.visualize imports it

        self.style = style or ViewerStyle()
        self.viewer = viewer
        pmodel = as_pinocchio(model)
        if visuals is None:
            visuals = load_visuals(pmodel)
        elif visuals.model.nq != pmodel.nq or visuals.model.nv != pmodel.nv:
            raise ModelError(
                f"the visuals given are of an arm with nq = {visuals.model.nq}, this one has "
                f"nq = {pmodel.nq}",
                hint="load them from this model: tsmc_pin.viz.load_visuals(model)",
            )
        self.model, geometry = visuals.model, visuals.geometry
        self.end_effector = pmodel.end_effector_frame()
        self._ee_id = self.model.getFrameId(self.end_effector)
        self.camera: tuple[FloatArray, FloatArray] | None = None
        #: The converted mesh of each geometry object drawn from a mesh file, by name.
        self.meshes = convert_geometry(geometry, visuals.sources())
        with _quiet_pinocchio():
            self.arm = _visualizer(self.model, geometry, self.meshes)
            self.arm.initViewer(viewer=viewer)
            self.arm.loadViewerModel(rootNodeName=f"{ROOT}/arm")
        self.ghost = None
        if reference:
            moving = pin.GeometryModel()
            for obj in geometry.geometryObjects:
                if obj.parentJoint != 0:
                    moving.addGeometryObject(obj)
            ghost_rgba = tuple(float(c) for c in self.style.ghost_rgba)
            with _quiet_pinocchio():
                self.ghost = _visualizer(self.model, moving, self.meshes, ghost_rgba)
                self.ghost.initViewer(viewer=_ghost_viewer(viewer))
                # Every ghost geometry gets the ghost's own material: the converted meshes
                # from _visualizer, the primitives from visual_color. No set_property("color"),
                # which meshcat cannot apply to a mesh of several materials.
                self.ghost.loadViewerModel(
                    rootNodeName=f"{ROOT}/reference", visual_color=list(ghost_rgba)
                )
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
            corners = _local_corners(visualizer.visual_model, self.meshes)  # (ngeoms, 8, 3)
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

        moving = sum(1 for g in self.arm.visual_model.geometryObjects if g.parentJoint != 0)
        if self.ghost is not None:
            moving += len(self.ghost.visual_model.geometryObjects)
        bounds.check(bounds.replay(frame_count(trajectory.duration, fps, speed), moving))
        frames = trajectory.resample(self.model, fps, speed)
        self.display(frames.q[0], None if frames.q_ref is None else frames.q_ref[0])
        if frames.tool is not None:  # a task-space reference: its frame's paths
            self.draw_paths(frames.tool, frames.tool_ref)
        else:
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


def _visualizer(
    model: pin.Model,
    geometry: pin.GeometryModel,
    meshes: Mapping[str, VisualMesh],
    ghost_rgba: tuple[float, ...] | None = None,
) -> Any:
    """Pinocchio's ``MeshcatVisualizer`` of ``geometry``, drawing each object of ``meshes`` as
    its converted mesh (:func:`tsmc_pin.viz.meshes.meshcat_object`) instead of the file, in the
    URDF's colours, or in ``ghost_rgba`` with :data:`GHOST_MATERIAL`. Primitives and
    placeholders stay Pinocchio's."""
    import coal
    from pinocchio.visualize import MeshcatVisualizer

    class ConvertedMeshes(MeshcatVisualizer):  # type: ignore[misc]
        def loadViewerGeometryObject(
            self, geometry_object: Any, geometry_type: Any, color: Any = None
        ) -> None:
            mesh = meshes.get(geometry_object.name)
            if mesh is None and isinstance(geometry_object.geometry, coal.ShapeBase):
                return super().loadViewerGeometryObject(geometry_object, geometry_type, color)
            if mesh is None:  # a file neither trimesh nor assimp could draw (warned)
                return None
            if ghost_rgba is not None:
                drawn = meshcat_object(
                    mesh, ghost_rgba=ghost_rgba, material_properties=GHOST_MATERIAL
                )
            else:
                urdf = list(geometry_object.meshColor) if geometry_object.overrideMaterial else None
                drawn = meshcat_object(mesh, urdf_rgba=urdf)
            self.viewer[self.getViewerNodeName(geometry_object, geometry_type)].set_object(drawn)
            return None

    return ConvertedMeshes(model, None, geometry)


def _ghost_viewer(viewer: Any) -> Any:
    """A view of ``viewer`` that gives every material it sends :data:`GHOST_MATERIAL`."""
    meshcat = import_meshcat()
    import meshcat.geometry as mg

    visualizer: Any = meshcat.Visualizer
    mesh_object = mesh_object_type()

    class GhostVisualizer(visualizer):
        __slots__ = ()

        def __getitem__(self, path: str) -> GhostVisualizer:
            view = GhostVisualizer(window=self.window)
            view.path = self.path.append(path)
            return view

        def set_object(self, geometry: Any, material: Any = None) -> Any:
            if isinstance(geometry, mesh_object):
                pass  # made with the ghost's material (_visualizer)
            elif isinstance(geometry, mg.Object):
                material = None
                geometry.material.properties.update(GHOST_MATERIAL)
            elif material is not None and hasattr(material, "properties"):
                material.properties.update(GHOST_MATERIAL)
            return super().set_object(geometry, material)

    ghost = GhostVisualizer(window=viewer.window)
    ghost.path = viewer.path
    return ghost


def _local_corners(
    geometry: pin.GeometryModel, meshes: Mapping[str, VisualMesh] | None = None
) -> FloatArray:
    """The 8 corners of each geometry's local bounding box as drawn, in [m].

    A converted mesh (``meshes``, by object name) is drawn from its own coordinates with the
    URDF's scale in the node's transform: its box times the scale. Any other geometry's box is
    coal's, which holds its true size already (coal loads a mesh with the scale applied).
    A geometry without a bounding box (a plane, say) counts as its origin.
    """
    signs = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    out = np.zeros((len(geometry.geometryObjects), 8, 3))
    for index, obj in enumerate(geometry.geometryObjects):
        mesh = None if meshes is None else meshes.get(obj.name)
        if mesh is not None:
            low, high = mesh.bounds
            out[index] = (low + signs * (high - low)) * np.asarray(obj.meshScale, dtype=float)
            continue
        try:
            obj.geometry.computeLocalAABB()
            low = np.asarray(obj.geometry.aabb_local.min_, dtype=float)
            high = np.asarray(obj.geometry.aabb_local.max_, dtype=float)
        except (AttributeError, RuntimeError):  # pragma: no cover - no bounding box
            continue
        if np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high >= low):
            out[index] = low + signs * (high - low)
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
