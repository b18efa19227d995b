"""The typed schema of the toolkit's TOML files (scenarios and sweeps), checked with jsonschema.

A scenario or sweep file is untrusted input: TOML gives it booleans, strings, dates, arrays and
tables anywhere, and Python would happily take ``true`` for 1 or ``"1e-4"`` for a number. Both
kinds of file are therefore described by one JSON Schema each, built here from a few typed
fragments (:data:`NUMBER`, :data:`NUMBERS`, :data:`PATHS`...), and checked with
:mod:`jsonschema` before any value is used:

* an unknown table or key is refused, naming the allowed ones;
* booleans are not numbers, strings are not numbers, and a list must hold the right elements
  (a per-joint list is a flat list of numbers, never ragged or nested);
* every error is one :class:`~tsmc_pin.errors.ParameterError` naming the field, its value and
  the expected type.

Ranges (``dt > 0``, ``1 < gamma < 2``) and the allowed words (``integrator = "rk4"``) stay
with the dataclasses that use them (:class:`~tsmc_pin.ScenarioConfig`,
:class:`~tsmc_pin.SweepConfig`), which the Python API builds directly. The schemas
themselves are data (:func:`table_schema`), so an editor can use them to check TOML files.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from .errors import ParameterError

#: JSON Schema dialect of the schemas.
DIALECT = "https://json-schema.org/draft/2020-12/schema"


def _fragment(expected: str, **schema: Any) -> dict[str, Any]:
    """A schema with the phrase that error messages use for it (``expected``)."""
    return {**schema, "expected": expected}


def _one_of(expected: str, *options: dict[str, Any]) -> dict[str, Any]:
    return _fragment(expected, anyOf=list(options))


NUMBER = _fragment("a number", type="number")
INTEGER = _fragment("an integer", type="integer")
BOOLEAN = _fragment("true or false", type="boolean")
STRING = _fragment("a string", type="string")
PATH = _fragment("a path (a string)", type="string")
#: One folder, or a list of them.
PATHS = _one_of(
    "a folder or a list of folders (strings)",
    {"type": "string"},
    {"type": "array", "items": {"type": "string"}},
)
#: A scalar for every joint, or one number per joint (a flat, non-empty list).
NUMBERS = _one_of(
    "a number or a list of numbers",
    {"type": "number"},
    {"type": "array", "items": {"type": "number"}, "minItems": 1},
)
#: A fixed value, or a range [low, high].
RANGE = _one_of(
    "a number or [low, high]",
    {"type": "number"},
    {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
)
#: name = number, e.g. ``locked_joints = { finger = 0.02 }``.
NAMED_NUMBERS = _fragment(
    "a table of name = number", type="object", additionalProperties={"type": "number"}
)

#: name = value, a string (or a number or boolean, written as text), e.g. ``xacro_args =
#: { arm_id = "fr3", hand = true }``.
NAMED_VALUES = _fragment(
    "a table of name = string",
    type="object",
    additionalProperties={"type": ["string", "number", "boolean"]},
)


def one_of(expected: str, *fragments: dict[str, Any]) -> dict[str, Any]:
    """A field that takes any of ``fragments`` (their own phrases are replaced by ``expected``)."""
    return _one_of(expected, *({k: v for k, v in f.items() if k != "expected"} for f in fragments))


def table_schema(
    tables: Mapping[str, Mapping[str, dict[str, Any]]],
    *,
    open_tables: Mapping[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """The JSON Schema of a TOML document made of tables of typed keys.

    Args:
        tables: Table name -> key -> fragment (:data:`NUMBER`, ...). No other key is allowed.
        open_tables: Tables whose keys are free (checked later, e.g. gain names), with the
            type of every value.
    """
    properties: dict[str, Any] = {}
    for name, keys in tables.items():
        properties[name] = {
            "type": "object",
            "properties": dict(keys),
            "additionalProperties": False,
        }
    for name, value in (open_tables or {}).items():
        properties[name] = {"type": "object", "additionalProperties": value}
    return {
        "$schema": DIALECT,
        "type": "object",
        "properties": properties,
        "additionalProperties": False,
    }


def field_name(table: str, key: str) -> str:
    """The default name of a field in messages: ``[simulation] duration``."""
    return f"[{table}] {key}"


def validate(
    document: Any,
    schema: Mapping[str, Any],
    *,
    name: Callable[[str, str], str] = field_name,
) -> None:
    """Check a parsed TOML document against a schema of :func:`table_schema`.

    Args:
        document: The parsed document (a dict of tables).
        schema: Its schema.
        name: ``name(table, key)``: how a field is called in the messages.

    Raises:
        ParameterError: For the first problem in document order: an unknown table or key
            (naming the allowed ones), a table that is not a table, or a value of the wrong
            type (naming the field, the value and the expected type).
    """
    from jsonschema import Draft202012Validator
    from jsonschema.validators import extend

    validator = _validator_class(Draft202012Validator, extend)(schema)
    errors = sorted(validator.iter_errors(document), key=lambda e: [str(p) for p in e.path])
    if not errors:
        return
    error = errors[0]
    path = list(error.path)
    tables = schema.get("properties", {})
    if not path:
        if error.validator == "additionalProperties":
            unknown = sorted(set(document) - set(tables))[0]
            raise ParameterError("table", f"[{unknown}]", ", ".join(f"[{t}]" for t in tables))
        raise ParameterError("configuration", document, "a TOML document of tables")
    table = str(path[0])
    content = document[table]
    if len(path) == 1:
        if error.validator == "additionalProperties":
            keys = tables[table].get("properties", {})
            unknown = sorted(set(content) - set(keys))[0]
            raise ParameterError(f"[{table}] key", unknown, ", ".join(sorted(keys)))
        raise ParameterError(f"[{table}]", content, "a table")
    key = str(path[1])
    field = tables[table].get("properties", {}).get(key) or tables[table].get(
        "additionalProperties", {}
    )
    expected = field.get("expected", error.message) if isinstance(field, dict) else error.message
    raise ParameterError(name(table, key), content[key], _not(content[key], expected))


def _not(value: Any, expected: str) -> str:
    """``expected``, and what the value is instead when that is the usual confusion."""
    if isinstance(value, bool) and "true or false" not in expected:
        return f"{expected} (a boolean is not a number)"
    if isinstance(value, str) and "string" not in expected and "path" not in expected:
        return f"{expected} (not a string)"
    return expected


_VALIDATORS: dict[Any, Any] = {}


def _validator_class(base: Any, extend: Any) -> Any:
    """``base`` with TOML's types: an integer is a Python int (not a bool, not ``2.0``)."""
    if base not in _VALIDATORS:
        checker = base.TYPE_CHECKER.redefine(
            "integer", lambda _, value: isinstance(value, int) and not isinstance(value, bool)
        )
        _VALIDATORS[base] = extend(base, type_checker=checker)
    return _VALIDATORS[base]
