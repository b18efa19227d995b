"""The one front door of every description file: URDF, xacro or MJCF, told apart by content.

:func:`read_description` reads a file with the size-capped reader and the hardened XML parser
(:mod:`.xml`) and says what it is: a ``<mujoco>`` root is MJCF (:mod:`.mjcf` reads it); a
``<robot>`` with xacro elements, or a file named ``*.xacro``, is xacro, expanded in-process
(:mod:`.xacro_files`) and parsed again as a URDF; any other ``<robot>`` is a URDF.
:func:`read_urdf` is the same for the readers that need a URDF tree (the tree checks,
yourdfpy, the viewer's URDF geometry): a xacro file comes back expanded.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from ..errors import UrdfError
from .xacro_files import expand_xacro, is_xacro
from .xml import parse_urdf_xml, parse_xml, read_urdf_text

if TYPE_CHECKING:
    from lxml import etree

logger = logging.getLogger(__name__)

#: The description formats tsmc_pin reads.
Format = Literal["urdf", "xacro", "mjcf"]


def read_description(
    path: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> tuple[Path, etree._Element, Format]:
    """Read a description file and tell its format by content.

    Args:
        path: The file.
        package_dirs: Folders of ``package://`` and ``$(find PKG)`` packages.
        xacro_args: Values of a xacro file's ``<xacro:arg>`` (name -> value).

    Returns:
        The file (absolute, lexical), its root element (a xacro file's expanded ``<robot>``,
        an MJCF file's ``<mujoco>``) and its format.

    Raises:
        UrdfError: If the file cannot be read, is not XML, declares entities, is too large,
            xacro fails on it, or its root is neither ``<robot>`` nor ``<mujoco>``.
    """
    file, text = read_urdf_text(path)
    root = parse_xml(file, text)
    if root.tag == "mujoco":
        if xacro_args:
            logger.warning("%s: an MJCF file, not xacro: the xacro arguments are not used", file)
        return file, root, "mjcf"
    if root.tag == "robot" and is_xacro(file, root):
        expanded = expand_xacro(file, text, package_dirs, xacro_args)
        return file, parse_urdf_xml(file, expanded), "xacro"
    if root.tag != "robot":
        raise UrdfError(
            file,
            f"the root element is <{root.tag}>: tsmc_pin reads URDF (<robot>), xacro and MJCF "
            "(<mujoco>) files",
        )
    if xacro_args:
        logger.warning("%s: a plain URDF, not xacro: the xacro arguments are not used", file)
    return file, root, "urdf"


def read_urdf(
    path: str | Path,
    package_dirs: Sequence[str | Path] | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> tuple[Path, etree._Element]:
    """The ``<robot>`` tree of a URDF or xacro file (expanded), for URDF-only readers.

    Raises:
        UrdfError: As :func:`read_description`, and for an MJCF file.
    """
    file, root, found = read_description(path, package_dirs, xacro_args)
    if found == "mjcf":
        raise UrdfError(
            file,
            "this is an MJCF file (<mujoco>), and this reader needs a URDF",
            hint="load it with PinocchioModel.from_file",
        )
    return file, root
