"""Shared fixtures: the paper arm as a Pinocchio model and as the closed form."""

from __future__ import annotations

import numpy as np
import pytest
from _chromium import pytest_sessionfinish  # noqa: F401  (a hook: no browser outlives the run)

import tsmc_pin as tp


@pytest.fixture(scope="session")
def paper_pinocchio() -> tp.PinocchioModel:
    """The shipped paper URDF, loaded by Pinocchio."""
    return tp.PinocchioModel.from_urdf(tp.PAPER_URDF)


@pytest.fixture(scope="session")
def paper_closed_form() -> tp.PaperModel:
    """The corrected closed form of eq. (19) with Table I."""
    return tp.PaperModel("corrected")


@pytest.fixture()
def rng() -> np.random.Generator:
    """A seeded generator, new for each test."""
    return np.random.default_rng(20261213)
