"""The controllers a scenario, a sweep or the command line can name, with their gains.

Each controller module declares a :class:`ControllerSpec` beside its class (its gains as
:class:`GainSpec`, with ranges and the paper's defaults); ``controllers/__init__.py``
registers it with :func:`register`. Everything that takes a controller by name -- scenario
files, sweeps, the ``--controller`` and gain options of the command line, the viewer -- reads
this registry, so adding a controller is one new module and one :func:`register` call.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from .._registry import Registry
from .._validation import check_range, interval
from ..errors import ParameterError
from ..models.base import DynamicsModel, FloatArray
from .base import Controller


@dataclass(frozen=True)
class GainSpec:
    """One gain of a controller: its name, meaning, allowed range and the paper's default.

    Attributes:
        name: Keyword argument of the controller's class, TOML key and ``--NAME`` option.
        symbol: How the paper writes it (``"β"``).
        meaning: A few words (``"surface gain"``).
        default: The default value (the paper's, or our comparison choice).
        low: Lower bound, or None.
        high: Upper bound, or None.
        low_inclusive: Whether ``low`` itself is allowed.
        high_inclusive: Whether ``high`` itself is allowed.
        unit: Unit, for help texts (``"1/s"``).
    """

    name: str
    symbol: str
    meaning: str
    default: float
    low: float | None = 0.0
    high: float | None = None
    low_inclusive: bool = False
    high_inclusive: bool = False
    unit: str = ""

    @property
    def allowed(self) -> str:
        """The range as the errors write it: ``"> 0"``, ``"(1, 2)"``."""
        return interval(self.low, self.high, self.low_inclusive, self.high_inclusive)

    def check(self, value: Any, size: int) -> FloatArray:
        """``value`` (a scalar or one per joint) as a vector of ``size``, in range.

        Raises:
            InvalidGainError: If a value is not finite or out of range, naming the gain.
        """
        return check_range(
            self.name,
            value,
            size,
            low=self.low,
            high=self.high,
            low_inclusive=self.low_inclusive,
            high_inclusive=self.high_inclusive,
            gain=True,
        )

    def describe(self) -> str:
        """One line for help texts: ``"surface gain β > 0 (default 3)"``."""
        unit = f" [{self.unit}]" if self.unit else ""
        allowed = self.allowed
        if allowed[0] in "([":
            allowed = f"in {allowed}"
        return f"{self.meaning} {self.symbol} {allowed}{unit} (default {self.default:g})"


@dataclass(frozen=True)
class ControllerSpec:
    """A controller as the registry knows it.

    Attributes:
        name: Its name in files and on the command line (``"tsmc"``).
        cls: The class; ``cls(model, law=..., **gains)`` builds one.
        summary: One line for help texts.
        gains: Its gains, in the order of the class's arguments.
        laws: Values of its ``law`` argument (first is the default), or ``()`` without one.
        arm_gains: Defaults that replace the paper's on arms other than the paper's (see
            :mod:`tsmc_pin.defaults` for why the TSMC needs them); empty for none.
    """

    name: str
    cls: type[Controller]
    summary: str
    gains: tuple[GainSpec, ...]
    laws: tuple[str, ...] = ()
    arm_gains: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = set(self.arm_gains) - set(self.gain_names)
        if unknown:
            raise ValueError(f"{self.name}: arm_gains {sorted(unknown)} are not its gains")

    @property
    def gain_names(self) -> tuple[str, ...]:
        return tuple(gain.name for gain in self.gains)

    def gain(self, name: str) -> GainSpec:
        """The spec of one gain.

        Raises:
            ParameterError: If the controller has no gain of that name.
        """
        for gain in self.gains:
            if gain.name == name:
                return gain
        raise ParameterError("gain", name, f"gains of {self.name}: {', '.join(self.gain_names)}")

    def default_gains(self, *, arm: bool = False) -> dict[str, float]:
        """The defaults: the paper's, or on any other arm (``arm=True``) :attr:`arm_gains`."""
        gains = {gain.name: gain.default for gain in self.gains}
        if arm:
            gains.update(self.arm_gains)
        return gains

    def check_gain_names(self, names: Any, where: str = "gain") -> None:
        """Refuse names that are not gains of this controller.

        Args:
            names: Gain names, or a mapping of them to values (then the error shows the value).
            where: What the names are, for the error (``"gain"``, ``"grid"``).

        Raises:
            ParameterError: Naming the first unknown gain (``gain 'k1' = 3``) and the allowed
                ones.
        """
        unknown = [name for name in names if name not in self.gain_names]
        if unknown:
            name = unknown[0]
            value = names[name] if isinstance(names, Mapping) else name
            raise ParameterError(
                f"{where} {name!r}", value, f"gains of {self.name}: {', '.join(self.gain_names)}"
            )

    def check_law(self, law: str | None, where: str = "law") -> None:
        """Refuse a ``law`` this controller does not take.

        Raises:
            ParameterError: If ``law`` is given but not one of :attr:`laws`.
        """
        if law is None:
            return
        if not self.laws:
            raise ParameterError(where, law, f"nothing: {self.name} has no law option")
        if law not in self.laws:
            raise ParameterError(where, law, " or ".join(repr(x) for x in self.laws))

    def build(
        self,
        model: DynamicsModel,
        gains: Mapping[str, Any] | None = None,
        law: str | None = None,
        *,
        arm: bool = False,
    ) -> Controller:
        """The controller on ``model``: the defaults (see :meth:`default_gains`) overridden by
        ``gains``.

        Raises:
            ParameterError: For an unknown gain name or law.
            InvalidGainError: For a gain out of range.
        """
        gains = dict(gains or {})
        self.check_gain_names(gains)
        self.check_law(law)
        values: dict[str, Any] = {**self.default_gains(arm=arm), **gains}
        if self.laws:
            values["law"] = law if law is not None else self.laws[0]
        return self.cls(model, **values)


_SPECS: Registry[ControllerSpec] = Registry("a controller")
_REGISTRY = _SPECS.items
#: The registered controllers by name, in registration order (read-only).
CONTROLLERS: Mapping[str, ControllerSpec] = _SPECS.view


def register(spec: ControllerSpec) -> ControllerSpec:
    """Add a controller to the registry (under :attr:`ControllerSpec.name`).

    Raises:
        ValueError: If a controller of that name is registered already.
    """
    return _SPECS.register(spec)


def controller_spec(name: str, where: str = "controller") -> ControllerSpec:
    """The registered controller of that name.

    Raises:
        ParameterError: If there is none, listing the registered names.
    """
    return _SPECS.lookup(name, where)


def all_gains() -> Iterator[GainSpec]:
    """Every gain of every registered controller, once per name, in registration order."""
    seen: set[str] = set()
    for spec in _REGISTRY.values():
        for gain in spec.gains:
            if gain.name not in seen:
                seen.add(gain.name)
                yield gain


def controllers_with_gain(name: str) -> tuple[str, ...]:
    """Names of the registered controllers that take a gain of that name."""
    return tuple(spec.name for spec in _REGISTRY.values() if name in spec.gain_names)
