"""Text that came from a file, made safe to show on a terminal.

A joint, link or sweep name, a path or a message built from them is data: it may hold escape
sequences (``ESC [ 2 J`` clears the screen, ``ESC ] 52`` writes the clipboard on some
terminals), carriage returns that overwrite what was printed, bidirectional overrides that
reorder it, or bytes that are not text at all. :func:`printable` escapes all of that the way
Python's :func:`repr` does, and leaves everything else (accented and non-Latin letters, symbols,
spaces) as it is. The CLI passes everything it prints through it, and the errors of
:mod:`tsmc_pin.errors` build their messages with it.
"""

from __future__ import annotations

import math
from typing import Any


def printable(text: Any, *, keep_newlines: bool = False) -> str:
    r"""``str(text)`` with every non-printable character escaped as ``\xNN``, ``\uNNNN`` or
    ``\UNNNNNNNN``.

    Non-printable means :meth:`str.isprintable` is false, except for the plain space: control
    characters (C0, DEL, C1 such as the one-byte CSI ``\x9b``), format characters (bidi
    overrides, zero-width characters), line and paragraph separators, lone surrogates (file
    names that are not UTF-8) and unassigned code points. The result is printable, so the
    function is idempotent; backslashes are left alone.

    Args:
        text: Anything; it is converted with :func:`str`.
        keep_newlines: Keep ``\n`` (for multi-line text such as a traceback).
    """
    value = str(text)
    if value.isprintable():
        return value
    out = []
    for char in value:
        if char.isprintable() or char == " " or (keep_newlines and char == "\n"):
            out.append(char)
            continue
        code = ord(char)
        if code <= 0xFF:
            out.append(f"\\x{code:02x}")
        elif code <= 0xFFFF:
            out.append(f"\\u{code:04x}")
        else:
            out.append(f"\\U{code:08x}")
    return "".join(out)


def format_bytes(count: float) -> str:
    """A byte count for messages: ``512 bytes``, ``20 MiB``, ``1.5 GiB``."""
    if not math.isfinite(count):
        return "unlimited"
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if count >= scale:
            value = count / scale
            return (
                f"{value:.0f} {unit}" if abs(value - round(value)) < 0.05 else f"{value:.1f} {unit}"
            )
    return f"{count:.0f} bytes"


def format_seconds(seconds: float) -> str:
    """A duration for messages: ``45 s``, ``12 min``, ``3.5 h``, ``17 days``."""
    if not math.isfinite(seconds):
        return "unlimited"
    for unit, scale in (("years", 365 * 86400.0), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= (2 * scale if unit in ("years", "days") else scale):
            value = seconds / scale
            return f"{value:.1f} {unit}" if value < 10 else f"{value:.3g} {unit}"
    return f"{seconds:.3g} s"
