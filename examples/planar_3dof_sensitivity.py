"""Produce the replication numbers of the README and docs/replication.md, as Markdown tables.

Runs the paper scenario, the sensitivity table, the Table II fit, the three pieces of evidence
(reaching law, finite-time bounds, controller comparison) and the timing of the 10 s run.
Usage: ``python examples/planar_3dof_sensitivity.py [--json FILE]`` (about a minute and a half).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

import tsmc_pin.experiments.paper as sc
from tsmc_pin import PAPER_URDF
from tsmc_pin.controllers import TSMC, DiscontinuousTSMC, reaching_law_residual
from tsmc_pin.experiments.theory import finite_time_report, reaching_law_check, surface_start
from tsmc_pin.fileio import write_json
from tsmc_pin.models import PaperModel, PinocchioModel
from tsmc_pin.references import PAPER_REFERENCE
from tsmc_pin.simulation import simulate


def table(headers: list[str], rows: list[list[Any]]) -> str:
    def cell(x: Any) -> str:
        if isinstance(x, float):
            return "–" if not np.isfinite(x) else (f"{x:.4g}" if abs(x) < 1e5 else f"{x:.3e}")
        return str(x).replace("|", "\\|")

    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(cell(x) for x in row) + " |" for row in rows]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default=None, help="also write every number as JSON")
    args = parser.parse_args()
    out: dict[str, Any] = {}

    base = sc.paper_scenario()
    result = base.run()
    out["baseline"] = {"iae": result.iae().tolist(), "assumptions": base.assumptions()}
    print("## Our IAE beside Table II\n")
    print(
        table(
            ["joint", "IAE ours", "IAE Table II", "ratio"],
            [
                [n, a, b, r]
                for n, a, b, r in zip(
                    result.joint_names, result.iae(), sc.PAPER_IAE, sc.iae_ratio(result.iae())
                )
            ],
        )
    )
    print(f"\nAssumptions: {base.assumptions()}\n")

    print("## Timing of the 10 s paper run (simulation loop, best of 3)\n")
    nominal = PinocchioModel.from_urdf(PAPER_URDF)
    plant = nominal.with_mass_scale(1.1)
    timing = []
    for label, model in (("closed-form", PaperModel()), ("pinocchio", nominal)):
        best = min(
            simulate(
                plant, TSMC(model), PAPER_REFERENCE, 10.0, q0=0.0, v0=0.0, noise=1e-4, seed=0
            ).metadata["wall_time"]
            for _ in range(3)
        )
        timing.append([label, best, 1e6 * best / 10_000])
    print(table(["controller model", "loop time [s]", "per step [us]"], timing))
    out["timing"] = timing

    print("\n## Sensitivity to what the paper leaves open\n")
    rows = sc.sensitivity(base)
    out["sensitivity"] = rows
    print(
        table(
            [
                "group",
                "variant",
                "IAE 1",
                "IAE 2",
                "IAE 3",
                "ratio (mean)",
                "spread %",
                "max abs e, last s",
            ],
            [
                [
                    r["group"],
                    r["label"],
                    *r["iae"],
                    float(np.mean(r["ratio"])),
                    100 * r["spread"],
                    float(np.max(r["max_abs_error_final"])),
                ]
                for r in rows
            ],
        )
    )
    for control in ("zoh", "continuous"):
        fit = sc.fit_initial_position(base.replace(mass_scale=1.0, control=control))
        out[f"fit_initial_position_{control}"] = fit
        print(
            f"\nNominal plant, {control} control, at rest at q0 = c on every joint: Table II's "
            f"mean IAE needs c = {fit['q0']:.4f} rad (IAE {np.round(fit['iae'], 5).tolist()}, "
            f"spread {100 * sc.iae_spread(fit['iae']):.2f} %; c = 0 gives "
            f"{fit['bracket'][0]:.4f}, c = 0.2 gives {fit['bracket'][1]:.4f})."
        )

    print("\n## Evidence (a): the reaching law of (17) along the closed loop\n")
    evidence_a = []
    start = surface_start(3.0, 1.5, -0.5, *PAPER_REFERENCE(0.0)[:2])
    for law in ("derived", "printed"):
        controller = TSMC(nominal, law=law)
        run = simulate(nominal, controller, PAPER_REFERENCE, 2.0, q0=0.0, v0=0.0)
        check = reaching_law_check(run, controller, nominal)
        random_states = reaching_law_residual(nominal, law, 1000, 0)
        on_surface = simulate(nominal, controller, PAPER_REFERENCE, 1.0, q0=start[0], v0=start[1])
        fd = reaching_law_check(on_surface, controller, nominal)["rms_residual_fd"]
        two_e_dot = float(np.sqrt(np.mean((2 * np.minimum(on_surface.e_dot, 0.0)) ** 2)))
        evidence_a.append(
            [
                law,
                check["max_residual_exact"],
                check["relative_exact"],
                random_states,
                fd,
                two_e_dot,
                float(np.max(np.abs(on_surface.s))),
                check["max_residual_unweighted"],
            ]
        )
    switching = DiscontinuousTSMC(nominal)
    run = simulate(nominal, switching, PAPER_REFERENCE, 2.0, q0=0.0, v0=0.0)
    check = reaching_law_check(run, switching, nominal)
    evidence_a.append(
        [
            "discontinuous (14)",
            check["max_residual_exact"],
            check["relative_exact"],
            float("nan"),
            float("nan"),
            float("nan"),
            float("nan"),
            check["max_residual_unweighted"],
        ]
    )
    out["reaching_law"] = evidence_a
    print(
        table(
            [
                "law",
                "max abs(ṡ − ṡ₁₇), run",
                "relative",
                "max, 1000 random states",
                "RMS(finite diff. − ṡ₁₇), surface start",
                "RMS 2ė⁻",
                "max abs s, surface start",
                "max abs(ṡ − ṡ₁₃ or ṡ₁₅), run (unweighted law)",
            ],
            evidence_a,
        )
    )

    print("\n## Evidence (b): finite-time convergence against eq. (6)/(8)\n")
    evidence_b = []
    for dt in (1e-3, 5e-5):
        controller = TSMC(nominal)
        run = simulate(nominal, controller, PAPER_REFERENCE, 3.5, dt=dt, q0=0.0, v0=0.0)
        for row in finite_time_report(run, controller, eps_s=1e-2, eps_e=1e-2):
            evidence_b.append(
                [
                    f"{dt:g}",
                    row["joint"],
                    row["s0"],
                    row["theta_reach_predicted"],
                    row["theta_reach_measured"],
                    row["theta_reach_bound"],
                    row["t_reach_measured"],
                    row["e_reach"],
                    row["t_slide_predicted"],
                    row["t_slide_measured"],
                    row["t_slide_bound"],
                ]
            )
    out["finite_time"] = evidence_b
    print(
        table(
            [
                "dt [s]",
                "joint",
                "s(0)",
                "θ to 1e-2, eq. 6",
                "θ measured",
                "θ bound (to 0)",
                "t reach [s]",
                "e at reach",
                "t slide to 1e-2, eq. 6 [s]",
                "t slide measured",
                "t slide bound (to 0)",
            ],
            evidence_b,
        )
    )

    print("\n## Evidence (c): TSMC (16), discontinuous TSMC (14), computed torque\n")
    rows_c = sc.comparison(base)
    out["comparison"] = rows_c
    print(
        table(
            [
                "controller",
                "gains",
                "IAE (per joint)",
                "settling [s] (max, 0.05 rad)",
                "max abs τ [N m]",
                "chattering (TV of τ)",
                "TV, second half",
                "max abs e, last s",
            ],
            [
                [
                    r["controller"],
                    r["gains"],
                    np.round(r["iae"], 4).tolist(),
                    float(np.max(r["settling_time"])),
                    float(np.max(r["torque_max"])),
                    float(np.sum(r["chattering"])),
                    float(np.sum(r["chattering_second_half"])),
                    float(np.max(r["max_abs_error_final"])),
                ]
                for r in rows_c
            ],
        )
    )
    if args.json:
        write_json(args.json, out)
        print(f"\nwritten to {args.json}")


if __name__ == "__main__":
    started = time.perf_counter()
    main()
    print(f"\n(total {time.perf_counter() - started:.1f} s)")
