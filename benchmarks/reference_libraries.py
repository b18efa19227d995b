"""Why Ruckig and pink: the measurements behind tsmc_pin.references' choice of libraries.

    python benchmarks/reference_libraries.py          # TOPP-RA rows need: pip install toppra

On the Panda-like arm (7 joints):

1. Waypoints: 20 random joint waypoints inside half of each range, half the URDF speed, an
   acceleration limit of twice that per second, a jerk limit of ten times that. Ruckig (as
   ``tsmc_pin.Waypoints`` chains it, blending and stopping) against TOPP-RA on a cubic spline
   through the waypoints, with its two parametrizers: computation time, duration, the largest
   |v| and |a| against their limits, the largest jump of a within 1 ms, the waypoint miss.
2. Inverse kinematics: 200 random reachable poses (forward kinematics of random
   configurations) solved from the middle of the joint ranges, by the solver
   ``TaskSpaceReference`` uses (pink with daqp) and by damped least squares (CLIK on
   Pinocchio's frame Jacobian and log6, joints clamped to their limits, full and half step);
   then a 0.2 m straight line with a rotation, warm-started at 500 samples.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import tsmc_pin as tp
from tsmc_pin.references import JointLimits, Waypoints
from tsmc_pin.references import task_space as ts

URDF = tp.urdf_dir() / "examples" / "demo_arm_description" / "urdf" / "panda_like.urdf"


def trajectory_row(name, seconds, duration, sample, limits, points, times=None) -> None:
    t = np.arange(0.0, duration, 1e-3)
    _, v, a = sample(t)
    speed = np.max(np.abs(v) / limits.velocity)
    accel = np.max(np.abs(a) / limits.acceleration)
    jump = np.max(np.abs(np.diff(a, axis=0)))
    if times is not None:
        miss = np.abs(sample(times)[0] - points).max()
    else:  # nearest sample of a fine grid
        fine = sample(np.linspace(0.0, duration, 400001))[0]
        miss = max(np.min(np.linalg.norm(fine - p, axis=1)) for p in points)
    print(
        f"{name:26s} {1e3 * seconds:9.2f} {duration:8.2f} {speed:9.4f} {accel:9.4f} "
        f"{jump:12.3g} {miss:10.2g}"
    )


def waypoints(model) -> None:
    base = JointLimits.from_model(model, velocity_scale=1.0, acceleration_scale=1.0)
    velocity = 0.5 * base.velocity
    limits = JointLimits(base.lower, base.upper, velocity, 2 * velocity, 20 * velocity)
    rng = np.random.default_rng(0)
    middle, half = limits.centre(), (limits.upper - limits.lower) / 2
    points = middle + 0.5 * half * rng.uniform(-1, 1, (20, model.nv))
    print("1. 20 waypoints, 7 joints")
    print(f"{'':26s} {'time [ms]':>9s} {'T [s]':>8s} {'|v|/lim':>9s} {'|a|/lim':>9s} "
          f"{'a jump/ms':>12s} {'miss':>10s}")  # fmt: skip
    for stop in (False, True):
        start = time.perf_counter()
        path = Waypoints(points, limits, stop=stop)
        seconds = time.perf_counter() - start
        name = f"Ruckig, {'stop' if stop else 'blend'}"
        trajectory_row(name, seconds, path.duration, path.sample, limits, points, path.times)
    try:
        import toppra
        import toppra.algorithm
        import toppra.constraint
    except ImportError:
        print("TOPP-RA: not installed (pip install toppra)")
        return
    for parametrizer in ("ParametrizeConstAccel", "ParametrizeSpline"):
        start = time.perf_counter()
        spline = toppra.SplineInterpolator(np.linspace(0, 1, len(points)), points)
        constraints = [
            toppra.constraint.JointVelocityConstraint(np.c_[-velocity, velocity]),
            toppra.constraint.JointAccelerationConstraint(
                np.c_[-limits.acceleration, limits.acceleration]
            ),
        ]
        solver = toppra.algorithm.TOPPRA(constraints, spline, parametrizer=parametrizer)
        result = solver.compute_trajectory(0, 0)
        seconds = time.perf_counter() - start
        sample = lambda t, r=result: (r(t), r(t, 1), r(t, 2))  # noqa: E731
        name = f"TOPP-RA, {parametrizer[11:]}"
        trajectory_row(name, seconds, result.duration, sample, limits, points)


def clik(model, data, frame, target, q, step, iterations=ts.MAX_ITERATIONS):
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    for _ in range(iterations):
        pin.framesForwardKinematics(model, data, q)
        error = data.oMf[frame].actInv(target)
        e = pin.log6(error).vector
        if np.linalg.norm(e[:3]) < ts.POSITION_TOLERANCE and np.linalg.norm(e[3:]) < 1e-6:
            return q, True
        J = -pin.Jlog6(error.inverse()) @ pin.computeFrameJacobian(model, data, q, frame)
        dq = -J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), e)
        q = np.clip(pin.integrate(model, q, step * dq), lower, upper)
    return q, False


def inverse_kinematics(arm) -> None:
    model, data = arm.model, arm.model.createData()
    frame = model.getFrameId(arm.end_effector_frame())
    rng = np.random.default_rng(1)
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    middle = (lower + upper) / 2

    def pose(q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[frame].copy()

    targets = [pose(lower + (upper - lower) * rng.uniform(0.05, 0.95, 7)) for _ in range(200)]
    solver = ts._IK(arm, arm.end_effector_frame(), False, 0)
    print("\n2. IK of 200 random reachable poses from the middle of the ranges")
    print(f"{'':26s} {'converged':>9s} {'ms each':>8s} {'outside limits':>15s}")
    methods = {
        "pink + daqp": lambda T: solver.solve(middle, T.translation, T.rotation),
        "CLIK, full step": lambda T: clik(model, data, frame, T, middle.copy(), 1.0),
        "CLIK, half step": lambda T: clik(model, data, frame, T, middle.copy(), 0.5),
    }
    for name, solve in methods.items():
        start, converged, outside = time.perf_counter(), 0, 0
        for target in targets:
            answer = solve(target)
            q = answer[0]
            ok = (
                answer[1] <= ts.POSITION_TOLERANCE and answer[2] <= ts.ORIENTATION_TOLERANCE
                if len(answer) == 3
                else answer[1]
            )
            converged += bool(ok)
            outside += bool(np.any(q < lower - 1e-9) or np.any(q > upper + 1e-9))
        each = (time.perf_counter() - start) / len(targets)
        print(f"{name:26s} {converged:9d} {1e3 * each:8.2f} {outside:15d}")

    ready = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    start_pose = pose(ready)
    goal = pin.SE3(
        start_pose.rotation @ pin.exp3(np.array([0.0, 0.0, 0.5])),
        start_pose.translation + np.array([0.1, 0.1, -0.1]),
    )
    print("   a 0.17 m line with a 0.5 rad turn, 500 samples, each from the previous")
    for name in ("pink + daqp", "CLIK, full step"):
        q, start = ready.copy(), time.perf_counter()
        for k in range(1, 501):
            target = pin.SE3.Interpolate(start_pose, goal, k / 500)
            if name.startswith("pink"):
                q = solver.solve(q, target.translation, target.rotation)[0]
            else:
                q = clik(model, data, frame, target, q, 1.0)[0]
        print(f"{name:26s} {1e3 * (time.perf_counter() - start) / 500:8.2f} ms a sample")


def main() -> None:
    model = tp.PinocchioModel.from_urdf(URDF)
    waypoints(model)
    inverse_kinematics(model)


if __name__ == "__main__":
    main()
