"""Hostile and broken mesh files, and the files they name.

Every fixture is built in tmp_path. What is checked:

* nothing outside the allowed folders is read or embedded: a Collada ``<init_from>``, an OBJ
  ``mtllib`` and its ``map_Kd``, a glTF buffer naming a secret file outside; ``package://``
  never reaches a parent of the description; the viewer hands Pinocchio only checked copies;
* broken meshes (lying STL header, empty STL, bad OBJ indices, invalid Collada) are refused
  up front with the real reason, and meshes beyond the bounds (a 60 000-vertex face, a huge
  file) before assimp sees them;
* visual files never block the dynamics (simulate, verify, inspect warn and go on; the viewer
  draws a placeholder), and symlinked (colcon --symlink-install) workspaces work;
* the command line: exit 2 with one line for refusals, exit 0 with a warning for the rest.
"""

from __future__ import annotations

import base64
import json
import os
import re
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from _patching import replace_everywhere
from test_cli_errors import _assert_one_error_line

import tsmc_pin as tp
from tsmc_pin import descriptions as urdf_mod
from tsmc_pin import viz
from tsmc_pin.cli import main
from tsmc_pin.descriptions import MeshFolders, mesh_files, resolve_mesh_path
from tsmc_pin.descriptions import visuals as meshes
from tsmc_pin.descriptions import visuals as visuals_mod
from tsmc_pin.descriptions.mesh_files import MeshLimits, check_mesh
from tsmc_pin.descriptions.mesh_files import stl as stl_format
from tsmc_pin.descriptions.mesh_files._base import png

SECRET = "TOP-SECRET-5f3a9c"


@pytest.fixture(autouse=True)
def _fresh(monkeypatch: pytest.MonkeyPatch) -> None:
    """Each test warns afresh, without the ROS paths of whoever runs the tests."""
    monkeypatch.setattr(visuals_mod, "_WARNED", set())
    for name in ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
        monkeypatch.delenv(name, raising=False)


# Fixture builders.


def _arm(folder: Path, filename: str, *, extra: str = "", name: str = "arm.urdf") -> Path:
    """A one-joint arm whose link l1 is drawn with the mesh ``filename``."""
    folder.mkdir(parents=True, exist_ok=True)
    text = f"""<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0.1 0 0"/><mass value="1"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><geometry><mesh filename="{filename}"/></geometry>{extra}</visual>
    <collision><geometry><mesh filename="{filename}"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
"""
    path = folder / name
    path.write_text(text)
    return path


def _stl(triangles: int = 1) -> bytes:
    """A binary STL of ``triangles`` small triangles."""
    records = np.zeros(triangles, dtype=stl_format.RECORD)
    records["vertices"] = [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]]
    return b"\0" * 80 + struct.pack("<I", triangles) + records.tobytes()


def _dae(images: tuple[str, ...] = (), *, p: str = "0 1 2", extra: str = "") -> str:
    library = "".join(
        f'<image id="img{i}"><init_from>{ref}</init_from></image>' for i, ref in enumerate(images)
    )
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_images>{library}</library_images>
  <library_geometries><geometry id="g"><mesh>
    <source id="pos"><float_array id="pa" count="9">0 0 0 0.1 0 0 0 0.1 0</float_array>
      <technique_common><accessor source="#pa" count="3" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="v"><input semantic="POSITION" source="#pos"/></vertices>
    <triangles count="1"><input semantic="VERTEX" source="#v" offset="0"/><p>{p}</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="s"><node id="n"><instance_geometry url="#g"/></node>
    {extra}</visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>
"""


def _png(tag: bytes = b"") -> bytes:
    return png(2, 2, (10, 200, 30)) + tag


def _gltf_buffer() -> bytes:
    positions = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], dtype="<f4").tobytes()
    return positions + np.array([0, 1, 2, 0], dtype="<u2").tobytes()


def _gltf(uri: str, *, index: int = 2) -> str:
    buffer = _gltf_buffer()
    if index != 2:
        buffer = buffer[:36] + np.array([0, 1, index, 0], dtype="<u2").tobytes()
        uri = "data:application/octet-stream;base64," + base64.b64encode(buffer).decode()
    return json.dumps(
        {
            "asset": {"version": "2.0"},
            "buffers": [{"uri": uri, "byteLength": len(buffer)}],
            "bufferViews": [
                {"buffer": 0, "byteOffset": 0, "byteLength": 36},
                {"buffer": 0, "byteOffset": 36, "byteLength": 6},
            ],
            "accessors": [
                {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
                {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
            ],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
            "nodes": [{"mesh": 0}],
            "scenes": [{"nodes": [0]}],
        }
    )


def _page_bytes(recorder_or_html: object) -> bytes:
    """Every byte a page (or a recorded scene) holds: commands decoded, and every base64
    payload inside them (data: URIs, textures) decoded too."""
    if isinstance(recorder_or_html, Path):
        text = recorder_or_html.read_text()
        blobs = [base64.b64decode(b) for b in re.findall(r'^"([A-Za-z0-9+/=]+)"', text, re.M)]
    else:
        blobs = list(recorder_or_html.commands)  # type: ignore[attr-defined]
    out = list(blobs)
    for blob in blobs:
        for payload in re.findall(rb"base64,([A-Za-z0-9+/=]+)", blob):
            out.append(base64.b64decode(payload + b"=" * (-len(payload) % 4)))
    return b"\n".join(out)


def _scene(urdf: Path, package_dirs: list[Path] | None = None) -> object:
    """The commands the viewer sends (live or recorded) for the arm of ``urdf``."""
    import meshcat

    from tsmc_pin.viz.page import SceneRecorder

    model = tp.PinocchioModel.from_urdf(urdf, package_dirs)
    recorder = SceneRecorder()
    viz.ArmScene(model, meshcat.Visualizer(window=recorder))
    return recorder


def _warnings(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]


# 10.1: files a mesh names pass the same rules, or are dropped with a warning.


@pytest.mark.parametrize(
    "reference",
    [
        "SECRET",  # absolute path, filled in below
        "../../secret.png",
        "file://SECRET",
        "..%2F..%2Fsecret.png",
        "/proc/self/environ",
        "/etc/passwd",
    ],
)
def test_collada_images_outside_the_folders_are_never_embedded(
    reference: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    secret = tmp_path / "secret.png"  # a valid image: only its place keeps it out
    secret.write_bytes(_png(SECRET.encode()))
    robot = tmp_path / "a" / "robot"
    robot.mkdir(parents=True)
    reference = reference.replace("SECRET", str(secret))
    (robot / "l1.dae").write_text(_dae((reference, "inside.png")))
    (robot / "inside.png").write_bytes(_png(b"INSIDE-OK"))
    urdf = _arm(robot, "l1.dae")
    page = tmp_path / "page.html"
    with caplog.at_level("WARNING"):
        model = tp.PinocchioModel.from_urdf(urdf)
        viz.export_html(model, np.array([0.0, 0.1]), np.zeros((2, 1)), page)
        recorded = _page_bytes(_scene(urdf))
    for content in (_page_bytes(page), recorded):
        assert SECRET.encode() not in content
        assert b"root:" not in content  # /etc/passwd
        assert os.environ.get("PATH", "-").encode() not in content  # /proc/self/environ
        # The mesh is drawn from its conversion (an image no material uses is not embedded;
        # tests/test_viewer_meshes.py checks the textures that are).
        assert b"BufferGeometry" in content and b"_meshfile" not in content
    dropped = [w for w in _warnings(caplog) if "dropped" in w]
    assert len(dropped) == 1 and "image" in dropped[0] and "outside" in dropped[0], dropped


def test_collada_image_checks(tmp_path: Path) -> None:
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "not_an_image.png").write_text("#!/bin/sh\necho hi\n")
    (robot / "ok.jpg").write_bytes(b"\xff\xd8\xff\xe0" + b"\0" * 20)
    data_uri = "data:image/png;base64," + base64.b64encode(_png()).decode()
    (robot / "l1.dae").write_text(_dae(("not_an_image.png", "ok.jpg", data_uri, "gone.png")))
    checked = check_mesh(robot / "l1.dae", MeshFolders.of(robot))
    status = {f.reference[:20]: f.status for f in checked.files}
    assert status == {
        "not_an_image.png": "broken",
        "ok.jpg": "ok",
        data_uri[:20]: "ok",
        "gone.png": "missing",
    }
    # Every image of the copy is a checked file beside it: a copy, or a blank for a dropped one.
    names = set(re.findall(rb"<init_from>([^<]*)</init_from>", checked.data))
    assert names <= {name.encode() for name, _ in checked.extras} and len(names) == 3
    assert checked.size == len(checked.data) + sum(len(b) for _, b in checked.extras)


def test_obj_material_library_and_textures_follow_the_rules(tmp_path: Path) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text(SECRET)
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "tex.png").write_bytes(_png())
    (robot / "good.mtl").write_text(
        f"newmtl a\nKd 1 0 0\nmap_Kd -s 1 1 1 tex.png\nmap_Ks {secret}\nbump ../secret.txt\n"
    )
    obj = "mtllib good.mtl\nmtllib ../secret.txt\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n"
    (robot / "l1.obj").write_text(obj + "call ../secret.txt\ncsh cat /etc/passwd\n")
    checked = check_mesh(robot / "l1.obj", MeshFolders.of(robot))
    assert [(f.kind, f.status) for f in checked.files] == [
        ("material library", "ok"),
        ("image", "ok"),
        ("image", "refused"),
        ("image", "refused"),
        ("material library", "refused"),
    ]
    everything = checked.data + b"".join(data for _, data in checked.extras)
    assert SECRET.encode() not in everything and b"secret" not in everything
    assert b"csh" not in checked.data and b"call" not in checked.data
    mtl = next(data for name, data in checked.extras if name.endswith(".mtl"))
    assert re.search(rb"map_Kd -s 1 1 1 [0-9a-f]{32}\.png", mtl) and b"map_Ks" not in mtl


def test_links_out_of_a_downloaded_description_are_never_followed(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # A description may ship links: `meshes -> ../private` (a private mesh drawn into a page
    # the user shares), a texture linked to a private image. Their targets must be inside too.
    private = tmp_path / "private"
    private.mkdir()
    (private / "part.stl").write_bytes(_stl(5))
    (private / "photo.png").write_bytes(_png())
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "meshes").symlink_to(private, target_is_directory=True)
    urdf = _arm(robot, "meshes/part.stl")
    report = tp.inspect_urdf(urdf)
    assert [m.status for m in report.meshes] == ["refused", "refused"]  # visual, collision
    with caplog.at_level("WARNING"):
        _, geometry = viz.visual_model(tp.PinocchioModel.from_urdf(urdf))
    assert [g.meshPath for g in geometry.geometryObjects] == ["BOX"]  # a placeholder
    assert any("symbolic link out of" in w for w in _warnings(caplog))
    # A texture named by an OBJ's material library, linked out of the folder.
    (robot / "tex.png").symlink_to(private / "photo.png")
    (robot / "m.mtl").write_text("newmtl a\nKd 1 0 0\nmap_Kd tex.png\n")
    (robot / "l1.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n")
    checked = check_mesh(robot / "l1.obj", MeshFolders.of(robot))
    assert [(f.kind, f.status) for f in checked.files] == [
        ("material library", "ok"),
        ("image", "refused"),
    ]
    assert "through a symbolic link" in str(checked.files[1].reason)
    assert _png() not in b"".join(data for _, data in checked.extras)


def test_a_collision_mesh_for_mujoco_reads_only_its_checked_files(tmp_path: Path) -> None:
    # Contacts on the MuJoCo plant convert a glTF or Collada collision mesh with trimesh: it
    # gets the checked bytes and only the files that passed, never the disk (it was handed the
    # path, and read a buffer named anywhere).
    from _required import require

    require("mujoco")
    from tsmc_pin.simulation import MujocoPlant

    secret = tmp_path / "secret.bin"
    secret.write_bytes(_gltf_buffer())  # a valid buffer: it would load if it were followed
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "l1.gltf").write_text(_gltf(str(secret)))
    arm = tp.PinocchioModel.from_urdf(_arm(robot, "l1.gltf"))
    opened: list[str] = []

    def audit(event: str, args: tuple[object, ...]) -> None:
        if event == "open" and isinstance(args[0], str) and args[0].endswith("secret.bin"):
            opened.append(args[0])

    sys.addaudithook(audit)  # stays installed: it only notes this test's secret
    with pytest.raises(tp.UrdfError, match=r"buffer .*outside") as refused:
        MujocoPlant(arm, contacts="floor")
    assert opened == [] and "l1.gltf" in str(refused.value)


def test_gltf_buffer_outside_the_folders_is_never_read(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    secret = tmp_path / "secret.bin"
    secret.write_bytes(_gltf_buffer())  # a valid buffer: it would load if it were followed
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "l1.gltf").write_text(_gltf(str(secret)))
    urdf = _arm(robot, "l1.gltf")
    with caplog.at_level("WARNING"):
        _, geometry = viz.visual_model(tp.PinocchioModel.from_urdf(urdf))
    assert [g.meshPath for g in geometry.geometryObjects] == ["BOX"]  # a placeholder
    assert any("buffer" in w and "outside" in w for w in _warnings(caplog))


def test_gltf_and_glb_inside_the_folder_are_drawn(tmp_path: Path) -> None:
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "buffer.bin").write_bytes(_gltf_buffer())
    (robot / "l1.gltf").write_text(_gltf("buffer.bin"))
    document = json.loads(_gltf("x"))
    del document["buffers"][0]["uri"]
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    binary = _gltf_buffer()
    body = struct.pack("<II", len(text), 0x4E4F534A) + text
    body += struct.pack("<II", len(binary), 0x004E4942) + binary
    (robot / "l2.glb").write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body)
    for name in ("l1.gltf", "l2.glb"):
        checked = check_mesh(robot / name, MeshFolders.of(robot))
        assert checked.triangles == 1
        _, geometry = viz.visual_model(tp.PinocchioModel.from_urdf(_arm(robot, name)))
        (mesh,) = geometry.geometryObjects
        assert Path(mesh.meshPath).parent == mesh_files.store_dir()
        assert mesh.geometry.num_tris == 1


def test_the_viewer_hands_pinocchio_only_checked_copies(tmp_path: Path) -> None:
    robot = tmp_path / "robot"
    (robot / "meshes").mkdir(parents=True)
    (robot / "meshes" / "l1.stl").write_bytes(_stl(2))
    urdf = _arm(robot, "meshes/l1.stl")
    model = tp.PinocchioModel.from_urdf(urdf)
    import pinocchio as pin

    texts = []
    real = pin.buildGeomFromUrdfString

    def spy(model: object, text: str, *args: object) -> object:
        texts.append(text)
        return real(model, text, *args)

    pin.buildGeomFromUrdfString = spy
    try:
        _, geometry = viz.visual_model(model)
    finally:
        pin.buildGeomFromUrdfString = real
    (text,) = texts
    names = re.findall(r'filename="([^"]*)"', text)
    assert names and all(Path(n).parent == mesh_files.store_dir() for n in names)
    assert "<collision" not in text
    assert geometry.geometryObjects[0].meshPath == names[0]
    # The copy of a binary STL has a neutral header: no loader can take it for ASCII.
    assert Path(names[0]).read_bytes()[:5] != b"solid"


# 10.2: package:// only in the folders the user names and the description's own tree.


def test_package_uri_never_reaches_a_parent_of_the_description(tmp_path: Path) -> None:
    # /tmp/robot.urdf must not reach /etc/passwd through package://etc/passwd.
    with pytest.raises(tp.UrdfError, match="not found"):
        resolve_mesh_path("package://etc/passwd", "/tmp")
    downloads = tmp_path / "home" / "Downloads"
    downloads.mkdir(parents=True)
    (tmp_path / "home" / "secret.stl").write_bytes(_stl())
    (tmp_path / "home" / "other_pkg").mkdir()
    (tmp_path / "home" / "other_pkg" / "x.stl").write_bytes(_stl())
    for uri in ("package://home/secret.stl", "package://other_pkg/x.stl"):
        located = urdf_mod.locate_mesh(uri, MeshFolders.of(downloads))
        assert located.status == "missing" and located.path is None, uri
    # An ancestor named like the package is one only if it holds a package.xml.
    located = urdf_mod.locate_mesh("package://home/secret.stl", MeshFolders.of(downloads))
    assert "no package.xml" in (located.hint or "")
    (tmp_path / "home" / "package.xml").write_text("<package/>")
    found = urdf_mod.locate_mesh("package://home/secret.stl", MeshFolders.of(downloads))
    assert found.path == tmp_path / "home" / "secret.stl"


def test_package_search_order_and_ros_paths(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    robot = tmp_path / "robot"
    robot.mkdir()
    ros1 = tmp_path / "ros1" / "src"
    ros2 = tmp_path / "ros2" / "install"
    cmake = tmp_path / "cmake"
    for base in (ros1, ros2 / "share", cmake / "share"):
        (base / "pkg" / "meshes").mkdir(parents=True)
        (base / "pkg" / "meshes" / "a.stl").write_bytes(_stl())
    uri = "package://pkg/meshes/a.stl"
    monkeypatch.setenv("CMAKE_PREFIX_PATH", str(cmake))  # a build setting: not searched
    with pytest.raises(tp.UrdfError, match="not found"):
        resolve_mesh_path(uri, robot)
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{ros2}{os.pathsep}relative/ignored")
    assert resolve_mesh_path(uri, robot) == ros2 / "share" / "pkg" / "meshes" / "a.stl"
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(ros1))
    assert resolve_mesh_path(uri, robot) == ros1 / "pkg" / "meshes" / "a.stl"
    user = tmp_path / "user"
    (user / "pkg" / "meshes").mkdir(parents=True)
    (user / "pkg" / "meshes" / "a.stl").write_bytes(_stl())
    assert resolve_mesh_path(uri, robot, [user]) == user / "pkg" / "meshes" / "a.stl"
    # Absolute names inside a ROS package folder are allowed too (xacro's $(find pkg)).
    absolute = str(ros1 / "pkg" / "meshes" / "a.stl")
    assert resolve_mesh_path(absolute, robot) == Path(absolute)
    assert meshes.package_search_dirs(robot / "arm.urdf", [user]) == [
        user,
        ros1,
        ros2 / "share",
    ]


# 11.3: a colcon --symlink-install workspace.


@pytest.mark.skipif(not hasattr(os, "symlink"), reason="needs symbolic links")
def test_symlink_install_workspace(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    source = tmp_path / "ws" / "src" / "my_arm"
    installed = tmp_path / "ws" / "install" / "my_arm" / "share" / "my_arm"
    for folder in ("urdf", "meshes"):
        (source / folder).mkdir(parents=True)
        (installed / folder).mkdir(parents=True)
    (source / "package.xml").write_text("<package><name>my_arm</name></package>")
    (source / "meshes" / "l1.stl").write_bytes(_stl(3))
    _arm(source / "urdf", "package://my_arm/meshes/l1.stl", name="my_arm.urdf")
    _arm(source / "urdf", "../meshes/l1.stl", name="relative.urdf")
    for relative in ("package.xml", "meshes/l1.stl", "urdf/my_arm.urdf", "urdf/relative.urdf"):
        (installed / relative).symlink_to(source / relative)
    # The installed files link out of the install folder: refused unread until the sources
    # are named (a downloaded package's package.xml link must not admit any folder).
    for name in ("my_arm.urdf", "relative.urdf"):
        report = tp.inspect_urdf(installed / "urdf" / name)
        assert not report.ok
        assert f"--package-dir {tmp_path / 'ws' / 'src'}" in str(report.meshes[0].hint)
        assert "symbolic link out of" in str(report.meshes[0].reason)
    sources = [tmp_path / "ws" / "src"]
    with caplog.at_level("WARNING"):
        for name in ("my_arm.urdf", "relative.urdf"):
            urdf = installed / "urdf" / name
            report = tp.inspect_urdf(urdf, package_dirs=sources)
            assert report.ok, report.mesh_problems
            assert report.meshes[0].path in (
                installed / "meshes" / "l1.stl",  # relative: the installed link
                source / "meshes" / "l1.stl",  # package://: found in the named sources first
            )
            model = tp.PinocchioModel.from_urdf(urdf, package_dirs=sources)
            _, geometry = viz.visual_model(model)
            assert geometry.geometryObjects[0].geometry.num_tris == 3
    assert _warnings(caplog) == []


@pytest.mark.parametrize("named_by", ["--package-dir", "ROS_PACKAGE_PATH"])
def test_a_package_linked_into_a_named_folder_needs_its_target_named(
    named_by: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # ROS 1 practice: catkin_ws/src/my_robot -> ~/repos/my_robot. Following the links of a
    # named folder let a download's own links in (a folder named through a link, a folder
    # inside the download, a chain of links), so the target's folder is named too; the
    # warning says which.
    repos = tmp_path / "repos" / "my_robot"
    (repos / "meshes").mkdir(parents=True)
    (repos / "package.xml").write_text("<package><name>my_robot</name></package>")
    (repos / "meshes" / "l1.stl").write_bytes(_stl(4))
    src = tmp_path / "catkin_ws" / "src"
    src.mkdir(parents=True)
    (src / "my_robot").symlink_to(repos, target_is_directory=True)
    urdf = _arm(tmp_path / "robot", "package://my_robot/meshes/l1.stl")
    dirs: list[Path] = []
    if named_by == "ROS_PACKAGE_PATH":
        monkeypatch.setenv("ROS_PACKAGE_PATH", str(src))
    else:
        dirs = [src]
    report = tp.inspect_urdf(urdf, package_dirs=dirs)
    assert [m.status for m in report.meshes] == ["refused", "refused"]
    assert f"--package-dir {tmp_path / 'repos'}" in str(report.meshes[0].hint)
    report = tp.inspect_urdf(urdf, package_dirs=[*dirs, tmp_path / "repos"])
    assert report.ok, report.mesh_problems


@pytest.mark.parametrize("how", ["inside the download", "through a link", "the download"])
def test_a_downloads_own_links_stay_refused_whatever_folder_is_named(
    how: str, tmp_path: Path
) -> None:
    private = tmp_path / "private"
    private.mkdir()
    (private / "part.stl").write_bytes(_stl(2))
    download = tmp_path / "real" / "download"
    (download / "deps").mkdir(parents=True)
    (tmp_path / "alias").symlink_to(tmp_path / "real", target_is_directory=True)
    (download / "evil").symlink_to(private, target_is_directory=True)
    (download / "deps" / "evil").symlink_to(private, target_is_directory=True)
    urdf = _arm(download, "package://evil/part.stl")
    named = {
        "inside the download": download / "deps",
        "through a link": tmp_path / "alias" / "download",
        "the download": download,
    }[how]
    report = tp.inspect_urdf(urdf, package_dirs=[named])
    assert [m.status for m in report.meshes] == ["refused", "refused"], report.meshes


def test_links_next_to_a_description_make_no_folder_a_package(tmp_path: Path) -> None:
    # `pkg -> /` beside the description, or a package.xml linked to any file, admits nothing.
    private = tmp_path / "private"
    private.mkdir()
    (private / "part.stl").write_bytes(_stl(2))
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "pkg").symlink_to(tmp_path, target_is_directory=True)
    (robot / "package.xml").symlink_to(private / "part.stl")
    (robot / "root").symlink_to("/", target_is_directory=True)
    for uri in ("package://pkg/private/part.stl", f"root{private}/part.stl"):
        report = tp.inspect_urdf(_arm(robot, uri))
        assert [m.status for m in report.meshes] == ["refused", "refused"], uri


# 10.11: bounds, before any native code sees the file.


def _refuse_native(monkeypatch: pytest.MonkeyPatch) -> None:
    import coal
    import pinocchio as pin

    def native(*args: object, **kwargs: object) -> None:
        raise AssertionError("a refused mesh reached native code")

    monkeypatch.setattr(pin, "buildGeomFromUrdfString", native)
    monkeypatch.setattr(coal, "MeshLoader", native)


def test_a_huge_face_is_refused_before_assimp(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # 120 kB; assimp takes 60-90 s to split this face into triangles.
    robot = tmp_path / "robot"
    robot.mkdir()
    face = " ".join(str(i % 4 + 1) for i in range(60_000))
    (robot / "l1.obj").write_text(f"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf {face}\n")
    model = tp.PinocchioModel.from_urdf(_arm(robot, "l1.obj"))
    _refuse_native(monkeypatch)
    with pytest.raises(tp.MeshError, match=r"60000 vertices, more than the limit of 256") as err:
        viz.visual_model(model)
    assert err.value.status == "too large" and "link 'l1'" in err.value.reason


def test_many_large_polygons_are_refused(tmp_path: Path) -> None:
    faces = "\n".join("f " + " ".join(str(i + 1) for i in range(200)) for _ in range(60))
    vertices = "\n".join(f"v {i} 0 {i % 7}" for i in range(200))
    (tmp_path / "l1.obj").write_text(vertices + "\n" + faces + "\n")
    limits = MeshLimits(polygon_vertices=10_000)
    with pytest.raises(tp.MeshError, match="12000 vertices in all, more than the limit of 10000"):
        check_mesh(tmp_path / "l1.obj", MeshFolders.of(tmp_path), limits)
    assert check_mesh(tmp_path / "l1.obj", MeshFolders.of(tmp_path)).triangles == 60 * 198


def test_a_huge_file_is_refused_without_reading_it(tmp_path: Path) -> None:
    huge = tmp_path / "l1.stl"
    with open(huge, "wb") as stream:  # sparse: nothing is written to disk
        stream.truncate(mesh_files.LIMITS.file_bytes + 1)
    with pytest.raises(tp.MeshError, match=r"32.0 MiB, more than the limit of 32.0 MiB"):
        check_mesh(huge, MeshFolders.of(tmp_path))


def test_triangle_and_total_bounds(tmp_path: Path) -> None:
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "l1.stl").write_bytes(_stl(50))
    with pytest.raises(tp.MeshError, match="50 triangles, more than the limit of 40"):
        check_mesh(robot / "l1.stl", MeshFolders.of(robot), MeshLimits(file_triangles=40))
    urdf = _arm(robot, "l1.stl")
    root = urdf_mod.parse_urdf_xml(urdf, urdf.read_text())
    visuals = meshes.visual_files(urdf, root)
    assert (visuals.size, visuals.triangles) == (84 + 50 * 50, 50)
    with pytest.raises(tp.MeshError, match=r"add up to .* more than the limit"):
        meshes.visual_files(urdf, root, limits=MeshLimits(total_bytes=1000))
    with pytest.raises(tp.MeshError, match=r"50 triangles .*more than the limit of 10 for one"):
        meshes.visual_files(urdf, root, limits=MeshLimits(total_triangles=10))
    # A Collada node instanced over and over counts every instance.
    nodes = "".join(f'<node id="c{i}"><instance_node url="#n"/></node>' for i in range(100))
    (robot / "l2.dae").write_text(_dae(extra=nodes))
    assert check_mesh(robot / "l2.dae", MeshFolders.of(robot)).triangles == 101
    with pytest.raises(tp.MeshError, match="draws 101 triangles"):
        check_mesh(robot / "l2.dae", MeshFolders.of(robot), MeshLimits(file_triangles=100))


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_a_fifo_mesh_or_texture_is_never_waited_on(tmp_path: Path) -> None:
    robot = tmp_path / "robot"
    robot.mkdir()
    os.mkfifo(robot / "l1.stl")
    os.mkfifo(robot / "tex.png")
    (robot / "l2.dae").write_text(_dae(("tex.png",)))
    script = textwrap.dedent(
        f"""
        from pathlib import Path
        import tsmc_pin as tp
        from tsmc_pin.descriptions.mesh_files import check_mesh
        from tsmc_pin.descriptions import MeshFolders
        folders = MeshFolders.of({str(robot)!r})
        try:
            check_mesh(Path({str(robot / "l1.stl")!r}), folders)
        except tp.MeshError as err:
            print(err.status, err.reason)
        print([f.status for f in check_mesh(Path({str(robot / "l2.dae")!r}), folders).files])
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert "refused not a regular file" in done.stdout and "['refused']" in done.stdout


# 10.15: broken meshes, caught up front with the real reason.

BROKEN: dict[str, tuple[bytes, str]] = {
    "lying.stl": (b"\0" * 80 + struct.pack("<I", 2**31), "claims 2147483648 triangles"),
    "empty.stl": (b"", "the file is empty"),
    "no_triangles.stl": (b"\0" * 80 + struct.pack("<I", 0), "the STL has no triangles"),
    "ascii_empty.stl": (b"solid x\nendsolid x\n", "the STL has no triangles"),
    "truncated.stl": (_stl(10)[:-25], "claims 10 triangles .* the file has 559 bytes"),
    "short.stl": (b"garbage", "too short for a binary STL"),
    "nan.stl": (
        _stl(1)[:84] + struct.pack("<12fH", 0, 0, 1, *([float("nan")] * 9), 0),
        "not finite",
    ),
    "ascii_text.stl": (
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 zero\nvertex 1 0 0\n"
        b"vertex 0 1 0\nendloop\nendfacet\nendsolid x\n",
        "not a number",
    ),
    "bad_index.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "names vertex 9, but the file"),
    "zero_index.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "OBJ indices start at 1"),
    "negative_index.obj": (b"v 0 0 0\nf -1 -2 -3\nv 1 0 0\n", "vertex -2, but the file has 1"),
    "texture_index.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/1\n", "texture"),
    "no_faces.obj": (b"v 0 0 0\nv 1 0 0\n", "no faces"),
    "text_index.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "not an integer"),
    "not_xml.dae": (b"<COLLADA><unclosed>", "not well-formed XML"),
    "doctype.dae": (
        b'<!DOCTYPE c [<!ENTITY e SYSTEM "file:///etc/passwd">]><COLLADA>&e;</COLLADA>',
        "declares a DOCTYPE",
    ),
    "wrong_root.dae": (b"<mesh/>", "root element is <mesh>"),
    "bad_index.dae": (_dae(p="0 1 7").encode(), "names index 7 of '#v', which has 3 values"),
    "short_array.dae": (_dae().replace('count="9">', 'count="90">').encode(), "declares 90"),
    "no_scene.dae": (_dae().replace('url="#g"', 'url="#nothing"').encode(), "does not exist"),
    "no_vertex.dae": (_dae().replace('semantic="VERTEX"', 'semantic="FOO"').encode(), "VERTEX"),
    "bad_index.gltf": (_gltf("", index=9).encode(), "names vertex 9, but its primitive has 3"),
    "not_json.gltf": (b"{", "not glTF JSON"),
}


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_meshes_are_refused_with_the_real_reason(name: str, tmp_path: Path) -> None:
    data, pattern = BROKEN[name]
    (tmp_path / name).write_bytes(data)
    with pytest.raises(tp.MeshError) as err:
        check_mesh(tmp_path / name, MeshFolders.of(tmp_path))
    assert err.value.status == "broken"
    assert re.search(pattern, err.value.reason), err.value.reason
    assert "\n" not in str(err.value)


def test_valid_meshes_of_each_format_pass(tmp_path: Path) -> None:
    ascii_stl = b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
    ascii_stl += b"vertex 0 1 0\nendloop\nendfacet\nendsolid x\n"
    cases = {
        "a.stl": (_stl(4), 4),
        "b.stl": (ascii_stl, 1),
        "solid_header.stl": (b"solid" + _stl(2)[5:], 2),  # SolidWorks writes binaries so
        "c.obj": (
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nf 1/1 2/1 3/1 4/1\nf -1 -2 -3\n",
            3,
        ),
        "d.dae": (_dae().encode(), 1),
    }
    for name, (data, triangles) in cases.items():
        (tmp_path / name).write_bytes(data)
        assert check_mesh(tmp_path / name, MeshFolders.of(tmp_path)).triangles == triangles, name


def test_an_unsupported_format_is_a_placeholder(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    (tmp_path / "l1.3ds").write_bytes(b"MM\x00\x00")
    with caplog.at_level("WARNING"):
        _, geometry = viz.visual_model(tp.PinocchioModel.from_urdf(_arm(tmp_path, "l1.3ds")))
    assert geometry.geometryObjects[0].meshPath == "BOX"
    assert any("format .3ds is not drawn" in w for w in _warnings(caplog))


def test_mesh_error_pickles_with_its_data() -> None:
    import pickle

    error = tp.MeshError("/r/arm.urdf", "link 'l1': mesh 'x.stl': broken", "fix it", "/r/x.stl")
    copy = pickle.loads(pickle.dumps(error))
    assert isinstance(copy, tp.UrdfError) and vars(copy) == vars(error)


def test_example_robot_data_meshes_all_pass() -> None:
    # The manufacturers' meshes (Collada with textures, OBJ with .mtl, STL) are not refused.
    from test_urdf_arms import _robot_data_share

    share = _robot_data_share()
    if share is None:
        pytest.skip("example-robot-data is not installed")
    robots = share / "example-robot-data" / "robots"
    urdf = robots / "ur_description" / "urdf" / "ur5_robot.urdf"
    model = tp.PinocchioModel.from_urdf(urdf, [share])
    visuals = viz.check_visuals(model)
    assert len(visuals.meshes) == 7 and not visuals.placeholders
    folders = MeshFolders.of(robots, [share])
    for name in (
        "anymal_c_simple_description/meshes/hatch.dae",
        "solo_description/meshes/plane.obj",
    ):
        checked = check_mesh(robots / name, folders)
        assert checked.triangles > 0
        assert any(f.kind == "image" for f in checked.files)


# 11.2: visual files never block the dynamics; the viewer draws what it has.


def _visual_only_arm(tmp_path: Path, case: str) -> Path:
    robot = tmp_path / "robot"
    robot.mkdir(parents=True, exist_ok=True)
    (tmp_path / "secret.stl").write_bytes(_stl())
    if case == "missing_mesh":
        return _arm(robot, "meshes/gone.stl")
    if case == "escaping_mesh":
        return _arm(robot, "../secret.stl")
    if case == "missing_texture":
        (robot / "l1.stl").write_bytes(_stl())
        material = '<material name="m"><texture filename="textures/gone.png"/></material>'
        return _arm(robot, "l1.stl", extra=material)
    if case == "missing_image":
        (robot / "l1.dae").write_text(_dae(("gone.png",)))
        return _arm(robot, "l1.dae")
    raise AssertionError(case)


VISUAL_ONLY = {
    "missing_mesh": "mesh 'meshes/gone.stl' not found",
    "escaping_mesh": "mesh '../secret.stl' points outside",
    "missing_texture": "texture 'textures/gone.png' not found",
    "missing_image": "image 'gone.png' dropped: not found",
}


@pytest.mark.parametrize("case", sorted(VISUAL_ONLY))
def test_visual_only_problems_warn_and_the_commands_go_on(
    case: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    urdf = str(_visual_only_arm(tmp_path, case))
    run = tmp_path / "run.npz"
    page = tmp_path / "page.html"
    with caplog.at_level("WARNING"):
        assert main(["simulate", "--urdf", urdf, "--duration", "0.05", "--save", str(run)]) == 0
        assert main(["verify", "--urdf", urdf, "--samples", "5"]) == 0
        inspect_status = main(["inspect", "--urdf", urdf])
        printed = capsys.readouterr().out
        assert main(["view", "--urdf", urdf, "--result", str(run), "--html", str(page)]) == 0
    assert page.is_file()
    assert inspect_status == 1  # inspect lists it as a problem ...
    assert "tsmc-pin can simulate it" in printed  # ... and says the arm is fine
    assert re.search(VISUAL_ONLY[case].replace("(", r"\("), printed.replace("\n", " ")) or (
        case == "missing_image" and "gone.png" in printed and "dropped" not in printed
    ), printed
    found = [w for w in _warnings(caplog) if re.search(VISUAL_ONLY[case], w)]
    assert found, _warnings(caplog)
    assert len(found) == len(set(found))  # each warning once, not once per command
    assert SECRET.encode() not in _page_bytes(page)
    if case in ("missing_mesh", "escaping_mesh"):  # the viewer marks what is missing
        assert b"BoxGeometry" in _page_bytes(page)


@pytest.mark.parametrize(
    ("name", "pattern"),
    [
        ("lying.stl", "claims 2147483648 triangles"),
        ("empty.stl", "the file is empty"),
        ("bad_index.obj", "names vertex 9"),
        ("not_xml.dae", "not well-formed XML"),
        ("huge_face.obj", "60000 vertices, more than the limit of 256"),
    ],
)
@pytest.mark.parametrize("command", ["view", "simulate"])
def test_refused_meshes_exit_2_with_one_line_before_any_work(
    name: str,
    pattern: str,
    command: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    robot = tmp_path / "robot"
    robot.mkdir()
    if name == "huge_face.obj":
        face = " ".join(str(i % 3 + 1) for i in range(60_000))
        (robot / name).write_text(f"v 0 0 0\nv 1 0 0\nv 0 1 0\nf {face}\n")
    else:
        (robot / name).write_bytes(BROKEN[name][0])
    urdf = _arm(robot, name)
    page = tmp_path / "page.html"
    import tsmc_pin.simulation

    def no_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("the run started before the mesh was checked")

    replace_everywhere(monkeypatch, tsmc_pin.simulation, "simulate", no_run)
    monkeypatch.setattr(tsmc_pin.cli.view, "default_run", no_run)
    _refuse_native(monkeypatch)
    argv = [command, "--urdf", str(urdf), "--html", str(page)]
    assert main(argv) == 2
    line = _assert_one_error_line(capsys.readouterr().err, pattern)
    assert "link 'l1'" in line and name in line and str(urdf) in line
    assert not page.exists()
    # Without a viewer the mesh is not needed, and not read: the dynamics commands run.
    monkeypatch.undo()
    assert main(["verify", "--urdf", str(urdf), "--samples", "5"]) == 0


def test_instancing_bombs_cycles_and_deep_nesting_are_refused(tmp_path: Path) -> None:
    def dae(library: str, first: str) -> bytes:
        text = _dae().replace(
            '<node id="n"><instance_geometry url="#g"/></node>',
            f'<node id="n"><instance_node url="#{first}"/></node>',
        )
        return text.replace(
            "<library_visual_scenes>",
            f"<library_nodes>{library}</library_nodes><library_visual_scenes>",
        ).encode()

    twice = "".join(
        f'<node id="c{i}"><instance_node url="#c{i + 1}"/><instance_node url="#c{i + 1}"/></node>'
        for i in range(60)
    )
    deep = "".join(f'<node id="d{i}"><instance_node url="#d{i + 1}"/></node>' for i in range(5000))
    leaf = '<node id="{}"><instance_geometry url="#g"/></node>'
    document = json.loads(_gltf("", index=1))
    document["nodes"] = [{"children": [i + 1, i + 1]} for i in range(60)] + [{"mesh": 0}]
    cases = {
        "bomb.dae": (dae(twice + leaf.format("c60"), "c0"), "too large", "2\\^60|draws 1152921"),
        "deep.dae": (dae(deep + leaf.format("d5000"), "d0"), "broken", "nested too deeply"),
        "cycle.dae": (
            dae(
                '<node id="x"><instance_node url="#y"/></node>'
                '<node id="y"><instance_node url="#x"/></node>',
                "x",
            ),
            "broken",
            "node 'x' instances itself",
        ),
        "bomb.gltf": (json.dumps(document).encode(), "too large", "1152921504606846976 triangles"),
    }
    for name, (data, status, pattern) in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(tp.MeshError) as err:
            check_mesh(tmp_path / name, MeshFolders.of(tmp_path))
        assert err.value.status == status, (name, err.value.reason)
        assert re.search(pattern, err.value.reason), (name, err.value.reason)


def test_many_missing_files_are_summed_up(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    urdf = _arm(tmp_path, "package://gone_pkg/m0.stl")
    text = urdf.read_text()
    visuals = "".join(
        f'<visual><geometry><mesh filename="package://gone_pkg/m{i}.stl"/></geometry></visual>'
        for i in range(1, 6)
    )
    urdf.write_text(text.replace("<collision>", visuals + "<collision>"))
    with caplog.at_level("WARNING"):
        tp.PinocchioModel.from_urdf(urdf)
    warnings = _warnings(caplog)
    assert len(warnings) == meshes.WARN_EACH + 1
    assert "m0.stl" in warnings[0] and "(hint: pass the folder that contains" in warnings[0]
    summary = f"and 3 more mesh or texture files cannot be used (tsmc-pin inspect --urdf {urdf}"
    assert warnings[-1].startswith(f"{urdf}: {summary}"), warnings[-1]


def test_a_mesh_assimp_still_refuses_is_named_with_assimp_s_reason(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # What the checks pass and assimp refuses all the same: the page is refused naming the
    # link and the mesh, with assimp's reason (not coal's first line, as before).
    import coal
    import pinocchio as pin

    for index in (1, 2):
        (tmp_path / f"l{index}.stl").write_bytes(_stl(index))
    urdf = _arm(tmp_path, "l1.stl")
    urdf.write_text(
        urdf.read_text().replace(
            "<collision>",
            '<visual><geometry><mesh filename="l2.stl"/></geometry></visual><collision>',
        )
    )
    model = tp.PinocchioModel.from_urdf(urdf)
    bad = mesh_files.store(check_mesh(tmp_path / "l2.stl", MeshFolders.of(tmp_path)))
    message = (
        "From file: /project/src/mesh_loader/assimp.cpp\nin function: void load()\nat line: 91\n"
        f"message: Could not load resource {bad}\nInvalid data index (33/3)\n"
        "Hint: the mesh directory may be wrong.\n"
    )
    real = coal.MeshLoader

    class Loader:
        def load(self, path: str) -> object:
            if path == str(bad):
                raise RuntimeError(message)
            return real().load(path)

    def geometry(*args: object) -> None:
        raise ValueError(message)

    monkeypatch.setattr(coal, "MeshLoader", Loader)
    monkeypatch.setattr(pin, "buildGeomFromUrdfString", geometry)
    with pytest.raises(tp.MeshError) as err:
        viz.visual_model(model)
    assert err.value.reason == (
        "link 'l1': mesh 'l2.stl': assimp cannot read it: Invalid data index (33/3)"
    )


def test_the_total_bound_refuses_before_reading_the_rest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    urdf = _arm(tmp_path, "m0.stl")
    visuals = "".join(
        f'<visual><geometry><mesh filename="m{i}.stl"/></geometry></visual>' for i in range(1, 5)
    )
    urdf.write_text(urdf.read_text().replace("<collision>", visuals + "<collision>"))
    for i in range(5):
        (tmp_path / f"m{i}.stl").write_bytes(_stl(10 + i))  # distinct files of ~600 bytes
    read: list[str] = []
    real = mesh_files.check_mesh

    def counting(path: Path, *args: object) -> object:
        read.append(Path(path).name)
        return real(path, *args)

    monkeypatch.setattr(mesh_files, "check_mesh", counting)
    root = urdf_mod.parse_urdf_xml(urdf, urdf.read_text())
    with pytest.raises(tp.MeshError, match=r"the largest, of link 'l1': m1.stl"):
        meshes.visual_files(urdf, root, limits=MeshLimits(total_bytes=1000))
    assert read == ["m0.stl", "m1.stl"]
    with pytest.raises(tp.MeshError, match="more than 3 visual mesh files, the limit"):
        meshes.visual_files(urdf, root, limits=MeshLimits(files=3))
    # inspect reports the ones it did not read, and stops reading too.
    read.clear()
    refs = meshes.references_in_tree(urdf, root, contents=True, limits=MeshLimits(total_bytes=1000))
    visual = [r for r in refs if r.element == "visual"]
    assert [r.status for r in visual] == ["ok", "ok", "too large", "too large", "too large"]
    assert "not read: the visual meshes before it already pass" in (visual[2].reason or "")
    assert read == ["m0.stl", "m1.stl"]
