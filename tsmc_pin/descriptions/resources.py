"""Files shipped with the package: the paper arm's URDF and the example arms."""

from __future__ import annotations

from pathlib import Path


def urdf_dir() -> Path:
    """The folder of the shipped URDFs.

    In an installed wheel it is ``tsmc_pin/urdf``; in a source checkout (editable install) it
    is the repository's top-level ``urdf/`` folder.
    """
    here = Path(__file__).resolve().parent.parent  # the tsmc_pin package
    installed = here / "urdf"
    if installed.is_dir():
        return installed
    return here.parent / "urdf"


#: The shipped URDF of the paper's planar three-link arm (Table I).
PAPER_URDF: Path = urdf_dir() / "planar_3dof.urdf"
