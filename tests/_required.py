"""Test dependencies that CI must have: locally a test that needs a missing one is skipped,
under CI (``CI`` set, as in ``tests/test_browser.py``) it fails, so that a dependency dropped
from the ``test`` extra cannot turn its tests into silent skips."""

from __future__ import annotations

import os
from types import ModuleType

import pytest


def under_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def missing(message: str) -> None:
    """Skip (locally) or fail (under CI) with ``message``."""
    if under_ci():
        pytest.fail(f"{message}, and under CI it must be (the test extra)", pytrace=False)
    pytest.skip(message)


def require(module: str) -> ModuleType:
    """Import ``module``, or skip / fail as :func:`missing` says."""
    try:
        return __import__(module)
    except ImportError:
        missing(f"{module} is not installed")
        raise  # not reached
