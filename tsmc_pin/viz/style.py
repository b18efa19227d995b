"""How the scene looks: :class:`ViewerStyle`, the root path and the camera's field of view."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ParameterError

if TYPE_CHECKING:
    pass

logger = logging.getLogger(__name__)


#: Root of everything the toolkit draws, under meshcat's ``/meshcat``.
ROOT = "tsmc_pin"

#: Vertical field of view of Meshcat's default camera, in [deg].
CAMERA_FOV_DEG = 75.0


@dataclass(frozen=True)
class ViewerStyle:
    """How the scene looks.

    Attributes:
        ghost_rgba: Colour and opacity of the reference arm, each in [0, 1].
        actual_path_color: Colour of the actual end-effector path, ``0xRRGGBB``.
        desired_path_color: Colour of the desired end-effector path, ``0xRRGGBB``.
        background: ``(top, bottom)`` RGB colours of the background gradient, in [0, 1].
        fill: Fraction of the smaller side of the view the swept volume spans, in (0, 1].
        elevation_deg: Camera elevation above the plane of motion, in [deg].
        azimuth_deg: Camera rotation about the vertical, off the plane's normal, in [deg].
    """

    ghost_rgba: tuple[float, float, float, float] = (0.2, 0.75, 1.0, 0.35)
    actual_path_color: int = 0xD62728
    desired_path_color: int = 0x1F77B4
    background: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.98, 0.98, 0.98),
        (0.78, 0.80, 0.84),
    )
    fill: float = 0.85
    elevation_deg: float = 20.0
    azimuth_deg: float = 25.0

    def __post_init__(self) -> None:
        rgba = np.asarray(self.ghost_rgba, dtype=float)
        if rgba.shape != (4,) or not np.all((rgba >= 0) & (rgba <= 1)):
            raise ParameterError("ghost_rgba", self.ghost_rgba, "4 numbers in [0, 1]")
        for name in ("actual_path_color", "desired_path_color"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 0 <= value <= 0xFFFFFF:
                raise ParameterError(name, value, "an integer 0xRRGGBB")
        colours = np.asarray(self.background, dtype=float)
        if colours.shape != (2, 3) or not np.all((colours >= 0) & (colours <= 1)):
            raise ParameterError("background", self.background, "two RGB triples in [0, 1]")
        if not 0 < self.fill <= 1:
            raise ParameterError("fill", self.fill, "in (0, 1]")
        if not -89 <= self.elevation_deg <= 89:
            raise ParameterError("elevation_deg", self.elevation_deg, "in [-89, 89]")
        if not math.isfinite(self.azimuth_deg):
            raise ParameterError("azimuth_deg", self.azimuth_deg, "a finite angle")
