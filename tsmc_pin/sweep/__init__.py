r"""Robustness sweeps: Monte Carlo over the plant's uncertainty and grids over the gains.

A sweep runs one closed-loop simulation per *run*. The runs are the product of

* the **gain grid** (:attr:`SweepConfig.grid`, every combination of the listed values, on top of
  the base gains :attr:`SweepConfig.gains`), one *point* per combination, and
* the **Monte Carlo samples** (:attr:`SweepConfig.samples`): for sample ``j`` a plant whose link
  masses are scaled by factors uniform in :attr:`SweepConfig.mass_scale`, a measurement-noise
  seed, and a sinusoidal disturbance torque per joint
  :math:`d_i(t) = A_i \sin(\omega_i t + \varphi_i)` with :math:`A_i` uniform in
  :attr:`SweepConfig.disturbance` [N m], :math:`\omega_i` uniform in
  :attr:`SweepConfig.disturbance_omega` [rad/s] and :math:`\varphi_i` uniform in
  :math:`[0, 2\pi)`;

plus, per point, one *nominal* run (``sample = -1``): the nominal plant, no noise, no
disturbance.

**Seeding.** Sample ``j`` draws its uncertainty from
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(j,)))``, the ``j``-th child of
``SeedSequence(seed).spawn(...)``, in a fixed order (mass scales, noise seed, disturbance
amplitudes, frequencies, phases). A run's numbers therefore depend only on ``(seed, j)`` and
the gains, never on which process or machine ran it or in which order: one worker, all local
cores and a Dask cluster give identical tables. Every grid point sees the same ``samples``
plants (common random numbers), so gain points are compared on equal terms.

**Where runs execute.** ``workers=1`` runs in this process. More local workers are threads of
this process when the runs go in lockstep batches that step in compiled code releasing the
GIL (numba's kernels, the default with the ``fast`` extra) and hold at least
:data:`~tsmc_pin.sweep.execution.THREAD_MIN_BATCH` runs each: they start at once and share
the compiled kernels. Otherwise (runs one by one, a runner of the user's, batches on
Pinocchio's calls, small batches, or ``parallel="processes"``) they are a
:class:`concurrent.futures.ProcessPoolExecutor`
(``spawn`` start method). Each worker, thread or process, builds its own Pinocchio models
from the configuration (nothing Pinocchio is shared or pickled); a ``scheduler``
address (``tcp://HOST:PORT``) or :class:`distributed.Client` sends the runs to a Dask cluster
(the workers need ``tsmc_pin`` installed). Only a row of summary numbers travels back per run,
unless :attr:`SweepConfig.keep_trajectories` asks for the arrays too.

**Interruption.** Ctrl-C (``tsmc-pin sweep`` treats SIGTERM alike) stops the sweep: the runs not
started are cancelled, the worker processes are killed (a run in progress is lost) and reaped,
worker threads stop their batches at the next block of steps and are joined,
and :class:`SweepInterrupted` (a :class:`KeyboardInterrupt`) carries the finished runs as a
partial :class:`SweepResult`; ``tsmc-pin sweep`` saves it and exits with status 130 (143 for
SIGTERM). Workers ignore SIGINT and SIGTERM (the parent decides) and exit by themselves when
the parent is gone, even if it was killed with SIGKILL.

**Pluggable runs.** :func:`run_sweep` calls ``runner(config, task) -> RunOutput`` for every
task; the default :func:`run_simulation` simulates. Any picklable module-level function with
that signature can take its place (for instance a cheaper surrogate).
"""

from .config import NOMINAL, SweepConfig, SweepTask
from .execution import (
    PARALLEL,
    SweepInterrupted,
    check,
    check_size,
    default_workers,
    local_workers,
    run_sweep,
)
from .result import DATA_FILES, FIGURE_FILES, FILES, SweepResult, read_csv
from .runs import Draw, Runner, RunOutput, SineDisturbance, draw, run_simulation

__all__ = [
    "DATA_FILES",
    "FIGURE_FILES",
    "FILES",
    "NOMINAL",
    "PARALLEL",
    "Draw",
    "RunOutput",
    "Runner",
    "SineDisturbance",
    "SweepConfig",
    "SweepInterrupted",
    "SweepResult",
    "SweepTask",
    "check",
    "check_size",
    "default_workers",
    "draw",
    "local_workers",
    "read_csv",
    "run_simulation",
    "run_sweep",
]
