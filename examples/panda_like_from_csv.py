"""A recorded trajectory replayed on the Panda-like arm: a CSV of joint positions, then a result."""

import argparse
import tempfile
from pathlib import Path

import numpy as np

import tsmc_pin as tp
from tsmc_pin.controllers import controller_spec
from tsmc_pin.plots import plot_result

URDF = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
DATA = Path(__file__).resolve().parent / "data" / "panda_like_recorded.csv"
HOLD = 0.5  # [s] tracked at rest after the recording ends


def write_data(model, path: Path) -> None:
    """Make the example's CSV: a waypoint motion sampled at 100 Hz with encoder-like noise."""
    points = [
        [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8],
        [0.4, 0.0, 0.2, -1.9, 0.3, 2.0, 1.1],
        [-0.3, 0.2, -0.2, -2.0, -0.2, 2.2, 0.4],
        [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8],
    ]
    motion = tp.build_reference(model, {"kind": "waypoints", "points": points})
    t = np.arange(0.0, motion.duration + 1e-9, 0.01)
    q = motion.sample(t)[0] + np.random.default_rng(0).uniform(-5e-5, 5e-5, (len(t), model.nv))
    q[-1] = points[-1]  # ends at rest where it started
    lines = [
        "# Joint positions of the Panda-like arm at 100 Hz [s, rad], noise +-5e-5 rad.",
        "# Made by: python examples/panda_like_from_csv.py --write-data",
        ",".join(["t", *model.joint_names]),
        *(",".join([f"{ti:.2f}", *(f"{x:.6f}" for x in row)]) for ti, row in zip(t, q)),
    ]
    path.write_text("\n".join(lines) + "\n")


def track(model, reference, perturbed):
    """The TSMC with the arm defaults; nominal, or masses +-10 % with noise 1e-4."""
    plant = model.with_mass_scale(tp.mass_scales(model, "10%")) if perturbed else model
    return tp.simulate(
        plant,
        controller_spec("tsmc").build(model, arm=True),
        reference,
        round(reference.duration + HOLD, 3),
        noise=1e-4 if perturbed else 0.0,
        seed=0,
        torque_limits=tp.torque_limits_from_urdf(model),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, help="folder for the figures and HTML replays")
    parser.add_argument("--write-data", action="store_true", help=f"rewrite {DATA.name}")
    args = parser.parse_args()
    model = tp.PinocchioModel.from_urdf(URDF)
    if args.write_data:
        write_data(model, DATA)
    # Positions only: derivatives from a smoothing spline (smoothing by cross-validation).
    recorded = tp.build_reference(model, {"kind": "file", "path": str(DATA)})
    print(f"{recorded}")
    print(f"{'source':24s} {'plant':8s} {'max|e| [rad]':>13s} {'RMS [rad]':>10s}"
          f" {'max|a_ref| [rad/s2]':>20s}")  # fmt: skip
    runs = []
    for perturbed in (False, True):
        result = track(model, recorded, perturbed)
        runs.append(result)
        print(
            f"{DATA.name:24s} {'+-10 %' if perturbed else 'nominal':8s} "
            f"{np.abs(result.e).max():13.3e} {result.rms_error().max():10.3e} "
            f"{np.abs(result.a_ref).max():20.3g}"
        )
    # The perturbed run, saved, replayed in turn: what the arm did becomes the reference.
    with tempfile.TemporaryDirectory() as folder:
        saved = runs[1].save(Path(folder) / "run.npz")
        replay = tp.build_reference(model, {"kind": "file", "path": str(saved), "signal": "state"})
        result = track(model, replay, False)
    print(
        f"{'its result (state)':24s} {'nominal':8s} {np.abs(result.e).max():13.3e} "
        f"{result.rms_error().max():10.3e} {np.abs(result.a_ref).max():20.3g}"
    )
    if args.out:
        plot_result(runs[0], args.out, prefix="from_csv_", title="recorded CSV")
        tp.export_result_html(runs[0], model, args.out / "from_csv.html")


if __name__ == "__main__":
    main()
