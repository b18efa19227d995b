"""A square traced by the tool of the Panda-like arm: Cartesian targets, IK by pink, the TSMC."""

import argparse
from pathlib import Path

import numpy as np

import tsmc_pin as tp
from tsmc_pin.controllers import controller_spec
from tsmc_pin.plots import plot_result

URDF = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
START = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]  # the tool at (0.484, 0, 0.413), pointing down
#: A 0.2 m square 10 cm lower, the tool pointing down, turned about the vertical at two corners.
SQUARE = [
    [0.55, 0.1, 0.3],
    [0.55, -0.1, 0.3],
    [0.35, -0.1, 0.3],
    [0.35, 0.1, 0.3],
    [0.55, 0.1, 0.3],
]
TURNS = [
    [np.pi, 0.0, 0.0],
    [np.pi, 0.0, 0.5],
    [np.pi, 0.0, 0.5],
    [np.pi, 0.0, 0.0],
    [np.pi, 0.0, 0.0],
]
HOLD = 0.5  # [s] tracked at rest after the last target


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
    table = {
        "kind": "task-space",
        "start": START,
        "positions": SQUARE,
        "orientations": TURNS,
        "linear_speed": 0.2,
    }
    reference = tp.build_reference(model, table)
    print(f"{reference}: frame {reference.frame!r}, segments of "
          f"{', '.join(f'{s.duration:.2f}' for s in reference.segments)} s")  # fmt: skip
    print(f"{'plant':8s} {'max|e| [rad]':>13s} {'RMS [rad]':>10s} {'tool max [mm]':>14s}"
          f" {'tool RMS [mm]':>14s} {'angle max [mrad]':>17s}"
          f" {'angle RMS [mrad]':>17s}")  # fmt: skip
    for perturbed in (False, True):
        result = track(model, reference, perturbed)
        tool = tp.task_space_error(result, model, reference=reference).summary()
        print(
            f"{'+-10 %' if perturbed else 'nominal':8s} {np.abs(result.e).max():13.3e} "
            f"{result.rms_error().max():10.3e} {1e3 * tool['position_max']:14.4f} "
            f"{1e3 * tool['position_rms']:14.4f} {1e3 * tool['orientation_max']:17.4f} "
            f"{1e3 * tool['orientation_rms']:17.4f}"
        )
        if args.out and not perturbed:
            plot_result(result, args.out, prefix="task_space_", title="task-space square")
            tp.export_result_html(result, model, args.out / "task_space.html")


if __name__ == "__main__":
    main()
