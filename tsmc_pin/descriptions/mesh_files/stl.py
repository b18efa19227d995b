"""Binary and ASCII STL: the header against the file size, the facets, finite vertices."""

from __future__ import annotations

import logging
import re

import numpy as np

from ._base import CheckedMesh, Context, broken, too_large

logger = logging.getLogger(__name__)

# STL.

RECORD = np.dtype([("normal", "<f4", (3,)), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])
HEADER = b"binary STL checked by tsmc_pin".ljust(80, b" ")


def check(data: bytes, context: Context) -> CheckedMesh:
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
        raise broken(
            f"the file has {size} bytes: too short for a binary STL (an 84-byte header) "
            "and not an ASCII STL"
        )
    if count > 0 and size > expected and not ascii_like:
        logger.debug("%s: %d bytes after the last triangle ignored", context.mesh, size - expected)
        return _binary_stl(data[:expected], count, context)
    raise broken(
        f"the header of this binary STL claims {count} triangles ({expected} bytes), the "
        f"file has {size} bytes (truncated, or not an STL)"
    )


def _binary_stl(data: bytes, count: int, context: Context) -> CheckedMesh:
    if count == 0:
        raise broken("the STL has no triangles")
    if count > context.limits.file_triangles:
        raise too_large(
            f"it has {count} triangles, more than the limit of "
            f"{context.limits.file_triangles} for a mesh"
        )
    records = np.frombuffer(data, dtype=RECORD, count=count, offset=84)
    if not np.all(np.isfinite(records["vertices"])):
        raise broken("a vertex coordinate is not finite (nan or inf)")
    # A neutral header: no loader can take a binary file whose header says "solid" for ASCII.
    return CheckedMesh(context.mesh, "stl", HEADER + data[80:], triangles=count)


_STL_VERTEX = re.compile(r"vertex\s+(\S+)\s+(\S+)\s+(\S+)")
_STL_FACET = re.compile(r"\bfacet\b")


def _ascii_stl(data: bytes, text: str, context: Context) -> CheckedMesh:
    lower = text.lower()
    facets = len(_STL_FACET.findall(lower))
    if facets == 0:
        raise broken("the STL has no triangles")
    if facets > context.limits.file_triangles:
        raise too_large(
            f"it has {facets} triangles, more than the limit of "
            f"{context.limits.file_triangles} for a mesh"
        )
    found = _STL_VERTEX.findall(lower)
    vertices = lower.count("vertex")
    if len(found) != vertices or vertices != 3 * facets:
        raise broken(
            f"an ASCII STL needs 3 vertices of 3 numbers per facet: {facets} facets, "
            f"{len(found)} such vertices"
        )
    try:
        values = np.array(found, dtype=np.float64)
    except ValueError:
        raise broken("a vertex coordinate is not a number") from None
    if not np.all(np.isfinite(values)):
        raise broken("a vertex coordinate is not finite (nan or inf)")
    return CheckedMesh(context.mesh, "stl", data, triangles=facets)
