"""Where the files a description names may be read from, decided before anything is opened.

The description file (and every file it or its meshes name) is untrusted; the folders the user
names, the ROS package folders of the environment and the description's own folder are where
files may be read, a symbolic link in them only when its target is inside them too (a colcon
``--symlink-install`` workspace: name its ``src`` with ``--package-dir``; see docs/any_urdf.md,
"Where description files may be"). :class:`MeshFolders` holds those folders and
:func:`locate_mesh` applies the rules.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal
from urllib.parse import unquote, urlparse

from ..errors import UrdfError

if TYPE_CHECKING:
    pass


from ._text import clip

logger = logging.getLogger(__name__)

#: A package name as ROS allows it (no path separators, no leading dot).
_PACKAGE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


#: Files that make a folder a ROS package: ``package.xml`` (catkin, ament), ``manifest.xml``
#: (rosbuild). An ancestor of the description's folder is taken as the package ``NAME`` of
#: ``package://NAME/...`` only when it is named ``NAME`` and holds one of them.
PACKAGE_MARKERS = ("package.xml", "manifest.xml")


def lexical_path(path: str | Path) -> Path:
    """``path`` made absolute with ``.`` and ``..`` removed lexically, symbolic links kept.

    Containment is decided first on this path (what the description and the user name),
    then on the target of its links (:meth:`MeshFolders.links_inside`).
    """
    return Path(os.path.abspath(os.path.expanduser(os.fspath(path))))


def ros_package_dirs(environ: Mapping[str, str] | None = None) -> tuple[Path, ...]:
    """Folders of packages named by the ROS environment, in the order ROS searches them.

    Each absolute entry of ``ROS_PACKAGE_PATH`` (ROS 1: a folder of packages, or a package)
    and ``PREFIX/share`` for each absolute entry of ``AMENT_PREFIX_PATH`` (ROS 2). Only
    existing folders; no recursive crawl (pass nested source trees with ``--package-dir``).
    ``CMAKE_PREFIX_PATH`` is not used: it is a build setting that often names ``/usr/local``.
    """
    env = os.environ if environ is None else environ
    found: list[Path] = []
    for variable, suffix in (("ROS_PACKAGE_PATH", ""), ("AMENT_PREFIX_PATH", "share")):
        for entry in env.get(variable, "").split(os.pathsep):
            if not entry or not os.path.isabs(entry):
                continue
            folder = lexical_path(entry) / suffix if suffix else lexical_path(entry)
            with contextlib.suppress(OSError, ValueError):
                if folder.is_dir() and folder not in found:
                    found.append(folder)
    return tuple(found)


def _is_package(folder: Path) -> bool:
    try:
        return any((folder / marker).is_file() for marker in PACKAGE_MARKERS)
    except (OSError, ValueError):
        return False


@dataclass(frozen=True)
class MeshFolders:
    """The folders the files a description names may be read from (all absolute, lexical).

    Attributes:
        description: The description's folder.
        package_dirs: The folders the user named (``--package-dir``, ``package_dirs=``).
        ros_dirs: The ROS package folders of the environment (:func:`ros_package_dirs`).
        enclosing: The nearest of the description's folder and its ancestors that is a ROS
            package (holds a :data:`PACKAGE_MARKERS` file), or None.
    """

    description: Path
    package_dirs: tuple[Path, ...] = ()
    ros_dirs: tuple[Path, ...] = ()
    enclosing: Path | None = None

    @classmethod
    def of(
        cls, urdf_dir: str | Path, package_dirs: Sequence[str | Path] | None = ()
    ) -> MeshFolders:
        """The folders of a description in ``urdf_dir`` with the user's ``package_dirs``."""
        base = lexical_path(urdf_dir)
        enclosing = next((a for a in (base, *base.parents) if _is_package(a)), None)
        dirs = tuple(_unique([lexical_path(d) for d in package_dirs or ()]))
        return cls(base, dirs, ros_package_dirs(), enclosing)

    @property
    def allowed(self) -> tuple[Path, ...]:
        """Every folder a file may lie in: the description's folder, its enclosing package,
        the user's folders and the ROS package folders."""
        first = [self.description] + ([self.enclosing] if self.enclosing else [])
        return tuple(_unique(first + list(self.package_dirs) + list(self.ros_dirs)))

    def contains(self, path: str | Path, extra: Sequence[Path] = ()) -> bool:
        """True when ``path`` (lexically normalised) lies inside an allowed folder (or one of
        ``extra``), and still does with its symbolic links resolved (:meth:`links_inside`)."""
        candidate = lexical_path(path)
        return self.contains_lexically(candidate, extra) and self.links_inside(candidate, extra)

    def contains_lexically(self, path: str | Path, extra: Sequence[Path] = ()) -> bool:
        """True when ``path`` as written (``..`` removed lexically) lies inside an allowed
        folder or one of ``extra``; its links are not looked at."""
        candidate = str(lexical_path(path))
        if any(_inside_text(candidate, root) for root in self._allowed_text):
            return True
        return any(_inside_text(candidate, str(lexical_path(root))) for root in extra)

    @functools.cached_property
    def _allowed_text(self) -> tuple[str, ...]:
        return tuple(str(root) for root in self.allowed)

    def links_inside(self, path: str | Path, extra: Sequence[Path] = ()) -> bool:
        """True when ``path`` with its symbolic links resolved lies inside the real folder of
        an allowed folder. A downloaded description that ships ``meshes -> ~/Pictures`` is
        refused. Of ``extra`` (the package a file was found in) only a folder on the way to
        the description itself counts (an ancestor package ``NAME/urdf/robot.urdf``): a link
        ``NAME -> /`` next to the description must not make ``/`` a package. A link's target
        is followed only into a folder the user named: a colcon ``--symlink-install``
        workspace, whose installed files link into ``src/``, needs ``--package-dir WS/src``;
        a package linked into ``catkin_ws/src`` needs the folder it links to. (Trusting the
        links of named folders was tried and let a download's own links in: a folder named
        through a link, a folder inside the download, a chain of links.)"""
        real = os.path.realpath(path)
        if any(_inside_text(real, root) for root in self._real_roots):
            return True
        on_the_way = [root for root in extra if _inside(self.description, lexical_path(root))]
        return any(_inside_text(real, str(root)) for root in _real_roots(on_the_way))

    @functools.cached_property
    def _real_roots(self) -> tuple[str, ...]:
        return tuple(str(root) for root in _real_roots(self.allowed))

    def package_roots(self, name: str) -> list[Path]:
        """Where the package ``name`` of ``package://name/...`` may be, in search order.

        ``DIR/name`` (or ``DIR`` itself, when named ``name``) for each user folder, then each
        ROS folder; then the description's own tree: a folder ``name`` next to the
        description, the description's folder when named ``name``, and an ancestor named
        ``name`` that is a ROS package (the layout ``name/urdf/robot.urdf``). Never an
        arbitrary parent: from ``/tmp/robot.urdf``, ``package://etc/passwd`` is not found.
        """
        roots: list[Path] = []
        for folder in (*self.package_dirs, *self.ros_dirs):
            roots.append(folder / name)
            if folder.name == name:
                roots.append(folder)
        roots.append(self.description / name)
        if self.description.name == name:
            roots.append(self.description)
        roots += [a for a in self.description.parents if a.name == name and _is_package(a)]
        return _unique(roots)

    def unmarked_ancestor(self, name: str) -> Path | None:
        """An ancestor named ``name`` that is not taken as a package (no package.xml)."""
        return next(
            (a for a in self.description.parents if a.name == name and not _is_package(a)),
            None,
        )


MeshStatus = Literal["ok", "missing", "refused", "broken", "too large", "unsupported"]


@dataclass(frozen=True)
class Located:
    """Where a file name of a description leads.

    Attributes:
        path: The file (absolute, lexical), or None.
        status: ``"ok"``, ``"missing"`` (no such file where it may be) or ``"refused"``
            (remote, malformed, or outside the allowed folders: never looked at).
        reason: Why, when the status is not ``"ok"``.
        hint: How to fix it, when known.
        root: The package folder a ``package://`` file was found in (the files a mesh
            names may lie in it too), or None.
    """

    path: Path | None
    status: MeshStatus
    reason: str | None = None
    hint: str | None = None
    root: Path | None = None


_PACKAGE_HINT = "pass the folder that contains the package: --package-dir DIR (package_dirs=[DIR])"


def locate_mesh(uri: str, folders: MeshFolders, what: str = "mesh") -> Located:
    """Where the ``filename`` ``uri`` of a ``<mesh>`` (or ``<texture>``) leads, without
    opening anything.

    ``package://NAME/REST`` (or ``package:///NAME/REST``) is ``ROOT/REST`` for the first
    package root of :meth:`MeshFolders.package_roots` that has it, and must stay inside
    that root. A relative path is relative to the description's folder; it, an absolute
    path or a ``file://`` URI must lie inside an allowed folder (:attr:`MeshFolders.allowed`).
    Containment is decided on the name as written (:func:`lexical_path`: ``..`` removed
    lexically; files outside are not even looked up), then on its target with the links
    resolved (:meth:`MeshFolders.links_inside`: a link out of the folders is refused).

    Args:
        uri: The ``filename`` attribute as written.
        folders: The folders of the description.
        what: ``"mesh"`` or ``"texture"``, for messages.
    """
    shown = clip(uri, 120)
    if not uri or not uri.strip():
        return Located(None, "refused", f"a <{what}> has an empty filename")
    if "\x00" in uri:
        return Located(None, "refused", f"{what} {shown!r} cannot be looked up: embedded null byte")
    try:
        return _locate(uri, folders, what, shown)
    except (OSError, RuntimeError, ValueError) as err:  # a name too long, a NUL byte, a loop
        why = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        return Located(None, "refused", f"{what} {shown!r} cannot be looked up: {why}")


def _locate(uri: str, folders: MeshFolders, what: str, shown: str) -> Located:
    parsed = urlparse(uri)
    scheme = parsed.scheme.lower()
    if scheme == "package":
        package = parsed.netloc
        rest = unquote(parsed.path).lstrip("/")
        if not package:  # package:///NAME/REST (Talos in example-robot-data): the same thing
            package, _, rest = rest.partition("/")
        if not _PACKAGE_NAME.fullmatch(package) or not rest:
            return Located(None, "refused", f"{what} {shown!r} is not a valid package:// URI")
        roots = folders.package_roots(package)
        for root in roots:
            candidate = lexical_path(root / rest)
            if not _inside(candidate, root):
                return Located(
                    None, "refused", f"{what} {shown!r} points outside its package folder"
                )
        for root in roots:
            candidate = lexical_path(root / rest)
            if candidate.is_file():
                if not folders.links_inside(candidate, (root,)):
                    return _linked_out(candidate, what, shown)
                return Located(candidate, "ok", root=root)
        existing = [r for r in roots if r.is_dir()]
        looked = ", ".join(str(r) for r in existing[:4]) + (", ..." if len(existing) > 4 else "")
        where = f"looked for in {looked}" if existing else "no such package in the folders"
        hint = _PACKAGE_HINT
        unmarked = folders.unmarked_ancestor(package)
        if unmarked is not None:
            hint = (
                f"{unmarked} is named {package!r} but holds no package.xml, so it is not taken "
                f"as the package; pass --package-dir {unmarked.parent} (or add a package.xml)"
            )
        return Located(
            None,
            "missing",
            f"{what} {shown!r} not found (package {package!r}: {where})",
            hint,
        )
    if scheme in ("", "file") or (len(scheme) == 1 and os.name == "nt"):
        if scheme == "file" and parsed.netloc not in ("", "localhost"):
            return Located(None, "refused", f"{what} {shown!r} is on another host")
        raw = unquote(parsed.path) if scheme == "file" else uri
        candidate = lexical_path(folders.description / Path(raw).expanduser())
        if not folders.contains_lexically(candidate):
            return Located(
                None,
                "refused",
                f"{what} {shown!r} points outside the URDF's folder and the package folders",
                "keep meshes next to the URDF or in a folder given as --package-dir",
            )
        if not folders.links_inside(candidate):  # before is_file(): the target is not looked at
            return _linked_out(candidate, what, shown)
        if not candidate.is_file():
            return Located(
                None, "missing", f"{what} {shown!r} not found ({candidate} is not a file)"
            )
        return Located(candidate, "ok")
    return Located(
        None,
        "refused",
        f"{what} {shown!r} uses the {scheme}:// scheme; tsmc_pin reads only local files",
    )


def _linked_out(candidate: Path, what: str, shown: str) -> Located:
    return Located(None, "refused", f"{what} {shown!r} {linked_out_reason(candidate)}",
                   linked_out_hint(candidate))  # fmt: skip


def linked_out_reason(candidate: Path) -> str:
    """Why a file reached through a link out of the folders is not read."""
    return (
        "is a symbolic link out of the URDF's folder and the package folders "
        f"(to {os.path.realpath(candidate)}; not read)"
    )


def linked_out_hint(candidate: Path) -> str:
    """How to admit a link's target, if it is the user's: name the package it lies in."""
    real = Path(os.path.realpath(candidate))
    package = next((a for a in real.parents if _is_package(a)), None)
    where = package.parent if package is not None else real.parent
    return (
        f"if that file is yours, name the folder it lies in: --package-dir {where} (a colcon "
        "--symlink-install workspace: WS/src)"
    )


def resolve_mesh_path(
    uri: str, urdf_dir: str | Path, package_dirs: Sequence[str | Path] = ()
) -> Path:
    """Resolve a mesh ``filename`` of a URDF to an existing file inside the allowed folders.

    The rules are :func:`locate_mesh`'s, with the folders of :meth:`MeshFolders.of`.

    Returns:
        The file, absolute and lexically normalised (symbolic links not resolved).

    Raises:
        UrdfError: If the URI is remote, empty, malformed, escapes the allowed folders, or
            the file is missing.
    """
    located = locate_mesh(uri, MeshFolders.of(urdf_dir, package_dirs))
    if located.path is None:
        raise UrdfError(lexical_path(urdf_dir) / "<urdf>", str(located.reason), hint=located.hint)
    return located.path


def _real_roots(roots: Sequence[Path]) -> tuple[Path, ...]:
    """The real folders of ``roots`` (their symbolic links resolved)."""
    found: list[Path] = []
    for root in roots:
        with contextlib.suppress(OSError, ValueError):
            found.append(Path(os.path.realpath(root)))
    return tuple(_unique(found))


def _inside_text(candidate: str, root: str) -> bool:
    """``_inside`` on normalised absolute path strings (no Path objects: this runs per file)."""
    if candidate == root:
        return True
    prefix = root if root.endswith(os.sep) else root + os.sep
    return candidate.startswith(prefix)


def _inside(candidate: Path, root: Path) -> bool:
    return candidate == root or root in candidate.parents


def _unique(paths: list[Path]) -> list[Path]:
    seen: list[Path] = []
    for p in paths:
        if p not in seen:
            seen.append(p)
    return seen
