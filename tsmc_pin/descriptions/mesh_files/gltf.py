"""glTF 2 (.gltf) and GLB: JSON, buffers, views, accessors, indices, scenes and images."""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np

from ._base import CheckedMesh, Context, Refusal, broken, check_image

# glTF 2.

_GLB_JSON = 0x4E4F534A
_GLB_BIN = 0x004E4942
_COMPONENT_DTYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_COMPONENT_BYTES = {key: np.dtype(value).itemsize for key, value in _COMPONENT_DTYPES.items()}
_INDEX_TYPES = {5121: "<u1", 5123: "<u2", 5125: "<u4"}
_TYPE_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def check_gltf(data: bytes, context: Context) -> CheckedMesh:
    document = _gltf_json(data)
    triangles = _check_gltf_document(document, context, None)
    return context.result(json.dumps(document, separators=(",", ":")).encode(), triangles)


def check_glb(data: bytes, context: Context) -> CheckedMesh:
    if len(data) < 20 or data[:4] != b"glTF":
        raise broken("not a GLB file (no glTF header)")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise Refusal("unsupported", f"glTF version {version} (only version 2 is drawn)")
    if length != len(data):
        raise broken(f"the GLB header says {length} bytes, the file has {len(data)}")
    chunks: list[tuple[int, bytes]] = []
    offset = 12
    while offset < length:
        if offset + 8 > length:
            raise broken("a GLB chunk header is cut off")
        size, kind = struct.unpack_from("<II", data, offset)
        if offset + 8 + size > length:
            raise broken(f"a GLB chunk of {size} bytes runs past the end of the file")
        chunks.append((kind, data[offset + 8 : offset + 8 + size]))
        offset += 8 + size
    if not chunks or chunks[0][0] != _GLB_JSON:
        raise broken("the first GLB chunk is not JSON")
    binary = chunks[1][1] if len(chunks) > 1 and chunks[1][0] == _GLB_BIN else None
    document = _gltf_json(chunks[0][1])
    triangles = _check_gltf_document(document, context, binary)
    text = json.dumps(document, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<II", len(text), _GLB_JSON) + text
    if binary is not None:
        padded = binary + b"\x00" * (-len(binary) % 4)
        body += struct.pack("<II", len(padded), _GLB_BIN) + padded
    return context.result(b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body, triangles)


def _gltf_json(data: bytes) -> dict[str, Any]:
    try:
        document = json.loads(data.decode("utf-8-sig"))
    except (UnicodeDecodeError, ValueError) as err:
        raise broken(f"not glTF JSON: {' '.join(str(err).split())[:120]}") from None
    except RecursionError:
        raise broken("not glTF JSON: nested too deeply") from None
    if not isinstance(document, dict):
        raise broken("not glTF JSON: the top level is not an object")
    version = str(_field(document, "asset", dict, {}).get("version", ""))
    if not version.startswith("2"):
        raise Refusal("unsupported", f"glTF version {version or '?'} (only version 2 is drawn)")
    required = _field(document, "extensionsRequired", list, [])
    if required:
        shown = ", ".join(str(x) for x in required[:4])
        raise Refusal(
            "unsupported", f"it requires glTF extensions ({shown}), which are not checked"
        )
    return document


def _field(owner: dict[str, Any], key: str, kind: type, default: Any = None) -> Any:
    value: Any = owner.get(key, default)
    if value is None and default is None:
        return None
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise broken(f"glTF {key!r} is not {'an integer' if kind is int else kind.__name__}")
    if isinstance(value, int) and value < 0:
        raise broken(f"glTF {key!r} is negative")
    return value


def _item(document: dict[str, Any], array: str, index: Any) -> dict[str, Any]:
    items = _field(document, array, list, [])
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
        raise broken(f"glTF names {array}[{index}], which does not exist")
    item = items[index]
    if not isinstance(item, dict):
        raise broken(f"glTF {array}[{index}] is not an object")
    return item


def _check_gltf_document(document: dict[str, Any], context: Context, binary: bytes | None) -> int:
    """Check buffers, views, accessors, meshes and images; rewrite their URIs; return the
    triangles the scene draws."""
    buffers: list[bytes] = []
    for index, buffer in enumerate(_field(document, "buffers", list, [])):
        if not isinstance(buffer, dict):
            raise broken(f"glTF buffers[{index}] is not an object")
        length = _field(buffer, "byteLength", int, 0)
        uri = buffer.get("uri")
        if uri is None:
            if binary is None or index != 0:
                raise broken(f"glTF buffers[{index}] has no uri and no GLB binary chunk")
            data = binary
        else:
            if not isinstance(uri, str):
                raise broken(f"glTF buffers[{index}].uri is not a string")
            kept: list[bytes] = []

            def keep(content: bytes, folder: Path, kept: list[bytes] = kept) -> tuple[str, bytes]:
                kept.append(content)
                return ".bin", content

            name = context.named_file(uri, "buffer", keep, uri=True)
            if name is None:
                failed = context.files[-1]
                raise Refusal(failed.status, f"its buffer {failed.reference!r}: {failed.reason}")
            buffer["uri"] = name
            data = kept[0]
        if len(data) < length:
            raise broken(f"glTF buffers[{index}] holds {len(data)} bytes, it declares {length}")
        buffers.append(data)
    views = []
    for index, view in enumerate(_field(document, "bufferViews", list, [])):
        if not isinstance(view, dict):
            raise broken(f"glTF bufferViews[{index}] is not an object")
        source = _field(view, "buffer", int)
        if source is None or source >= len(buffers):
            raise broken(f"glTF bufferViews[{index}] names buffer {source}, which does not exist")
        start = _field(view, "byteOffset", int, 0)
        length = _field(view, "byteLength", int, 0)
        stride = _field(view, "byteStride", int, 0)
        if start + length > len(buffers[source]):
            raise broken(f"glTF bufferViews[{index}] runs past the end of its buffer")
        views.append((buffers[source], start, length, stride))
    _field(document, "accessors", list, [])

    def accessor(index: Any, kinds: tuple[str, ...]) -> tuple[dict[str, Any], np.ndarray | None]:
        entry = _item(document, "accessors", index)
        if "sparse" in entry:
            raise Refusal("unsupported", "it uses sparse glTF accessors, which are not checked")
        component = _field(entry, "componentType", int)
        kind = entry.get("type")
        if (
            component not in _COMPONENT_BYTES
            or not isinstance(kind, str)
            or kind not in _TYPE_SIZES
        ):
            raise broken(f"glTF accessors[{index}] has an unknown type")
        if kind not in kinds:
            raise broken(f"glTF accessors[{index}] is {kind}, expected {' or '.join(kinds)}")
        count = _field(entry, "count", int, 0)
        size = _COMPONENT_BYTES[component] * _TYPE_SIZES[kind]
        view_index = entry.get("bufferView")
        if view_index is None:
            return entry, None  # all zeros
        if isinstance(view_index, bool) or not isinstance(view_index, int):
            raise broken(f"glTF accessors[{index}].bufferView is not an integer")
        if not 0 <= view_index < len(views):
            raise broken(
                f"glTF accessors[{index}] names bufferViews[{view_index}], which does not exist"
            )
        data, start, length, stride = views[view_index]
        stride = stride or size
        offset = _field(entry, "byteOffset", int, 0)
        if count and offset + (count - 1) * stride + size > length:
            raise broken(f"glTF accessors[{index}] reads past the end of its buffer view")
        if not count:
            return entry, np.zeros((0, _TYPE_SIZES[kind]))
        dtype = np.dtype(_COMPONENT_DTYPES[component])
        raw = np.lib.stride_tricks.as_strided(
            np.frombuffer(data, dtype=np.uint8, count=length, offset=start)[offset:],
            shape=(count, size),
            strides=(stride, 1),
        )
        values = np.ascontiguousarray(raw).view(dtype).reshape(count, _TYPE_SIZES[kind])
        return entry, values

    triangles_of: list[int] = []
    for index, mesh in enumerate(_field(document, "meshes", list, [])):
        if not isinstance(mesh, dict):
            raise broken(f"glTF meshes[{index}] is not an object")
        total = 0
        for primitive in _field(mesh, "primitives", list, []):
            if not isinstance(primitive, dict):
                raise broken(f"a primitive of glTF meshes[{index}] is not an object")
            attributes = _field(primitive, "attributes", dict, {})
            if "POSITION" not in attributes:
                raise broken(f"a primitive of glTF meshes[{index}] has no POSITION")
            entry, positions = accessor(attributes["POSITION"], ("VEC3",))
            if positions is not None and entry.get("componentType") == 5126:
                if not np.all(np.isfinite(positions)):
                    raise broken(f"a vertex position of glTF meshes[{index}] is not finite")
            vertices = _field(entry, "count", int, 0)
            count = vertices
            if primitive.get("indices") is not None:
                entry, values = accessor(primitive["indices"], ("SCALAR",))
                if entry.get("componentType") not in _INDEX_TYPES:
                    raise broken(f"the indices of glTF meshes[{index}] are not unsigned integers")
                count = _field(entry, "count", int, 0)
                if values is not None and values.size and int(values.max()) >= vertices:
                    raise broken(
                        f"glTF meshes[{index}] names vertex {int(values.max())}, but its "
                        f"primitive has {vertices}"
                    )
            mode = _field(primitive, "mode", int, 4)
            if mode == 4:
                total += count // 3
            elif mode in (5, 6):
                total += max(count - 2, 0)
        triangles_of.append(total)
    for image in _field(document, "images", list, []):
        if isinstance(image, dict) and isinstance(image.get("uri"), str):
            name = context.named_file(image["uri"], "image", check_image, uri=True)
            image["uri"] = name if name is not None else context.blank_image()
            image.pop("mimeType", None)
    return _gltf_scene_triangles(document, triangles_of)


def _gltf_scene_triangles(document: dict[str, Any], triangles_of: list[int]) -> int:
    nodes = _field(document, "nodes", list, [])
    memo: dict[int, int] = {}
    active: set[int] = set()

    def node(index: Any) -> int:
        entry = _item(document, "nodes", index)
        if index in memo:
            return memo[index]
        if index in active:
            raise broken(f"glTF nodes[{index}] is its own descendant (a cycle)")
        active.add(index)
        total = 0
        mesh = entry.get("mesh")
        if mesh is not None:
            _item(document, "meshes", mesh)
            total += triangles_of[mesh]
        for child in _field(entry, "children", list, []):
            total += node(child)
        active.discard(index)
        memo[index] = total
        return total

    scenes = _field(document, "scenes", list, [])
    if scenes:
        chosen = document.get("scene", 0)
        roots = _field(_item(document, "scenes", chosen), "nodes", list, [])
    else:
        children = {
            c
            for n in nodes
            if isinstance(n, dict) and isinstance(n.get("children"), list)
            for c in n["children"]
            if isinstance(c, int)
        }
        roots = [i for i in range(len(nodes)) if i not in children]
    triangles = sum(node(r) for r in roots)
    if triangles == 0:
        raise broken("the glTF scene draws no triangles")
    return triangles
