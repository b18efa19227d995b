"""Shared helpers of the tests/test_references_*.py files: the arm, finite differences."""

from __future__ import annotations

import functools

import numpy as np

import tsmc_pin as tp

PANDA = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
#: A comfortable pose of the Panda-like arm (tool pointing down, elbow bent).
READY = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


@functools.lru_cache(maxsize=1)
def panda() -> tp.PinocchioModel:
    return tp.PinocchioModel.from_urdf(PANDA)


def finite_difference_gaps(reference, times, h: float = 1e-5) -> tuple[float, float]:
    """Largest |central difference of x - v| and |of v - a| at ``times``, each relative to
    the largest |v| and |a| (so the bound means the same on every kind)."""
    xp, vp, _ = reference.sample(times + h)
    xm, vm, _ = reference.sample(times - h)
    _, v, a = reference.sample(times)
    dv = np.abs((xp - xm) / (2 * h) - v).max() / max(np.abs(v).max(), 1e-12)
    da = np.abs((vp - vm) / (2 * h) - a).max() / max(np.abs(a).max(), 1e-12)
    return float(dv), float(da)
