"""Writing files atomically: a temporary file in the same folder, then a rename.

An interrupted run never leaves a truncated JSON, NPZ, PNG or HTML file behind: either the old
file (or none) is there, or the complete new one. The temporary file is a hidden
``.NAME.XXXXXXXX.tmp`` next to the target; it is removed whatever happens in the block (an
exception, Ctrl-C), its data is flushed to disk before the rename, and the final file gets the
usual permissions (``0o666`` less the umask), not the private ones of a temporary file.

Every file the toolkit writes goes through :func:`atomic_path` or one of the helpers built on
it: :func:`atomic_open`, :func:`write_json`, :func:`write_text`, :func:`save_npz`,
:func:`save_figure`.

Every untrusted file it reads (scenario and sweep TOML, result ``.npz``, CSV) is opened by
:func:`open_input` or :func:`read_input`: regular files only, never blocking, size-capped.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from .bounds import format_bytes
from .errors import InputError, OutputError


def _umask() -> int:
    """The process umask (read by setting and restoring it once)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_path(path: str | Path, *, create_parents: bool = True) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` if the block succeeds.

    Args:
        path: The file to write.
        create_parents: Create missing parent folders; otherwise refuse them.

    Raises:
        OutputError: If the folder is missing (without ``create_parents``) or cannot be
            created, is not writable, ``path`` is a folder, or writing fails. If the block
            raises, nothing is renamed, the temporary file is removed and the exception goes on.
    """
    target = Path(path).expanduser()
    if target.is_dir():
        raise OutputError(target, "it is a folder")
    parent = target.parent
    if not parent.exists():
        if not create_parents:
            raise OutputError(
                target,
                f"the folder {parent} does not exist",
                hint="create it first, or choose another path",
            )
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OutputError(target, f"cannot create the folder {parent}: {_why(err)}") from None
    elif not parent.is_dir():
        raise OutputError(target, f"{parent} is not a folder")
    try:
        handle, temp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent)
    except OSError as err:
        raise OutputError(target, _why(err)) from None
    os.close(handle)
    temp = Path(temp_name)
    try:
        yield temp
        _flush_to_disk(temp)
        os.chmod(temp, _FILE_MODE)
        os.replace(temp, target)
    except OutputError:
        raise
    except OSError as err:
        raise OutputError(target, _why(err)) from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            temp.unlink()


def _flush_to_disk(path: Path) -> None:
    """fsync ``path`` so the rename never publishes a file whose data is not on disk."""
    with contextlib.suppress(OSError):  # e.g. a file system without fsync
        descriptor = os.open(path, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


def _why(err: OSError) -> str:
    return err.strerror or str(err) or type(err).__name__


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file for writing; it replaces ``path`` when the block succeeds.

    Args:
        path: The file to write.
        mode: ``"w"`` or ``"wb"`` (the file is always new).
        **kwargs: Passed to :func:`open` (``encoding=...``).

    Raises:
        OutputError: As :func:`atomic_path`.
    """
    if "w" not in mode:
        raise ValueError(f"atomic_open writes a new file: mode {mode!r} needs 'w'")
    with atomic_path(path) as temp, open(temp, mode, **kwargs) as stream:
        yield stream


def to_jsonable(value: Any) -> Any:
    """Convert numpy scalars and arrays (and nested containers of them) to JSON types.

    Non-finite floats become ``None`` so the output is strict JSON.
    """
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return number if math.isfinite(number) else None
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented strict JSON, atomically. Returns the path written.

    Raises:
        OutputError: If the file cannot be written.
        TypeError: If ``data`` holds something JSON cannot represent (nothing is written).
    """
    text = json.dumps(to_jsonable(data), indent=2, allow_nan=False) + "\n"
    with atomic_open(path, "w", encoding="utf-8") as stream:
        stream.write(text)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` as UTF-8, atomically (HTML pages, CSV tables). Returns the path.

    Raises:
        OutputError: If the file cannot be written.
    """
    with atomic_open(path, "w", encoding="utf-8") as stream:
        stream.write(text)
    return Path(path)


def save_npz(path: str | Path, *, compressed: bool = True, **arrays: Any) -> Path:
    """Save arrays to a ``.npz`` archive, atomically. Returns the path written.

    Unlike :func:`numpy.savez`, the name is used as given (no ``.npz`` is appended).

    Args:
        path: The file to write.
        compressed: Use :func:`numpy.savez_compressed` (default) or :func:`numpy.savez`.
        **arrays: The arrays, by name.

    Raises:
        OutputError: If the file cannot be written.
    """
    save = np.savez_compressed if compressed else np.savez
    with atomic_open(path, "wb") as stream:
        save(stream, **arrays)
    return Path(path)


def save_figure(figure: Any, path: str | Path, **kwargs: Any) -> Path:
    """Save a matplotlib figure, atomically; the format comes from the suffix of ``path``.

    Args:
        figure: A :class:`matplotlib.figure.Figure`.
        path: The file to write (``.png``, ``.svg``, ``.pdf``, ...).
        **kwargs: Passed to :meth:`~matplotlib.figure.Figure.savefig` (``dpi=...``).

    Raises:
        OutputError: If the suffix is not an image format or the file cannot be written.
    """
    target = Path(path)
    image_format = kwargs.pop("format", None) or target.suffix.lstrip(".").lower()
    supported = figure.canvas.get_supported_filetypes()
    if image_format not in supported:
        raise OutputError(
            target,
            f"cannot tell the image format from the suffix {target.suffix!r}",
            hint="use one of " + ", ".join(f".{name}" for name in sorted(supported)),
        )
    with atomic_open(target, "wb") as stream:
        figure.savefig(stream, format=image_format, **kwargs)
    return target


# Reading untrusted input files.

#: Largest scenario or sweep TOML file, in bytes (the shipped examples are below 2 kB).
MAX_TOML_BYTES = 1 << 20
#: Deepest nesting of arrays and tables in a TOML file (a scenario needs 3 levels).
MAX_TOML_DEPTH = 16

_FILE_KINDS = (
    (stat.S_ISDIR, "a folder", ""),
    (stat.S_ISFIFO, "a FIFO", " (reading it could block forever)"),
    (stat.S_ISCHR, "a character device", ""),
    (stat.S_ISBLK, "a block device", ""),
    (stat.S_ISSOCK, "a socket", ""),
)


@contextlib.contextmanager
def open_input(path: str | Path, *, what: str, max_bytes: int) -> Iterator[IO[bytes]]:
    """Open an untrusted input file for binary reading, refusing what could block or exhaust.

    Every reader of a file the user names (scenario and sweep TOML, result ``.npz``, CSV)
    opens it through here. Only a regular file is accepted (a FIFO would block forever, a
    device such as ``/dev/zero`` never ends), it is opened without blocking (``O_NONBLOCK``:
    opening a FIFO does not wait for a writer), and its size is checked before anything is
    read. Symbolic links are followed.

    Args:
        path: The file.
        what: What the file is, for the messages (``"TOML file"``, ``"result file"``).
        max_bytes: Largest accepted size, in bytes.

    Raises:
        InputError: If the file is missing, not a regular file, unreadable or larger than
            ``max_bytes``.
    """
    source = Path(path).expanduser()
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    try:
        descriptor = os.open(source, flags)
    except FileNotFoundError:
        raise InputError(source, "no such file") from None
    except (OSError, ValueError) as err:  # ValueError: a NUL byte in the path
        raise InputError(source, _input_why(err)) from None
    try:
        info = os.fstat(descriptor)
        for test, kind, why in _FILE_KINDS:
            if test(info.st_mode):
                raise InputError(source, f"it is {kind}, not a regular {what}{why}")
        if not stat.S_ISREG(info.st_mode):  # pragma: no cover - every kind is listed above
            raise InputError(source, f"not a regular {what}")
        if info.st_size > max_bytes:
            raise InputError(
                source,
                f"the file is {format_bytes(info.st_size)}, more than the limit of "
                f"{format_bytes(max_bytes)} for a {what}",
            )
        stream = os.fdopen(descriptor, "rb")
    except BaseException:
        os.close(descriptor)
        raise
    with stream:
        yield stream


def read_input(path: str | Path, *, what: str, max_bytes: int) -> bytes:
    """The bytes of an untrusted input file, at most ``max_bytes`` (see :func:`open_input`).

    The limit holds even for a file that grows while it is read or whose size the system
    does not report (``/proc`` files).

    Raises:
        InputError: As :func:`open_input`, or if more than ``max_bytes`` can be read.
    """
    with open_input(path, what=what, max_bytes=max_bytes) as stream:
        try:
            data = stream.read(max_bytes + 1)
        except OSError as err:
            raise InputError(Path(path).expanduser(), _input_why(err)) from None
    if len(data) > max_bytes:
        raise InputError(
            Path(path).expanduser(),
            f"the file is larger than the limit of {format_bytes(max_bytes)} for a {what}",
        )
    return data


def _input_why(err: OSError | ValueError) -> str:
    if isinstance(err, PermissionError):
        return "permission denied"
    if isinstance(err, OSError):
        return err.strerror or str(err) or type(err).__name__
    return str(err)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read an untrusted TOML file (scenario or sweep configuration).

    The file goes through :func:`read_input` (a regular file of at most
    :data:`MAX_TOML_BYTES`), must be UTF-8 and valid TOML nested at most
    :data:`MAX_TOML_DEPTH` levels deep.

    Args:
        path: The file.

    Raises:
        InputError: If the file is missing, not a regular file, too large, not UTF-8, not
            valid TOML or nested too deeply.
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10: the same parser, as a package
        import tomli as tomllib  # type: ignore[no-redef]

    source = Path(path).expanduser()
    data = read_input(source, what="TOML file", max_bytes=MAX_TOML_BYTES)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(source, f"not UTF-8 text (byte {err.start})") from None
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(source, f"not valid TOML: {err}") from None
    except RecursionError:
        raise InputError(
            source, f"arrays or tables nested too deeply (the limit is {MAX_TOML_DEPTH} levels)"
        ) from None
    depth = nesting_depth(document)
    if depth > MAX_TOML_DEPTH:
        raise InputError(
            source,
            f"arrays or tables nested {depth} levels deep, more than the limit of {MAX_TOML_DEPTH}",
        )
    return document


def nesting_depth(value: Any) -> int:
    """How deeply lists and dicts nest in ``value`` (a scalar: 0), without recursion."""
    deepest = 0
    stack = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        deepest = max(deepest, depth + 1)
        stack.extend((child, depth + 1) for child in children)
    return deepest
