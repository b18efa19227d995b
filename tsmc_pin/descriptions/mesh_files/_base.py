"""What every format checker of :mod:`tsmc_pin.descriptions.mesh_files` shares: the bounds,
the results, reading a file safely, and the files a mesh names (checked with the URDF's
containment rule)."""

from __future__ import annotations

import base64
import binascii
import hashlib
import os
import stat
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote, urlparse

from ...errors import MeshError
from ..folders import lexical_path

if TYPE_CHECKING:
    from ..folders import MeshFolders, MeshStatus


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
        files: Most distinct visual mesh files of one description.
    """

    file_bytes: int = 32 * 2**20
    total_bytes: int = 64 * 2**20
    file_triangles: int = 1_000_000
    total_triangles: int = 2_000_000
    face_vertices: int = 256
    polygon_vertices: int = 1_000_000
    xml_elements: int = 200_000
    files: int = 1000

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"MeshLimits.{name} = {value!r}: expected an integer >= 1")


#: Mesh formats checked here, by file suffix (lower case).
FORMATS = {".stl": "stl", ".obj": "obj", ".dae": "dae", ".gltf": "gltf", ".glb": "glb"}

#: What assimp spends splitting polygons, in words, for messages.
QUADRATIC = "assimp splits a face into triangles in time growing with the square of its size"

SIMPLIFY = (
    "simplify the mesh (decimate it in Blender or MeshLab, or with trimesh), or lift the "
    "bound in Python: tsmc_pin.descriptions.mesh_files.LIMITS = MeshLimits(...)"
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


class Refusal(Exception):
    """A check failed: ``status`` is a :data:`MeshStatus`, ``reason`` says why."""

    def __init__(self, status: MeshStatus, reason: str, hint: str | None = None) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason
        self.hint = hint


def broken(reason: str) -> Refusal:
    return Refusal("broken", reason)


def too_large(reason: str) -> Refusal:
    return Refusal("too large", reason, SIMPLIFY)


# Reading.


OPEN_FLAGS = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
OPEN_FLAGS |= getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)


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
        return read(Path(path), limit, what)
    except Refusal as err:
        raise MeshError(path, err.reason, err.hint, mesh=path, status=err.status) from None


def read(path: Path, limit: int, what: str) -> bytes:
    try:
        fd = os.open(path, OPEN_FLAGS)
    except (OSError, ValueError) as err:
        why = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        raise Refusal("missing", f"cannot be read: {why}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise Refusal("refused", "not a regular file (a FIFO, device or folder is not read)")
        if info.st_size > limit:
            raise too_large(
                f"the file is {mib(info.st_size)}, more than the limit of {mib(limit)} "
                f"for {article(what)}"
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
        raise Refusal("missing", f"cannot be read: {err.strerror or err}") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > limit:
        raise too_large(f"the file grew past the limit of {mib(limit)} for {article(what)}")
    return data


def article(noun: str) -> str:
    return ("an " if noun[:1] in "aeiou" else "a ") + noun


def mib(size: int) -> str:
    return f"{size / 2**20:.1f} MiB" if size >= 2**20 else f"{size} bytes"


@dataclass
class Context:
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
                of the copy; raises Refusal.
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
        except Refusal as err:
            self.files.insert(slot, NamedFile(shown, kind, None, err.status, err.reason))
            return None
        name = hashlib.sha256(kept).hexdigest()[:32] + suffix
        self.extras[name] = kept
        self.files.insert(slot, NamedFile(shown, kind, path, "ok"))
        self.named[key] = name
        return name

    def blank_image(self) -> str:
        """The name of a 1 x 1 white PNG, drawn in place of a dropped image."""
        name = hashlib.sha256(BLANK_PNG).hexdigest()[:32] + ".png"
        self.extras[name] = BLANK_PNG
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
        if not reference:
            raise Refusal("refused", "an empty file name")
        if reference[:5].lower() == "data:":
            return None, data_uri(reference, self.limits.file_bytes, kind)
        raw = reference
        if uri:
            parsed = urlparse(reference)
            scheme = parsed.scheme.lower()
            if scheme == "file":
                if parsed.netloc not in ("", "localhost"):
                    raise Refusal("refused", "on another host")
                raw = unquote(parsed.path)
            elif len(scheme) > 1:
                raise Refusal(
                    "refused", f"uses the {scheme}:// scheme; tsmc_pin reads only local files"
                )
            else:
                raw = unquote(reference)
        raw = raw.replace("\\", "/")  # names written on Windows
        if "\x00" in raw:
            raise Refusal("refused", "a NUL byte in the name")
        candidate = lexical_path(base / raw)
        extra = (self.package_root,) if self.package_root else ()
        if not self.folders.contains(candidate, extra):
            linked = (
                "through a symbolic link "
                if self.folders.contains_lexically(candidate, extra)
                else ""
            )
            raise Refusal(
                "refused", f"outside the URDF's folder and the package folders {linked}(not read)"
            )
        try:
            if not candidate.exists():
                raise Refusal("missing", f"not found ({candidate} does not exist)")
        except (OSError, ValueError) as err:
            raise Refusal("missing", f"cannot be looked up: {err}") from None
        return candidate, read(candidate, self.limits.file_bytes, kind)


def data_uri(reference: str, limit: int, kind: str) -> bytes:
    header, comma, payload = reference.partition(",")
    if not comma:
        raise Refusal("broken", "a data: URI without a comma")
    if len(payload) > limit * 4 // 3 + 4:
        raise too_large(f"a data: URI of more than the limit of {mib(limit)} for {article(kind)}")
    if header.lower().endswith(";base64"):
        try:
            return base64.b64decode(payload.strip(), validate=False)
        except (binascii.Error, ValueError) as err:
            raise Refusal("broken", f"a data: URI that is not base64 ({err})") from None
    return unquote(payload).encode("latin-1", errors="replace")


#: Image types a browser shows, by their first bytes, with the suffix of the copy.
_IMAGE_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", ".png"),
    (b"\xff\xd8\xff", ".jpg"),
    (b"GIF87a", ".gif"),
    (b"GIF89a", ".gif"),
    (b"BM", ".bmp"),
)


def image_suffix(data: bytes) -> str:
    for magic, suffix in _IMAGE_MAGIC:
        if data.startswith(magic):
            return suffix
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return ".webp"
    if not data:
        raise broken("the image is empty")
    raise broken("not a PNG, JPEG, GIF, BMP or WebP image (what a browser shows)")


def check_image(data: bytes, folder: Path) -> tuple[str, bytes]:
    return image_suffix(data), data


def png(width: int, height: int, rgb: tuple[int, int, int]) -> bytes:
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


BLANK_PNG = png(1, 1, (255, 255, 255))
