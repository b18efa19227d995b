"""The references a scenario, a sweep or the command line can name, with their parameters.

Each kind of reference is a :class:`ReferenceSpec`: its name (``"point-to-point"``), a one-line
summary, its parameters as :class:`ParameterSpec` (type, size, range, default, help) and a
builder that makes the reference from the model and a plain mapping of parameters, as a TOML
``[reference]`` table or the command line gives them. ``references/__init__.py`` registers
the kinds with :func:`register`; :func:`build_reference` builds one from a table with a
``kind`` key. Every build checks the mapping first (unknown keys, types -- a boolean is not a
number, a string is not a number --, sizes, ranges), each refusal one
:class:`~tsmc_pin.errors.ParameterError` line, and then keeps the reference inside the joint
limits with :func:`~tsmc_pin.references.checks.check_reference_limits` (the common parameter
``limits``: ``"refuse"``, or ``"clip"`` with a warning).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .._registry import Registry
from .._validation import interval
from ..errors import ParameterError
from ..models.base import DynamicsModel
from .base import FiniteReference, Reference
from .checks import check_reference_limits

ParameterKind = Literal[
    "number",  # a float (an int is taken, a boolean or a string is not)
    "integer",  # an int (not a boolean, not 2.0)
    "boolean",  # true or false only
    "choice",  # one of ``choices``
    "string",  # any non-empty string
    "path",  # a file name, relative to the scenario file's folder
    "joints",  # one number per joint (nv)
    "per-joint",  # one number for every joint, or one per joint
    "points",  # a list of points, each ``width`` numbers (nv when width is None)
]

#: Length of a run in [s] over which a reference that never ends is checked, when the
#: run's duration is not given (:data:`tsmc_pin.scenario.defaults.DEFAULT_DURATION`).
CHECK_DURATION = 5.0


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a kind of reference.

    Attributes:
        name: TOML key and ``--NAME`` option (``"target"``, ``"velocity_scale"``).
        kind: What it holds (see :data:`ParameterKind`).
        help: A few words for help texts.
        default: The value when it is not given; None: no value (the builder decides,
            as the help says).
        required: Whether it must be given.
        low: Lower bound of each number, or None.
        high: Upper bound, or None.
        low_inclusive: Whether ``low`` itself is allowed.
        high_inclusive: Whether ``high`` itself is allowed.
        choices: The allowed strings of a ``"choice"``.
        width: Numbers per point of ``"points"`` (None: one per joint).
        min_points: Fewest points of ``"points"``.
        unit: Unit for help texts.
    """

    name: str
    kind: ParameterKind
    help: str
    default: Any = None
    required: bool = False
    low: float | None = None
    high: float | None = None
    low_inclusive: bool = False
    high_inclusive: bool = False
    choices: tuple[str, ...] = ()
    width: int | None = None
    min_points: int = 1
    unit: str = ""

    @property
    def allowed(self) -> str:
        """What the parameter accepts, as the errors write it."""
        numbers = interval(self.low, self.high, self.low_inclusive, self.high_inclusive)
        ranged = "" if numbers == "any finite number" else f" {numbers}"
        if numbers[0] in "([":
            ranged = f" in {numbers}"
        unit = f" [{self.unit}]" if self.unit else ""
        if self.kind == "number":
            return f"a number{ranged}{unit}"
        if self.kind == "integer":
            return f"an integer{ranged}"
        if self.kind == "boolean":
            return "true or false"
        if self.kind == "choice":
            return " or ".join(repr(c) for c in self.choices)
        if self.kind in ("string", "path"):
            return "a non-empty string"
        if self.kind == "joints":
            return f"one number per joint{ranged}{unit}"
        if self.kind == "per-joint":
            return f"a number or one per joint{ranged}{unit}"
        width = "one number per joint" if self.width is None else f"{self.width} numbers"
        return f"a list of at least {self.min_points} points of {width}{unit}"

    def describe(self) -> str:
        """One line for help texts: ``"final joint positions [rad or m] (required)"``."""
        if self.required:
            tail = "required"
        elif self.default is not None:
            tail = f"default {self.default!r}".replace("True", "true").replace("False", "false")
        else:
            tail = "optional"
        return f"{self.help}: {self.allowed} ({tail})"

    def check(self, value: Any, nv: int, where: str = "[reference]") -> Any:
        """``value`` converted (floats, arrays) and checked.

        Raises:
            ParameterError: Naming ``where`` and the parameter, if it is of the wrong type,
                size or out of range.
        """
        name = f"{where} {self.name}".strip()
        if self.kind == "boolean":
            if not isinstance(value, (bool, np.bool_)):
                raise ParameterError(name, value, self.allowed)
            return bool(value)
        if self.kind in ("choice", "string", "path"):
            if not isinstance(value, str) or not value or "\0" in value:
                raise ParameterError(name, value, self.allowed)
            if self.kind == "choice" and value not in self.choices:
                raise ParameterError(name, value, self.allowed)
            return value
        if self.kind == "integer":
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
                raise ParameterError(name, value, self.allowed)
            self._check_range(name, value, np.array([float(value)]))
            return int(value)
        array = _numbers(name, value, self.allowed)
        if self.kind == "number":
            if array.ndim != 0:
                raise ParameterError(name, value, self.allowed)
        elif self.kind == "joints":
            if array.shape != (nv,):
                raise ParameterError(name, value, f"{nv} numbers, one per joint")
        elif self.kind == "per-joint":
            if array.ndim == 0:
                array = np.full(nv, float(array))
            if array.shape != (nv,):
                raise ParameterError(name, value, f"a number or {nv} numbers, one per joint")
        else:  # points
            width = nv if self.width is None else self.width
            if array.ndim != 2 or array.shape[1] != width or len(array) < self.min_points:
                raise ParameterError(
                    name, value, self.allowed.replace("one number per joint", f"{nv} numbers")
                )
        self._check_range(name, value, np.atleast_1d(array))
        return float(array) if array.ndim == 0 else array

    def _check_range(self, name: str, value: Any, array: np.ndarray) -> None:
        ok = np.ones(array.shape, dtype=bool)
        if self.low is not None:
            ok &= array >= self.low if self.low_inclusive else array > self.low
        if self.high is not None:
            ok &= array <= self.high if self.high_inclusive else array < self.high
        if not np.all(ok):
            raise ParameterError(name, value, self.allowed)


def _numbers(name: str, value: Any, allowed: str) -> np.ndarray:
    """A float array of ``value``: numbers, or (nested) lists of them; no booleans, strings."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise ParameterError(name, value, allowed)
        array = value.astype(np.float64)
    else:
        stack = [value]
        while stack:
            item = stack.pop()
            if isinstance(item, (list, tuple)):
                if len(stack) + len(item) > 1_000_000:
                    raise ParameterError(name, "a very long list", allowed)
                stack.extend(item)
            elif isinstance(item, (bool, np.bool_)) or not isinstance(
                item, (int, float, np.integer, np.floating)
            ):
                raise ParameterError(name, value, allowed)
        try:
            array = np.array(value, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):  # ragged lists, huge integers
            raise ParameterError(name, value, allowed) from None
    if not np.all(np.isfinite(array)):
        raise ParameterError(name, value, f"{allowed}, finite")
    return array


#: The parameter every kind takes.
LIMITS_PARAMETER = ParameterSpec(
    "limits",
    "choice",
    "a reference that leaves the joint limits is refused, or clipped with a warning",
    default="refuse",
    choices=("refuse", "clip"),
)

Builder = Callable[[DynamicsModel, dict[str, Any]], Reference]


@dataclass(frozen=True)
class ReferenceSpec:
    """A kind of reference as the registry knows it.

    Attributes:
        name: Its name in files and on the command line (``"point-to-point"``).
        summary: One line for help texts.
        parameters: Its own parameters (:data:`LIMITS_PARAMETER` is added to every kind).
        builder: ``builder(model, values) -> Reference``, with ``values`` checked, every
            parameter present (None where not given and without a default), paths resolved.
    """

    name: str
    summary: str
    parameters: tuple[ParameterSpec, ...]
    builder: Builder

    @property
    def all_parameters(self) -> tuple[ParameterSpec, ...]:
        """Its parameters and the common ones."""
        return (*self.parameters, LIMITS_PARAMETER)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.all_parameters)

    def parameter(self, name: str) -> ParameterSpec:
        """The spec of one parameter.

        Raises:
            ParameterError: If the kind has no parameter of that name.
        """
        for spec in self.all_parameters:
            if spec.name == name:
                return spec
        raise ParameterError(
            "reference parameter",
            name,
            f"parameters of {self.name}: {', '.join(self.parameter_names)}",
        )

    def check(
        self,
        params: Mapping[str, Any] | None,
        nv: int,
        *,
        where: str = "[reference]",
        base_dir: str | Path | None = None,
    ) -> dict[str, Any]:
        """The parameters checked and complete (defaults filled in, paths resolved).

        Raises:
            ParameterError: For an unknown or missing key, or a bad value (one line each).
        """
        params = dict(params or {})
        unknown = sorted(str(key) for key in params if key not in self.parameter_names)
        if unknown:
            raise ParameterError(
                f"{where} key".strip(),
                unknown[0] if len(unknown) == 1 else unknown,
                f"keys of the {self.name} reference: {', '.join(self.parameter_names)}",
            )
        values: dict[str, Any] = {}
        for spec in self.all_parameters:
            if spec.name not in params or params[spec.name] is None:
                if spec.required:
                    raise ParameterError(
                        f"{where} {spec.name}".strip(),
                        "missing",
                        f"{spec.allowed} (the {self.name} reference needs it)",
                    )
                values[spec.name] = spec.default
                continue
            value = spec.check(params[spec.name], nv, where)
            if spec.kind == "path":
                path = Path(value).expanduser()
                if base_dir is not None and not path.is_absolute():
                    path = Path(base_dir) / path
                value = path
            values[spec.name] = value
        return values

    def build(
        self,
        model: DynamicsModel,
        params: Mapping[str, Any] | None = None,
        *,
        duration: float | None = None,
        base_dir: str | Path | None = None,
        where: str = "[reference]",
    ) -> Reference:
        """The reference on ``model``, inside its joint limits.

        Args:
            model: The arm.
            params: The parameters, as a TOML table or the command line gives them.
            duration: Length of the run in [s]; a reference that never ends is checked against
                the joint limits over it (default :data:`CHECK_DURATION`), one that ends over
                its own duration.
            base_dir: Folder that relative paths are relative to (the scenario file's).
            where: How the messages name the table (``"[reference]"``, ``"--reference"``).

        Raises:
            ParameterError: For a bad parameter, or (``limits = "refuse"``) a reference that
                leaves the joint limits.
            UnreachableTarget: For a task-space target the frame cannot reach.
            InputError: For a reference file that is refused.
        """
        values = self.check(params, model.nv, where=where, base_dir=base_dir)
        mode = values.pop("limits")
        try:
            reference = self.builder(model, values)
        except ParameterError as err:
            raise self._named(err, where) from None
        span = reference.duration
        if not math.isfinite(span):
            span = CHECK_DURATION if duration is None else float(duration)
        if span <= 0:
            return reference
        checked = check_reference_limits(model, reference, span, mode=mode)
        if checked is not reference and isinstance(reference, FiniteReference):
            lower, upper = model.position_limits
            return reference.clipped(lower, upper)
        return checked  # type: ignore[return-value]

    def _named(self, error: ParameterError, where: str) -> ParameterError:
        """A builder's error on one of the parameters, named as the caller names them
        (``"[reference] start"``; the builders name the bare parameter)."""
        first = error.name.split(" ", 1)[0]  # "start", "start of joint j1"
        if type(error) is ParameterError and first in self.parameter_names:
            return ParameterError(
                f"{where} {error.name}".strip(), error.value, error.allowed, error.hint
            )
        return error


_SPECS: Registry[ReferenceSpec] = Registry("a reference")
_REGISTRY = _SPECS.items
#: The registered kinds of reference by name, in registration order (read-only).
REFERENCES: Mapping[str, ReferenceSpec] = _SPECS.view


def register(spec: ReferenceSpec) -> ReferenceSpec:
    """Add a kind of reference to the registry (under :attr:`ReferenceSpec.name`).

    Raises:
        ValueError: If a kind of that name is registered already.
    """
    return _SPECS.register(spec)


def reference_spec(name: str, where: str = "reference kind") -> ReferenceSpec:
    """The registered kind of that name.

    Raises:
        ParameterError: If there is none, listing the registered names.
    """
    return _SPECS.lookup(name, where)


#: The kind of a ``[reference]`` table without a ``kind`` key.
DEFAULT_KIND = "sinusoid"


def build_reference(
    model: DynamicsModel,
    table: Mapping[str, Any] | None = None,
    *,
    duration: float | None = None,
    base_dir: str | Path | None = None,
    where: str = "[reference]",
) -> Reference:
    """A reference from a table with a ``kind`` key (default :data:`DEFAULT_KIND`).

    ``build_reference(model, {"kind": "point-to-point", "target": [...]})``; an empty or
    absent table gives the arm's default sinusoid.

    Raises:
        ParameterError, UnreachableTarget, InputError: As :meth:`ReferenceSpec.build`.
    """
    params = dict(table or {})
    kind = params.pop("kind", DEFAULT_KIND)
    spec = reference_spec(kind, where=f"{where} kind".strip())
    return spec.build(model, params, duration=duration, base_dir=base_dir, where=where)
