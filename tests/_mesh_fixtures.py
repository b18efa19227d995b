"""Mesh files of every format the viewer draws, and arms made of them, written in tmp_path.

Every link of an arm is a box 6 cm x 6 cm x 30 cm along its z axis, drawn from one mesh file;
the files differ in what breaks meshcat's own loaders: several materials in one Collada
geometry, textures (PNG and JPEG), Collada units and node transforms, OBJ files whose objects
have and lack texture coordinates, OBJ with and without a material library, vertex colours,
binary and ASCII STL, glTF with an external buffer, GLB with several materials.

Colours are pure (red, green, blue, yellow...) so that a screenshot can tell them apart.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Size of every link's box, in [m]: width, depth, length (along z).
BOX = (0.06, 0.06, 0.3)

RED = (1.0, 0.0, 0.0, 1.0)
GREEN = (0.0, 0.8, 0.0, 1.0)
BLUE = (0.0, 0.0, 1.0, 1.0)
YELLOW = (1.0, 0.85, 0.0, 1.0)


@dataclass(frozen=True)
class Quad:
    """One face of a box: 4 corners (counter-clockwise seen from outside), its normal, UVs."""

    corners: np.ndarray  # (4, 3)
    normal: np.ndarray  # (3,)
    uv: np.ndarray  # (4, 2)


def box_quads(size: Sequence[float] = BOX, scale: float = 1.0) -> list[Quad]:
    """The 6 faces of a box from z = 0 to z = size[2] (times ``scale``): -x, +x, -y, +y, -z,
    +z."""
    half = np.array([size[0] / 2, size[1] / 2, size[2] / 2])
    centre = np.array([0.0, 0.0, size[2] / 2])
    quads = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            normal = np.zeros(3)
            normal[axis] = sign
            u_axis, v_axis = (axis + 1) % 3, (axis + 2) % 3  # e_u x e_v = e_axis
            if sign < 0:
                u_axis, v_axis = v_axis, u_axis
            corners = []
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                point = centre + normal * half
                offset = np.zeros(3)
                offset[u_axis] = du * half[u_axis]
                offset[v_axis] = dv * half[v_axis]
                corners.append(point + offset)
            uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
            quads.append(Quad(np.array(corners) * scale, normal, uv))
    return quads


def image(size: int = 16, colour: tuple[int, int, int] = (0, 200, 0), fmt: str = "PNG") -> bytes:
    """A checkerboard of ``colour`` and white, PNG or JPEG bytes."""
    from PIL import Image

    picture = Image.new("RGB", (size, size), (255, 255, 255))
    cells = max(1, size // 4)
    for x in range(size):
        for y in range(size):
            if (x // cells + y // cells) % 2 == 0:
                picture.putpixel((x, y), colour)
    buffer = io.BytesIO()
    picture.save(buffer, format=fmt)
    return buffer.getvalue()


# Collada.


def collada(
    groups: Sequence[tuple[Sequence[Quad], str]],
    materials: dict[str, tuple[float, float, float, float] | str],
    *,
    unit: float = 1.0,
    up_axis: str = "Z_UP",
    translate: Sequence[float] = (0.0, 0.0, 0.0),
) -> str:
    """A Collada document of one geometry with one ``<triangles>`` per group of quads, each
    with its own material: a colour, or the name of an image file (a texture)."""
    positions, normals, uvs = [], [], []
    primitives = []
    for quads, material in groups:
        indices = []
        for quad in quads:
            base = len(positions)
            positions.extend(quad.corners / unit)
            normals.extend([quad.normal] * 4)
            uvs.extend(quad.uv)
            for a, b, c in ((0, 1, 2), (0, 2, 3)):
                indices += [base + a, base + b, base + c]
        p = " ".join(f"{i} {i} {i}" for i in indices)
        primitives.append(
            f'<triangles material="{material}" count="{len(indices) // 3}">'
            '<input semantic="VERTEX" source="#v" offset="0"/>'
            '<input semantic="NORMAL" source="#nrm" offset="1"/>'
            '<input semantic="TEXCOORD" source="#uvs" offset="2" set="0"/>'
            f"<p>{p}</p></triangles>"
        )

    def source(name: str, values: list, params: str) -> str:
        flat = " ".join(f"{x:.6g}" for row in values for x in row)
        stride = len(params)
        fields = "".join(f'<param name="{c}" type="float"/>' for c in params)
        return (
            f'<source id="{name}"><float_array id="{name}a" count="{len(values) * stride}">'
            f'{flat}</float_array><technique_common><accessor source="#{name}a" '
            f'count="{len(values)}" stride="{stride}">{fields}</accessor></technique_common>'
            "</source>"
        )

    images, effects, library, bindings = [], [], [], []
    for name, look in materials.items():
        if isinstance(look, str):
            images.append(f'<image id="{name}-img"><init_from>{look}</init_from></image>')
            diffuse = (
                f'<newparam sid="{name}-surface"><surface type="2D"><init_from>{name}-img'
                f'</init_from></surface></newparam><newparam sid="{name}-sampler"><sampler2D>'
                f"<source>{name}-surface</source></sampler2D></newparam>"
                f'<technique sid="c"><phong><diffuse><texture texture="{name}-sampler" '
                'texcoord="UV0"/></diffuse></phong></technique>'
            )
        else:
            colour = " ".join(f"{c:g}" for c in look)
            diffuse = (
                f'<technique sid="c"><phong><diffuse><color>{colour}</color></diffuse>'
                "</phong></technique>"
            )
        effects.append(
            f'<effect id="{name}-fx"><profile_COMMON>{diffuse}</profile_COMMON></effect>'
        )
        library.append(f'<material id="{name}-mat"><instance_effect url="#{name}-fx"/></material>')
        bindings.append(
            f'<instance_material symbol="{name}" target="#{name}-mat">'
            '<bind_vertex_input semantic="UV0" input_semantic="TEXCOORD" input_set="0"/>'
            "</instance_material>"
        )
    move = " ".join(f"{x / unit:g}" for x in translate)
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="u" meter="{unit:g}"/><up_axis>{up_axis}</up_axis></asset>
  <library_images>{"".join(images)}</library_images>
  <library_effects>{"".join(effects)}</library_effects>
  <library_materials>{"".join(library)}</library_materials>
  <library_geometries><geometry id="g"><mesh>
    {source("pos", positions, "XYZ")}
    {source("nrm", normals, "XYZ")}
    {source("uvs", uvs, "ST")}
    <vertices id="v"><input semantic="POSITION" source="#pos"/></vertices>
    {"".join(primitives)}
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="s"><node id="n"><translate>{move}</translate>
    <instance_geometry url="#g"><bind_material><technique_common>{"".join(bindings)}
    </technique_common></bind_material></instance_geometry></node></visual_scene>
  </library_visual_scenes>
  <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>
"""


def collada_three_materials(texture: str = "checker.png") -> str:
    """A box in three materials: two sides textured, two blue, the ends red."""
    quads = box_quads()
    return collada(
        [(quads[0:2], "tex"), (quads[2:4], "blue"), (quads[4:6], "red")],
        {"red": RED, "blue": BLUE, "tex": texture},
    )


# OBJ.


def obj_mixed(mtllib: str | None = "parts.mtl") -> str:
    """An OBJ of two objects: the sides with texture coordinates (``v/vt/vn``), the ends
    without (``v//vn``): what meshcat's loader cannot merge."""
    lines = [f"mtllib {mtllib}"] if mtllib else []
    quads = box_quads()
    for quad in quads:
        lines += [f"v {x:.6g} {y:.6g} {z:.6g}" for x, y, z in quad.corners]
    for quad in quads:
        lines += [f"vt {u:g} {v:g}" for u, v in quad.uv]
    for quad in quads:
        lines.append("vn {:g} {:g} {:g}".format(*quad.normal))
    lines.append("o sides")
    if mtllib:
        lines.append("usemtl textured")
    for k in range(4):
        a = 4 * k + 1
        lines.append(f"f {a}/{a}/{k + 1} {a + 1}/{a + 1}/{k + 1} {a + 2}/{a + 2}/{k + 1}")
        lines.append(f"f {a}/{a}/{k + 1} {a + 2}/{a + 2}/{k + 1} {a + 3}/{a + 3}/{k + 1}")
    lines.append("o ends")
    if mtllib:
        lines.append("usemtl plain")
    for k in range(4, 6):
        a = 4 * k + 1
        lines.append(f"f {a}//{k + 1} {a + 1}//{k + 1} {a + 2}//{k + 1}")
        lines.append(f"f {a}//{k + 1} {a + 2}//{k + 1} {a + 3}//{k + 1}")
    return "\n".join(lines) + "\n"


MTL = "newmtl textured\nKd 1 1 1\nmap_Kd checker.png\nnewmtl plain\nKd 0 0 1\n"


def obj_vertex_colours() -> str:
    """An OBJ without normals or materials whose vertices carry colours (``v x y z r g b``):
    red at the bottom, yellow at the top."""
    import trimesh

    box = trimesh.creation.box(BOX)
    box.apply_translation([0, 0, BOX[2] / 2])
    lines = []
    for x, y, z in box.vertices:
        r, g, b = (1, 0, 0) if z < BOX[2] / 2 else (1, 0.85, 0)
        lines.append(f"v {x:.6g} {y:.6g} {z:.6g} {r:g} {g:g} {b:g}")
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in box.faces]
    return "\n".join(lines) + "\n"


# STL, glTF, GLB (written by trimesh).


def trimesh_box(scale: float = 1.0) -> object:
    import trimesh

    box = trimesh.creation.box(np.array(BOX) * scale)
    box.apply_translation([0, 0, BOX[2] * scale / 2])
    return box


def stl(*, ascii: bool = False, scale: float = 1.0) -> bytes:
    """A box as STL (binary, or ASCII), its coordinates times ``scale``."""
    data = trimesh_box(scale).export(file_type="stl_ascii" if ascii else "stl")
    return data.encode() if isinstance(data, str) else data


def gltf_textured() -> dict[str, bytes]:
    """A textured box as glTF: ``box.gltf`` and its external buffer (the image inside it)."""
    import trimesh
    from PIL import Image

    mesh = _textured_box()
    material = trimesh.visual.material.PBRMaterial(
        baseColorTexture=Image.open(io.BytesIO(image(16, (0, 200, 0)))),
        baseColorFactor=[255, 255, 255, 255],
    )
    mesh.visual = trimesh.visual.TextureVisuals(uv=mesh.visual.uv, material=material)
    files = trimesh.Scene(mesh).export(file_type="gltf")
    out = {}
    for name, data in files.items():
        out["box.gltf" if name.endswith(".gltf") else name] = data
    return out


def glb_two_materials() -> bytes:
    """A box as GLB of two meshes with their own materials: the sides red, the ends blue."""
    import trimesh

    quads = box_quads()
    scene = trimesh.Scene()
    for name, group, colour in (("sides", quads[:4], RED), ("ends", quads[4:], BLUE)):
        part = _mesh_of(group)
        part.visual = trimesh.visual.TextureVisuals(
            material=trimesh.visual.material.PBRMaterial(
                baseColorFactor=[int(255 * c) for c in colour]
            )
        )
        scene.add_geometry(part, geom_name=name)
    return scene.export(file_type="glb")


def _mesh_of(quads: Sequence[Quad]) -> object:
    import trimesh

    vertices = np.concatenate([q.corners for q in quads])
    faces = []
    for k in range(len(quads)):
        faces += [[4 * k, 4 * k + 1, 4 * k + 2], [4 * k, 4 * k + 2, 4 * k + 3]]
    normals = np.repeat([q.normal for q in quads], 4, axis=0)
    return trimesh.Trimesh(vertices, faces, vertex_normals=normals, process=False)


def _textured_box() -> object:
    import trimesh

    quads = box_quads()
    mesh = _mesh_of(quads)
    mesh.visual = trimesh.visual.TextureVisuals(uv=np.concatenate([q.uv for q in quads]))
    return mesh


# Arms.


def write_arm(
    folder: Path,
    links: Sequence[tuple[str, dict[str, bytes | str]]],
    *,
    scales: Sequence[float | None] | None = None,
    colours: Sequence[tuple[float, float, float, float] | None] | None = None,
    name: str = "arm",
) -> Path:
    """A chain of ``len(links)`` links (revolute joints about z, y, y, ...) and a tip
    ``tool0``, each link drawn from a mesh file: ``links`` gives each link's mesh ``filename``
    and the files to write for it (names relative to ``folder``). Returns the URDF."""
    folder.mkdir(parents=True, exist_ok=True)
    for _, files in links:
        for relative, data in files.items():
            path = folder / relative
            path.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(data, str):
                path.write_text(data)
            else:
                path.write_bytes(data)
    parts = ['<?xml version="1.0"?>', f'<robot name="{name}">', '<link name="base"/>']
    for index, (filename, _) in enumerate(links):
        scale = ""
        if scales is not None and scales[index] is not None:
            s = scales[index]
            scale = f' scale="{s:g} {s:g} {s:g}"'
        colour = None if colours is None else colours[index]
        material = (
            ""
            if colour is None
            else f'<material name="m{index}"><color rgba="{" ".join(f"{c:g}" for c in colour)}"/>'
            "</material>"
        )
        parts.append(
            f'<link name="l{index + 1}"><inertial><origin xyz="0 0 0.15"/><mass value="1"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial>'
            f'<visual><geometry><mesh filename="{filename}"{scale}/></geometry>{material}'
            "</visual></link>"
        )
        parent = "base" if index == 0 else f"l{index}"
        origin = "0 0 0.05" if index == 0 else "0 0 0.3"
        axis = "0 0 1" if index == 0 else "0 1 0"
        parts.append(
            f'<joint name="j{index + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{index + 1}"/><origin xyz="{origin}"/><axis xyz="{axis}"/>'
            '<limit lower="-2" upper="2" effort="50" velocity="2"/></joint>'
        )
    parts.append(  # the tip, at the far end of the last box
        f'<link name="tool0"/><joint name="tip" type="fixed"><parent link="l{len(links)}"/>'
        '<child link="tool0"/><origin xyz="0 0 0.3"/></joint>'
    )
    parts.append("</robot>")
    urdf = folder / f"{name}.urdf"
    urdf.write_text("\n".join(parts) + "\n")
    return urdf


def format_arm(folder: Path, kind: str) -> Path:
    """An arm of one mesh family (see :data:`KINDS`), in ``folder``."""
    if kind == "collada":
        cm = collada([(box_quads(), "yellow")], {"yellow": YELLOW}, unit=0.01, up_axis="Y_UP")
        links = [
            (
                "meshes/three.dae",
                {"meshes/three.dae": collada_three_materials(), "meshes/checker.png": image()},
            ),
            (
                "meshes/jpeg.dae",
                {
                    "meshes/jpeg.dae": collada_three_materials("wood.jpg"),
                    "meshes/wood.jpg": image(32, (200, 0, 0), "JPEG"),
                },
            ),
            ("meshes/cm.dae", {"meshes/cm.dae": cm}),
        ]
        return write_arm(folder, links, name=kind)
    if kind == "obj":
        links = [
            (
                "meshes/mixed.obj",
                {
                    "meshes/mixed.obj": obj_mixed(),
                    "meshes/parts.mtl": MTL,
                    "meshes/checker.png": image(),
                },
            ),
            ("meshes/plain.obj", {"meshes/plain.obj": obj_mixed(None)}),
            ("meshes/lost.obj", {"meshes/lost.obj": obj_mixed("gone.mtl")}),
            ("meshes/colours.obj", {"meshes/colours.obj": obj_vertex_colours()}),
        ]
        return write_arm(folder, links, colours=[None, GREEN, BLUE, None], name=kind)
    if kind == "stl":
        links = [
            ("meshes/binary.stl", {"meshes/binary.stl": stl()}),
            ("meshes/ascii.stl", {"meshes/ascii.stl": stl(ascii=True)}),
            ("meshes/mm.stl", {"meshes/mm.stl": stl(scale=1000.0)}),
        ]
        return write_arm(
            folder, links, scales=[None, None, 0.001], colours=[RED, BLUE, YELLOW], name=kind
        )
    if kind == "gltf":
        links = [
            ("meshes/box.gltf", {f"meshes/{k}": v for k, v in gltf_textured().items()}),
            ("meshes/two.glb", {"meshes/two.glb": glb_two_materials()}),
        ]
        return write_arm(folder, links, name=kind)
    raise AssertionError(kind)


#: The mesh families of :func:`format_arm`.
KINDS = ("collada", "obj", "stl", "gltf")
