"""What the command line lets onto stderr: its own lines only.

Libraries write to stderr in two ways the CLI does not want a user to see raw:

* **Python warnings** (numpy's ``RuntimeWarning`` with the source line that raised it,
  matplotlib's missing glyphs, ...) are sent through :mod:`logging` as one line each,
  ``WARNING py.warnings: RuntimeWarning: overflow encountered in multiply``, without the
  source line;
* **native code** (Coal's ``eigen: too many iterations in Jacobi transform``, assimp,
  urdfdom) writes to file descriptor 2 directly. While a command runs, descriptor 2 points to
  a temporary file and Python's own ``sys.stderr`` to a copy of the real one, so the CLI's
  messages, progress bars and tracebacks still reach the terminal; what native code wrote is
  logged afterwards as ``DEBUG`` lines (shown with ``--debug``). Worker processes inherit the
  redirection.

Expected conditions (a noise of 1e300, a torque limit of 0) are refused by proper checks
before they can produce warnings at all; this module is the net for the rest.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
import warnings
from collections.abc import Iterator
from typing import Any, TextIO

logger = logging.getLogger("tsmc_pin.native")
#: Most bytes of native stderr read back into the log.
MAX_CAPTURED = 1 << 20


class CurrentStderr:
    """A stream that writes to whatever ``sys.stderr`` is at the time of the write.

    The log handler holds one, so that it follows the redirection (and pytest's capture).
    """

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()


def _log_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    """``warnings.showwarning`` of the CLI: one log line, no source line."""
    del filename, lineno, file, line
    text = " ".join(str(message).split())
    logging.getLogger("py.warnings").warning("%s: %s", category.__name__, text)


@contextlib.contextmanager
def warnings_to_log() -> Iterator[None]:
    """Send Python warnings to the log as one line each while the block runs."""
    previous = warnings.showwarning
    warnings.showwarning = _log_warning
    try:
        yield
    finally:
        warnings.showwarning = previous


@contextlib.contextmanager
def native_stderr_to_log() -> Iterator[None]:
    """Capture what native code writes to descriptor 2 and log it, one DEBUG line each.

    Does nothing when ``sys.stderr`` is not descriptor 2 (under pytest's capture, or when
    the caller replaced it): then there is no terminal to protect.
    """
    try:
        redirect = sys.stderr is sys.__stderr__ and sys.__stderr__.fileno() == 2
    except (AttributeError, OSError, ValueError):
        redirect = False
    if not redirect:
        yield
        return
    sys.stderr.flush()
    saved = os.dup(2)
    terminal = os.fdopen(
        os.dup(saved),
        "w",
        buffering=1,
        encoding=getattr(sys.stderr, "encoding", None) or "utf-8",
        errors="backslashreplace",
    )
    capture = tempfile.TemporaryFile()
    previous: Any = sys.stderr
    try:
        os.dup2(capture.fileno(), 2)
        sys.stderr = terminal
        try:
            yield
        finally:
            terminal.flush()
            sys.stderr = previous
            os.dup2(saved, 2)
    finally:
        os.close(saved)
        terminal.close()
        try:
            capture.seek(0)
            text = capture.read(MAX_CAPTURED).decode("utf-8", errors="replace")
        finally:
            capture.close()
        for line in text.splitlines():
            if line.strip():
                logger.debug("native stderr: %s", line.strip())
