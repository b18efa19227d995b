"""The files a URDF names: where they are, what is wrong with them, and what the viewer draws.

A description names mesh files (``<mesh filename>`` in visuals and collisions) and texture
files (``<texture filename>`` of materials), and the meshes name more files (images, material
libraries, buffers). None of them is needed for the dynamics, which come from the inertials:

* :func:`check_meshes` (every model load) only locates them and warns about
  those that are missing or outside the allowed folders;
* :func:`mesh_references` *reports* every one (``tsmc-pin inspect``), and with
  ``contents=True`` also checks each visual mesh and the files it names
  (:func:`tsmc_pin.descriptions.mesh_files.check_mesh`);
* :func:`visual_files` is what the viewer draws: each visual mesh checked and rewritten to
  name only checked copies; a missing one (or one outside the allowed folders, or of a
  format that is not checked) is replaced by a placeholder with a warning; a broken one,
  or meshes beyond the bounds of :class:`tsmc_pin.descriptions.mesh_files.MeshLimits`, are refused
  (:class:`~tsmc_pin.errors.MeshError`).

The rules of where a file may be are :func:`~tsmc_pin.descriptions.folders.locate_mesh`'s: ``package://NAME/...``
in the folders the user names (``--package-dir``), the ROS package paths of the environment
(``ROS_PACKAGE_PATH``, ``AMENT_PREFIX_PATH``/share) and the description's own tree (a folder
``NAME`` next to it, or an ancestor ``NAME`` holding a ``package.xml``); relative, absolute
and ``file://`` names inside the description's folder, its enclosing package or those
folders; containment decided on the lexically normalised path, symbolic links followed only
when reading; remote URIs refused.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import logging
import threading
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, cast

from ..errors import MeshError

if TYPE_CHECKING:
    from lxml import etree

    from .folders import MeshStatus
    from .mesh_files import CheckedMesh, MeshLimits, NamedFile


from . import mesh_files
from .folders import Located, MeshFolders, locate_mesh
from .reading import read_urdf
from .xml import canonical_text

logger = logging.getLogger(__name__)

#: What a file named by a URDF is for, by the element that names it.
FileUse = Literal["visual", "collision", "texture", "other"]


def file_elements(root: etree._Element) -> Iterator[tuple[etree._Element, str | None, FileUse]]:
    """Every ``<mesh>`` and ``<texture>`` of the URDF, with its link (None outside a link)
    and its use: ``"visual"`` or ``"collision"`` mesh, ``"texture"`` (of a material), or
    ``"other"`` (a mesh outside a link's visual or collision, e.g. in a ``<gazebo>`` block)."""
    for element in root.iter("mesh", "texture"):
        link = next(element.iterancestors("link"), None)
        name = None if link is None else str(link.get("name"))
        use: FileUse = "other"
        if element.tag == "texture":
            use = "texture"
        else:
            block = next(element.iterancestors("visual", "collision"), None)
            if block is not None and link is not None:
                use = "visual" if block.tag == "visual" else "collision"
        yield element, name, use


def describe_owner(link: str | None) -> str:
    """``link 'NAME'`` or ``a <robot> child``, for messages."""
    return f"link {link!r}" if link is not None else "a <robot> child"


#: What a file that cannot be used means, by use (appended to the warning).
CONSEQUENCE = {
    "visual": "the dynamics do not need it; the viewer draws a placeholder box instead",
    "collision": "the dynamics do not need it and the viewer does not draw collision meshes",
    "texture": "the dynamics do not need it and the viewer does not use URDF textures",
    "other": "tsmc_pin does not use it",
}


def check_meshes(
    path: str | Path, root: etree._Element, package_dirs: Sequence[str | Path] | None = None
) -> dict[str, Path]:
    """Resolve every ``<mesh filename>`` and ``<texture filename>`` with :func:`locate_mesh`.

    Visual files never block the dynamics: one that is missing, remote or outside the
    allowed folders is not looked at, and a warning naming it is logged (once per process),
    saying what it means. Nothing is opened.

    Returns:
        The resolved file of each distinct filename that was found.
    """
    urdf_path = Path(path)
    folders = MeshFolders.of(urdf_path.parent, package_dirs)
    resolved: dict[str, Path] = {}
    seen: set[str] = set()
    problems: list[str] = []
    for element, link, use in file_elements(root):
        uri = element.get("filename") or ""
        if uri in seen or (use == "texture" and not uri.strip()):
            continue  # an empty texture filename means no texture (iCub writes them)
        seen.add(uri)
        located = locate_mesh(uri, folders, "texture" if use == "texture" else "mesh")
        if located.path is not None:
            resolved[uri] = located.path
        else:
            problems.append(unusable_file(link, located, use))
    warn_many(urdf_path, problems, "mesh or texture files cannot be used")
    return resolved


def unusable_file(link: str | None, located: Located, use: FileUse) -> str:
    """The warning about a file that cannot be used: where, why, what it means, the hint."""
    hint = f" (hint: {located.hint})" if located.hint else ""
    return f"{describe_owner(link)}: {located.reason}; {CONSEQUENCE[use]}{hint}"


#: How many problems of one kind are warned about one by one; the rest are counted.
WARN_EACH = 3


def warn_many(path: str | Path, messages: Sequence[str], summary: str) -> None:
    """Warn about the first :data:`WARN_EACH` ``messages`` one by one (:func:`warn_once`) and
    about the others in one line, which says how to list them all."""
    for message in messages[:WARN_EACH]:
        warn_once(path, message)
    if len(messages) > WARN_EACH:
        warn_once(
            path,
            f"and {len(messages) - WARN_EACH} more {summary} "
            f"(tsmc-pin inspect --urdf {path} lists them all)",
        )


_WARNED: set[tuple[str, str]] = set()
_WARNED_LOCK = threading.Lock()


_QUIET: contextvars.ContextVar[bool] = contextvars.ContextVar("quiet_meshes", default=False)


@contextlib.contextmanager
def quiet_mesh_warnings() -> Iterator[None]:
    """Within the block, :func:`warn_once` says nothing (a caller that reports the same
    problems itself, like ``inspect``, uses it)."""
    token = _QUIET.set(True)
    try:
        yield
    finally:
        _QUIET.reset(token)


def warn_once(path: str | Path, message: str) -> None:
    """Log ``path: message`` as a warning, the first time in this process only."""
    if _QUIET.get():
        return
    key = (str(path), message)
    with _WARNED_LOCK:
        if key in _WARNED:
            return
        if len(_WARNED) > 10_000:  # a long session: forget, rather than grow without bound
            _WARNED.clear()
        _WARNED.add(key)
    logger.warning("%s: %s", path, message)


@dataclass(frozen=True)
class MeshReference:
    """One ``<mesh filename>`` or ``<texture filename>`` of a URDF and what it leads to.

    Attributes:
        link: The link that uses it ("" outside a link).
        element: ``"visual"`` or ``"collision"`` (a mesh), ``"texture"`` (a material's
            texture) or ``"other"`` (a mesh outside a link's visual or collision).
        uri: The ``filename`` as written.
        path: The file it resolves to, or None.
        status: ``"ok"``; ``"missing"`` (no such file where it may be); ``"refused"``
            (remote, malformed, or outside the allowed folders: never read); and, when the
            contents were checked, ``"broken"``, ``"too large"`` or ``"unsupported"`` (a
            format the viewer does not draw).
        reason: Why, when the status is not ``"ok"``.
        hint: How to fix it, when known.
        files: The files the mesh names and what became of each (contents checked only).
        triangles: Triangles of the mesh (contents checked only), or None.
    """

    link: str
    element: str
    uri: str
    path: Path | None
    status: MeshStatus
    reason: str | None = None
    hint: str | None = None
    files: tuple[NamedFile, ...] = ()
    triangles: int | None = None

    @property
    def ok(self) -> bool:
        """True when the file was found inside the allowed folders (and, if checked, passed)."""
        return self.status == "ok"

    @property
    def dropped(self) -> list[NamedFile]:
        """Files the mesh names that are dropped (missing, outside, broken, too large)."""
        return [f for f in self.files if f.status != "ok"]

    def to_dict(self) -> dict[str, Any]:
        return {
            "link": self.link,
            "element": self.element,
            "uri": self.uri,
            "path": None if self.path is None else str(self.path),
            "status": self.status,
            "reason": self.reason,
            "hint": self.hint,
            "files": [f.to_dict() for f in self.files],
            "triangles": self.triangles,
        }


def mesh_references(
    urdf: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    *,
    contents: bool = False,
    xacro_args: Mapping[str, str] | None = None,
) -> list[MeshReference]:
    """Every mesh and texture file of the URDF, resolved (one entry per element, file order).

    Args:
        urdf: The URDF (or xacro) file.
        package_dirs: Folders that contain packages (or are packages).
        contents: Also read and check each visual mesh and the files it names, as the
            viewer would (collision meshes and URDF textures are never read).
        xacro_args: Values of a xacro file's ``<xacro:arg>``.

    Raises:
        UrdfError: If the URDF itself cannot be read or parsed (problems of its files are
            reported, not raised).
    """
    path, root = read_urdf(urdf, package_dirs, xacro_args)
    return references_in_tree(path, root, package_dirs, contents=contents)


def references_in_tree(
    path: Path,
    root: Any,
    package_dirs: Sequence[str | Path] | None = None,
    *,
    contents: bool = False,
    limits: MeshLimits | None = None,
) -> list[MeshReference]:
    """:func:`mesh_references` on an already parsed ``<robot>`` element of the file ``path``."""
    limits = limits or mesh_files.LIMITS
    folders = MeshFolders.of(Path(path).parent, package_dirs)
    found: list[MeshReference] = []
    cache: dict[tuple[str, bool], MeshReference] = {}
    read: dict[Path, int] = {}  # bytes of each mesh read, to stop at the viewer's bounds
    for element, link, use in file_elements(root):
        uri = element.get("filename") or ""
        if use == "texture" and not uri.strip():
            continue  # an empty texture filename means no texture (iCub writes them)
        check = contents and use == "visual"
        key = (uri, check)
        if key not in cache:
            located = locate_mesh(uri, folders, "texture" if use == "texture" else "mesh")
            ref = MeshReference(
                link or "", use, uri, located.path, located.status, located.reason, located.hint
            )
            total = sum(read.values())
            if (
                check
                and located.path is not None
                and located.path not in read
                and (len(read) >= limits.files or total > limits.total_bytes)
            ):
                reason = (
                    f"mesh {uri!r} not read: the visual meshes before it already pass the "
                    f"viewer's bounds for one description ({len(read)} files, "
                    f"{total / 2**20:.1f} MiB)"
                )
                ref = _replace(ref, status="too large", reason=reason)
            elif check and located.path is not None:
                try:
                    mesh = mesh_files.check_mesh(located.path, folders, limits, located.root)
                except MeshError as err:
                    reason = f"mesh {uri!r}: {err.reason}"
                    ref = _replace(ref, status=err.status, reason=reason, hint=err.hint)
                else:
                    ref = _replace(ref, files=mesh.files, triangles=mesh.triangles)
                    read[located.path] = mesh.size
            cache[key] = ref
        first = cache[key]
        found.append(_replace(first, link=link or "", element=use))
    return found


def _replace(ref: MeshReference, **changes: Any) -> MeshReference:
    return dataclasses.replace(ref, **changes)


def missing_meshes(
    urdf: str | Path, package_dirs: Sequence[str | Path] | None = None
) -> list[MeshReference]:
    """The files of the URDF that are missing or refused (empty when all are found)."""
    return [ref for ref in mesh_references(urdf, package_dirs) if not ref.ok]


def package_search_dirs(
    urdf: str | Path, package_dirs: Sequence[str | Path] | None = None
) -> list[Path]:
    """The folders ``package://NAME`` is looked for in as ``DIR/NAME``: the given folders,
    then the ROS package folders of the environment. Only existing folders.

    The description's own tree (an ancestor named ``NAME`` with a ``package.xml``) is not a
    folder of this kind, and Pinocchio's own lookup (``buildGeomFromUrdf(...,
    package_dirs)``) does not keep ``package://NAME/../..`` inside the package: never hand
    it an unchecked URDF. The viewer gives Pinocchio only absolute names of checked copies
    (:func:`visual_files`), so no lookup of Pinocchio's is used.
    """
    folders = MeshFolders.of(Path(urdf).expanduser().parent, package_dirs)
    return [d for d in (*folders.package_dirs, *folders.ros_dirs) if d.is_dir()]


# What the viewer draws.


@dataclass(frozen=True)
class VisualFiles:
    """The visual meshes of a URDF as the viewer draws them.

    Attributes:
        meshes: The checked mesh of each drawable ``filename``.
        placeholders: Why each other visual ``filename`` is drawn as a placeholder.
        size: Bytes of every distinct checked file, in [bytes].
        triangles: Triangles of every distinct checked mesh.
        owners: Where each drawable ``filename`` is first used (``link 'NAME'``).
    """

    meshes: dict[str, CheckedMesh] = field(default_factory=dict)
    placeholders: dict[str, MeshReference] = field(default_factory=dict)
    size: int = 0
    triangles: int = 0
    owners: dict[str, str] = field(default_factory=dict)


def visual_files(
    path: str | Path,
    root: Any,
    package_dirs: Sequence[str | Path] | None = None,
    limits: MeshLimits | None = None,
) -> VisualFiles:
    """Check every visual mesh of the URDF ``path`` (parsed as ``root``) for the viewer.

    A mesh that is missing, outside the allowed folders or of a format that is not checked
    is logged as a warning and listed in :attr:`VisualFiles.placeholders`; a file a mesh
    names that fails is dropped with a warning naming it.

    Raises:
        MeshError: Naming the link and the mesh, if a mesh is broken or beyond a bound of
            ``limits`` (default :data:`tsmc_pin.descriptions.mesh_files.LIMITS`), or if the meshes
            together exceed the bounds for one description.
    """
    limits = limits or mesh_files.LIMITS
    urdf_path = Path(path)
    folders = MeshFolders.of(urdf_path.parent, package_dirs)
    meshes: dict[str, CheckedMesh] = {}
    placeholders: dict[str, MeshReference] = {}
    owners: dict[str, str] = {}
    by_path: dict[Path, tuple[str, CheckedMesh]] = {}
    not_drawn: list[str] = []
    dropped_files: list[str] = []
    for element, link, use in file_elements(root):
        uri = element.get("filename") or ""
        if use != "visual" or uri in meshes or uri in placeholders:
            continue
        owner = describe_owner(link)
        located = locate_mesh(uri, folders)
        if located.path is None:
            not_drawn.append(unusable_file(link, located, "visual"))
            placeholders[uri] = MeshReference(
                link or "", use, uri, None, located.status, located.reason, located.hint
            )
            continue
        try:
            mesh = mesh_files.check_mesh(located.path, folders, limits, located.root)
        except MeshError as err:
            reason = f"{owner}: mesh {_short(uri)!r}: {err.reason}"
            if err.status in ("broken", "too large"):
                raise MeshError(urdf_path, reason, err.hint, err.mesh, err.status) from None
            not_drawn.append(f"{reason}; it is drawn as a placeholder box")
            placeholders[uri] = MeshReference(
                link or "",
                use,
                uri,
                located.path,
                cast("MeshStatus", err.status),
                err.reason,
                err.hint,
            )
            continue
        for dropped in mesh.dropped:
            dropped_files.append(
                f"{owner}: mesh {_short(uri)!r}: {dropped.kind} {dropped.reference!r} "
                f"dropped: {dropped.reason}; the mesh is drawn without it"
            )
        meshes[uri] = mesh
        owners[uri] = owner
        if located.path not in by_path:  # refused as soon as the sum passes a bound
            by_path[located.path] = (owner, mesh)
            _check_totals(urdf_path, by_path, limits)
    warn_many(urdf_path, not_drawn, "visual meshes are drawn as placeholder boxes")
    warn_many(urdf_path, dropped_files, "files named by meshes are dropped")
    size = sum(mesh.size for _, mesh in by_path.values())
    triangles = sum(mesh.triangles for _, mesh in by_path.values())
    return VisualFiles(meshes, placeholders, size, triangles, owners)


def _check_totals(
    urdf_path: Path, by_path: dict[Path, tuple[str, CheckedMesh]], limits: MeshLimits
) -> None:
    if len(by_path) > limits.files:
        raise MeshError(
            urdf_path,
            f"the URDF names more than {limits.files} visual mesh files, the limit for one "
            "description",
            mesh_files.SIMPLIFY,
            status="too large",
        )
    size = sum(mesh.size for _, mesh in by_path.values())
    triangles = sum(mesh.triangles for _, mesh in by_path.values())
    owner, largest = max(by_path.values(), key=lambda item: item[1].size)
    if size > limits.total_bytes:
        raise MeshError(
            urdf_path,
            f"the visual meshes add up to {size / 2**20:.1f} MiB (and more may follow), more "
            f"than the limit of {limits.total_bytes / 2**20:.0f} MiB for one description "
            f"(the largest, of {owner}: {largest.path.name}, {largest.size / 2**20:.1f} MiB)",
            mesh_files.SIMPLIFY,
            largest.path,
            "too large",
        )
    if triangles > limits.total_triangles:
        raise MeshError(
            urdf_path,
            f"the visual meshes have {triangles} triangles (and more may follow), more than "
            f"the limit of {limits.total_triangles} for one description",
            mesh_files.SIMPLIFY,
            status="too large",
        )


#: Edge of the box drawn in place of a visual mesh that cannot be drawn, in [m], and its colour.
PLACEHOLDER_SIZE = 0.05
PLACEHOLDER_RGBA = "1 0 1 0.5"


def viewer_urdf(root: Any, visuals: VisualFiles) -> str:
    """The URDF text to hand Pinocchio for the viewer: every visual mesh an absolute name of
    its checked copy (written with :func:`~tsmc_pin.descriptions.mesh_files.store`), every other
    visual mesh
    a translucent magenta box of :data:`PLACEHOLDER_SIZE`, and no other file name at all
    (collisions, textures and meshes outside visuals are removed), so that neither Pinocchio
    nor meshcat looks anything up."""
    import copy

    from lxml import etree

    tree = copy.deepcopy(root)
    for collision in list(tree.iter("collision")):
        collision.getparent().remove(collision)
    stored: dict[str, str] = {}
    for index, (element, _, use) in enumerate(list(file_elements(tree))):
        uri = element.get("filename") or ""
        if use == "visual" and uri in visuals.meshes:
            if uri not in stored:
                stored[uri] = str(mesh_files.store(visuals.meshes[uri]))
            element.set("filename", stored[uri])
            continue
        parent = element.getparent()
        if use != "visual":
            parent.remove(element)
            continue
        box = etree.Element("box", size=" ".join([f"{PLACEHOLDER_SIZE:g}"] * 3))
        parent.replace(element, box)
        visual = next(box.iterancestors("visual"))
        for material in visual.findall("material"):
            visual.remove(material)
        material = etree.SubElement(visual, "material", name=f"tsmc_pin_placeholder_{index}")
        etree.SubElement(material, "color", rgba=PLACEHOLDER_RGBA)
    return canonical_text(tree)


def _short(uri: str) -> str:
    return uri if len(uri) <= 120 else uri[:117] + "..."


__all__ = [
    "MeshReference",
    "VisualFiles",
    "mesh_references",
    "missing_meshes",
    "package_search_dirs",
    "references_in_tree",
    "viewer_urdf",
    "visual_files",
]
