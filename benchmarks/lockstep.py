"""Sweeps in lockstep against serial simulate() and MuJoCo's batch, side by side in one process.

Usage::

    python benchmarks/lockstep.py [--samples 256] [--duration 10] [--repeats 3]
        [--serial-runs 8] [--arms paper,panda] [--scan 8,32,128,256,512]
        [--monte-carlo] [--mc-samples 1000] [--workers 1,2,2:processes] [--mc-rounds 3]
        [--against DIR] [--json FILE]
        [--quick]

The job (per arm, per plant kind): ``--samples`` runs of ``--duration`` s at 1 kHz, RK4 with
the torque held, TSMC eq. (16) with the paper's gains on the nominal Pinocchio model,
measurement noise 1e-4 with a seed per sample; the plants either have per-link masses drawn
uniformly in 0.9 .. 1.1 (a Monte Carlo) or are the nominal plant (noise seeds, gain grids).
Three ways to run it, interleaved round by round (``--repeats``):

* ``serial``: :func:`tsmc_pin.simulate` once per sample (``--serial-runs`` of them timed,
  scaled to the job), as a sweep's runner does;
* ``lockstep``: :func:`tsmc_pin.simulation.lockstep.simulate_batch` of all the samples, on the
  compiled dynamics (``dynamics="compiled"``, :mod:`tsmc_pin.models.compiled_tree`; the default
  with numba);
* ``lockstep-pin``: the same on Pinocchio's ABA (``dynamics="pinocchio"``, bit for bit the
  serial runs);
* ``mujoco``: MuJoCo's batch (``mujoco.batch.Batch``, one thread) on the MuJoCo model of the
  same URDF (contacts, limits, damping and armature off; RK4 at the same step, the torque in
  ``qfrc_applied`` held over the step), per-sample masses through ``expand("body_mass")``;
  the law is the same controller's law on rows, on the measured state, with ``M`` and
  ``qfrc_bias`` from a second Batch of the nominal model: two Batch calls and the law per
  step. Its IAE is checked against the lockstep's (they integrate the same equations with
  two libraries: equal to about 1e-12).

Every figure is CPU time (``time.process_time``, what "per core" means, robust to the other
jobs of a shared machine), min and median over the rounds; ``x MuJoCo`` is MuJoCo's CPU time
over the method's, best over best and the median of the per-round ratios. The serial runs
timed are checked to be the ``lockstep-pin`` samples bit for bit, and the largest relative
difference of the compiled ``lockstep``'s IAE from theirs is reported.

``--monte-carlo``: the 1000-sample Monte Carlo of ``examples/paper_monte_carlo.toml`` as a user
runs it, ``tsmc-pin sweep --config ... --workers N [--parallel KIND]`` for each ``N[:KIND]`` of
``--workers`` (default: 1 worker, 2 workers as chosen -- threads with numba -- and 2 worker
processes), interleaved over ``--mc-rounds``: the wall time of the command (a shared machine's
speed drifts: only ratios within a round count), the sweep's own time, the CPU time of it and
its worker processes, the tables identical across cases, and the first rows checked against
``tsmc_pin.sweep.run_simulation`` (one run at a time): the largest relative difference of
their numbers (the sweep runs the compiled dynamics with numba).

``--against DIR``: one 10 s ``simulate()`` run of this tree against the checkout ``DIR`` (for
instance the branch before a change), in fresh processes alternated round by round.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import tsmc_pin as tp
from tsmc_pin.simulation import SimulationOptions
from tsmc_pin.simulation.inputs import sample_reference
from tsmc_pin.simulation.lockstep import BatchSample, simulate_batch

ROOT = Path(__file__).resolve().parents[1]
PANDA = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
ARMS = {"paper": tp.PAPER_URDF, "panda": PANDA}
GAINS = {"beta": 3.0, "gamma": 1.5, "k1": 35.0, "k2": 35.0, "rho": 0.9}
NOISE = 1e-4


class Job:
    """``size`` samples of one arm, the same for every method."""

    def __init__(self, arm: str, size: int, duration: float, shared: bool, seed: int = 0):
        self.arm, self.size, self.duration, self.shared = arm, size, duration, shared
        self.path = ARMS[arm]
        self.plant = tp.PinocchioModel.from_urdf(self.path)
        n = self.n = self.plant.nv
        rng = np.random.default_rng(seed)
        bodies = len(self.plant.body_names)
        self.scales = np.ones((size, bodies)) if shared else rng.uniform(0.9, 1.1, (size, bodies))
        self.seeds = [int(s) for s in rng.integers(0, 2**63 - 1, size)]
        if arm == "paper":
            self.reference: Any = tp.Sinusoid(0.2, 2.0, 2.0)
        else:
            from tsmc_pin.references import default_reference

            self.reference = default_reference(self.plant)
        self.options = SimulationOptions(duration=duration, dt=1e-3, noise=NOISE)
        self.controller = tp.TSMC(self.plant, **GAINS)
        self.samples = [
            BatchSample(mass_scale=None if shared else tuple(s), seed=seed)
            for s, seed in zip(self.scales, self.seeds)
        ]
        self.steps = self.options.steps
        assert n == self.controller.model.nv


def run_serial(job: Job, count: int) -> np.ndarray:
    """simulate() of the first ``count`` samples; their IAE rows."""
    rows = []
    for b in range(count):
        plant = job.plant if job.shared else job.plant.with_mass_scale(job.scales[b])
        controller = tp.TSMC(job.plant, **GAINS)
        result = tp.simulate(
            plant, controller, job.reference, job.duration, 1e-3, noise=NOISE, seed=job.seeds[b]
        )
        rows.append(result.iae())
    return np.array(rows)


def run_lockstep(job: Job, dynamics: str = "auto") -> np.ndarray:
    outcomes = simulate_batch(
        job.plant, job.controller, job.reference, job.options, job.samples, dynamics=dynamics
    )
    return np.array([o.iae for o in outcomes])


def run_lockstep_pinocchio(job: Job) -> np.ndarray:
    return run_lockstep(job, "pinocchio")


class MujocoLoop:
    """The job's closed loop on MuJoCo's batch (see the module docstring)."""

    def __init__(self, job: Job) -> None:
        import mujoco
        import mujoco.batch as mjb

        self.mujoco = mujoco
        model = mujoco_model(job.path)
        model.opt.timestep = job.options.dt
        self.model, self.size, self.n = model, job.size, model.nv
        assert model.nv == job.n
        self.plant = mjb.Batch(model, nsim=job.size, nthread=1)
        ids = [model.body(name).id for name in job.plant.body_names]
        if not job.shared:
            mass = self.plant.expand("body_mass")
            mass[:, ids] = model.body_mass[ids] * job.scales
            self.plant.set_const()  # body_subtreemass and the rest follow the masses
        self.nominal = mjb.Batch(model, nsim=job.size, nthread=1)
        self.qpos, self.qvel = self.plant.bind("qpos"), self.plant.bind("qvel")
        self.qfrc = self.plant.bind("qfrc_applied")
        self.nominal_qpos, self.nominal_qvel = self.nominal.bind("qpos"), self.nominal.bind("qvel")
        self.mass, self.bias = self.nominal.bind("M"), self.nominal.bind("qfrc_bias")
        n = self.n
        rows, cols = [], []  # MuJoCo's CSR lower triangle -> dense, both triangles
        for i in range(n):
            for k in range(model.M_rowadr[i], model.M_rowadr[i] + model.M_rownnz[i]):
                rows.append(i)
                cols.append(model.M_colind[k])
        self.lower = np.array(rows) * n + np.array(cols)
        self.upper = np.array(cols) * n + np.array(rows)

    def run(self, job: Job) -> np.ndarray:
        """The job's IAE rows (trapezoids on the true angles, as tsmc_pin.metrics.iae)."""
        size, n, steps = self.size, self.n, job.steps
        t = np.arange(steps + 1) * job.options.dt
        x_ref, v_ref, a_ref = sample_reference(job.reference, t, n)
        q_ref = job.plant.neutral() + x_ref
        law = job.controller._bind_rows([job.controller] * size, None)
        error = law.error.reshape(size, 2, n).transpose(1, 0, 2)
        self.qpos[:] = q_ref[0]
        self.qvel[:] = v_ref[0]
        stage = int(self.mujoco.mjtStage.mjSTAGE_VEL)
        widths = np.diff(t)
        iae = np.zeros((size, n))
        dense = np.zeros((size, n * n))
        dense3 = dense.reshape(size, n, n)
        tau = np.empty((size, n))
        measured = np.empty((2, size, n))
        noise = SeededNoise(job.seeds, steps, n)
        previous = np.abs(self.qpos - q_ref[0])
        for k in range(steps):
            rows = noise.row(k)
            np.add(self.qpos, rows[0], measured[0])
            np.add(self.qvel, rows[1], measured[1])
            self.nominal_qpos[...] = measured[0]
            self.nominal_qvel[...] = measured[1]
            self.nominal.forward(stage=stage)
            np.subtract(measured[0], q_ref[k], error[0])
            np.subtract(measured[1], v_ref[k], error[1])
            acc = law.acceleration(a_ref[k])
            dense[:, self.lower] = self.mass
            dense[:, self.upper] = self.mass
            np.matmul(dense3, acc[:, :, None], tau[:, :, None])
            tau += self.bias
            self.qfrc[...] = tau
            self.plant.step()
            now = np.abs(self.qpos - q_ref[k + 1])
            iae += 0.5 * (now + previous) * widths[k]
            previous = now
        return iae


class SeededNoise:
    """simulate()'s noise for every seed (q's rows, then v's), drawn 512 rows at a time: the
    v stream is the q stream advanced by ``(steps + 1) n`` outputs."""

    def __init__(self, seeds: list[int], steps: int, n: int) -> None:
        self.n, self.streams, self.first, self.rows = n, [], 0, np.empty((0, 2, len(seeds), n))
        for seed in seeds:
            q_stream = np.random.default_rng(seed)
            bits = np.random.PCG64()
            bits.state = q_stream.bit_generator.state
            bits.advance((steps + 1) * n)
            self.streams.append((q_stream, np.random.Generator(bits)))

    def row(self, k: int) -> np.ndarray:
        if k >= self.first + len(self.rows):
            self.first += len(self.rows)
            self.rows = np.empty((512, 2, len(self.streams), self.n))
            for b, (q_stream, v_stream) in enumerate(self.streams):
                self.rows[:, 0, b] = q_stream.uniform(-1.0, 1.0, (512, self.n)) * NOISE
                self.rows[:, 1, b] = v_stream.uniform(-1.0, 1.0, (512, self.n)) * NOISE
        return self.rows[k - self.first]


def mujoco_model(urdf: Path) -> Any:
    """MuJoCo's model of ``urdf``: RK4, contacts, limits and constraints off, no damping,
    armature or friction loss (Pinocchio's rigid-body dynamics)."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(urdf))
    spec.compiler.discardvisual = True
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    spec.option.disableflags |= (
        mujoco.mjtDisableBit.mjDSBL_CONTACT
        | mujoco.mjtDisableBit.mjDSBL_LIMIT
        | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    )
    for joint in spec.joints:
        joint.damping = np.zeros(3)
        joint.armature = 0.0
        joint.frictionloss = 0.0
        joint.limited = 0
    for geom in spec.geoms:
        geom.contype = 0
        geom.conaffinity = 0
    return spec.compile()


def run_mujoco(job: Job) -> np.ndarray:
    return MujocoLoop(job).run(job)


def timed(function: Any, *args: Any) -> tuple[Any, float, float]:
    cpu, wall = time.process_time(), time.perf_counter()
    value = function(*args)
    return value, time.process_time() - cpu, time.perf_counter() - wall


def measure_job(arm: str, size: int, duration: float, repeats: int, serial_runs: int,
                shared: bool, mujoco: bool) -> dict[str, Any]:  # fmt: skip
    job = Job(arm, size, duration, shared)
    warm = Job(arm, 2, 0.01, shared)  # numba's laws compiled (or loaded), imports done
    run_lockstep(warm)
    run_lockstep_pinocchio(warm)
    run_serial(warm, 1)
    methods = ["serial", "lockstep", "lockstep-pin"] + (["mujoco"] if mujoco else [])
    cpu: dict[str, list[float]] = {m: [] for m in methods}
    wall: dict[str, list[float]] = {m: [] for m in methods}
    iae: dict[str, np.ndarray] = {}
    for _ in range(repeats):
        for method in methods:
            if method == "serial":
                value, c, w = timed(run_serial, job, serial_runs)
                c, w = c * size / serial_runs, w * size / serial_runs
            elif method == "lockstep":
                value, c, w = timed(run_lockstep, job)
            elif method == "lockstep-pin":
                value, c, w = timed(run_lockstep_pinocchio, job)
            else:
                value, c, w = timed(run_mujoco, job)
            cpu[method].append(c)
            wall[method].append(w)
            iae[method] = value
    out: dict[str, Any] = {
        "arm": arm, "nv": job.n, "samples": size, "duration_s": duration, "shared_plant": shared,
        "serial_runs_timed": serial_runs, "methods": {},
    }  # fmt: skip
    out["serial_equals_lockstep"] = bool(
        np.array_equal(iae["serial"], iae["lockstep-pin"][:serial_runs])
    )
    # The "equal to 1e-12": absolute in rad s (IAE of order 1 or below), relative above.
    ref = iae["lockstep-pin"]
    out["compiled_iae_diff"] = float(
        np.max(np.abs(iae["lockstep"] - ref) / np.maximum(1.0, np.abs(ref)))
    )
    out["compiled_iae_rel_diff"] = float(np.max(np.abs(iae["lockstep"] - ref) / np.abs(ref)))
    for method in methods:
        steps = size * job.steps
        row = {
            "cpu_s": {"min": min(cpu[method]), "median": statistics.median(cpu[method])},
            "wall_s": {"min": min(wall[method]), "median": statistics.median(wall[method])},
            "runs_per_cpu_s": size / min(cpu[method]),
            "us_per_sample_step": 1e6 * min(cpu[method]) / steps,
            "us_per_sample_step_median": 1e6 * statistics.median(cpu[method]) / steps,
        }
        if mujoco:
            paired = [a / b for a, b in zip(cpu["mujoco"], cpu[method])]
            row["x_mujoco"] = min(cpu["mujoco"]) / min(cpu[method])
            row["x_mujoco_paired_median"] = statistics.median(paired)
        out["methods"][method] = row
    if mujoco:
        ref = iae["lockstep"]
        out["mujoco_iae_rel_diff"] = float(np.max(np.abs(iae["mujoco"] - ref) / np.abs(ref)))
    return out


def measure_scan(arm: str, sizes: list[int], duration: float, repeats: int) -> list[dict]:
    rows = []
    for size in sizes:
        entry: dict[str, Any] = {"samples": size}
        for shared in (False, True):
            job = Job(arm, size, duration, shared)
            costs = [timed(run_lockstep, job)[1] / size / job.steps * 1e6 for _ in range(repeats)]
            entry["shared" if shared else "masses"] = {
                "min": min(costs),
                "median": statistics.median(costs),
            }
        rows.append(entry)
        print(
            f"  scan {arm} {size:5d} samples: per-sample masses "
            f"{entry['masses']['min']:.2f} us, shared plant {entry['shared']['min']:.2f} us "
            "per sample-step (CPU)", file=sys.stderr, flush=True,
        )  # fmt: skip
    return rows


# The Monte Carlo of examples/paper_monte_carlo.toml through `tsmc-pin sweep --config`.


def measure_monte_carlo(config_path: Path, samples: int | None, workers: list[str],
                        check: int, folder: Path, rounds: int = 1) -> dict[str, Any]:  # fmt: skip
    """``tsmc-pin sweep --config config_path --workers N [--parallel KIND]`` for each
    ``N[:KIND]`` of ``workers``, as a user runs it, interleaved over ``rounds``: the wall time
    of the command and the CPU time of it and its workers (``RUSAGE_CHILDREN``: every process
    it waited for; threads are the command's own), the sweep's own time and backend
    (sweep.json), per case the minimum and median over the rounds and, for every case against
    the first, the median of the per-round ratios of the command's wall time; its tables
    identical across cases, and the first ``check`` + 1 rows equal to
    ``tsmc_pin.sweep.run_simulation``'s, one run at a time."""
    import resource
    import subprocess

    from tsmc_pin import sweep as sw

    out: dict[str, Any] = {"workers": {}, "rounds": rounds}
    tables: dict[str, tuple[str, str]] = {}
    times: dict[str, list[dict[str, float]]] = {case: [] for case in workers}
    for _ in range(rounds):
        for case in workers:
            count, _, kind = case.partition(":")
            target = folder / f"workers-{case.replace(':', '-')}"
            argv = [sys.executable, "-m", "tsmc_pin", "sweep", "--config", str(config_path),
                    "--workers", count, "--output", str(target), "--no-plots",
                    "--no-progress", "--parallel", kind or "auto"]  # fmt: skip
            if samples is not None:
                argv += ["--samples", str(samples)]
            if target.exists():  # the previous round's
                import shutil

                shutil.rmtree(target)
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            started = time.perf_counter()
            subprocess.run(argv, check=True, capture_output=True, text=True)
            elapsed = time.perf_counter() - started
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            report = json.loads((target / "sweep.json").read_text())
            tables[case] = ((target / "runs.csv").read_text(), (target / "nominal.csv").read_text())
            out["runs"] = report["runs"]
            times[case].append({"wall_s": elapsed, "cpu_s": cpu, "engine_s": report["elapsed"]})
            out["workers"][case] = {"backend": report["backend"]}
            print(f"  Monte Carlo, {report['runs']} runs, tsmc-pin sweep --workers {count} "
                  f"({report['backend']}): {elapsed:.1f} s wall, {cpu:.1f} s CPU",
                  file=sys.stderr, flush=True)  # fmt: skip
    for case, runs in times.items():
        entry = out["workers"][case]
        for key in ("wall_s", "cpu_s", "engine_s"):
            values = [r[key] for r in runs]
            entry[key], entry[f"{key}_median"] = min(values), statistics.median(values)
        entry["rounds"] = runs
        base = times[workers[0]]
        entry["speedup_vs_first"] = statistics.median(
            b["wall_s"] / r["wall_s"] for b, r in zip(base, runs)
        )
        entry["engine_speedup_vs_first"] = statistics.median(
            b["engine_s"] / r["engine_s"] for b, r in zip(base, runs)
        )
    first = tables[workers[0]]
    out["identical_across_workers"] = all(t == first for t in tables.values())
    folder_first = folder / f"workers-{workers[0].replace(':', '-')}"
    config = sw.SweepConfig.from_toml(config_path)
    if samples is not None:
        config = config.replace(samples=samples)
    rows = sw.read_csv(folder_first / "runs.csv")
    rows += sw.read_csv(folder_first / "nominal.csv")
    by_run = {row["run"]: row for row in rows}
    checked = config.tasks()[: check + 1]
    out["rows_checked"] = len(checked)
    # The largest relative difference of a row's numbers from run_simulation's, apart for
    # the noise-free nominal row (see tests/test_sweep_lockstep.py, NOMINAL_TOLERANCE).
    worst = {"rows": 0.0, "nominal": 0.0}
    same = 0
    for task in checked:
        want, got = sw.run_simulation(config, task).row, by_run[task.run]
        same += want == got
        kind = "nominal" if want["sample"] == -1 else "rows"
        for key, value in want.items():
            if isinstance(value, float) and np.isfinite(value) and value != got[key]:
                rel = abs(got[key] - value) / max(abs(value), 1e-300)
                worst[kind] = max(worst[kind], rel)
            elif not isinstance(value, float):
                assert got[key] == value, (key, got, want)
    out["rows_equal_to_run_simulation"] = same
    out["rows_max_rel_diff"] = worst["rows"]
    out["nominal_max_rel_diff"] = worst["nominal"]
    return out


# One run: simulate() of this tree against another checkout's (--against DIR).

_ONE_RUN = """
import json, sys, time
import tsmc_pin as tp
from tsmc_pin.models import PaperModel
arm, model_kind, repeats = sys.argv[1], sys.argv[2], int(sys.argv[3])
panda = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
path = tp.PAPER_URDF if arm == "paper" else panda
plant = tp.PinocchioModel.from_urdf(path)
model = PaperModel("corrected") if model_kind == "closed-form" else plant
if arm == "paper":
    reference = tp.Sinusoid(0.2, 2.0, 2.0)
else:
    from tsmc_pin.references import default_reference
    reference = default_reference(plant)
controller = tp.TSMC(model, beta=3.0, gamma=1.5, k1=35.0, k2=35.0, rho=0.9)
tp.simulate(plant, controller, reference, 0.2, noise=1e-4, seed=1)  # warm (numba)
cpu = []
for _ in range(repeats):
    start = time.process_time()
    tp.simulate(plant, controller, reference, 10.0, noise=1e-4, seed=1)
    cpu.append(time.process_time() - start)
print(json.dumps({"file": tp.__file__, "cpu_s": cpu}))
"""


def measure_one_run(against: Path, rounds: int, repeats: int = 3) -> dict[str, Any]:
    """CPU time of one 10 s ``simulate()`` run (1 kHz, noise, numba laws when installed),
    this tree against the checkout ``against``, in fresh processes alternated round by round;
    per case the minimum over every run and the median of the per-round ratios."""
    import subprocess

    trees = {"this": ROOT, "against": against.resolve()}
    out: dict[str, Any] = {"against": str(trees["against"])}
    for arm, kind in (("paper", "pinocchio"), ("paper", "closed-form"), ("panda", "pinocchio")):
        cpu: dict[str, list[list[float]]] = {name: [] for name in trees}
        for _ in range(rounds):
            for name, tree in trees.items():
                env = {**os.environ, "PYTHONPATH": str(tree)}
                done = subprocess.run(
                    [sys.executable, "-c", _ONE_RUN, arm, kind, str(repeats)],
                    check=True, capture_output=True, text=True, env=env, cwd=tree,
                )  # fmt: skip
                data = json.loads(done.stdout.strip().splitlines()[-1])
                assert Path(data["file"]).resolve().is_relative_to(tree), data["file"]
                cpu[name].append(data["cpu_s"])
        best = {name: min(min(r) for r in runs) for name, runs in cpu.items()}
        paired = statistics.median(min(a) / min(b) for a, b in zip(cpu["this"], cpu["against"]))
        case = {
            "us_per_step_this": best["this"] / 10000 * 1e6,
            "us_per_step_against": best["against"] / 10000 * 1e6,
            "this_over_against_best": best["this"] / best["against"],
            "this_over_against_paired_median": paired,
        }
        out[f"{arm}/{kind}"] = case
        print(f"  one run, {arm} arm, {kind} model: {case['us_per_step_this']:.2f} us/step "
              f"here, {case['us_per_step_against']:.2f} there ({paired:.3f} paired)",
              file=sys.stderr, flush=True)  # fmt: skip
    return out


def machine() -> dict[str, Any]:
    import pinocchio as pin

    info = {
        "python": platform.python_version(), "numpy": np.__version__,
        "pinocchio": pin.__version__, "cpus": os.cpu_count(), "load_start": os.getloadavg(),
    }  # fmt: skip
    for name in ("mujoco", "numba"):
        try:
            info[name] = __import__(name).__version__
        except ImportError:
            info[name] = None
    from tsmc_pin import _jit

    info["laws"] = "numba" if _jit.enabled() else "numpy"
    return info


def print_job(r: dict[str, Any]) -> None:
    kind = "shared plant" if r["shared_plant"] else "per-sample masses"
    print(
        f"\n{r['arm']} arm ({r['nv']} DOF), {r['samples']} samples x {r['duration_s']:g} s, {kind}"
    )
    print(f"  {'method':9s} {'CPU s min/med':>15s} {'us/sample-step':>15s} {'runs/CPU-s':>11s} "
          f"{'x MuJoCo best/paired':>21s}")  # fmt: skip
    for method, v in r["methods"].items():
        ratio = (
            f"{v['x_mujoco']:9.2f} {v['x_mujoco_paired_median']:9.2f}" if "x_mujoco" in v else ""
        )
        print(
            f"  {method:9s} {v['cpu_s']['min']:7.2f} {v['cpu_s']['median']:7.2f} "
            f"{v['us_per_sample_step']:7.2f} {v['us_per_sample_step_median']:7.2f} "
            f"{v['runs_per_cpu_s']:11.1f}   {ratio}"
        )
    print(f"  serial runs equal to lockstep-pin's bit for bit: {r['serial_equals_lockstep']}; "
          f"compiled lockstep's IAE against them: largest difference "
          f"{r['compiled_iae_diff']:.1e} rad s "
          f"({r['compiled_iae_rel_diff']:.1e} relative)")  # fmt: skip
    if "mujoco_iae_rel_diff" in r:
        print(f"  MuJoCo's IAE against the lockstep's: largest relative difference "
              f"{r['mujoco_iae_rel_diff']:.1e}")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=256)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--serial-runs", type=int, default=8)
    parser.add_argument("--arms", default="paper,panda")
    parser.add_argument("--scan", default="", help="batch sizes to scan, e.g. 8,32,128,512")
    parser.add_argument("--scan-duration", type=float, default=1.0)
    parser.add_argument("--monte-carlo", action="store_true")
    parser.add_argument("--mc-samples", type=int, default=None, help="default: the file's")
    parser.add_argument(
        "--workers",
        default="1,2,2:processes",
        help="Monte Carlo cases, N or N:KIND (--parallel KIND), the first the reference",
    )
    parser.add_argument("--mc-rounds", type=int, default=3, help="Monte Carlo rounds")
    parser.add_argument("--mc-check", type=int, default=12, help="rows checked against the sweep")
    parser.add_argument("--no-mujoco", action="store_true")
    parser.add_argument("--mc-output", type=Path, default=None, help="folder for the tables")
    parser.add_argument(
        "--against",
        type=Path,
        default=None,
        help="another checkout: one simulate() run here and there",
    )
    parser.add_argument("--against-rounds", type=int, default=5)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--quick", action="store_true", help="a few seconds: checks the script")
    args = parser.parse_args(argv)
    if args.quick:
        args.samples, args.duration, args.repeats, args.serial_runs = 6, 0.2, 1, 2
        args.scan = args.scan and "4,8"
        args.scan_duration = 0.1
        args.mc_samples, args.mc_check = (8, 3) if args.monte_carlo else (None, 0)
        args.mc_rounds = 1
    try:
        import mujoco  # noqa: F401
    except ImportError:
        args.no_mujoco = True
        print("mujoco is not installed: MuJoCo's batch is skipped", file=sys.stderr)
    report: dict[str, Any] = {"machine": machine(), "quick": args.quick, "jobs": []}
    for arm in [a for a in args.arms.split(",") if a]:  # --arms "": the Monte Carlo only
        for shared in (False, True):
            result = measure_job(arm, args.samples, args.duration, args.repeats,
                                 args.serial_runs, shared, not args.no_mujoco)  # fmt: skip
            print_job(result)
            report["jobs"].append(result)
        if args.scan:
            sizes = [int(s) for s in args.scan.split(",")]
            report.setdefault("scan", {})[arm] = measure_scan(
                arm, sizes, args.scan_duration, args.repeats
            )
    if args.monte_carlo:
        workers = [w.strip() for w in args.workers.split(",") if w.strip()]
        with tempfile.TemporaryDirectory() as scratch:
            folder = args.mc_output or Path(scratch)
            mc = measure_monte_carlo(
                ROOT / "examples" / "paper_monte_carlo.toml", args.mc_samples, workers,
                args.mc_check, folder, args.mc_rounds,
            )  # fmt: skip
        report["monte_carlo"] = mc
        print(f"\nMonte Carlo of examples/paper_monte_carlo.toml ({mc['runs']} runs, "
              f"{mc['rounds']} rounds; min / median; ratio: the first case's wall time over "
              f"this one's, median over the rounds):")  # fmt: skip
        for case, v in mc["workers"].items():
            count = case.partition(":")[0]
            print(f"  tsmc-pin sweep --workers {count} ({v['backend']}): "
                  f"{v['wall_s']:.1f} / {v['wall_s_median']:.1f} s wall, "
                  f"{v['cpu_s']:.1f} s CPU, the sweep {v['engine_s']:.1f} / "
                  f"{v['engine_s_median']:.1f} s; x{v['speedup_vs_first']:.2f} "
                  f"(the sweep x{v['engine_speedup_vs_first']:.2f})")  # fmt: skip
        print(f"  tables identical across worker counts: {mc['identical_across_workers']}; rows "
              f"against tsmc_pin.sweep.run_simulation: {mc['rows_equal_to_run_simulation']}/"
              f"{mc['rows_checked']} equal, largest relative difference "
              f"{mc['rows_max_rel_diff']:.1e} (noisy runs), "
              f"{mc['nominal_max_rel_diff']:.1e} (the nominal run)")  # fmt: skip
    if args.against is not None:
        report["one_run"] = measure_one_run(args.against, 1 if args.quick else args.against_rounds)
    report["machine"]["load_end"] = os.getloadavg()
    print(f"\nload average: start {report['machine']['load_start'][0]:.1f}, "
          f"end {report['machine']['load_end'][0]:.1f}")  # fmt: skip
    if args.json:
        from tsmc_pin.fileio import write_json

        write_json(args.json, report)
        print(f"written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
