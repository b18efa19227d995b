"""Resource bounds: what a request will cost, estimated before any work, and the limits.

Every request whose size comes from the user (a simulation's steps, a sweep's runs and workers,
``verify``'s samples, a replay's frames, a result file's arrays) is estimated here from its
sizes *before* anything is allocated or run, and refused with
:class:`~tsmc_pin.errors.ResourceLimitError` when it exceeds one of two limits:

* **memory**, from the environment variable ``TSMC_PIN_MAX_MEMORY`` (``8GiB``, ``512MB``,
  ``2e9``, ``unlimited``); default: a quarter of this machine's memory (or of the control
  group's limit, in a container), at least 1 GiB;
* **time**, from ``TSMC_PIN_MAX_TIME`` (``3600``, ``90m``, ``48h``, ``7d``, ``unlimited``);
  default 24 hours of wall-clock time.

Environment variables, not options, so that one mechanism covers every command, the Python API
(:func:`~tsmc_pin.simulate`, :func:`~tsmc_pin.run_sweep`, :func:`~tsmc_pin.verify`, ...) and
worker processes alike.

**The estimates.** Costs per unit were measured with ``tracemalloc`` and wall-clock timers on
the shipped arms and on serial chains of 3 to 128 joints (2-core machine, see
``tests/test_bounds.py``, which checks the memory figures against measured peaks):

* every request: :data:`BASE_BYTES` (models, caches, the viewer's page);
* a simulation keeps about ``8 (4 + 4 nq + 24 nv)`` bytes per step (the result's arrays, the
  reference, the noise and the loop's history; measured peaks are 70-95 % of it) and takes at
  least ``(1 + nv)`` µs per step (twice that with ``control = "continuous"``; measured 5-12 µs
  on 3 DOF, 250 µs on 128);
* a sweep keeps ``2500 + 200 c`` bytes per run in the parent (``c`` columns of its row, the
  task and its future; measured 2.3 kB serial, 4.6 kB with workers, for 20 columns), the
  arrays of every run with ``keep_trajectories``, and per local worker process
  :data:`WORKER_BYTES` plus one simulation (a worker thread: :data:`BASE_BYTES`, its own
  models, plus one simulation);
* ``verify`` keeps ``1200 + 16 nv²`` bytes and takes at least ``50 + nv²`` µs per sample
  (measured 1.1 kB and 130 µs on 3 DOF, 12 kB and 1.4 ms on 30);
* a replay keeps ``2048 + 1536 g`` bytes and takes at least ``30 (1 + g)`` µs per frame, for
  ``g`` moving geometries of the arm and its ghost (measured 20-23 kB and 450-850 µs per frame
  for 14-16 geometries, 8 kB and 225 µs for 4).

Memory estimates are upper estimates; time estimates are lower bounds (half to a third of what
was measured), so only requests that are clearly too large are refused.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass

from ._text import format_bytes, format_seconds
from .errors import ParameterError, ResourceLimitError

#: Environment variable that sets the memory limit.
MEMORY_VARIABLE = "TSMC_PIN_MAX_MEMORY"
#: Environment variable that sets the time limit.
TIME_VARIABLE = "TSMC_PIN_MAX_TIME"
#: Share of the machine's memory a request may use by default.
DEFAULT_MEMORY_SHARE = 0.25
#: Smallest default memory limit, in bytes.
MIN_DEFAULT_MEMORY = 1 << 30
#: Default time limit, in [s].
DEFAULT_TIME = 24 * 3600.0
#: Memory of one worker process of a sweep (its imports and models), in bytes.
WORKER_BYTES = 100 << 20
#: Memory of one sample of a lockstep batch besides its arrays (its ``pinocchio.Model``, its
#: member record), and per degree of freedom (the model's joints, the stacked model's), in
#: bytes: measured as the growth of the resident memory per sample (docs/performance.md).
LOCKSTEP_SAMPLE_BYTES = 16 << 10
LOCKSTEP_DOF_BYTES = 8 << 10
#: Memory any request brings in besides its arrays (models, caches, the viewer's page), in
#: bytes: measured 21-22 MiB for ``verify`` and for a replay.
BASE_BYTES = 32 << 20


@dataclass(frozen=True)
class Estimate:
    """What a request will cost.

    Attributes:
        what: The request, for messages (``"this simulation"``).
        memory: Memory it keeps at its peak, in bytes.
        time: Wall-clock time it takes at least, in [s].
        detail: The sizes the estimate comes from (``"20000001 steps of 3 DOF"``).
    """

    what: str
    memory: float
    time: float
    detail: str


# The limits.


def max_memory() -> float:
    """The memory limit in bytes (``inf``: none), from :data:`MEMORY_VARIABLE` or the default.

    Raises:
        ParameterError: If the variable is set to something that is not a size.
    """
    text = os.environ.get(MEMORY_VARIABLE, "").strip()
    if not text:
        return default_memory()
    return _parse(MEMORY_VARIABLE, text, _SIZE_UNITS, "a size like 8GiB, 512MB or 'unlimited'")


def max_time() -> float:
    """The time limit in [s] (``inf``: none), from :data:`TIME_VARIABLE` or the default.

    Raises:
        ParameterError: If the variable is set to something that is not a duration.
    """
    text = os.environ.get(TIME_VARIABLE, "").strip()
    if not text:
        return DEFAULT_TIME
    return _parse(TIME_VARIABLE, text, _TIME_UNITS, "a duration like 3600, 90m, 48h or 'unlimited'")


def default_memory() -> float:
    """:data:`DEFAULT_MEMORY_SHARE` of the machine's (or the container's) memory, in bytes."""
    return max(MIN_DEFAULT_MEMORY, DEFAULT_MEMORY_SHARE * machine_memory())


def machine_memory() -> float:
    """Physical memory, or the control group's limit when lower, in bytes (16 GiB if unknown)."""
    total = math.inf
    try:
        total = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):  # pragma: no cover - not POSIX
        pass
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path, encoding="ascii") as stream:
                text = stream.read(64).strip()
        except (OSError, ValueError):
            continue
        if text.isdigit():
            total = min(total, float(text))
    return total if math.isfinite(total) and total > 0 else float(16 << 30)


def check(estimate: Estimate) -> Estimate:
    """Refuse ``estimate`` if it exceeds the memory or the time limit; return it otherwise.

    Raises:
        ResourceLimitError: Naming the request, the estimate, the limit and how to lift it.
    """
    memory = max_memory()
    if estimate.memory > memory:
        raise ResourceLimitError(
            estimate.what,
            "memory",
            estimate.memory,
            memory,
            MEMORY_VARIABLE,
            estimate.detail,
            hint=f"make it smaller, or allow it with {MEMORY_VARIABLE}="
            f"{_suggest_size(estimate.memory)} (the default is a quarter of this machine's "
            f"memory, {format_bytes(default_memory())})",
        )
    seconds = max_time()
    if estimate.time > seconds:
        raise ResourceLimitError(
            estimate.what,
            "time",
            estimate.time,
            seconds,
            TIME_VARIABLE,
            estimate.detail,
            hint=f"make it smaller, or allow it with {TIME_VARIABLE}="
            f"{_suggest_time(estimate.time)} (the default is "
            f"{format_seconds(DEFAULT_TIME)})",
        )
    return estimate


# The estimates.


def simulation_bytes_per_step(nq: int, nv: int) -> float:
    """Memory one simulation step keeps, in bytes (see the module docstring)."""
    return 8.0 * (4 + 4 * nq + 24 * nv)


def simulation_seconds_per_step(nv: int, *, continuous: bool = False) -> float:
    """Least wall-clock time of one simulation step, in [s]."""
    return 1e-6 * (1 + nv) * (2 if continuous else 1)


def simulation(steps: int, nq: int, nv: int, *, continuous: bool = False) -> Estimate:
    """One simulation of ``steps`` steps on an arm of ``nq``/``nv`` coordinates."""
    return Estimate(
        "this simulation",
        BASE_BYTES + (steps + 1) * simulation_bytes_per_step(nq, nv),
        steps * simulation_seconds_per_step(nv, continuous=continuous),
        f"{steps} steps of {nv} DOF",
    )


def sweep(
    runs: int,
    steps: int,
    nq: int,
    nv: int,
    *,
    columns: int,
    workers: int,
    local: bool = True,
    keep_trajectories: bool = False,
    continuous: bool = False,
    batch: int = 1,
    threads: bool = False,
) -> Estimate:
    """A sweep of ``runs`` simulations of ``steps`` steps.

    Args:
        runs: Number of simulations (every grid point's samples and nominal runs).
        steps: Steps of each.
        nq: Configuration size of the arm.
        nv: Degrees of freedom.
        columns: Columns of a run's row.
        workers: Processes (or Dask threads) running simulations at once.
        local: The workers are processes of this machine (False: a Dask cluster's, whose
            memory is not counted).
        keep_trajectories: Every run's ``t, q, e, tau`` comes back to this process.
        continuous: Control re-evaluated at every RK4 stage.
        batch: Runs a worker advances together in a lockstep batch (1: one at a time).
        threads: The local workers are threads of this process (no process of their own).
    """
    one = simulation(steps, nq, nv, continuous=continuous)
    if batch > 1:  # a worker holds a batch (no trajectory grows with the steps without keep)
        held = lockstep_fixed_bytes(nv) + batch * lockstep_bytes_per_sample(
            steps, nq, nv, keep_trajectories
        )
        one = Estimate(one.what, BASE_BYTES + held, one.time, one.detail)
    memory = BASE_BYTES + runs * (2500.0 + 200.0 * columns)
    if keep_trajectories:
        memory += runs * (steps + 1) * 8.0 * (1 + nq + 2 * nv)
    parallel = max(1, min(workers, runs))
    if not local:
        where = f"on {parallel} Dask threads"
    elif parallel == 1:
        memory += one.memory - BASE_BYTES
        where = "in this process"
    elif threads:  # each thread holds its batch and its own models (its base run)
        memory += parallel * one.memory
        where = f"on {parallel} worker threads"
    else:
        memory += parallel * (WORKER_BYTES + one.memory - BASE_BYTES)
        where = f"on {parallel} worker processes"
    return Estimate(
        "this sweep",
        memory,
        runs * one.time / parallel,
        f"{runs} runs of {steps} steps of {nv} DOF {where}",
    )


def lockstep_bytes_per_sample(steps: int, nq: int, nv: int, keep_trajectories: bool) -> float:
    """Memory one sample of a lockstep batch keeps while the batch runs, in bytes: its plant
    model (and its share of the stacked models), the law's and the stepper's rows, the
    blocks of states, torques, noise and disturbance, and with ``keep_trajectories`` its
    histories (see the module docstring)."""
    per_sample = LOCKSTEP_SAMPLE_BYTES + LOCKSTEP_DOF_BYTES * nv + 8.0 * 2000 * nv
    if keep_trajectories:
        per_sample += 8.0 * (steps + 1) * (7 * nv + 1)
    return per_sample


def lockstep_fixed_bytes(nv: int) -> float:
    """Memory of a lockstep batch whatever its size, in bytes: the two Pinocchio Datas of its
    stacked models (four ``d^3`` tensors each, ``d`` up to 96 DOF) and the nominal model's."""
    dofs = max(nv, 96)
    return 2 * 32.0 * dofs**3 + (4 << 20)


def lockstep(
    count: int,
    size: int,
    steps: int,
    nq: int,
    nv: int,
    *,
    keep_trajectories: bool = False,
    continuous: bool = False,
) -> Estimate:
    """``count`` simulations run in lockstep batches of ``size``, one batch at a time."""
    size = max(1, min(size, count))
    memory = (
        BASE_BYTES
        + lockstep_fixed_bytes(nv)
        + 8.0 * (steps + 1) * (7 * nv + 2)  # the shared reference, sampled once
        + size * lockstep_bytes_per_sample(steps, nq, nv, keep_trajectories)
        + count * 1024.0
    )
    if keep_trajectories:  # the finished samples' trajectories are returned
        memory += count * 8.0 * (steps + 1) * (4 * nv + 1)
    seconds = count * steps * 0.5 * simulation_seconds_per_step(nv, continuous=continuous)
    return Estimate(
        "this batch of simulations",
        memory,
        seconds,
        f"{count} runs of {steps} steps of {nv} DOF in batches of {size}",
    )


def verification(samples: int, nq: int, nv: int) -> Estimate:
    """``verify`` over ``samples`` random states of an arm of ``nv`` DOF."""
    return Estimate(
        "this verification",
        BASE_BYTES + samples * (1200.0 + 16.0 * nv * nv),
        samples * (50.0 + nv * nv) * 1e-6,
        f"{samples} samples of {nv} DOF",
    )


def replay(frames: int, geometries: int) -> Estimate:
    """A recorded replay of ``frames`` frames moving ``geometries`` geometries."""
    return Estimate(
        "this replay",
        BASE_BYTES + frames * (2048.0 + 1536.0 * geometries),
        frames * 30e-6 * (1 + geometries),
        f"{frames} frames of {geometries} moving geometries",
    )


def reading(what: str, nbytes: float, detail: str) -> Estimate:
    """Reading ``nbytes`` of arrays from a file (a copy while they are decoded)."""
    return Estimate(what, 1.25 * nbytes, 0.0, detail)


# Formatting and parsing.


_SIZE_UNITS = {
    "": 1,
    "b": 1,
    "k": 2**10,
    "kib": 2**10,
    "kb": 10**3,
    "m": 2**20,
    "mib": 2**20,
    "mb": 10**6,
    "g": 2**30,
    "gib": 2**30,
    "gb": 10**9,
    "t": 2**40,
    "tib": 2**40,
    "tb": 10**12,
}
_TIME_UNITS = {"": 1, "s": 1, "m": 60, "min": 60, "h": 3600, "d": 86400}
_QUANTITY = re.compile(r"([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([a-zA-Z]*)")


def _parse(name: str, text: str, units: dict[str, int], allowed: str) -> float:
    if text.lower() in ("unlimited", "none", "inf", "infinity"):
        return math.inf
    match = _QUANTITY.fullmatch(text)
    if match is None or match.group(2).lower() not in units:
        raise ParameterError(name, text, allowed)
    value = float(match.group(1)) * units[match.group(2).lower()]
    if not (math.isfinite(value) and value > 0):
        raise ParameterError(name, text, allowed)
    return value


def _suggest_size(count: float) -> str:
    """A round size above ``count`` for the hint: ``16GiB``."""
    gib = max(1, 2 ** math.ceil(math.log2(max(count, 1) / 2**30)))
    return f"{gib}GiB" if count < 2**50 else "unlimited"


def _suggest_time(seconds: float) -> str:
    hours = max(1, math.ceil(seconds / 3600))
    return f"{hours}h" if seconds < 1e9 else "unlimited"


__all__: Sequence[str] = (
    "MEMORY_VARIABLE",
    "TIME_VARIABLE",
    "Estimate",
    "check",
    "max_memory",
    "max_time",
)
