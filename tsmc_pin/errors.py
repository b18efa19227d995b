"""Errors raised by tsmc_pin.

Every error the toolkit raises on purpose derives from :class:`TsmcPinError` and carries the
offending data as attributes, so callers can react to it and the CLI can print one clear line.
Errors about a bad value also derive from :class:`ValueError`, so ``except ValueError`` works.
Every error pickles with its attributes (a sweep's worker processes send them back). The
attributes hold the data as it was; the messages show it through
:func:`tsmc_pin._text.printable`, so a name from a file cannot put escape sequences on a
terminal.

The hierarchy::

    TsmcPinError
    ├── UrdfError(path, reason, hint)            (also ValueError)
    │   ├── MeshError(path, reason, hint, mesh, status)
    │   └── UrdfProblems(path, problems)         (several UrdfErrors of one file at once)
    ├── ModelError(reason, hint)                 (also ValueError)
    ├── ParameterError(name, value, allowed, hint)   (also ValueError)
    │   ├── InvalidGainError
    │   └── UnreachableTarget(frame, target, distance, angle, where, hint)
    ├── ResourceLimitError(what, resource, needed, limit, variable, detail, hint)
    │                                            (also ValueError: a request too large)
    ├── SimulationError                          (also RuntimeError)
    │   └── SimulationDiverged(t, state, reason, joint, result)
    ├── OutputError(path, reason, hint)          (also OSError)
    ├── InputError(path, reason, hint)           (also OSError: a result file that is not one)
    └── ViewerError(reason, hint)                (also RuntimeError: Meshcat not reachable)

    RunInterrupted(t, result)                    (a KeyboardInterrupt: Ctrl-C with the part done)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ._text import format_bytes, format_seconds, printable


class TsmcPinError(Exception):
    """Base class of every error tsmc_pin raises on purpose.

    Attributes:
        hint: Optional advice on how to fix the problem, shown by the CLI.
    """

    hint: str | None = None


class UrdfError(TsmcPinError, ValueError):
    """A URDF file cannot be read or describes something the toolkit refuses.

    Attributes:
        path: The URDF file (or ``"<string>"`` for XML text).
        reason: What is wrong, in a few words.
    """

    def __init__(self, path: str | Path, reason: str, hint: str | None = None) -> None:
        self.path = str(path)
        self.reason = reason
        self.hint = hint
        super().__init__(f"{printable(self.path)}: {printable(reason)}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.reason, self.hint))


class MeshError(UrdfError):
    """A mesh file, or a file it names, is refused: broken, unreadable or beyond a size bound.

    Attributes:
        path: The URDF whose mesh it is (or the mesh itself when it was checked alone).
        reason: What is wrong, naming the link and the file.
        mesh: The mesh file, or None.
        status: ``"broken"`` (not a valid file of its format), ``"too large"`` (beyond a bound
            of :class:`~tsmc_pin.descriptions.mesh_files.MeshLimits`), ``"missing"`` or
            ``"refused"`` (a file it needs is not there, or lies outside the allowed folders).
    """

    def __init__(
        self,
        path: str | Path,
        reason: str,
        hint: str | None = None,
        mesh: str | Path | None = None,
        status: str = "broken",
    ) -> None:
        super().__init__(path, reason, hint)
        self.mesh = None if mesh is None else str(mesh)
        self.status = status

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.reason, self.hint, self.mesh, self.status))


class UrdfProblems(UrdfError):
    """Several problems of one description, reported together in one line.

    Attributes:
        problems: The problems, each a :class:`UrdfError`, in the order the checks report
            them (the file's order); ``reason`` lists the first :data:`SHOWN` of them.
    """

    #: How many problems the one-line message spells out; the rest are counted.
    SHOWN = 5

    def __init__(self, path: str | Path, problems: Sequence[UrdfError]) -> None:
        self.problems = tuple(problems)
        shown = "; ".join(p.reason for p in self.problems[: self.SHOWN])
        more = len(self.problems) - self.SHOWN
        if more > 0:
            shown += f"; and {more} more (tsmc-pin inspect lists them all)"
        hints = list(dict.fromkeys(p.hint for p in self.problems if p.hint))
        super().__init__(path, f"{len(self.problems)} problems: {shown}", "; ".join(hints) or None)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.problems))


class ModelError(TsmcPinError, ValueError):
    """A dynamics model is unusable or a call does not fit it (sizes, singular inertia)."""

    def __init__(self, reason: str, hint: str | None = None) -> None:
        self.reason = reason
        self.hint = hint
        super().__init__(printable(reason))

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.reason, self.hint))


class ParameterError(TsmcPinError, ValueError):
    """A parameter is outside its allowed range, of the wrong size, or not finite.

    Attributes:
        name: Name of the parameter, as the user wrote it (``"dt"``, ``"q0"``, ...).
        value: The offending value.
        allowed: Human-readable description of the allowed values (``"> 0"``, ``"(1, 2)"``).
    """

    def __init__(self, name: str, value: Any, allowed: str, hint: str | None = None) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        self.hint = hint
        super().__init__(printable(f"{name} = {_short(value)} is not allowed: expected {allowed}"))

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.name, self.value, self.allowed, self.hint))


class InvalidGainError(ParameterError):
    """A controller gain is outside its allowed range."""


class UnreachableTarget(ParameterError):
    """Inverse kinematics cannot bring a frame to a task-space target.

    Attributes:
        frame: Name of the frame.
        target: The target position in [m] (world frame).
        distance: Position error in [m] the IK could not close (its best attempt).
        angle: Orientation error in [rad] it could not close, or None (position only).
        where: Which target or part of the path (``"target 2"``).
    """

    def __init__(
        self,
        frame: str,
        target: Any,
        distance: float,
        angle: float | None = None,
        where: str = "target",
        hint: str | None = None,
    ) -> None:
        self.frame = frame
        self.target = target
        self.distance = float(distance)
        self.angle = None if angle is None else float(angle)
        self.where = where
        super().__init__(f"{where} of frame {frame!r}", target, "a reachable pose", hint)
        short = f" and {self.angle:.3g} rad" if self.angle is not None else ""
        self.args = (
            f"frame {frame!r} cannot reach {where} at {_short(target)} m: the IK stops "
            f"{self.distance:.3g} m{short} short of it",
        )

    def __str__(self) -> str:
        return str(self.args[0])

    def __reduce__(self) -> tuple[Any, ...]:
        return (
            type(self),
            (self.frame, self.target, self.distance, self.angle, self.where, self.hint),
        )


class ResourceLimitError(TsmcPinError, ValueError):
    """A request would need more memory or time than the limits allow (see
    :mod:`tsmc_pin.bounds`); refused before any work.

    Attributes:
        what: The request (``"this simulation"``).
        resource: ``"memory"`` or ``"time"``.
        needed: The estimate, in bytes or [s].
        limit: The limit, in bytes or [s].
        variable: The environment variable that sets the limit.
        detail: The sizes the estimate comes from.
    """

    def __init__(
        self,
        what: str,
        resource: str,
        needed: float,
        limit: float,
        variable: str,
        detail: str = "",
        hint: str | None = None,
    ) -> None:

        self.what = what
        self.resource = resource
        self.needed = float(needed)
        self.limit = float(limit)
        self.variable = variable
        self.detail = detail
        self.hint = hint
        sizes = f" ({detail})" if detail else ""
        if resource == "memory":
            text = (
                f"{what}{sizes} needs about {format_bytes(needed)} of memory, more than the "
                f"limit of {format_bytes(limit)} ({variable})"
            )
        else:
            text = (
                f"{what}{sizes} would take at least {format_seconds(needed)}, more than the "
                f"limit of {format_seconds(limit)} ({variable})"
            )
        super().__init__(text)

    def __reduce__(self) -> tuple[Any, ...]:
        return (
            type(self),
            (
                self.what,
                self.resource,
                self.needed,
                self.limit,
                self.variable,
                self.detail,
                self.hint,
            ),
        )


class SimulationError(TsmcPinError, RuntimeError):
    """A simulation could not be carried out."""


class SimulationDiverged(SimulationError):
    """The simulated state became non-finite or exploded.

    Attributes:
        t: Simulation time in [s] at which the divergence was detected.
        state: The last state ``(q, v)`` that was computed, possibly non-finite.
        joint: Name of the first joint whose state is bad, if known.
        result: The partial :class:`tsmc_pin.Result` up to (excluding) time ``t``, if any.
    """

    def __init__(
        self,
        t: float,
        state: Any,
        reason: str,
        joint: str | None = None,
        result: Any = None,
    ) -> None:
        self.t = float(t)
        self.state = state
        self.reason = reason
        self.joint = joint
        self.result = result
        where = f" at joint {joint!r}" if joint else ""
        super().__init__(f"simulation diverged at t = {self.t:.6g} s{where}: {reason}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.t, self.state, self.reason, self.joint, self.result))


class OutputError(TsmcPinError, OSError):
    """An output file cannot be written.

    Attributes:
        path: The file that could not be written.
        reason: Why.
    """

    def __init__(self, path: str | Path, reason: str, hint: str | None = None) -> None:
        self.path = str(path)
        self.reason = reason
        self.hint = hint
        super().__init__(str(self))

    def __str__(self) -> str:  # OSError's own __str__ would show its errno fields
        return f"cannot write {printable(self.path)}: {printable(self.reason)}"

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.reason, self.hint))


class InputError(TsmcPinError, OSError):
    """An input file (a saved result, a configuration) is missing, unreadable or not what it
    should be.

    Attributes:
        path: The file.
        reason: Why it cannot be used.
    """

    def __init__(self, path: str | Path, reason: str, hint: str | None = None) -> None:
        self.path = str(path)
        self.reason = reason
        self.hint = hint
        super().__init__(str(self))

    def __str__(self) -> str:  # OSError's own __str__ would show its errno fields
        return f"cannot read {printable(self.path)}: {printable(self.reason)}"

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.reason, self.hint))


class ViewerError(TsmcPinError, RuntimeError):
    """The Meshcat viewer could not be started, reached or driven.

    Attributes:
        reason: What went wrong.
    """

    def __init__(self, reason: str, hint: str | None = None) -> None:
        self.reason = reason
        self.hint = hint
        super().__init__(reason)


class RunInterrupted(KeyboardInterrupt):
    """A run was interrupted (Ctrl-C) and keeps what was done.

    A :class:`KeyboardInterrupt`, not a :class:`TsmcPinError`: ``except Exception`` does not
    swallow it, and the CLI exits with status 130 after saving :attr:`result`.

    Attributes:
        t: Simulation time in [s] reached, or None.
        result: The partial result (a :class:`tsmc_pin.Result`, a list of sweep rows, ...).
    """

    def __init__(self, t: float | None = None, result: Any = None) -> None:
        self.t = None if t is None else float(t)
        self.result = result
        where = "" if self.t is None else f" at t = {self.t:.6g} s"
        super().__init__(f"interrupted{where}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.t, self.result))


def _short(value: Any, limit: int = 60) -> str:
    """Return a short printable form of ``value`` for error messages."""
    text = repr(value)
    if (isinstance(value, Sequence) and not isinstance(value, str)) or hasattr(value, "shape"):
        try:
            import numpy as np

            array = np.asarray(value)
            if array.dtype.kind in "iuf":  # numbers: numpy's short form; anything else as is
                text = np.array2string(array, precision=6, threshold=8)
        except Exception:  # ragged lists and the like keep their repr
            pass
    text = " ".join(text.split())  # one line: numpy prints 2-D arrays over several
    return text if len(text) <= limit else text[: limit - 3] + "..."
