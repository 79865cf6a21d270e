"""Closed-loop simulation: fixed-step RK4 plant, controller called at every RK4 stage.

As in the paper (Sec. 3), the nonlinear equation of motion (1) is integrated by the
classical fourth-order Runge-Kutta method with a fixed step (1 ms by default), the
controller's torque is recomputed at each of the four stages, and at each step start the
controller may re-plan (the receding horizon of Sec. 2.6). The plant
(:mod:`predictive_control.sim.plants`) may be MuJoCo instead of Pinocchio, may differ from
the controller's model (:mod:`predictive_control.model.model_error`), and the controller may
measure a noisy state (:mod:`predictive_control.sim.noise`).

Divergence is detected, not crashed into: the run stops when the state or torque is not
finite, a joint speed exceeds ``max_speed``, or the tracking error exceeds
``max_tracking_error_m`` (:class:`DivergenceBounds`); the partial result is returned with
``status = "diverged"``. Ctrl-C (KeyboardInterrupt) returns the partial result with
``status = "interrupted"``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_limits

from ..checks import positive
from ..compiled import load_kernels
from ..control.contract import Controller, ControllerBase
from ..errors import PredictiveControlError, SettingsError, SettingsTypeError, caused_by_interrupt
from ..model.dynamics import PartitionedDynamics
from ..model.model_error import ModelScale, check_same_joints, load_plant_robot, scaled_robot
from ..model.robot import Robot
from ..task.tracking_task import TrackingTask
from ..task.trajectory import Trajectory
from . import step_kernels
from .memory import check_result_memory
from .noise import MeasurementNoise, NoisySensor
from .plants import Plant, PlantSpec, build_plant
from .result import SimulationResult

CONTROLLER_MEMBERS = ("name", "settings", "limits", "reset", "update", "torque",
                      "step_torques", "section_times", "solve_times")  # fmt: skip
"""What :func:`simulate` uses of a controller (checked once, before the run)."""


@dataclass(frozen=True)
class DivergenceBounds:
    """When a closed-loop run counts as diverged.

    Attributes:
        max_speed: Largest admissible joint speed [rad/s or m/s].
        max_tracking_error_m: Largest admissible |E_r| [m].
        max_torque: Largest admissible |tau_j| [N m].
    """

    max_speed: float = 100.0
    max_tracking_error_m: float = 5.0
    max_torque: float = 1e6

    def __post_init__(self) -> None:
        positive("max_speed", self.max_speed, "rad/s", allow_inf=True)
        positive("max_tracking_error_m", self.max_tracking_error_m, "m", allow_inf=True)
        positive("max_torque", self.max_torque, "N m", allow_inf=True)


@dataclass(frozen=True)
class SimulationSettings:
    """Plant settings.

    Attributes:
        duration_s: Simulated time [s].
        dt_s: RK4 step h [s].
        bounds: Divergence bounds.
    """

    duration_s: float = 10.0
    dt_s: float = 1e-3
    bounds: DivergenceBounds = DivergenceBounds()

    def __post_init__(self) -> None:
        positive("dt_s", self.dt_s, "s")
        positive("duration_s", self.duration_s, "s")
        if not isinstance(self.bounds, DivergenceBounds):
            raise SettingsTypeError("bounds", self.bounds, "a DivergenceBounds")


class _Diverged(Exception):
    def __init__(self, reason: str):
        self.reason = reason


def simulate(
    dynamics: PartitionedDynamics,
    controller: Controller,
    task: TrackingTask | Trajectory,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    settings: SimulationSettings = SimulationSettings(),
    progress: Callable[[float], None] | None = None,
    meta: dict | None = None,
    *,
    plant: str | Plant = "pinocchio",
    plant_robot: Robot | str | os.PathLike[str] | None = None,
    plant_scale: ModelScale | None = None,
    noise_q: float = 0.0,
    noise_v: float = 0.0,
    seed: int = 0,
) -> SimulationResult:
    """Run the closed loop from (q0, v0) over ``settings.duration_s``.

    The controller plans with ``dynamics``; the plant (by default the RK4 plant on the
    same robot) may be another engine, another robot file or a scaled robot, and the
    controller may see a noisy state. The logged q, v, a, TCP and the error are the
    plant's true ones.

    Args:
        dynamics: The controller's model. Also the plant's unless ``plant_robot`` or
            ``plant_scale`` say otherwise.
        controller: Called at every RK4 stage (``torque``) and step start (``update``),
            with the measured state. ``update``'s ``acceleration()`` is the controller's
            model's q'' at the measured state under the torque applied just before
            (a real controller has no other; without model error or noise it is the
            plant's).
        task: The tracking task (output frame and reference r_d(t)) the logged error is
            measured on; a bare path means the TCP follows it.
        q0: Initial configuration, shape (nq,).
        v0: Initial velocity, shape (f,); default zero.
        settings: Duration, step and divergence bounds.
        progress: Called with the simulated time every 100 steps.
        meta: Settings to store with the result.
        plant: "pinocchio" (the paper's RK4 plant), "mujoco" (MuJoCo's RK4 on the robot
            file, ``[mujoco]`` extra) or a built :class:`~predictive_control.sim.plants.Plant`.
        plant_robot: The plant's robot (a loaded robot or a file) if it differs from
            the controller's; it must have the same joints.
        plant_scale: Factors on the plant robot's stiffness, damping and link masses.
        noise_q: Standard deviation of the measured joint positions [rad].
        noise_v: Standard deviation of the measured joint velocities [rad/s].
        seed: Seed of the measurement noise.

    Returns:
        The result; ``status`` is "ok", "diverged" or "interrupted".
    """
    load_kernels()  # the plant's step kernels (the controller loads its own)
    missing = [n for n in CONTROLLER_MEMBERS if not hasattr(controller, n)]
    if missing:
        raise SettingsTypeError(
            "controller",
            type(controller).__name__,
            f"a Controller (predictive_control.control.contract): it lacks {', '.join(missing)}; "
            "subclass ControllerBase for their defaults",
        )
    h = settings.dt_s
    sim_plant, plant_meta = _resolve_plant(plant, dynamics, h, plant_robot, plant_scale)
    noise = MeasurementNoise(noise_q, noise_v, seed)
    sensor = NoisySensor(noise, dynamics.model) if noise.active else None
    plant_dynamics = sim_plant.dynamics
    model, robot = dynamics.model, dynamics.robot
    n_steps = int(round(settings.duration_s / h))
    if not isinstance(task, TrackingTask):
        task = TrackingTask(task)
    trajectory = task.trajectory
    axes = list(trajectory.axes)
    bounds = settings.bounds
    q = np.array(q0, dtype=float)
    v = np.zeros(model.nv) if v0 is None else np.array(v0, dtype=float)
    nq, nv, m = model.nq, model.nv, robot.H.shape[1]
    check_result_memory(settings.duration_s, h, nq, nv, m, len(axes))
    T = np.arange(n_steps + 1) * h
    # The logged q, v, a, tau and TCP side by side, one row per step (one array for the
    # compiled call that logs a step; split into the series after the run).
    log = np.full((n_steps + 1, nq + 2 * nv + m + 3), np.nan)
    columns = step_kernels.log_columns(nq, nv, m)
    desired_all = np.ascontiguousarray(
        np.asarray(trajectory.position(T)).reshape(n_steps + 1, len(axes)), dtype=float
    )
    output_frame = task.frame(plant_dynamics)
    axes_index = np.array(axes, dtype=np.int64)
    limits_ = (
        float(bounds.max_speed),
        float(bounds.max_tracking_error_m),
        float(bounds.max_torque),
    )
    hold = dynamics.static_torque(q) if dynamics.static_force_varies else np.zeros(m)

    controller_torque = controller.torque
    # An open-loop controller (a plan's torque table) may give a step's stage torques
    # before the stages' states, which a plant that takes them integrates in fewer calls
    # (the same numbers); not with a noisy sensor (it measures every stage).
    # (and may take the whole step in one call, its start still looked at first)
    start_open_loop, step_open_loop = sim_plant.start_open_loop, sim_plant.step_open_loop
    step_torques = controller.step_torques
    if sensor is not None or not sim_plant.supports_open_loop:
        step_torques = None

    def stage_torque(t: float, q_: np.ndarray, v_: np.ndarray) -> np.ndarray:
        if sensor is not None:
            q_, v_ = sensor.measure(q_, v_)
        tau = controller_torque(t, q_, v_)
        if not math.isfinite(sum(tau.tolist())):  # NaN/inf propagate (cheaper than numpy's)
            raise _Diverged("the controller returned a non-finite torque")
        return tau

    forward_dynamics = dynamics.forward_dynamics
    k, t, q_seen, v_seen = 0, 0.0, q, v

    def acceleration() -> np.ndarray:
        # q'' at the state the controller sees now (step k) under the torque applied just
        # before; before the run the motors held the start at rest (tau_s; zero where no
        # gravity or spring loads them). Called by ``update`` at once: reads k, t, q_seen.
        tau_ = hold if k == 0 else controller_torque(t, q_seen, v_seen)
        return forward_dynamics(q_seen, v_seen, tau_)

    frame_model, frame_data = plant_dynamics.model, plant_dynamics.data
    forward_kinematics, frame_placement = pin.forwardKinematics, pin.updateFramePlacement
    log_step, finite_state = step_kernels.log_step, step_kernels.finite_state
    advance = sim_plant.advance

    status, reason, diverged_at = "ok", "", None
    k_done = -1
    wall0 = time.perf_counter()
    limits = threadpool_limits(limits=1)  # tiny matrices: threads only add latency
    # Overflow on the way to divergence is detected by the bounds below, not warned about.
    errstate = np.errstate(over="ignore", invalid="ignore", divide="ignore")
    errstate.__enter__()
    try:
        if sensor is not None:
            sensor.next_reading()
        q_seen, v_seen = (q, v) if sensor is None else sensor.measure(q, v)
        controller.reset(0.0, q_seen, v_seen)
        times = T.tolist()  # Python floats: cheaper arithmetic in the stages
        wall0 = time.perf_counter()  # t_sim: the loop, not loading the controller
        for k, t in enumerate(times):
            if sensor is not None and k > 0:
                sensor.next_reading()
            q_seen, v_seen = (q, v) if sensor is None else sensor.measure(q, v)
            controller.update(t, q_seen, v_seen, acceleration)
            known = None if step_torques is None else step_torques(t, h)
            q_next = None  # (the step's end when the plant took the whole step at once)
            if known is None:
                a, tau = sim_plant.start(t, q, v, stage_torque)
            elif stepped := step_open_loop(t, q, v, stage_torque, known):
                a, tau, q_next, v_next, finite = stepped
            else:
                a, tau = start_open_loop(t, q, v, stage_torque, known)
            forward_kinematics(frame_model, frame_data, q)  # (the plant's TCP, logged)
            tcp = frame_placement(frame_model, frame_data, output_frame).translation
            k_done = k
            # The step's row of the log, and the bounds, in one compiled call.
            if not log_step(k, q, v, a, tau, tcp, log, axes_index, desired_all, *limits_):
                _check(bounds, v, tau, tcp[axes_index] - desired_all[k], q)
            if k == n_steps:
                break
            if progress is not None and k % 100 == 0:
                progress(t)
            if q_next is not None:  # (the step already taken)
                q, v = q_next, v_next
                if not finite:
                    raise _Diverged("the state became non-finite")
                continue
            q, v = advance()
            if not finite_state(q, v):
                raise _Diverged("the state became non-finite")
    except _Diverged as exc:
        status, reason, diverged_at = "diverged", exc.reason, float(T[max(k_done, 0)])
    except PredictiveControlError as exc:
        reason = getattr(exc, "reason", None) or str(exc)
        status, diverged_at = "diverged", float(T[max(k_done, 0)])
    except (np.linalg.LinAlgError, FloatingPointError, OverflowError) as exc:
        status, reason = "diverged", f"numerical failure in the controller ({exc})"
        diverged_at = float(T[max(k_done, 0)])
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by the user (Ctrl-C)"
    except SystemError as exc:
        # Ctrl-C inside a compiled kernel's call into Python surfaces as a SystemError
        # caused by the KeyboardInterrupt.
        if not caused_by_interrupt(exc):
            raise
        status, reason = "interrupted", "interrupted by the user (Ctrl-C)"
    finally:
        errstate.__exit__(None, None, None)
        limits.restore_original_limits()
        Q, V, A, TAU, TCP = (np.ascontiguousarray(log[:, c]) for c in columns)
    wall = time.perf_counter() - wall0

    n = k_done + 1
    Tn = T[:n]
    run_meta = {"dt_s": h, "duration_s": settings.duration_s, "axes": axes, "plant": plant_meta}
    if noise.active:
        run_meta["noise"] = noise.describe()
    result = SimulationResult(
        t=Tn,
        q=Q[:n],
        v=V[:n],
        a=A[:n],
        tau=TAU[:n],
        tcp=TCP[:n],
        desired=desired_all[:n],
        output=TCP[:n][:, axes],
        section_t=np.asarray(controller.section_times, dtype=float),
        t_opt=np.asarray(controller.solve_times, dtype=float),
        t_sim_s=wall,
        status=status,
        diverged_at_s=diverged_at,
        message=reason,
        meta={**run_meta, **(meta or {})},
    )
    return result


def _resolve_plant(
    plant: str | Plant,
    dynamics: PartitionedDynamics,
    dt_s: float,
    plant_robot: Robot | str | os.PathLike[str] | None,
    plant_scale: ModelScale | None,
) -> tuple[Plant, dict]:
    """The plant to integrate and its description for the result's meta."""
    scale = ModelScale() if plant_scale is None else plant_scale
    if not isinstance(plant, str):
        if plant_robot is not None or not scale.is_identity:
            raise SettingsError(
                "plant_robot/plant_scale", "given with a built plant", "build the plant with them"
            )
        return plant, {"engine": plant.engine, "robot_file": None, "scale": "nominal"}
    file = None if plant_robot is None or isinstance(plant_robot, Robot) else plant_robot
    spec = PlantSpec(engine=plant, robot_file=file, scale=scale)
    robot = dynamics.robot
    if isinstance(plant_robot, Robot):
        check_same_joints(robot, plant_robot)
        robot = plant_robot
    elif file is not None:
        robot = load_plant_robot(os.fspath(file), robot)
    robot = scaled_robot(robot, scale)
    description = spec.describe()
    if isinstance(plant_robot, Robot):
        description["robot_file"] = plant_robot.source
    return build_plant(spec, dynamics, dt_s, robot=robot), description


def _check(
    bounds: DivergenceBounds, v: np.ndarray, tau: np.ndarray, err: np.ndarray, q: np.ndarray
) -> None:
    if not math.isfinite(float(q.sum())):
        raise _Diverged("the state became non-finite")
    speed = float(np.abs(v).max()) if v.size else 0.0
    if not math.isfinite(speed):
        raise _Diverged("the state became non-finite")
    if speed > bounds.max_speed:
        raise _Diverged(f"joint speed {speed:.3g} exceeds the bound {bounds.max_speed:g}")
    e = math.sqrt(float(err @ err))
    if not math.isfinite(e) or e > bounds.max_tracking_error_m:
        raise _Diverged(
            f"tracking error {e:.3g} m exceeds the bound {bounds.max_tracking_error_m:g} m"
        )
    torque = float(np.abs(tau).max()) if tau.size else 0.0
    if torque > bounds.max_torque:
        raise _Diverged(f"torque {torque:.3g} N m exceeds the bound {bounds.max_torque:g}")


class ZeroTorque(ControllerBase):
    """A controller that applies no torque (free motion of the arm, for tests)."""

    name = "zero-torque"

    def __init__(self, n_inputs: int):
        self._zero = np.zeros(n_inputs)

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        pass

    def update(self, t: float, q: np.ndarray, v: np.ndarray, acceleration) -> None:
        pass

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self._zero
