"""Writing files atomically: a temporary file in the same folder, then a rename.

An interrupted run never leaves a truncated JSON, NPZ, PNG or HTML file behind: either the old
file (or none) is there, or the complete new one.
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


@contextlib.contextmanager
def atomic_path(path: str | Path, *, create_parents: bool = True) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` if the block succeeds.

    Args:
        path: The file to write.
        create_parents: Create missing parent folders; otherwise refuse them.

    Raises:
        OutputError: If the folder is missing (without ``create_parents``), not writable, or
            ``path`` is a folder.
    """
    target = Path(path).expanduser()
    if target.is_dir():
        raise OutputError(target, "it is a folder")
    parent = target.parent
    if not parent.exists():
        if not create_parents:
            raise OutputError(target, f"the folder {parent} does not exist")
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OutputError(target, f"cannot create {parent}: {err.strerror}") from None
    try:
        handle, temp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent)
    except OSError as err:
        raise OutputError(target, err.strerror or str(err)) from None
    os.close(handle)
    temp = Path(temp_name)
    try:
        yield temp
        os.replace(temp, target)
    except OSError as err:
        raise OutputError(target, err.strerror or str(err)) from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            temp.unlink()


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file for writing; it replaces ``path`` when the block succeeds."""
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
    """Write ``data`` as indented strict JSON, atomically. Returns the path written."""
    text = json.dumps(to_jsonable(data), indent=2, allow_nan=False) + "\n"
    with atomic_open(path, "w", encoding="utf-8") as stream:
        stream.write(text)
    return Path(path)
