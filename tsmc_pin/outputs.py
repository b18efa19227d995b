"""Checking every output of a command before the work starts (the pre-flight check).

A command that would compute for minutes and then fail to write its result loses the work, so
each command of the CLI describes what it will write, as :class:`Output` values, and calls
:func:`check_outputs` before its first step. For every file that the outputs would write (the
``.json`` beside a result's ``.npz``, each figure in a ``--plots`` folder, each file of a sweep's
folder) it applies the rule of the writer itself, :func:`tsmc_pin.fileio.check_output_file`, and
across them it refuses

* two outputs that would write the same file (``--json run.json --save run.npz``: the summary
  of ``--save`` is ``run.json`` too), or a file output that is a folder output of another,
* an output that would overwrite one of the command's input files (``--json scenario.toml``).

Nothing is written or created by the check. The same rules apply again when the files are
written (a file can change in between); the check only makes the usual failures happen first.

:func:`check_file_name` is the rule for a name from a file that becomes part of a path (a
sweep's ``name``, which names its default output folder).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._text import printable
from .errors import OutputError, ParameterError
from .fileio import STREAMS, check_output_file

#: What ``-`` stands for: standard output.
STDOUT = "-"
#: Longest name :func:`check_file_name` accepts, in characters (and 4 bytes each at most).
MAX_NAME_LENGTH = 100


@dataclass(frozen=True)
class Output:
    """One output of a command, as the pre-flight check sees it.

    Attributes:
        option: What asks for it, for the messages (``"--json"``).
        path: The path given (None: not asked for; ``"-"``: standard output).
        files: The files it writes: ``(path,)`` for a plain file, the pair of a result, every
            name it may write in a folder. Derived by the constructors below.
        folder: True if ``path`` is a folder that the files go into.
        suffixes: Allowed suffixes of ``path`` (lower case, with the dot); empty: any.
        stream: May go to standard output or standard error (text such as JSON).
    """

    option: str
    path: str | Path | None
    files: tuple[Path, ...] = ()
    folder: bool = False
    suffixes: tuple[str, ...] = ()
    stream: bool = False

    @classmethod
    def file(
        cls,
        option: str,
        path: str | Path | None,
        *,
        suffixes: Sequence[str] = (),
        stream: bool = False,
    ) -> Output:
        """One file (``--json FILE``, ``--html FILE``); ``stream``: ``-`` is standard output."""
        files = () if path is None or os.fspath(path) == STDOUT else (Path(path).expanduser(),)
        return cls(option, path, files, suffixes=tuple(suffixes), stream=stream)

    @classmethod
    def unit(cls, option: str, path: str | Path | None, files: Iterable[str | Path]) -> Output:
        """Several files written together from one path (a result's ``.npz`` and ``.json``)."""
        return cls(option, path, tuple(Path(f).expanduser() for f in files))

    @classmethod
    def directory(cls, option: str, path: str | Path | None, names: Iterable[str]) -> Output:
        """A folder and the names it may write inside (``--plots DIR``, ``sweep --output``)."""
        if path is None:
            return cls(option, None, folder=True)
        folder = Path(path).expanduser()
        return cls(option, path, tuple(folder / name for name in names), folder=True)


def check_outputs(
    outputs: Sequence[Output], inputs: Mapping[str, Any] | None = None
) -> dict[str, Path | int]:
    """Check every output of a command before any work; write nothing.

    Args:
        outputs: What the command will write (entries whose ``path`` is None are skipped).
        inputs: The command's input files by option (``{"--config": path}``); None values
            are skipped. No output may overwrite one of them.

    Returns:
        Option -> where it goes: the path to write, or the file descriptor of a standard
        stream (1 for ``-`` and ``/dev/stdout``, 2 for ``/dev/stderr``).

    Raises:
        OutputError: The first output that cannot be written, naming the option and why.
    """
    claimed: dict[str, str] = {}  # real path (or "<fd N>") -> option
    sources = {
        os.path.realpath(Path(path).expanduser()): option
        for option, path in (inputs or {}).items()
        if path is not None
    }
    where: dict[str, Path | int] = {}
    for output in outputs:
        if output.path is None:
            continue
        try:
            where[output.option] = _check_one(output, claimed, sources)
        except OutputError as err:
            raise OutputError(err.path, f"{err.reason} ({output.option})", err.hint) from None
    return where


def _check_one(output: Output, claimed: dict[str, str], sources: dict[str, str]) -> Path | int:
    assert output.path is not None
    text = os.fspath(output.path)
    if text == STDOUT:
        if not output.stream:
            raise OutputError(text, "only JSON goes to standard output ('-'); give a file name")
        _claim("<fd 1>", text, output, claimed)
        return 1
    if "\x00" in text:
        raise OutputError(text, "the path contains a NUL byte")
    named = Path(text).expanduser()
    if output.folder:
        _check_folder(named)
        _claim(os.path.realpath(named), named, output, claimed)
    elif output.files != (named,):  # a unit: the path given must not be a special file either
        check_output_file(named, create_parents=True)
    stream = None
    for file in output.files:
        target = check_output_file(
            file, suffixes=output.suffixes if not output.folder else (), stream=output.stream
        )
        if target.stream is not None:
            stream = target.stream
            _claim(f"<fd {stream}>", file, output, claimed)
            continue
        real = os.path.realpath(file)
        if real in sources:
            raise OutputError(file, f"it is the input file of {sources[real]}")
        _claim(real, file, output, claimed)
    return stream if stream is not None else named


def _claim(key: str, path: str | Path, output: Output, claimed: dict[str, str]) -> None:
    other = claimed.get(key)
    if other is not None:
        reason = f"{other} writes it too" if other != output.option else "it is written twice"
        raise OutputError(path, reason)
    claimed[key] = output.option


def _check_folder(folder: Path) -> None:
    """``folder`` is a writable folder, or can be created (nothing is created)."""
    if folder.is_symlink() and not folder.exists():
        raise OutputError(
            folder, f"it is a symbolic link to {os.readlink(folder)}, which does not exist"
        )
    try:
        info = folder.stat()
    except (FileNotFoundError, NotADirectoryError):
        try:  # the rule of a new file in it: its missing folders can be created
            check_output_file(folder / "file", create_parents=True)
        except OutputError as err:
            raise OutputError(folder, err.reason, err.hint) from None
        return
    except OSError as err:
        raise OutputError(folder, err.strerror or str(err)) from None
    if not stat.S_ISDIR(info.st_mode):
        kind = "a file" if stat.S_ISREG(info.st_mode) else "a special file"
        raise OutputError(folder, f"it is {kind}, not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(folder, "the folder is not writable")


def check_file_name(name: str, value: Any) -> str:
    """A name from a file that becomes part of a path must be one plain file name.

    Refused, rather than changed: a text that is empty or only spaces, longer than
    :data:`MAX_NAME_LENGTH` characters, ``.`` or ``..``, or that holds a ``/``, a ``\\``, a NUL
    or any other character that :func:`~tsmc_pin._text.printable` would escape (control
    characters, escape sequences, bidi overrides, lone surrogates).

    Args:
        name: What the value is, for the message (``"name"``).
        value: The value read.

    Returns:
        ``value``, when it is allowed.

    Raises:
        ParameterError: If it is not allowed, saying what is.
    """
    allowed = (
        f"a label usable as a file name: at most {MAX_NAME_LENGTH} characters, no '/', '\\', "
        "control or other non-printable characters, not '.' or '..'"
    )
    if not isinstance(value, str):
        raise ParameterError(name, value, "a text (" + allowed + ")")
    if (
        not value.strip()
        or len(value) > MAX_NAME_LENGTH
        or value in (".", "..")
        or "/" in value
        or "\\" in value
        or printable(value) != value
    ):
        raise ParameterError(name, value, allowed)
    return value


def describe(where: Path | int) -> str:
    """Where an output went, for a message: the path, or ``standard output``."""
    if isinstance(where, int):
        return STREAMS.get(where, f"file descriptor {where}")
    return printable(where)
