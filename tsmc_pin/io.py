"""Writing files atomically: a temporary file in the same folder, then a rename.

An interrupted run never leaves a truncated JSON, NPZ, PNG or HTML file behind: either the old
file (or none) is there, or the complete new one. The temporary file is a hidden
``.NAME.XXXXXXXX.tmp`` next to the target; it is removed whatever happens in the block (an
exception, Ctrl-C), its data is flushed to disk before the rename, and the final file gets the
usual permissions (``0o666`` less the umask), not the private ones of a temporary file.

Every file the toolkit writes goes through :func:`atomic_path` or one of the helpers built on
it: :func:`atomic_open`, :func:`write_json`, :func:`write_text`, :func:`save_npz`,
:func:`save_figure`.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from .errors import OutputError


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


def read_toml(path: str | Path, name: str = "config") -> dict[str, Any]:
    """Read a TOML file (scenario or sweep configuration).

    Args:
        path: The file.
        name: What the file is, for the error message (``"config"``).

    Raises:
        ParameterError: If the file is missing, unreadable or not valid TOML.
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10: the same parser, as a package
        import tomli as tomllib  # type: ignore[no-redef]

    from .errors import ParameterError

    source = Path(path).expanduser()
    try:
        with open(source, "rb") as stream:
            return tomllib.load(stream)
    except FileNotFoundError:
        raise ParameterError(name, str(source), "an existing TOML file") from None
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ParameterError(name, str(source), f"a readable TOML file ({err})") from None
