"""The dynamics-model interface every controller and the simulator are written against."""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .._types import FloatArray
from ..errors import ModelError


class DynamicsModel(ABC):
    r"""Joint-space rigid-body dynamics of a fixed-base arm.

    A model describes the equation of motion (eq. 1 of the paper)

    .. math::

        M(q)\,\dot v + C(q, v)\,v + G(q) = \tau

    where :math:`q` is the configuration (size ``nq``), :math:`v = \dot q` the joint velocity and
    :math:`\tau` the joint effort (both size ``nv``). For revolute and prismatic joints
    ``nq == nv``; a continuous joint is stored as ``(cos, sin)`` so ``nq`` can exceed ``nv``.
    Configurations are therefore combined only through :meth:`difference` and :meth:`integrate`,
    and everything else (errors, gains, velocities, torques) lives in the tangent space of size
    ``nv``.

    The contract of the methods:

    * :meth:`mass_matrix` returns :math:`M(q)`, symmetric positive definite, ``(nv, nv)``.
    * :meth:`coriolis` returns the vector :math:`C(q, v)\,v` (centrifugal and Coriolis).
    * :meth:`coriolis_matrix` returns a matrix :math:`C(q, v)` with the Christoffel
      factorization, so that :math:`\dot M - 2C` is skew-symmetric (Property II).
    * :meth:`gravity` returns :math:`G(q)`.
    * :meth:`nonlinear_effects` returns :math:`C(q, v)\,v + G(q)` in one call.
    * :meth:`forward_dynamics` returns :math:`\dot v = M^{-1}(\tau - C v - G)`.
    * :meth:`inverse_dynamics` returns :math:`\tau = M \dot v + C v + G`.
    * :meth:`with_mass_scale` returns a perturbed copy: the masses of the moving bodies are
      multiplied by the given factors (a scalar or one per body in :attr:`body_names`); the
      rotational inertias about the centres of mass stay as they are unless asked otherwise.

    Every method returns new arrays; none of them keeps a reference to its inputs.
    """

    #: Size of the configuration vector q.
    nq: int
    #: Size of the velocity vector v (the number of degrees of freedom).
    nv: int
    #: Names of the actuated joints, one per degree of freedom group, in model order.
    joint_names: tuple[str, ...]
    #: Names of the moving bodies whose masses :meth:`with_mass_scale` scales, in order.
    body_names: tuple[str, ...]

    @abstractmethod
    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Joint-space inertia matrix M(q), shape ``(nv, nv)``."""

    @abstractmethod
    def coriolis(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """Centrifugal and Coriolis vector C(q, v) v, shape ``(nv,)``."""

    @abstractmethod
    def coriolis_matrix(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """Coriolis matrix C(q, v) of the Christoffel factorization, shape ``(nv, nv)``."""

    @abstractmethod
    def gravity(self, q: FloatArray) -> FloatArray:
        """Generalized gravity G(q), shape ``(nv,)``."""

    def nonlinear_effects(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """C(q, v) v + G(q), shape ``(nv,)``."""
        return self.coriolis(q, v) + self.gravity(q)

    def forward_dynamics(self, q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray:
        """Joint acceleration M^-1 (tau - C v - G), shape ``(nv,)``."""
        return np.linalg.solve(self.mass_matrix(q), tau - self.nonlinear_effects(q, v))

    def inverse_dynamics(self, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
        """Joint effort M a + C v + G, shape ``(nv,)``."""
        return self.mass_matrix(q) @ a + self.nonlinear_effects(q, v)

    def _dynamics_kernels(
        self, jit: bool | None = None
    ) -> tuple[
        Callable[[FloatArray, FloatArray, FloatArray], FloatArray],
        Callable[[FloatArray, FloatArray, FloatArray], FloatArray],
    ]:
        """``(forward, inverse)``: the fastest callables of :meth:`forward_dynamics` and
        :meth:`inverse_dynamics`, for hot loops (the simulator, the controllers' kernels).

        They take ``(q, v, tau)`` and ``(q, v, a)``, check nothing and return exactly what the
        two methods return (with ``jit``, see :mod:`tsmc_pin._jit`: possibly compiled, equal
        to the last bits). Subclasses override this to skip a Python call layer.
        """
        return self.forward_dynamics, self.inverse_dynamics

    def _inverse_rows(
        self, rows: int, jit: bool | None = None
    ) -> Callable[[FloatArray, FloatArray, FloatArray, FloatArray], None] | None:
        """``inverse(q, v, a, out)``: the inverse-dynamics kernel of :meth:`_dynamics_kernels`
        for ``rows`` samples at once, on C-contiguous ``(rows, nv)`` arrays, every row the
        numbers of the one-row kernel bit for bit; None (the default) if the model has none
        (a lockstep batch then runs its samples one by one)."""
        return None

    @abstractmethod
    def with_mass_scale(
        self, scale: float | Sequence[float] | FloatArray, *, scale_inertia: bool = False
    ) -> DynamicsModel:
        """Copy of the model whose body masses are multiplied by ``scale``.

        Args:
            scale: One factor for all bodies, or one per body in :attr:`body_names`.
            scale_inertia: Also multiply each body's rotational inertia about its centre of
                mass (a uniformly denser body) instead of keeping it.

        Raises:
            ParameterError: If a factor is not finite and positive or the count is wrong.
        """

    @property
    @abstractmethod
    def masses(self) -> FloatArray:
        """Mass of each body in :attr:`body_names`, in [kg]."""

    # Configuration-space operations. Euclidean by default; Pinocchio models override them.

    def neutral(self) -> FloatArray:
        """The neutral (zero) configuration, shape ``(nq,)``."""
        return np.zeros(self.nq)

    def difference(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        """Tangent vector ``dq`` (size nv) such that ``integrate(q0, dq) == q1``."""
        return np.asarray(q1, dtype=np.float64) - np.asarray(q0, dtype=np.float64)

    def integrate(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """Configuration reached from ``q`` along the tangent vector ``dq`` (size nv)."""
        return np.asarray(q, dtype=np.float64) + np.asarray(dq, dtype=np.float64)

    def tangent_coordinates(self, q: FloatArray) -> FloatArray:
        """Joint positions as a tangent vector from :meth:`neutral`, in [rad] or [m]."""
        return self.difference(self.neutral(), q)

    def configuration(self, x: FloatArray) -> FloatArray:
        """Inverse of :meth:`tangent_coordinates`: the configuration at joint positions ``x``."""
        return self.integrate(self.neutral(), x)

    # Limits, read from the model description; unbounded unless a subclass knows better.

    @property
    def position_limits(self) -> tuple[FloatArray, FloatArray]:
        """Lower and upper joint position limits in tangent coordinates (size nv)."""
        return np.full(self.nv, -np.inf), np.full(self.nv, np.inf)

    @property
    def effort_limits(self) -> FloatArray:
        """Maximum joint effort per degree of freedom in [N m] or [N] (inf when unknown)."""
        return np.full(self.nv, np.inf)

    def check_state(self, q: FloatArray, v: FloatArray | None = None) -> None:
        """Refuse a configuration (and velocity) of the wrong size.

        Raises:
            ModelError: If ``q`` is not of size ``nq`` or ``v`` not of size ``nv``.
        """
        if np.shape(q) != (self.nq,):
            raise ModelError(f"q has shape {np.shape(q)}, the model needs ({self.nq},)")
        if v is not None and np.shape(v) != (self.nv,):
            raise ModelError(f"v has shape {np.shape(v)}, the model needs ({self.nv},)")

    def __repr__(self) -> str:
        return f"{type(self).__name__}(nq={self.nq}, nv={self.nv}, joints={list(self.joint_names)})"


def bind_dynamics(
    dynamics: Callable[[FloatArray, FloatArray, FloatArray], FloatArray],
) -> tuple[Callable[..., FloatArray], Any, Any]:
    """``(function, model, data)`` with ``function(model, data, q, v, u) == dynamics(q, v, u)``.

    A ``functools.partial(pin.aba, model, data)`` (see :meth:`DynamicsModel._dynamics_kernels`)
    is unwrapped, since calling Pinocchio's C++ directly costs less than through the partial
    (about 50 ns a call); anything else is wrapped.
    """
    if (
        isinstance(dynamics, functools.partial)
        and len(dynamics.args) == 2
        and not dynamics.keywords
    ):
        return dynamics.func, dynamics.args[0], dynamics.args[1]

    def call(model: Any, data: Any, q: FloatArray, v: FloatArray, u: FloatArray) -> FloatArray:
        return dynamics(q, v, u)

    return call, None, None


def bind_forward(
    dynamics: Callable[[FloatArray, FloatArray, FloatArray], FloatArray],
) -> tuple[Callable[..., FloatArray], Any, Any, Any]:
    """``(function, model, data, option)`` with
    ``function(model, data, q, v, u, option) == dynamics(q, v, u)``: the forward dynamics of a
    stepper's hot loop.

    A ``functools.partial(pin.aba, model, data, convention=c)`` (see
    :meth:`PinocchioModel._dynamics_kernels`) is unwrapped into ``(pin.aba, model, data, c)``,
    so the stepper calls Pinocchio's C++ directly with the convention as a positional argument
    (a keyword costs more than the call saves); a partial without keywords as
    :func:`bind_dynamics` does (the option is then ignored); anything else is wrapped.
    """
    if (
        isinstance(dynamics, functools.partial)
        and len(dynamics.args) == 2
        and set(dynamics.keywords) == {"convention"}
    ):
        return dynamics.func, dynamics.args[0], dynamics.args[1], dynamics.keywords["convention"]
    function, model, data = bind_dynamics(dynamics)

    def call(
        model: Any, data: Any, q: FloatArray, v: FloatArray, u: FloatArray, option: Any
    ) -> FloatArray:
        return function(model, data, q, v, u)

    return call, model, data, None
