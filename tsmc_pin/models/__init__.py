"""Dynamics models: the interface, Pinocchio on any URDF, and the paper's closed form."""

from .base import DynamicsModel
from .paper_model import PaperModel
from .pinocchio_model import PinocchioModel

__all__ = ["DynamicsModel", "PaperModel", "PinocchioModel"]
