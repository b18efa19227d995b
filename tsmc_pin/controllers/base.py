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

After each call of :meth:`Controller.torque`, :attr:`Controller.s` holds the sliding variable
(or None for controllers without one).
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import ModelError
from ..models.base import DynamicsModel, FloatArray

_FLOAT64 = np.dtype(np.float64)

#: ``kernel(x, q, v, x_ref, a_ref) -> tau``, see :meth:`Controller._kernel`.
Kernel = Callable[[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray], FloatArray]


class Controller(ABC):
    """Base of every controller: a feedback law ``tau = torque(q, v, q_ref, v_ref, a_ref)``.

    Subclasses implement :meth:`_torque` (no input checks: the simulator's hot path calls it)
    and describe themselves with :attr:`name` and :meth:`parameters`.

    Attributes:
        model: The nominal dynamics model the law is computed on.
        s: Sliding variable of the last :meth:`torque` call (size ``nv``), or None.
    """

    #: Short name, used in results, tables and the CLI.
    name: str = "controller"

    def __init__(self, model: DynamicsModel) -> None:
        if not isinstance(model, DynamicsModel):
            raise ModelError(
                f"a controller needs a DynamicsModel, got {type(model).__name__}",
                hint="use tsmc_pin.PaperModel() or tsmc_pin.PinocchioModel.from_urdf(path)",
            )
        self.model = model
        self.s: FloatArray | None = None
        self._public: tuple[Any, ...] | None = None  # see _public_law, built on first use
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
            A new array of size ``nv``; :attr:`s` is set to a new array too. The law is
            evaluated by the controller's kernel (compiled with numba when it is installed,
            then equal to :meth:`_torque` to the last bits), on buffers owned by the
            controller: one controller must not be called from several threads at once.

        Raises:
            ModelError: If an input has the wrong size.
        """
        # Cheap checks: float64 arrays of the right shapes go straight through; anything else
        # is checked by name (ModelError) and converted. Finiteness is not checked.
        fast = self._public
        if fast is None:
            fast = self._public = self._public_law()
        q_shape, v_shape = fast[0], fast[1]
        try:
            plain = (
                q.shape == q_shape
                and v.shape == v_shape
                and q_ref.shape == q_shape
                and v_ref.shape == v_shape
                and a_ref.shape == v_shape
                and a_ref.dtype is _FLOAT64
            )
        except AttributeError:  # not arrays
            plain = False
        if not plain:
            self._check(q, v, q_ref, v_ref, a_ref)
            q, v, q_ref, v_ref, a_ref = (
                np.asarray(value, dtype=np.float64) for value in (q, v, q_ref, v_ref, a_ref)
            )
        kernel = fast[2]
        if kernel is None:  # the law's own _torque
            if not (q.dtype is _FLOAT64 and v.dtype is _FLOAT64):
                q, v = np.asarray(q, dtype=np.float64), np.asarray(v, dtype=np.float64)
            if not (q_ref.dtype is _FLOAT64 and v_ref.dtype is _FLOAT64):
                q_ref = np.asarray(q_ref, dtype=np.float64)
                v_ref = np.asarray(v_ref, dtype=np.float64)
            return self._torque(q, v, q_ref, v_ref, a_ref)
        x, x_q, x_v, x_ref, ref_q, ref_v, s_out = fast[3:]
        x_q[...] = q  # converts to float64 as it copies
        x_v[...] = v
        ref_q[...] = q_ref
        ref_v[...] = v_ref
        tau = kernel(x, x_q, x_v, x_ref, a_ref)
        if s_out is not None:
            self.s = s_out.copy()
        return tau.copy()  # the kernel may reuse its output array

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

    def parameters(self) -> dict[str, Any]:
        """The controller's gains and options, JSON-friendly, for result metadata."""
        return {}

    def describe(self) -> dict[str, Any]:
        """Name, model and parameters, for result metadata."""
        return {"name": self.name, "model": repr(self.model), **self.parameters()}

    def _kernel(self, jit: bool | None = None) -> tuple[Kernel, FloatArray | None]:
        """The law for the simulator's hot loop on a model with ``nq == nv``.

        Returns ``(kernel, s)``: ``kernel(x, q, v, x_ref, a_ref) -> tau`` takes the stacked
        measured state ``x = (q, v)`` with ``q`` and ``v`` views of it, the stacked reference
        ``x_ref = (q_ref, v_ref)`` and ``a_ref``, and returns the same torque as
        :meth:`_torque` (its numbers, bit for bit). ``s`` is the array the kernel writes the
        sliding variable into at each call (reused: copy it to keep it), or None, in which
        case :attr:`s` is set as by :meth:`_torque`. The kernel may reuse its output and
        scratch arrays between calls.

        The default wraps :meth:`_torque`; the built-in controllers compute the law on
        preallocated arrays instead, in one compiled call when numba is installed (``jit``
        None: unless ``TSMC_PIN_JIT=0``; see :mod:`tsmc_pin._jit`, whose results may differ
        from :meth:`_torque` in the last bit), else with numpy (the same numbers, bit for bit).
        """
        law, n = self._torque, self.model.nv

        def kernel(
            x: FloatArray, q: FloatArray, v: FloatArray, x_ref: FloatArray, a_ref: FloatArray
        ) -> FloatArray:
            return law(q, v, x_ref[:n], x_ref[n:], a_ref)

        return kernel, None

    def _public_law(self) -> tuple[Any, ...]:
        """What :meth:`torque` evaluates: ``(q shape, v shape, kernel, x, x_q, x_v, x_ref,
        ref_q, ref_v, s)``, the :meth:`_kernel` of a built-in law with its input buffers, or
        kernel None (call :meth:`_torque`) for continuous joints and laws without a kernel
        of their own."""
        nq, nv = self.model.nq, self.model.nv
        if not self._euclidean or type(self)._kernel is Controller._kernel:
            return ((nq,), (nv,), None)
        kernel, s_out = self._kernel()
        x, x_ref = np.zeros(2 * nv), np.zeros(2 * nv)
        return ((nq,), (nv,), kernel, x, x[:nv], x[nv:], x_ref, x_ref[:nv], x_ref[nv:], s_out)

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

    def __getstate__(self) -> dict[str, Any]:
        # The public law's kernel (closures, compiled code) is rebuilt on first use.
        state = self.__dict__.copy()
        state["_public"] = None
        return state

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v}" for k, v in self.parameters().items())
        return f"{type(self).__name__}({self.model!r}, {params})"


def bind_dynamics(
    dynamics: Callable[..., FloatArray],
) -> tuple[Callable[..., FloatArray], Any, Any]:
    """``(function, model, data)`` with ``function(model, data, q, v, a) == dynamics(q, v, a)``:
    a ``functools.partial(pin.rnea, model, data)`` (see ``DynamicsModel._dynamics_kernels``)
    is unwrapped, since calling C++ directly costs less than through the partial; anything
    else is wrapped."""
    if (
        isinstance(dynamics, functools.partial)
        and len(dynamics.args) == 2
        and not dynamics.keywords
    ):
        return dynamics.func, dynamics.args[0], dynamics.args[1]

    def call(model: Any, data: Any, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
        return dynamics(q, v, a)

    return call, None, None


def gain_to_json(value: FloatArray) -> float | list[float]:
    """A per-joint gain as a scalar when all its entries are equal, else a list."""
    if value.size and np.all(value == value[0]):
        return float(value[0])
    return [float(x) for x in value]
