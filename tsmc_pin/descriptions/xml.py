"""Reading a description file safely: one size-capped reader and one hardened XML parser.

A description is input from elsewhere. Before any other tool sees its text, :func:`read_text`
reads at most :data:`MAX_URDF_BYTES` of a regular, non-empty, UTF-8 file, and
:func:`parse_urdf_xml` parses it with lxml with entity resolution, DTD loading and network
access off, refusing any DOCTYPE or entity declaration (no external entity is ever read, no
entity bomb expands) and more than :data:`MAX_XML_TAGS` tags. Pinocchio and yourdfpy are
then given :func:`canonical_text`, the re-serialized, checked tree (no comments, no DTD).
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import UrdfError

if TYPE_CHECKING:
    from lxml import etree

from ._text import one_line
from .folders import lexical_path

logger = logging.getLogger(__name__)

#: The namespace URIs of xacro elements found in the wild.
XACRO_NAMESPACES = ("http://www.ros.org/wiki/xacro", "http://wiki.ros.org/xacro")

#: Largest URDF file accepted, in bytes. Real arm descriptions are well under 1 MB.
MAX_URDF_BYTES = 20 * 1024 * 1024

#: Most XML tags (counted as ``<`` characters before parsing) accepted. A real URDF has a few
#: thousand; 20 MiB of tiny elements would make lxml build a tree of half a gigabyte.
MAX_XML_TAGS = 200_000

_DECLARATION = re.compile(r"<!\s*(?:DOCTYPE|ENTITY)", re.IGNORECASE)


def read_urdf_text(path: str | Path) -> tuple[Path, str]:
    """Read a URDF file and return its absolute path (symbolic links kept) and text.

    Raises:
        UrdfError: If the file is missing, not a regular file, empty, larger than
            :data:`MAX_URDF_BYTES`, or not UTF-8 text.
    """
    # The file read is the one whose folder the meshes are looked up from: ``..`` removed
    # lexically from the name as given (see :func:`lexical_path`).
    urdf_path = lexical_path(path)
    try:
        if not urdf_path.exists():
            raise UrdfError(urdf_path, "no such file")
        if urdf_path.is_dir():
            raise UrdfError(urdf_path, "it is a folder, not a URDF file")
        if not urdf_path.is_file():  # a FIFO or device would block or never end
            raise UrdfError(urdf_path, "not a regular file")
        size = urdf_path.stat().st_size
    except UrdfError:
        raise
    except (OSError, ValueError) as err:  # ValueError: a NUL byte in the path
        why = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        raise UrdfError(urdf_path, f"cannot read: {why}") from None
    if size == 0:
        raise UrdfError(urdf_path, "the file is empty")
    if size > MAX_URDF_BYTES:
        raise UrdfError(
            urdf_path,
            f"the file is {size / 2**20:.1f} MiB, more than the limit of "
            f"{MAX_URDF_BYTES / 2**20:.0f} MiB for a URDF",
        )
    try:
        with open(urdf_path, "rb") as stream:
            data = stream.read(MAX_URDF_BYTES + 1)  # the file may grow after the stat
    except OSError as err:
        raise UrdfError(urdf_path, f"cannot read: {err.strerror or err}") from None
    if len(data) > MAX_URDF_BYTES:
        raise UrdfError(urdf_path, f"the file is larger than {MAX_URDF_BYTES} bytes")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise UrdfError(
            urdf_path,
            f"not UTF-8 text (byte {err.start})",
            hint="save the URDF as UTF-8 (tsmc_pin reads no other encoding)",
        ) from None
    if not text.strip():
        raise UrdfError(urdf_path, "the file is empty (only white space)")
    return urdf_path, text


def parse_urdf_xml(path: str | Path, text: str) -> etree._Element:
    """Parse URDF text with a hardened parser and return the ``<robot>`` element.

    Entity resolution, DTD loading and network access are off, and any DOCTYPE or entity
    declaration is refused before parsing, so no external file is ever read and no entity
    expands.

    Raises:
        UrdfError: If the text is not well-formed XML, declares a DTD or entities, or its
            root element is not ``<robot>``, or it still has xacro elements.
    """
    root = parse_xml(path, text)
    if root.tag != "robot":
        raise UrdfError(path, f"the root element is <{root.tag}>, a URDF needs <robot>")
    # Expanded URDFs often keep xmlns:xacro on <robot>; only xacro elements mean unexpanded.
    if has_xacro_elements(root):
        raise UrdfError(
            path,
            "this is a xacro file (it has xacro: elements), not a plain URDF",
            hint=f"expand it first: xacro {Path(path).name} > robot.urdf",
        )
    return root


def has_xacro_elements(root: Any) -> bool:
    """True if an element of the tree is in a xacro namespace: the two URIs xacro files use,
    or whatever the root binds to the prefix ``xacro`` (xacro itself goes by the prefix)."""
    uris = set(XACRO_NAMESPACES)
    bound = (getattr(root, "nsmap", None) or {}).get("xacro")
    if bound:
        uris.add(bound)
    prefixes = tuple(f"{{{uri}}}" for uri in uris)
    return any(isinstance(e.tag, str) and e.tag.startswith(prefixes) for e in root.iter())


def parse_xml(path: str | Path, text: str, *, limit: int = 0) -> etree._Element:
    """Parse description text (URDF, xacro, MJCF) with the hardened parser; any root element.

    Args:
        path: The file, for messages.
        text: Its text.
        limit: Most tags (0: :data:`MAX_XML_TAGS`).

    Raises:
        UrdfError: If the text is not well-formed XML or declares a DTD or entities.
    """
    from lxml import etree

    if _DECLARATION.search(text):
        raise UrdfError(
            path,
            "the file declares a DOCTYPE or entities, which a URDF never needs",
            hint="remove the <!DOCTYPE ...> block; tsmc_pin does not expand XML entities",
        )
    tags = text.count("<")
    most = limit or MAX_XML_TAGS
    if tags > most:
        raise UrdfError(
            path, f"the file has {tags} XML tags, more than the limit of {most} for a URDF"
        )
    parser = etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        load_dtd=False,
        dtd_validation=False,
        huge_tree=False,
        remove_comments=True,
        remove_pis=True,
    )
    try:
        root = etree.fromstring(text.encode("utf-8"), parser)
    except etree.XMLSyntaxError as err:
        message = re.sub(r"\s*\(<string>, line \d+\)$", "", one_line(str(err)))
        raise UrdfError(path, f"not well-formed XML: {message}") from None
    if root is None:
        raise UrdfError(path, "not XML: no root element")
    if root.getroottree().docinfo.doctype:  # pragma: no cover - refused above
        raise UrdfError(path, "the file declares a DOCTYPE, which a URDF never needs")
    return root


def canonical_text(root: etree._Element) -> str:
    """The checked tree as XML text: what Pinocchio and yourdfpy are given."""
    from lxml import etree

    return etree.tostring(root, encoding="unicode")
