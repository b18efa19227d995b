"""Optional compiled control laws (numba) for the simulator's hot loop.

With numba installed, the built-in laws (``InverseDynamicsController._bind``) compute their
arithmetic in one compiled call instead of a dozen numpy calls (each numpy call costs ~0.3 us
whatever the array size, which dominates on small arms). The compiled laws evaluate the same
formulas, joint by joint; ``x ** p`` goes through LLVM's ``pow`` instead of numpy's, so a result
may differ from the numpy kernels in the last bit (about 1e-16 relative) -- not between runs on
the same installation. Set the environment variable ``TSMC_PIN_JIT=0`` to use the numpy kernels.

numba is imported (and the laws compiled, or loaded from numba's cache) on first use only, so
``import tsmc_pin`` stays fast and numba stays optional.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from typing import Any

logger = logging.getLogger(__name__)

_laws: dict[str, Callable[..., None]] | None = None
_failed = False


def enabled(jit: bool | None = None) -> bool:
    """Whether compiled laws are used: ``jit`` if given, else unless ``TSMC_PIN_JIT=0``."""
    if jit is not None:
        return bool(jit) and laws() is not None
    if os.environ.get("TSMC_PIN_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    return laws() is not None


def laws() -> dict[str, Callable[..., Any]] | None:
    """The compiled functions by name (``"tsm"``, ``"ctc"``: control laws;
    ``"paper_inverse"``: the closed form's inverse dynamics; each with a ``"..._rows"`` twin for
    a batch of samples, see :mod:`tsmc_pin.simulation.lockstep`), or None without numba."""
    global _laws, _failed
    if _laws is not None or _failed:
        return _laws
    try:
        _laws = _compile()
    except Exception as err:  # no numba, or it cannot compile here: use numpy
        _failed = True
        logger.debug("compiled control laws unavailable (%s); using numpy kernels", err)
    return _laws


def _compile() -> dict[str, Callable[..., None]]:
    from . import _jit_kernels

    return dict(_jit_kernels.LAWS)
