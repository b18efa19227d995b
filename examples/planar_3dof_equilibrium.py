"""The paper run's persistent error is the finite-gain equilibrium s = r⁻¹(d) of its mass error.

Prints the numbers of docs/replication.md ("Why an error persists", "Why the joints differ")
and writes the figure: s(t) against r⁻¹(d(t)) and the error e(t) against the error of the
shifted surface e + β sig(ė)^γ = r⁻¹(d), per joint, on the baseline run.
Usage: ``python examples/planar_3dof_equilibrium.py [--png FILE] [--json FILE]`` (~1 min).
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path
from typing import Any

import numpy as np

import tsmc_pin.experiments.paper as sc
from tsmc_pin.experiments.theory import disturbance_equilibrium, tsm_time
from tsmc_pin.fileio import write_json

#: After the transient: the sliding phase from e = 0.2 rad reaches 0.01 rad in 2.3 s.
START = 3.0


def figure(eq: Any, names: tuple[str, ...], path: Path) -> None:
    """Two columns per joint row: s and r⁻¹(d); e and the shifted surface's error."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(names), 2, sharex=True, squeeze=False)
    window = eq.t >= 1.0
    t = eq.t[window]
    for j, name in enumerate(names):
        left, right = axes[j]
        left.plot(t, eq.s[window, j], lw=1.2, label="s (run)")
        left.plot(t, eq.s_equilibrium[window, j], lw=1.0, ls="--", label="r⁻¹(d) (equilibrium)")
        left.set_ylabel(f"{name}: s")
        right.plot(t, eq.e[window, j], lw=1.2, label="e (run)")
        shifted = np.where(t >= eq.start, eq.e_equilibrium[window, j], np.nan)
        right.plot(
            t,
            shifted,
            lw=1.0,
            ls="--",
            label=f"e of e + β sig(ė)^γ = r⁻¹(d), from t = {eq.start:g} s",
        )
        right.set_ylabel(f"{name}: e [rad]")
        for ax in (left, right):
            ax.grid(True, alpha=0.3)
            ax.axhline(0.0, color="k", lw=0.5)
        right.axvline(eq.start, color="k", lw=0.5, ls=":")
    axes[0, 0].legend(loc="lower right", fontsize=8)
    axes[0, 1].legend(loc="lower right", fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle("Paper baseline (+10 % masses): s settles at r⁻¹(d), not at 0")
    fig.savefig(path, dpi=110)


def spread(iae: Any) -> float:
    return float(sc.iae_spread(iae))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--png", default="equilibrium.png", help="figure to write (PNG)")
    parser.add_argument("--json", default=None, help="also write every number as JSON")
    args = parser.parse_args()
    out: dict[str, Any] = {}

    base = sc.paper_scenario()
    result = base.run()
    eq = disturbance_equilibrium(result, base.plant(), base.build_controller(), start=START)
    rows = eq.summary()
    out["tsmc"] = rows
    print(f"Baseline run, t >= {START:g} s (TSMC (16), paper gains):")
    for name, row in zip(result.joint_names, rows):
        print(
            f"  {name}: max |d| {row['max_abs_d']:.3f} rad/s²; RMS s {row['rms_s']:.4f}, "
            f"RMS r⁻¹(d) {row['rms_s_equilibrium']:.4f}, RMS gap {row['rms_gap']:.4f} "
            f"({100 * row['relative_gap']:.1f} %), correlation {row['correlation']:.4f}; "
            f"max |e| {row['max_abs_e']:.4f} rad, of the shifted surface "
            f"{row['max_abs_e_equilibrium']:.4f} rad, RMS gap "
            f"{100 * row['relative_e_gap']:.1f} % of RMS e {row['rms_e']:.4f}"
        )
    noise_free = base.replace(noise=0.0)
    check = disturbance_equilibrium(
        noise_free.run(), noise_free.plant(), noise_free.build_controller(), start=START
    )
    residual = float(np.max(np.abs(check.law_residual)))
    out["law_residual_noise_free"] = residual
    print(f"  noise-free run: max |ṡ + βγ|ė|^(γ−1) (r(s) − d)| = {residual:.2g} (whole run)")

    switching = base.replace(controller="tsmc-discontinuous")
    eq_switch = disturbance_equilibrium(
        switching.run(), switching.plant(), switching.build_controller(), start=START
    )
    rows_switch = eq_switch.summary()
    last = eq_switch.summary(start=result.t[-1] - 1.0)
    out["tsmc_discontinuous"] = {"after_start": rows_switch, "last_second": last}
    print(f"Discontinuous TSMC (14), k = 35, t >= {START:g} s: r⁻¹(d) = 0 while |d| < k:")
    for name, row, end in zip(result.joint_names, rows_switch, last):
        print(
            f"  {name}: max |d| {row['max_abs_d']:.3f} rad/s² (< k), "
            f"max |e| over the last second {end['max_abs_e']:.2g} rad"
        )

    numerics = {
        "RK4, torque held": {},
        "RK4, law per stage": {"control": "continuous"},
        "semi-implicit Euler": {"integrator": "euler"},
    }
    table_ii = spread(sc.PAPER_IAE)
    print(
        f"\nSpread (max − min) / mean of the three IAE (Table II: {100 * table_ii:.2f} %), "
        "10 s, every link mass +-10 % (8 corners):"
    )
    corners = []
    for label, changes in numerics.items():
        spreads = []
        for scales in itertools.product((0.9, 1.1), repeat=3):
            iae = base.replace(mass_scale=scales, **changes).run().iae()
            corners.append({"numerics": label, "mass_scale": scales, "iae": iae.tolist()})
            spreads.append(spread(iae))
        print(f"  {label}: {100 * min(spreads):.2f} % to {100 * max(spreads):.1f} %")
    out["corners"] = corners
    print("Nominal plant, at rest at q0 = 0 / 0.138, durations 2 / 5 / 10 / 20 s:")
    nominal_spreads = []
    for label, changes in numerics.items():
        cells = []
        for duration in (2.0, 5.0, 10.0, 20.0):
            for q0 in (0.0, 0.138):
                scenario = base.replace(mass_scale=1.0, duration=duration, q0=q0, **changes)
                value = spread(scenario.run().iae())
                nominal_spreads.append(
                    {"numerics": label, "duration": duration, "q0": q0, "spread": value}
                )
                cells.append(f"{100 * value:.3f}")
        print(f"  {label}: " + " / ".join(cells) + " %")
    out["nominal_spreads"] = nominal_spreads

    slide = 3.0 ** (-1 / 1.5), 1 / 1.5  # ė = −β^(−1/γ) sig(e)^(1/γ) on s = 0
    exact, to_threshold = tsm_time(0.2, *slide), tsm_time(0.2, *slide) - tsm_time(0.01, *slide)
    out["sliding_time_from_0.2"] = {"to_0": float(exact), "to_0.01": float(to_threshold)}
    print(
        f"\nSliding phase from |e| = 0.2 rad (eq. 6 with β^(−1/γ), 1/γ): "
        f"{float(exact):.3f} s to 0, {float(to_threshold):.3f} s to 0.01 rad"
    )

    figure(eq, result.joint_names, Path(args.png))
    print(f"\nfigure written to {args.png}")
    if args.json:
        write_json(args.json, out)
        print(f"written to {args.json}")


if __name__ == "__main__":
    started = time.perf_counter()
    main()
    print(f"(total {time.perf_counter() - started:.1f} s)")
