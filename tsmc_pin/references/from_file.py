r"""Recorded trajectories: a CSV file of joint positions (and rates), or a saved result.

**CSV.** Comma-separated, UTF-8, one header line naming the columns, then one line per
sample; lines starting with ``#`` and blank lines are skipped. The columns, in any order:

* ``t`` (or ``time``): the sample time in [s], strictly increasing; the first sample is the
  reference's ``t = 0`` (a recording that starts at 1718000000.0 starts at 0).
* one position column per joint of the model, named as the joint (``panda_joint1``) or
  ``q:panda_joint1``, in [rad] or [m], tangent coordinates; they are mapped to the model's joint
  order by name, so the file may list them in any order. Every joint needs one.
* optionally ``v:NAME`` (velocities), and with them optionally ``a:NAME`` (accelerations), for
  every joint or for none.

**A saved result** (``.npz`` of :meth:`tsmc_pin.Result.save`, read by
:meth:`tsmc_pin.Result.load`): its joints mapped by name; ``signal = "state"`` replays what
the arm did (``x``, ``v``), ``"reference"`` what it was asked to do (``x_ref``, ``v_ref``,
``a_ref``).

**Between the samples** the reference is a spline through them, evaluated wherever the
simulator asks (at its control period and, with ``control = "continuous"``, its stages): with
q, v and a, the quintic Hermite spline that matches all three at every sample; with q and v,
the same with the accelerations of a cubic spline through v; with q only, a cubic smoothing
spline (:func:`scipy.interpolate.make_smoothing_spline`, its smoothing chosen by generalized
cross-validation unless ``smoothing`` is given; 0 interpolates), whose first two derivatives
are v and a. Each has continuous acceleration (Assumption 2). After the last sample the
reference holds the last position at rest: a recording that ends moving makes its velocity
jump there (logged as a warning).

**The file is untrusted input**: a regular file of at most :data:`MAX_CSV_BYTES` bytes
(:data:`MAX_RESULT_BYTES` for a result), UTF-8, at most :data:`MAX_ROWS` samples, decimal
numbers only (no ``nan``, ``inf``, ``1_000`` or ``0x10``), finite, every line as wide as the
header, time strictly increasing; each refusal is one :class:`~tsmc_pin.errors.InputError`
line naming the file, the line and what is wrong.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .._validation import as_finite
from ..errors import InputError, ParameterError
from ..fileio import read_input
from ..models.base import DynamicsModel, FloatArray
from ..result import Result
from .limits import JointLimits
from .registry import ParameterSpec, ReferenceSpec
from .spline import SplineReference, as_ppoly

logger = logging.getLogger(__name__)

#: Largest CSV file, in bytes.
MAX_CSV_BYTES = 64 << 20
#: Largest result file, in bytes.
MAX_RESULT_BYTES = 512 << 20
#: Most samples in a file.
MAX_ROWS = 1_000_000
#: Fewest samples: a smoothing spline needs 5, a Hermite spline 2.
MIN_ROWS_POSITIONS_ONLY = 5
MIN_ROWS_WITH_VELOCITY = 2
#: Share of a joint's speed limit above which a recording "ends moving" (warned about).
END_SPEED = 1e-2

_NUMBER = re.compile(r"\s*[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\s*")
_TIME_NAMES = ("t", "time")

Signal = Literal["state", "reference"]


class RecordedReference(SplineReference):
    """A reference through recorded samples (see the module docstring).

    Args:
        times: Sample times in [s], strictly increasing, ``(m,)``; shifted to start at 0.
        positions: Joint positions ``(m, nv)`` in model order.
        velocities: Joint velocities ``(m, nv)``, or None.
        accelerations: Joint accelerations ``(m, nv)`` (only with velocities), or None.
        limits: Joint limits; the samples must lie within the position limits.
        smoothing: Smoothing of the positions-only spline (scipy's ``lam``, >= 0); default
            chosen by generalized cross-validation.
        source: Where the samples come from, for messages.

    Raises:
        ParameterError: If the sizes disagree, a value is not finite, the times do not
            increase, there are too few samples, or a sample is outside the joint limits.
    """

    def __init__(
        self,
        times: Any,
        positions: Any,
        velocities: Any = None,
        accelerations: Any = None,
        *,
        limits: JointLimits,
        smoothing: float | None = None,
        source: str = "samples",
    ) -> None:
        from scipy.interpolate import BPoly, CubicSpline, PPoly, make_smoothing_spline

        self.source = source
        t = np.asarray(times, dtype=np.float64)
        x = limits.check_positions(f"{source} positions", positions)
        if t.ndim != 1 or x.ndim != 2 or len(t) != len(x) or not np.all(np.isfinite(t)):
            raise ParameterError(f"{source} times", t.shape, f"{len(x)} finite sample times")
        if np.any(np.diff(t) <= 0):
            k = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise ParameterError(
                f"{source} time of sample {k + 1}",
                float(t[k + 1]),
                f"> {t[k]:.9g} (after the previous)",
            )
        v = None if velocities is None else _samples(f"{source} velocities", velocities, x.shape)
        a = (
            None
            if accelerations is None
            else _samples(f"{source} accelerations", accelerations, x.shape)
        )
        if a is not None and v is None:
            raise ParameterError(f"{source} accelerations", "without velocities", "velocities too")
        fewest = MIN_ROWS_POSITIONS_ONLY if v is None else MIN_ROWS_WITH_VELOCITY
        if len(t) < fewest:
            raise ParameterError(f"{source} samples", len(t), f"at least {fewest}")
        if smoothing is not None:
            smoothing = as_finite("smoothing", smoothing)
            if smoothing < 0:
                raise ParameterError("smoothing", smoothing, ">= 0")
        t = t - t[0]
        self.times, self.positions = t, x
        self.velocities, self.accelerations = v, a
        if v is None:
            columns = [
                as_ppoly(make_smoothing_spline(t, x[:, j], lam=smoothing))
                for j in range(x.shape[1])
            ]
            spline: Any = PPoly(np.stack([c.c for c in columns], axis=-1), columns[0].x)
        else:
            if a is None:
                a = CubicSpline(t, v, axis=0)(t, 1)
            spline = BPoly.from_derivatives(t, np.stack([x, v, a], axis=1))
            _warn_if_inconsistent(source, t, x, v)
        super().__init__(spline, float(t[-1]))
        end_speed = np.abs(self._velocity(t[-1]))
        if np.any(end_speed > END_SPEED * limits.velocity):
            logger.warning(
                "%s ends moving (|v| up to %.3g at t = %.6g s): the reference holds the last "
                "position after it, so its velocity jumps to 0 there",
                source,
                float(end_speed.max()),
                t[-1],
            )

    def __repr__(self) -> str:
        return (
            f"RecordedReference({self.source}, {len(self.times)} samples, {self._duration:.4g} s)"
        )


def _samples(name: str, value: Any, shape: tuple[int, ...]) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != shape:
        raise ParameterError(name, array.shape, f"shape {shape}")
    if not np.all(np.isfinite(array)):
        raise ParameterError(name, "not finite", "finite numbers")
    return array


def _warn_if_inconsistent(source: str, t: FloatArray, x: FloatArray, v: FloatArray) -> None:
    """Log a warning when the velocities are not the derivative of the positions (10 %)."""
    from scipy.interpolate import CubicSpline

    if len(t) < 4:
        return
    derivative = CubicSpline(t, x, axis=0)(t, 1)
    scale = np.maximum(np.max(np.abs(v), axis=0), 1e-9)
    worst = np.max(np.abs(derivative - v), axis=0) / scale
    if np.any(worst > 0.1):
        logger.warning(
            "%s: the velocities differ from the derivative of the positions by up to %.0f %% "
            "of their range; the reference matches both at the samples",
            source,
            100 * float(worst.max()),
        )


def _joint_order(
    source: Path, names: Sequence[str], model_names: Sequence[str], what: str
) -> list[int]:
    """Index into ``names`` of each model joint; refuse missing or unknown names."""
    missing = [name for name in model_names if name not in names]
    unknown = [name for name in names if name not in model_names]
    if unknown:
        raise InputError(
            source,
            f"{what} {', '.join(repr(n) for n in unknown[:5])} "
            f"{'is not a joint' if len(unknown) == 1 else 'are not joints'} of the model "
            f"(its joints: {', '.join(model_names)})",
        )
    if missing:
        raise InputError(source, f"no {what} for joint {', '.join(missing)}")
    return [list(names).index(name) for name in model_names]


def read_csv(path: str | Path, model_names: Sequence[str]) -> tuple[Any, ...]:
    """Parse a trajectory CSV: ``(t, q, v or None, a or None, line numbers)``, q, v and a in
    model order, one line number per sample.

    Raises:
        InputError: If the file is refused (see the module docstring), naming the line.
    """
    source = Path(path).expanduser()
    data = read_input(source, what="CSV file", max_bytes=MAX_CSV_BYTES)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(source, f"not UTF-8 text (byte {err.start})") from None
    text = text.removeprefix("\ufeff")  # the byte order mark of spreadsheets' "CSV UTF-8"
    lines = [
        (number, line)
        for number, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        raise InputError(source, "the file has no header line")
    header_line, header = lines[0]
    columns = [name.strip() for name in header.split(",")]
    widest = 1 + 3 * len(model_names)  # t, and q, v:, a: of every joint
    if len(columns) > widest:
        raise InputError(
            source,
            f"line {header_line} has {len(columns)} columns, more than the {widest} of a "
            f"model of {len(model_names)} joints (t, and q, v:, a: of each joint)",
        )
    if len(set(columns)) != len(columns):
        twice = sorted({c for c in columns if columns.count(c) > 1})
        raise InputError(source, f"line {header_line}: column {twice[0]!r} appears twice")
    times = [i for i, c in enumerate(columns) if c.lower() in _TIME_NAMES]
    if len(times) != 1:
        raise InputError(
            source,
            f"line {header_line}: the header needs exactly one time column 't' (got {columns})",
        )
    groups: dict[str, dict[str, int]] = {"q": {}, "v": {}, "a": {}}
    for i, column in enumerate(columns):
        if i == times[0]:
            continue
        prefix, colon, name = column.partition(":")
        if not colon or prefix not in groups:
            prefix, name = "q", column  # a bare joint name (which may hold a colon)
        if not name:
            raise InputError(source, f"line {header_line}: column {column!r} names no joint")
        if name in groups[prefix]:
            raise InputError(
                source, f"line {header_line}: two columns give {prefix}: of joint {name!r}"
            )
        groups[prefix][name] = i
    order = {
        key: _joint_order(
            source, list(group), model_names, f"{'position' if key == 'q' else key + ':'} column"
        )
        for key, group in groups.items()
        if group or key == "q"
    }
    if "a" in order and "v" not in order:
        raise InputError(source, "a: columns need v: columns too")
    if len(lines) - 1 > MAX_ROWS:
        raise InputError(source, f"{len(lines) - 1} samples, more than the limit of {MAX_ROWS}")
    values = np.empty((len(lines) - 1, len(columns)))
    for row, (number, line) in enumerate(lines[1:]):
        cells = line.split(",")
        if len(cells) != len(columns):
            raise InputError(
                source, f"line {number} has {len(cells)} values, the header names {len(columns)}"
            )
        for k, cell in enumerate(cells):
            if not _NUMBER.fullmatch(cell):
                raise InputError(
                    source,
                    f"line {number}, column {columns[k]!r}: {cell.strip()[:30]!r} is not a number",
                )
        values[row] = [float(cell) for cell in cells]
        if not np.all(np.isfinite(values[row])):
            k = int(np.flatnonzero(~np.isfinite(values[row]))[0])
            raise InputError(
                source, f"line {number}, column {columns[k]!r}: the number is too large"
            )
    t = values[:, times[0]]
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise InputError(
            source,
            f"line {lines[k + 1][0]}: time {t[k]:.9g} s does not increase (the previous line has "
            f"{t[k - 1]:.9g} s)",
        )
    parts: list[Any] = [t]
    for key in ("q", "v", "a"):
        if key in order:
            indices = [list(groups[key].values())[i] for i in order[key]]
            parts.append(values[:, indices])
        else:
            parts.append(None)
    parts.append(np.array([number for number, _ in lines[1:]]))
    return tuple(parts)


def csv_reference(
    path: str | Path,
    model: DynamicsModel,
    *,
    limits: JointLimits | None = None,
    smoothing: float | None = None,
) -> RecordedReference:
    """The reference recorded in a CSV file (format in the module docstring).

    Raises:
        InputError: If the file is refused (see the module docstring), a sample leaves the
            joint limits or there are too few samples, naming the line.
    """
    source = Path(path).expanduser()
    t, q, v, a, numbers = read_csv(source, model.joint_names)
    limits = JointLimits.from_model(model) if limits is None else limits
    fewest = MIN_ROWS_POSITIONS_ONLY if v is None else MIN_ROWS_WITH_VELOCITY
    if len(t) < fewest:
        raise InputError(
            source,
            f"{len(t)} samples; a reference needs at least {fewest}"
            + (" from positions only (a smoothing spline)" if v is None else ""),
        )
    outside = (q < limits.lower) | (q > limits.upper)
    if np.any(outside):
        row, joint = (int(i) for i in np.argwhere(outside)[0])
        raise InputError(
            source,
            f"line {numbers[row]}: {limits.names[joint]} = {q[row, joint]:.9g} is outside its "
            f"limits [{limits.lower[joint]:.6g}, {limits.upper[joint]:.6g}]",
        )
    return RecordedReference(t, q, v, a, limits=limits, smoothing=smoothing, source=str(source))


def result_reference(
    path: str | Path,
    model: DynamicsModel,
    *,
    signal: Signal = "state",
    limits: JointLimits | None = None,
) -> RecordedReference:
    """The motion (``"state"``) or the reference (``"reference"``) of a saved result.

    Raises:
        InputError: If the file is refused or not a result, its joints are not the model's, or
            a sample leaves the joint limits.
        ParameterError: If ``signal`` is unknown.
    """

    if signal not in ("state", "reference"):
        raise ParameterError("signal", signal, "'state' or 'reference'")
    source = Path(path).expanduser()
    result = Result.load(source, max_bytes=MAX_RESULT_BYTES)
    names = list(result.joint_names)
    model_names = list(model.joint_names)
    if result.nv != model.nv:
        raise InputError(source, f"the result has {result.nv} joints, the model {model.nv}")
    if names == [f"dof{i + 1}" for i in range(result.nv)] and names != model_names:
        order = list(range(result.nv))  # unnamed joints: model order
    else:
        order = _joint_order(source, names, model_names, "joint")
    if signal == "state":
        x, v, a = result.x[:, order], result.v[:, order], None
    else:
        x, v, a = result.x_ref[:, order], result.v_ref[:, order], result.a_ref[:, order]
    try:
        return RecordedReference(
            result.t,
            x,
            v,
            a,
            limits=JointLimits.from_model(model) if limits is None else limits,
            source=f"{signal}",
        )
    except ParameterError as err:  # the samples of the file: a bad file, not a bad argument
        raise InputError(source, str(err)) from None


def _build(model: DynamicsModel, values: dict[str, Any]) -> RecordedReference:
    path: Path = values["path"]
    suffix = path.suffix.lower()
    if suffix == ".csv":
        if values["signal"] is not None:
            raise ParameterError("signal", values["signal"], "nothing for a CSV file")
        return csv_reference(path, model, smoothing=values["smoothing"])
    if suffix == ".npz":
        if values["smoothing"] is not None:
            raise ParameterError("smoothing", values["smoothing"], "nothing for a result file")
        return result_reference(path, model, signal=values["signal"] or "state")
    raise ParameterError("path", str(path), "a .csv file or a result's .npz")


FILE_SPEC = ReferenceSpec(
    "file",
    "a recorded trajectory: a CSV of t and joint positions (optionally v:, a:) by joint name, "
    "or a saved result's .npz; splined between the samples",
    (
        ParameterSpec("path", "path", "the .csv or .npz file", required=True),
        ParameterSpec(
            "smoothing",
            "number",
            "CSV with positions only: smoothing of the spline (scipy's lam; default by "
            "cross-validation, 0 interpolates)",
            low=0.0,
            low_inclusive=True,
        ),
        ParameterSpec(
            "signal",
            "choice",
            "result file: replay the arm's motion or its reference (default state)",
            choices=("state", "reference"),
        ),
    ),
    _build,
)
