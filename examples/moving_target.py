"""Follow a target that moves while the controller runs (a part on a conveyor).

The 3DoF benchmark arm starts at rest below a target that moves at constant velocity; a
"camera" reports the target's position every millisecond, and the controller predicts it
over its horizon at constant velocity (``MovingTarget(prediction="constant_velocity")``,
the velocity estimated from the reports). The loop is the caller's: an RK4 step of the
arm's model with the torque held over the tick.

    python examples/moving_target.py [--duration 4] [--prediction hold] [--no-viz]
"""

from __future__ import annotations

import argparse

import numpy as np

from predictive_control import MovingTarget, OwnLoopController, Start
from predictive_control.experiments.benchmark_arms import load_benchmark

VELOCITY_M_S = (-0.1, 0.05)
"""The target's velocity [m/s] (in the arm's xy plane)."""


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="simulated time [s]")
    parser.add_argument("--prediction", choices=("constant_velocity", "hold"),
                        default="constant_velocity", help="the target's prediction")  # fmt: skip
    parser.add_argument("--no-viz", action="store_true", help="no plot (headless)")
    args = parser.parse_args(argv)

    # 1. The arm, its start, and the target's first report.
    bench = load_benchmark("3dof")
    p0 = bench.task.trajectory.position(0.0)
    velocity = np.array(VELOCITY_M_S)
    target = MovingTarget(p0, prediction=args.prediction, plane="xy")
    controller = OwnLoopController(bench.robot, target, start=Start(q0=tuple(bench.q0)))

    # 2. The loop: the camera's report, the controller's torque, one step of the arm.
    model = bench.dynamics.create_data()
    q, v, h = bench.q0.copy(), bench.v0.copy(), 1e-3
    steps = int(round(args.duration / h))
    errors = np.empty(steps + 1)
    controller.reset(0.0, q, v)
    for k in range(steps + 1):
        t = k * h
        seen = p0 + velocity * t  # where the camera sees the target now
        target.set(t, seen)
        errors[k] = np.linalg.norm(seen - model.tcp_position(q)[:2])
        if k == steps:
            break
        tau = controller.step(t, q, v)
        q, v = _rk4(model, q, v, tau, h)
    rms = float(np.sqrt(np.mean(errors**2)))
    print(f"{args.prediction}: RMS |E_r| {1e3 * rms:.3f} mm, final {1e3 * errors[-1]:.3f} mm")
    if not args.no_viz:
        import matplotlib.pyplot as plt

        plt.plot(np.arange(steps + 1) * h, 1e3 * errors)
        plt.xlabel("t [s]")
        plt.ylabel("|E_r| [mm]")
        plt.show()
    return {"rms_error_m": rms, "final_error_m": float(errors[-1])}


def _rk4(model, q, v, tau, h):
    """One RK4 step of the arm's model with the torque held."""
    f = model.forward_dynamics
    a1 = f(q, v, tau)
    v2 = v + 0.5 * h * a1
    a2 = f(q + 0.5 * h * v, v2, tau)
    v3 = v + 0.5 * h * a2
    a3 = f(q + 0.5 * h * v2, v3, tau)
    v4 = v + h * a3
    a4 = f(q + h * v3, v4, tau)
    return q + h / 6 * (v + 2 * v2 + 2 * v3 + v4), v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)


if __name__ == "__main__":
    main()
