"""Visual meshes converted in Python into three.js's own geometry, which meshcat draws as it is.

Why: meshcat's page parses mesh files with the loaders of its three.js bundle, and they fail on
the files manufacturers ship (docs/viewer.md, *Mesh formats*): a Collada file with several
materials becomes a mesh with an array of materials, on which meshcat's
``set_property("color")`` throws (``reading 'setRGB'``); an OBJ whose objects differ in their
attributes (texture coordinates on some faces only) makes ``mergeBufferGeometries`` return
null (``setting 'uuid'``); an OBJ's ``.mtl`` is never sent, and glTF/GLB reach the page only as
coal's bare triangles, drawn at the URDF scale squared.

Here every visual mesh is read by trimesh from its *checked bytes* (:class:`MeshSource`: the
mesh and the files it names, as :func:`tsmc_pin.descriptions.mesh_files.check_mesh` passed and
rewrote them; trimesh is given a resolver that serves only those, so nothing is read from the
file system) and becomes one :class:`Part` per material: welded, indexed vertices, normals,
texture coordinates with the checked PNG or JPEG image, vertex colours, the file's node
transforms applied. :func:`meshcat_object` sends it in three.js's JSON format
(``BufferGeometry`` + ``MeshPhongMaterial``, parsed by ``THREE.ObjectLoader``): no meshcat
loader is involved, so the page and the live viewer draw the same thing.

Conventions (docs/viewer.md, *Units and colours*):

* Collada ``<unit meter>`` is applied (:data:`COLLADA_UNITS`), as RViz and Gazebo do:
  the tools a description's author checks it in. Pinocchio (coal) ignores it; each converted
  mesh's box is compared with the one Pinocchio loaded (:func:`check_bounds`) and a
  disagreement is logged as a warning. ``<up_axis>`` is not applied (nor by RViz, coal or
  meshcat).
* Colours: :func:`part_colours`.
"""

from __future__ import annotations

import base64
import dataclasses
import functools
import hashlib
import io
import logging
import math
import re
import uuid
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ..errors import MeshError
from .server import import_meshcat

if TYPE_CHECKING:
    import pinocchio as pin

    from ..descriptions.mesh_files import CheckedMesh

logger = logging.getLogger(__name__)

__all__ = [
    "COLLADA_UNITS",
    "MeshSource",
    "Part",
    "VisualMesh",
    "check_bounds",
    "convert",
    "convert_geometry",
    "from_coal",
    "mesh_object_type",
    "meshcat_object",
    "part_colours",
]

#: trimesh's file type for each checked format (:data:`tsmc_pin.descriptions.mesh_files.FORMATS`).
FILE_TYPES = {"stl": "stl", "obj": "obj", "dae": "dae", "gltf": "gltf", "glb": "glb"}

#: Apply a Collada file's ``<unit meter>`` (RViz and Gazebo do; coal does not).
COLLADA_UNITS = True

#: Largest texture edge embedded, in [px]; a larger image is scaled down.
MAX_TEXTURE_PX = 2048

#: Most pixels of a texture image that is decoded at all, read from its header first (a small
#: file can claim a huge image: a PNG of one colour compresses 1000:1).
MAX_TEXTURE_PIXELS = 8192 * 8192

#: Angle between neighbouring faces above which an edge is drawn sharp when the file gives no
#: normals (STL), in [deg].
CREASE_DEG = 30.0

#: Colour of a part with no material of its own and no URDF colour (Pinocchio's default).
DEFAULT_RGBA = (0.9, 0.9, 0.9, 1.0)

Rgba = tuple[float, float, float, float]

# msgpack extension codes of the typed arrays meshcat's page decodes (as meshcat.geometry).
_EXTENSIONS = {
    np.dtype(np.int8): (0x11, "Int8Array"),
    np.dtype(np.uint8): (0x12, "Uint8Array"),
    np.dtype(np.uint16): (0x14, "Uint16Array"),
    np.dtype(np.uint32): (0x16, "Uint32Array"),
    np.dtype(np.float32): (0x17, "Float32Array"),
}

_DECLARATION = re.compile(rb"<!\s*(?:DOCTYPE|ENTITY)", re.IGNORECASE)

_IDENTITY = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]


@dataclass(frozen=True)
class MeshSource:
    """The checked bytes of one mesh file and of the files it names.

    Attributes:
        name: What to call it in messages (the description's ``filename``).
        format: ``"stl"``, ``"obj"``, ``"dae"``, ``"gltf"`` or ``"glb"``.
        data: The mesh file's bytes, as checked.
        files: The checked files the mesh names (material libraries, images, buffers), by the
            name the mesh (or its material library) uses. A name not here is never looked up
            anywhere else: the file is left out, with a warning.
    """

    name: str
    format: str
    data: bytes = field(repr=False)
    files: Mapping[str, bytes] = field(default_factory=dict, repr=False)

    @classmethod
    def from_checked(cls, mesh: CheckedMesh, name: str | None = None) -> MeshSource:
        """The source of a checked mesh: its rewritten bytes and its copies, by the names
        the bytes now use."""
        return cls(name or str(mesh.path), mesh.format, mesh.data, dict(mesh.extras))


@dataclass(frozen=True)
class Part:
    """The triangles of one material: welded, indexed vertices and how they look.

    Attributes:
        positions: ``(n, 3)`` float32, in [m] in the mesh's frame (file units applied).
        normals: ``(n, 3)`` float32, unit length (zeros when ``flat``).
        indices: ``(m, 3)`` uint32.
        uvs: ``(n, 2)`` float32 texture coordinates (origin bottom-left), or None.
        colors: ``(n, 4)`` uint8 vertex colours, or None.
        rgba: Colour and opacity of the material, each in [0, 1].
        own_material: Whether the file gave this part a material.
        texture: The texture image as PNG or JPEG bytes, or None.
        texture_mime: ``"image/png"`` or ``"image/jpeg"``.
        flat: The file's normals are its faces' own (a faceted CAD export): drawn with flat
            shading, no normals sent.
    """

    positions: npt.NDArray[np.float32]
    normals: npt.NDArray[np.float32]
    indices: npt.NDArray[np.uint32]
    uvs: npt.NDArray[np.float32] | None = None
    colors: npt.NDArray[np.uint8] | None = None
    rgba: Rgba = DEFAULT_RGBA
    own_material: bool = False
    texture: bytes | None = field(default=None, repr=False)
    texture_mime: str = "image/png"
    flat: bool = False


@dataclass(frozen=True)
class VisualMesh:
    """A mesh file converted: its parts, and what was lost or guessed on the way.

    Attributes:
        name: The source's name.
        parts: One per material, in file order.
        unit: The scale applied to the file's coordinates (Collada ``<unit meter>``), or 1.
        warnings: What was left out or guessed, one line each (also logged).
    """

    name: str
    parts: tuple[Part, ...]
    unit: float = 1.0
    warnings: tuple[str, ...] = ()

    @property
    def triangles(self) -> int:
        return sum(len(p.indices) for p in self.parts)

    @property
    def vertices(self) -> int:
        return sum(len(p.positions) for p in self.parts)

    @property
    def bounds(self) -> npt.NDArray[np.float64]:
        """``(2, 3)``: the lowest and the highest corner of the mesh's box, in [m]."""
        if not self.parts:
            return np.zeros((2, 3))
        points = np.concatenate([p.positions for p in self.parts]).astype(np.float64)
        return np.stack([points.min(axis=0), points.max(axis=0)])


def _refused(source: MeshSource, reason: str) -> MeshError:
    return MeshError(source.name, reason, mesh=source.name, status="broken")


# Reading: trimesh on the checked bytes, with a resolver that serves only the checked files.


def _resolver(source: MeshSource) -> Any:
    import trimesh

    class CheckedFiles(trimesh.resolvers.Resolver):  # type: ignore[misc]
        """Serves the checked files of one mesh by the names it uses, never the disk."""

        def __init__(self) -> None:
            self.files = dict(source.files)
            self.missing: list[str] = []
            self.too_large: list[str] = []
            self.served: dict[str, bytes] = {}

        def _find(self, name: str) -> str | None:
            from urllib.parse import unquote

            key = unquote(str(name)).replace("\\", "/")
            while key.startswith("./"):
                key = key[2:]
            for candidate in (key, key.rsplit("/", 1)[-1]):
                if candidate in self.files:
                    return candidate
            return None

        def get(self, key: str) -> bytes:
            found = self._find(key)
            if found is None:
                self.missing.append(str(key))
                raise FileNotFoundError(f"{key!r} is not among the checked files of the mesh")
            data = self.files[found]
            pixels = _image_pixels(data)
            if pixels is not None and pixels > MAX_TEXTURE_PIXELS:
                self.too_large.append(f"{key!r} ({pixels / 1e6:.0f} Mpx)")
                raise FileNotFoundError(f"{key!r} is too large an image to decode")
            self.served[found] = data
            return data

        def __contains__(self, key: str) -> bool:
            return self._find(key) is not None

        def keys(self) -> Iterator[str]:
            return iter(self.files)

        def namespaced(self, namespace: str) -> CheckedFiles:
            return self

        def write(self, name: str, data: Any) -> None:
            raise PermissionError("the checked files of a mesh are read-only")

    return CheckedFiles()


def _image_pixels(data: bytes) -> int | None:
    """Width times height of an image from its header (nothing decoded), or None if the bytes
    are no image Pillow knows."""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as image:
            return int(image.size[0]) * int(image.size[1])
    except Exception:  # not an image (a material library, a buffer): Pillow raises many kinds
        return None


def collada_unit(data: bytes) -> float:
    """The ``<unit meter>`` of a Collada document's root ``<asset>`` (1 when absent or not a
    positive finite number). The XML is parsed with no DTD, no entities and no network."""
    from lxml import etree

    if _DECLARATION.search(data):
        return 1.0
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False
    )
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError:
        return 1.0
    for asset in _named(root, "asset"):
        for unit in _named(asset, "unit"):
            try:
                value = float(unit.get("meter", "1"))
            except ValueError:
                return 1.0
            return value if math.isfinite(value) and value > 0 else 1.0
    return 1.0


def _named(element: Any, name: str) -> Iterator[Any]:
    for child in element:
        if isinstance(child.tag, str) and child.tag.rpartition("}")[2] == name:
            yield child


def _load(source: MeshSource, files: Any) -> Any:
    import trimesh

    kind = FILE_TYPES.get(source.format.lower())
    if kind is None:
        raise _refused(source, f"the format {source.format!r} is not converted")
    if kind == "dae" and _DECLARATION.search(source.data):
        # The checks refuse these already: never hand a DTD to an XML parser.
        raise _refused(source, "it declares a DOCTYPE or entities")
    try:
        return trimesh.load(
            io.BytesIO(source.data),
            file_type=kind,
            resolver=files,
            force="scene",
            process=False,
        )
    except Exception as err:  # trimesh and its parsers raise anything on a file they dislike
        reason = " ".join(str(err).split())[:200] or type(err).__name__
        raise _refused(source, f"trimesh cannot read it: {reason}") from None


# Converting: one part per geometry node of the file's scene.


def convert(source: MeshSource, *, collada_units: bool | None = None) -> VisualMesh:
    """Convert one checked mesh into welded, indexed parts, one per material.

    Args:
        source: The checked bytes (and the checked files they name).
        collada_units: Apply a Collada file's ``<unit meter>`` (default
            :data:`COLLADA_UNITS`).

    Raises:
        MeshError: If trimesh cannot read the bytes or they hold no triangles.
    """
    import trimesh

    files = _resolver(source)
    scene = _load(source, files)
    apply_unit = COLLADA_UNITS if collada_units is None else collada_units
    unit = collada_unit(source.data) if source.format.lower() == "dae" and apply_unit else 1.0
    warnings: list[str] = []
    textures: dict[int, tuple[bytes, str] | None] = {}
    parts: list[Part] = []
    # Walk the scene graph (Scene.dump would drop the normals the file gave).
    for node in scene.graph.nodes_geometry:
        transform, geometry_name = scene.graph[node]
        mesh = scene.geometry.get(geometry_name)
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue  # lines and points (Collada <lines>, OBJ l) are not drawn
        part = _part(mesh, np.asarray(transform, dtype=np.float64), unit, files, textures, warnings)
        if part is not None:
            parts.append(part)
    warnings += [f"{n!r} is not among its checked files: drawn without it" for n in files.missing]
    warnings += [
        f"the image {n} has more than {MAX_TEXTURE_PIXELS / 1e6:.0f} Mpx: drawn without it"
        for n in files.too_large
    ]
    if not parts:
        raise _refused(source, "it holds no triangles")
    lines = tuple(f"{source.name}: {w}" for w in dict.fromkeys(warnings))
    for line in lines:
        logger.warning("%s", line)
    return VisualMesh(source.name, tuple(parts), unit, lines)


def _part(
    mesh: Any,
    transform: npt.NDArray[np.float64],
    unit: float,
    files: Any,
    textures: dict[int, tuple[bytes, str] | None],
    warnings: list[str],
) -> Part | None:
    """One geometry of the file's scene, placed by its node's ``transform`` then scaled by
    ``unit``. Normals follow the inverse transpose; a mirroring node flips the winding, as
    coal's assimp does."""
    linear = transform[:3, :3]
    positions = (np.asarray(mesh.vertices, dtype=np.float64) @ linear.T + transform[:3, 3]) * unit
    faces = np.asarray(mesh.faces, dtype=np.int64)
    finite = np.all(np.isfinite(positions), axis=1)
    keep = (faces.min(axis=1) >= 0) & (faces.max(axis=1) < len(positions))
    keep[keep] = np.all(finite[faces[keep]], axis=1)
    faces = faces[keep]
    if len(faces) == 0:
        return None
    if np.linalg.det(linear) < 0:
        faces = faces[:, ::-1]
    normals = _file_normals(mesh, linear)
    visual = mesh.visual
    uvs = colors = None
    rgba = DEFAULT_RGBA
    own = False
    texture = None
    if visual.kind == "texture":
        own = not _is_placeholder_material(visual.material)
        rgba = _material_rgba(visual.material)
        image = _material_image(visual.material)
        uniform = _uniform_colour(image)
        if uniform is not None:  # an image of one colour is a colour (trimesh makes these)
            red, green, blue = (c * u for c, u in zip(rgba[:3], uniform[:3]))
            rgba = (red, green, blue, rgba[3] * uniform[3])
            image = None
        if image is not None and visual.uv is not None and len(visual.uv) == len(positions):
            if id(image) not in textures:
                textures[id(image)] = _encode_texture(image, files, warnings)
            texture = textures[id(image)]
            if texture is not None:
                uvs = np.asarray(visual.uv, dtype=np.float32)
    elif visual.kind == "vertex":
        colors = _rgba8(np.asarray(visual.vertex_colors))
        own = True
    elif visual.kind == "face":
        # Face colours: one vertex per corner, coloured by its face.
        colors = np.repeat(_rgba8(np.asarray(visual.face_colors))[keep], 3, axis=0)
        positions = positions[faces].reshape(-1, 3)
        normals = None if normals is None else normals[faces].reshape(-1, 3)
        faces = np.arange(len(positions)).reshape(-1, 3)
        own = True
    look = (rgba, own, texture)
    if normals is None:
        positions, normals, faces, uvs, colors = _crease_normals(positions, faces, uvs, colors)
    elif _is_flat(positions, normals, faces):
        part = _weld(positions, np.zeros_like(positions), faces, uvs, colors, look)
        return dataclasses.replace(part, flat=True)
    return _weld(positions, normals, faces, uvs, colors, look)


def _file_normals(mesh: Any, linear: npt.NDArray[np.float64]) -> npt.NDArray[np.float64] | None:
    """The normals the file gave, placed, or None. trimesh keeps a file's normals in its cache
    (computing them would hide that the file had none); should that change, the normals are
    computed here instead (:func:`_crease_normals`)."""
    cache = getattr(getattr(mesh, "_cache", None), "cache", None)
    cached = cache.get("vertex_normals") if isinstance(cache, dict) else None
    if cached is None or len(cached) != len(mesh.vertices):
        return None
    try:
        normals = np.asarray(cached, dtype=np.float64) @ np.linalg.inv(linear)  # inverse transpose
    except np.linalg.LinAlgError:
        return None
    length = np.linalg.norm(normals, axis=1)
    if not np.all(np.isfinite(normals)) or np.any(length < 1e-8):
        return None
    return normals / length[:, None]


def _is_flat(positions: Any, normals: Any, faces: Any) -> bool:
    """Whether every corner's normal is its face's own (within 0.5 deg) on 99 % of faces."""
    corners = positions[faces]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    area = np.linalg.norm(cross, axis=1)
    good = area > 0
    if not np.any(good):
        return False
    face_normal = cross[good] / area[good, None]
    cosine = np.einsum("fk,fck->fc", face_normal, normals[faces[good]])
    return bool(np.mean(np.all(cosine > math.cos(math.radians(0.5)), axis=1)) >= 0.99)


def _weld(
    positions: npt.NDArray[np.float64],
    normals: npt.NDArray[np.float64],
    faces: npt.NDArray[np.int64],
    uvs: Any,
    colors: Any,
    look: tuple[Rgba, bool, tuple[bytes, str] | None],
) -> Part:
    """A part whose vertices that agree in every attribute (in float32) are merged."""
    columns = [positions.astype(np.float32), normals.astype(np.float32)]
    if uvs is not None:
        columns.append(np.asarray(uvs, dtype=np.float32))
    if colors is not None:
        columns.append(np.asarray(colors, dtype=np.float32))
    table = np.ascontiguousarray(np.concatenate(columns, axis=1))
    # Hash each row to one integer and sort those (much faster than sorting rows); on a
    # collision, sort the rows themselves.
    hashed = np.zeros(len(table), dtype=np.uint64)
    for column in table.view(np.uint32).astype(np.uint64).T:
        hashed = (hashed * np.uint64(0x100000001B3)) ^ column
    _, first, inverse = np.unique(hashed, return_index=True, return_inverse=True)
    if len(first) > 1 and not np.array_equal(table[first[inverse.ravel()]], table):
        _, first, inverse = np.unique(table, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    rgba, own, texture = look
    return Part(
        positions=positions[first].astype(np.float32),
        normals=normals[first].astype(np.float32),
        indices=inverse[faces].astype(np.uint32),
        uvs=None if uvs is None else np.asarray(uvs)[first].astype(np.float32),
        colors=None if colors is None else np.asarray(colors)[first],
        rgba=rgba,
        own_material=own,
        texture=None if texture is None else texture[0],
        texture_mime="image/png" if texture is None else texture[1],
    )


def _rgba8(colors: npt.NDArray[Any]) -> npt.NDArray[np.uint8]:
    colors = np.asarray(colors)
    if colors.shape[1] == 3:
        colors = np.concatenate([colors, np.full((len(colors), 1), 255, colors.dtype)], axis=1)
    return colors[:, :4].astype(np.uint8)


def _crease_normals(
    positions: npt.NDArray[np.float64],
    faces: npt.NDArray[np.int64],
    uvs: Any,
    colors: Any,
) -> tuple[Any, Any, Any, Any, Any]:
    """Normals for a mesh without them: smooth across edges flatter than :data:`CREASE_DEG`,
    sharp across the others. One vertex per face corner, each the area-weighted mean of the
    normals of the faces around its position within the crease angle of its own face."""
    corners = positions[faces]  # (m, 3, 3)
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    area = np.linalg.norm(cross, axis=1)
    face_normal = cross / np.where(area > 0, area, 1)[:, None]
    _, where = np.unique(positions.astype(np.float32), axis=0, return_inverse=True)
    corner_position = where.ravel()[faces].ravel()  # (3m,)
    corner_face = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(corner_position, kind="stable")
    ordered = corner_position[order]
    starts = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]])
    counts = np.diff(np.r_[starts, len(ordered)])
    cos_limit = math.cos(math.radians(CREASE_DEG))
    normals = np.zeros((len(corner_position), 3))
    weighted = face_normal * area[:, None]
    for valence in np.unique(counts):  # positions of one valence at a time, vectorised
        group = starts[counts == valence]
        members = order[group[:, None] + np.arange(valence)]  # (g, valence) corners
        around = face_normal[corner_face[members]]  # (g, v, 3)
        agree = np.einsum("gik,gjk->gij", around, around) >= cos_limit
        normals[members] = np.einsum(
            "gij,gjk->gik", agree.astype(float), weighted[corner_face[members]]
        )
    length = np.linalg.norm(normals, axis=1)
    fallback = np.repeat(face_normal, 3, axis=0)
    normals = np.where(
        length[:, None] > 1e-12, normals / np.where(length > 0, length, 1)[:, None], fallback
    )
    flat = faces.ravel()
    return (
        positions[flat],
        normals,
        np.arange(len(flat)).reshape(-1, 3),
        None if uvs is None else uvs[flat],
        None if colors is None else colors[flat],
    )


# Materials and textures.


def _material_rgba(material: Any) -> Rgba:
    colour = None
    for attribute in ("baseColorFactor", "main_color", "diffuse"):
        colour = getattr(material, attribute, None)
        if colour is not None:
            break
    if colour is None:
        return DEFAULT_RGBA
    values = np.asarray(colour, dtype=np.float64).ravel()
    if values.size == 3:
        values = np.append(values, 255 if values.max() > 1 else 1)
    if values.max() > 1.0 + 1e-9 or np.asarray(colour).dtype.kind in "ui":
        values = values / 255.0
    values = np.clip(np.nan_to_num(values[:4], nan=1.0), 0.0, 1.0)
    alpha = float(values[3])
    if str(getattr(material, "alphaMode", "") or "").upper() == "OPAQUE":
        alpha = 1.0  # glTF: the alpha of an OPAQUE material is ignored
    return (float(values[0]), float(values[1]), float(values[2]), alpha)


def _material_image(material: Any) -> Any:
    for attribute in ("baseColorTexture", "image"):
        image = getattr(material, attribute, None)
        if image is not None:
            return image
    return None


def _uniform_colour(image: Any) -> tuple[float, float, float, float] | None:
    """The colour of an image whose pixels are all alike, each in [0, 1], else None."""
    from PIL import Image

    if not isinstance(image, Image.Image):
        return None
    try:
        extrema: Any = image.convert("RGBA").getextrema()
    except Exception:  # an image Pillow cannot convert is not one colour
        return None
    if any(low != high for low, high in extrema):
        return None
    return tuple(low / 255 for low, _ in extrema)  # type: ignore[return-value]


def _is_placeholder_material(material: Any) -> bool:
    """Whether trimesh made ``material`` up (:func:`trimesh.visual.material.empty_material`:
    texture coordinates and no material, an OBJ whose material library is missing)."""
    from trimesh.visual.material import empty_material

    default = empty_material()
    if type(material) is not type(default) or material.name != default.name:
        return False
    return bool(
        np.array_equal(np.asarray(material.diffuse), np.asarray(default.diffuse))
        and _uniform_colour(material.image) == _uniform_colour(default.image)
    )


def _browser_image(data: bytes) -> str | None:
    """The MIME type of a PNG or a JPEG (what every browser decodes), else None."""
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "image/png"
    if data[:3] == b"\xff\xd8\xff":
        return "image/jpeg"
    return None


def _encode_texture(image: Any, files: Any, warnings: list[str]) -> tuple[bytes, str] | None:
    """PNG or JPEG bytes and MIME type of a texture: the checked file itself when the browser
    reads it and it is small enough; otherwise re-encoded as PNG, scaled down past
    :data:`MAX_TEXTURE_PX` (with a warning)."""
    from PIL import Image

    if not isinstance(image, Image.Image):
        return None
    if max(image.size) <= MAX_TEXTURE_PX:
        # The checked file trimesh decoded it from: the one PNG or JPEG served of its size
        # (sizes from the headers; pixels compared only when several files match).
        candidates = []
        for data in files.served.values():
            mime = _browser_image(data)
            if mime is None:
                continue
            try:
                with Image.open(io.BytesIO(data)) as header:
                    if header.size == image.size:
                        candidates.append((data, mime))
            except Exception:  # not an image after all
                continue
        if len(candidates) == 1:
            return candidates[0]
        pixels = image.tobytes()
        for data, mime in candidates:
            with Image.open(io.BytesIO(data)) as original:
                if original.convert(image.mode).tobytes() == pixels:
                    return data, mime
    out = image
    if max(image.size) > MAX_TEXTURE_PX:
        scale = MAX_TEXTURE_PX / max(image.size)
        size = (max(1, round(image.size[0] * scale)), max(1, round(image.size[1] * scale)))
        out = image.resize(size, Image.Resampling.LANCZOS)
        warnings.append(
            f"a {image.size[0]}x{image.size[1]} texture is scaled down to {size[0]}x{size[1]}"
        )
    if out.mode not in ("RGB", "RGBA", "L", "LA"):
        out = out.convert("RGBA")
    buffer = io.BytesIO()
    out.save(buffer, format="PNG", optimize=True)
    return buffer.getvalue(), "image/png"


# Colours: the URDF's <material> against the file's.


def part_colours(mesh: VisualMesh, urdf_rgba: Iterable[float] | None) -> list[Rgba]:
    """The colour each part of ``mesh`` is drawn with, given the URDF ``<material>`` colour of
    its visual (None when the URDF gives none).

    * A part with a texture or vertex colours keeps them (a URDF colour cannot say more).
    * Without a URDF colour, every part keeps its own material (or :data:`DEFAULT_RGBA`).
    * With one, it replaces the file's colour when the file's other parts share a single
      colour (an exporter's default, Blender's 0.8 grey or white, says nothing), and colours
      only the parts without a material when the file colours its parts differently (a
      manufacturer's multi-material Collada: the UR5's black joints and blue caps).
    """
    urdf = None if urdf_rgba is None else _rgba(urdf_rgba)
    plain = [p for p in mesh.parts if p.own_material and p.texture is None and p.colors is None]
    single = len({tuple(round(c, 3) for c in p.rgba) for p in plain}) <= 1
    out = []
    for part in mesh.parts:
        if part.texture is not None or part.colors is not None:
            out.append(part.rgba)
        elif urdf is not None and (not part.own_material or single):
            out.append(urdf)
        elif part.own_material:
            out.append(part.rgba)
        else:
            out.append(DEFAULT_RGBA)
    return out


def _rgba(values: Iterable[float]) -> Rgba:
    v = [min(1.0, max(0.0, float(c))) for c in values]
    return (v[0], v[1], v[2], v[3] if len(v) > 3 else 1.0)


# Pinocchio's visual model: what it loaded, and the converted meshes that replace its files.


def check_bounds(
    mesh: VisualMesh, geometry_object: pin.GeometryObject, tolerance: float = 0.01
) -> str | None:
    """Compare the converted mesh's box with the one Pinocchio (coal) loaded for the object.

    coal loads the mesh with the URDF's ``scale`` applied, the viewer applies it in the
    node's transform: the converted box times that scale should be coal's box.

    Returns:
        None when they agree within ``tolerance`` of coal's box diagonal, else one line.
    """
    try:
        geometry_object.geometry.computeLocalAABB()
        low = np.asarray(geometry_object.geometry.aabb_local.min_, dtype=float)
        high = np.asarray(geometry_object.geometry.aabb_local.max_, dtype=float)
    except (AttributeError, RuntimeError):  # no box (not a mesh)
        return None
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high >= low)):
        return None
    corners = mesh.bounds * np.asarray(geometry_object.meshScale, dtype=float)
    box = np.stack([corners.min(axis=0), corners.max(axis=0)])
    size = float(np.linalg.norm(high - low)) or 1.0
    if float(np.max(np.abs(box - np.stack([low, high])))) <= tolerance * size:
        return None
    why = ""
    if mesh.unit != 1.0:
        why = (
            f'; the file\'s <unit meter="{mesh.unit:g}"> is applied here, as RViz and Gazebo '
            "do, and ignored by Pinocchio's geometry"
        )
    return (
        f"{mesh.name}: the drawn mesh spans {_box(box)} m, the one Pinocchio loaded "
        f"{_box(np.stack([low, high]))} m{why}"
    )


def _box(box: npt.NDArray[np.float64]) -> str:
    return " to ".join("(" + ", ".join(f"{v:.4g}" for v in corner) + ")" for corner in box)


def from_coal(geometry_object: pin.GeometryObject) -> VisualMesh | None:
    """The triangles coal (assimp) loaded for a geometry object, in the file's frame (the
    URDF's scale taken out again), with no material: what to draw when trimesh cannot read a
    file that assimp can. None if the object holds no triangles."""
    import coal

    geometry = geometry_object.geometry
    if not isinstance(geometry, coal.BVHModelBase) or geometry.num_tris == 0:
        return None
    scale = np.asarray(geometry_object.meshScale, dtype=np.float64)
    if np.any(scale == 0) or not np.all(np.isfinite(scale)):
        return None
    points = np.asarray(geometry.vertices(), dtype=np.float64) / scale
    faces = np.empty((geometry.num_tris, 3), dtype=np.int64)
    for k in range(geometry.num_tris):  # as Pinocchio's own meshcat loader reads them
        triangle = geometry.tri_indices(k)
        faces[k] = (triangle[0], triangle[1], triangle[2])
    if np.prod(np.sign(scale)) < 0:
        faces = faces[:, ::-1]  # coal mirrored them with the scale
    positions, normals, faces, _, _ = _crease_normals(points, faces, None, None)
    part = _weld(positions, normals, faces, None, None, (DEFAULT_RGBA, False, None))
    return VisualMesh(str(geometry_object.meshPath), (part,))


def convert_geometry(
    geometry: pin.GeometryModel,
    sources: Mapping[str, MeshSource],
    *,
    collada_units: bool | None = None,
) -> dict[str, VisualMesh]:
    """Convert every mesh of a visual geometry model whose file is among ``sources``.

    Each file is converted once. An object with no file whose geometry holds triangles (an
    MJCF arm's mesh, as MuJoCo compiled it) is drawn from them. A file trimesh cannot read is
    drawn from the triangles Pinocchio (coal) loaded for it, without its colours; one neither
    gives triangles for is left out. Each is logged as a warning, as is a converted mesh whose
    box disagrees with Pinocchio's (:func:`check_bounds`).

    Args:
        geometry: Pinocchio's visual model (its objects' ``meshPath`` name the files).
        sources: The checked bytes of each mesh, by the ``meshPath`` Pinocchio was given.
            A mesh not here is not converted.
        collada_units: See :func:`convert`.

    Returns:
        The converted mesh of each geometry object, by object name.
    """
    done: dict[str, VisualMesh | None] = {}
    failed: dict[str, str] = {}
    warned: set[str] = set()
    out: dict[str, VisualMesh] = {}
    for obj in geometry.geometryObjects:
        path = str(obj.meshPath)
        if not path:  # triangles built in memory (an MJCF mesh as MuJoCo compiled it)
            built = from_coal(obj)
            if built is not None:
                out[obj.name] = built
            continue
        if path not in sources:
            continue
        source = sources[path]
        if path not in done:
            try:
                done[path] = convert(source, collada_units=collada_units)
            except MeshError as err:
                done[path] = None
                failed[path] = err.reason
        mesh = done[path]
        if mesh is None:
            mesh = from_coal(obj)  # per object: coal's triangles carry the URDF scale
            if path not in warned:
                warned.add(path)
                what = (
                    "not drawn: assimp gives no triangles either"
                    if mesh is None
                    else "drawn from the triangles Pinocchio (assimp) loaded, without colours"
                )
                logger.warning("%s: %s; %s", source.name, failed[path], what)
            if mesh is None:
                continue
            mesh = dataclasses.replace(mesh, name=source.name)
        else:
            mismatch = check_bounds(mesh, obj)
            if mismatch and path not in warned:
                warned.add(path)
                logger.warning("%s", mismatch)
        out[obj.name] = mesh
    return out


# Meshcat: three.js's JSON object format.


def _array(values: npt.NDArray[Any], item_size: int, normalized: bool = False) -> dict[str, Any]:
    import umsgpack

    values = np.ascontiguousarray(values)
    code, name = _EXTENSIONS[values.dtype]
    return {
        "itemSize": item_size,
        "type": name,
        "array": umsgpack.Ext(code, values.tobytes()),
        "normalized": normalized,
    }


def _colour_int(rgba: Iterable[float]) -> int:
    r, g, b = (min(255, max(0, round(float(c) * 255))) for c in list(rgba)[:3])
    return (r << 16) | (g << 8) | b


def _uuid() -> str:
    return str(uuid.uuid4())


class _Lowering:
    """Collects the geometries, materials, textures and images of one three.js object."""

    def __init__(self, material_properties: Mapping[str, Any]) -> None:
        self.extra = dict(material_properties)
        self.out: dict[str, list[dict[str, Any]]] = {
            "geometries": [],
            "materials": [],
            "textures": [],
            "images": [],
        }
        self._images: dict[bytes, str] = {}

    def geometry(self, parts: tuple[Part, ...], *, uv: bool, color: bool, normals: bool) -> str:
        positions = np.concatenate([p.positions for p in parts]).astype(np.float32)
        offsets = np.cumsum([0] + [len(p.positions) for p in parts])
        attributes: dict[str, Any] = {"position": _array(positions, 3)}
        if normals:
            packed = np.concatenate([p.normals for p in parts])
            attributes["normal"] = _array(
                np.round(np.clip(packed, -1, 1) * 127).astype(np.int8), 3, True
            )
        if uv:
            attributes["uv"] = _array(np.concatenate([_of(p.uvs) for p in parts]), 2)
        if color:
            attributes["color"] = _array(np.concatenate([_of(p.colors) for p in parts]), 4, True)
        index = np.concatenate(
            [p.indices.astype(np.int64) + offsets[k] for k, p in enumerate(parts)]
        )
        index_type = np.uint16 if len(positions) < 65536 else np.uint32
        centre = (positions.min(axis=0) + positions.max(axis=0)) / 2
        entry = {
            "uuid": _uuid(),
            "type": "BufferGeometry",
            "data": {
                "attributes": attributes,
                "index": _array(index.astype(index_type).ravel(), 1),
                "boundingSphere": {
                    "center": [float(c) for c in centre],
                    "radius": float(np.max(np.linalg.norm(positions - centre, axis=1))),
                },
            },
        }
        self.out["geometries"].append(entry)
        return str(entry["uuid"])

    def texture(self, data: bytes, mime: str) -> str:
        key = hashlib.sha256(data).digest()
        if key not in self._images:
            self._images[key] = _uuid()
            url = f"data:{mime};base64," + base64.b64encode(data).decode("ascii")
            self.out["images"].append({"uuid": self._images[key], "url": url})
        entry = {
            "uuid": _uuid(),
            "image": self._images[key],
            "wrap": [1000, 1000],  # RepeatWrapping: OBJ and Collada UVs may leave [0, 1]
            "repeat": [1, 1],
            "flipY": True,  # trimesh gives every format's UVs with the origin bottom-left
            "minFilter": 1008,  # LinearMipmapLinearFilter
            "magFilter": 1006,  # LinearFilter
        }
        self.out["textures"].append(entry)
        return str(entry["uuid"])

    def material(
        self,
        rgba: Iterable[float],
        *,
        texture: str | None = None,
        vertex_colors: bool = False,
        flat: bool = False,
    ) -> str:
        r, g, b, alpha = _rgba(rgba)
        entry: dict[str, Any] = {
            "uuid": _uuid(),
            "type": "MeshPhongMaterial",
            "color": _colour_int((r, g, b)),
            "specular": 0x111111,
            "shininess": 30,
            "side": 2,  # DoubleSide, as meshcat's own materials
            "opacity": alpha,
            "transparent": alpha < 1.0,
            "vertexColors": vertex_colors,
            "flatShading": flat,
        }
        if texture is not None:
            entry["map"] = texture
        entry.update(self.extra)
        self.out["materials"].append(entry)
        return str(entry["uuid"])


def _of(values: Any) -> Any:
    assert values is not None
    return values


def _node(kind: str, **fields: Any) -> dict[str, Any]:
    return {"uuid": _uuid(), "type": kind, "matrix": list(_IDENTITY), **fields}


def meshcat_object(
    mesh: VisualMesh,
    *,
    urdf_rgba: Iterable[float] | None = None,
    ghost_rgba: Iterable[float] | None = None,
    material_properties: Mapping[str, Any] | None = None,
) -> Any:
    """The meshcat object of a converted mesh, for ``Visualizer.set_object``.

    One part is one ``THREE.Mesh``; several are a ``THREE.Group`` of one single-material mesh
    each (so that meshcat's ``set_property("color")``, which assumes one material per mesh,
    still works on them). With ``ghost_rgba``: one mesh of all the parts with one material of
    that colour, no texture, no vertex colours and no normals (the page computes smooth ones).

    Args:
        mesh: The converted mesh.
        urdf_rgba: The URDF ``<material>`` colour of the visual, or None (see
            :func:`part_colours`).
        ghost_rgba: One colour and opacity for the whole mesh.
        material_properties: More three.js material fields (``depthWrite``, ...).

    Returns:
        A ``meshcat.geometry.Object`` whose ``lower()`` is in three.js's JSON object format.
    """
    lowering = _Lowering(material_properties or {})
    if ghost_rgba is not None:
        flat = all(p.flat for p in mesh.parts)
        root = _node(
            "Mesh",
            geometry=lowering.geometry(mesh.parts, uv=False, color=False, normals=False),
            material=lowering.material(ghost_rgba, flat=flat),
        )
    else:
        children = []
        for part, rgba in zip(mesh.parts, part_colours(mesh, urdf_rgba)):
            textured = part.texture is not None and part.uvs is not None
            geometry = lowering.geometry(
                (part,), uv=textured, color=part.colors is not None, normals=not part.flat
            )
            texture = lowering.texture(_of(part.texture), part.texture_mime) if textured else None
            material = lowering.material(
                rgba, texture=texture, vertex_colors=part.colors is not None, flat=part.flat
            )
            children.append(_node("Mesh", geometry=geometry, material=material))
        root = children[0] if len(children) == 1 else _node("Group", children=children)
    return mesh_object_type()(lowering.out, root)


@functools.cache
def mesh_object_type() -> type[Any]:
    """The class of :func:`meshcat_object`'s objects, a ``meshcat.geometry.Object`` made on
    first use (so that importing this module does not import meshcat)."""
    import_meshcat()
    import meshcat.geometry as mg

    class MeshObject(mg.Object):  # type: ignore[misc]
        """A converted mesh as a meshcat object (``SetObject`` sends its ``lower()`` as it is)."""

        def __init__(self, tables: dict[str, Any], root: dict[str, Any]) -> None:
            mg.SceneElement.__init__(self)
            self.geometry = None
            self.material = None
            self.tables = tables
            self.root = root

        def lower(self) -> dict[str, Any]:
            return {
                "metadata": {"version": 4.5, "type": "Object"},
                **self.tables,
                "object": dict(self.root, uuid=self.uuid),
            }

    return MeshObject
