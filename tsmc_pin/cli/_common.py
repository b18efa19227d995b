"""Helpers shared by the subcommands: argument types, plain-text tables, the pre-flight check
of the outputs, and stop signals."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
import threading
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from .._text import printable
from ..controllers import all_gains, controller_spec, controllers_with_gain
from ..descriptions.xacro_files import check_xacro_args
from ..errors import ParameterError
from ..outputs import check_outputs as check


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not >= 1")
    return value


def nonnegative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} is not >= 0")
    return value


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return value


def add_urdf_arguments(parser: argparse.ArgumentParser, *, required: bool = False) -> None:
    """Add ``--urdf`` (alias ``--description``), ``--package-dir`` and ``--xacro-arg``
    (repeatable); :func:`description_options` turns the last two into the loader's keywords."""
    parser.add_argument(
        "--urdf",
        "--description",
        dest="urdf",
        type=Path,
        required=required,
        metavar="PATH",
        help="description of the arm: URDF, xacro or MJCF, told apart by content"
        + ("" if required else " (default: the paper's 3-DOF arm)"),
    )
    parser.add_argument(
        "--package-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="folder that contains the packages of package:// URIs and $(find PKG) (repeatable)",
    )
    parser.add_argument(
        "--xacro-arg",
        type=xacro_assignment,
        action="append",
        default=[],
        metavar="NAME:=VALUE",
        help="value of a xacro file's <xacro:arg> (repeatable)",
    )


def xacro_assignment(text: str) -> tuple[str, str]:
    """argparse type of ``--xacro-arg NAME:=VALUE``: xacro's own syntax for its arguments."""
    name, sep, value = text.partition(":=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME:=VALUE")
    try:
        ((name, value),) = check_xacro_args({name.strip(): value}).items()
    except ParameterError as err:
        raise argparse.ArgumentTypeError(f"{printable(text)!r}: expected {err.allowed}") from None
    return name, value


def description_options(args: argparse.Namespace) -> dict[str, Any]:
    """The description loader's keyword arguments (``package_dirs``, ``xacro_args``) from the
    options of :func:`add_urdf_arguments`."""
    return {
        "package_dirs": list(getattr(args, "package_dir", None) or []) or None,
        "xacro_args": dict(getattr(args, "xacro_arg", None) or []) or None,
    }


def vector(values: Sequence[float] | None) -> Any:
    """A ``nargs="+"`` option's numbers: None, one number, or a list (one per joint)."""
    if values is None:
        return None
    return values[0] if len(values) == 1 else list(values)


def add_gain_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--NAME G [G ...]`` for every gain of every registered controller (the registry of
    :mod:`tsmc_pin.controllers` writes their help)."""
    group = parser.add_argument_group("gains (scalar or one per joint)")
    for gain in all_gains():
        users = ", ".join(controllers_with_gain(gain.name))
        allowed = gain.allowed if gain.allowed[0] not in "([" else f"in {gain.allowed}"
        group.add_argument(
            f"--{gain.name}",
            type=finite_float,
            nargs="+",
            default=None,
            metavar="G",
            help=f"{gain.meaning} {gain.symbol} {allowed} ({users}; default {gain.default:g})",
        )


def gains_from_args(args: argparse.Namespace, controller: str) -> dict[str, Any]:
    """The gains given on the command line, for ``controller``.

    Raises:
        ParameterError: For a gain option the controller does not take, naming its own.
    """
    allowed = controller_spec(controller).gain_names
    gains: dict[str, Any] = {}
    for gain in all_gains():
        value = getattr(args, gain.name, None)
        if value is None:
            continue
        if gain.name not in allowed:
            raise ParameterError(
                f"--{gain.name}",
                vector(value),
                f"gains of --controller {controller}: " + ", ".join(f"--{g}" for g in allowed),
            )
        gains[gain.name] = vector(value)
    return gains


def format_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A plain-text table with aligned columns; numbers right-aligned."""
    cells = [[_cell(value) for value in row] for row in rows]
    widths = [
        max(len(printable(header)), *(len(row[i]) for row in cells))
        if cells
        else len(printable(header))
        for i, header in enumerate(headers)
    ]
    numeric = [
        all(isinstance(row[i], (int, float)) and not isinstance(row[i], bool) for row in rows)
        for i in range(len(headers))
    ]

    def line(values: Sequence[str]) -> str:
        parts = [
            value.rjust(width) if is_number else value.ljust(width)
            for value, width, is_number in zip(values, widths, numeric)
        ]
        return "  ".join(parts).rstrip()

    out = [line([printable(h) for h in headers]), line(["-" * w for w in widths])]
    out.extend(line(row) for row in cells)
    return "\n".join(out)


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, float):
        if value == 0 or 1e-3 <= abs(value) < 1e5:
            return f"{value:.6g}"
        return f"{value:.3e}"
    return printable(value)  # names from a file: no escape sequences reach the terminal


def lock_assignment(text: str) -> tuple[str, float]:
    """argparse type of ``--lock NAME=VALUE``: a joint name and a finite position."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=VALUE")
    try:
        position = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} in {text!r} is not a number") from None
    if not math.isfinite(position):
        raise argparse.ArgumentTypeError(f"{value!r} in {text!r} is not finite")
    return name.strip(), position


def add_lock_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--lock NAME=VALUE`` (repeatable); the parsed value is a list of pairs."""
    parser.add_argument(
        "--lock",
        type=lock_assignment,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="lock a joint at a position in [rad] or [m] (repeatable); a mimic joint follows "
        "the joint it mimics",
    )


def existing_folder(text: str) -> str:
    """argparse type of a folder that must exist (an empty name would be the working
    directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty name is not a folder")
    if not Path(text).expanduser().is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is not an existing folder")
    return text


def add_allow_dir_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--allow-dir DIR`` (repeatable): a folder the paths of ``--config`` may name."""
    parser.add_argument(
        "--allow-dir",
        type=existing_folder,
        action="append",
        default=[],
        metavar="DIR",
        help="a folder the paths in the --config file may point into besides the file's own "
        "folder and the working directory (repeatable)",
    )


# Outputs: checked before the work.


def check_outputs(
    outputs: Sequence[Any], inputs: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The pre-flight check of a command's outputs (:func:`tsmc_pin.outputs.check_outputs`).

    When an output goes to standard output (``--json -``), the command's report goes to
    standard error from here on, so that standard output holds the JSON alone (``main``
    restores ``sys.stdout`` when the command returns).

    Returns:
        Option -> the path to write or the file descriptor of a standard stream.

    Raises:
        OutputError: The first output that cannot be written.
    """

    where = check(outputs, inputs)
    if 1 in where.values():
        sys.stdout.flush()
        sys.stdout = sys.stderr
    return where


def file_states(paths: Sequence[Path]) -> list[tuple[int, ...] | None]:
    """Identity of each file (device, inode, size, mtime), to tell afterwards which changed."""
    states: list[tuple[int, ...] | None] = []
    for path in paths:
        try:
            info = os.stat(path)
        except OSError:
            states.append(None)
        else:
            states.append((info.st_dev, info.st_ino, info.st_size, info.st_mtime_ns))
    return states


# Stop signals: SIGTERM is treated like Ctrl-C.

_received: list[int] = []
#: How many of them a command has handled (saved what was done, see :func:`handled`).
_handled: list[int] = [0]


@contextlib.contextmanager
def stop_signals() -> Iterator[None]:
    """During the block, SIGINT and SIGTERM raise KeyboardInterrupt in the main thread.

    So ``kill``, ``docker stop``, systemd and SLURM stop a command the way Ctrl-C does: what
    was done is saved, workers are stopped, and the exit status says which signal it was
    (:func:`interrupted_status`). A signal that was ignored when the command started (``nohup``)
    stays ignored.
    """
    _received.clear()
    _handled[0] = 0

    def stop(signum: int, frame: Any) -> None:
        _received.append(signum)
        raise KeyboardInterrupt

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for number in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(number) is not signal.SIG_IGN:
                previous[number] = signal.signal(number, stop)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def signals_received() -> int:
    """How many stop signals arrived since the command started (see :func:`interrupted_by`)."""
    return len(_received)


def handled() -> int:
    """Note that the command has handled the stop signals so far (it is saving what was done):
    an error raised from here on is the command's own unless a new signal comes
    (:func:`unhandled_signal`). Returns the number of signals so far, for :func:`interrupted_by`."""
    _handled[0] = len(_received)
    return _handled[0]


def unhandled_signal() -> bool:
    """Whether a stop signal arrived that no command handled: an error raised then is most
    likely library clean-up run while its KeyboardInterrupt unwound."""
    return len(_received) > _handled[0]


def interrupted_by(error: BaseException, since: int) -> bool:
    """Whether ``error`` is the work of a stop signal that arrived after ``since`` signals.

    A KeyboardInterrupt is; so is any other exception raised once a new signal came: library
    clean-up code run while the interrupt unwinds may raise its own error in its place (numpy's
    ``savez`` did: "Can't close the ZIP file while there is an open writing handle").
    """
    return isinstance(error, KeyboardInterrupt) or signals_received() > since


def interrupted_status() -> int:
    """The exit status of an interrupted command: 128 + the first stop signal (130, 143)."""
    return 128 + int(_received[0] if _received else signal.SIGINT)


def stopped_by() -> str:
    """``"interrupted"`` (Ctrl-C) or ``"terminated (SIGTERM)"``, for the messages."""
    if _received and _received[0] == signal.SIGTERM:
        return "terminated (SIGTERM)"
    return "interrupted"
