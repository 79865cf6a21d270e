"""The controller in your own loop: MuJoCo's ``mj_step`` at 1 kHz, no toolkit simulator.

The 3DoF benchmark arm (its MJCF file, read by MuJoCo itself) tracks the benchmark half
circle; every millisecond the loop reads MuJoCo's state, asks the controller for the
torque and holds it over one ``mj_step`` (MuJoCo's own integrator and step), as a robot's
driver would.

    python examples/own_loop_mujoco.py [--duration 10] [--background] [--no-viz]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from predictive_control import OwnLoopController, Start
from predictive_control.experiments.benchmark_arms import load_benchmark

ROBOT = Path(__file__).resolve().parent.parent / "robots" / "planar_3dof_mjcf.xml"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--background", action="store_true", help="plan in a thread")
    parser.add_argument("--no-viz", action="store_true", help="no MuJoCo viewer (headless)")
    parser.add_argument(
        "--integrator",
        choices=("RK4", "Euler", "implicitfast"),
        default="RK4",
        help="MuJoCo's integrator of mj_step (default RK4)",
    )
    args = parser.parse_args(argv)
    import mujoco

    # 1. MuJoCo's model of the arm, stepped at 1 kHz.
    model = mujoco.MjModel.from_xml_path(str(ROBOT))
    model.opt.timestep = 1e-3
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{args.integrator.upper()}")
    data = mujoco.MjData(model)

    # 2. The controller: the same file, the benchmark's path and start.
    bench = load_benchmark("3dof")
    path, q0 = bench.task.trajectory, bench.q0
    controller = OwnLoopController(
        str(ROBOT), path, start=Start(q0=tuple(q0)), background=args.background
    )
    data.qpos[:] = q0
    mujoco.mj_forward(model, data)
    tip = model.site("tcp").id

    # 3. The loop: read the state, ask for the torque, hold it over one mj_step.
    steps = int(round(args.duration / model.opt.timestep))
    errors = np.empty(steps + 1)
    viewer = None
    if not args.no_viz:
        import mujoco.viewer

        viewer = mujoco.viewer.launch_passive(model, data)
    with controller:
        controller.reset(0.0, data.qpos.copy(), data.qvel.copy())
        for k in range(steps + 1):
            t = k * model.opt.timestep
            errors[k] = np.linalg.norm(path.position(t) - data.site_xpos[tip][:2])
            if k == steps:
                break
            data.ctrl[:] = controller.step(t, data.qpos.copy(), data.qvel.copy())
            mujoco.mj_step(model, data)
            if viewer is not None and k % 20 == 0:
                viewer.sync()
    if viewer is not None:
        viewer.close()
    rms = float(np.sqrt(np.mean(errors**2)))
    print(f"RMS |E_r| {1e3 * rms:.3f} mm, max {1e3 * errors.max():.3f} mm over {args.duration} s")
    print(controller.timing.describe())
    return {"rms_error_m": rms, "max_error_m": float(errors.max()), "timing": controller.timing}


if __name__ == "__main__":
    main()
