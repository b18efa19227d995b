"""Writing files safely: checked targets, temporary files, renames, and standard streams.

Every file the toolkit writes goes through :func:`atomic_paths` (one or several files published
together) or a helper built on it: :func:`atomic_path`, :func:`atomic_open`, :func:`write_json`,
:func:`write_text`, :func:`save_npz`, :func:`save_figure`.

What a write does with the path it is given (:func:`check_output_file`, which is also the
per-file rule of the pre-flight check of :mod:`tsmc_pin.outputs`):

* **nothing there**: a new file (``0o666`` less the umask), after creating missing folders;
* **a regular file**, or a symbolic link to one (the link is kept and its target replaced, as
  editors do): replaced atomically, keeping its permission bits and, where allowed, its owner.
  Refused if it is read-only: no write permission for us, or no write bit at all (which root
  would otherwise ignore);
* **this process's own standard output or standard error** (``/dev/stdout``, ``/dev/stderr``,
  ``/proc/self/fd/1``, a link to them, the terminal or file they are): written as a stream
  where the caller allows it (text such as JSON), otherwise refused;
* **anything else** is refused with :class:`~tsmc_pin.errors.OutputError` before a byte is
  written: a folder, a FIFO, a device, a socket, a dangling link or a loop of links, a link
  owned by another user in a shared sticky folder such as ``/tmp`` (the rule of Linux's
  ``fs.protected_symlinks``, which a rename does not apply by itself).

The data goes to hidden ``.NAME.XXXXXXXX.tmp`` files beside the targets, flushed to disk, and
is renamed onto them only when every file of the unit was written: an interrupted or failed
write leaves the previous files (or none), never a truncated file or a mix of old and new
files, and no temporary file (a process killed with SIGKILL can leave only hidden ``.tmp``
files). The renames run with SIGINT and SIGTERM held back (delivered right after), and are
rolled back if one of them fails.

Every untrusted file it reads (scenario and sweep TOML, result ``.npz``, CSV) is opened by
:func:`open_input` or :func:`read_input`: regular files only, never blocking, size-capped.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import signal
import stat
import sys
import tempfile
import threading
import zipfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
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

#: The standard streams a text output may name, by file descriptor.
STREAMS = {1: "standard output", 2: "standard error"}

_SPECIAL = (
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


@dataclass(frozen=True)
class OutputTarget:
    """Where a write goes, as :func:`check_output_file` found it.

    Attributes:
        path: The path as given (``~`` expanded).
        file: The file that is created or replaced (a symbolic link resolved to its target),
            or None for a stream.
        stream: The file descriptor of the standard stream ``path`` names (1 or 2), or None.
        mode: Permission bits of the existing file, kept by the write; None for a new file.
        owner: ``(uid, gid)`` of the existing file, kept where allowed; None for a new file.
    """

    path: Path
    file: Path | None = None
    stream: int | None = None
    mode: int | None = None
    owner: tuple[int, int] | None = None

    @property
    def exists(self) -> bool:
        """True if a regular file is there already (and will be replaced)."""
        return self.mode is not None


def check_output_file(
    path: str | Path,
    *,
    suffixes: Sequence[str] = (),
    stream: bool = False,
    create_parents: bool = True,
) -> OutputTarget:
    """Check that ``path`` can be written by the rules of this module; write nothing.

    Args:
        path: The file to write.
        suffixes: Allowed suffixes, lower case with the dot (``(".json",)``); empty: any.
            A stream needs none.
        stream: Accept this process's standard output or error, written as a stream.
        create_parents: Accept missing parent folders (the write creates them).

    Returns:
        The :class:`OutputTarget`: the file to create or replace, or the stream.

    Raises:
        OutputError: If ``path`` cannot be written that way, naming why.
    """
    target = Path(path).expanduser()
    if "\x00" in os.fspath(target):
        raise OutputError(target, "the path contains a NUL byte")
    try:
        info = os.lstat(target)
    except (FileNotFoundError, NotADirectoryError):
        _check_suffix(target, suffixes)
        _check_folder_for(target, create_parents)
        return OutputTarget(target, file=target)
    except OSError as err:  # a name too long, a folder we may not search...
        raise OutputError(target, _why(err)) from None
    file = target
    if stat.S_ISLNK(info.st_mode):
        _check_link_is_ours(target, info)
        try:
            info = os.stat(target)
        except FileNotFoundError:
            raise OutputError(
                target, f"it is a symbolic link to {os.readlink(target)}, which does not exist"
            ) from None
        except OSError as err:  # a loop of links
            reason = f"it is a symbolic link that cannot be followed: {_why(err)}"
            raise OutputError(target, reason) from None
        file = Path(os.path.realpath(target))
    fd = _standard_stream(info)
    if fd is not None:
        if stream:
            return OutputTarget(target, stream=fd)
        raise OutputError(target, f"it is {STREAMS[fd]}; this output can only go to a file")
    if stat.S_ISDIR(info.st_mode):
        raise OutputError(target, "it is a folder")
    if not stat.S_ISREG(info.st_mode):
        kind = next((name for test, name in _SPECIAL if test(info.st_mode)), "a special file")
        raise OutputError(
            target,
            f"it is {kind}, not a regular file",
            hint="write to a regular file" + (", or to standard output with '-'" if stream else ""),
        )
    _check_suffix(target, suffixes)
    mode = stat.S_IMODE(info.st_mode)
    if not mode & 0o222 or not os.access(file, os.W_OK):
        raise OutputError(
            target,
            f"it is read-only (mode {mode:04o})",
            hint="make it writable (chmod u+w) or choose another path",
        )
    if not os.access(file.parent, os.W_OK | os.X_OK):
        raise OutputError(target, f"the folder {file.parent} is not writable")
    return OutputTarget(target, file=file, mode=mode & 0o777, owner=(info.st_uid, info.st_gid))


def _check_suffix(target: Path, suffixes: Sequence[str]) -> None:
    if suffixes and target.suffix.lower() not in suffixes:
        raise OutputError(target, "the file name must end in " + " or ".join(suffixes))


def _check_folder_for(target: Path, create_parents: bool) -> None:
    """The folder of a new file must exist and be writable, or be creatable."""
    parent = target.parent
    ancestor = parent
    while True:
        try:
            info = os.stat(ancestor)
            break
        except (FileNotFoundError, NotADirectoryError):
            if ancestor == ancestor.parent:  # pragma: no cover - the root always exists
                raise OutputError(target, f"the folder {parent} cannot be created") from None
            ancestor = ancestor.parent
        except OSError as err:
            raise OutputError(target, _why(err)) from None
    missing = ancestor != parent
    if not stat.S_ISDIR(info.st_mode):
        if missing:
            raise OutputError(
                target, f"cannot create the folder {parent}: {ancestor} is not a folder"
            )
        raise OutputError(target, f"{parent} is not a folder")
    if missing and not create_parents:
        raise OutputError(
            target,
            f"the folder {parent} does not exist",
            hint="create it first, or choose another path",
        )
    if not os.access(ancestor, os.W_OK | os.X_OK):
        if missing:
            raise OutputError(
                target, f"cannot create the folder {parent}: {ancestor} is not writable"
            )
        raise OutputError(target, f"the folder {parent} is not writable")


def _check_link_is_ours(link: Path, info: os.stat_result) -> None:
    """Refuse a link that another user put in a shared sticky folder (``fs.protected_symlinks``)."""
    try:
        folder = os.stat(link.parent)
    except OSError:  # pragma: no cover - lstat of the link just worked
        return
    shared = folder.st_mode & stat.S_ISVTX and folder.st_mode & stat.S_IWOTH
    if shared and info.st_uid not in (os.geteuid(), folder.st_uid):
        raise OutputError(
            link,
            f"it is a symbolic link owned by another user (uid {info.st_uid}) in the shared "
            f"folder {link.parent}; it is not followed",
            hint="remove the link or choose another path",
        )


def _standard_stream(info: os.stat_result) -> int | None:
    """1 or 2 if ``info`` is the file behind this process's standard output or error.

    For standard error, both descriptor 2 and what ``sys.stderr`` writes to count: while the
    command line captures what native code writes to descriptor 2, ``/dev/stderr`` names the
    capture and ``sys.stderr`` the terminal, and either means standard error.
    """
    for fd in STREAMS:
        for candidate in (fd, _python_stream_fd(fd)):
            if candidate is None:
                continue
            try:
                own = os.fstat(candidate)
            except OSError:
                continue
            if (own.st_dev, own.st_ino) == (info.st_dev, info.st_ino):
                return fd
    return None


def _python_stream_fd(fd: int) -> int | None:
    """For descriptor 2, the descriptor ``sys.stderr`` writes to (the terminal while native
    stderr is captured), if it has one; None otherwise (``sys.stdout`` may stand for stderr
    while a report goes there, so descriptor 1 is taken as it is)."""
    if fd != 2:
        return None
    try:
        return int(sys.stderr.fileno())
    except (AttributeError, OSError, ValueError):
        return None


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back during the block, and deliver them when it ends.

    Only signals with a Python handler are held (Ctrl-C's default one, the CLI's SIGTERM
    handler); outside the main thread, where no signal handler runs, it does nothing. Used for
    the few steps that must not stop halfway: publishing the files of a unit, stopping the
    worker processes of a sweep.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: Any) -> None:
        pending.append(signum)

    previous = {}
    for number in (signal.SIGINT, signal.SIGTERM):
        if callable(signal.getsignal(number)):
            previous[number] = signal.signal(number, hold)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        for signum in dict.fromkeys(pending):  # each signal once, in order
            signal.raise_signal(signum)


@contextlib.contextmanager
def atomic_paths(
    paths: Sequence[str | Path],
    *,
    remove: Iterable[str | Path] = (),
    create_parents: bool = True,
) -> Iterator[list[Path]]:
    """Yield one temporary path per file; rename them all onto the files if the block succeeds.

    The files are one unit: they are published together, or none is (the previous files stay).

    Args:
        paths: The files to write (each checked by :func:`check_output_file`).
        remove: Files of the same unit that are not written this time (an old ``sliding.png``
            beside new figures that have none): removed when the others are published, kept
            otherwise. Only regular files and links are removed.
        create_parents: Create missing parent folders; otherwise refuse them.

    Raises:
        OutputError: If a file cannot be written (before the block runs, when it can tell),
            or writing or renaming fails. If the block raises, nothing is published, the
            temporary files are removed and the exception goes on.
    """
    targets = [check_output_file(path, create_parents=create_parents) for path in paths]
    files = [target.file for target in targets if target.file is not None]
    real = [os.path.realpath(file) for file in files]
    if len(set(real)) != len(real):
        twice = next(file for file, name in zip(files, real) if real.count(name) > 1)
        raise OutputError(twice, "the same file would be written twice")
    stale = [Path(path).expanduser() for path in remove]
    stale = [path for path in stale if _is_file_or_link(path) and os.fspath(path) not in real]
    created: list[Path] = []  # folders made here, removed again if nothing is published
    temps: list[Path] = []
    published = False
    try:
        for target in targets:
            assert target.file is not None
            created += _make_folder(target)
        for target in targets:
            assert target.file is not None
            try:
                handle, name = tempfile.mkstemp(
                    prefix=f".{target.file.name[:100]}.", suffix=".tmp", dir=target.file.parent
                )
            except OSError as err:
                raise OutputError(target.path, _why(err)) from None
            os.close(handle)
            temps.append(Path(name))
        yield list(temps)
        for temp, target in zip(temps, targets):
            _prepare(temp, target)
        _publish(temps, targets, stale)
        published = True
    except OutputError:
        raise
    except OSError as err:
        raise OutputError(_blame(err, temps, targets), _why(err)) from None
    finally:
        for temp in temps:
            with contextlib.suppress(FileNotFoundError):
                temp.unlink()
        if not published:
            for folder in reversed(created):
                with contextlib.suppress(OSError):  # not empty: someone else uses it
                    folder.rmdir()


def _make_folder(target: OutputTarget) -> list[Path]:
    """Create the missing folders of ``target``; return them, outermost first."""
    assert target.file is not None
    missing = []
    folder = target.file.parent
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    try:
        target.file.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(
            target.path, f"cannot create the folder {target.file.parent}: {_why(err)}"
        ) from None
    return missing[::-1]


def _is_file_or_link(path: Path) -> bool:
    try:
        mode = os.lstat(path).st_mode
    except OSError:
        return False
    return stat.S_ISREG(mode) or stat.S_ISLNK(mode)


def _prepare(temp: Path, target: OutputTarget) -> None:
    """Flush ``temp`` to disk and give it the target's owner and mode (or the usual mode)."""
    _flush_to_disk(temp)
    if target.owner is not None:
        info = os.stat(temp)
        if (info.st_uid, info.st_gid) != target.owner:
            with contextlib.suppress(OSError):  # only root may give a file away
                os.chown(temp, *target.owner)
    os.chmod(temp, target.mode if target.mode is not None else _FILE_MODE)


_NO_BACKUP = Path()  # the file existed but could not be kept for a rollback


def _publish(temps: list[Path], targets: list[OutputTarget], stale: list[Path]) -> None:
    """Rename every temporary file onto its target and remove the stale files, or roll back."""
    done: list[tuple[Path, Path | None]] = []  # (file, backup of the previous one, if any)
    removed: list[tuple[Path, Path]] = []
    backups: list[Path] = []
    with deferred_interrupts():
        try:
            for temp, target in zip(temps, targets):
                assert target.file is not None
                backup = _backup(target.file) if target.exists else None
                if backup is not None and backup is not _NO_BACKUP:
                    backups.append(backup)
                os.replace(temp, target.file)
                done.append((target.file, backup))
            for path in stale:
                aside = _hidden_name(path, ".old")
                os.replace(path, aside)
                backups.append(aside)
                removed.append((path, aside))
        except OSError:
            for path, aside in reversed(removed):
                with contextlib.suppress(OSError):
                    os.replace(aside, path)
            for file, backup in reversed(done):
                with contextlib.suppress(OSError):
                    if backup is None:
                        os.unlink(file)
                    elif backup is not _NO_BACKUP:
                        os.replace(backup, file)
            raise
        finally:
            for backup in backups:  # those not moved back by a rollback
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(backup)
        for folder in dict.fromkeys(target.file.parent for target in targets if target.file):
            _flush_to_disk(folder)


def _hidden_name(path: Path, suffix: str) -> Path:
    return path.parent / f".{path.name[:100]}.{secrets.token_hex(4)}{suffix}"


def _backup(file: Path) -> Path:
    """A hard link to ``file`` to restore it from if the publishing fails."""
    for _ in range(10):
        backup = _hidden_name(file, ".old")
        try:
            os.link(file, backup)
            return backup
        except FileExistsError:
            continue
        except OSError:  # a file system without hard links
            break
    return _NO_BACKUP


def _blame(err: OSError, temps: list[Path], targets: list[OutputTarget]) -> Path:
    """The target whose temporary file ``err`` is about (else the first)."""
    for temp, target in zip(temps, targets):
        if err.filename is not None and os.fspath(err.filename) == os.fspath(temp):
            return target.path
    return targets[0].path if targets else Path()


@contextlib.contextmanager
def atomic_path(path: str | Path, *, create_parents: bool = True) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` if the block succeeds.

    Args:
        path: The file to write (see :func:`check_output_file` for what it may be).
        create_parents: Create missing parent folders; otherwise refuse them.

    Raises:
        OutputError: If the folder is missing (without ``create_parents``) or cannot be
            created, is not writable, ``path`` is a folder, a special or read-only file, or
            writing fails. If the block raises, nothing is renamed, the temporary file is
            removed and the exception goes on.
    """
    with atomic_paths([path], create_parents=create_parents) as temps:
        yield temps[0]


def _flush_to_disk(path: Path) -> None:
    """fsync ``path`` (a file or a folder) so a rename never publishes data not on disk."""
    with contextlib.suppress(OSError):  # e.g. a file system without fsync
        descriptor = os.open(path, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


def _why(err: OSError) -> str:
    return err.strerror or str(err) or type(err).__name__


def write_stream(fd: int, data: bytes) -> None:
    """Write ``data`` to file descriptor ``fd`` (a standard stream), after what was printed.

    Raises:
        OutputError: If the stream cannot be written (a closed pipe raises BrokenPipeError).
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    target = _python_stream_fd(fd) if fd in STREAMS else None
    target = fd if target is None else target  # where Python's own stream writes (see above)
    view = memoryview(data)
    try:
        while view:
            view = view[os.write(target, view) :]
    except BrokenPipeError:
        raise
    except OSError as err:
        raise OutputError(STREAMS.get(fd, f"file descriptor {fd}"), _why(err)) from None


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


def json_text(data: Any) -> str:
    """``data`` as indented strict JSON text (see :func:`to_jsonable`), with a final newline.

    Raises:
        TypeError: If ``data`` holds something JSON cannot represent.
    """
    return json.dumps(to_jsonable(data), indent=2, allow_nan=False) + "\n"


def write_json(path: str | Path | int, data: Any) -> Path:
    """Write ``data`` as indented strict JSON: atomically to a file, or to a standard stream.

    Args:
        path: The file; or a standard stream, by file descriptor (1, 2) or by a path that
            names it (``/dev/stdout``, ``/proc/self/fd/2``...).
        data: Anything :func:`to_jsonable` converts.

    Returns:
        The path written.

    Raises:
        OutputError: If the file cannot be written (see :func:`check_output_file`).
        TypeError: If ``data`` holds something JSON cannot represent (nothing is written).
    """
    return write_text(path, json_text(data))


def write_text(path: str | Path | int, text: str) -> Path:
    """Write ``text`` as UTF-8: atomically to a file, or to a standard stream.

    Args:
        path: As for :func:`write_json`.
        text: The text.

    Returns:
        The path written.

    Raises:
        OutputError: If the file cannot be written.
    """
    data = text.encode("utf-8", "backslashreplace")  # lone surrogates of a non-UTF-8 name
    if isinstance(path, int):
        write_stream(path, data)
        return Path(f"/dev/fd/{path}")
    target = check_output_file(path, stream=True)
    if target.stream is not None:
        write_stream(target.stream, data)
        return target.path
    with atomic_path(path) as temp:
        temp.write_bytes(data)
    return Path(path)


def save_npz(path: str | Path, *, compressed: bool = True, **arrays: Any) -> Path:
    """Save arrays to a ``.npz`` archive, atomically. Returns the path written.

    Unlike :func:`numpy.savez`, the name is used as given (no ``.npz`` is appended), and no
    array is pickled: an object array raises numpy's ``ValueError`` (see :func:`write_npz`).

    Args:
        path: The file to write.
        compressed: Use :func:`numpy.savez_compressed` (default) or :func:`numpy.savez`.
        **arrays: The arrays, by name.

    Raises:
        OutputError: If the file cannot be written.
    """
    with atomic_open(path, "wb") as stream:
        write_npz(stream, arrays, compressed=compressed)
    return Path(path)


def write_npz(stream: IO[bytes], arrays: Mapping[str, Any], *, compressed: bool = True) -> None:
    """Write ``arrays`` to ``stream`` as a ``.npz`` archive, as :func:`numpy.savez` does.

    Unlike numpy's, an exception raised while writing, such as the KeyboardInterrupt of a
    second Ctrl-C, comes out as it was: numpy's ``finally: close()`` raises its own ValueError
    ("Can't close the ZIP file while there is an open writing handle") in its place when the
    interrupt lands inside :meth:`zipfile.ZipFile.open`, and the half-written archive's
    ``__del__`` prints a traceback later. Here the archive is abandoned instead: its stream is
    a temporary file that the caller discards (:func:`atomic_open`). No array is pickled.

    Args:
        stream: A binary file open for writing.
        arrays: The arrays, by name (each stored as ``name.npy``).
        compressed: Deflate the members (:func:`numpy.savez_compressed`) or store them.
    """
    method = zipfile.ZIP_DEFLATED if compressed else zipfile.ZIP_STORED
    archive = zipfile.ZipFile(stream, mode="w", compression=method, allowZip64=True)
    try:
        for name, value in arrays.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
    except BaseException:
        # No end records: CPython's ZipFile.close() (and __del__) return at once without fp.
        archive.fp = None
        raise
    archive.close()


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
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # Python 3.10: the same parser, as a package
        import tomli as tomllib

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
