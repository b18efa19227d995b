"""OBJ and its material libraries: indices, face sizes, and the files they name."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ._base import QUADRATIC, CheckedMesh, Context, broken, check_image, too_large

# OBJ and MTL.

#: OBJ statements that name other files or commands and that no mesh loader needs.
_OBJ_DROPPED = frozenset({b"call", b"csh", b"maplib", b"shadow_obj", b"trace_obj"})

#: Options of MTL texture statements, with the number of values each takes (at most).
_MTL_OPTIONS = {
    "-blendu": 1,
    "-blendv": 1,
    "-bm": 1,
    "-boost": 1,
    "-cc": 1,
    "-clamp": 1,
    "-imfchan": 1,
    "-mm": 2,
    "-o": 3,
    "-s": 3,
    "-t": 3,
    "-texres": 1,
    "-type": 1,
}
_MTL_TEXTURES = frozenset({"bump", "disp", "decal", "refl", "norm"})


def _lines(data: bytes) -> list[bytes]:
    """The lines of an OBJ or MTL file, with backslash continuations joined."""
    if b"\\" in data:
        data = re.sub(rb"\\[ \t]*\r?\n", b" ", data)
    return data.split(b"\n")


def check(data: bytes, context: Context) -> CheckedMesh:
    limits = context.limits
    counts = {b"v": 0, b"vt": 0, b"vn": 0}
    coords: list[bytes] = []
    faces: list[bytes] = []  # the index tokens of every face, line and point, in order
    sizes: list[int] = []
    now: list[tuple[int, int, int]] = []  # vertex counts when each element was read
    lines_of: list[int] = []
    kinds: list[bool] = []  # True for a face (f), False for a line or point (l, p)
    out: list[bytes] = []
    for number, line in enumerate(_lines(data), start=1):
        stripped = line.strip()
        if not stripped or stripped[:1] == b"#":
            out.append(line)
            continue
        parts = stripped.split(None, 1)
        key = parts[0]
        rest = parts[1] if len(parts) > 1 else b""
        if key in counts:
            counts[key] += 1
            if key == b"v":
                xyz = rest.split()[:3]
                if len(xyz) < 3:
                    raise broken(
                        f"vertex {counts[key]} (line {number}) has fewer than 3 coordinates"
                    )
                coords.extend(xyz)
        elif key in (b"f", b"l", b"p"):
            tokens = rest.split()
            if key == b"f" and len(tokens) > limits.face_vertices:
                raise too_large(
                    f"face {len(sizes) + 1} (line {number}) has {len(tokens)} vertices, more "
                    f"than the limit of {limits.face_vertices} ({QUADRATIC})"
                )
            faces.extend(tokens)
            sizes.append(len(tokens))
            now.append((counts[b"v"], counts[b"vt"], counts[b"vn"]))
            lines_of.append(number)
            kinds.append(key == b"f")
        elif key == b"mtllib":
            name = context.named_file(
                rest.decode("utf-8", "surrogateescape").strip(),
                "material library",
                lambda mtl, folder: _check_mtl(mtl, folder, context),
            )
            if name is not None:
                out.append(b"mtllib " + name.encode())
            continue
        elif key.lower() in _OBJ_DROPPED:
            continue
        out.append(line)
    if counts[b"v"] == 0:
        raise broken("the OBJ has no vertices")
    try:
        values = np.array(coords).astype(np.float64)
    except ValueError:
        raise broken("a vertex coordinate is not a number") from None
    if not np.all(np.isfinite(values)):
        raise broken("a vertex coordinate is not finite (nan or inf)")
    size = np.asarray(sizes, dtype=np.int64)
    is_face = np.asarray(kinds, dtype=bool)
    triangles = int(np.maximum(size[is_face] - 2, 0).sum()) if len(size) else 0
    if triangles == 0:
        raise broken("the OBJ has no faces")
    if triangles > limits.file_triangles:
        raise too_large(
            f"it has {triangles} triangles, more than the limit of {limits.file_triangles} "
            "for a mesh"
        )
    polygon = int(size[is_face & (size > 4)].sum())
    if polygon > limits.polygon_vertices:
        raise too_large(
            f"its faces of more than 4 vertices have {polygon} vertices in all, more than the "
            f"limit of {limits.polygon_vertices} ({QUADRATIC})"
        )
    _check_obj_indices(faces, size, np.asarray(now, dtype=np.int64), lines_of, counts)
    return context.result(b"\n".join(out), triangles)


def _check_obj_indices(
    tokens: list[bytes],
    sizes: np.ndarray,
    now: np.ndarray,
    lines_of: list[int],
    counts: dict[bytes, int],
) -> None:
    """Every index of every face in range: 1..N, or -1..-n (relative to the n read so far)."""
    if not tokens:
        return
    table = np.array(tokens)
    first = np.char.partition(table, b"/")
    second = np.char.partition(first[:, 2], b"/")
    owner = np.repeat(np.arange(len(sizes)), sizes)
    columns = (
        (first[:, 0], b"v", "vertex"),
        (second[:, 0], b"vt", "texture coordinate"),
        (second[:, 2], b"vn", "normal"),
    )
    for slot, (column, key, label) in enumerate(columns):
        present = np.char.str_len(column) > 0
        if slot == 0 and not np.all(present):
            bad = int(owner[np.flatnonzero(~present)[0]])
            raise broken(f"an element on line {lines_of[bad]} has an empty vertex index")
        if not np.any(present):
            continue
        try:
            index = column[present].astype(np.int64)
        except (ValueError, OverflowError):
            raise broken(f"a {label} index is not an integer") from None
        where = owner[present]
        total = counts[key]
        so_far = now[where, slot]
        valid = ((index >= 1) & (index <= total)) | ((index < 0) & (-index <= so_far))
        if not np.all(valid):
            bad = int(np.flatnonzero(~valid)[0])
            value = int(index[bad])
            line = lines_of[int(where[bad])]
            have = total if value >= 0 else int(so_far[bad])
            raise broken(
                f"the element on line {line} names {label} {value}, but the file has {have} "
                f"{label}{'' if have == 1 else 's'}"
                + (" (OBJ indices start at 1)" if value == 0 else "")
                + (" before it" if value < 0 else "")
            )


def _check_mtl(data: bytes, folder: Path, context: Context) -> tuple[str, bytes]:
    """Check a material library: its textures are checked and copied, or their lines dropped."""
    out = []
    for line in _lines(data):
        words = line.decode("utf-8", "surrogateescape").split()
        key = words[0].lower() if words else ""
        if key.startswith("map_") or key in _MTL_TEXTURES:
            options, name = _mtl_texture(words[1:])
            copy = context.named_file(name, "image", check_image, base=folder) if name else None
            if copy is not None:
                out.append(" ".join([words[0], *options, copy]).encode("utf-8", "surrogateescape"))
            continue
        out.append(line)
    return ".mtl", b"\n".join(out)


def _mtl_texture(words: list[str]) -> tuple[list[str], str]:
    """Split the words after an MTL texture keyword into options and the file name."""
    options: list[str] = []
    index = 0
    while index < len(words) and words[index].lower() in _MTL_OPTIONS:
        most = _MTL_OPTIONS[words[index].lower()]
        options.append(words[index])
        index += 1
        taken = 0
        while index < len(words) and taken < most:
            if words[index].lower() in ("on", "off") or _is_number(words[index]):
                options.append(words[index])
                index += 1
                taken += 1
            elif taken == 0 and most == 1:  # -type sphere, -imfchan l
                options.append(words[index])
                index += 1
                taken += 1
            else:
                break
    return options, " ".join(words[index:])


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
