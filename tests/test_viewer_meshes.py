"""Visual meshes converted to three.js geometry (tsmc_pin.viz.meshes) and what the scene sends.

Every fixture is generated here or in :mod:`_mesh_fixtures`. What is checked: each format's
materials, textures, vertex colours, normals, node transforms and Collada units; that only the
checked bytes are read (an audit hook sees no file opened); the URDF colour against the
file's; the lowering to three.js JSON; the scene's commands (no meshcat mesh loader, no
``set_property("color")``, the ghost in its own material); camera framing with a mesh scale;
the page's labels; and the kinematic model being the dynamics model's own.
"""

from __future__ import annotations

import base64
import io
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from _mesh_fixtures import (
    BLUE,
    GREEN,
    MTL,
    RED,
    box_quads,
    collada,
    collada_three_materials,
    format_arm,
    glb_two_materials,
    gltf_textured,
    image,
    obj_mixed,
    obj_vertex_colours,
    stl,
    write_arm,
)

import tsmc_pin as tp
from tsmc_pin import viz
from tsmc_pin.errors import MeshError
from tsmc_pin.viz import meshes
from tsmc_pin.viz.meshes import MeshSource, convert, meshcat_object, part_colours
from tsmc_pin.viz.page import SceneRecorder, scene_html
from tsmc_pin.viz.scene import GHOST_MATERIAL, _local_corners

SECRET = b"TOP-SECRET-91c2"


def rgb(part: meshes.Part) -> tuple[float, ...]:
    return tuple(round(c, 3) for c in part.rgba)


def textured_obj() -> MeshSource:
    files = {"parts.mtl": MTL.encode(), "checker.png": image()}
    return MeshSource("mixed.obj", "obj", obj_mixed().encode(), files)


def decoded(recorder: SceneRecorder) -> list[dict]:
    import umsgpack

    return [umsgpack.unpackb(c) for c in recorder.commands]


# Formats.


def test_collada_keeps_each_material_its_texture_and_node_transform() -> None:
    data = collada_three_materials().encode()
    png = image()
    mesh = convert(MeshSource("three.dae", "dae", data, {"checker.png": png}))
    assert sorted(rgb(p) for p in mesh.parts if p.texture is None) == [BLUE, RED]
    (textured,) = [p for p in mesh.parts if p.texture is not None]
    assert textured.texture == png and textured.texture_mime == "image/png"  # the checked bytes
    assert textured.uvs is not None and textured.uvs.shape == (len(textured.positions), 2)
    np.testing.assert_allclose(mesh.bounds, [[-0.03, -0.03, 0], [0.03, 0.03, 0.3]], atol=1e-6)
    moved = collada([(box_quads(), "r")], {"r": RED}, translate=(0.1, 0, 0)).encode()
    np.testing.assert_allclose(
        convert(MeshSource("m.dae", "dae", moved)).bounds[:, 0], [0.07, 0.13], atol=1e-6
    )


def test_collada_unit_is_applied_unless_asked_not_to(monkeypatch) -> None:
    cm = collada([(box_quads(), "r")], {"r": RED}, unit=0.01, up_axis="Y_UP").encode()
    mesh = convert(MeshSource("cm.dae", "dae", cm))
    assert mesh.unit == pytest.approx(0.01)
    np.testing.assert_allclose(mesh.bounds, [[-0.03, -0.03, 0], [0.03, 0.03, 0.3]], atol=1e-6)
    raw = convert(MeshSource("cm.dae", "dae", cm), collada_units=False)  # what coal loads
    np.testing.assert_allclose(raw.bounds, [[-3, -3, 0], [3, 3, 30]], atol=1e-4)
    monkeypatch.setattr(meshes, "COLLADA_UNITS", False)  # the session-wide switch
    np.testing.assert_allclose(convert(MeshSource("cm.dae", "dae", cm)).bounds, raw.bounds)
    assert meshes.collada_unit(b"<COLLADA><asset><unit meter='-2'/></asset></COLLADA>") == 1.0


def test_a_jpeg_texture_is_embedded_as_it_is() -> None:
    jpeg = image(32, (200, 0, 0), "JPEG")
    source = MeshSource(
        "j.dae", "dae", collada_three_materials("wood.jpg").encode(), {"wood.jpg": jpeg}
    )
    (textured,) = [p for p in convert(source).parts if p.texture is not None]
    assert textured.texture == jpeg and textured.texture_mime == "image/jpeg"


def test_obj_with_and_without_texture_coordinates_and_its_material_library() -> None:
    mesh = convert(textured_obj())
    assert mesh.triangles == 12 and len(mesh.parts) == 2
    textured = [p for p in mesh.parts if p.texture is not None]
    assert len(textured) == 1 and textured[0].texture == image() and textured[0].uvs is not None
    (plain,) = [p for p in mesh.parts if p.texture is None]
    assert rgb(plain) == BLUE and plain.own_material  # Kd of the .mtl


def test_obj_without_a_material_library_or_with_a_missing_one() -> None:
    bare = convert(MeshSource("plain.obj", "obj", obj_mixed(None).encode()))
    assert bare.triangles == 12 and not any(p.own_material for p in bare.parts)
    lost = convert(MeshSource("lost.obj", "obj", obj_mixed("gone.mtl").encode()))
    assert lost.triangles == 12
    # trimesh's made-up material for texture coordinates without one is no material.
    assert not any(p.own_material or p.texture is not None for p in lost.parts)
    assert any("'gone.mtl' is not among its checked files" in w for w in lost.warnings)


def test_vertex_colours_and_crease_normals() -> None:
    mesh = convert(MeshSource("c.obj", "obj", obj_vertex_colours().encode()))
    (part,) = mesh.parts
    assert part.colors is not None and part.colors.shape == (len(part.positions), 4)
    assert {tuple(c) for c in part.colors[:, :3].tolist()} == {(255, 0, 0), (255, 217, 0)}
    # The box's faces meet at 90 deg, above the crease angle: every corner takes its face's
    # normal (no smoothing across the edges), pointing out.
    corners = part.positions[part.indices]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    face /= np.linalg.norm(face, axis=1, keepdims=True)
    np.testing.assert_allclose(
        np.einsum("fk,fck->fc", face, part.normals[part.indices]), 1.0, atol=1e-5
    )
    outward = corners.mean(axis=1) - [0, 0, 0.15]
    assert np.all(np.einsum("fk,fk->f", face, outward) > 0)


@pytest.mark.parametrize("ascii", [False, True], ids=["binary", "ascii"])
def test_stl(ascii: bool) -> None:
    mesh = convert(MeshSource("b.stl", "stl", stl(ascii=ascii)))
    assert mesh.triangles == 12 and mesh.vertices == 24  # welded per face: sharp edges
    np.testing.assert_allclose(mesh.bounds[1] - mesh.bounds[0], [0.06, 0.06, 0.3], atol=1e-6)


def test_faceted_normals_are_drawn_flat() -> None:
    # An OBJ whose normals are its faces' own: flat shading, vertices welded by position.
    mesh = convert(MeshSource("mixed.obj", "obj", obj_mixed(None).encode()))
    (part,) = mesh.parts
    assert part.flat and len(part.positions) == 8
    lowered = meshcat_object(mesh).lower()
    assert "normal" not in lowered["geometries"][0]["data"]["attributes"]
    assert lowered["materials"][0]["flatShading"] is True


def test_a_mirroring_node_keeps_the_faces_outward() -> None:
    text = collada([(box_quads(), "r")], {"r": RED}).replace(
        "<translate>0 0 0</translate>", "<scale>-1 1 1</scale>"
    )
    (part,) = convert(MeshSource("m.dae", "dae", text.encode())).parts
    corners = part.positions[part.indices]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    outward = corners.mean(axis=1) - [0, 0, 0.15]
    assert np.all(np.einsum("fk,fk->f", face, outward) > 0)
    if not part.flat:
        assert np.all(np.einsum("fk,fck->fc", face, part.normals[part.indices]) > 0)


def test_glb_materials_and_gltf_with_an_external_buffer_and_texture() -> None:
    mesh = convert(MeshSource("two.glb", "glb", glb_two_materials()))
    assert sorted(rgb(p) for p in mesh.parts) == [BLUE, RED]
    files = gltf_textured()
    document = files.pop("box.gltf")
    textured = convert(MeshSource("box.gltf", "gltf", document, files))
    (part,) = textured.parts
    assert part.texture is not None and part.uvs is not None and len(part.indices) == 12
    with pytest.raises(MeshError, match="trimesh cannot read it"):  # buffers not checked
        convert(MeshSource("box.gltf", "gltf", document, {}))


@pytest.mark.parametrize("data", [b"", b"solid x\nendsolid x\n", b"\x00" * 84])
def test_nothing_to_draw_is_refused(data: bytes) -> None:
    with pytest.raises(MeshError) as caught:
        convert(MeshSource("e.stl", "stl", data))
    assert caught.value.status == "broken" and caught.value.mesh == "e.stl"


def test_a_dtd_never_reaches_an_xml_parser() -> None:
    text = collada_three_materials().replace(
        "<COLLADA", '<!DOCTYPE c [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n<COLLADA', 1
    )
    with pytest.raises(MeshError, match="DOCTYPE"):
        convert(MeshSource("x.dae", "dae", text.encode()))


# Only the checked bytes.


def test_a_file_the_mesh_names_that_is_not_checked_is_left_out(tmp_path: Path) -> None:
    (tmp_path / "checker.png").write_bytes(image())  # on disk, not among the checked files
    source = MeshSource(
        str(tmp_path / "m.obj"), "obj", obj_mixed().encode(), {"parts.mtl": MTL.encode()}
    )
    mesh = convert(source)
    assert all(p.texture is None for p in mesh.parts)
    assert any("'checker.png' is not among its checked files" in w for w in mesh.warnings)


def test_an_image_claiming_too_many_pixels_is_not_decoded(monkeypatch) -> None:
    monkeypatch.setattr(meshes, "MAX_TEXTURE_PIXELS", 255)
    mesh = convert(textured_obj())  # a 16 x 16 texture
    assert all(p.texture is None for p in mesh.parts)
    assert any("Mpx: drawn without it" in w for w in mesh.warnings)


def test_a_large_texture_is_scaled_down(monkeypatch) -> None:
    monkeypatch.setattr(meshes, "MAX_TEXTURE_PX", 8)
    mesh = convert(textured_obj())
    (part,) = [p for p in mesh.parts if p.texture is not None]
    from PIL import Image

    assert Image.open(io.BytesIO(part.texture)).size == (8, 8)
    assert any("16x16 texture is scaled down to 8x8" in w for w in mesh.warnings)


_OPENED: list[str] = []
_RECORDING = [False]


def _audit(event: str, args: tuple) -> None:
    if _RECORDING[0] and event in ("open", "os.open") and args:
        name = str(args[0])
        if not name.endswith((".py", ".pyc", ".so")):
            _OPENED.append(name)


def test_the_conversion_opens_no_file(tmp_path: Path, monkeypatch) -> None:
    # The same names on disk, in the working folder and beside the "mesh": never read.
    for name in ("parts.mtl", "checker.png", "wood.jpg", "gltf_buffer_0.bin"):
        (tmp_path / name).write_bytes(SECRET)
    monkeypatch.chdir(tmp_path)
    files = gltf_textured()
    document = files.pop("box.gltf")
    sources = [
        textured_obj(),
        MeshSource(
            "three.dae", "dae", collada_three_materials().encode(), {"checker.png": image()}
        ),
        MeshSource("j.dae", "dae", collada_three_materials("wood.jpg").encode()),  # not given
        MeshSource(str(tmp_path / "box.gltf"), "gltf", document, files),
        MeshSource("two.glb", "glb", glb_two_materials()),
        MeshSource("b.stl", "stl", stl()),
        MeshSource("c.obj", "obj", obj_vertex_colours().encode()),
    ]
    for source in sources:  # once before, so that every import is done
        meshcat_object(convert(source)).lower()
    if _audit not in getattr(sys, "_tsmc_pin_hooks", []):
        sys.addaudithook(_audit)  # stays for the session: it only records while asked to
        sys._tsmc_pin_hooks = [*getattr(sys, "_tsmc_pin_hooks", []), _audit]  # type: ignore[attr-defined]
    _OPENED.clear()
    _RECORDING[0] = True
    try:
        lowered = [meshcat_object(convert(source)).lower() for source in sources]
    finally:
        _RECORDING[0] = False
    assert _OPENED == []
    import umsgpack

    assert SECRET not in b"".join(umsgpack.packb(x) for x in lowered)
    # The audit hook does see a read (the test can fail).
    _RECORDING[0] = True
    try:
        (tmp_path / "parts.mtl").read_bytes()
    finally:
        _RECORDING[0] = False
    assert _OPENED == [str(tmp_path / "parts.mtl")]


def test_textures_outside_the_folders_never_reach_the_page(tmp_path: Path) -> None:
    secret = tmp_path / "secret.png"
    secret.write_bytes(image(8, (255, 0, 255)) + SECRET)
    robot = tmp_path / "robot"
    inside = image(16, (0, 200, 0))
    urdf = write_arm(
        robot,
        [
            ("out.dae", {"out.dae": collada_three_materials(str(secret))}),
            ("in.dae", {"in.dae": collada_three_materials("in.png"), "in.png": inside}),
        ],
    )
    recorder = SceneRecorder()
    import meshcat

    viz.ArmScene(tp.PinocchioModel.from_urdf(urdf), meshcat.Visualizer(window=recorder))
    blob = b"".join(recorder.commands)
    images = [base64.b64decode(x) for x in re.findall(rb"base64,([A-Za-z0-9+/=]+)", blob)]
    assert SECRET not in blob and all(SECRET not in x for x in images)
    assert inside in images  # the checked texture, as it is


# Colours.


def test_the_urdf_colour_against_the_file_s() -> None:
    three = convert(MeshSource("t.dae", "dae", collada_three_materials().encode()))
    urdf = GREEN
    # A file that colours its parts differently keeps its colours.
    assert sorted(part_colours(three, urdf)) == sorted(p.rgba for p in three.parts)
    one = convert(
        MeshSource(
            "m.obj",
            "obj",
            b"mtllib a.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
            {"a.mtl": b"newmtl a\nKd 0.8 0.8 0.8\n"},
        )
    )
    assert part_colours(one, urdf) == [urdf]  # an exporter's single colour yields to the URDF
    assert part_colours(one, None) == [one.parts[0].rgba]
    bare = convert(MeshSource("b.stl", "stl", stl()))
    assert part_colours(bare, urdf) == [urdf]
    assert part_colours(bare, None) == [meshes.DEFAULT_RGBA]
    textured = convert(textured_obj())
    colours = part_colours(textured, urdf)
    for part, colour in zip(textured.parts, colours):
        assert colour == (part.rgba if part.texture is not None else urdf)


# Meshcat.


def test_lowering_is_three_js_json_with_one_single_material_mesh_per_part() -> None:
    mesh = convert(
        MeshSource("t.dae", "dae", collada_three_materials().encode(), {"checker.png": image()})
    )
    data = meshcat_object(mesh).lower()
    assert data["metadata"]["type"] == "Object"
    assert data["object"]["type"] == "Group" and len(data["object"]["children"]) == 3
    assert all(isinstance(c["material"], str) for c in data["object"]["children"])
    assert {g["type"] for g in data["geometries"]} == {"BufferGeometry"}
    assert len(data["materials"]) == 3 and len(data["textures"]) == 1 and len(data["images"]) == 1
    assert data["images"][0]["url"].startswith("data:image/png;base64,")
    assert data["geometries"][0]["data"]["index"]["type"] == "Uint16Array"
    smooth = meshcat_object(convert(MeshSource("c.obj", "obj", obj_vertex_colours().encode())))
    attributes = smooth.lower()["geometries"][0]["data"]["attributes"]
    assert attributes["normal"]["type"] == "Int8Array" and attributes["normal"]["normalized"]
    assert attributes["color"]["type"] == "Uint8Array" and attributes["color"]["itemSize"] == 4
    ghost = meshcat_object(
        mesh, ghost_rgba=(0, 0, 1, 0.3), material_properties=GHOST_MATERIAL
    ).lower()
    assert ghost["object"]["type"] == "Mesh" and len(ghost["materials"]) == 1
    assert ghost["images"] == [] and ghost["textures"] == []
    (material,) = ghost["materials"]
    assert material["transparent"] is True and material["opacity"] == 0.3
    assert material["color"] == 0x0000FF and material["depthWrite"] is False
    assert "normal" not in ghost["geometries"][0]["data"]["attributes"]


@pytest.mark.parametrize("kind", ["collada", "obj", "stl", "gltf"])
def test_the_scene_sends_converted_meshes_and_no_colour_property(kind: str, tmp_path: Path) -> None:
    model = tp.PinocchioModel.from_urdf(format_arm(tmp_path / kind, kind))
    t = np.linspace(0, 1, 11)
    q = np.zeros((11, model.nq))
    recorder, scene, _ = viz.record_scene(model, viz.Trajectory(t, q, q))
    commands = decoded(recorder)
    objects = [c for c in commands if c["type"] == "set_object" and "/visuals/" in c["path"]]
    arm = [c for c in objects if "/arm/" in c["path"]]
    ghost = [c for c in objects if "/reference/" in c["path"]]
    assert len(arm) == len(ghost) == model.nv == len(scene.meshes)
    for command in objects:
        assert {g["type"] for g in command["object"]["geometries"]} == {"BufferGeometry"}
    for command in ghost:
        (material,) = command["object"]["materials"]
        assert material["opacity"] == pytest.approx(viz.ViewerStyle().ghost_rgba[3])
        assert material["polygonOffset"] is True
    assert not [c for c in commands if c["type"] == "set_property" and c["property"] == "color"]
    assert recorder.labels[commands.index(arm[0])] == f"set_object {arm[0]['path']}"


def test_the_scene_warns_when_a_drawn_mesh_disagrees_with_pinocchio_s(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    cm = collada([(box_quads(), "r")], {"r": RED}, unit=0.01)
    urdf = write_arm(tmp_path, [("cm.dae", {"cm.dae": cm}), ("m.stl", {"m.stl": stl()})])
    with caplog.at_level("WARNING", logger="tsmc_pin.viz"):
        scene = viz.ArmScene(tp.PinocchioModel.from_urdf(urdf), _viewer())
    lines = [r.getMessage() for r in caplog.records if "spans" in r.getMessage()]
    assert len(lines) == 1 and "cm.dae" in lines[0] and 'unit meter="0.01"' in lines[0]
    np.testing.assert_allclose(scene.meshes["l1_0"].bounds[1], [0.03, 0.03, 0.3], atol=1e-6)


def test_a_file_trimesh_cannot_read_is_drawn_from_pinocchio_s_triangles(
    tmp_path: Path, monkeypatch, caplog: pytest.LogCaptureFixture
) -> None:
    urdf = write_arm(tmp_path, [("m.stl", {"m.stl": stl()})], scales=[0.5])

    def refuse(source: MeshSource, **_: object) -> None:
        raise MeshError(source.name, "trimesh cannot read it: made up", status="broken")

    monkeypatch.setattr(meshes, "convert", refuse)
    with caplog.at_level("WARNING", logger="tsmc_pin.viz"):
        scene = viz.ArmScene(tp.PinocchioModel.from_urdf(urdf), _viewer())
    (mesh,) = scene.meshes.values()
    assert mesh.triangles == 12 and not mesh.parts[0].own_material
    np.testing.assert_allclose(mesh.bounds, [[-0.03, -0.03, 0], [0.03, 0.03, 0.3]], atol=1e-6)
    assert any("drawn from the triangles Pinocchio" in r.getMessage() for r in caplog.records)


def _viewer() -> object:
    import meshcat

    return meshcat.Visualizer(window=SceneRecorder())


# Camera framing with a mesh scale (it was squared: coal's box holds the scale already).


def test_local_corners_apply_the_mesh_scale_once(tmp_path: Path) -> None:
    urdf = write_arm(tmp_path, [("m.stl", {"m.stl": stl()})], scales=[0.4])
    scene = viz.ArmScene(tp.PinocchioModel.from_urdf(urdf), _viewer(), reference=False)
    geometry = scene.arm.visual_model
    expected = np.array([[-0.012, -0.012, 0.0], [0.012, 0.012, 0.12]])
    for corners in (_local_corners(geometry, scene.meshes), _local_corners(geometry)):
        np.testing.assert_allclose(corners[0].min(axis=0), expected[0], atol=1e-6)
        np.testing.assert_allclose(corners[0].max(axis=0), expected[1], atol=1e-6)


def test_a_scaled_mesh_is_framed_like_the_same_mesh_at_its_size(tmp_path: Path) -> None:
    # Millimetre meshes with scale="0.001" (CAD exports) against the same meshes in metres.
    scaled = write_arm(
        tmp_path / "a",
        [("m.stl", {"m.stl": stl(scale=1000.0)})] * 2,
        scales=[0.001, 0.001],
    )
    sized = write_arm(tmp_path / "b", [("m.stl", {"m.stl": stl()})] * 2)
    t = np.linspace(0, 1, 11)
    q = np.stack([np.zeros(11), np.linspace(-1, 1, 11)], axis=1)  # motion in the x-z plane
    cameras = []
    for urdf in (scaled, sized):
        _, scene, _ = viz.record_scene(tp.PinocchioModel.from_urdf(urdf), viz.Trajectory(t, q))
        cameras.append(np.concatenate(scene.camera))
    np.testing.assert_allclose(cameras[0], cameras[1], atol=1e-5)


# The page.


def test_page_labels_are_data(tmp_path: Path) -> None:
    hostile = "</script><script>alert(1)</script>"
    recorder = SceneRecorder()
    import meshcat

    meshcat.Visualizer(window=recorder)[hostile].set_transform(np.eye(4))
    assert recorder.labels == [f"set_transform /meshcat/{hostile}"]
    page = scene_html(recorder.commands, labels=recorder.labels)
    assert "<script>alert" not in page and "alert(1)" in page
    assert page.count("</script>") == 2  # meshcat's and the scene's


# The kinematic model is the dynamics model's own: locks and mimic joints follow.


def test_the_viewer_moves_a_joint_pinocchio_moves_from_another(tmp_path: Path) -> None:
    import pinocchio as pin

    urdf = write_arm(tmp_path, [("a.stl", {"a.stl": stl()}), ("b.stl", {"b.stl": stl()})])
    text = urdf.read_text()
    head, tail = text.split('<joint name="j2"', 1)
    tail = tail.replace("</joint>", '<mimic joint="j1" multiplier="-2" offset="0.1"/></joint>', 1)
    urdf.write_text(head + '<joint name="j2"' + tail)
    model = tp.PinocchioModel.from_file(urdf)  # j2 a mimic joint: no degree of freedom
    assert model.nq == 1 and model.mimic is not None
    kinematic, geometry = viz.visual_model(model)
    assert kinematic.nq == 1
    data, placements = kinematic.createData(), geometry.createData()
    for q in (0.3, -0.7):
        pin.forwardKinematics(kinematic, data, np.array([q]))
        pin.updateGeometryPlacements(kinematic, data, geometry, placements)
        second = placements.oMg[geometry.getGeometryId("l2_0")]
        expected = pin.SE3(pin.rpy.rpyToMatrix(0, 0, q), np.zeros(3))
        expected = expected * pin.SE3(
            pin.rpy.rpyToMatrix(0, -2 * q + 0.1, 0), np.array([0, 0, 0.35])
        )
        np.testing.assert_allclose(second.homogeneous, expected.homogeneous, atol=1e-12)
