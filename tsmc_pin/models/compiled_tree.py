r"""Compiled rigid-body dynamics of many samples of one arm: ABA, RNEA and their RK4 step.

A lockstep batch (:mod:`tsmc_pin.simulation.lockstep`) advances hundreds of samples of one
closed loop together. Pinocchio's ABA is the exact reference, but every call from Python
costs ~0.4 µs besides its arithmetic, and in a batch its calls were 70-77 % of a step
(docs/performance.md). This module evaluates the same algorithms for every row of a batch in
one compiled call (numba), from the arrays of a :class:`pinocchio.Model`:

* :func:`tree_of` reads the kinematic tree (parents, joint axes, joint placements, gravity)
  and :func:`bodies_of` the inertias and armature of one or many plants of that tree;
* the kernels (:func:`kernels`) are Featherstone's articulated-body algorithm and the
  recursive Newton-Euler algorithm in the **world frame** (the convention
  ``pin.aba(..., WORLD)`` and ``pin.abaInParallel`` use), on rows of samples, each row on
  its own plant, and the classical RK4 step with the torque held, all four stages and the
  combination in one call;
* each row's numbers are computed by the same operations wherever it sits in the batch
  (no fast-math, so no reassociation), so a sample's result does not depend on the batch.

They are not Pinocchio's operations in Pinocchio's order: a row agrees with ``pin.aba`` to
rounding (``tests/test_compiled_tree.py``: 1e-13 relative on random states of the paper arm,
the Panda-like arm, example-robot-data's arms and generated chains with prismatic and
unaligned joints), and a 10 s closed-loop run with :func:`~tsmc_pin.simulate` to about 1e-13
(``tests/test_lockstep.py`` holds it to the issue's 1e-12).

Supported: every joint revolute or prismatic, about any axis (``JointModelRX`` .. ``RZ``,
``RevoluteUnaligned``, ``PX`` .. ``PZ``, ``PrismaticUnaligned``), any tree, armature.
:func:`tree_of` says why anything else is not (continuous, spherical, free-flyer, mimic
joints, ...), and the batch then keeps Pinocchio's ABA.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .._jit import enabled as jit_enabled
from .base import FloatArray

logger = logging.getLogger(__name__)

__all__ = ["Tree", "bodies_of", "kernels", "tree_of", "unsupported"]

#: Joint kinds of the kernels: 0 revolute, 1 prismatic.
REVOLUTE, PRISMATIC = 0, 1
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
#: One body's parameters: mass, centre of mass (3, in the joint frame), rotational inertia
#: about the centre of mass (3 x 3, row by row).
BODY_SIZE = 13


@dataclass(frozen=True, eq=False)
class Tree:
    """The kinematic tree of an arm of one-degree-of-freedom joints, as the kernels take it.

    Joint ``i`` (0-based, Pinocchio's joint ``i + 1``) moves velocity coordinate ``i``.

    Attributes:
        parents: ``(nj,)`` the parent joint of each joint, -1 for the universe.
        kinds: ``(nj,)`` :data:`REVOLUTE` or :data:`PRISMATIC`.
        axes: ``(nj, 3)`` unit axis of each joint, in its own frame.
        rotations: ``(nj, 3, 3)`` rotation of each joint's placement in its parent's frame.
        translations: ``(nj, 3)`` translation of that placement.
        gravity: ``(3,)`` the model's gravity (linear part).
    """

    parents: np.ndarray
    kinds: np.ndarray
    axes: FloatArray
    rotations: FloatArray
    translations: FloatArray
    gravity: FloatArray

    @property
    def nv(self) -> int:
        return len(self.parents)

    def arrays(self) -> tuple[Any, ...]:
        """The arrays in the kernels' argument order."""
        return (
            self.parents, self.kinds, self.axes, self.rotations, self.translations, self.gravity
        )  # fmt: skip


def unsupported(model: pin.Model) -> str | None:
    """Why the kernels cannot evaluate ``model``, or None if they can."""
    if model.njoints < 2:
        return "the model has no joint"
    if model.nq != model.nv or model.nv != model.njoints - 1:
        return "not every joint is one revolute or prismatic degree of freedom"
    for j in range(1, model.njoints):
        joint = model.joints[j]
        name = joint.shortname()
        if _kind_axis(joint) is None:
            return f"joint {model.names[j]!r} is a {name}"
        if joint.idx_v != j - 1 or joint.idx_q != j - 1:
            return f"joint {model.names[j]!r} is not at velocity index {j - 1}"
        if model.parents[j] >= j:
            return f"joint {model.names[j]!r} comes before its parent"
    return None


def _kind_axis(joint: Any) -> tuple[int, tuple[float, float, float]] | None:
    name = joint.shortname()
    for prefix, kind in (("JointModelR", REVOLUTE), ("JointModelP", PRISMATIC)):
        tail = name[len(prefix) :] if name.startswith(prefix) else None
        if tail in _AXES:
            return kind, _AXES[tail]
    if name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        axis = np.asarray(joint.extract().axis, dtype=np.float64)
        kind = REVOLUTE if "Revolute" in name else PRISMATIC
        return kind, (float(axis[0]), float(axis[1]), float(axis[2]))
    return None


def tree_of(model: pin.Model) -> Tree:
    """The tree of ``model`` (see :func:`unsupported` for what it must be).

    Raises:
        ValueError: If the kernels cannot evaluate the model (the message says why).
    """
    reason = unsupported(model)
    if reason is not None:
        raise ValueError(reason)
    nv = model.nv
    kinds = np.empty(nv, dtype=np.int64)
    axes = np.empty((nv, 3))
    rotations = np.empty((nv, 3, 3))
    translations = np.empty((nv, 3))
    for j in range(1, model.njoints):
        kind_axis = _kind_axis(model.joints[j])
        assert kind_axis is not None
        kinds[j - 1], axes[j - 1] = kind_axis
        rotations[j - 1] = model.jointPlacements[j].rotation
        translations[j - 1] = model.jointPlacements[j].translation
    parents = np.array([model.parents[j] - 1 for j in range(1, model.njoints)], dtype=np.int64)
    gravity = np.array(model.gravity.linear, dtype=np.float64)
    return Tree(parents, kinds, axes, rotations, translations, gravity)


def bodies_of(models: Sequence[pin.Model]) -> tuple[FloatArray, FloatArray]:
    """The inertias ``(plants, nv, 13)`` and armatures ``(plants, nv)`` of ``models``, one
    plant each (all of one tree)."""
    nv = models[0].nv
    bodies = np.empty((len(models), nv, BODY_SIZE))
    armature = np.empty((len(models), nv))
    for p, model in enumerate(models):
        for j in range(1, model.njoints):
            inertia = model.inertias[j]
            bodies[p, j - 1, 0] = inertia.mass
            bodies[p, j - 1, 1:4] = inertia.lever
            bodies[p, j - 1, 4:] = np.asarray(inertia.inertia).reshape(9)
        armature[p] = np.asarray(model.armature, dtype=np.float64)
    return bodies, armature


# ---------------------------------------------------------------------------------------------
# The kernels, compiled on first use (and cached on disk by numba).

_kernels: dict[str, Callable[..., None]] | None = None
_failed = False


def kernels(jit: bool | None = None) -> dict[str, Callable[..., None]] | None:
    """The compiled kernels by name, or None without numba (or with ``TSMC_PIN_JIT=0``, or
    ``jit=False``):

    * ``forward(tree..., bodies, armature, plant, q, v, tau, out)``: ABA of every row ``r``
      of ``(rows, nv)`` arrays on plant ``plant[r]`` of ``bodies`` and ``armature``
      (:func:`bodies_of`);
    * ``inverse(tree..., bodies, armature, plant, q, v, a, out)``: RNEA (armature included);
    * ``rk4(tree..., bodies, armature, plant, x, u1, u2, u4, h)``: one RK4 step of every row of
      ``x = (q, v)`` ``(rows, 2 nv)`` in place, the torque ``u1`` at the step's start, ``u2``
      at its middle (stages 2 and 3), ``u4`` at its end;
    * ``euler(tree..., bodies, armature, plant, x, u, h)``: one semi-implicit Euler step in place.

    ``tree...`` is :meth:`Tree.arrays`. Rows may be strided views (unit column stride).
    """
    global _kernels, _failed
    if not jit_enabled(jit):
        return None
    if _kernels is not None or _failed:
        return _kernels
    try:
        _kernels = _compile()
    except Exception as err:  # numba cannot compile here: Pinocchio's ABA stays
        _failed = True
        logger.debug("compiled tree dynamics unavailable (%s)", err)
    return _kernels


def _compile() -> dict[str, Callable[..., None]]:
    from . import _tree_kernels

    return dict(_tree_kernels.KERNELS)
