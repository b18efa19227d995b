"""What a loader gives back (:class:`LoadedDescription`), and how the messages Pinocchio's
native readers print are caught (:func:`native_stderr`) and cleaned (:func:`pinocchio_reason`);
shared by the URDF loader (:mod:`.loading`) and the MJCF reader (:mod:`.mjcf`)."""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
import threading
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._text import one_line

if TYPE_CHECKING:
    import pinocchio as pin

_STDERR_LOCK = threading.Lock()


@dataclass(frozen=True, eq=False)
class LoadedDescription:
    """A checked description, built as Pinocchio's model.

    Attributes:
        model: The whole model as described (nothing locked yet); each moving mimic joint a
            Pinocchio mimic joint (no degree of freedom of its own).
        path: The description file (absolute, lexical).
        package_dirs: The folders the user named for ``package://`` files.
        locked_joints: The joints to lock, name -> position in [rad] or [m]: the ones asked
            for, with each mimic joint of a locked master added at its position.
        unmimicked: With moving mimic joints, the same tree with each of them a joint of its
            own (what the coupling ``q_full = Q q + c`` maps to); None without.
        format: ``"urdf"``, ``"xacro"`` or ``"mjcf"``.
        xacro_args: The values the xacro file was expanded with.
        effort_limits: Effort limits per degree of freedom in [N m] or [N] that the
            description gives elsewhere than on its joints (an MJCF file's actuators), or
            None (they are the model's ``effortLimit``).
    """

    model: pin.Model
    path: Path
    package_dirs: tuple[Path, ...]
    locked_joints: dict[str, float]
    unmimicked: pin.Model | None = None
    format: str = "urdf"
    xacro_args: Mapping[str, str] = field(default_factory=dict)
    effort_limits: Any = None


def pinocchio_reason(text: str) -> str:
    """Pinocchio's message without the source file, function and line it prints first."""
    found = re.search(r"message:\s*(.*)", text, re.DOTALL)
    return one_line(found.group(1) if found else text)


@contextlib.contextmanager
def native_stderr() -> Iterator[list[str]]:
    """Capture what C++ code writes to file descriptor 2 (urdfdom's error messages).

    The lines are appended to the yielded list when the block ends. File descriptor 2 is
    process-wide, so another thread's stderr output during the block is captured too, and
    captures are serialized by a lock: two threads redirecting at once would otherwise restore
    each other's temporary file as stderr.
    """
    lines: list[str] = []
    with _STDERR_LOCK:
        try:
            saved = os.dup(2)
        except OSError:  # pragma: no cover - no stderr at all
            yield lines
            return
        try:
            with tempfile.TemporaryFile() as capture:
                sys.stderr.flush()
                os.dup2(capture.fileno(), 2)
                try:
                    yield lines
                finally:
                    os.dup2(saved, 2)
                    capture.seek(0)
                    text = capture.read(1 << 20).decode("utf-8", errors="replace")
                    lines.extend(line.strip() for line in text.splitlines() if line.strip())
        finally:
            os.close(saved)
