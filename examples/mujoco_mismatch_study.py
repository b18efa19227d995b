"""Joint friction, damping and rotor inertia the controller does not know, on a MuJoCo plant.

The paper's scenario (3-DOF arm, masses +10 %, noise 1e-4, 10 s) and the 7-DOF Panda-like arm
(its default reference, URDF efforts as torque limits, 10 s), each with viscous damping,
Coulomb friction and armature at the values of a Franka Panda's joints (sources in
``docs/mujoco_plant.md``), one at a time and all three: mean IAE and final error of the TSMC
(16), the discontinuous TSMC (14) and computed torque. Prints the table of the doc and writes
its figure.

Usage: ``python examples/mujoco_mismatch_study.py [--png FILE] [--json FILE]`` (about a
minute; needs ``pip install "tsmc_pin[mujoco]"``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

import tsmc_pin as tp
from tsmc_pin.controllers import controller_spec
from tsmc_pin.fileio import write_json
from tsmc_pin.simulation import MujocoPlant

PANDA_LIKE = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"

#: Coulomb friction per Panda joint in [N m]: half the swing φ1 of the sigmoid identified by
#: Gaz et al. (RA-L 2019), supplementary material, Table I (the level reached above ~0.5 rad/s).
PANDA_COULOMB = 0.5 * np.array([0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489])
#: Viscous damping in [N m s/rad]: MuJoCo Menagerie's panda.xml (``damping="1"``), an
#: assumption (Gaz et al.'s identified model has no viscous term).
PANDA_VISCOUS = np.ones(7)
#: Armature in [kg m²]: the reflected rotor inertias (rotor inertia × gear²) Franka gives for
#: the FR3's axes, as quoted by Drake's franka_description README.
PANDA_ARMATURE = np.array([0.605721456, 0.605721456, 0.462474144, 0.462474144, 0.205544064,
                           0.205544064, 0.205544064])  # fmt: skip

CONTROLLERS = ("tsmc", "tsmc-discontinuous", "ctc")
LABELS = {"tsmc": "TSMC (16)", "tsmc-discontinuous": "eq. (14)", "ctc": "computed torque"}
MISMATCHES = ("none", "damping", "Coulomb", "armature", "all three")
DURATION = 10.0


def mismatch(name: str, joints: slice) -> dict[str, Any]:
    """The MuJoCo options of a mismatch, for the Panda joints ``joints``."""
    values = {
        "damping": {"damping": PANDA_VISCOUS[joints]},
        "Coulomb": {"friction": PANDA_COULOMB[joints]},
        "armature": {"armature": PANDA_ARMATURE[joints]},
    }
    if name == "all three":
        return {key: v for part in values.values() for key, v in part.items()}
    return values.get(name, {})


def paper_runs(name: str) -> dict[str, tp.Result]:
    """The paper's scenario on a MuJoCo plant with the mismatch (Panda joints 1-3)."""
    runs = {}
    for controller in CONTROLLERS:
        scenario = tp.paper_scenario().replace(controller=controller, gains=None)
        plant = MujocoPlant(scenario.plant(), **mismatch(name, slice(0, 3)))
        runs[controller] = tp.simulate(
            plant,
            scenario.build_controller(),
            tp.PAPER_REFERENCE,
            scenario.duration,
            q0=scenario.q0,
            v0=scenario.v0,
            noise=scenario.noise,
            seed=scenario.seed,
        )
    return runs


def panda_runs(name: str, model: tp.PinocchioModel) -> dict[str, tp.Result]:
    """The Panda-like arm on a MuJoCo plant with the mismatch (nominal masses)."""
    reference = tp.default_reference(model)
    limits = tp.torque_limits_from_urdf(model)
    plant = MujocoPlant(model, **mismatch(name, slice(0, 7)))
    runs = {}
    for controller in CONTROLLERS:
        law = controller_spec(controller).build(model.copy(), arm=True)
        runs[controller] = tp.simulate(
            plant, law, reference, DURATION, noise=1e-4, seed=0, torque_limits=limits
        )
    return runs


def integrator_runs(model: tp.PinocchioModel) -> dict[str, dict[str, float]]:
    """The TSMC (16) with all three mismatches under each of MuJoCo's integrators."""
    out = {}
    for arm in ("paper", "panda"):
        for integrator in MujocoPlant.integrators:
            if arm == "paper":
                scenario = tp.paper_scenario()
                plant = MujocoPlant(scenario.plant(), **mismatch("all three", slice(0, 3)))
                result = tp.simulate(
                    plant, scenario.build_controller(), tp.PAPER_REFERENCE, scenario.duration,
                    q0=scenario.q0, v0=scenario.v0, noise=scenario.noise, seed=scenario.seed,
                    integrator=integrator,
                )  # fmt: skip
            else:
                plant = MujocoPlant(model, **mismatch("all three", slice(0, 7)))
                law = controller_spec("tsmc").build(model.copy(), arm=True)
                result = tp.simulate(
                    plant, law, tp.default_reference(model), DURATION, noise=1e-4, seed=0,
                    torque_limits=tp.torque_limits_from_urdf(model), integrator=integrator,
                )  # fmt: skip
            out[f"{arm} {integrator}"] = row(result)
    return out


def row(result: tp.Result) -> dict[str, Any]:
    clipped = result.metadata.get("clipped_fraction")
    return {
        "iae": result.iae().tolist(),
        "mean_iae": float(np.mean(result.iae())),
        "final_error": float(np.max(result.max_abs_error_final())),
        "clipped": None if clipped is None else float(np.max(clipped)),
        "wall_time": result.metadata["wall_time"],
    }


def figure(table: dict[str, Any], path: Path) -> None:
    """Mean IAE and final error per mismatch and controller, one row per arm."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 7), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2)
    width = 0.26
    x = np.arange(len(MISMATCHES))
    for r, arm in enumerate(table):
        for c, (key, label) in enumerate(
            (("mean_iae", "mean IAE [rad s]"), ("final_error", "max |e| over the last 1 s [rad]"))
        ):
            ax = axes[r, c]
            for k, controller in enumerate(CONTROLLERS):
                values = [table[arm][m][controller][key] for m in MISMATCHES]
                ax.bar(x + (k - 1) * width, values, width, label=LABELS[controller])
            ax.set_yscale("log")
            ax.set_xticks(x, MISMATCHES)
            ax.set_ylabel(label)
            ax.set_title(arm, fontsize=10)
            ax.grid(True, axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("MuJoCo plant with Panda joint friction, damping and rotor inertia")
    fig.savefig(path, dpi=100)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--png", default="mujoco_mismatch.png", help="figure to write (PNG)")
    parser.add_argument("--json", help="also write every number as JSON")
    args = parser.parse_args()

    started = time.perf_counter()
    panda = tp.PinocchioModel.from_urdf(PANDA_LIKE)
    arms = {
        "paper scenario (3-DOF, masses +10 %)": lambda m: paper_runs(m),
        "Panda-like 7-DOF (URDF efforts as limits)": lambda m: panda_runs(m, panda),
    }
    table: dict[str, Any] = {}
    for arm, runs_of in arms.items():
        table[arm] = {}
        for name in MISMATCHES:
            table[arm][name] = {c: row(r) for c, r in runs_of(name).items()}

    header = " | ".join(f"{LABELS[c]} IAE / final" for c in CONTROLLERS)
    for arm, rows in table.items():
        print(f"\n{arm}\n| mismatch | {header} |\n|---|---|---|---|")
        for name, cells in rows.items():
            text = " | ".join(
                f"{cells[c]['mean_iae']:.4g} / {cells[c]['final_error']:.2g}" for c in CONTROLLERS
            )
            print(f"| {name} | {text} |")
    integrators = integrator_runs(panda)
    print("\nTSMC (16), all three mismatches, by MuJoCo integrator: mean IAE / final error")
    for name, cells in integrators.items():
        print(f"  {name:20s} {cells['mean_iae']:.4g} / {cells['final_error']:.2g}")
    figure(table, Path(args.png))
    print(f"\nfigure written to {args.png} ({time.perf_counter() - started:.0f} s)")
    if args.json:
        values = {
            "coulomb": PANDA_COULOMB.tolist(),
            "viscous": PANDA_VISCOUS.tolist(),
            "armature": PANDA_ARMATURE.tolist(),
        }
        write_json(args.json, {"values": values, "table": table, "integrators": integrators})


if __name__ == "__main__":
    main()
