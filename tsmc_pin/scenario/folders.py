"""Where the files a scenario or sweep file names may lie, checked before anything is opened.

A scenario or sweep TOML file is untrusted input, and so are the paths in it (``[model] urdf``,
``package_dirs``, a ``[reference]`` kind's ``path``): one downloaded with an experiment could
name ``~/.ssh/id_rsa`` as its recorded reference, and the first line would come back in an
error message, or ``/home/me/data/secret.csv`` and have it drawn into an exported page. So a
path in a file must lie inside a folder the user chose:

* the file's own folder (``urdf = "robot.urdf"``, ``path = "data/run.csv"``),
* the working directory, the folder the user runs the command in (the shipped examples name
  ``../urdf/...`` and are run from the repository's root),
* a folder given as ``allowed_dirs`` (the Python API).

Containment is decided on the name made absolute with ``..`` removed lexically
(:func:`tsmc_pin.descriptions.folders.lexical_path`), not on the target of a symbolic link: as
for a description's meshes, the user's folders are trusted, their links included.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from ..descriptions.folders import lexical_path
from ..errors import ParameterError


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
        """The folders of a file the user named: its folder, the working directory and
        ``allowed_dirs``."""
        base = Path(source).expanduser().parent
        roots = {lexical_path(folder): "" for folder in allowed_dirs}
        roots[lexical_path(Path.cwd())] = " (the working directory)"
        roots[lexical_path(base)] = " (the file's folder)"
        return cls(
            base, tuple(reversed(roots)), checked=True, labels=tuple(reversed(roots.values()))
        )

    def resolve(self, where: str, value: str) -> str:
        """``value`` relative to the file's folder, refused if it lies outside the roots.

        Args:
            where: How the file names the key (``"[model] urdf"``), for the message.
            value: The path as written in the file.

        Raises:
            ParameterError: If the path lies outside every allowed folder.
        """
        path = Path(value).expanduser()
        if self.base is not None and not path.is_absolute():
            path = self.base / path
        if self.checked:
            full = lexical_path(path)
            if not any(full == root or root in full.parents for root in self.roots):
                names = [f"{root}{label}" for root, label in zip(self.roots, self.labels)]
                raise ParameterError(
                    where,
                    value,
                    f"a path inside {' or '.join(names)}; it lies outside (not read)",
                    hint="move the file there, run tsmc-pin from a folder that holds both, or "
                    "name its folder with --allow-dir",
                )
        return str(path)


__all__ = ["FileFolders"]
