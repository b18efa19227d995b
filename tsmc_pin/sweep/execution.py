"""Running a sweep: in this process, on local worker threads or processes, or on a Dask
cluster; checks of its size before anything starts; Ctrl-C and SIGTERM.

Local workers are threads of this process when every unit of work is a lockstep batch of
:func:`~tsmc_pin.sweep.runs.run_batch` that steps in compiled code releasing the GIL
(:func:`~tsmc_pin.simulation.lockstep.compiled_steps`) and holds at least
:data:`THREAD_MIN_BATCH` runs: they start at once, with nothing to import or load again, and
share the compiled kernels (:func:`local_workers`). Anything else -- runs one by one, a
runner of the user's or its batch form, batches on Pinocchio's calls, small batches -- goes
to worker processes (``spawn``).
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import os
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import Future
from typing import Any

import numpy as np

from .. import bounds
from ..errors import ParameterError, RunInterrupted
from ..fileio import deferred_interrupts
from ..models.base import DynamicsModel
from ..models.pinocchio_model import PinocchioModel
from ..simulation import check_run_size, lockstep
from .config import DASK_CONNECT_TIMEOUT, NOMINAL, SweepConfig, SweepTask
from .result import SweepResult
from .runs import (
    BATCH_RUNNERS,
    BatchRunner,
    Runner,
    RunOutput,
    base_run,
    batch_refusal,
    build_controller,
    run_batch,
    run_simulation,
)

logger = logging.getLogger(__name__)


class SweepInterrupted(RunInterrupted):
    """A sweep stopped by Ctrl-C; :attr:`result` holds the runs that had finished.

    Attributes:
        result: The partial :class:`SweepResult` (``interrupted`` is True).
    """

    def __init__(self, result: SweepResult) -> None:
        super().__init__(None, result)
        self.args = (f"sweep interrupted after {result.runs} runs",)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.result,))


def _execute(runner: Runner, config: SweepConfig, task: SweepTask) -> tuple[int, RunOutput]:
    """Run one task (module level, so process pools and Dask can pickle it by reference)."""
    return task.run, runner(config, task)


def _execute_unit(
    runner: Runner,
    batch: BatchRunner | None,
    config: SweepConfig,
    tasks: Sequence[SweepTask],
    stop: threading.Event | None = None,
) -> list[tuple[int, RunOutput]]:
    """Run one unit of work: the tasks as one batch of ``batch`` (which ``stop`` ends), or
    each with ``runner`` (module level, so process pools and Dask can pickle it by
    reference)."""
    if batch is not None:
        return batch(config, tasks) if stop is None else batch(config, tasks, stop=stop)
    return [_execute(runner, config, task) for task in tasks]


#: How local workers run (:func:`run_sweep`'s ``parallel``).
PARALLEL = ("auto", "threads", "processes")

#: Fewest runs per lockstep batch for which ``parallel="auto"`` uses threads: a step of a
#: batch holds the GIL for ~19 µs of Python and numpy calls, against ~2.4 µs of compiled code
#: per run (the paper arm), so smaller batches would mostly wait for each other.
THREAD_MIN_BATCH = 16


def local_workers(
    config: SweepConfig,
    runner: Runner | None = None,
    parallel: str = "auto",
    workers: int | None = None,
) -> str:
    """``"threads"`` or ``"processes"``: what the local workers of a sweep of ``config`` with
    ``runner`` (default :func:`run_simulation`) on ``workers`` (default: all cores) are.

    ``"auto"``: threads when the runs go in lockstep batches of :func:`run_batch
    <tsmc_pin.sweep.runs.run_batch>` that step in compiled code
    (:func:`~tsmc_pin.simulation.lockstep.compiled_steps`) with at least
    :data:`THREAD_MIN_BATCH` runs each, else processes. ``"threads"``: threads whenever the
    runs go in batches of :func:`~tsmc_pin.sweep.runs.run_batch` (which a stop request ends
    within a block of steps); ``"processes"``: processes. A runner of the user's, or a batch
    form of one (:data:`~tsmc_pin.sweep.runs.BATCH_RUNNERS`), always gets processes: it may
    hold the GIL, and it could not be stopped in a thread.

    Raises:
        ParameterError: If ``parallel`` is not one of :data:`PARALLEL`, or is ``"threads"``
            for runs that do not go in batches of ``run_batch``.
    """
    if parallel not in PARALLEL:
        raise ParameterError("parallel", parallel, " or ".join(map(repr, PARALLEL)))
    if parallel == "processes":
        return "processes"
    run_one = runner if runner is not None else run_simulation
    batch = _batch_runner(config, run_one, log=False)
    if batch is not run_batch:
        if parallel == "threads":
            if run_one not in BATCH_RUNNERS:
                why = "the runs go one by one: a runner of its own"
            elif batch is None:
                why = f"the runs go one by one: {batch_refusal(config)}"
            else:
                why = "a batch form of its own"
            allowed = f"'auto' or 'processes' ({why})"
            raise ParameterError("parallel", parallel, allowed)
        return "processes"
    if parallel == "threads":
        return "threads"
    base = base_run(config)
    if not lockstep.compiled_steps(base.plant, base.controller, base.options, config.dynamics):
        return "processes"
    runs = config.run_count
    count = int(workers) if workers else default_workers()
    size = runs / max(1, batch_count(config, runs, count, base.model))
    return "threads" if size >= THREAD_MIN_BATCH else "processes"


def batch_count(
    config: SweepConfig, runs: int, workers: int, model: DynamicsModel, *, local: bool = True
) -> int:
    """How many lockstep batches the ``runs`` tasks of ``config`` on ``model`` go in, on
    ``workers``.

    With :attr:`SweepConfig.batch_size`, as few as hold at most that many runs each. Otherwise
    each batch is at most :data:`~tsmc_pin.simulation.lockstep.MAX_BATCH` runs and what the
    memory limit of :mod:`tsmc_pin.bounds` leaves room for once the sweep's rows (and kept
    trajectories) are counted, shared by the workers
    (:func:`~tsmc_pin.simulation.lockstep.batch_size`), and the count is a multiple of the
    workers so that they all get the same share. The batches differ by at most one run.
    """
    if runs <= 0:
        return 0
    if config.batch_size is not None:
        return min(runs, math.ceil(runs / config.batch_size))
    nv = model.nv
    rest = _estimate(config, runs, workers, model, local=local, batch=1).memory
    share = max(1, min(workers, runs))
    room = (bounds.max_memory() - rest) / share if local else bounds.max_memory() / share
    size = lockstep.batch_size(runs, config.steps, nv, nv, config.keep_trajectories, room=room)
    count = math.ceil(runs / size)
    return min(runs, workers * math.ceil(count / workers))


def _batches(tasks: list[SweepTask], count: int) -> list[list[SweepTask]]:
    """``tasks`` in ``count`` consecutive batches whose sizes differ by at most one."""
    edges = [i * len(tasks) // count for i in range(count + 1)]
    return [tasks[a:b] for a, b in itertools.pairwise(edges)]


def _worker_init(parent: int) -> None:
    """Worker initializer: stopping is the parent's business, and no worker outlives it.

    SIGINT (Ctrl-C reaches the whole process group) and SIGTERM (systemd and SLURM signal every
    process of a job) are ignored: the parent stops the sweep, keeps the finished runs and
    kills the workers. A thread ends the worker as soon as its parent is gone (killed with
    SIGKILL, say), where it would otherwise wait for work forever.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    watch = threading.Thread(target=_exit_with, args=(parent,), name="tsmc-pin-parent", daemon=True)
    watch.start()


#: How often a worker checks that its parent is alive, in [s].
PARENT_CHECK_PERIOD = 0.5


def _exit_with(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_PERIOD)
    os._exit(1)


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def check(config: SweepConfig) -> None:
    """Build the arm, a controller for every value of the grid and the reference once, here.

    So that a gain out of range or an unreadable URDF stops the sweep before any worker
    starts, with the toolkit's error naming it. The controllers check each gain on its own,
    so one controller per grid value covers every combination: a 1000 x 1000 grid costs
    2000 controllers here, not a million.

    Raises:
        UrdfError: If the URDF cannot be loaded.
        InvalidGainError: If a gain of the base gains or of a grid point is out of range.
        ParameterError: If the reference does not fit the arm.
    """
    base = base_run(config)  # the arm, the reference (checked) and the base controller
    model = base.controller.model
    first = {name: values[0] for name, values in config.grid.items()}  # the first point
    build_controller(config, model, first)
    for name, values in config.grid.items():
        for value in values[1:]:
            build_controller(config, model, {**first, name: value})


def check_size(
    config: SweepConfig,
    workers: int | None = None,
    *,
    local: bool = True,
    runner: Runner | None = None,
    parallel: str = "auto",
) -> None:
    """Refuse a sweep too large for the limits of :mod:`tsmc_pin.bounds`, before any run.

    Counts the runs and the columns of their rows without listing them (a 1000 x 1000 gain
    grid is refused here, not after building a million controllers), and estimates the
    memory of the rows, the worker processes and the kept trajectories, and the time.

    Args:
        config: The sweep.
        workers: Local worker processes (default: all cores), or Dask threads with
            ``local=False``.
        local: The workers are processes of this machine.
        runner: The runner (default :func:`run_simulation`); another one's simulations are
            not estimated, only the rows.
        parallel: How local workers run (:func:`local_workers`): threads share this
            process, processes each need their own.

    Raises:
        ParameterError: If a run has more steps than :data:`tsmc_pin.simulation.MAX_STEPS`,
            or ``parallel`` is refused (:func:`local_workers`).
        ResourceLimitError: If the sweep needs more memory or time than the limits allow.
        UrdfError: If the URDF cannot be loaded.
    """

    plant = config.scenario().load_model()
    check_run_size(plant.nq, plant.nv, config.duration, config.dt)
    total = config.run_count
    count = int(workers) if workers else default_workers()
    run_one = runner if runner is not None else run_simulation
    batch = 1  # runs a worker holds at once
    if _batch_runner(config, run_one, log=False) is not None and total:
        batch = math.ceil(total / batch_count(config, total, count, plant, local=local))
    simulates = run_one is run_simulation or run_one in BATCH_RUNNERS
    threads = local and local_workers(config, run_one, parallel, count) == "threads"
    estimate = _estimate(
        config, total, count, plant, local=local, batch=batch, simulates=simulates, threads=threads
    )
    bounds.check(estimate)


def _estimate(
    config: SweepConfig,
    runs: int,
    workers: int,
    plant: DynamicsModel,
    *,
    local: bool,
    batch: int,
    simulates: bool = True,
    threads: bool = False,
) -> bounds.Estimate:
    columns = 4 + len(config.grid) + len(plant.body_names) + 3 * plant.nv + 3
    return bounds.sweep(
        runs,
        config.steps if simulates else 0,
        plant.nq,
        plant.nv,
        columns=columns,
        workers=workers,
        local=local,
        keep_trajectories=config.keep_trajectories,
        batch=batch,
        threads=threads,
    )


def _batch_runner(config: SweepConfig, runner: Runner, *, log: bool = True) -> BatchRunner | None:
    """The batch form of ``runner`` (:data:`~tsmc_pin.sweep.runs.BATCH_RUNNERS`) if the tasks
    of ``config`` can go in lockstep batches, else None (and the log says why)."""
    batch = BATCH_RUNNERS.get(runner)
    if batch is None:
        return None
    refusal = batch_refusal(config)
    if config.dynamics == "compiled":  # asked for: refused before any run where it cannot run
        if refusal is not None:
            allowed = f"'auto' or 'pinocchio' (the runs cannot go in lockstep: {refusal})"
            raise ParameterError("dynamics", config.dynamics, allowed)
        lockstep.check_compiled(base_run(config).plant)
    if refusal is not None:
        if log:
            logger.info(
                "sweep %s: running its runs one by one, not in lockstep: %s", config.name, refusal
            )
        return None
    return batch


def run_sweep(
    config: SweepConfig,
    *,
    workers: int | None = None,
    scheduler: Any = None,
    progress: bool = False,
    runner: Runner | None = None,
    parallel: str = "auto",
) -> SweepResult:
    """Run every task of ``config`` and collect the rows.

    Args:
        config: The sweep.
        workers: Local workers (default: all cores; 1 runs in this process). Ignored with
            ``scheduler``.
        scheduler: A Dask scheduler address (``"tcp://HOST:PORT"``) or a
            :class:`distributed.Client`; runs go to that cluster.
        progress: Show a tqdm progress bar on stderr.
        runner: ``runner(config, task) -> RunOutput``, a picklable module-level function
            (default :func:`run_simulation`, whose runs go in lockstep batches of
            :func:`run_batch`: the same rows, bit for bit with ``dynamics = "pinocchio"``, to
            rounding on the compiled dynamics; see :func:`batch_count`).
        parallel: What the local workers are (:func:`local_workers`): ``"auto"`` (threads of
            this process for lockstep batches on the compiled kernels, else processes),
            ``"threads"`` or ``"processes"``. The rows do not depend on it. Ignored with
            ``scheduler``.

    Returns:
        The :class:`SweepResult`, rows sorted by run number.

    Raises:
        SweepInterrupted: On Ctrl-C, with the finished runs.
        ParameterError: If ``workers`` < 1, ``parallel`` is refused, or the scheduler cannot
            be reached.
        ResourceLimitError: If the sweep is too large for the limits (see :func:`check_size`).
        InvalidGainError: If a gain is out of range (see :func:`check`).
        UrdfError: If the URDF cannot be loaded.
    """
    run_one = runner if runner is not None else run_simulation
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1
    ):
        raise ParameterError("workers", workers, "an integer >= 1")
    if parallel not in PARALLEL:
        raise ParameterError("parallel", parallel, " or ".join(map(repr, PARALLEL)))
    if scheduler is None:
        check_size(config, workers, runner=run_one, parallel=parallel)
    check(config)
    tasks = config.tasks()
    result = SweepResult(config)
    # Outputs that were finished when the workers were stopped but not yet handed over.
    leftovers: list[list[tuple[int, RunOutput]]] = []
    # A unit of work: a lockstep batch of the default runner's tasks, or one task.
    batch = _batch_runner(config, run_one)
    if scheduler is not None:
        backend, stream = "dask", _run_dask(run_one, batch, config, tasks, scheduler, result)
    else:
        count = min(int(workers) if workers else default_workers(), max(1, len(tasks)))
        units = _units(batch, config, tasks, count)
        count = min(count, max(1, len(units)))
        result.workers = count
        requested = int(workers) if workers else default_workers()
        if count == 1:
            stream = (_execute_unit(run_one, batch, config, unit) for unit in units)
            backend = "serial"
        elif batch is not None and local_workers(config, run_one, parallel, requested) == "threads":
            backend = "threads"
            stream = _run_threads(run_one, batch, config, units, count, leftovers)
        else:
            backend = "processes"
            stream = _run_pool(run_one, batch, config, units, count, leftovers)
    result.backend = backend
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), unit="run", desc=config.name, smoothing=0.05)
    by_run = {task.run: task for task in tasks}

    def collect(outputs: list[tuple[int, RunOutput]]) -> None:
        for run, output in outputs:
            task = by_run[run]
            (result.nominal if task.sample == NOMINAL else result.rows).append(output.row)
            result.wall_times[run] = output.wall_time
            if output.trajectory is not None:
                result.trajectories[run] = output.trajectory
        if bar is not None:
            bar.update(len(outputs))

    started = time.perf_counter()
    try:
        for outputs in stream:
            collect(outputs)
    except KeyboardInterrupt:
        result.interrupted = True
        close = getattr(stream, "close", None)
        try:
            if close is not None:
                close()  # runs the generators' cleanup: cancel the rest, stop the workers
        except KeyboardInterrupt:  # a second Ctrl-C while the workers stop: the same request
            pass
        with deferred_interrupts():
            for outputs in leftovers:  # finished while the workers stopped: kept too
                collect(outputs)
        raise SweepInterrupted(_finish(result, started, bar)) from None
    return _finish(result, started, bar)


def _finish(result: SweepResult, started: float, bar: Any) -> SweepResult:
    result.elapsed = time.perf_counter() - started
    if bar is not None:
        bar.close()
    result.rows.sort(key=lambda row: row["run"])
    result.nominal.sort(key=lambda row: row["point"])
    logger.info(
        "sweep %s: %d runs in %.2f s (%.2f runs/s, %s, %d workers)%s",
        result.config.name,
        result.runs,
        result.elapsed,
        result.throughput,
        result.backend,
        result.workers,
        " - interrupted" if result.interrupted else "",
    )
    return result


def _units(
    batch: BatchRunner | None,
    config: SweepConfig,
    tasks: list[SweepTask],
    workers: int,
    *,
    local: bool = True,
) -> list[list[SweepTask]]:
    """The units of work: batches for ``batch`` (:func:`batch_count`), else one task each."""
    if batch is None:
        return [[task] for task in tasks]
    model = base_run(config).model
    count = batch_count(config, len(tasks), workers, model, local=local)
    units = _batches(tasks, count)
    logger.info(
        "sweep %s: %d runs in %d lockstep batches of up to %d",
        config.name,
        len(tasks),
        len(units),
        max((len(u) for u in units), default=0),
    )
    return units


def _run_pool(
    runner: Runner,
    batch: BatchRunner | None,
    config: SweepConfig,
    units: list[list[SweepTask]],
    workers: int,
    leftovers: list[list[tuple[int, RunOutput]]] | None = None,
) -> Iterator[list[tuple[int, RunOutput]]]:
    """The units on ``workers`` processes. When stopped early, the outputs of units that had
    finished but were not yet handed over go to ``leftovers``."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    finished = False
    futures: list[Future[list[tuple[int, RunOutput]]]] = []
    handed: set[Future[list[tuple[int, RunOutput]]]] = set()
    try:
        futures = [pool.submit(_execute_unit, runner, batch, config, unit) for unit in units]
        yield from _handed_over(futures, handed)
        finished = True
    finally:
        with deferred_interrupts():
            if finished:
                pool.shutdown(wait=True)
            else:
                _stop_pool(pool)
                _harvest(futures, handed, leftovers)


def _handed_over(
    futures: list[Future[list[tuple[int, RunOutput]]]],
    handed: set[Future[list[tuple[int, RunOutput]]]],
) -> Iterator[list[tuple[int, RunOutput]]]:
    """The outputs of ``futures`` as they finish, each future noted in ``handed`` first."""
    from concurrent.futures import as_completed

    for future in as_completed(futures):
        handed.add(future)
        yield future.result()


def _harvest(
    futures: list[Future[list[tuple[int, RunOutput]]]],
    handed: set[Future[list[tuple[int, RunOutput]]]],
    leftovers: list[list[tuple[int, RunOutput]]] | None,
) -> None:
    """The outputs of the ``futures`` that finished without error and were not ``handed``
    over, into ``leftovers``."""
    if leftovers is None:
        return
    for future in futures:
        if future in handed or not future.done() or future.cancelled():
            continue
        if future.exception() is None:
            leftovers.append(future.result())


def _run_threads(
    runner: Runner,
    batch: BatchRunner,
    config: SweepConfig,
    units: list[list[SweepTask]],
    workers: int,
    leftovers: list[list[tuple[int, RunOutput]]] | None = None,
) -> Iterator[list[tuple[int, RunOutput]]]:
    """The units on ``workers`` threads of this process. Each thread builds its own base run
    (:func:`~tsmc_pin.sweep.runs.base_run` is per thread). The kernels are loaded here first
    (:func:`_warm`), where Ctrl-C reaches their loading or compiling. On Ctrl-C (or any
    error) the batches in progress stop at their next block of steps and the threads are
    joined; the outputs of batches that finished meanwhile go to ``leftovers``."""
    from concurrent.futures import ThreadPoolExecutor

    _warm(config)
    stop = threading.Event()
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="tsmc-pin-sweep")
    futures: list[Future[list[tuple[int, RunOutput]]]] = []
    handed: set[Future[list[tuple[int, RunOutput]]]] = set()
    finished = False
    try:
        futures = [pool.submit(_execute_unit, runner, batch, config, unit, stop) for unit in units]
        yield from _handed_over(futures, handed)
        finished = True
    finally:
        with deferred_interrupts():
            stop.set()  # a no-op once every batch is done
            pool.shutdown(wait=True, cancel_futures=True)
            if not finished:
                _harvest(futures, handed, leftovers)


def _warm(config: SweepConfig) -> None:
    """Load (or, the first time, compile) the compiled kernels of ``config``'s batches in this
    thread: a batch of one run of two steps of the base run. The worker threads would
    otherwise load them in their first batch, before any check of the stop event, where a
    compile can take 10 s."""
    base = base_run(config)
    plant = base.plant
    if not isinstance(plant, PinocchioModel):  # runs one by one: nothing compiled to load
        return
    options = base.options.replace(duration=2 * base.options.dt)
    lockstep.simulate_batch(
        plant,
        base.controller,
        base.reference,
        options,
        [lockstep.BatchSample()],
        dynamics=config.dynamics,
    )


def _stop_pool(pool: Any) -> None:
    """Cancel the runs not started, kill the workers (they ignore SIGTERM) and reap them.

    A run in progress is lost either way; waiting for it could take as long as the run. The
    runs are cancelled by the pool itself (``shutdown(cancel_futures=True)``): a future
    cancelled from outside stays among the pool's pending work, and when the killed workers
    break the pool, Python 3.11 fails on it (``InvalidStateError`` in the pool's thread).
    """
    # What is needed below, taken before shutdown() drops the pool's references to it.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    writer = getattr(getattr(pool, "_result_queue", None), "_writer", None)
    pool.shutdown(wait=False, cancel_futures=True)
    kill = getattr(pool, "kill_workers", None)  # Python 3.14
    if kill is not None:
        kill()
    for process in processes:
        with contextlib.suppress(Exception):  # already gone
            process.kill()
    for process in processes:
        process.join(timeout=10)
    # A worker killed while it was sending a result (a kept trajectory is large) leaves half a
    # message in the result pipe, and the pool's manager thread would wait for the rest
    # forever (and the interpreter with it, at exit). With the workers gone, ours is the last
    # write end of that pipe: closing it turns the wait into an end of file, which the pool
    # handles as a broken pool.
    if writer is not None:
        with contextlib.suppress(OSError):
            writer.close()
    if manager is not None:
        manager.join(timeout=30)


def _run_dask(
    runner: Runner,
    batch: BatchRunner | None,
    config: SweepConfig,
    tasks: list[SweepTask],
    scheduler: Any,
    result: SweepResult,
) -> Iterator[list[tuple[int, RunOutput]]]:
    from distributed import Client, as_completed

    own = not isinstance(scheduler, Client)
    if own:
        try:
            client = Client(scheduler, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as err:
            raise ParameterError(
                "scheduler",
                scheduler,
                "the address of a reachable Dask scheduler, tcp://HOST:PORT",
                hint=f"is 'dask scheduler' running there? ({type(err).__name__}: {err})",
            ) from None
    else:
        client = scheduler
    try:
        result.workers = max(1, sum(client.nthreads().values()))
        check_size(config, result.workers, local=False, runner=runner)
        units = _units(batch, config, tasks, result.workers, local=False)
        count = len(units)
        futures = client.map(
            _execute_unit, [runner] * count, [batch] * count, [config] * count, units, pure=False
        )
        try:
            for _, value in as_completed(futures, with_results=True):
                yield value
        finally:
            client.cancel(futures)
    finally:
        if own:
            client.close()
