"""Collada: the hardened XML parser, arrays, sources, indices, instances, and images."""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np

from ._base import (
    QUADRATIC,
    CheckedMesh,
    Context,
    MeshLimits,
    NamedFile,
    broken,
    check_image,
    too_large,
)

# Collada.

_DECLARATION = re.compile(rb"<!\s*(?:DOCTYPE|ENTITY)", re.IGNORECASE)

#: Collada primitive elements: those whose faces assimp splits (polygons) and the others.
_POLYGONAL = frozenset({"polylist", "polygons"})
_STRIPS = frozenset({"trifans", "tristrips"})
_PRIMITIVES = frozenset({"triangles", "lines", "linestrips"}) | _POLYGONAL | _STRIPS


def _local(element: Any) -> str:
    tag = element.tag
    if not isinstance(tag, str):
        return ""
    return tag.rpartition("}")[2]


def _children(element: Any, name: str) -> list[Any]:
    return [child for child in element if _local(child) == name]


def _count(element: Any, attribute: str, default: int | None = None) -> int:
    text = element.get(attribute)
    if text is None:
        if default is None:
            raise broken(f"<{_local(element)}> has no {attribute}=")
        return default
    try:
        value = int(text.strip())
    except ValueError:
        raise broken(f'<{_local(element)} {attribute}="{text[:20]}"> is not an integer') from None
    if value < 0:
        raise broken(f'<{_local(element)} {attribute}="{value}"> is negative')
    return value


def _integers(texts: list[str], where: str) -> np.ndarray:
    joined = " ".join(t for t in texts if t)
    if not joined.strip():
        return np.zeros(0, dtype=np.int64)
    try:
        return np.array(joined.split(), dtype=np.int64)
    except (ValueError, OverflowError):
        raise broken(f"{where} holds an index that is not an integer") from None


def check(data: bytes, context: Context) -> CheckedMesh:
    from lxml import etree

    limits = context.limits
    if _DECLARATION.search(data[:65536]) or _DECLARATION.search(data):
        raise broken("the file declares a DOCTYPE or entities, which a Collada file never needs")
    tags = data.count(b"<")
    if tags > limits.xml_elements:
        raise too_large(
            f"it has {tags} XML tags, more than the limit of {limits.xml_elements} for a "
            "Collada file"
        )
    parser = etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        load_dtd=False,
        dtd_validation=False,
        huge_tree=True,  # large float arrays; the size and tag bounds hold the tree
        remove_comments=True,
        remove_pis=True,
    )
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as err:
        message = re.sub(r"\s*\(<string>, line \d+\)$", "", " ".join(str(err).split()))
        raise broken(f"not well-formed XML: {message}") from None
    if root is None or _local(root) != "COLLADA":
        raise broken(
            f"not a Collada file: the root element is <{_local(root) if root is not None else ''}>"
        )
    elements = [e for e in root.iter() if isinstance(e.tag, str)]
    for element in elements:  # a reference to another document: no loader follows it
        url = element.get("url")
        if url is not None and not url.startswith("#"):
            context.files.append(
                NamedFile(url[:80], "external reference", None, "refused", "not followed")
            )
            parent = element.getparent()
            if parent is not None:
                parent.remove(element)
    elements = [e for e in root.iter() if isinstance(e.tag, str)]
    ids = {e.get("id"): e for e in elements if e.get("id")}
    for element in elements:
        if _local(element) == "image":
            _dae_image(element, context)
    counts: dict[int, int] = {}  # id(source or vertices element) -> values it indexes

    def indexed(input_element: Any, where: str) -> int:
        target = ids.get((input_element.get("source") or "").lstrip("#"))
        if target is None:
            raise broken(
                f"an <input> of {where} names {input_element.get('source')!r}, which does not exist"
            )
        if id(target) not in counts:
            counts[id(target)] = _dae_values(target, ids, where)
        return counts[id(target)]

    triangles_of: dict[str, int] = {}
    polygon = 0
    for geometry in (e for e in elements if _local(e) == "geometry"):
        name = geometry.get("id") or geometry.get("name") or "?"
        where = f"geometry {name!r}"
        total = 0
        for mesh in _children(geometry, "mesh"):
            for vertices in _children(mesh, "vertices"):
                for entry in _children(vertices, "input"):
                    if entry.get("semantic") == "POSITION":
                        _dae_positions(ids.get((entry.get("source") or "").lstrip("#")), where)
            for primitive in (c for c in mesh if _local(c) in _PRIMITIVES):
                faces, work = _dae_primitive(primitive, where, indexed, limits)
                total += faces
                polygon += work
        triangles_of[name] = total
    if polygon > limits.polygon_vertices:
        raise too_large(
            f"its faces of more than 4 vertices have {polygon} vertices in all, more than the "
            f"limit of {limits.polygon_vertices} ({QUADRATIC})"
        )
    triangles = _dae_scene_triangles(root, elements, ids, triangles_of)
    if triangles == 0:
        raise broken("the Collada file draws no triangles (no <scene> instances a geometry)")
    if triangles > limits.file_triangles:
        raise too_large(
            f"it draws {triangles} triangles (instances counted), more than the limit of "
            f"{limits.file_triangles} for a mesh"
        )
    text = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    return context.result(text, triangles)


def _dae_image(image: Any, context: Context) -> None:
    """Point an <image> at a checked copy of its file, or at a blank image if it is dropped."""
    for init in _children(image, "init_from"):
        holder = init
        refs = _children(init, "ref")  # Collada 1.5: <init_from><ref>URI</ref></init_from>
        if refs:
            holder = refs[0]
        elif len(init):
            continue  # embedded data (<hex>): nothing to read
        reference = (holder.text or "").strip()
        if not reference:
            continue
        name = context.named_file(reference, "image", check_image, uri=True)
        holder.text = name if name is not None else context.blank_image()


def _dae_values(target: Any, ids: dict[str, Any], where: str) -> int:
    """How many values an <input> may index: a <source>'s accessor count, or <vertices>'."""
    kind = _local(target)
    if kind == "vertices":
        for entry in _children(target, "input"):
            if entry.get("semantic") == "POSITION":
                source = ids.get((entry.get("source") or "").lstrip("#"))
                if source is None or _local(source) != "source":
                    raise broken(f"the <vertices> of {where} name no position <source>")
                return _dae_values(source, ids, where)
        raise broken(f"the <vertices> of {where} have no POSITION input")
    if kind != "source":
        raise broken(f"an <input> of {where} names a <{kind}>, not a <source>")
    accessor = next(
        (a for t in _children(target, "technique_common") for a in _children(t, "accessor")), None
    )
    if accessor is None:
        raise broken(f"the <source> {target.get('id')!r} of {where} has no <accessor>")
    count = _count(accessor, "count")
    stride = max(_count(accessor, "stride", 1), 1)
    offset = _count(accessor, "offset", 0)
    array = ids.get((accessor.get("source") or "").lstrip("#"))
    if array is None:
        arrays = [c for c in target if _local(c).endswith("_array")]
        array = arrays[0] if arrays else None
    if array is None:
        raise broken(f"the <source> {target.get('id')!r} of {where} has no array")
    declared = _count(array, "count")
    held = len((array.text or "").split())
    if held < declared:
        raise broken(
            f"<{_local(array)} id={array.get('id')!r}> of {where} declares {declared} values "
            f"and holds {held}"
        )
    if count and offset + (count - 1) * stride + 1 > declared:
        raise broken(
            f"the accessor of <source> {target.get('id')!r} of {where} reads {count} x "
            f"{stride} values from an array of {declared}"
        )
    return count


def _dae_positions(source: Any, where: str) -> None:
    """The vertex positions must be finite numbers."""
    if source is None:
        return
    for array in (c for c in source if _local(c) == "float_array"):
        try:
            values = np.array((array.text or "").split(), dtype=np.float64)
        except ValueError:
            raise broken(f"a vertex position of {where} is not a number") from None
        if not np.all(np.isfinite(values)):
            raise broken(f"a vertex position of {where} is not finite (nan or inf)")


def _dae_primitive(
    primitive: Any, where: str, indexed: Callable[[Any, str], int], limits: MeshLimits
) -> tuple[int, int]:
    """Check one primitive's indices and face sizes; return (triangles, polygon vertices)."""
    kind = _local(primitive)
    label = f"<{kind}> of {where}"
    inputs = _children(primitive, "input")
    if not any(entry.get("semantic") == "VERTEX" for entry in inputs):
        raise broken(f"{label} has no VERTEX <input>: it names no positions")
    offsets = [_count(entry, "offset", 0) for entry in inputs]
    stride = max(offsets) + 1
    blocks = [p.text or "" for p in _children(primitive, "p")]
    for hole in _children(primitive, "ph"):
        blocks += [p.text or "" for p in _children(hole, "p")]
    sizes: np.ndarray
    if kind == "polygons" or kind in _STRIPS or kind == "linestrips":
        arrays = [_integers([block], label) for block in blocks]
        indices = np.concatenate(arrays) if arrays else np.zeros(0, dtype=np.int64)
        if any(len(a) % stride for a in arrays):
            raise broken(f"{label} has a <p> whose length is not a multiple of {stride}")
        sizes = np.array([len(a) // stride for a in arrays], dtype=np.int64)
    else:
        indices = _integers(blocks, label)
        if len(indices) % stride:
            raise broken(f"{label}: {len(indices)} indices, not a multiple of {stride}")
        if kind == "polylist":
            sizes = _integers([c.text or "" for c in _children(primitive, "vcount")], label)
            if np.any(sizes < 0) or int(sizes.sum()) * stride != len(indices):
                raise broken(
                    f"{label}: the <vcount> add up to {int(sizes.sum())} vertices, the <p> "
                    f"holds {len(indices) // stride}"
                )
        elif kind == "triangles":
            if (len(indices) // stride) % 3:
                raise broken(f"{label}: {len(indices) // stride} vertices, not whole triangles")
            sizes = np.full(len(indices) // stride // 3, 3, dtype=np.int64)
        else:  # lines
            sizes = np.zeros(0, dtype=np.int64)
    for entry, offset in zip(inputs, offsets):
        column = indices[offset::stride]
        if column.size == 0:
            continue
        count = indexed(entry, where)
        low, high = int(column.min()), int(column.max())
        if low < 0 or high >= count:
            bad = low if low < 0 else high
            raise broken(
                f"{label} names index {bad} of {entry.get('source')!r}, which has {count} "
                f"value{'' if count == 1 else 's'}"
            )
    if kind in _POLYGONAL and sizes.size and int(sizes.max()) > limits.face_vertices:
        raise too_large(
            f"{label} has a face of {int(sizes.max())} vertices, more than the limit of "
            f"{limits.face_vertices} ({QUADRATIC})"
        )
    if kind in ("lines", "linestrips"):
        return 0, 0
    work = int(sizes[sizes > 4].sum()) if kind in _POLYGONAL else 0
    return int(np.maximum(sizes - 2, 0).sum()), work


def _dae_scene_triangles(
    root: Any, elements: list[Any], ids: dict[str, Any], triangles_of: dict[str, int]
) -> int:
    """Triangles the scene draws: every instance of a geometry counted (nodes may repeat)."""
    memo: dict[int, int] = {}
    active: set[int] = set()

    def geometry(url: str) -> int:
        target = ids.get(url.lstrip("#"))
        if target is None:
            raise broken(f"an instance names {url!r}, which does not exist")
        if _local(target) == "controller":  # a skin: its source is the geometry
            skins = [s for s in target if _local(s) in ("skin", "morph")]
            return geometry(skins[0].get("source") or "") if skins else 0
        if _local(target) != "geometry":
            raise broken(f"an instance names {url!r}, a <{_local(target)}>, not a geometry")
        return triangles_of.get(target.get("id") or target.get("name") or "?", 0)

    def node(element: Any) -> int:
        key = id(element)
        if key in memo:
            return memo[key]
        if key in active:
            raise broken(f"node {element.get('id')!r} instances itself (a cycle)")
        active.add(key)
        total = 0
        for child in element:
            kind = _local(child)
            if kind in ("instance_geometry", "instance_controller"):
                total += geometry(child.get("url") or "")
            elif kind == "node":
                total += node(child)
            elif kind == "instance_node":
                target = ids.get((child.get("url") or "").lstrip("#"))
                if target is None or _local(target) != "node":
                    raise broken(f"an <instance_node> names {child.get('url')!r}, not a node")
                total += node(target)
        active.discard(key)
        memo[key] = total
        return total

    scenes = [
        ids.get((i.get("url") or "").lstrip("#"))
        for s in _children(root, "scene")
        for i in _children(s, "instance_visual_scene")
    ]
    if not any(s is not None for s in scenes):
        scenes = [e for e in elements if _local(e) == "visual_scene"][:1]
    return sum(node(scene) for scene in scenes if scene is not None)
