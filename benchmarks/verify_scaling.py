"""Time ``tsmc_pin.experiments.verification`` on generated serial chains of 7 to 128 joints.

Usage::

    python benchmarks/verify_scaling.py [--samples N] [--sizes 7 30 64 128] [--json FILE]

One run per size (``tsmc_pin.testing.arms.serial_chain_urdf``, seed 0), wall time of the whole
call (loading, the dynamics checks on every sample, forward kinematics against yourdfpy on the
first ``FK_SAMPLES``), and the worst error/tolerance ratio of its checks. The dynamics checks
factor and invert M(q) at every sample: on a busy machine, OpenBLAS threads on these small
matrices can cost 10-30x; ``OPENBLAS_NUM_THREADS=1`` avoids it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import tsmc_pin as tp
from tsmc_pin.testing.arms import serial_chain_urdf


def measure(sizes: list[int], samples: int) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for dof in sizes:
            path = Path(folder) / f"chain_{dof}.urdf"
            path.write_text(serial_chain_urdf(dof))
            started = time.perf_counter()
            report = tp.verify(path, samples=samples, seed=0)
            seconds = time.perf_counter() - started
            rows.append(
                {
                    "dof": dof,
                    "samples": samples,
                    "seconds": seconds,
                    "passed": report.passed,
                    "worst_ratio": max(c.ratio or 0.0 for c in report.checks),
                }
            )
            print(
                f"{dof:4d} joints  {samples:5d} samples  {seconds:8.2f} s  "
                f"passed {report.passed}  worst error/tolerance {rows[-1]['worst_ratio']:.2g}",
                flush=True,
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=1000, help="random states (1000)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[7, 30, 64, 128])
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="write JSON")
    args = parser.parse_args(argv)
    rows = measure(args.sizes, args.samples)
    if args.json:
        threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
        args.json.write_text(json.dumps({"openblas_threads": threads, "runs": rows}, indent=1))
    return 0 if all(row["passed"] for row in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
