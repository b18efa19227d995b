"""A registry of named specs (controllers, kinds of reference): registration order kept, a
read-only view, one refusal for a name registered twice and one for an unknown name."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Generic, Protocol, TypeVar

from .errors import ParameterError


class _Named(Protocol):
    @property
    def name(self) -> str: ...


Spec = TypeVar("Spec", bound=_Named)


class Registry(Generic[Spec]):
    """Specs by name.

    Attributes:
        items: The specs by name, in registration order (the registry's own dict).
        view: A read-only view of :attr:`items`.
    """

    def __init__(self, noun: str) -> None:
        self.noun = noun  # "a controller": how the refusal of a second one names it
        self.items: dict[str, Spec] = {}
        self.view: Mapping[str, Spec] = MappingProxyType(self.items)

    def register(self, spec: Spec) -> Spec:
        if spec.name in self.items:
            raise ValueError(f"{self.noun} named {spec.name!r} is registered already")
        self.items[spec.name] = spec
        return spec

    def lookup(self, name: str, where: str) -> Spec:
        try:
            return self.items[name]
        except (KeyError, TypeError):
            raise ParameterError(where, name, ", ".join(self.items)) from None
