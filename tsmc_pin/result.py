"""The result of a simulation: sampled arrays, metadata, metrics, and saving to ``.npz``.

Plots, the viewer and the CLI read a :class:`Result`; none of them re-simulates.
"""

from __future__ import annotations

import json
import logging
import struct
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import bounds, metrics
from .errors import InputError, ParameterError
from .fileio import atomic_paths, json_text, open_input, to_jsonable, write_npz
from .models.base import FloatArray

logger = logging.getLogger(__name__)

#: Arrays of a result, in the order they are saved. ``s`` may be absent.
ARRAYS = ("t", "q", "v", "x", "e", "q_ref", "x_ref", "v_ref", "a_ref", "tau", "s")
_TANGENT = ("v", "x", "e", "x_ref", "v_ref", "a_ref", "tau", "s")
#: The arrays of a run whose reference is in task space (all three or none), with their widths;
#: saved after :data:`ARRAYS`.
TASK_ARRAYS = {"tool": 3, "tool_ref": 3, "tool_error": 2}
_SAVED = (*ARRAYS, *TASK_ARRAYS)
#: Arrays a result may lack.
OPTIONAL = ("s", *TASK_ARRAYS)
FORMAT_VERSION = 1


@dataclass(frozen=True, eq=False)
class Result:
    """Sampled trajectory of a closed-loop run; every array has one row per sample time.

    Row ``k`` holds the true (not measured) state at ``t[k]``, the reference there, and the
    torque computed from the measurement at ``t[k]`` and held over ``[t[k], t[k+1])``. The last
    row's torque and sliding variable are computed at the final state but never applied.

    Attributes:
        t: Sample times in [s], shape ``(N,)``.
        q: Configurations, shape ``(N, nq)``.
        v: Joint velocities in [rad/s], shape ``(N, nv)``.
        x: Joint positions in tangent coordinates in [rad] (unwrapped), shape ``(N, nv)``.
        e: Tracking error ``difference(q_ref, q)`` on the true state, shape ``(N, nv)``.
        q_ref: Reference configurations, shape ``(N, nq)``.
        x_ref: Reference positions in tangent coordinates, shape ``(N, nv)``.
        v_ref: Reference velocities, shape ``(N, nv)``.
        a_ref: Reference accelerations, shape ``(N, nv)``.
        tau: Applied joint torques in [N m], shape ``(N, nv)``.
        s: Sliding variable (from the measured state), shape ``(N, nv)``, or None.
        tool: For a task-space reference: the actual position of its frame in the world in
            [m], shape ``(N, 3)``; else None (``metadata["task_space"]`` names the frame).
        tool_ref: The desired position of the frame, shape ``(N, 3)``, or None.
        tool_error: The frame's position error in [m] (distance from the desired position)
            and orientation error in [rad] (angle of the rotation from the desired
            orientation; NaN where the orientation is free), shape ``(N, 2)``, or None.
        joint_names: One name per degree of freedom.
        metadata: What produced the run (controller, plant, step, noise, assumptions...).
    """

    t: FloatArray
    q: FloatArray
    v: FloatArray
    x: FloatArray
    e: FloatArray
    q_ref: FloatArray
    x_ref: FloatArray
    v_ref: FloatArray
    a_ref: FloatArray
    tau: FloatArray
    s: FloatArray | None = None
    joint_names: tuple[str, ...] = ()
    metadata: dict[str, Any] = field(default_factory=dict)
    tool: FloatArray | None = None
    tool_ref: FloatArray | None = None
    tool_error: FloatArray | None = None

    def __post_init__(self) -> None:
        n = len(self.t)
        nv = self.v.shape[1] if self.v.ndim == 2 else -1
        for name in _SAVED[1:]:
            value = getattr(self, name)
            if value is None and name in OPTIONAL:
                continue
            if value.ndim != 2 or value.shape[0] != n:
                raise ParameterError(name, value.shape, f"an array of shape ({n}, ...)")
            if name in _TANGENT and value.shape[1] != nv:
                raise ParameterError(name, value.shape, f"shape ({n}, {nv})")
            if name in TASK_ARRAYS and value.shape[1] != TASK_ARRAYS[name]:
                raise ParameterError(name, value.shape, f"shape ({n}, {TASK_ARRAYS[name]})")
        given = [name for name in TASK_ARRAYS if getattr(self, name) is not None]
        if given and len(given) != len(TASK_ARRAYS):
            raise ParameterError("tool arrays", given, f"all of {', '.join(TASK_ARRAYS)} or none")
        if self.q_ref.shape != self.q.shape:
            raise ParameterError("q_ref", self.q_ref.shape, f"shape {self.q.shape}")
        if self.joint_names and len(self.joint_names) != nv:
            raise ParameterError("joint_names", self.joint_names, f"{nv} names")
        if not self.joint_names:
            object.__setattr__(self, "joint_names", tuple(f"dof{i + 1}" for i in range(nv)))

    # Shape.

    @property
    def nq(self) -> int:
        return int(self.q.shape[1])

    @property
    def nv(self) -> int:
        return int(self.v.shape[1])

    @property
    def duration(self) -> float:
        """Simulated time span in [s]."""
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    @property
    def e_dot(self) -> FloatArray:
        """Velocity error v - v_ref, shape ``(N, nv)``."""
        return self.v - self.v_ref

    @property
    def complete(self) -> bool:
        """False for the partial result of a run that diverged or was interrupted."""
        return "diverged" not in self.metadata and "interrupted" not in self.metadata

    # Metrics (see tsmc_pin.metrics).

    def iae(self) -> FloatArray:
        """Integrated absolute error per joint on the true angles, in [rad s] (Table II)."""
        return metrics.iae(self.t, self.e)

    def ise(self) -> FloatArray:
        """Integrated squared error per joint, in [rad^2 s]."""
        return metrics.ise(self.t, self.e)

    def rms_error(self) -> FloatArray:
        """RMS tracking error per joint, in [rad]."""
        return metrics.rms(self.t, self.e)

    def max_abs_error_final(self, window: float = 1.0) -> FloatArray:
        """Largest |e| per joint over the final ``window`` seconds, in [rad]."""
        return metrics.max_abs_final(self.t, self.e, window)

    def settling_time(self, tol: float = metrics.SETTLING_TOLERANCE) -> FloatArray:
        """Per joint, the time after which |e| stays within ``tol`` [rad] (NaN: never)."""
        return metrics.settling_time(self.t, self.e, tol)

    def chattering(self, start: float | None = None) -> FloatArray:
        """Total variation of the applied torque per joint, in [N m].

        Args:
            start: Count only from this time in [s] on (for instance after the transient,
                whose single large swing would otherwise dominate); default: the whole run.
        """
        tau = self.tau[:-1] if len(self.tau) > 1 else self.tau
        if start is not None:
            tau = tau[self.t[: len(tau)] >= start - 1e-12]
        return metrics.total_variation(tau)

    def torque_max(self) -> FloatArray:
        """Largest applied |tau| per joint, in [N m]."""
        return metrics.max_abs(self.tau[:-1] if len(self.tau) > 1 else self.tau)

    @property
    def task_frame(self) -> str | None:
        """The frame of a task-space reference, or None (no tool arrays)."""
        if self.tool_error is None:
            return None
        info = self.metadata.get("task_space")
        frame = info.get("frame") if isinstance(info, dict) else None
        return str(frame) if frame is not None else "tool"

    def task_space_summary(self, window: float = 1.0) -> dict[str, Any] | None:
        """The frame's errors of a task-space run: IAE (in [m s] and [rad s]), RMS and largest
        (in [m] and [rad]) over the run and over its final ``window`` seconds, for the
        position and the orientation (None where the orientation is free); None for a run
        without tool arrays."""
        if self.tool_error is None:
            return None
        summary: dict[str, Any] = {"frame": self.task_frame}
        for column, name in enumerate(("position", "orientation")):
            error = self.tool_error[:, column : column + 1]
            if not np.all(np.isfinite(error)):
                values = dict.fromkeys(("iae", "rms", "max", "max_final"))
            else:
                values = {
                    "iae": float(metrics.iae(self.t, error)[0]),
                    "rms": float(metrics.rms(self.t, error)[0]),
                    "max": float(np.max(error)),
                    "max_final": float(metrics.max_abs_final(self.t, error, window)[0]),
                }
            summary.update({f"{name}_{key}": value for key, value in values.items()})
        return summary

    def summary(self) -> dict[str, Any]:
        """Every metric per joint, as JSON-friendly lists, with the joint names; and for a
        task-space run the frame's errors (``task_space``, see :meth:`task_space_summary`)."""
        return {
            "joint_names": list(self.joint_names),
            "nq": self.nq,
            "nv": self.nv,
            "duration": self.duration,
            "samples": len(self.t),
            "complete": self.complete,
            "iae": self.iae().tolist(),
            "ise": self.ise().tolist(),
            "rms_error": self.rms_error().tolist(),
            "max_abs_error_final": self.max_abs_error_final().tolist(),
            "settling_time": self.settling_time().tolist(),
            "settling_tolerance": metrics.SETTLING_TOLERANCE,
            "chattering": self.chattering().tolist(),
            "torque_max": self.torque_max().tolist(),
            "task_space": self.task_space_summary(),
        }

    # Files.

    @staticmethod
    def files(path: str | Path) -> tuple[Path, Path]:
        """The two files :meth:`save` writes for ``path``: the ``.npz`` and the ``.json``.

        ``.npz`` is appended to a path that does not end in it (``run`` -> ``run.npz``); the
        summary is the same name with ``.json`` (``run.json``).
        """
        target = Path(path).expanduser()
        if target.suffix != ".npz":
            target = target.with_name(target.name + ".npz")
        return target, target.with_suffix(".json")

    def save(self, path: str | Path) -> Path:
        """Write the arrays to ``path`` (``.npz``) and the summary to the ``.json`` beside it.

        The two files are one unit (:func:`tsmc_pin.fileio.atomic_paths`): both are published
        together, or neither is and the previous pair stays. Returns the ``.npz`` path.

        Raises:
            OutputError: If a file cannot be written.
        """

        target, sidecar = self.files(path)
        arrays = {name: getattr(self, name) for name in _SAVED if getattr(self, name) is not None}
        header = {
            "format_version": FORMAT_VERSION,
            "joint_names": list(self.joint_names),
            "metadata": to_jsonable(self.metadata),
        }
        summary = json_text({**self.summary(), "metadata": self.metadata})
        with atomic_paths([target, sidecar]) as (temp, temp_sidecar):
            with open(temp, "wb") as stream:
                write_npz(stream, {"header": np.array(json.dumps(header)), **arrays})
            temp_sidecar.write_text(summary, encoding="utf-8")
        logger.info("result saved to %s", target)
        return target

    @classmethod
    def load(cls, path: str | Path, *, max_bytes: int | None = None) -> Result:
        """Read a result written by :meth:`save`, checking it as untrusted input.

        The file is opened by :func:`tsmc_pin.fileio.open_input` (a regular file no larger than
        the memory limit) and every member's ``.npy`` header is checked before any array is
        decoded: float64 arrays of the expected ranks whose declared sizes fit the memory
        limit (:mod:`tsmc_pin.bounds`) and agree with the archive's, an archive that does not
        inflate more than :data:`MAX_INFLATION` times, and a JSON header of at most
        :data:`MAX_HEADER_BYTES` that is an object. Pickles are never loaded.

        Args:
            path: The ``.npz`` file.
            max_bytes: Largest file accepted, in bytes (default: the memory limit).

        Raises:
            InputError: If the file is missing, not a regular file, truncated, too large, or
                not a result file (saying what is wrong).
            ResourceLimitError: If its arrays need more memory than the limit allows.
        """

        source = Path(path).expanduser()
        limit = int(min(bounds.max_memory(), 2**62, max_bytes or 2**62))
        with open_input(source, what="result file", max_bytes=limit) as stream:
            arrays, header = _read_archive(source, stream)
        missing = [name for name in ARRAYS if name not in arrays and name not in OPTIONAL]
        if missing:
            raise InputError(source, f"not a tsmc_pin result file (missing {missing})")
        joint_names = header.get("joint_names", [])
        metadata = header.get("metadata", {})
        if not isinstance(joint_names, list) or not all(isinstance(n, str) for n in joint_names):
            raise InputError(
                source, "not a tsmc_pin result file (joint_names is not a list of names)"
            )
        if not isinstance(metadata, dict):
            raise InputError(source, "not a tsmc_pin result file (metadata is not an object)")
        t = arrays["t"]
        if t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise InputError(
                source, "not a tsmc_pin result file (t is not an increasing list of finite times)"
            )
        for name in ("q", "q_ref", "tool", "tool_ref"):
            if name in arrays and not np.all(np.isfinite(arrays[name])):
                raise InputError(source, f"not a tsmc_pin result file ({name} is not finite)")
        try:
            return cls(**arrays, joint_names=tuple(joint_names), metadata=metadata)
        except ParameterError as err:
            raise InputError(source, f"not a tsmc_pin result file ({err})") from None

    def __repr__(self) -> str:
        state = "complete" if self.complete else "partial (diverged)"
        return (
            f"Result({len(self.t)} samples over {self.duration:g} s, nq={self.nq}, "
            f"nv={self.nv}, {state})"
        )


#: Largest JSON header of a result file (its ``header`` member), in bytes.
MAX_HEADER_BYTES = 16 << 20
#: Largest ratio of a result file's declared array bytes to its size: DEFLATE reaches about
#: 1000 on constant data, a run's arrays about 1.1 to 5. Archives below
#: :data:`INFLATION_FLOOR` bytes of arrays are not held to it.
MAX_INFLATION = 200
#: Declared size below which the inflation ratio is not checked, in bytes.
INFLATION_FLOOR = 64 << 20
#: Most members of a result archive (it has at most 15).
MAX_MEMBERS = 64
_RANKS = {"t": 1, **{name: 2 for name in _SAVED[1:]}}
#: What zipfile, zlib and numpy's .npy reader raise on a damaged archive (found by fuzzing:
#: a flipped byte in a deflate stream raises zlib.error).
_DECODING_ERRORS = (
    ValueError,
    OSError,
    EOFError,
    RuntimeError,
    KeyError,
    OverflowError,
    NotImplementedError,
    zipfile.BadZipFile,
    zlib.error,
    struct.error,
)


def _read_archive(source: Path, stream: Any) -> tuple[dict[str, FloatArray], dict[str, Any]]:
    """The arrays and the header of a result archive, checked before anything is decoded."""

    def refuse(reason: str) -> InputError:
        return InputError(source, f"not a tsmc_pin result file ({reason})")

    try:
        archive = zipfile.ZipFile(stream)
    except _DECODING_ERRORS as err:
        raise refuse(f"not a .npz archive: {err}") from None
    with archive:
        infos = archive.infolist()
        if len(infos) > MAX_MEMBERS:
            raise refuse(f"{len(infos)} members, more than {MAX_MEMBERS}")
        members = {}
        for info in infos:
            name = info.filename.removesuffix(".npy")
            if (name in _SAVED or name == "header") and name not in members:
                members[name] = info
        if "header" not in members:
            raise refuse("no header")
        if members["header"].file_size > MAX_HEADER_BYTES:
            raise refuse(
                f"a header of {bounds.format_bytes(members['header'].file_size)}, more than "
                f"{bounds.format_bytes(MAX_HEADER_BYTES)}"
            )
        declared = sum(info.file_size for info in members.values())
        packed = sum(info.compress_size for info in members.values())
        bounds.check(
            bounds.reading(
                f"reading {source}", declared, f"{bounds.format_bytes(declared)} of arrays"
            )
        )
        if declared > INFLATION_FLOOR and declared > MAX_INFLATION * max(packed, 1):
            raise refuse(
                f"{bounds.format_bytes(packed)} that inflate to {bounds.format_bytes(declared)}, "
                f"more than {MAX_INFLATION} times: a decompression bomb?"
            )
        try:
            shapes = {name: _npy_header(archive, info) for name, info in members.items()}
            for name, (shape, dtype, size) in shapes.items():
                info = members[name]
                if name == "header":
                    if dtype.kind != "U" or shape != ():
                        raise refuse(
                            f"the header is a {dtype} array of shape {shape}, not a string"
                        )
                elif dtype != np.dtype(np.float64) or len(shape) != _RANKS[name]:
                    raise refuse(
                        f"{name} is a {dtype} array of shape {shape}, expected float64 of rank "
                        f"{_RANKS[name]}"
                    )
                if size > info.file_size:
                    raise refuse(
                        f"{name} declares {bounds.format_bytes(size)} in a member of "
                        f"{bounds.format_bytes(info.file_size)}"
                    )
            arrays = {
                name: _npy_read(archive, members[name]) for name in members if name != "header"
            }
            text = str(_npy_read(archive, members["header"]))
        except InputError:
            raise
        except _DECODING_ERRORS as err:
            raise refuse(f"{type(err).__name__}: {err}") from None
    try:
        header = json.loads(text)
    except (ValueError, RecursionError) as err:
        raise refuse(f"the header is not JSON: {type(err).__name__}") from None
    if not isinstance(header, dict):
        raise refuse(f"the header is a JSON {type(header).__name__}, not an object")
    version = header.get("format_version", FORMAT_VERSION)
    if isinstance(version, bool) or not isinstance(version, int) or version > FORMAT_VERSION:
        raise refuse(f"format_version {version!r}; this version of tsmc_pin reads {FORMAT_VERSION}")
    return arrays, header


def _npy_header(archive: Any, info: Any) -> tuple[tuple[int, ...], np.dtype[Any], int]:
    """Shape, dtype and data size declared by a member's ``.npy`` header (nothing decoded)."""
    from numpy.lib import format as npy

    with archive.open(info) as member:
        version = npy.read_magic(member)
        if version == (1, 0):
            shape, _, dtype = npy.read_array_header_1_0(member)
        elif version == (2, 0):
            shape, _, dtype = npy.read_array_header_2_0(member)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    if dtype.hasobject:
        raise ValueError("an object array (pickled data), which is never loaded")
    count = 1
    for extent in shape:
        count *= int(extent)
    return tuple(int(x) for x in shape), dtype, count * dtype.itemsize


def _npy_read(archive: Any, info: Any) -> Any:
    from numpy.lib import format as npy

    with archive.open(info) as member:
        return npy.read_array(member, allow_pickle=False)
