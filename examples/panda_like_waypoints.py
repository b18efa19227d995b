"""Joint waypoints on the Panda-like arm: a jerk-limited Ruckig trajectory, blended or stopping."""

import argparse
from pathlib import Path

import numpy as np

import tsmc_pin as tp
from tsmc_pin.controllers import controller_spec
from tsmc_pin.plots import plot_result

URDF = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
#: A pick-and-place cycle: ready, above the pick, pick, above it, above the place, place, ready.
POINTS = [
    [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8],
    [0.5, 0.1, 0.1, -2.0, 0.0, 2.1, 1.2],
    [0.5, 0.4, 0.1, -1.9, 0.0, 2.3, 1.2],
    [0.5, 0.1, 0.1, -2.0, 0.0, 2.1, 1.2],
    [-0.6, 0.0, -0.1, -2.1, 0.1, 2.1, 0.2],
    [-0.6, 0.3, -0.1, -2.0, 0.1, 2.3, 0.2],
    [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8],
]
HOLD = 0.5  # [s] tracked at rest after the last waypoint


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
    args = parser.parse_args()
    model = tp.PinocchioModel.from_urdf(URDF)
    print(f"{'waypoints':9s} {'plant':8s} {'T [s]':>6s} {'max|e| [rad]':>13s} {'RMS [rad]':>10s}"
          f" {'miss [rad]':>11s}")  # fmt: skip
    for stop in (False, True):
        reference = tp.build_reference(model, {"kind": "waypoints", "points": POINTS, "stop": stop})
        miss = np.abs(reference.sample(reference.times)[0] - POINTS).max()
        name = "stop" if stop else "blend"
        for perturbed in (False, True):
            result = track(model, reference, perturbed)
            print(
                f"{name:9s} {'+-10 %' if perturbed else 'nominal':8s} {reference.duration:6.3f} "
                f"{np.abs(result.e).max():13.3e} {result.rms_error().max():10.3e} {miss:11.1e}"
            )
            if args.out and not perturbed:
                plot_result(
                    result, args.out, prefix=f"waypoints_{name}_", title=f"waypoints, {name}"
                )
                tp.export_result_html(result, model, args.out / f"waypoints_{name}.html")


if __name__ == "__main__":
    main()
