"""Benchmark the control law and the simulation step against the Pinocchio floor.

Usage::

    python benchmarks/run.py [--json FILE] [--quick]

The *floor* of one RK4 step with a Pinocchio controller model is the work no implementation can
avoid: four ABA calls (the plant, one per RK4 stage) plus CRBA and NLE (the controller's M and
C q̇ + G). It is timed in this process, on the same states, right next to the measurements it
is compared with, so the ratios do not depend on the machine's speed. Every figure is the
minimum (and median) over repeats of a loop; the ratios use the minima.

Measured, for the paper arm (controller on Pinocchio and on the closed form) and a 7-DOF arm:

* ``law``: one call of the controller's hot path (``Controller._torque``), and of the public
  ``Controller.torque`` (with input checks), against the cost of the Pinocchio calls it makes;
* ``step``: ``simulate()`` time per step (a 10 s run at 1 kHz, set-up included), against the
  floor (``step/floor``: best step over best floor; ``paired``: the median over repeats of
  each run against the floor timed right around it, robust to a changing load), and the
  real-time factor (simulated time / wall time);
* ``dof``: the same for generated serial chains of 2 to 30 joints;
* ``memory``: the size of a 10 s, 7-DOF :class:`tsmc_pin.Result`;
* ``sweep`` (unless ``--no-sweep``): sweep throughput with 1 and 2 worker processes.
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

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import pinocchio as pin  # noqa: E402
from chains import chain_model  # noqa: E402

import tsmc_pin as tp  # noqa: E402
from tsmc_pin.controllers import TSMC  # noqa: E402
from tsmc_pin.models.pinocchio_model import ABA_CONVENTION  # noqa: E402
from tsmc_pin.references import Sinusoid  # noqa: E402
from tsmc_pin.simulation import simulate  # noqa: E402

SEVEN_DOF = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
PAPER_REFERENCE = Sinusoid(0.2, 2.0, 2.0)


def timeit(function: Any, calls: int, repeats: int) -> tuple[float, float]:
    """(min, median) over ``repeats`` of the mean time of one of ``calls`` calls, in [s]."""
    samples = []
    for _ in range(repeats):
        started = time.perf_counter()
        function(calls)
        samples.append((time.perf_counter() - started) / calls)
    return min(samples), statistics.median(samples)


def states(model: Any, reference: Any, count: int = 64, seed: int = 0) -> list[tuple]:
    """Realistic states: the reference at random times, plus small errors."""
    rng = np.random.default_rng(seed)
    out = []
    for t in rng.uniform(0, 10, count):
        x, v, a = (np.broadcast_to(np.asarray(y, float), (model.nv,)).copy() for y in reference(t))
        q = model.configuration(x + rng.uniform(-0.01, 0.01, model.nv))
        out.append((q, v + rng.uniform(-0.01, 0.01, model.nv), model.configuration(x), v, a))
    return out


def floor_loop(model: tp.PinocchioModel, samples: list[tuple]) -> Any:
    """``loop(n)``: n times the floor of one RK4 step (4 ABA + CRBA + NLE), ABA in the
    convention the simulator's plant uses."""
    pm, data = model.model, model.data
    aba, crba, nle = pin.aba, pin.crba, pin.nonLinearEffects
    convention = ABA_CONVENTION
    taus = [np.asarray(nle(pm, data, q, v)) for q, v, *_ in samples]
    pairs = [(q, v, tau) for (q, v, *_), tau in zip(samples, taus)]
    count = len(pairs)

    def loop(n: int) -> None:
        for i in range(n):
            q, v, tau = pairs[i % count]
            crba(pm, data, q)
            nle(pm, data, q, v)
            aba(pm, data, q, v, tau, convention)
            aba(pm, data, q, v, tau, convention)
            aba(pm, data, q, v, tau, convention)
            aba(pm, data, q, v, tau, convention)

    return loop


def calls_loop(model: tp.PinocchioModel, samples: list[tuple], which: str) -> Any:
    """``loop(n)``: the Pinocchio calls a controller makes: ``"crba+nle"`` or ``"rnea"``."""
    pm, data = model.model, model.data
    crba, nle, rnea = pin.crba, pin.nonLinearEffects, pin.rnea
    count = len(samples)

    def loop(n: int) -> None:
        for i in range(n):
            q, v, _, _, a = samples[i % count]
            if which == "rnea":
                rnea(pm, data, q, v, a)
            else:
                crba(pm, data, q)
                nle(pm, data, q, v)

    return loop


def law_loop(controller: Any, samples: list[tuple], public: bool = False) -> Any:
    """``loop(n)``: n calls of the controller's hot path (or of the checked ``torque``)."""
    law = controller.torque if public else controller._torque
    count = len(samples)

    def loop(n: int) -> None:
        for i in range(n):
            law(*samples[i % count])

    return loop


def kernel_loop(controller: Any, samples: list[tuple], jit: bool) -> Any:
    """``loop(n)``: n evaluations of the kernel as the simulator's lean loop makes them
    (``Controller.kernel``): the error into the law's buffer, the law, the inverse dynamics."""
    kernel = controller.kernel(jit)
    law, inverse = kernel.law, kernel.inverse
    error, acceleration = law.error, law.acceleration
    model, data = kernel.inverse_model, kernel.inverse_data
    prepared = []
    for q, v, q_ref, v_ref, a in samples:
        x = np.concatenate([q, v])
        prepared.append((x, x[: len(q)], x[len(q) :], np.concatenate([q_ref, v_ref]), a))
    count = len(prepared)
    subtract = np.subtract

    def loop(calls: int) -> None:
        for i in range(calls):
            x, q, v, x_ref, a = prepared[i % count]
            subtract(x, x_ref, error)
            inverse(model, data, q, v, acceleration(a))

    return loop


def inverse_loop(model: Any, samples: list[tuple], jit: bool) -> Any:
    """``loop(n)``: n calls of the model's inverse dynamics as the kernels call it."""
    inverse = model._dynamics_kernels(jit)[1]
    count = len(samples)

    def loop(calls: int) -> None:
        for i in range(calls):
            q, v, _, _, a = samples[i % count]
            inverse(q, v, a)

    return loop


def step_time(
    plant: Any,
    controller: Any,
    reference: Any,
    duration: float,
    repeats: int,
    floor: Any,
    calls: int,
) -> tuple[float, float, float, Any]:
    """Wall time per step of ``simulate`` (set-up included) and its ratio to the floor.

    Each repeat times the floor loop right before and right after the run and divides the
    run's step time by the smaller of the two, so a change of the machine's load between
    repeats cancels out. Returns (min step, median step, median ratio, the last result).
    """
    result = None
    samples, ratios = [], []
    steps = round(duration / 1e-3)
    for _ in range(repeats):
        before = timeit(floor, calls, 1)[0]
        started = time.perf_counter()
        result = simulate(plant, controller, reference, duration, 1e-3, noise=1e-4, seed=1)
        step = (time.perf_counter() - started) / steps
        after = timeit(floor, calls, 1)[0]
        samples.append(step)
        ratios.append(step / min(before, after))
    return min(samples), statistics.median(samples), statistics.median(ratios), result


def reference_for(model: Any) -> Any:
    """The paper's reference on the paper arm; a gentle sinusoid within the limits elsewhere."""
    if model.nv == 3 and model.joint_names == ("joint1", "joint2", "joint3"):
        return PAPER_REFERENCE
    lower, upper = model.position_limits
    centre = np.where(np.isfinite(lower) & np.isfinite(upper), (lower + upper) / 2, 0.0)
    span = np.where(np.isfinite(lower) & np.isfinite(upper), (upper - lower) / 2, np.pi)
    return Sinusoid(centre, np.minimum(0.5, 0.4 * span), 1.5)


def measure_arm(
    label: str,
    plant: tp.PinocchioModel,
    controller_model: Any,
    duration: float,
    repeats: int,
    calls: int,
    perturb: bool = True,
    jit: bool | None = None,
) -> dict[str, Any]:
    """Floor, control law and simulate step of one arm, measured back to back.

    The plant's link masses are scaled by 0.9 .. 1.1 unless ``perturb`` is False. ``jit``:
    compiled (numba) or numpy kernels; None: compiled when numba is installed.
    """
    from tsmc_pin import _jit

    jit = _jit.enabled(True) if jit is None else jit and _jit.enabled(True)
    os.environ["TSMC_PIN_JIT"] = "1" if jit else "0"
    reference = reference_for(plant)
    samples = states(plant, reference)
    controller = TSMC(controller_model)
    floor = timeit(floor_loop(plant, samples), calls, repeats)
    crba_nle = timeit(calls_loop(plant, samples, "crba+nle"), calls, repeats)
    rnea = timeit(calls_loop(plant, samples, "rnea"), calls, repeats)
    law = timeit(law_loop(controller, samples), calls, repeats)
    law_public = timeit(law_loop(controller, samples, public=True), calls, repeats)
    kernel = timeit(kernel_loop(controller, samples, jit), calls, repeats)
    own = timeit(inverse_loop(controller_model, samples, jit), calls, repeats)
    scale = np.linspace(0.9, 1.1, len(plant.body_names)) if perturb else 1.0
    perturbed = plant.with_mass_scale(scale)
    step_min, step_median, paired, result = step_time(
        perturbed, controller, reference, duration, repeats, floor_loop(plant, samples), calls
    )
    floor_again = timeit(floor_loop(plant, samples), calls, repeats)  # drift check
    floor_min = min(floor[0], floor_again[0])
    closed_form = not isinstance(controller_model, tp.PinocchioModel)
    return {
        "arm": label,
        "nv": plant.nv,
        "controller_model": "closed-form" if closed_form else "pinocchio",
        "kernels": "numba" if jit else "numpy",
        "floor_us": 1e6 * floor_min,
        "floor_median_us": 1e6 * floor[1],
        "crba_nle_us": 1e6 * crba_nle[0],
        "rnea_us": 1e6 * rnea[0],
        "law_us": 1e6 * law[0],
        "law_median_us": 1e6 * law[1],
        "law_checked_us": 1e6 * law_public[0],
        "law_over_crba_nle": law[0] / crba_nle[0],
        "kernel_us": 1e6 * kernel[0],
        "kernel_median_us": 1e6 * kernel[1],
        "own_calls_us": 1e6 * own[0],
        "kernel_over_own_calls": kernel[0] / own[0],
        "kernel_over_crba_nle": kernel[0] / crba_nle[0],
        "step_us": 1e6 * step_min,
        "step_median_us": 1e6 * step_median,
        "step_over_floor": step_min / floor_min,
        "step_over_floor_paired": paired,
        "duration_s": duration,
        "real_time_factor": 1e-3 / step_min,
        "result_bytes": result_nbytes(result),
    }


def result_nbytes(result: Any) -> int:
    """Bytes held by the arrays of a :class:`tsmc_pin.Result`."""
    return int(
        sum(
            getattr(result, name).nbytes
            for name in ("t", "q", "v", "x", "e", "q_ref", "x_ref", "v_ref", "a_ref", "tau", "s")
            if getattr(result, name) is not None
        )
    )


def measure_dof(sizes: list[int], duration: float, repeats: int, calls: int) -> list[dict]:
    rows = []
    for n in sizes:
        model = chain_model(n)
        # The nominal plant: the paper's gains are not meant for 30 light links at 1 kHz.
        row = measure_arm(f"chain-{n}", model, model, duration, repeats, calls, perturb=False)
        rows.append(row)
        print(
            f"  chain {n:2d}: floor {row['floor_us']:7.2f} us, step {row['step_us']:7.2f} us "
            f"({row['step_over_floor']:.2f}x), law {row['law_us']:6.2f} us",
            file=sys.stderr,
        )
    return rows


def measure_sweep(samples: int, duration: float) -> dict[str, Any]:
    """Sweep throughput (simulations per second) with 1 worker, 2 workers as ``run_sweep``
    chooses them (threads for lockstep batches on the compiled kernels, else processes) and
    2 worker processes.

    Start-up is included (it is part of what a user waits for), so the speed-up of small
    sweeps on processes is below the core count.
    """
    from tsmc_pin.sweep import SweepConfig, run_sweep

    config = SweepConfig(
        name="throughput", samples=samples, seed=1, duration=duration, nominal=False
    )
    out: dict[str, Any] = {"samples": samples, "duration_s": duration}
    rows = None
    for key, workers, parallel in (
        ("1", 1, "auto"),
        ("2", 2, "auto"),
        ("2_processes", 2, "processes"),
    ):
        result = run_sweep(config, workers=workers, parallel=parallel)
        out[f"workers_{key}_per_s"] = result.throughput
        out[f"workers_{key}_elapsed_s"] = result.elapsed
        out[f"workers_{key}_backend"] = result.backend
        if rows is None:
            rows = result.rows
        out["identical"] = out.get("identical", True) and result.rows == rows
    out["speedup"] = out["workers_2_per_s"] / out["workers_1_per_s"]
    out["speedup_processes"] = out["workers_2_processes_per_s"] / out["workers_1_per_s"]
    out["cores"] = os.cpu_count()
    return out


def measure_memory(model: tp.PinocchioModel) -> dict[str, Any]:
    """Bytes of the arrays of a 10 s, 1 kHz Result on ``model``, and the peak traced memory."""
    import tracemalloc

    controller = TSMC(model.copy())
    reference = reference_for(model)
    tracemalloc.start()
    result = simulate(model, controller, reference, 10.0, 1e-3, noise=1e-4, seed=1)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "result_10s_7dof_bytes": result_nbytes(result),
        "simulate_peak_bytes": peak,
        "samples": len(result.t),
        "note": "arrays of a Result of a 10 s run at 1 kHz on the 7-DOF arm; peak memory "
        "allocated during simulate() (tracemalloc)",
    }


def machine() -> dict[str, Any]:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as stream:
            for line in stream:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
        "tsmc_pin": tp.__version__,
    }


def table(rows: list[dict]) -> str:
    headers = (
        "arm",
        "nv",
        "ctrl model",
        "kernels",
        "floor us",
        "law us",
        "law/own",
        "law/(CRBA+NLE)",
        "torque() us",
        "step us",
        "step/floor",
        "paired",
        "RT factor",
    )
    lines = [
        (
            r["arm"],
            r["nv"],
            r["controller_model"],
            r["kernels"],
            f"{r['floor_us']:.2f}",
            f"{r['kernel_us']:.2f}",
            f"{r['kernel_over_own_calls']:.2f}",
            f"{r['kernel_over_crba_nle']:.2f}",
            f"{r['law_checked_us']:.2f}",
            f"{r['step_us']:.2f}",
            f"{r['step_over_floor']:.2f}",
            f"{r['step_over_floor_paired']:.2f}",
            f"{r['real_time_factor']:.0f}",
        )
        for r in rows
    ]
    widths = [max(len(str(x)) for x in col) for col in zip(headers, *lines)]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    out = [fmt.format(*headers), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*map(str, line)) for line in lines]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="write JSON")
    parser.add_argument("--quick", action="store_true", help="a few seconds, fewer sizes")
    parser.add_argument("--no-sweep", action="store_true", help="skip the sweep throughput")
    args = parser.parse_args(argv)

    if args.quick:
        duration, repeats, calls, sizes = 0.1, 2, 200, [2, 7]
        sweep_samples, sweep_duration = 2, 0.1
    else:
        duration, repeats, calls, sizes = 10.0, 5, 5000, [2, 3, 5, 7, 10, 15, 20, 30]
        sweep_samples, sweep_duration = 100, 10.0

    paper = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    seven = tp.PinocchioModel.from_urdf(SEVEN_DOF) if SEVEN_DOF.exists() else chain_model(7)
    print("measuring the paper arm and the 7-DOF arm...", file=sys.stderr)
    from tsmc_pin import _jit

    modes = [True, False] if _jit.enabled(True) else [False]
    arms = [
        row
        for jit in modes
        for row in (
            measure_arm("paper 3-DOF", paper, paper, duration, repeats, calls, jit=jit),
            measure_arm(
                "paper 3-DOF",
                paper,
                tp.PaperModel("corrected"),
                duration,
                repeats,
                calls,
                jit=jit,
            ),
            measure_arm(f"{SEVEN_DOF.stem} 7-DOF", seven, seven, duration, repeats, calls, jit=jit),
        )
    ]
    os.environ.pop("TSMC_PIN_JIT", None)
    print("measuring generated chains...", file=sys.stderr)
    dof = measure_dof(sizes, min(duration, 1.0), repeats, calls)
    os.environ.pop("TSMC_PIN_JIT", None)
    report: dict[str, Any] = {
        "machine": machine(),
        "quick": args.quick,
        "arms": arms,
        "dof": dof,
        "memory": measure_memory(seven),
        "jit_available": _jit.enabled(True),
    }
    if not args.no_sweep:
        print("measuring sweep throughput with 1 and 2 workers...", file=sys.stderr)
        report["sweep"] = measure_sweep(sweep_samples, sweep_duration)

    print(
        f"\nmachine: {report['machine']['cpu']}, {report['machine']['cores']} cores, "
        f"Python {report['machine']['python']}, Pinocchio {report['machine']['pinocchio']}"
    )
    print(f"simulate: {duration:g} s at 1 kHz, RK4, TSMC (paper gains), noise 1e-4\n")
    print(table(arms))
    print("\nstep cost against DOF (generated chains, Pinocchio controller model):\n")
    print(table(dof))
    mem = report["memory"]["result_10s_7dof_bytes"]
    peak = report["memory"]["simulate_peak_bytes"]
    print(
        f"\nmemory of a 10 s, 7-DOF Result: {mem / 1e6:.2f} MB (peak during simulate: "
        f"{peak / 1e6:.2f} MB)"
    )
    if "sweep" in report:
        s = report["sweep"]
        print(
            f"sweep throughput ({s['samples']} runs of {s['duration_s']:g} s): "
            f"1 worker {s['workers_1_per_s']:.2f}/s, 2 workers ({s['workers_2_backend']}) "
            f"{s['workers_2_per_s']:.2f}/s, speed-up {s['speedup']:.2f}x; 2 worker processes "
            f"{s['workers_2_processes_per_s']:.2f}/s ({s['speedup_processes']:.2f}x); "
            f"identical rows: {s['identical']}"
        )
    if args.json:
        from tsmc_pin.fileio import write_json

        write_json(args.json, report)
        print(f"\nwritten to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
