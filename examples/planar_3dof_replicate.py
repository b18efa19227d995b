"""Replicate the paper's Section V (Table II) with stated assumptions, and draw its figures."""

import sys

import tsmc_pin.experiments.paper as sc
from tsmc_pin.plots import plot_result


def main() -> None:
    scenario = sc.paper_scenario()  # q0 = v0 = 0, 10 s, masses +10 %, closed-form controller
    result = scenario.run()
    print("assumptions:", scenario.assumptions())
    print(f"\n{'joint':8s} {'IAE ours':>10s} {'Table II':>10s} {'ratio':>7s}")
    for name, ours, paper, ratio in zip(
        result.joint_names, result.iae(), sc.PAPER_IAE, sc.iae_ratio(result.iae())
    ):
        print(f"{name:8s} {ours:10.5f} {paper:10.5f} {ratio:7.2f}")
    if len(sys.argv) > 1:
        for path in plot_result(result, sys.argv[1], title="TSMC (16), paper scenario"):
            print("wrote", path)


if __name__ == "__main__":
    main()
