r"""The controller interface: joint torques from the measured state and the reference.

Conventions, stated once for every controller and the simulator:

* **State.** ``q`` is a configuration of the model (size ``nq``); ``v`` the joint velocity
  (size ``nv``). Everything else (references, errors, gains, torques) has size ``nv``.
* **References** are given in *tangent coordinates*: a reference is a callable
  ``ref(t) -> (x_ref, v_ref, a_ref)``, three vectors of size ``nv`` (joint positions in [rad]
  or [m], velocities, accelerations), and the configuration it stands for is
  ``q_ref = model.configuration(x_ref)``. The simulator does that mapping; a controller's
  :meth:`Controller.torque` takes the configuration ``q_ref``.
* **Error.** :math:`e = q \ominus q_{ref}` = ``model.difference(q_ref, q)``, which is the
  paper's :math:`e = q - q_d` for revolute and prismatic joints and the wrapped angle
  difference for continuous joints; :math:`\dot e = v - \dot q_{ref}`.
* **Dynamics.** :math:`M(q)\,\dot v + C(q, v)\,v + G(q) = \tau` (eq. 1), evaluated on the
  controller's own :attr:`Controller.model` (the nominal model, which may differ from the
  plant).

Every built-in controller is an :class:`InverseDynamicsController`:

.. math::

    \tau = M(q)\,a + C(q, v)\,v + G(q), \qquad a = f(e, \dot e, \ddot q_{ref}),

one inverse-dynamics call on an *acceleration law* :math:`f` that depends on the error only.
A subclass writes :math:`f` once, in :meth:`InverseDynamicsController._bind`, on preallocated
arrays; the same code serves :meth:`Controller.torque`, the simulator's hot loop (a
:class:`Kernel`) and, on arrays of many rows, the sliding variable of a whole run. Any other
feedback law subclasses :class:`Controller` and implements :meth:`Controller._torque`.

After each call of :meth:`Controller.torque`, :attr:`Controller.s` holds the sliding variable
(or None for controllers without one).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, cast

import numpy as np

from ..errors import ModelError
from ..models.base import DynamicsModel, FloatArray, bind_dynamics

_FLOAT64 = np.dtype(np.float64)

#: ``inverse(model, data, q, v, a) -> tau``: an inverse-dynamics call with its two bound
#: arguments passed explicitly (calling Pinocchio's C++ directly costs less than a partial).
Inverse = Callable[[Any, Any, FloatArray, FloatArray, FloatArray], FloatArray]


@dataclass(frozen=True, eq=False)
class BoundLaw:
    """An acceleration law evaluated on preallocated arrays.

    Before each call the caller writes the error ``(e, ė)`` into :attr:`error`;
    ``acceleration(a_ref)`` then returns the law's acceleration (the array :attr:`acc`,
    overwritten by the next call) and writes the sliding variable into :attr:`s`.

    Attributes:
        error: Input buffer, shape ``(2 nv,)`` (or ``(rows, 2 nv)``): ``(e, ė)``.
        acceleration: ``acceleration(a_ref) -> acc``.
        acc: The output buffer, shape ``(nv,)`` (or ``(rows, nv)``).
        s: The sliding variable's buffer, or None for a law without one.
        compiled: Whether the arithmetic is compiled (numba), possibly differing from the numpy
            evaluation in the last bit.
    """

    error: FloatArray
    acceleration: Callable[[FloatArray], FloatArray]
    acc: FloatArray
    s: FloatArray | None = None
    compiled: bool = False


@dataclass(frozen=True, eq=False)
class Kernel:
    """A controller's law for the simulator's hot loop, on a model with ``nq == nv``.

    One step: write ``(e, ė) = x_measured - x_ref`` into ``law.error``, then
    ``tau = inverse(inverse_model, inverse_data, q, v, law.acceleration(a_ref))``, ``s`` in
    ``law.s``.

    Attributes:
        law: The bound acceleration law (one row).
        inverse: The controller model's inverse dynamics, ``inverse(model, data, q, v, a)``.
        inverse_model: First argument of ``inverse`` (a ``pinocchio.Model``, or None).
        inverse_data: Second argument of ``inverse`` (its ``pinocchio.Data``, or None).
        sliding: ``sliding(errors) -> s`` for errors of many rows ``(rows, 2 nv)`` at once,
            the same numbers as the law's ``s`` row by row; None for a law without one.
    """

    law: BoundLaw
    inverse: Inverse
    inverse_model: Any
    inverse_data: Any
    sliding: Callable[[FloatArray], FloatArray] | None = None


class Controller(ABC):
    """Base of every controller: a feedback law ``tau = torque(q, v, q_ref, v_ref, a_ref)``.

    Subclasses implement :meth:`_torque` (no input checks: the simulator's hot path calls it)
    and describe themselves with :attr:`name` and :meth:`parameters`.

    Attributes:
        model: The nominal dynamics model the law is computed on.
        s: Sliding variable of the last :meth:`torque` call (size ``nv``), or None.
    """

    #: Short name, used in results, tables and the CLI.
    name: ClassVar[str] = "controller"

    def __init__(self, model: DynamicsModel) -> None:
        if not isinstance(model, DynamicsModel):
            raise ModelError(
                f"a controller needs a DynamicsModel, got {type(model).__name__}",
                hint="use tsmc_pin.PaperModel() or tsmc_pin.PinocchioModel.from_urdf(path)",
            )
        self.model = model
        self.s: FloatArray | None = None
        # Revolute and prismatic joints only: q - q_ref is the Lie-group difference.
        self._euclidean = model.nq == model.nv

    # Public interface, with input checks.

    def torque(
        self,
        q: FloatArray,
        v: FloatArray,
        q_ref: FloatArray,
        v_ref: FloatArray,
        a_ref: FloatArray,
    ) -> FloatArray:
        """Joint torque in [N m] (or [N]) for the measured state and the reference.

        Args:
            q: Measured configuration, size ``nq``.
            v: Measured joint velocity in [rad/s], size ``nv``.
            q_ref: Reference configuration, size ``nq``.
            v_ref: Reference velocity in [rad/s], size ``nv``.
            a_ref: Reference acceleration in [rad/s^2], size ``nv``.

        Returns:
            A new array of size ``nv``; :attr:`s` is set to a new array too.

        Raises:
            ModelError: If an input has the wrong size.
        """
        self._check(q, v, q_ref, v_ref, a_ref)
        q, v, q_ref, v_ref, a_ref = (
            value if isinstance(value, np.ndarray) and value.dtype is _FLOAT64
            else np.asarray(value, dtype=np.float64)
            for value in (q, v, q_ref, v_ref, a_ref)
        )  # fmt: skip
        return self._torque(q, v, q_ref, v_ref, a_ref)

    def error(self, q: FloatArray, q_ref: FloatArray) -> FloatArray:
        """Tracking error ``e = model.difference(q_ref, q)`` in [rad] (or [m]), size ``nv``."""
        if self._euclidean:
            return np.asarray(q, dtype=np.float64) - np.asarray(q_ref, dtype=np.float64)
        return self.model.difference(q_ref, q)

    def sliding_variable(
        self, q: FloatArray, v: FloatArray, q_ref: FloatArray, v_ref: FloatArray
    ) -> FloatArray | None:
        """The sliding variable at this state, or None if the controller has none."""
        return None

    @property
    def has_sliding_variable(self) -> bool:
        """Whether :attr:`s` is set by :meth:`torque` (the TSM controllers)."""
        return False

    def parameters(self) -> dict[str, Any]:
        """The controller's gains and options, JSON-friendly, for result metadata."""
        return {}

    def describe(self) -> dict[str, Any]:
        """Name, model and parameters, for result metadata."""
        return {"name": self.name, "model": repr(self.model), **self.parameters()}

    def kernel(self, jit: bool | None = None) -> Kernel | None:
        """The law for the simulator's lean loop, or None (the default) to go through
        :meth:`_torque` in the general loop. See :class:`InverseDynamicsController`."""
        return None

    @abstractmethod
    def _torque(
        self,
        q: FloatArray,
        v: FloatArray,
        q_ref: FloatArray,
        v_ref: FloatArray,
        a_ref: FloatArray,
    ) -> FloatArray:
        """:meth:`torque` without input checks; must set :attr:`s` if the law has one."""

    def _check(self, q: Any, v: Any, q_ref: Any, v_ref: Any, a_ref: Any) -> None:
        nq, nv = self.model.nq, self.model.nv
        for label, value, size in (
            ("q", q, nq),
            ("v", v, nv),
            ("q_ref", q_ref, nq),
            ("v_ref", v_ref, nv),
            ("a_ref", a_ref, nv),
        ):
            if np.shape(value) != (size,):
                raise ModelError(
                    f"{label} has shape {np.shape(value)}, the controller's model needs ({size},)"
                )

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v}" for k, v in self.parameters().items())
        return f"{type(self).__name__}({self.model!r}, {params})"


class InverseDynamicsController(Controller):
    r"""A controller of the form :math:`\tau = M(q)\,a + C(q, v)\,v + G(q)`, with the
    acceleration :math:`a = f(e, \dot e, \ddot q_{ref})` of an *acceleration law*.

    A subclass implements :meth:`_bind`, the law on preallocated arrays, and (if it has a
    sliding variable) :meth:`_sliding` for many rows at once; :meth:`_torque`,
    :meth:`torque`, and the simulator's :class:`Kernel` are derived from them, so the
    law is written once and every path computes the same numbers. A subclass must not
    override :meth:`_torque` (it would disagree with the kernel the simulator runs):
    defining one raises :class:`TypeError` when the class is created.
    """

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "_torque" in cls.__dict__:
            raise TypeError(
                f"{cls.__name__} overrides _torque of an InverseDynamicsController: write its "
                "acceleration law in _bind instead (or subclass Controller for another law)"
            )
        if "_bind" in cls.__dict__ and "_bind_rows" not in cls.__dict__:
            # A law of its own has no law on rows unless it writes one: its batches run
            # serially rather than with the parent's law.
            cls._bind_rows = InverseDynamicsController._bind_rows  # type: ignore[method-assign]

    def __init__(self, model: DynamicsModel) -> None:
        super().__init__(model)
        self._numpy_law: BoundLaw | None = None  # _bind(jit=False), built on first use
        self._public: Kernel | None = None  # the kernel of torque(), built on first use

    @abstractmethod
    def _bind(self, jit: bool | None = False) -> BoundLaw:
        """The acceleration law on new preallocated arrays of one row.

        With ``jit`` False, numpy operations (whose numbers every path shares); with None or
        True, compiled with numba when it is installed (see :mod:`tsmc_pin._jit`: ``None``
        follows ``TSMC_PIN_JIT``), else numpy.
        """

    def _sliding(self, error: FloatArray) -> FloatArray | None:
        """The sliding variable for errors ``(rows, 2 nv)``, as the law computes it, or None."""
        return None

    def _bind_rows(
        self, controllers: Sequence[InverseDynamicsController], jit: bool | None = False
    ) -> BoundLaw | None:
        """The acceleration law for a batch of samples in lockstep, or None if it has none.

        Row ``i`` has the gains of ``controllers[i]`` (controllers of this class on this
        controller's model, with its options; :func:`stacked_gains` checks that) and computes
        the numbers ``controllers[i]._bind(jit)`` computes, bit for bit: the arrays are
        ``(rows, nv)`` (``error`` ``(rows, 2 nv)``), the reference acceleration given to
        ``acceleration(a_ref)`` is one row ``(nv,)`` shared by all. The built-in laws write
        :meth:`_bind` and this method with one function on arrays of either shape; a
        subclass that writes its own :meth:`_bind` has none unless it writes this too (its
        samples are then simulated one by one, see :mod:`tsmc_pin.simulation.lockstep`).
        """
        return None

    def kernel(self, jit: bool | None = None) -> Kernel | None:
        if not self._euclidean:  # continuous joints: e is a Lie-group difference
            return None
        inverse, model, data = bind_dynamics(self.model._dynamics_kernels(jit)[1])
        sliding: Callable[[FloatArray], FloatArray] | None = None
        if self.has_sliding_variable:  # then _sliding returns an array
            sliding = cast("Callable[[FloatArray], FloatArray]", self._sliding)
        return Kernel(self._bind(jit), inverse, model, data, sliding)

    def torque(
        self,
        q: FloatArray,
        v: FloatArray,
        q_ref: FloatArray,
        v_ref: FloatArray,
        a_ref: FloatArray,
    ) -> FloatArray:
        # The kernel of the simulator (compiled with numba when installed), on the
        # controller's own buffers: one controller must not be called from several threads.
        kernel = self._public
        if kernel is None:
            if not self._euclidean:
                return super().torque(q, v, q_ref, v_ref, a_ref)
            kernel = self._public = self.kernel()
            assert kernel is not None
        # Cheap checks: float64 arrays of the right shapes go straight through; anything else
        # is checked by name (ModelError) and converted. Finiteness is not checked.
        shape = kernel.law.acc.shape
        try:
            plain = (
                q.shape == shape
                and v.shape == shape
                and q_ref.shape == shape
                and v_ref.shape == shape
                and a_ref.shape == shape
                and q.dtype is _FLOAT64
                and v.dtype is _FLOAT64
                and a_ref.dtype is _FLOAT64
            )
        except AttributeError:  # not arrays
            plain = False
        if not plain:
            self._check(q, v, q_ref, v_ref, a_ref)
            q, v, q_ref, v_ref, a_ref = (
                np.asarray(value, dtype=np.float64) for value in (q, v, q_ref, v_ref, a_ref)
            )
        law, n = kernel.law, self.model.nv
        np.subtract(q, q_ref, law.error[:n])
        np.subtract(v, v_ref, law.error[n:])
        acc = law.acceleration(a_ref)
        tau = kernel.inverse(kernel.inverse_model, kernel.inverse_data, q, v, acc)
        if law.s is not None:
            self.s = law.s.copy()
        return np.array(tau, dtype=np.float64)  # a new array: the inverse may reuse its own

    def _torque(
        self,
        q: FloatArray,
        v: FloatArray,
        q_ref: FloatArray,
        v_ref: FloatArray,
        a_ref: FloatArray,
    ) -> FloatArray:
        law = self._numpy_law
        if law is None:
            law = self._numpy_law = self._bind(jit=False)
        n = self.model.nv
        if self._euclidean:
            np.subtract(q, q_ref, law.error[:n])
        else:
            law.error[:n] = self.model.difference(q_ref, q)
        np.subtract(v, v_ref, law.error[n:])
        acc = law.acceleration(a_ref)
        if law.s is not None:
            self.s = law.s.copy()
        return self.model.inverse_dynamics(q, v, acc)  # M acc + C q̇ + G

    def __getstate__(self) -> dict[str, Any]:
        # Bound laws (closures, compiled code) are rebuilt on first use.
        state = self.__dict__.copy()
        state["_numpy_law"] = state["_public"] = None
        return state


def stacked_gains(
    controllers: Sequence[InverseDynamicsController],
    names: Sequence[str],
    options: Sequence[str] = (),
) -> dict[str, FloatArray]:
    """The attributes ``names`` of every controller stacked as ``(rows, ...)`` arrays.

    Raises:
        ModelError: If the controllers are not all of one class on one model object with
            the same ``options`` (attributes that select the law, such as ``law``).
    """
    first = controllers[0]
    for other in controllers[1:]:
        if type(other) is not type(first) or other.model is not first.model:
            raise ModelError(
                "the controllers of a batch must be of one class on one model: got "
                f"{type(first).__name__} on {first.model!r} and {type(other).__name__} on "
                f"{other.model!r}"
            )
        for option in options:
            if getattr(other, option) != getattr(first, option):
                raise ModelError(
                    f"the controllers of a batch must share their {option}: got "
                    f"{getattr(first, option)!r} and {getattr(other, option)!r}"
                )
    return {
        name: np.ascontiguousarray(np.stack([getattr(c, name) for c in controllers]))
        for name in names
    }


def gain_to_json(value: FloatArray) -> float | list[float]:
    """A per-joint gain as a scalar when all its entries are equal, else a list."""
    if value.size and np.all(value == value[0]):
        return float(value[0])
    return [float(x) for x in value]
