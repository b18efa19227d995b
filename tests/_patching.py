"""Replacing a package function for a test, wherever the package holds it.

Every module imports what it needs at its top (``from ..simulation import simulate``), so each
importer holds its own reference: patching the defining module alone would leave the callers
on the original. :func:`replace_everywhere` patches every binding of the object in
``tsmc_pin``'s loaded modules, after loading the command-line modules that ``main`` would load
during the test (one loaded then would keep the replacement after the test).
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType

import pytest


def replace_everywhere(
    monkeypatch: pytest.MonkeyPatch, module: ModuleType, name: str, replacement: object
) -> None:
    """Set ``module.name`` to ``replacement`` and every other module-level binding of the
    same object in the loaded ``tsmc_pin`` modules, undone at the test's end."""
    from tsmc_pin import cli

    for command in cli.SUBCOMMANDS:  # imported by main() on first use
        importlib.import_module(f"tsmc_pin.cli.{command}")
    original = getattr(module, name)
    monkeypatch.setattr(module, name, replacement)
    for loaded in list(sys.modules.values()):
        if not isinstance(loaded, ModuleType) or not loaded.__name__.startswith("tsmc_pin"):
            continue
        for attribute, value in list(vars(loaded).items()):
            if value is original:
                monkeypatch.setattr(loaded, attribute, replacement)
