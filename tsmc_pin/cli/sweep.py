"""``tsmc-pin sweep``: Monte Carlo robustness and gain grids, on local cores or a Dask cluster."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .._text import printable
from ..errors import ParameterError
from ..outputs import Output
from ..simulation.lockstep import DYNAMICS
from ..sweep import (
    DATA_FILES,
    FIGURE_FILES,
    FILES,
    PARALLEL,
    SweepConfig,
    SweepInterrupted,
    check_size,
    run_sweep,
)
from ._common import (
    add_allow_dir_argument,
    check_outputs,
    file_states,
    format_table,
    handled,
    interrupted_by,
    interrupted_status,
    nonnegative_int,
    positive_int,
    stopped_by,
)
from ._reference import reference_files


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "sweep",
        help="Monte Carlo over the plant's uncertainty and grids over the gains",
        description="Run the sweep described by a TOML file (see examples/paper_monte_carlo.toml"
        "): per grid point of gains, one nominal run and N Monte Carlo runs with perturbed link "
        "masses, measurement noise and disturbances. Prints the worst case and percentiles of "
        "the IAE and max |e|, and writes runs.csv, nominal.csv, sweep.json and plots. Runs on "
        "all local cores by default, or on a Dask cluster with --scheduler; the same seed gives "
        "the same table either way. Ctrl-C keeps (and saves) the finished runs and exits 130; "
        "SIGTERM does the same and exits 143.",
    )
    parser.add_argument("--config", type=Path, required=True, metavar="FILE", help="TOML file")
    add_allow_dir_argument(parser)
    parser.add_argument(
        "--samples",
        type=nonnegative_int,
        default=None,
        metavar="N",
        help="Monte Carlo samples per grid point (overrides the file)",
    )
    parser.add_argument(
        "--seed",
        type=nonnegative_int,
        default=None,
        metavar="S",
        help="root seed (overrides the file)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="SECONDS",
        help="simulated time per run (overrides the file)",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        metavar="N",
        help="local workers (default: all cores; 1 runs in this process)",
    )
    parser.add_argument(
        "--parallel",
        choices=PARALLEL,
        default="auto",
        help="what the local workers are: threads of this process (lockstep batches only), "
        "processes, or auto (threads for lockstep batches on the compiled kernels, which "
        "release the GIL; else processes; the default). The rows do not depend on it",
    )
    parser.add_argument(
        "--batch-size",
        type=positive_int,
        default=None,
        metavar="N",
        help="runs a worker advances together in lockstep (default: chosen under the memory "
        "limit, at most 512; overrides the file)",
    )
    parser.add_argument(
        "--dynamics",
        choices=DYNAMICS,
        default=None,
        help="the lockstep batches' dynamics: compiled (numba; runs with measurement noise "
        "equal one-by-one runs to about 1e-13, a noise-free TSMC run to its own last-bit "
        "sensitivity, see docs/performance.md), pinocchio (Pinocchio's ABA, one-by-one runs "
        "bit for bit) or auto (compiled when numba is installed; the default; overrides the "
        "file)",
    )
    parser.add_argument(
        "--scheduler",
        type=str,
        default=None,
        metavar="ADDRESS",
        help="Dask scheduler address, e.g. tcp://HOST:8786 (needs dask[distributed])",
    )
    parser.add_argument(
        "--output",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder for runs.csv, nominal.csv, sweep.json and the plots "
        "(default: sweep-<name> in the current folder)",
    )
    parser.add_argument(
        "--trajectories",
        action="store_true",
        help="also send back and save every run's arrays (trajectories.npz)",
    )
    parser.add_argument("--no-plots", action="store_true", help="do not draw the plots")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    config = SweepConfig.from_toml(args.config, allowed_dirs=args.allow_dir)
    changes: dict[str, Any] = {}
    if args.samples is not None:
        changes["samples"] = args.samples
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.duration is not None:
        changes["duration"] = args.duration
    if args.trajectories:
        changes["keep_trajectories"] = True
    if args.batch_size is not None:
        changes["batch_size"] = args.batch_size
    if args.dynamics is not None:
        changes["dynamics"] = args.dynamics
    if changes:
        config = config.replace(**changes)
    if args.scheduler is not None:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ParameterError(
                "--scheduler",
                args.scheduler,
                "a Dask installation",
                hint="pip install 'tsmc_pin[dask]'",
            ) from None
    output = args.output if args.output is not None else Path(f"sweep-{config.name}")
    check_outputs(  # before the size check, which loads the arm
        [Output.directory("--output", output, FILES)],
        inputs={
            "--config": args.config,
            "[model] urdf": config.urdf,
            **reference_files(config.reference),
        },
    )
    if args.scheduler is None:
        check_size(config, args.workers, parallel=args.parallel)  # before anything starts
    tasks = config.run_count
    where = (
        f"Dask scheduler {printable(args.scheduler)}"
        if args.scheduler
        else (f"{args.workers} worker(s)" if args.workers else "all local cores")
    )
    print(f"sweep {config.name}: {tasks} runs of {config.duration:g} s on {where}", flush=True)
    try:
        result = run_sweep(
            config,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.no_progress,
            parallel=args.parallel,
        )
    except SweepInterrupted as stop:
        return _save_interrupted(stop.result, output, tasks, plots=not args.no_plots)
    _print_summary(result)
    written = result.save(output, plots=not args.no_plots)
    print(f"\nwritten to {printable(output)}: " + ", ".join(p.name for p in written))
    return 0


def _save_interrupted(result: Any, output: Path, tasks: int, *, plots: bool) -> int:
    """Save the finished runs of an interrupted sweep; a second interrupt says what is lost."""

    how, folder, runs = stopped_by(), printable(output), result.runs
    print(f"tsmc-pin: {how}: saving the {runs} finished runs to {folder}", file=sys.stderr)
    data, figures = [output / n for n in DATA_FILES], [output / n for n in FIGURE_FILES]
    before = file_states(data + figures)
    received = handled()
    try:
        result.save(output, plots=plots)
    except BaseException as error:
        if not interrupted_by(error, received):
            raise
        changed = [old != new for old, new in zip(before, file_states(data + figures))]
        if not any(changed[: len(data)]):  # the data files are published together, or not
            what = f"while saving: the {runs} finished runs are lost ({folder} is as it was)"
        elif plots and result.rows and not changed[len(data)]:
            what = (
                f"while saving: the {runs} finished runs were saved to {folder}, "
                "the figures are lost"
            )
        else:
            what = f"after saving: the {runs} finished runs were saved to {folder}"
        print(f"tsmc-pin: interrupted again {what}", file=sys.stderr)
        return interrupted_status()
    print(f"tsmc-pin: {how}: {runs} of {tasks} runs finished, saved to {folder}", file=sys.stderr)
    return interrupted_status()


def _print_summary(result: Any) -> None:
    keys = list(result.config.grid)
    headers = [
        *keys,
        "runs",
        "div.",
        "IAE nominal",
        "IAE p50",
        "IAE p95",
        "IAE worst",
        "max|e| nominal",
        "max|e| worst",
    ]
    rows = [
        [
            *(entry[k] for k in keys),
            entry["runs"],
            entry["diverged"],
            entry.get("iae_nominal"),
            entry.get("iae_p50"),
            entry.get("iae_p95"),
            entry.get("iae_worst"),
            entry.get("max_abs_e_nominal"),
            entry.get("max_abs_e_worst"),
        ]
        for entry in result.summary()
    ]
    print()
    print(format_table(headers, rows))
    print(
        f"\n{result.runs} simulations in {result.elapsed:.1f} s: {result.throughput:.2f} per "
        f"second ({result.backend}, {result.workers} worker(s)). IAE is summed over the "
        "joints, in [rad s]; max|e| in [rad]."
    )
