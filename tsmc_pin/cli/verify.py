"""``tsmc-pin verify``: closed form vs Pinocchio, model checks, and the paper's errata."""

from __future__ import annotations

import argparse
from typing import Any

from .._text import printable
from ..descriptions.resources import PAPER_URDF
from ..errors import ModelError
from ..experiments.mujoco_check import mujoco_checks
from ..experiments.verification import VerificationReport, verify
from ..fileio import write_json
from ..models import PinocchioModel
from ..outputs import Output, describe
from ..simulation.mujoco_plant import import_mujoco
from ._common import (
    add_lock_argument,
    add_urdf_arguments,
    check_outputs,
    description_options,
    format_table,
    nonnegative_int,
    positive_int,
)


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "verify",
        help="cross-validate the closed-form model against Pinocchio and list the errata",
        description="Compare the paper's closed-form M, C and G (eq. 19) with Pinocchio's CRBA, "
        "RNEA and ABA over seeded random states, check Properties I and II, RNEA/ABA "
        "consistency and forward kinematics against yourdfpy, and list every typo of the "
        "printed model. With --urdf, run the checks that need no closed form on that arm. "
        "Each tolerance scales with the magnitude of the terms it compares (see "
        "tsmc_pin.experiments.verification), so light, heavy and long arms are held to the "
        "same standard.",
    )
    add_urdf_arguments(parser)
    add_lock_argument(parser)
    parser.add_argument(
        "--samples",
        type=positive_int,
        default=1000,
        metavar="N",
        help="number of random states (default: 1000)",
    )
    parser.add_argument(
        "--seed",
        type=nonnegative_int,
        default=0,
        metavar="S",
        help="seed of the random states (default: 0)",
    )
    parser.add_argument(
        "--mujoco",
        choices=("auto", "on", "off"),
        default="auto",
        help="cross-check MuJoCo against Pinocchio on the arm (M and C q̇ + G at the random "
        "states, and a 10 s closed loop on either plant with RK4 and Euler): auto (default) "
        'when mujoco is installed, on: required (pip install "tsmc_pin[mujoco]"), off',
    )
    parser.add_argument(
        "--json",
        type=str,
        default=None,
        metavar="FILE.json",
        help="also write the report as JSON ('-': to standard output, the table then goes to "
        "standard error)",
    )
    parser.set_defaults(func=run)


def _mujoco_checks(args: argparse.Namespace, report: VerificationReport) -> str | None:
    """Add the MuJoCo cross-checks to ``report`` (:func:`~tsmc_pin.experiments.mujoco_check.
    mujoco_checks`) as ``--mujoco`` asks; the line to print when they are skipped.

    Raises:
        ModelError: With ``--mujoco on`` when mujoco cannot be imported (how to install it)
            or the MuJoCo plant does not take the arm (``auto``: skipped, and said so).
    """
    if args.mujoco == "off":
        return None
    try:
        import_mujoco()
    except ModelError as err:
        if args.mujoco == "on":
            raise
        return f"MuJoCo cross-check skipped: {err} ({err.hint})"
    model = PinocchioModel.from_file(
        args.urdf or PAPER_URDF, locked_joints=dict(args.lock) or None, **description_options(args)
    )
    try:
        report.checks.extend(mujoco_checks(model, samples=args.samples, seed=args.seed))
    except ModelError as err:  # an arm the MuJoCo plant does not take (a moving mimic joint)
        if args.mujoco == "on":
            raise
        return f"MuJoCo cross-check skipped: {err}" + (f" ({err.hint})" if err.hint else "")
    return None


def run(args: argparse.Namespace) -> int:

    outputs = check_outputs(
        [Output.file("--json", args.json, suffixes=(".json",), stream=True)],
        inputs={"--urdf": args.urdf},
    )
    report = verify(
        args.urdf,
        locked_joints=dict(args.lock) or None,
        samples=args.samples,
        seed=args.seed,
        **description_options(args),
    )
    mujoco_line = _mujoco_checks(args, report)
    print(
        f"Verification of {printable(report.urdf)}: {report.samples} random states, "
        f"seed {report.seed}"
    )
    print()
    print(
        format_table(
            ["check", "error", "tolerance", "error/tol", "passed"],
            [(c.name, c.error, c.tolerance, c.ratio, c.passed) for c in report.checks],
        )
    )
    print("(at each check's worst entry; a tolerance is 16 nv ε x the size of the terms compared)")
    if mujoco_line:
        print(mujoco_line)
    details = [(c.name, c.detail) for c in report.checks if c.detail]
    if report.bounds:
        b = report.bounds
        print(
            f"\nProperty I bounds over the samples: mu1 = {b['mu1']:.6g}, mu2 = {b['mu2']:.6g}"
            f"  (||M|| in [{b['norm_min']:.6g}, {b['norm_max']:.6g}])"
        )
    for name, detail in details:
        if "mu1" not in detail:
            print(f"  {printable(name)}: {printable(detail)}")
    if report.entries:
        print("\nClosed form (corrected) vs Pinocchio, entry by entry:")
        print(
            format_table(
                ["entry", "max abs error", "max error/terms", "max |value|"],
                [
                    (e["entry"], e["max_abs_error"], e["max_rel_error"], e["max_abs_value"])
                    for e in report.entries
                ],
            )
        )
    if report.errata:
        print(f"\nErrata of the printed paper ({len(report.errata)} found):")
        print(
            format_table(
                ["term", "eq.", "printed", "corrected", "max abs error", "found by"],
                [
                    (e.term, e.equation, e.printed, e.corrected, e.max_abs_error_printed, e.found)
                    for e in report.errata
                ],
            )
        )
    if args.json:
        write_json(outputs["--json"], report.to_dict())
        print(f"\nreport written to {describe(outputs['--json'])}")
    failed = [printable(c.name) for c in report.checks if not c.passed]
    print()
    if failed:
        print(f"FAILED: {len(failed)} of {len(report.checks)} checks: " + "; ".join(failed))
        return 1
    print(f"passed: all {len(report.checks)} checks")
    return 0
