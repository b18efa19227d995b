"""Where a URDF's meshes are: a report per ``<mesh>``, and the folders a mesh loader needs.

Loading a model refuses a URDF whose meshes are missing or point outside the allowed folders
(:func:`tsmc_pin.urdf.check_meshes`). This module *reports* instead, for ``tsmc-pin inspect``
and the viewer: every mesh of every link, resolved with the same rules
(:func:`tsmc_pin.urdf.resolve_mesh_path`):

* ``package://NAME/REST`` is looked up in each package folder given (``DIR/NAME/REST``, or
  ``DIR/REST`` when ``DIR`` is named ``NAME``), then next to the URDF and in its parent folder
  (the ROS layout ``NAME/urdf/robot.urdf``), and must stay inside the package folder;
* a relative path is relative to the URDF's folder; it, a ``file://`` URI or an absolute path
  must lie inside the URDF's folder or a given package folder;
* remote URIs (``http://``...) are refused; symbolic links are followed before the check.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from .errors import UrdfError

logger = logging.getLogger(__name__)

MeshStatus = Literal["ok", "missing", "refused"]


@dataclass(frozen=True)
class MeshReference:
    """One ``<mesh filename="...">`` of a URDF and what it resolves to.

    Attributes:
        link: The link that uses it.
        element: ``"visual"`` or ``"collision"``.
        uri: The ``filename`` as written.
        path: The file it resolves to, or None.
        status: ``"ok"``, ``"missing"`` (no such file where it may be) or ``"refused"``
            (remote, malformed, or outside the URDF's folder and the package folders).
        reason: Why, when the status is not ``"ok"``.
        hint: How to fix it, when known.
    """

    link: str
    element: str
    uri: str
    path: Path | None
    status: MeshStatus
    reason: str | None = None
    hint: str | None = None

    @property
    def ok(self) -> bool:
        """True when the mesh file was found inside the allowed folders."""
        return self.status == "ok"

    def to_dict(self) -> dict[str, Any]:
        return {
            "link": self.link,
            "element": self.element,
            "uri": self.uri,
            "path": None if self.path is None else str(self.path),
            "status": self.status,
            "reason": self.reason,
            "hint": self.hint,
        }


def mesh_references(
    urdf: str | Path, package_dirs: Sequence[str | Path] | None = None
) -> list[MeshReference]:
    """Every mesh of the URDF, resolved (one entry per ``<mesh>`` element, in file order).

    Args:
        urdf: The URDF file.
        package_dirs: Folders that contain packages (or are packages).

    Raises:
        UrdfError: If the URDF itself cannot be read or parsed (mesh problems are reported,
            not raised).
    """
    from .urdf import parse_urdf_xml, read_urdf_text

    path, text = read_urdf_text(urdf)
    root = parse_urdf_xml(path, text)
    return references_in_tree(path, root, package_dirs)


def references_in_tree(
    path: Path, root: Any, package_dirs: Sequence[str | Path] | None = None
) -> list[MeshReference]:
    """:func:`mesh_references` on an already parsed ``<robot>`` element of the file ``path``."""
    from .urdf import resolve_mesh_path

    found: list[MeshReference] = []
    cache: dict[str, MeshReference] = {}
    for link in root.iter("link"):
        name = str(link.get("name"))
        for element in ("visual", "collision"):
            for block in link.iter(element):
                for mesh in block.iter("mesh"):
                    uri = mesh.get("filename") or ""
                    if uri not in cache:
                        try:
                            resolved = resolve_mesh_path(uri, path.parent, package_dirs or ())
                            cache[uri] = MeshReference(name, element, uri, resolved, "ok")
                        except UrdfError as err:
                            status: MeshStatus = (
                                "missing" if "not found" in err.reason else ("refused")
                            )
                            cache[uri] = MeshReference(
                                name, element, uri, None, status, err.reason, err.hint
                            )
                    first = cache[uri]
                    found.append(
                        MeshReference(
                            name, element, uri, first.path, first.status, first.reason, first.hint
                        )
                    )
    return found


def missing_meshes(
    urdf: str | Path, package_dirs: Sequence[str | Path] | None = None
) -> list[MeshReference]:
    """The meshes of the URDF that are missing or refused (empty when all are fine)."""
    return [ref for ref in mesh_references(urdf, package_dirs) if not ref.ok]


def package_search_dirs(
    urdf: str | Path, package_dirs: Sequence[str | Path] | None = None
) -> list[Path]:
    """Folders to hand a mesh loader (e.g. ``pinocchio.buildGeomFromUrdf(..., package_dirs)``).

    The given folders first, then the URDF's folder, its parent and its grandparent (which
    holds the package of the ROS layout ``NAME/urdf/robot.urdf``). Only existing folders.
    """
    here = Path(urdf).expanduser().resolve().parent
    candidates = [Path(d).expanduser().resolve() for d in package_dirs or ()]
    candidates += [here, here.parent, here.parent.parent]
    unique: list[Path] = []
    for candidate in candidates:
        if candidate.is_dir() and candidate not in unique:
            unique.append(candidate)
    return unique
