"""Point-to-point moves on the Panda-like arm: quintic against trapezoidal, tracked by the TSMC."""

import argparse
from pathlib import Path

import numpy as np

import tsmc_pin as tp
from tsmc_pin.controllers import controller_spec
from tsmc_pin.plots import plot_result

URDF = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"
START = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]  # tool pointing down, elbow bent
TARGET = [0.8, 0.3, -0.5, -1.5, 0.6, 1.2, -0.4]
HOLD = 0.5  # [s] tracked at rest after the move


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
    moves = {}
    for profile in ("quintic", "trapezoidal"):  # the shortest moves within half the limits
        table = {"kind": "point-to-point", "start": START, "target": TARGET, "profile": profile}
        moves[profile] = tp.build_reference(model, table)
    same = {"start": START, "target": TARGET, "profile": "trapezoidal"}  # over the quintic's time
    moves["trapezoidal_slower"] = tp.build_reference(
        model, {"kind": "point-to-point", **same, "end_time": moves["quintic"].duration}
    )

    print(f"{'move':19s} {'plant':10s} {'T [s]':>6s} {'max|e| [rad]':>13s} {'RMS [rad]':>10s}"
          f" {'max|a_ref step|':>16s} {'max|tau step| [N m]':>20s}")  # fmt: skip
    for name, move in moves.items():
        for perturbed in (False, True):
            result = track(model, move, perturbed)
            a_step = np.abs(np.diff(result.a_ref, axis=0)).max()
            tau_step = np.abs(np.diff(result.tau, axis=0)).max()
            print(
                f"{name:19s} {'+-10 %' if perturbed else 'nominal':10s} {move.duration:6.3f} "
                f"{np.abs(result.e).max():13.3e} {result.rms_error().max():10.3e} "
                f"{a_step:16.3g} {tau_step:20.3g}"
            )
            if args.out and not perturbed:
                plot_result(result, args.out, prefix=f"p2p_{name}_", title=f"{name} move")
                tp.export_result_html(result, model, args.out / f"p2p_{name}.html")


if __name__ == "__main__":
    main()
