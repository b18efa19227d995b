"""The plants of a lockstep batch: ABA for many samples in few calls.

* :class:`CompiledForward` (the default with numba): the compiled ABA of
  :mod:`tsmc_pin.models.compiled_tree` on every row, each on its own plant or on a shared one,
  and the whole RK4 (or Euler) step of every row in one call. Equal to Pinocchio's ABA to
  rounding (not bit for bit), and each row's numbers do not depend on the batch.

Pinocchio's own ABA, bit for bit a single run's (``dynamics="pinocchio"``, or without
numba):

* :class:`StackedForward`: every sample its own inertias (a Monte Carlo over the masses). The
  arms of a chunk of samples hang side by side from the universe of one Pinocchio model, each
  with its own joint models, placements and inertias, so one ABA call advances the whole
  chunk. The tree is block-diagonal: each copy's recursions are the operations of its own
  arm's ABA, the same numbers bit for bit, and a non-finite state in one copy never reaches
  another. The inertias are *assigned* (``appendBodyToJoint`` would add them to a zero
  inertia and round the lever).
* :class:`PooledForward`: one plant for every sample (noise seeds, gain grids, initial
  states): ``pin.abaInParallel`` on one thread, which is ``pin.aba`` in the world convention on
  every column.

A :class:`pinocchio.Data` holds four ``nv^3`` tensors (second-order derivatives): a model of
300 paper arms would ask for 23 GB. Chunks are therefore at most :data:`CHUNK_DOFS` degrees of
freedom, and every chunk of one size shares one Data (ABA keeps no state between calls).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ..models import compiled_tree
from ..models.base import FloatArray
from ..models.pinocchio_model import ABA_CONVENTION

#: Largest number of degrees of freedom of one stacked model: a Data of 96 DOF holds 28 MB of
#: second-order tensors; per arm, ABA on 48 DOF costs 3-6 % more, on 128 DOF no less
#: (docs/performance.md). The Python cost of a call, ~0.4 µs, is shared by the chunk's arms.
CHUNK_DOFS = 96

__all__ = ["CHUNK_DOFS", "CompiledForward", "PooledForward", "StackedForward", "stacked_model"]


def stacked_model(models: Sequence[pin.Model]) -> pin.Model:
    """One Pinocchio model holding ``models`` (of one structure) side by side.

    Joint ``j`` of copy ``c`` is joint ``1 + c (njoints - 1) + (j - 1)``, named ``name#c``:
    the stacked configuration and velocity are the copies' concatenated.
    """
    out = pin.Model()
    out.gravity = models[0].gravity
    armature = []
    for copy, model in enumerate(models):
        base = out.njoints - 1
        for j in range(1, model.njoints):
            parent = model.parents[j]
            joint = out.addJoint(
                0 if parent == 0 else parent + base,
                model.joints[j],
                model.jointPlacements[j],
                f"{model.names[j]}#{copy}",
            )
            out.inertias[joint] = model.inertias[j]
        armature.append(np.asarray(model.armature, dtype=np.float64))
    out.armature = np.concatenate(armature)
    return out


class StackedForward:
    """ABA of samples with plants of their own, one call per chunk of samples.

    ``forward(q, v, tau, out)`` on C-contiguous ``(rows, nv)`` arrays writes into ``out`` the
    acceleration of every row on its own plant, bit for bit the plant's own
    ``pin.aba(..., ABA_CONVENTION)``.

    Args:
        models: One ``pinocchio.Model`` per row, all of one structure.
        chunk_dofs: Largest size of one stacked model.
    """

    #: Whether it takes rows of strided arrays (no: a stacked model takes flat vectors).
    strided = False

    def __init__(self, models: Sequence[pin.Model], chunk_dofs: int = CHUNK_DOFS) -> None:
        self.models = list(models)
        self.chunk_dofs = chunk_dofs
        nv = int(self.models[0].nv)
        size = max(1, chunk_dofs // nv)
        count = len(self.models)
        chunks = -(-count // size)
        size = -(-count // chunks)  # equal chunks: at most two sizes, two Datas
        self.parts: list[tuple[pin.Model, Any, int, int]] = []
        datas: dict[int, Any] = {}
        for start in range(0, count, size):
            stop = min(start + size, count)
            model = stacked_model(self.models[start:stop])
            if stop - start not in datas:
                datas[stop - start] = model.createData()
            self.parts.append((model, datas[stop - start], start * nv, stop * nv))

    def __call__(self, q: FloatArray, v: FloatArray, tau: FloatArray, out: FloatArray) -> None:
        qf, vf, tf, of = q.reshape(-1), v.reshape(-1), tau.reshape(-1), out.reshape(-1)
        aba, convention = pin.aba, ABA_CONVENTION
        for model, data, lo, hi in self.parts:
            of[lo:hi] = aba(model, data, qf[lo:hi], vf[lo:hi], tf[lo:hi], convention)


class PooledForward:
    """ABA of one plant for every row: ``pin.abaInParallel`` on one thread.

    ``pin.abaInParallel`` computes ABA in the world convention; it is used only while the
    plant's kernel is in that convention too (:data:`ABA_CONVENTION`), so every row gets the
    numbers of a single run.
    """

    #: Whether it takes rows of strided arrays (yes: any (rows, nv) views with unit column
    #: stride, read and written in place).
    strided = True

    def __init__(self, model: pin.Model) -> None:
        assert ABA_CONVENTION == pin.Convention.WORLD
        self.model = model
        self.pool = pin.ModelPool(model, 1)

    def __call__(self, q: FloatArray, v: FloatArray, tau: FloatArray, out: FloatArray) -> None:
        # (rows, nv) arrays are (nv, rows) column-major matrices (with an outer stride).
        pin.abaInParallel(1, self.pool, q.T, v.T, tau.T, out.T)


class CompiledForward:
    """Compiled ABA of every row on its plant (:mod:`tsmc_pin.models.compiled_tree`).

    ``forward(q, v, tau, out)`` on ``(rows, nv)`` arrays (views with a unit column stride
    are read and written in place); :meth:`rk4` and :meth:`euler` advance every row's state
    by one step in one call.

    Args:
        tree: The plants' kinematic tree.
        bodies: ``(plants, nv, 13)`` inertias and ``(plants, nv)`` armatures
            (:func:`~tsmc_pin.models.compiled_tree.bodies_of`).
        armature: See ``bodies``.
        plant: ``(rows,)`` the plant of each row.
        kernels: :func:`~tsmc_pin.models.compiled_tree.kernels`.
    """

    strided = True

    def __init__(
        self,
        tree: compiled_tree.Tree,
        bodies: FloatArray,
        armature: FloatArray,
        plant: np.ndarray,
        kernels: dict[str, Any],
    ) -> None:
        self.tree, self.bodies, self.armature = tree, bodies, armature
        self.plant = np.ascontiguousarray(plant, dtype=np.int64)
        self.kernels = kernels
        self._arrays = (*tree.arrays(), bodies, armature, self.plant)

    @classmethod
    def build(cls, models: Sequence[pin.Model], rows: int | None = None) -> CompiledForward | None:
        """Rows on ``models`` (one per row), or ``rows`` rows on the one model of ``models``;
        None without numba or for a tree the kernels do not take
        (:func:`~tsmc_pin.models.compiled_tree.unsupported`)."""
        kernels = compiled_tree.kernels()
        if kernels is None or compiled_tree.unsupported(models[0]) is not None:
            return None
        tree = compiled_tree.tree_of(models[0])
        bodies, armature = compiled_tree.bodies_of(models)
        if rows is None:
            plant = np.arange(len(models))
        else:
            assert len(models) == 1
            plant = np.zeros(rows, dtype=np.int64)
        return cls(tree, bodies, armature, plant, kernels)

    def __call__(self, q: FloatArray, v: FloatArray, tau: FloatArray, out: FloatArray) -> None:
        self.kernels["forward"](*self._arrays, q, v, tau, out)

    def rk4(self, x: FloatArray, u1: FloatArray, u2: FloatArray, u4: FloatArray, h: float) -> None:
        """One RK4 step of every row of ``x = (q, v)`` in place, the torque held at ``u1``
        (stage 1), ``u2`` (stages 2, 3) and ``u4`` (stage 4)."""
        self.kernels["rk4"](*self._arrays, x, u1, u2, u4, h)

    def euler(self, x: FloatArray, u: FloatArray, h: float) -> None:
        """One semi-implicit Euler step of every row of ``x = (q, v)`` in place."""
        self.kernels["euler"](*self._arrays, x, u, h)
