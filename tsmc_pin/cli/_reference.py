"""``--reference KIND`` and its parameters as options, made from the registry of references.

Every parameter of every registered kind (:data:`tsmc_pin.references.REFERENCES`) is one
option named as its TOML key, with dashes: ``target`` is ``--target``, ``end_time`` is
``--end-time``. Numbers per joint follow the option (``--target 0.5 -0.3 0.2``); a list of
points is given one point per use of the option, or several separated by ``;`` as in a
MATLAB matrix (``--points 0 0 0 --points 0.5 0.2 0`` is ``--points "0 0 0; 0.5 0.2 0"``); a
boolean is ``--stop`` or ``--no-stop``. Which kind takes which parameter, and what it accepts,
is the registry's: the options are checked by its :class:`~tsmc_pin.references.ParameterSpec`
when the reference is built, and a refusal names the option.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Mapping
from typing import Any

from ..errors import ParameterError, UnreachableTarget
from ..references import REFERENCES, ParameterSpec
from ._common import finite_float, vector

_TITLE = "reference (--reference KIND and its parameters, as the [reference] keys of a file)"


def option(name: str) -> str:
    """The option of a parameter: ``end_time`` -> ``--end-time``."""
    return "--" + name.replace("_", "-")


def parameters() -> dict[str, tuple[ParameterSpec, list[str]]]:
    """Every parameter name of the registered kinds, with its spec and the kinds that take it.

    Raises:
        ValueError: If two kinds give one name different kinds of value (one option could not
            serve both).
    """
    found: dict[str, tuple[ParameterSpec, list[str]]] = {}
    for kind, spec in REFERENCES.items():
        for parameter in spec.all_parameters:
            if parameter.name not in found:
                found[parameter.name] = (parameter, [kind])
                continue
            known, kinds = found[parameter.name]
            if (known.kind, known.choices, known.width) != (
                parameter.kind,
                parameter.choices,
                parameter.width,
            ):
                raise ValueError(
                    f"reference parameter {parameter.name!r} means different things in "
                    f"{kinds[0]} and {kind}: one option cannot take both"
                )
            kinds.append(kind)
    return found


def add_reference_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--reference KIND`` and one option per parameter of the registered kinds."""
    group = parser.add_argument_group(_TITLE)
    group.add_argument(
        "--reference",
        choices=tuple(REFERENCES),
        default=None,
        metavar="KIND",
        help=f"what the arm tracks: {', '.join(REFERENCES)} (default: the preset's sinusoid; "
        "see docs/references.md); the options below are its parameters",
    )
    every = len(REFERENCES)
    for name, (spec, users_of) in parameters().items():
        users = "every kind" if len(users_of) == every else ", ".join(users_of)
        help_text = f"{spec.describe()}; {users}".replace("%", "%%")
        flag = option(name)
        if spec.kind == "boolean":
            group.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=None, help=help_text
            )
        elif spec.kind == "choice":
            group.add_argument(flag, choices=spec.choices, default=None, help=help_text)
        elif spec.kind in ("string", "path"):
            group.add_argument(flag, default=None, metavar=name.upper(), help=help_text)
        elif spec.kind == "integer":
            group.add_argument(flag, type=_integer, default=None, metavar="N", help=help_text)
        elif spec.kind == "number":
            group.add_argument(flag, type=finite_float, default=None, metavar="X", help=help_text)
        elif spec.kind in ("joints", "per-joint"):
            group.add_argument(
                flag, type=finite_float, nargs="+", default=None, metavar="X", help=help_text
            )
        else:  # points
            group.add_argument(
                flag,
                nargs="+",
                action="append",
                default=None,
                metavar="X",
                help=f"{help_text}; one point per use, or points separated by ';'",
            )


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def option_defaults() -> dict[str, Any]:
    """The reference options with their defaults (None: not given), for ``--config``'s check."""
    return {"reference": None, **{name: None for name in parameters()}}


def given(args: argparse.Namespace) -> list[str]:
    """The reference options given on the command line, as written (``--target``)."""
    return [option(name) for name in option_defaults() if getattr(args, name, None) is not None]


def reference_files(reference: Any) -> dict[str, Any]:
    """The files a ``[reference]`` table reads (its ``path`` parameters), named for the output
    check's inputs (an output must not replace the recording the run follows)."""
    if not isinstance(reference, Mapping) or reference.get("kind") not in REFERENCES:
        return {}
    spec = REFERENCES[reference["kind"]]
    return {
        f"the reference's {parameter.name}": reference[parameter.name]
        for parameter in spec.all_parameters
        if parameter.kind == "path" and isinstance(reference.get(parameter.name), str)
    }


def reference_table(args: argparse.Namespace) -> dict[str, Any] | None:
    """The ``[reference]`` table of the options (``kind`` and the parameters given), or None
    when there is no ``--reference``.

    Raises:
        ParameterError: For a parameter option without ``--reference``, one the kind does not
            take (naming the options it does), or a list of points that is not numbers.
    """
    kind = getattr(args, "reference", None)
    options = [name for name in parameters() if getattr(args, name, None) is not None]
    if kind is None:
        if options:
            _, kinds = parameters()[options[0]]
            raise ParameterError(
                option(options[0]),
                _value(getattr(args, options[0])),
                f"--reference {' or '.join(kinds)} with it",
            )
        return None
    spec = REFERENCES[kind]
    table: dict[str, Any] = {"kind": kind}
    for name in options:
        if name not in spec.parameter_names:
            takes = ", ".join(option(p) for p in spec.parameter_names)
            raise ParameterError(
                option(name),
                _value(getattr(args, name)),
                f"an option of --reference {kind}: {takes}",
            )
        parameter = spec.parameter(name)
        value = getattr(args, name)
        if parameter.kind == "points":
            value = points(option(name), value)
        elif parameter.kind == "per-joint":
            value = vector(value)
        table[name] = value
    return table


_SEPARATOR = re.compile(r"[\s,]+")


def points(flag: str, uses: list[list[str]]) -> list[list[float]]:
    """The points of a repeatable ``--points``-like option: each use one point, or points
    separated by ``;`` (numbers separated by spaces or commas; brackets are ignored).

    Raises:
        ParameterError: Naming the option, for a token that is not a finite number, or no
            point at all.
    """
    text = "; ".join(" ".join(use) for use in uses)
    rows: list[list[float]] = []
    for use in uses:
        for chunk in " ".join(use).split(";"):
            tokens = [t for t in _SEPARATOR.split(chunk.replace("[", " ").replace("]", " ")) if t]
            if not tokens:
                continue  # "a; b;": a trailing ';'
            row = []
            for token in tokens:
                try:
                    number = float(token)
                except ValueError:
                    number = math.nan
                if not math.isfinite(number):
                    why = f"finite numbers ({token[:30]!r} is not one), ';' between points"
                    raise ParameterError(flag, text, why)
                row.append(number)
            rows.append(row)
    if not rows:
        raise ParameterError(flag, text, "at least one point of numbers")
    return rows


def _value(value: Any) -> Any:
    if isinstance(value, list) and value and isinstance(value[0], list):
        return "; ".join(" ".join(map(str, use)) for use in value)
    return vector(value) if isinstance(value, list) else value


def named(error: Exception) -> Exception:
    """A refusal of a reference parameter, said of its option: ``[reference] target of joint
    j1`` -> ``--target of joint j1``; an unreachable task-space target, of ``--positions``."""
    if isinstance(error, UnreachableTarget):
        if not str(error).startswith("--"):
            error.args = (f"--positions: {error.args[0]}",)
        return error
    if type(error) is ParameterError and error.name.startswith("[reference]"):
        rest = error.name.removeprefix("[reference]").strip()
        key, _, tail = rest.partition(" ")
        flag = "--reference" if key in ("", "kind") else option(key)
        if key in ("", "kind") or key in parameters():
            name = f"{flag} {tail}".strip() if key else flag
            return ParameterError(name, error.value, error.allowed, error.hint)
    return error
