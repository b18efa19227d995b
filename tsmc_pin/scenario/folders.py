"""Where the files a scenario or sweep file names may lie, checked before anything is opened.

A scenario or sweep TOML file is untrusted input, and so are the paths in it (``[model] urdf``,
``package_dirs``, a ``[reference]`` kind's ``path``): one downloaded with an experiment could
name ``~/.ssh/id_rsa`` as its recorded reference, and the first line would come back in an
error message, or ``/home/me/data/secret.csv`` and have it drawn into an exported page. So a
path in a file must lie inside a folder the user chose:

* the file's own folder (``urdf = "robot.urdf"``, ``path = "data/run.csv"``);
* the working directory, when the file lies inside it and it is not the home folder or above
  it (a project's root: the shipped examples name ``../urdf/...`` and are run from the
  repository's root; from ``~`` a file in ``~/Downloads`` must not reach ``~/.ssh``);
* a folder given as ``allowed_dirs`` (``--allow-dir`` on the command line);
* the descriptions tsmc_pin ships (:func:`tsmc_pin.urdf_dir`: public, nothing private there).

A path must be inside one of them both as written (made absolute with ``..`` removed
lexically, :func:`tsmc_pin.descriptions.folders.lexical_path`) and once its symbolic links are
resolved: a downloaded experiment may ship a link ``data -> ~/.ssh`` (a description's meshes
follow the same two checks, :meth:`tsmc_pin.descriptions.folders.MeshFolders.contains`). The path
handed on is the checked one, absolute and normalised, so a worker elsewhere (Dask) opens the
same file.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from ..descriptions.folders import lexical_path
from ..descriptions.resources import urdf_dir
from ..errors import ParameterError

_SHIPPED = " (tsmc_pin's shipped descriptions)"


@dataclass(frozen=True)
class FileFolders:
    """The folders a scenario or sweep file's paths may lie in, and how to resolve them.

    Attributes:
        base: The file's folder: relative paths are relative to it.
        roots: The allowed folders, absolute and lexically normalised.
        checked: Whether paths are checked (False: the Python API's :meth:`from_dict` without
            a file, where the caller wrote the values).
        labels: What each root is, for the message (``" (the file's folder)"``).
    """

    base: Path | None
    roots: tuple[Path, ...] = ()
    checked: bool = False
    labels: tuple[str, ...] = ()

    @classmethod
    def of_file(cls, source: str | Path, allowed_dirs: Iterable[str | Path] = ()) -> FileFolders:
        """The folders of a file the user named: its folder, the working directory (if it
        holds the file and is not the home folder or above it), ``allowed_dirs`` and the shipped
        descriptions."""
        cwd = _working_directory()
        base = Path(source).expanduser().parent
        folder = lexical_path(base)
        if not base.is_absolute():  # as the shell names it, if that is the same folder
            logical = lexical_path(cwd / base)  # (`..` under a linked cwd is not: the system's)
            with contextlib.suppress(OSError):
                if os.path.samefile(logical, folder):
                    folder = logical
        roots = {folder: " (the file's folder)"}
        if _inside(folder, cwd) and not _holds_home(cwd):
            roots.setdefault(cwd, " (the working directory)")
        for allowed in allowed_dirs:
            roots.setdefault(_existing_folder(allowed), "")
        roots.setdefault(lexical_path(urdf_dir()), _SHIPPED)
        return cls(folder, tuple(roots), checked=True, labels=tuple(roots.values()))

    def resolve(self, where: str, value: str) -> str:
        """``value`` relative to the file's folder, absolute and normalised; refused if it
        lies outside the roots, as written or with its links resolved.

        Args:
            where: How the file names the key (``"[model] urdf"``), for the message.
            value: The path as written in the file.

        Raises:
            ParameterError: If the path lies outside every allowed folder.
        """
        path = Path(value).expanduser()
        if self.base is not None and not path.is_absolute():
            path = self.base / path
        if not self.checked:
            return str(path)
        full = lexical_path(path)
        inside = any(_inside(full, root) for root in self.roots)
        real_roots = [Path(os.path.realpath(root)) for root in self.roots]
        # The target as handed on, and as the system would open the name written (`link/..`
        # is the link's target's parent there, not the folder holding the link).
        for real in (Path(os.path.realpath(full)), Path(os.path.realpath(path))):
            if not any(_inside(real, root) for root in real_roots):
                break
        else:
            if inside:
                return str(full)
        names = " or ".join(
            f"{root}{label}"
            for root, label in zip(self.roots, self.labels)
            if label != _SHIPPED  # not where a user's file goes: left out of the message
        )
        through = "" if not inside else f" through a symbolic link, to {real}"
        raise ParameterError(
            where,
            value,
            f"a path inside {names}; it lies outside{through} (not read)",
            hint="move the file there, name its folder with --allow-dir, or run tsmc-pin from "
            "a project folder (not your home folder or above) that holds both",
        )


def _working_directory() -> Path:
    """The working directory as the user's shell names it (``$PWD``, when it is the same
    folder: through a link such as an HPC home on ``/gpfs``), else the physical one."""
    physical = Path.cwd()
    logical = os.environ.get("PWD")
    if logical and os.path.isabs(logical):
        try:
            if os.path.samefile(logical, physical):
                return lexical_path(logical)
        except OSError:
            pass
    return lexical_path(physical)


def _holds_home(folder: Path) -> bool:
    """Whether ``folder`` is the home folder or one above it (``/``, ``/home``), as named or
    with links resolved (a home ``/gpfs/u/me`` reached as ``/home/me``). The home folder is
    ``$HOME`` when it is an absolute path, and the account's otherwise."""
    homes = [os.environ.get("HOME", "")]
    with contextlib.suppress(KeyError, ImportError):
        import pwd

        homes.append(pwd.getpwuid(os.getuid()).pw_dir)
    homes = [home for home in homes if home and os.path.isabs(home)]
    if not homes:
        return folder == Path(folder.anchor)  # no home known: only / holds everything
    real_folder = Path(os.path.realpath(folder))
    for home in homes:
        named = lexical_path(home)
        if _inside(named, folder) or _inside(Path(os.path.realpath(named)), real_folder):
            return True
    return False


def _existing_folder(value: str | Path) -> Path:
    """An allowed folder as the user names it: an existing folder, not an empty name (which
    would be the working directory).

    Raises:
        ParameterError: If it is empty, missing or not a folder.
    """
    if not str(value).strip() or not Path(value).expanduser().is_dir():
        raise ParameterError("allowed_dirs", str(value), "an existing folder")
    return lexical_path(value)


def _inside(candidate: Path, root: Path) -> bool:
    return candidate == root or root in candidate.parents


__all__ = ["FileFolders"]
