"""The controller in one's own loop, measured: step times, background planning, a moving
target (``docs/own_loop.md``; figures in ``docs/own_loop.json``).

* **Synchronous and background loops** on the 3DoF benchmark and the Panda suite case: a
  1 kHz loop paced by the wall clock (each tick waits for its time, as a robot's driver
  does), the plant an RK4 step of the model with the torque held over the tick. Per loop:
  the step times (mean between re-plans, max of every call), the plan times, the missed
  deadlines, and the RMS error of the background loop against the synchronous one.
* **MuJoCo's own mj_step** (``examples/own_loop_mujoco.py``) against ``track --plant
  mujoco`` on the 3DoF benchmark, with MuJoCo's RK4 and its default Euler.
* **A moving target**: the 3DoF arm follows a target moving at constant velocity, streamed
  every tick (position only; :class:`~predictive_control.MovingTarget` estimates the
  velocity), predicted at constant velocity or held, against the same motion given in
  advance.

    python benchmarks/own_loop.py --json docs/own_loop.json [--duration 4]
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from pathlib import Path

import numpy as np

from predictive_control import MovingTarget, OwnLoopController, RunOptions, Start
from predictive_control.experiments import suites
from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.tracking import track
from predictive_control.sim.result import write_json

ROOT = Path(__file__).resolve().parent.parent
STEP_FLOOR_S = 1e-4
"""The issue's floor on every step call with background planning [s]."""


def rk4(dynamics, q, v, tau, h):
    """One RK4 step of the model with the torque held [rad, rad/s]."""
    f = dynamics.forward_dynamics
    a1 = f(q, v, tau)
    a2 = f(q + 0.5 * h * v, v + 0.5 * h * a1, tau)
    v2 = v + 0.5 * h * a1
    a3 = f(q + 0.5 * h * v2, v + 0.5 * h * a2, tau)
    v3 = v + 0.5 * h * a2
    a4 = f(q + h * v3, v + h * a3, tau)
    v4 = v + h * a3
    return q + h / 6 * (v + 2 * v2 + 2 * v3 + v4), v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)


def loop(problem, reference, duration_s, background, settings=None, paced=True, stream=None):
    """Run one own loop at 1 kHz; returns (RMS error [m], the controller, the timing row)."""
    h = 1e-3
    controller = OwnLoopController(
        problem.robot, reference, settings=settings, background=background,
        start=Start(q0=tuple(problem.q0)),
    )  # fmt: skip
    plant = problem.dynamics.create_data()
    axes = list(problem.task.axes)
    q, v = problem.q0.copy(), problem.v0.copy()
    steps = int(round(duration_s / h))
    errors = np.empty(steps + 1)
    slow = 0
    with controller:
        controller.reset(0.0, q, v)
        wall0 = time.perf_counter()
        for k in range(steps + 1):
            t = k * h
            if paced:  # wait for the tick, as a driver blocks on its clock (the GIL released)
                remaining = t - (time.perf_counter() - wall0)
                if remaining > 0:
                    time.sleep(remaining)
            if stream is not None:
                stream(t)
            goal = stream.truth(t) if stream is not None else reference.position(t)
            errors[k] = np.linalg.norm(goal - plant.tcp_position(q)[axes])
            if k == steps:
                break
            wall = time.perf_counter()
            tau = controller.step(t, q, v)
            slow += k > 0 and time.perf_counter() - wall > STEP_FLOOR_S
            q, v = rk4(plant, q, v, tau, h)
    return float(np.sqrt(np.mean(errors**2))), controller, timing_row(controller, slow)


def timing_row(controller, slow: int) -> dict:
    tm = controller.timing
    return {
        "step_mean_between_replans_us": 1e6 * tm.evaluate.mean,
        "step_max_between_replans_us": 1e6 * tm.evaluate.max,
        "step_max_us": 1e6 * tm.step.max,
        "step_mean_us": 1e6 * tm.step.mean,
        "plan_mean_ms": 1e3 * tm.plan.mean,
        "plan_max_ms": 1e3 * tm.plan.max,
        "plans": tm.plan.count,
        "missed_deadlines": tm.missed_deadlines,
        "steps_over_0.1ms_after_the_first": int(slow),
    }


def arms(duration_s: float) -> dict:
    cases = {"3dof": (load_benchmark("3dof"), None)}
    panda = suites.arm_suite()["panda"]
    cases["panda"] = (panda.build(), suites.arm_settings("panda"))
    out = {}
    for name, (problem, settings) in cases.items():
        ref = problem.task.trajectory
        rms_sync, _, sync = loop(problem, ref, duration_s, False, settings)
        rms_bg, _, bg = loop(problem, ref, duration_s, True, settings)
        out[name] = {
            "duration_s": duration_s,
            "synchronous": {"rms_error_m": rms_sync, **sync},
            "background": {"rms_error_m": rms_bg, **bg},
            "rms_ratio_background_to_synchronous": rms_bg / rms_sync,
        }
        print(name, out[name])
    return out


def mujoco_rows() -> dict:
    spec = importlib.util.spec_from_file_location("ex", ROOT / "examples" / "own_loop_mujoco.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    bench = load_benchmark("3dof")
    reference = track(str(example.ROBOT), bench.task.trajectory, plant="mujoco",
                      start=Start(q0=tuple(bench.q0)), run=RunOptions(duration_s=10.0))  # fmt: skip
    rows = {"track_plant_mujoco_rms_m": reference.rms_error()}
    for integrator in ("RK4", "Euler"):
        got = example.main(["--no-viz", "--integrator", integrator])
        rows[f"mj_step_{integrator}_rms_m"] = got["rms_error_m"]
        rows[f"mj_step_{integrator}_ratio"] = got["rms_error_m"] / reference.rms_error()
    print(rows)
    return rows


class Camera:
    """A target moving at constant velocity, seen every tick (position only)."""

    def __init__(self, target: MovingTarget, p0, velocity):
        self.target, self.p0, self.velocity = target, np.asarray(p0), np.asarray(velocity)

    def truth(self, t: float) -> np.ndarray:
        return self.p0 + self.velocity * t

    def __call__(self, t: float) -> None:
        self.target.set(t, self.truth(t))


def moving_target(duration_s: float) -> dict:
    bench = load_benchmark("3dof")
    p0 = bench.task.trajectory.position(0.0)
    velocity = np.array([-0.1, 0.05])  # [m/s]
    out = {"velocity_m_s": velocity.tolist(), "duration_s": duration_s}
    advance = MovingTarget(p0, velocity, prediction="constant_velocity")
    rms_given, _, _ = loop(bench, advance, duration_s, False, paced=False)
    out["given_in_advance_rms_m"] = rms_given
    for prediction in ("constant_velocity", "hold"):
        target = MovingTarget(p0, prediction=prediction)
        rms, _, _ = loop(bench, target, duration_s, False, paced=False,
                      stream=Camera(target, p0, velocity))  # fmt: skip
        out[f"streamed_{prediction}_rms_m"] = rms
        out[f"streamed_{prediction}_ratio"] = rms / rms_given
    print(out)
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the figures here")
    parser.add_argument("--duration", type=float, default=4.0, help="simulated time per loop [s]")
    args = parser.parse_args(argv)
    doc = {
        "machine": machine_description(),
        "loops": arms(args.duration),
        "mujoco": mujoco_rows(),
        "moving_target": moving_target(args.duration),
    }
    if args.json is not None:
        write_json(args.json, doc)
    return doc


if __name__ == "__main__":
    main()
