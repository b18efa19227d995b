"""Benchmark the MuJoCo plant against the Pinocchio plant: the same run, in one process.

Usage::

    python benchmarks/mujoco_plant.py [--json FILE] [--png FILE] [--quick]

Each case runs :func:`tsmc_pin.simulate` on the Pinocchio plant (ABA, tsmc_pin's RK4) and on
a :class:`~tsmc_pin.simulation.MujocoPlant` of the same arm (``mj_step``, MuJoCo's RK4),
with the same controller, reference, noise and step, one right after the other, ``repeats``
times. Reported per case: the best loop time per step of each (``Result.metadata
["wall_time"]``: the loop without the set-up), their ratio, the median over repeats of each
MuJoCo run divided by the Pinocchio run beside it (robust to a changing load), and the ratio
of the whole calls (set-up included: the MuJoCo plant copies its model and makes its data
per run). The goal of issue 15 is a ratio of at most 1.5.

Cases: the paper arm (3-DOF) and the Panda-like arm (7-DOF), the TSMC on a Pinocchio model,
with the compiled (numba) and the numpy laws; the MuJoCo plant without mismatch, with the
Panda joints' damping, friction and armature (friction is a constraint solved at each RK4
stage), with a disturbance (written at each stage by MuJoCo's control callback; the
Pinocchio plant samples it at the stage times too), and with the disturbance held over the
step (``stage_inputs=False``: no callback).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import tsmc_pin as tp
from tsmc_pin.controllers import TSMC
from tsmc_pin.simulation import MujocoPlant

SEVEN_DOF = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
#: The Panda values of docs/mujoco_plant.md (examples/mujoco_mismatch_study.py).
MISMATCH = {
    "damping": 1.0,
    "friction": 0.5 * np.array([0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489]),
    "armature": np.array([0.6057, 0.6057, 0.4625, 0.4625, 0.2055, 0.2055, 0.2055]),
}
GOAL = 1.5


def disturbance(t: float) -> np.ndarray:
    return np.array([2.0 * np.sin(5.0 * t)])


def run(plant: Any, controller: Any, reference: Any, duration: float, disturbed: bool) -> tuple:
    """(loop time per step, call time per step) of one simulate() call, in [s]."""
    steps = round(duration / 1e-3)
    started = time.perf_counter()
    result = tp.simulate(
        plant,
        controller,
        reference,
        duration,
        noise=1e-4,
        seed=1,
        disturbance=disturbance if disturbed else None,
    )
    total = time.perf_counter() - started
    return result.metadata["wall_time"] / steps, total / steps


def measure(
    label: str,
    model: tp.PinocchioModel,
    reference: Any,
    mismatch: dict[str, Any],
    disturbed: bool,
    jit: bool,
    duration: float,
    repeats: int,
) -> dict[str, Any]:
    os.environ["TSMC_PIN_JIT"] = "1" if jit else "0"
    n = model.nv
    options = {k: (v[:n] if isinstance(v, np.ndarray) else v) for k, v in mismatch.items()}
    # the Pinocchio plant samples the disturbance at the stage times either way
    plant = model.with_mass_scale(np.linspace(0.9, 1.1, len(model.body_names)))
    mujoco_plant = MujocoPlant(plant, **options)
    controller = TSMC(model, **tp.default_gains(model))
    run(plant, controller, reference, 0.05, disturbed)  # compile the laws, warm the caches
    run(mujoco_plant, controller, reference, 0.05, disturbed)
    pin_loop, mj_loop, pin_call, mj_call, paired = [], [], [], [], []
    for _ in range(repeats):
        a = run(plant, controller, reference, duration, disturbed)
        b = run(mujoco_plant, controller, reference, duration, disturbed)
        pin_loop.append(a[0])
        pin_call.append(a[1])
        mj_loop.append(b[0])
        mj_call.append(b[1])
        paired.append(b[0] / a[0])
    return {
        "case": label,
        "nv": n,
        "kernels": "numba" if jit else "numpy",
        "mismatch": sorted(k for k in mismatch if k != "stage_inputs"),
        "stage_inputs": mismatch.get("stage_inputs", True),
        "disturbance": disturbed,
        "pinocchio_step_us": 1e6 * min(pin_loop),
        "mujoco_step_us": 1e6 * min(mj_loop),
        "ratio": min(mj_loop) / min(pin_loop),
        "ratio_paired_median": statistics.median(paired),
        "ratio_with_setup": min(mj_call) / min(pin_call),
        "repeats": repeats,
        "duration_s": duration,
    }


def figure(rows: list[dict[str, Any]], path: Path) -> None:
    """The ratios per case (horizontal bars), with the goal."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 0.38 * len(rows) + 1.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    labels = [f"{r['case']}, {r['kernels']} laws" for r in rows]
    y = np.arange(len(rows))[::-1]
    ax.barh(y + 0.2, [r["ratio"] for r in rows], 0.4, label="best MuJoCo / best Pinocchio")
    ax.barh(y - 0.2, [r["ratio_paired_median"] for r in rows], 0.4, label="median of pairs")
    ax.axvline(GOAL, color="k", ls="--", lw=1, label=f"goal {GOAL:g}x")
    ax.axvline(1.0, color="k", lw=0.5)
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlabel("MuJoCo-plant loop time / Pinocchio-plant loop time (same run)")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(True, axis="x", alpha=0.3)
    fig.savefig(path, dpi=100)


def machine() -> dict[str, Any]:
    import mujoco
    import pinocchio

    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {
        "python": platform.python_version(),
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "mujoco": mujoco.__version__,
        "pinocchio": pinocchio.__version__,
        "numpy": np.__version__,
        "load_average": load,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write every number as JSON")
    parser.add_argument("--png", help="write the figure (PNG)")
    parser.add_argument("--quick", action="store_true", help="a few seconds (checks the script)")
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--duration", type=float, default=None, help="run length in [s]")
    parser.add_argument("--replot", help="only draw --png from this JSON of an earlier run")
    args = parser.parse_args(argv)
    if args.replot:
        import json

        figure(json.loads(Path(args.replot).read_text())["rows"], Path(args.png or "speed.png"))
        return 0
    from tsmc_pin import _jit
    from tsmc_pin.fileio import write_json

    repeats = args.repeats or (1 if args.quick else 7)
    duration = args.duration or (0.2 if args.quick else 5.0)
    paper = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    seven = tp.PinocchioModel.from_urdf(SEVEN_DOF)
    arms = [("paper 3-DOF", paper, tp.PAPER_REFERENCE), ("Panda-like 7-DOF", seven, None)]
    cases = [
        ("", {}, False),
        ("+ mismatch", MISMATCH, False),
        ("+ disturbance", {}, True),
        ("+ disturbance held", {"stage_inputs": False}, True),
    ]
    modes = [True, False] if _jit.enabled(True) else [False]
    rows = []
    try:
        for jit in modes:
            for name, model, reference in arms:
                reference = reference or tp.default_reference(model)
                for suffix, mismatch, disturbed in cases:
                    label = f"{name} {suffix}".strip()
                    row = measure(
                        label, model, reference, mismatch, disturbed, jit, duration, repeats
                    )
                    rows.append(row)
                    print(
                        f"{label:32s} {row['kernels']:6s} Pinocchio {row['pinocchio_step_us']:6.1f}"
                        f" us  MuJoCo {row['mujoco_step_us']:6.1f} us  ratio {row['ratio']:.2f}"
                        f" (pairs {row['ratio_paired_median']:.2f}, with set-up "
                        f"{row['ratio_with_setup']:.2f})",
                        flush=True,
                    )
    finally:
        os.environ.pop("TSMC_PIN_JIT", None)
    worst = max(r["ratio_paired_median"] for r in rows)
    print(f"\nworst paired ratio {worst:.2f} (goal <= {GOAL:g})")
    report = {"quick": args.quick, "machine": machine(), "goal": GOAL, "rows": rows}
    if args.json:
        write_json(args.json, report)
    if args.png:
        figure(rows, Path(args.png))
    return 0


if __name__ == "__main__":
    sys.exit(main())
