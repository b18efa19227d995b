"""The Meshcat viewer without a browser: trajectories, geometry, the recorded scene, the server."""

from __future__ import annotations

import base64
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

import tsmc_pin as tp
from tsmc_pin import viz
from tsmc_pin.viz.page import SceneRecorder, scene_html
from tsmc_pin.viz.server import MeshcatServer, ViewerError, connect, import_meshcat

meshcat = import_meshcat()

EXAMPLES = tp.urdf_dir() / "examples"
UR_LIKE = EXAMPLES / "demo_arm_description" / "urdf" / "ur_like.urdf"
PANDA_HAND = EXAMPLES / "demo_arm_description" / "urdf" / "panda_like_hand.urdf"
HAND_LOCK = {"panda_finger_joint1": 0.02}


def sine_motion(
    model: tp.PinocchioModel, duration: float = 2.0, dt: float = 1e-3, offset: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Times and configurations of a smooth motion through every joint's range."""
    t = np.arange(0.0, duration + dt / 2, dt)
    lower, upper = model.position_limits
    bounded = np.isfinite(lower) & np.isfinite(upper)
    middle = np.where(bounded, (np.where(bounded, lower, 0) + np.where(bounded, upper, 0)) / 2, 0)
    amplitude = np.where(bounded, (np.where(bounded, upper - lower, 0)) / 4, 2.0)
    x = middle + amplitude * np.sin(np.outer(t, 1.0 + 0.3 * np.arange(model.nv)) + offset)
    return t, np.array([model.configuration(row) for row in x])


def decoded(recorder: SceneRecorder) -> list[dict]:
    return [umsgpack.unpackb(data) for data in recorder.commands]


@pytest.fixture(scope="module")
def ur_like() -> tp.PinocchioModel:
    return tp.PinocchioModel.from_urdf(UR_LIKE)


@pytest.fixture(scope="module")
def panda_hand() -> tp.PinocchioModel:
    return tp.PinocchioModel.from_urdf(PANDA_HAND, locked_joints=HAND_LOCK)


# Trajectory.


def test_trajectory_refuses_bad_arrays() -> None:
    q = np.zeros((3, 2))
    with pytest.raises(tp.ParameterError, match="t ="):
        viz.Trajectory(np.array([0.0, 0.2, 0.1]), q)
    with pytest.raises(tp.ParameterError, match="q ="):
        viz.Trajectory(np.arange(4.0), q)
    with pytest.raises(tp.ParameterError, match="row 1"):
        viz.Trajectory(np.arange(3.0), np.array([[0, 0], [np.nan, 0], [0, 0]]))
    with pytest.raises(tp.ParameterError, match="q_ref"):
        viz.Trajectory(np.arange(3.0), q, np.zeros((3, 3)))
    with pytest.raises(tp.ParameterError, match="q_ref"):
        viz.Trajectory(np.arange(3.0), q, np.full((3, 2), np.inf))
    with pytest.raises(tp.ParameterError, match="t ="):
        viz.Trajectory(np.array([]), np.zeros((0, 2)))


@pytest.mark.parametrize(("fps", "speed"), [(0.5, 1.0), (30.0, 0.0), (30.0, np.nan), (1e4, 1.0)])
def test_resample_refuses_bad_rates(paper_pinocchio: tp.PinocchioModel, fps, speed) -> None:
    t, q = sine_motion(paper_pinocchio, 1.0)
    with pytest.raises(tp.ParameterError):
        viz.Trajectory(t, q).resample(paper_pinocchio.model, fps, speed)


@pytest.mark.parametrize(("fps", "speed"), [(30.0, 1.0), (24.0, 2.0), (60.0, 0.25)])
def test_resample_counts_frames_and_keeps_the_ends(
    paper_pinocchio: tp.PinocchioModel, fps: float, speed: float
) -> None:
    t, q = sine_motion(paper_pinocchio, 1.7)
    frames = viz.Trajectory(t, q, q[::-1].copy()).resample(paper_pinocchio.model, fps, speed)
    display = 1.7 / speed
    assert frames.t[0] == 0.0
    assert frames.t[-1] == pytest.approx(display)
    assert np.allclose(np.diff(frames.t[:-1]), 1.0 / fps)
    assert len(frames.t) in (int(np.floor(display * fps)) + 1, int(np.floor(display * fps)) + 2)
    np.testing.assert_allclose(frames.q[0], q[0], atol=1e-12)
    np.testing.assert_allclose(frames.q[-1], q[-1], atol=1e-12)
    np.testing.assert_allclose(frames.q_ref[0], q[-1], atol=1e-12)


def test_resample_interpolates_continuous_joints_on_the_circle(
    ur_like: tp.PinocchioModel, rng: np.random.Generator
) -> None:
    # Angles linear in time between samples: interpolation on the group must be exact, and
    # continuous joints must stay on the unit circle, also across the +-pi seam.
    t = np.sort(rng.uniform(0.0, 3.0, 40))
    t[0] = 0.0
    rate = rng.uniform(-1.5, 1.5, ur_like.nv)
    start = rng.uniform(-3.0, 3.0, ur_like.nv)
    q = np.array([ur_like.configuration(start + rate * ti) for ti in t])
    frames = viz.Trajectory(t, q).resample(ur_like.model, 30.0)
    for ti, qi in zip(frames.t, frames.q):
        expected = ur_like.configuration(start + rate * ti)
        np.testing.assert_allclose(ur_like.difference(expected, qi), 0.0, atol=1e-9)
    for joint in ur_like.model.joints[1:]:
        if joint.nq == 2:
            cos, sin = frames.q[:, joint.idx_q], frames.q[:, joint.idx_q + 1]
            np.testing.assert_allclose(cos**2 + sin**2, 1.0, atol=1e-12)


def test_from_result_places_the_reference(paper_pinocchio: tp.PinocchioModel) -> None:
    t, q = sine_motion(paper_pinocchio, 0.5)
    x_ref = np.array([paper_pinocchio.tangent_coordinates(qi) for qi in q]) + 0.1
    result = SimpleNamespace(t=t, q=q, x_ref=x_ref)
    trajectory = viz.Trajectory.from_result(result, paper_pinocchio)
    np.testing.assert_allclose(trajectory.q_ref, q + 0.1, atol=1e-12)
    with pytest.raises(tp.ParameterError, match="model"):
        viz.Trajectory.from_result(result)
    with_q_ref = SimpleNamespace(t=t, q=q, q_ref=q[::-1], x_ref=x_ref)
    np.testing.assert_array_equal(viz.Trajectory.from_result(with_q_ref).q_ref, q[::-1])


# Geometry.


@pytest.mark.parametrize(
    ("path", "locked"),
    [(tp.PAPER_URDF, None), (UR_LIKE, None), (PANDA_HAND, HAND_LOCK)],
    ids=["paper", "ur_like", "panda_hand_locked"],
)
def test_visual_model_follows_the_dynamics_model(path, locked, rng) -> None:
    model = tp.PinocchioModel.from_urdf(path, locked_joints=locked)
    kinematic, geometry = viz.visual_model(model)
    assert tuple(kinematic.names) == tuple(model.model.names)
    assert geometry.ngeoms > 0
    data = kinematic.createData()
    for _ in range(5):
        q = model.configuration(rng.uniform(-1.0, 1.0, model.nv))
        pin.framesForwardKinematics(kinematic, data, q)
        placements = model.frame_placements(q)
        for index, frame in enumerate(kinematic.frames):
            if frame.name in placements:
                np.testing.assert_allclose(
                    data.oMf[index].homogeneous, placements[frame.name], atol=1e-12
                )


def test_visual_model_of_a_locked_gripper_keeps_the_fingers(panda_hand) -> None:
    _, geometry = viz.visual_model(panda_hand)
    names = [g.name for g in geometry.geometryObjects]
    assert any("finger" in name for name in names)


def test_visual_model_needs_a_urdf() -> None:
    bare = tp.PinocchioModel(pin.buildSampleModelManipulator())
    with pytest.raises(tp.ModelError, match="URDF"):
        viz.visual_model(bare)


def test_visual_model_draws_a_placeholder_for_a_missing_mesh(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    import shutil

    package = tmp_path / "demo_arm_description"
    shutil.copytree(UR_LIKE.parents[1], package)
    model = tp.PinocchioModel.from_urdf(package / "urdf" / "ur_like.urdf")
    (package / "meshes" / "ur_forearm_link.stl").unlink()  # gone after loading
    with caplog.at_level("WARNING", logger="tsmc_pin.descriptions"):
        _, geometry = viz.visual_model(model)
    assert any("ur_forearm_link.stl" in r.getMessage() for r in caplog.records)
    forearm = [g for g in geometry.geometryObjects if g.name.startswith("forearm_link")]
    assert forearm and all(g.meshPath == "BOX" or not g.meshPath for g in forearm), [
        (g.name, g.meshPath) for g in forearm
    ]


def test_paper_model_is_drawn_from_the_paper_urdf(paper_closed_form) -> None:
    kinematic, geometry = viz.visual_model(paper_closed_form)
    assert kinematic.nq == 3
    assert geometry.ngeoms == 8


# The recorder and the page.


def test_recorder_keeps_the_latest_command_of_each_kind() -> None:
    recorder = SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    vis["a"].set_transform(np.eye(4))
    vis["a/b"].set_property("visible", True)
    shifted = np.eye(4)
    shifted[0, 3] = 2.0
    vis["a"].set_transform(shifted)
    vis["c"].set_property("visible", False)
    commands = decoded(recorder)
    assert [(c["type"], c["path"]) for c in commands] == [
        ("set_property", "/meshcat/a/b"),
        ("set_transform", "/meshcat/a"),
        ("set_property", "/meshcat/c"),
    ]
    assert commands[1]["matrix"][12] == 2.0
    vis["a"].delete()
    assert [(c["type"], c["path"]) for c in decoded(recorder)] == [
        ("set_property", "/meshcat/c"),
        ("delete", "/meshcat/a"),
    ]
    with pytest.raises(NotImplementedError):
        recorder.get_image()


def test_page_embeds_everything_and_loads_nothing() -> None:
    recorder = SceneRecorder()
    meshcat.Visualizer(window=recorder)["x"].set_property("visible", False)
    page = scene_html(recorder.commands, title="a <b>", caption="c & d")
    assert "a &lt;b&gt;" in page and "c &amp; d" in page
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)=", page)
    assert "fetch(" not in page.split("</script>", 1)[1]  # our own script fetches nothing
    blobs = re.findall(r'^"([A-Za-z0-9+/=]+)"', page, flags=re.MULTILINE)
    assert [umsgpack.unpackb(base64.b64decode(b))["path"] for b in blobs] == ["/meshcat/x"]
    assert "if (true) {" in page and "if (false) {" in scene_html([], controls=False)


def _animation(recorder: SceneRecorder) -> dict:
    (command,) = [c for c in decoded(recorder) if c["type"] == "set_animation"]
    return command


@pytest.mark.parametrize(
    ("path", "locked"), [(tp.PAPER_URDF, None), (UR_LIKE, None)], ids=["paper", "ur_like"]
)
def test_recorded_animation_follows_forward_kinematics(path, locked, tmp_path: Path) -> None:
    model = tp.PinocchioModel.from_urdf(path, locked_joints=locked)
    t, q = sine_motion(model, 1.0)
    _, q_ref = sine_motion(model, 1.0, offset=0.3)
    recorder, scene, frames = viz.record_scene(model, viz.Trajectory(t, q, q_ref), fps=20.0)
    command = _animation(recorder)
    assert command["options"] == {"play": True, "repetitions": float("inf")}
    clips = {clip["path"]: clip["clip"] for clip in command["animations"]}
    kinematic, geometry = viz.visual_model(model)
    moving = [g for g in geometry.geometryObjects if g.parentJoint != 0]
    arm_paths = {f"/meshcat/tsmc_pin/arm/visuals/{g.name}": g for g in moving}
    ghost_paths = {f"/meshcat/tsmc_pin/reference/visuals/{g.name}": g for g in moving}
    assert set(clips) == set(arm_paths) | set(ghost_paths)
    data, gdata = kinematic.createData(), geometry.createData()
    for paths, qs in ((arm_paths, frames.q), (ghost_paths, frames.q_ref)):
        for k in (0, len(frames.t) // 2, len(frames.t) - 1):
            pin.forwardKinematics(kinematic, data, qs[k])
            pin.updateGeometryPlacements(kinematic, data, geometry, gdata)
            for node, obj in paths.items():
                tracks = {track["name"]: track for track in clips[node]["tracks"]}
                key = tracks[".position"]["keys"][k]
                assert key["time"] == pytest.approx(frames.t[k] * 20.0, abs=1e-4)
                placement = gdata.oMg[geometry.getGeometryId(obj.name)]
                np.testing.assert_allclose(key["value"], placement.translation, atol=1e-5)
                quaternion = tracks[".quaternion"]["keys"][k]["value"]  # x y z w
                rotation = pin.Quaternion(np.array(quaternion)).normalized().toRotationMatrix()
                np.testing.assert_allclose(rotation, placement.rotation, atol=1e-5)
    # Every pose of the motion is inside the camera's view.
    target, position = scene.camera
    back = (position - target) / np.linalg.norm(position - target)
    half = np.tan(np.radians(viz.CAMERA_FOV_DEG) / 2)
    for node in arm_paths:
        tracks = {track["name"]: track for track in clips[node]["tracks"]}
        for key in tracks[".position"]["keys"]:
            ray = np.array(key["value"]) - position
            depth = -ray @ back
            lateral = np.linalg.norm(ray + depth * back)
            assert depth > 0 and lateral / depth < half * np.sqrt(2)


def test_camera_frames_random_point_clouds(rng: np.random.Generator) -> None:
    style = viz.ViewerStyle()
    half = np.tan(np.radians(viz.CAMERA_FOV_DEG) / 2) * style.fill
    for _ in range(20):
        points = rng.normal(size=(50, 3)) * rng.uniform(0.05, 2.0, 3) + rng.uniform(-1, 1, 3)
        target, position = viz.camera_pose(points, style)
        np.testing.assert_allclose(target, (points.min(0) + points.max(0)) / 2)
        back = (position - target) / np.linalg.norm(position - target)
        up = np.array([0.0, 0.0, 1.0])
        right = np.cross(up, back)
        right /= np.linalg.norm(right)
        image_up = np.cross(back, right)
        rays = points - position
        depth = -rays @ back
        assert np.all(depth > 0)
        assert np.all(np.abs(rays @ right) / depth <= half + 1e-9)
        assert np.all(np.abs(rays @ image_up) / depth <= half + 1e-9)
        # and not from needlessly far: some point reaches 80 % of the allowed extent
        assert np.max(np.maximum(np.abs(rays @ right), np.abs(rays @ image_up)) / depth) > (
            0.8 * half
        )


def test_camera_of_a_planar_arm_looks_at_its_plane(paper_pinocchio) -> None:
    t, q = sine_motion(paper_pinocchio, 3.0)
    _, scene, _ = viz.record_scene(paper_pinocchio, viz.Trajectory(t, q))
    target, position = scene.camera
    view = (position - target) / np.linalg.norm(position - target)
    style = scene.style
    # Seen from -y (the arm moves in the x-z plane), raised and turned as the style says.
    assert view[1] < 0
    assert np.degrees(np.arcsin(view[2])) == pytest.approx(style.elevation_deg, abs=1e-6)
    azimuth = np.degrees(np.arctan2(view[0], -view[1]))
    assert abs(azimuth) == pytest.approx(style.azimuth_deg, abs=1e-6)


def test_viewer_style_refuses_bad_values() -> None:
    for kwargs in (
        {"ghost_rgba": (1, 1, 1)},
        {"ghost_rgba": (1, 1, 1, 2)},
        {"actual_path_color": -1},
        {"background": ((1, 1, 1),)},
        {"fill": 0.0},
        {"elevation_deg": 90.0},
        {"azimuth_deg": float("nan")},
    ):
        with pytest.raises(tp.ParameterError):
            viz.ViewerStyle(**kwargs)


def test_export_html_writes_one_sensible_file(paper_pinocchio, tmp_path: Path) -> None:
    t, q = sine_motion(paper_pinocchio, 10.0)
    _, q_ref = sine_motion(paper_pinocchio, 10.0, offset=0.2)
    out = viz.export_html(paper_pinocchio, t, q, tmp_path / "sub" / "arm.html", q_ref=q_ref)
    assert out.path.is_file() and out.size == out.path.stat().st_size
    assert out.frames == 301 and out.duration == pytest.approx(10.0)
    assert out.size < 2_500_000  # 10 s at 30 fps, with Meshcat's 0.85 MB viewer inside
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["arm.html"]  # no temp file left
    page = out.path.read_text()
    assert page.startswith("<!DOCTYPE html>") and "MeshCat.Viewer" in page


def test_export_html_refuses_a_folder(paper_pinocchio, tmp_path: Path) -> None:
    t, q = sine_motion(paper_pinocchio, 0.2)
    with pytest.raises(tp.OutputError, match="folder"):
        viz.export_html(paper_pinocchio, t, q, tmp_path)


def test_export_result_html_uses_the_reference(paper_pinocchio, tmp_path: Path) -> None:
    t, q = sine_motion(paper_pinocchio, 0.5)
    x_ref = np.array([paper_pinocchio.tangent_coordinates(qi) for qi in q])
    out = viz.export_result_html(
        SimpleNamespace(t=t, q=q, x_ref=x_ref), paper_pinocchio, tmp_path / "r.html", fps=10.0
    )
    assert out.frames == 6
    assert "translucent: reference" in out.path.read_text()


# The live server.


def listening_addresses(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket of ``pid`` in the LISTEN state, from /proc."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        target = os.readlink(fd)
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for table, family in (("tcp", socket.AF_INET), ("tcp6", socket.AF_INET6)):
        if not Path(f"/proc/net/{table}").exists():  # IPv6 off
            continue
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state != "0A" or inode not in inodes:  # 0A: LISTEN
                continue
            address, port = local.split(":")
            raw = bytes.fromhex(address)
            if family == socket.AF_INET:
                raw = raw[::-1]
            else:
                raw = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
            found.append((socket.inet_ntop(family, raw), int(port, 16)))
    return found


linux_only = pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")


def _gone(pid: int, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as stat:
                if stat.read().split(") ", 1)[1].startswith("Z"):
                    return True  # a zombie: exited, not yet reaped by its (dead) parent
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


@linux_only
def test_live_viewer_listens_on_loopback_only_and_stops(paper_pinocchio) -> None:
    t, q = sine_motion(paper_pinocchio, 0.5)
    with viz.LiveViewer(paper_pinocchio) as live:
        assert live.server is not None
        pid = live.server.pid
        addresses = listening_addresses(pid)
        web_port = int(live.url.rsplit(":", 1)[1].split("/")[0])
        zmq_port = int(live.server.zmq_url.rsplit(":", 1)[1])
        assert {port for _, port in addresses} == {web_port, zmq_port}
        assert {address for address, _ in addresses} == {"127.0.0.1"}
        assert live.url.startswith("http://127.0.0.1:")
        frames = live.show(viz.Trajectory(t, q, q), fps=10.0)
        assert len(frames.t) == 6
        live.scene.play(viz.Trajectory(t, q), speed=5.0)  # Python-driven replay
    assert not live.server.running
    assert _gone(pid)


@linux_only
def test_server_dies_with_its_parent() -> None:
    code = (
        "from tsmc_pin.viz.server import MeshcatServer\n"
        "import os\n"
        "server = MeshcatServer()\n"
        "print(server.pid, flush=True)\n"
        "os._exit(0)\n"  # no cleanup at all
    )
    output = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    ).stdout
    assert _gone(int(output.split()[0]))


def test_server_refuses_a_non_loopback_address() -> None:
    with pytest.raises(ViewerError, match=r"127\.0\.0\.1"):
        MeshcatServer(zmq_url="tcp://0.0.0.0:6123")


def test_connect_fails_instead_of_hanging() -> None:
    with socket.socket() as probe:  # a port with nothing behind it
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(ViewerError, match="no Meshcat server"):
        connect(f"tcp://127.0.0.1:{port}", timeout=0.3)


def test_attached_viewer_leaves_the_server_running(paper_pinocchio) -> None:
    with MeshcatServer() as server:
        with viz.LiveViewer(paper_pinocchio, zmq_url=server.zmq_url) as live:
            assert live.server is None
            assert live.url == server.web_url
        assert server.running
    assert not server.running


def test_ghost_is_translucent_and_yields_to_the_arm(paper_pinocchio) -> None:
    t, q = sine_motion(paper_pinocchio, 0.3)
    recorder, _, _ = viz.record_scene(paper_pinocchio, viz.Trajectory(t, q, q))
    objects = [c for c in decoded(recorder) if c["type"] == "set_object"]
    ghost = [c for c in objects if c["path"].startswith("/meshcat/tsmc_pin/reference/")]
    arm = [c for c in objects if c["path"].startswith("/meshcat/tsmc_pin/arm/")]
    assert len(ghost) == 7 and len(arm) == 8  # the ghost has no base (it does not move)
    for command in ghost:
        (material,) = command["object"]["materials"]
        assert material["transparent"] is True
        assert material["opacity"] == pytest.approx(viz.ViewerStyle().ghost_rgba[3])
        assert material["polygonOffset"] is True and material["polygonOffsetFactor"] > 0
    for command in arm:
        (material,) = command["object"]["materials"]
        assert "polygonOffset" not in material and material["transparent"] is False
    # The ghost's colour is in its own materials: no set_property("color"), which meshcat
    # cannot apply to a mesh of several materials.
    tints = [
        c for c in decoded(recorder) if c["type"] == "set_property" and c["property"] == "color"
    ]
    assert tints == []
    r, g, b, _ = viz.ViewerStyle().ghost_rgba
    for command in ghost:
        (material,) = command["object"]["materials"]
        assert material["color"] == int(r * 255) << 16 | int(g * 255) << 8 | int(b * 255)
