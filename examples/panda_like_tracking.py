"""A 7-DOF Panda-like arm end to end: inspect, lock the gripper, verify, track with the defaults."""

import numpy as np

import tsmc_pin as tp
from tsmc_pin.controllers import TSMC
from tsmc_pin.inspection import inspect_urdf
from tsmc_pin.references import arm as ref_arm
from tsmc_pin.references import checks as ref_checks
from tsmc_pin.scenario import defaults
from tsmc_pin.simulation import simulate

URDF = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like_hand.urdf"
GRIPPER = {"panda_finger_joint1": 0.02}  # panda_finger_joint2 mimics it and is locked with it


def main() -> None:
    # 1. What is in the file: the mimic finger must be locked before the arm can be simulated.
    report = inspect_urdf(URDF)
    print(
        f"{report.robot}: {report.counts}, nq = {report.nq}, nv = {report.nv}, "
        f"{len(report.meshes)} meshes, {len(report.mesh_problems)} missing"
    )
    print(f"  as is: {report.problem}\n  hint:  {report.hint}")

    # 2. Load it with the gripper locked and check the model (CRBA/RNEA identities, FK).
    model = tp.PinocchioModel.from_urdf(URDF, locked_joints=GRIPPER)
    checks = tp.verify(URDF, locked_joints=GRIPPER, samples=200)
    print(
        f"\nloaded: nq = {model.nq}, nv = {model.nv}, end effector {model.end_effector_frame()!r}; "
        f"verify: {'passed' if checks.passed else 'FAILED'} ({len(checks.checks)} checks)"
    )

    # 3. The defaults: a reference inside the joint limits that the motors can follow.
    reference = ref_arm.default_reference(model)
    duration = defaults.DEFAULT_DURATION
    ref_checks.check_reference_limits(model, reference, duration)
    limits = defaults.torque_limits_from_urdf(model)
    demand = ref_checks.check_reference_torques(model, reference, duration, torque_limits=limits)
    print(f"reference needs at most {100 * demand.ratio.max():.0f} % of a joint's effort")
    gains = defaults.default_gains(model)

    # 4. Track it: nominal plant, then +-10 % per-link masses with noise and the URDF efforts.
    runs = {
        "nominal": (model, 0.0),
        "masses +-10 %, noise 1e-4": (
            model.with_mass_scale(defaults.mass_scales(model, "10%")),
            1e-4,
        ),
    }
    print(f"\n{'run':28s} {'max |e| last s [rad]':>22s} {'max |tau| / effort':>20s}")
    for name, (plant, noise) in runs.items():
        result = simulate(
            plant,
            TSMC(model, **gains),
            reference,
            duration,
            noise=noise,
            seed=0,
            torque_limits=limits,
        )
        worst = float(result.max_abs_error_final().max())
        share = float(np.max(result.torque_max() / limits))
        print(f"{name:28s} {worst:22.2e} {share:20.2f}")


if __name__ == "__main__":
    main()
