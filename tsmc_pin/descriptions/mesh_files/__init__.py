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
   (:class:`tsmc_pin.descriptions.folders.MeshFolders`), and the file must be regular and
   within the same bounds. An image or material library that fails is dropped with a warning
   naming it (the mesh is drawn without it); a glTF buffer cannot be dropped, so the mesh is
   then not drawn;
4. returns the mesh's bytes rewritten so that every file it names is a checked copy (a
   content-addressed name in the same folder), with those copies.

:func:`store` writes a :class:`CheckedMesh` into a private folder of the process, removed at
exit; the viewer hands Pinocchio and meshcat only those copies. Supported formats, one module
each, registered in ``_CHECKERS`` by the suffixes of :data:`FORMATS`: :mod:`.stl` (binary and
ASCII), :mod:`.obj` (with .mtl), :mod:`.collada` (.dae), :mod:`.gltf` (.gltf, .glb). What they
share (bounds, results, safe reading, the files a mesh names) is in ``_base``. Other formats
are not drawn.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import logging
import os
import shutil
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from ...errors import MeshError
from . import collada, gltf, obj, stl
from ._base import (
    FORMATS,
    SIMPLIFY,
    CheckedMesh,
    Context,
    MeshLimits,
    NamedFile,
    Refusal,
    broken,
    read,
    read_regular_file,
)

if TYPE_CHECKING:
    from ..folders import MeshFolders

logger = logging.getLogger(__name__)

__all__ = [
    "FORMATS",
    "LIMITS",
    "SIMPLIFY",
    "CheckedMesh",
    "MeshLimits",
    "NamedFile",
    "check_mesh",
    "read_regular_file",
    "store",
    "store_dir",
]


#: The bounds used when none are given. Assign ``tsmc_pin.descriptions.mesh_files.LIMITS =
#: MeshLimits(file_bytes=...)`` to lift one for a session.
LIMITS = MeshLimits()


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
            raise Refusal(
                "unsupported",
                f"the format {mesh.suffix or '(no suffix)'} is not drawn (supported: "
                + ", ".join(FORMATS)
                + ")",
            )
        data = read(mesh, limits.file_bytes, "mesh")
        if not data:
            raise broken("the file is empty")
        context = Context(mesh, folders, limits, package_root)
        try:
            checked = _CHECKERS[kind](data, context)
        except RecursionError:  # nodes nested (or instancing each other) thousands deep
            raise broken("its scene is nested too deeply") from None
        except (TypeError, KeyError, IndexError, AttributeError, ValueError) as err:
            # A structure the checks did not foresee: refused all the same, never passed on.
            logger.debug("checking %s", mesh, exc_info=True)
            raise broken(f"not a {kind} file the checks can read ({type(err).__name__})") from None
    except Refusal as err:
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


_CHECKERS: dict[str, Callable[[bytes, Context], CheckedMesh]] = {
    "stl": stl.check,
    "obj": obj.check,
    "dae": collada.check,
    "gltf": gltf.check_gltf,
    "glb": gltf.check_glb,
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
