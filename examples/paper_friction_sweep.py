"""What each mismatch costs the paper's TSMC on MuJoCo: the Monte Carlo of
examples/paper_friction_sweep.toml with its masses alone, with damping, friction or armature
drawn beside them, and with all three (the table of docs/mujoco_plant.md, "Sweeps over the
plant's mismatch"). Needs mujoco (pip install ".[mujoco]")."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from tsmc_pin.sweep import SweepConfig, run_sweep

HERE = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--samples", type=int, default=200, help="Monte Carlo samples")
    parser.add_argument("--workers", type=int, default=None, help="local workers (all cores)")
    args = parser.parse_args()

    example = SweepConfig.from_toml(HERE / "paper_friction_sweep.toml")
    ranges = {name: getattr(example, f"{name}_range") for name in example.plant_draws}
    cases = {"masses alone": {}}
    cases.update(
        {f"+ {name} {low:g}-{high:g}": {name: (low, high)} for name, (low, high) in ranges.items()}
    )
    cases["all three"] = ranges
    print(f"{'drawn besides the masses':<26} {'nominal':>8} {'p50':>7} {'p95':>7} {'worst':>7} "
          f"{'max|e|':>7} {'wall':>7}")  # fmt: skip
    for label, drawn in cases.items():
        config = example.replace(
            samples=args.samples,
            **{f"{name}_range": drawn.get(name) for name in ("damping", "friction", "armature")},
        )
        started = time.perf_counter()
        (entry,) = run_sweep(config, workers=args.workers).summary()
        wall = time.perf_counter() - started
        print(
            f"{label:<26} {entry['iae_nominal']:8.3f} {entry['iae_p50']:7.3f} "
            f"{entry['iae_p95']:7.3f} {entry['iae_worst']:7.3f} "
            f"{entry['max_abs_e_worst']:7.3f} {wall:6.1f}s"
        )
    print("IAE summed over the joints [rad s], max|e| the worst sample's [rad]")


if __name__ == "__main__":
    main()
