"""Monte Carlo robustness of the paper's TSMC on all local cores or a Dask cluster, from Python."""

from __future__ import annotations

import argparse
from pathlib import Path

from tsmc_pin.sweep import SweepConfig, run_sweep

HERE = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--samples", type=int, default=100, help="Monte Carlo samples")
    parser.add_argument("--scheduler", default=None, help="Dask scheduler, tcp://HOST:PORT")
    parser.add_argument("--output", type=Path, default=Path("sweep-paper-monte-carlo"))
    args = parser.parse_args()

    config = SweepConfig.from_toml(HERE / "paper_monte_carlo.toml").replace(samples=args.samples)
    result = run_sweep(config, scheduler=args.scheduler, progress=True)
    (entry,) = result.summary()
    print(
        f"{entry['runs']} runs, {entry['diverged']} diverged: IAE nominal "
        f"{entry['iae_nominal']:.5f}, median {entry['iae_p50']:.5f}, 95th percentile "
        f"{entry['iae_p95']:.5f}, worst {entry['iae_worst']:.5f} rad s "
        f"(sample {entry['iae_worst_sample']})"
    )
    print(f"{result.throughput:.1f} simulations/s on {result.workers} worker(s)")
    for path in result.save(args.output):
        print("wrote", path)


if __name__ == "__main__":
    main()
