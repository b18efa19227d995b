"""Reading mesh files safely: size bounds, format checks, and copies that name only checked files.

A mesh is input from elsewhere, like the URDF that names it, and the loaders downstream trust
it: Pinocchio's meshcat viewer embeds every image a Collada file names in its ``<init_from>``
(any file: ``/etc/passwd``, ``/proc/self/environ``) in the page; assimp (through Pinocchio and
coal) reads the ``mtllib`` of an OBJ and the ``buffers`` of a glTF wherever they point, splits a
polygon into triangles in time growing with the square of its size (a 60 000-vertex face keeps
it busy for a minute), and fails on a lying header with a message cut off; a 50 MB STL makes a
134 MB page. So before any of them sees a mesh, :func:`check_mesh`:

1. reads at most :attr:`MeshLimits.file_bytes` of a regular file, opened without blocking (a
   FIFO or a device is refused, never waited on);
2. checks it by format, in Python: a binary STL's header against the file size, an ASCII STL's
   facets; an OBJ's vertex, texture and normal indices and face sizes; a Collada file through
   the hardened XML parser (no DTD, no entities), its arrays, sources and indices; a glTF's
   JSON (or a GLB's chunks), buffers, views, accessors and indices; and counts the triangles
   the loaders will build, instances expanded, against :class:`MeshLimits`;
3. follows every file the mesh names (Collada images, OBJ material libraries and the
   textures they name, glTF buffers and images) with the rule of the URDF's own files: the
   name, lexically normalised, must lie in an allowed folder
   (:class:`tsmc_pin.urdf.MeshFolders`), and the file must be regular and within the same
   bounds. An image or material library that fails is dropped with a warning naming it (the
   mesh is drawn without it); a glTF buffer cannot be dropped, so the mesh is then not drawn;
4. returns the mesh's bytes rewritten so that every file it names is a checked copy (a
   content-addressed name in the same folder), with those copies.

:func:`store` writes a :class:`CheckedMesh` into a private folder of the process, removed at
exit; the viewer hands Pinocchio and meshcat only those copies. Supported formats: STL (binary
and ASCII), OBJ (with .mtl), Collada (.dae), glTF 2 (.gltf, .glb). Others are not drawn.
"""

from __future__ import annotations

import atexit
import base64
import binascii
import contextlib
import hashlib
import json
import logging
import os
import re
import shutil
import stat
import struct
import tempfile
import threading
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote, urlparse

import numpy as np

from .errors import MeshError

if TYPE_CHECKING:
    from .urdf import MeshFolders, MeshStatus

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class MeshLimits:
    """Bounds on the meshes the viewer draws for one description.

    The defaults admit every fixed-base arm of example-robot-data (the largest, Unitree's Z1,
    has 20.2 MiB of visual meshes and 244 392 triangles; its largest file is 4.8 MiB) and keep
    a page below about 170 MB (each mesh is embedded twice, arm and ghost, in base64).

    Attributes:
        file_bytes: Largest mesh file, and largest file a mesh names, in [bytes].
        total_bytes: Largest sum over the distinct files drawn for one description, [bytes].
        file_triangles: Most triangles of one mesh (polygons split, instances expanded).
        total_triangles: Most triangles of one description.
        face_vertices: Most vertices of one face. assimp splits a polygon into triangles in
            time growing with the square of its size; real meshes have at most a few dozen.
        polygon_vertices: Most vertices summed over the faces of more than 4 vertices of one
            mesh (the total of that quadratic work).
        xml_elements: Most XML elements of a Collada file (counted before parsing).
    """

    file_bytes: int = 32 * 2**20
    total_bytes: int = 64 * 2**20
    file_triangles: int = 1_000_000
    total_triangles: int = 2_000_000
    face_vertices: int = 256
    polygon_vertices: int = 1_000_000
    xml_elements: int = 200_000

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"MeshLimits.{name} = {value!r}: expected an integer >= 1")


#: The bounds used when none are given. Assign ``tsmc_pin.mesh_files.LIMITS =
#: MeshLimits(file_bytes=...)`` to lift one for a session.
LIMITS = MeshLimits()

#: Mesh formats checked here, by file suffix (lower case).
FORMATS = {".stl": "stl", ".obj": "obj", ".dae": "dae", ".gltf": "gltf", ".glb": "glb"}

#: What assimp spends splitting polygons, in words, for messages.
_QUADRATIC = "assimp splits a face into triangles in time growing with the square of its size"

SIMPLIFY = (
    "simplify the mesh (decimate it in Blender or MeshLab, or with trimesh), or lift the "
    "bound in Python: tsmc_pin.mesh_files.LIMITS = MeshLimits(...)"
)


@dataclass(frozen=True)
class NamedFile:
    """A file a mesh names (a texture, a material library, a buffer) and what became of it.

    Attributes:
        reference: The name as written in the mesh (a data: URI is shortened).
        kind: ``"image"``, ``"material library"`` or ``"buffer"``.
        path: The file, or None (a data: URI, or not found).
        status: ``"ok"`` (checked and copied), or why it was dropped: ``"missing"``,
            ``"refused"`` (outside the allowed folders, remote, not a regular file),
            ``"broken"`` (not a file of its kind) or ``"too large"``.
        reason: Why, when the status is not ``"ok"``.
    """

    reference: str
    kind: str
    path: Path | None
    status: MeshStatus
    reason: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "reference": self.reference,
            "kind": self.kind,
            "path": None if self.path is None else str(self.path),
            "status": self.status,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class CheckedMesh:
    """A mesh that passed :func:`check_mesh`, rewritten to name only checked copies.

    Attributes:
        path: The mesh file as named (absolute, lexical).
        format: ``"stl"``, ``"obj"``, ``"dae"``, ``"gltf"`` or ``"glb"``.
        data: The bytes to hand the loaders.
        extras: The checked files it names: (file name in the copy's folder, bytes).
        files: Every file it names, checked or dropped.
        triangles: Triangles the loaders build from it (instances expanded).
    """

    path: Path
    format: str
    data: bytes = field(repr=False)
    extras: tuple[tuple[str, bytes], ...] = field(default=(), repr=False)
    files: tuple[NamedFile, ...] = ()
    triangles: int = 0

    @property
    def size(self) -> int:
        """Bytes of the mesh and of every file it names that is kept, in [bytes]."""
        return len(self.data) + sum(len(data) for _, data in self.extras)

    @property
    def dropped(self) -> list[NamedFile]:
        """The files it names that were dropped."""
        return [f for f in self.files if f.status != "ok"]

    @property
    def suffix(self) -> str:
        return "." + self.format


class _Refusal(Exception):
    """A check failed: ``status`` is a :data:`MeshStatus`, ``reason`` says why."""

    def __init__(self, status: MeshStatus, reason: str, hint: str | None = None) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason
        self.hint = hint


def _broken(reason: str) -> _Refusal:
    return _Refusal("broken", reason)


def _too_large(reason: str) -> _Refusal:
    return _Refusal("too large", reason, SIMPLIFY)


# Reading.


_OPEN_FLAGS = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
_OPEN_FLAGS |= getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)


def read_regular_file(path: str | Path, limit: int, what: str = "mesh") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes.

    The file is opened without blocking and checked with ``fstat`` before anything is read,
    so a FIFO, a device or a socket is refused, never waited on, and a file larger than
    ``limit`` is refused without being read.

    Raises:
        MeshError: Status ``"missing"`` (cannot be opened), ``"refused"`` (not a regular
            file) or ``"too large"``.
    """
    try:
        return _read(Path(path), limit, what)
    except _Refusal as err:
        raise MeshError(path, err.reason, err.hint, mesh=path, status=err.status) from None


def _read(path: Path, limit: int, what: str) -> bytes:
    try:
        fd = os.open(path, _OPEN_FLAGS)
    except (OSError, ValueError) as err:
        why = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        raise _Refusal("missing", f"cannot be read: {why}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise _Refusal("refused", "not a regular file (a FIFO, device or folder is not read)")
        if info.st_size > limit:
            raise _too_large(
                f"the file is {_mib(info.st_size)}, more than the limit of {_mib(limit)} "
                f"for {_a(what)}"
            )
        chunks = []
        left = limit + 1  # the file may grow after the fstat
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as err:
        raise _Refusal("missing", f"cannot be read: {err.strerror or err}") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > limit:
        raise _too_large(f"the file grew past the limit of {_mib(limit)} for {_a(what)}")
    return data


def _a(noun: str) -> str:
    return ("an " if noun[:1] in "aeiou" else "a ") + noun


def _mib(size: int) -> str:
    return f"{size / 2**20:.1f} MiB" if size >= 2**20 else f"{size} bytes"


# The entry point.


def check_mesh(
    path: str | Path,
    folders: MeshFolders,
    limits: MeshLimits | None = None,
    package_root: Path | None = None,
) -> CheckedMesh:
    """Read and check a mesh file and every file it names (see the module docstring).

    Args:
        path: The mesh file, as located (absolute, lexical).
        folders: The folders the files it names may lie in.
        limits: Bounds (default :data:`LIMITS`).
        package_root: The package the mesh was found in, also allowed for the files it names.

    Returns:
        The checked mesh, rewritten to name only its checked copies.

    Raises:
        MeshError: With ``path`` and ``mesh`` the mesh file and ``status`` ``"broken"``,
            ``"too large"``, ``"missing"``, ``"refused"`` or ``"unsupported"`` (a format or
            feature that is not checked, so not drawn).
    """
    limits = limits or LIMITS
    mesh = Path(path)
    try:
        kind = FORMATS.get(mesh.suffix.lower())
        if kind is None:
            raise _Refusal(
                "unsupported",
                f"the format {mesh.suffix or '(no suffix)'} is not drawn (supported: "
                + ", ".join(FORMATS)
                + ")",
            )
        data = _read(mesh, limits.file_bytes, "mesh")
        if not data:
            raise _broken("the file is empty")
        context = _Context(mesh, folders, limits, package_root)
        try:
            checked = _CHECKERS[kind](data, context)
        except RecursionError:  # nodes nested (or instancing each other) thousands deep
            raise _broken("its scene is nested too deeply") from None
    except _Refusal as err:
        raise MeshError(mesh, err.reason, err.hint, mesh=mesh, status=err.status) from None
    if checked.triangles > limits.file_triangles:
        raise MeshError(
            mesh,
            f"it has {checked.triangles} triangles, more than the limit of "
            f"{limits.file_triangles} for a mesh",
            SIMPLIFY,
            mesh=mesh,
            status="too large",
        )
    return checked


@dataclass
class _Context:
    """What a format checker needs: the mesh, where its files may be, the bounds."""

    mesh: Path
    folders: MeshFolders
    limits: MeshLimits
    package_root: Path | None
    files: list[NamedFile] = field(default_factory=list)
    extras: dict[str, bytes] = field(default_factory=dict)
    named: dict[tuple[str, str, Path], str | None] = field(default_factory=dict)

    def named_file(
        self,
        reference: str,
        kind: str,
        check: Callable[[bytes, Path], tuple[str, bytes]],
        *,
        base: Path | None = None,
        uri: bool = False,
    ) -> str | None:
        """Check a file the mesh names; return the name of its copy, or None if dropped.

        Args:
            reference: The name as written.
            kind: ``"image"``, ``"material library"`` or ``"buffer"``.
            check: Takes the bytes and the file's folder, returns the suffix and the bytes
                of the copy; raises _Refusal.
            base: Folder a relative name is relative to (default: the mesh's).
            uri: The name is a URI (Collada, glTF): %-escapes and ``file://`` are decoded.
        """
        shown = reference if len(reference) <= 80 else reference[:60] + "..."
        folder = base or self.mesh.parent
        key = (reference, kind, folder)
        if key in self.named:
            return self.named[key]
        self.named[key] = None
        slot = len(self.files)  # listed before the files it names itself
        try:
            path, data = self._fetch(reference.strip(), kind, folder, uri)
            suffix, kept = check(data, folder if path is None else path.parent)
        except _Refusal as err:
            self.files.insert(slot, NamedFile(shown, kind, None, err.status, err.reason))
            return None
        name = hashlib.sha256(kept).hexdigest()[:32] + suffix
        self.extras[name] = kept
        self.files.insert(slot, NamedFile(shown, kind, path, "ok"))
        self.named[key] = name
        return name

    def blank_image(self) -> str:
        """The name of a 1 x 1 white PNG, drawn in place of a dropped image."""
        name = hashlib.sha256(_BLANK_PNG).hexdigest()[:32] + ".png"
        self.extras[name] = _BLANK_PNG
        return name

    def result(self, data: bytes, triangles: int) -> CheckedMesh:
        """The checked mesh of ``data`` (the rewritten bytes) with the files named so far."""
        return CheckedMesh(
            self.mesh,
            FORMATS[self.mesh.suffix.lower()],
            data,
            tuple(self.extras.items()),
            tuple(self.files),
            triangles,
        )

    def _fetch(self, reference: str, kind: str, base: Path, uri: bool) -> tuple[Path | None, bytes]:
        from .urdf import lexical_path

        if not reference:
            raise _Refusal("refused", "an empty file name")
        if reference[:5].lower() == "data:":
            return None, _data_uri(reference, self.limits.file_bytes, kind)
        raw = reference
        if uri:
            parsed = urlparse(reference)
            scheme = parsed.scheme.lower()
            if scheme == "file":
                if parsed.netloc not in ("", "localhost"):
                    raise _Refusal("refused", "on another host")
                raw = unquote(parsed.path)
            elif len(scheme) > 1:
                raise _Refusal(
                    "refused", f"uses the {scheme}:// scheme; tsmc_pin reads only local files"
                )
            else:
                raw = unquote(reference)
        raw = raw.replace("\\", "/")  # names written on Windows
        if "\x00" in raw:
            raise _Refusal("refused", "a NUL byte in the name")
        candidate = lexical_path(base / raw)
        allowed = self.folders.allowed + ((self.package_root,) if self.package_root else ())
        if not any(candidate == root or root in candidate.parents for root in allowed):
            raise _Refusal(
                "refused", "outside the URDF's folder and the package folders (not read)"
            )
        try:
            if not candidate.exists():
                raise _Refusal("missing", f"not found ({candidate} does not exist)")
        except (OSError, ValueError) as err:
            raise _Refusal("missing", f"cannot be looked up: {err}") from None
        return candidate, _read(candidate, self.limits.file_bytes, kind)


def _data_uri(reference: str, limit: int, kind: str) -> bytes:
    header, comma, payload = reference.partition(",")
    if not comma:
        raise _Refusal("broken", "a data: URI without a comma")
    if len(payload) > limit * 4 // 3 + 4:
        raise _too_large(f"a data: URI of more than the limit of {_mib(limit)} for {_a(kind)}")
    if header.lower().endswith(";base64"):
        try:
            return base64.b64decode(payload.strip(), validate=False)
        except (binascii.Error, ValueError) as err:
            raise _Refusal("broken", f"a data: URI that is not base64 ({err})") from None
    return unquote(payload).encode("latin-1", errors="replace")


#: Image types a browser shows, by their first bytes, with the suffix of the copy.
_IMAGE_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", ".png"),
    (b"\xff\xd8\xff", ".jpg"),
    (b"GIF87a", ".gif"),
    (b"GIF89a", ".gif"),
    (b"BM", ".bmp"),
)


def _image_suffix(data: bytes) -> str:
    for magic, suffix in _IMAGE_MAGIC:
        if data.startswith(magic):
            return suffix
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return ".webp"
    if not data:
        raise _broken("the image is empty")
    raise _broken("not a PNG, JPEG, GIF, BMP or WebP image (what a browser shows)")


def _check_image(data: bytes, folder: Path) -> tuple[str, bytes]:
    return _image_suffix(data), data


# STL.

_STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])
_STL_HEADER = b"binary STL checked by tsmc_pin".ljust(80, b" ")


def _check_stl(data: bytes, context: _Context) -> CheckedMesh:
    size = len(data)
    count = int.from_bytes(data[80:84], "little") if size >= 84 else -1
    expected = 84 + 50 * count
    ascii_like = data.lstrip()[:5].lower() == b"solid"
    if count >= 0 and size == expected:
        return _binary_stl(data, count, context)
    if ascii_like:
        try:
            text = data.decode("ascii")
        except UnicodeDecodeError:
            text = None
        if text is not None:
            return _ascii_stl(data, text, context)
    if count < 0:
        raise _broken(
            f"the file has {size} bytes: too short for a binary STL (an 84-byte header) "
            "and not an ASCII STL"
        )
    if count > 0 and size > expected and not ascii_like:
        logger.debug("%s: %d bytes after the last triangle ignored", context.mesh, size - expected)
        return _binary_stl(data[:expected], count, context)
    raise _broken(
        f"the header of this binary STL claims {count} triangles ({expected} bytes), the "
        f"file has {size} bytes (truncated, or not an STL)"
    )


def _binary_stl(data: bytes, count: int, context: _Context) -> CheckedMesh:
    if count == 0:
        raise _broken("the STL has no triangles")
    if count > context.limits.file_triangles:
        raise _too_large(
            f"it has {count} triangles, more than the limit of "
            f"{context.limits.file_triangles} for a mesh"
        )
    records = np.frombuffer(data, dtype=_STL_RECORD, count=count, offset=84)
    if not np.all(np.isfinite(records["vertices"])):
        raise _broken("a vertex coordinate is not finite (nan or inf)")
    # A neutral header: no loader can take a binary file whose header says "solid" for ASCII.
    return CheckedMesh(context.mesh, "stl", _STL_HEADER + data[80:], triangles=count)


_STL_VERTEX = re.compile(r"vertex\s+(\S+)\s+(\S+)\s+(\S+)")
_STL_FACET = re.compile(r"\bfacet\b")


def _ascii_stl(data: bytes, text: str, context: _Context) -> CheckedMesh:
    lower = text.lower()
    facets = len(_STL_FACET.findall(lower))
    if facets == 0:
        raise _broken("the STL has no triangles")
    if facets > context.limits.file_triangles:
        raise _too_large(
            f"it has {facets} triangles, more than the limit of "
            f"{context.limits.file_triangles} for a mesh"
        )
    found = _STL_VERTEX.findall(lower)
    vertices = lower.count("vertex")
    if len(found) != vertices or vertices != 3 * facets:
        raise _broken(
            f"an ASCII STL needs 3 vertices of 3 numbers per facet: {facets} facets, "
            f"{len(found)} such vertices"
        )
    try:
        values = np.array(found, dtype=np.float64)
    except ValueError:
        raise _broken("a vertex coordinate is not a number") from None
    if not np.all(np.isfinite(values)):
        raise _broken("a vertex coordinate is not finite (nan or inf)")
    return CheckedMesh(context.mesh, "stl", data, triangles=facets)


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


def _check_obj(data: bytes, context: _Context) -> CheckedMesh:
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
                    raise _broken(
                        f"vertex {counts[key]} (line {number}) has fewer than 3 coordinates"
                    )
                coords.extend(xyz)
        elif key in (b"f", b"l", b"p"):
            tokens = rest.split()
            if key == b"f" and len(tokens) > limits.face_vertices:
                raise _too_large(
                    f"face {len(sizes) + 1} (line {number}) has {len(tokens)} vertices, more "
                    f"than the limit of {limits.face_vertices} ({_QUADRATIC})"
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
        raise _broken("the OBJ has no vertices")
    try:
        values = np.array(coords).astype(np.float64)
    except ValueError:
        raise _broken("a vertex coordinate is not a number") from None
    if not np.all(np.isfinite(values)):
        raise _broken("a vertex coordinate is not finite (nan or inf)")
    size = np.asarray(sizes, dtype=np.int64)
    is_face = np.asarray(kinds, dtype=bool)
    triangles = int(np.maximum(size[is_face] - 2, 0).sum()) if len(size) else 0
    if triangles == 0:
        raise _broken("the OBJ has no faces")
    if triangles > limits.file_triangles:
        raise _too_large(
            f"it has {triangles} triangles, more than the limit of {limits.file_triangles} "
            "for a mesh"
        )
    polygon = int(size[is_face & (size > 4)].sum())
    if polygon > limits.polygon_vertices:
        raise _too_large(
            f"its faces of more than 4 vertices have {polygon} vertices in all, more than the "
            f"limit of {limits.polygon_vertices} ({_QUADRATIC})"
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
            raise _broken(f"an element on line {lines_of[bad]} has an empty vertex index")
        if not np.any(present):
            continue
        try:
            index = column[present].astype(np.int64)
        except (ValueError, OverflowError):
            raise _broken(f"a {label} index is not an integer") from None
        where = owner[present]
        total = counts[key]
        so_far = now[where, slot]
        valid = ((index >= 1) & (index <= total)) | ((index < 0) & (-index <= so_far))
        if not np.all(valid):
            bad = int(np.flatnonzero(~valid)[0])
            value = int(index[bad])
            line = lines_of[int(where[bad])]
            have = total if value >= 0 else int(so_far[bad])
            raise _broken(
                f"the element on line {line} names {label} {value}, but the file has {have} "
                f"{label}{'' if have == 1 else 's'}"
                + (" (OBJ indices start at 1)" if value == 0 else "")
                + (" before it" if value < 0 else "")
            )


def _check_mtl(data: bytes, folder: Path, context: _Context) -> tuple[str, bytes]:
    """Check a material library: its textures are checked and copied, or their lines dropped."""
    out = []
    for line in _lines(data):
        words = line.decode("utf-8", "surrogateescape").split()
        key = words[0].lower() if words else ""
        if key.startswith("map_") or key in _MTL_TEXTURES:
            options, name = _mtl_texture(words[1:])
            copy = context.named_file(name, "image", _check_image, base=folder) if name else None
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


def _png(width: int, height: int, rgb: tuple[int, int, int]) -> bytes:
    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = zlib.crc32(kind + body) & 0xFFFFFFFF
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", crc)

    row = b"\x00" + bytes(rgb) * width
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(row * height))
        + chunk(b"IEND", b"")
    )


_BLANK_PNG = _png(1, 1, (255, 255, 255))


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
            raise _broken(f"<{_local(element)}> has no {attribute}=")
        return default
    try:
        value = int(text.strip())
    except ValueError:
        raise _broken(f'<{_local(element)} {attribute}="{text[:20]}"> is not an integer') from None
    if value < 0:
        raise _broken(f'<{_local(element)} {attribute}="{value}"> is negative')
    return value


def _integers(texts: list[str], where: str) -> np.ndarray:
    joined = " ".join(t for t in texts if t)
    if not joined.strip():
        return np.zeros(0, dtype=np.int64)
    try:
        return np.array(joined.split(), dtype=np.int64)
    except (ValueError, OverflowError):
        raise _broken(f"{where} holds an index that is not an integer") from None


def _check_dae(data: bytes, context: _Context) -> CheckedMesh:
    from lxml import etree

    limits = context.limits
    if _DECLARATION.search(data[:65536]) or _DECLARATION.search(data):
        raise _broken("the file declares a DOCTYPE or entities, which a Collada file never needs")
    tags = data.count(b"<")
    if tags > limits.xml_elements:
        raise _too_large(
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
        raise _broken(f"not well-formed XML: {message}") from None
    if root is None or _local(root) != "COLLADA":
        raise _broken(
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
            raise _broken(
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
        raise _too_large(
            f"its faces of more than 4 vertices have {polygon} vertices in all, more than the "
            f"limit of {limits.polygon_vertices} ({_QUADRATIC})"
        )
    triangles = _dae_scene_triangles(root, elements, ids, triangles_of)
    if triangles == 0:
        raise _broken("the Collada file draws no triangles (no <scene> instances a geometry)")
    if triangles > limits.file_triangles:
        raise _too_large(
            f"it draws {triangles} triangles (instances counted), more than the limit of "
            f"{limits.file_triangles} for a mesh"
        )
    text = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    return context.result(text, triangles)


def _dae_image(image: Any, context: _Context) -> None:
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
        name = context.named_file(reference, "image", _check_image, uri=True)
        holder.text = name if name is not None else context.blank_image()


def _dae_values(target: Any, ids: dict[str, Any], where: str) -> int:
    """How many values an <input> may index: a <source>'s accessor count, or <vertices>'."""
    kind = _local(target)
    if kind == "vertices":
        for entry in _children(target, "input"):
            if entry.get("semantic") == "POSITION":
                source = ids.get((entry.get("source") or "").lstrip("#"))
                if source is None or _local(source) != "source":
                    raise _broken(f"the <vertices> of {where} name no position <source>")
                return _dae_values(source, ids, where)
        raise _broken(f"the <vertices> of {where} have no POSITION input")
    if kind != "source":
        raise _broken(f"an <input> of {where} names a <{kind}>, not a <source>")
    accessor = next(
        (a for t in _children(target, "technique_common") for a in _children(t, "accessor")), None
    )
    if accessor is None:
        raise _broken(f"the <source> {target.get('id')!r} of {where} has no <accessor>")
    count = _count(accessor, "count")
    stride = max(_count(accessor, "stride", 1), 1)
    offset = _count(accessor, "offset", 0)
    array = ids.get((accessor.get("source") or "").lstrip("#"))
    if array is None:
        arrays = [c for c in target if _local(c).endswith("_array")]
        array = arrays[0] if arrays else None
    if array is None:
        raise _broken(f"the <source> {target.get('id')!r} of {where} has no array")
    declared = _count(array, "count")
    held = len((array.text or "").split())
    if held < declared:
        raise _broken(
            f"<{_local(array)} id={array.get('id')!r}> of {where} declares {declared} values "
            f"and holds {held}"
        )
    if count and offset + (count - 1) * stride + 1 > declared:
        raise _broken(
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
            raise _broken(f"a vertex position of {where} is not a number") from None
        if not np.all(np.isfinite(values)):
            raise _broken(f"a vertex position of {where} is not finite (nan or inf)")


def _dae_primitive(
    primitive: Any, where: str, indexed: Callable[[Any, str], int], limits: MeshLimits
) -> tuple[int, int]:
    """Check one primitive's indices and face sizes; return (triangles, polygon vertices)."""
    kind = _local(primitive)
    label = f"<{kind}> of {where}"
    inputs = _children(primitive, "input")
    if not inputs:
        raise _broken(f"{label} has no <input>")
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
            raise _broken(f"{label} has a <p> whose length is not a multiple of {stride}")
        sizes = np.array([len(a) // stride for a in arrays], dtype=np.int64)
    else:
        indices = _integers(blocks, label)
        if len(indices) % stride:
            raise _broken(f"{label}: {len(indices)} indices, not a multiple of {stride}")
        if kind == "polylist":
            sizes = _integers([c.text or "" for c in _children(primitive, "vcount")], label)
            if np.any(sizes < 0) or int(sizes.sum()) * stride != len(indices):
                raise _broken(
                    f"{label}: the <vcount> add up to {int(sizes.sum())} vertices, the <p> "
                    f"holds {len(indices) // stride}"
                )
        elif kind == "triangles":
            if (len(indices) // stride) % 3:
                raise _broken(f"{label}: {len(indices) // stride} vertices, not whole triangles")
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
            raise _broken(
                f"{label} names index {bad} of {entry.get('source')!r}, which has {count} "
                f"value{'' if count == 1 else 's'}"
            )
    if kind in _POLYGONAL and sizes.size and int(sizes.max()) > limits.face_vertices:
        raise _too_large(
            f"{label} has a face of {int(sizes.max())} vertices, more than the limit of "
            f"{limits.face_vertices} ({_QUADRATIC})"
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
            raise _broken(f"an instance names {url!r}, which does not exist")
        if _local(target) == "controller":  # a skin: its source is the geometry
            skins = [s for s in target if _local(s) in ("skin", "morph")]
            return geometry(skins[0].get("source") or "") if skins else 0
        if _local(target) != "geometry":
            raise _broken(f"an instance names {url!r}, a <{_local(target)}>, not a geometry")
        return triangles_of.get(target.get("id") or target.get("name") or "?", 0)

    def node(element: Any) -> int:
        key = id(element)
        if key in memo:
            return memo[key]
        if key in active:
            raise _broken(f"node {element.get('id')!r} instances itself (a cycle)")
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
                    raise _broken(f"an <instance_node> names {child.get('url')!r}, not a node")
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


# glTF 2.

_GLB_JSON = 0x4E4F534A
_GLB_BIN = 0x004E4942
_COMPONENT_DTYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_COMPONENT_BYTES = {key: np.dtype(value).itemsize for key, value in _COMPONENT_DTYPES.items()}
_INDEX_TYPES = {5121: "<u1", 5123: "<u2", 5125: "<u4"}
_TYPE_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def _check_gltf(data: bytes, context: _Context) -> CheckedMesh:
    document = _gltf_json(data)
    triangles = _check_gltf_document(document, context, None)
    return context.result(json.dumps(document, separators=(",", ":")).encode(), triangles)


def _check_glb(data: bytes, context: _Context) -> CheckedMesh:
    if len(data) < 20 or data[:4] != b"glTF":
        raise _broken("not a GLB file (no glTF header)")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise _Refusal("unsupported", f"glTF version {version} (only version 2 is drawn)")
    if length != len(data):
        raise _broken(f"the GLB header says {length} bytes, the file has {len(data)}")
    chunks: list[tuple[int, bytes]] = []
    offset = 12
    while offset < length:
        if offset + 8 > length:
            raise _broken("a GLB chunk header is cut off")
        size, kind = struct.unpack_from("<II", data, offset)
        if offset + 8 + size > length:
            raise _broken(f"a GLB chunk of {size} bytes runs past the end of the file")
        chunks.append((kind, data[offset + 8 : offset + 8 + size]))
        offset += 8 + size
    if not chunks or chunks[0][0] != _GLB_JSON:
        raise _broken("the first GLB chunk is not JSON")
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
        raise _broken(f"not glTF JSON: {' '.join(str(err).split())[:120]}") from None
    except RecursionError:
        raise _broken("not glTF JSON: nested too deeply") from None
    if not isinstance(document, dict):
        raise _broken("not glTF JSON: the top level is not an object")
    version = str(_field(document, "asset", dict, {}).get("version", ""))
    if not version.startswith("2"):
        raise _Refusal("unsupported", f"glTF version {version or '?'} (only version 2 is drawn)")
    required = _field(document, "extensionsRequired", list, [])
    if required:
        shown = ", ".join(str(x) for x in required[:4])
        raise _Refusal(
            "unsupported", f"it requires glTF extensions ({shown}), which are not checked"
        )
    return document


def _field(owner: dict[str, Any], key: str, kind: type, default: Any = None) -> Any:
    value = owner.get(key, default)
    if value is None and default is None:
        return None
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise _broken(f"glTF {key!r} is not {'an integer' if kind is int else kind.__name__}")
    if kind is int and value < 0:
        raise _broken(f"glTF {key!r} is negative")
    return value


def _item(document: dict[str, Any], array: str, index: Any) -> dict[str, Any]:
    items = _field(document, array, list, [])
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
        raise _broken(f"glTF names {array}[{index}], which does not exist")
    item = items[index]
    if not isinstance(item, dict):
        raise _broken(f"glTF {array}[{index}] is not an object")
    return item


def _check_gltf_document(document: dict[str, Any], context: _Context, binary: bytes | None) -> int:
    """Check buffers, views, accessors, meshes and images; rewrite their URIs; return the
    triangles the scene draws."""
    buffers: list[bytes] = []
    for index, buffer in enumerate(_field(document, "buffers", list, [])):
        if not isinstance(buffer, dict):
            raise _broken(f"glTF buffers[{index}] is not an object")
        length = _field(buffer, "byteLength", int, 0)
        uri = buffer.get("uri")
        if uri is None:
            if binary is None or index != 0:
                raise _broken(f"glTF buffers[{index}] has no uri and no GLB binary chunk")
            data = binary
        else:
            if not isinstance(uri, str):
                raise _broken(f"glTF buffers[{index}].uri is not a string")
            kept: list[bytes] = []

            def keep(content: bytes, folder: Path, kept: list[bytes] = kept) -> tuple[str, bytes]:
                kept.append(content)
                return ".bin", content

            name = context.named_file(uri, "buffer", keep, uri=True)
            if name is None:
                failed = context.files[-1]
                raise _Refusal(failed.status, f"its buffer {failed.reference!r}: {failed.reason}")
            buffer["uri"] = name
            data = kept[0]
        if len(data) < length:
            raise _broken(f"glTF buffers[{index}] holds {len(data)} bytes, it declares {length}")
        buffers.append(data)
    views = []
    for index, view in enumerate(_field(document, "bufferViews", list, [])):
        if not isinstance(view, dict):
            raise _broken(f"glTF bufferViews[{index}] is not an object")
        source = _field(view, "buffer", int)
        if source is None or source >= len(buffers):
            raise _broken(f"glTF bufferViews[{index}] names buffer {source}, which does not exist")
        start = _field(view, "byteOffset", int, 0)
        length = _field(view, "byteLength", int, 0)
        stride = _field(view, "byteStride", int, 0)
        if start + length > len(buffers[source]):
            raise _broken(f"glTF bufferViews[{index}] runs past the end of its buffer")
        views.append((buffers[source], start, length, stride))
    _field(document, "accessors", list, [])

    def accessor(index: Any, kinds: tuple[str, ...]) -> tuple[dict[str, Any], np.ndarray | None]:
        entry = _item(document, "accessors", index)
        if "sparse" in entry:
            raise _Refusal("unsupported", "it uses sparse glTF accessors, which are not checked")
        component = _field(entry, "componentType", int)
        kind = entry.get("type")
        if component not in _COMPONENT_BYTES or kind not in _TYPE_SIZES:
            raise _broken(f"glTF accessors[{index}] has an unknown type")
        if kind not in kinds:
            raise _broken(f"glTF accessors[{index}] is {kind}, expected {' or '.join(kinds)}")
        count = _field(entry, "count", int, 0)
        size = _COMPONENT_BYTES[component] * _TYPE_SIZES[kind]
        view_index = entry.get("bufferView")
        if view_index is None:
            return entry, None  # all zeros
        if isinstance(view_index, bool) or not isinstance(view_index, int):
            raise _broken(f"glTF accessors[{index}].bufferView is not an integer")
        if not 0 <= view_index < len(views):
            raise _broken(
                f"glTF accessors[{index}] names bufferViews[{view_index}], which does not exist"
            )
        data, start, length, stride = views[view_index]
        stride = stride or size
        offset = _field(entry, "byteOffset", int, 0)
        if count and offset + (count - 1) * stride + size > length:
            raise _broken(f"glTF accessors[{index}] reads past the end of its buffer view")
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
            raise _broken(f"glTF meshes[{index}] is not an object")
        total = 0
        for primitive in _field(mesh, "primitives", list, []):
            if not isinstance(primitive, dict):
                raise _broken(f"a primitive of glTF meshes[{index}] is not an object")
            attributes = _field(primitive, "attributes", dict, {})
            if "POSITION" not in attributes:
                raise _broken(f"a primitive of glTF meshes[{index}] has no POSITION")
            entry, positions = accessor(attributes["POSITION"], ("VEC3",))
            if positions is not None and entry.get("componentType") == 5126:
                if not np.all(np.isfinite(positions)):
                    raise _broken(f"a vertex position of glTF meshes[{index}] is not finite")
            vertices = _field(entry, "count", int, 0)
            count = vertices
            if primitive.get("indices") is not None:
                entry, values = accessor(primitive["indices"], ("SCALAR",))
                if entry.get("componentType") not in _INDEX_TYPES:
                    raise _broken(f"the indices of glTF meshes[{index}] are not unsigned integers")
                count = _field(entry, "count", int, 0)
                if values is not None and values.size and int(values.max()) >= vertices:
                    raise _broken(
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
            name = context.named_file(image["uri"], "image", _check_image, uri=True)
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
            raise _broken(f"glTF nodes[{index}] is its own descendant (a cycle)")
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
        children = {c for n in nodes if isinstance(n, dict) for c in n.get("children") or []}
        roots = [i for i in range(len(nodes)) if i not in children]
    triangles = sum(node(r) for r in roots)
    if triangles == 0:
        raise _broken("the glTF scene draws no triangles")
    return triangles


_CHECKERS: dict[str, Callable[[bytes, _Context], CheckedMesh]] = {
    "stl": _check_stl,
    "obj": _check_obj,
    "dae": _check_dae,
    "gltf": _check_gltf,
    "glb": _check_glb,
}


# The private folder of checked copies.

_STORE: Path | None = None
_STORE_LOCK = threading.Lock()


def store_dir() -> Path:
    """The folder of checked copies of this process (created on first use, removed at exit)."""
    global _STORE
    with _STORE_LOCK:
        if _STORE is None or not _STORE.is_dir():
            _STORE = Path(tempfile.mkdtemp(prefix="tsmc-pin-meshes-"))
            atexit.register(shutil.rmtree, _STORE, ignore_errors=True)
        return _STORE


def store(mesh: CheckedMesh) -> Path:
    """Write ``mesh`` and the files it names into :func:`store_dir`; return the mesh's copy.

    Names are content hashes, so equal files are written once and a copy never changes.
    """
    folder = store_dir()
    for name, data in mesh.extras:
        _write_once(folder / name, data)
    path = folder / (hashlib.sha256(mesh.data).hexdigest()[:32] + mesh.suffix)
    _write_once(path, mesh.data)
    return path


def _write_once(path: Path, data: bytes) -> None:
    if path.is_file() and path.stat().st_size == len(data):
        return
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=".part-")
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(data)
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
