"""A UR-like arm (continuous wrist joints, STL meshes) tracking the default reference, live."""

import time

import tsmc_pin as tp
from tsmc_pin import viz
from tsmc_pin.controllers import TSMC
from tsmc_pin.references import arm as ref_arm
from tsmc_pin.scenario import defaults
from tsmc_pin.simulation import simulate

URDF = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "ur_like.urdf"


def main() -> None:
    model = tp.PinocchioModel.from_urdf(URDF)
    controller = TSMC(model, **defaults.default_gains(model))
    result = simulate(model, controller, ref_arm.default_reference(model), 5.0)
    trajectory = viz.Trajectory.from_result(result, model)

    # A Meshcat server on 127.0.0.1 only; it stops when the block ends (or this process dies).
    with viz.LiveViewer(model) as live:
        print(f"open {live.url} in a browser (Ctrl-C to stop)")
        live.show(trajectory, speed=0.5)  # the recorded replay, at half speed, looping
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
