"""``tsmc-pin replicate``: the paper's experiment (Section V), our IAE beside Table II."""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from .._text import printable
from ..descriptions.resources import PAPER_URDF
from ..experiments.evidence import evidence
from ..experiments.paper import PAPER_IAE, iae_ratio, iae_spread, paper_scenario, sensitivity_study
from ..fileio import write_json
from ..outputs import describe
from ..plots import plot_result
from ._common import finite_float, format_table, nonnegative_int
from .simulate import check_run_outputs
from .view import add_html_argument, write_html


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "replicate",
        help="run the paper's experiment and compare the IAE with Table II",
        description="Simulate Section V of the paper (Table I arm, q_d = 0.2 + 2 sin 2t, "
        "+-10 % mass uncertainty, +-1e-4 noise, 1 ms step, beta = 3, gamma = 1.5, "
        "k1 = k2 = 35, rho = 0.9) with the assumptions the paper leaves open stated, and print "
        "our IAE beside Table II. --sensitivity varies those assumptions; --evidence checks the "
        "reaching law of (17), the finite-time bounds of (6)/(8) and compares controllers.",
    )
    parser.add_argument(
        "--model",
        choices=("closed-form", "pinocchio"),
        default="closed-form",
        help="model the controller computes its law on (default: closed-form)",
    )
    parser.add_argument(
        "--law",
        choices=("derived", "printed"),
        default="derived",
        help="form of the |ė| term of (16) (default: derived)",
    )
    parser.add_argument(
        "--q0",
        type=finite_float,
        nargs="+",
        default=None,
        metavar="RAD",
        help="initial joint angles, one or per joint (default: 0)",
    )
    parser.add_argument(
        "--v0",
        type=finite_float,
        nargs="+",
        default=None,
        metavar="RAD/S",
        help="initial joint speeds, one or per joint (default: 0)",
    )
    parser.add_argument(
        "--duration",
        type=finite_float,
        default=None,
        metavar="S",
        help="simulated time in s (default: 10)",
    )
    parser.add_argument(
        "--mass-scale",
        type=finite_float,
        nargs="+",
        default=None,
        metavar="F",
        help="plant link-mass factors, one or per link (default: 1.1)",
    )
    parser.add_argument(
        "--control",
        choices=("zoh", "continuous"),
        default="zoh",
        help="zoh: torque held over each step (default); continuous: re-evaluated at every "
        "RK4 stage, like a continuous Simulink block",
    )
    parser.add_argument(
        "--seed",
        type=nonnegative_int,
        default=0,
        metavar="S",
        help="seed of the measurement noise (default: 0)",
    )
    parser.add_argument(
        "--json",
        default=None,
        metavar="FILE.json",
        help="write the report as JSON ('-': to standard output, the report then goes to "
        "standard error)",
    )
    parser.add_argument(
        "--plots",
        default=None,
        metavar="DIR",
        help="write the Appendix-style figures (PNG) into DIR",
    )
    parser.add_argument(
        "--save",
        default=None,
        metavar="FILE.npz",
        help="save the run's arrays (.npz, with a .json summary beside it)",
    )
    parser.add_argument(
        "--sensitivity",
        action="store_true",
        help="also run the sensitivity table and the Table II fits (~45 s)",
    )
    parser.add_argument(
        "--evidence",
        action="store_true",
        help="also check the theory: reaching law, finite-time bounds, "
        "controller comparison (~5 s)",
    )
    add_html_argument(parser)
    parser.set_defaults(func=run)


def _one_or_three(values: list[float] | None) -> Any:
    if values is None:
        return None
    return values[0] if len(values) == 1 else tuple(values)


def build_scenario(args: argparse.Namespace) -> Any:
    """The scenario of the command line (defaults: :func:`tsmc_pin.paper_scenario`)."""

    changes: dict[str, Any] = {"law": args.law, "seed": args.seed, "control": args.control}
    for name in ("q0", "v0", "mass_scale"):
        value = _one_or_three(getattr(args, name))
        if value is not None:
            changes[name] = value
    if args.duration is not None:
        changes["duration"] = args.duration
    return paper_scenario(args.model, **changes)


def run(args: argparse.Namespace) -> int:

    scenario = build_scenario(args)
    outputs = check_run_outputs(args, PAPER_URDF)
    assumptions = scenario.assumptions()
    started = time.perf_counter()
    result = scenario.run(progress=1.0)
    elapsed = time.perf_counter() - started
    iae = result.iae().tolist()
    ratio = iae_ratio(iae)

    print(
        "Replication of Section V / Table II (Trajectory Tracking of Robotic Manipulator "
        "using TSMC)"
    )
    print(
        f"  controller: TSMC (16), law {assumptions['law']}, on the "
        f"{assumptions['controller_model']} model; gains {_gains(assumptions['gains'])}"
    )
    print(f"  plant: {assumptions['plant']}, mass scale {assumptions['mass_scale']}")
    print(
        f"  q0 = {assumptions['q0']} rad, v0 = {assumptions['v0']} rad/s, "
        f"{assumptions['duration']:g} s at dt = {assumptions['dt']:g} s "
        f"({assumptions['integrator']}, {assumptions['control']}), "
        f"noise +-{assumptions['noise']:g} (seed {assumptions['seed']})"
    )
    print()
    print(
        format_table(
            ["joint", "IAE ours", "IAE Table II", "ratio"],
            [(name, a, b, r) for name, a, b, r in zip(result.joint_names, iae, PAPER_IAE, ratio)],
        )
    )
    print(
        f"\nsimulated in {elapsed:.3f} s; max |e| over the last second: "
        + ", ".join(f"{x:.3g}" for x in result.max_abs_error_final())
        + " rad"
    )

    report: dict[str, Any] = {
        "iae": iae,
        "paper_iae": list(PAPER_IAE),
        "ratio": ratio,
        "assumptions": assumptions,
        "metrics": result.summary(),
        "wall_time": elapsed,
    }
    if args.evidence:
        report["evidence"] = _evidence(scenario)
    if args.sensitivity:
        report["sensitivity"] = _sensitivity(scenario)
    if args.save:
        path = result.save(args.save)
        print(f"\nrun saved to {printable(path)}")
    if args.plots:
        paths = plot_result(result, args.plots, title="TSMC (16), paper scenario")
        print(f"\nfigures written: {', '.join(printable(p) for p in paths)}")
    write_html(args.html, result, scenario.plant())
    if args.json:
        write_json(outputs["--json"], report)
        print(f"\nreport written to {describe(outputs['--json'])}")
    return 0


def _gains(gains: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in gains.items())


def _sensitivity(scenario: Any) -> dict[str, Any]:

    print(
        "\nSensitivity of the IAE to the assumptions the paper leaves open "
        "(each row changes the baseline):"
    )
    study = sensitivity_study(scenario)
    rows = study["rows"]
    print(
        format_table(
            [
                "group",
                "variant",
                "IAE 1",
                "IAE 2",
                "IAE 3",
                "ratio 1",
                "ratio 2",
                "ratio 3",
                "spread %",
            ],
            [(r["group"], r["label"], *r["iae"], *r["ratio"], 100 * r["spread"]) for r in rows],
        )
    )
    print(
        "(spread = (max - min) / mean of the three IAE; Table II: "
        f"{100 * iae_spread(PAPER_IAE):.2f} %)"
    )
    for key, how in (
        ("fit_initial_position", "torque held over each step"),
        ("fit_initial_position_continuous", "law per stage"),
    ):
        fit = study[key]
        if fit["q0"] is None:
            print(
                f"\nNo initial angle at rest in [0, 0.2] rad matches Table II's mean IAE on the "
                f"nominal plant ({how})."
            )
            continue
        print(
            f"\nNominal plant, {how}: at rest at q0 = {fit['q0']:.4f} rad on every joint, a "
            "one-parameter fit of Table II's mean IAE, gives "
            + ", ".join(f"{x:.5f}" for x in fit["iae"])
            + f" (spread {100 * fit['spread']:.2f} %)"
        )
    return study


def _evidence(scenario: Any) -> dict[str, Any]:

    report = evidence(scenario)
    print(
        "\n(a) Reaching law of (17), noise-free nominal runs: ṡ from eq. (12) with the "
        "plant's acceleration (q0 = v0 = 0, 2 s), and the finite difference of the recorded "
        "s on a run that starts on s = 0 with ė = -0.5 rad/s (1 s):"
    )
    rows = []
    for law in ("derived", "printed"):
        check = report[f"reaching_law_{law}"]
        rows.append(
            (
                law,
                check["max_residual_exact"],
                check["relative_exact"],
                check["random_states_residual"],
                check["surface_start_rms_residual_fd"],
                check["surface_start_rms_two_e_dot"],
                check["max_residual_unweighted"],
            )
        )
    print(
        format_table(
            [
                "law",
                "max |ṡ - ṡ(17)|, run",
                "relative",
                "max, 1000 random states",
                "RMS finite diff. - ṡ(17)",
                "RMS 2ė⁻",
                "max |ṡ - ṡ(15)|, run",
            ],
            rows,
        )
    )
    check = report["reaching_law_discontinuous"]
    print(
        "    discontinuous law (14), same run: max |ṡ - ṡ(17) with k sign(s)| = "
        f"{check['max_residual_exact']:.2g} (relative {check['relative_exact']:.2g}); "
        f"max |ṡ - ṡ(13)|, ṡ(13) = -k sign(s): {check['max_residual_unweighted']:.4g}"
    )
    print("\n(b) Finite time, noise-free nominal run from q0 = 0, v0 = 0, threshold 1e-2:")
    print(
        "    reaching s -> 0 in θ = ∫βγ|ė|^(γ-1)dt (eq. 6 FTSM = eq. 8 with V = s²/2);"
        " sliding e -> 0 on s = 0 in real time (eq. 6 TSM)"
    )
    print(
        "    the test is predicted (pred) against measured (meas) time to the threshold; the "
        "bounds are times to exactly 0, longer than any time to 1e-2 by construction"
    )
    table = [
        (
            key.removeprefix("dt="),
            row["joint"],
            row["theta_reach_predicted"],
            row["theta_reach_measured"],
            row["theta_reach_bound"],
            row["t_reach_measured"],
            row["t_slide_predicted"],
            row["t_slide_measured"],
            row["t_slide_bound"],
        )
        for key, rows_dt in report["finite_time"].items()
        for row in rows_dt
    ]
    print(
        format_table(
            [
                "dt",
                "joint",
                "θ_r pred",
                "θ_r meas",
                "θ_r bound",
                "t_r meas [s]",
                "t_s pred [s]",
                "t_s meas [s]",
                "t_s bound [s]",
            ],
            table,
        )
    )
    print(
        "\n(c) Controllers on the scenario (settling band 0.05 rad; chattering = total "
        "variation of τ, whole run / second half):"
    )
    print(
        format_table(
            [
                "controller",
                "IAE (mean)",
                "settling [s] (max)",
                "max |τ| [N m]",
                "chattering",
                "chattering 2nd half",
                "max |e| last s",
            ],
            [
                (
                    r["controller"],
                    float(np.mean(r["iae"])),
                    float(np.max(r["settling_time"])),
                    float(np.max(r["torque_max"])),
                    float(np.sum(r["chattering"])),
                    float(np.sum(r["chattering_second_half"])),
                    float(np.max(r["max_abs_error_final"])),
                )
                for r in report["comparison"]
            ],
        )
    )
    return report
