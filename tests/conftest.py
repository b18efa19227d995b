"""Shared fixtures: the paper arm as a Pinocchio model and as the closed form."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest
from _chromium import pytest_sessionfinish  # noqa: F401  (a hook: no browser outlives the run)

import tsmc_pin as tp

# A shell starts a background job with SIGINT ignored, and an ignored signal stays ignored in
# every process started from it: the tests that press Ctrl-C on a child would then see it
# shrugged off. Catching it here gives the children the default action again (exec resets a
# caught signal to default).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# The tests run the shipped examples as the README does, from the repository's root: a
# scenario file's paths (`../urdf/...`) may point into the working directory only when it
# holds the file (tsmc_pin.scenario.folders). So `pytest /path/to/tests` works from anywhere.
REPOSITORY = Path(__file__).resolve().parents[1]
os.chdir(REPOSITORY)
os.environ["PWD"] = str(REPOSITORY)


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
