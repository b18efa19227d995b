"""The paper's experiment on the planar arm, written as one HTML replay that opens from disk."""

import sys

import tsmc_pin as tp
from tsmc_pin import viz
from tsmc_pin.experiments.paper import paper_scenario


def main(path: str = "planar_3dof.html") -> None:
    # Section V of the paper: q_d = 0.2 + 2 sin 2t on every joint, masses +10 %, 10 s.
    result = paper_scenario().run()
    model = tp.PinocchioModel.from_urdf(tp.PAPER_URDF)
    # The arm solid, its reference as a translucent ghost, the tip paths as lines; 30 frames
    # per second of animation, looping, with the camera on the arm.
    export = viz.export_result_html(result, model, path)
    print(
        f"wrote {export.path} ({export.size / 1e6:.2f} MB, {export.frames} frames): "
        f"open it in a browser, no server needed"
    )
    print("(or watch it live: tsmc-pin view; from this run: tsmc-pin view --result FILE.npz)")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "planar_3dof.html")
