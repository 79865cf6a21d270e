"""The controller in one's own loop and the moving target: the same torques as ``track``,
the held torque, the background planner's hand-over, the target's predictions."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest

from predictive_control import MovingTarget, OwnLoopController, Start, StraightLine
from predictive_control.errors import DeadlineWarning, PathError, StartError
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.sim.simulator import SimulationSettings

REPRODUCE_TOL = 1e-9
"""The issue's floor: an own loop with the plant's RK4 reproduces track's RMS."""
SIMPSON_TOL = 1e-12
"""The held torque equals Simpson's rule on the stage torques (a few operations)."""
PREDICTION_TOL = 1e-12
"""A linear prediction evaluated (rounding of one product and sum)."""
DIFFERENCE_TOL = 1e-5
"""Central differences of a smooth path with the 1 ms step: O(h^2) times its third
derivative (~1 on the test path)."""
MOVING_TARGET_FLOOR = 1.1
"""The issue's floor: a streamed constant-velocity target within 1.1x of the motion
given in advance."""


def rk4_loop(problem, controller: OwnLoopController, duration_s: float, h: float = 1e-3):
    """An own RK4 loop: step at the step start, torque() at the three other stages."""
    dyn = problem.dynamics.create_data()
    q, v = problem.q0.copy(), problem.v0.copy()
    axes = list(problem.task.axes)
    controller.reset(0.0, q, v)
    errors = []
    for k in range(int(round(duration_s / h)) + 1):
        t = k * h
        errors.append(
            np.linalg.norm(problem.task.trajectory.position(t) - dyn.tcp_position(q)[axes])
        )
        tau1 = controller.step(t, q, v)
        a1 = dyn.forward_dynamics(q, v, tau1)
        q2, v2 = q + 0.5 * h * v, v + 0.5 * h * a1
        a2 = dyn.forward_dynamics(q2, v2, controller.torque(t + 0.5 * h, q2, v2))
        q3, v3 = q + 0.5 * h * v2, v + 0.5 * h * a2
        a3 = dyn.forward_dynamics(q3, v3, controller.torque(t + 0.5 * h, q3, v3))
        q4, v4 = q + h * v3, v + h * a3
        a4 = dyn.forward_dynamics(q4, v4, controller.torque(t + h, q4, v4))
        q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
        v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return float(np.sqrt(np.mean(np.square(errors))))


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("3dof")


def test_own_rk4_loop_reproduces_track(bench):
    """step() at each step start and torque() at the other RK4 stages give the run of
    simulate() to 1e-9 relative RMS."""
    controller = registry.make_controller("vpc-multisegment", bench, None)
    reference = bench.simulate(controller, SimulationSettings(duration_s=1.0))
    own = OwnLoopController(bench.robot, bench.task.trajectory, held=False,
                            start=Start(q0=tuple(bench.q0)))  # fmt: skip
    rms = rk4_loop(bench, own, 1.0)
    assert abs(rms / reference.rms_error() - 1) < REPRODUCE_TOL
    assert own.timing.plan.count == len(reference.section_t)


def test_held_torque_is_the_plans_mean_over_the_tick(bench):
    """With held=True, step() returns Simpson's rule of the plan's torque over the tick."""
    kwargs = dict(start=Start(q0=tuple(bench.q0)))
    held = OwnLoopController(bench.robot, bench.task.trajectory, **kwargs)
    sample = OwnLoopController(bench.robot, bench.task.trajectory, held=False, **kwargs)
    q, v, h = bench.q0, bench.v0, 1e-3
    for c in (held, sample):
        c.reset(0.0, q, v)
    for t in (0.0, 1e-3, 2e-3):
        got = held.step(t, q, v)
        tau = [sample.step(t, q, v), sample.torque(t + h / 2, q, v), sample.torque(t + h, q, v)]
        want = (tau[0] + 4 * tau[1] + tau[2]) / 6
        assert np.max(np.abs(got - want)) < SIMPSON_TOL * np.max(np.abs(want))


def test_background_planner_hands_over_its_plans(bench):
    """In the background mode every torque is finite, the plans applied are the planner's
    (measured no later than the tick that uses them), and close() stops the thread and
    restores the switch interval."""
    # (An unpaced loop outruns the planner: its missed deadlines depend on the machine.)
    warnings.simplefilter("ignore", DeadlineWarning)
    switch = sys.getswitchinterval()
    controller = OwnLoopController(bench.robot, bench.task.trajectory, background=True,
                                   start=Start(q0=tuple(bench.q0)))  # fmt: skip
    dyn = bench.dynamics.create_data()
    q, v = bench.q0.copy(), bench.v0.copy()
    with controller:
        controller.reset(0.0, q, v)
        for k in range(60):
            t = k * 1e-3
            tau = controller.step(t, q, v)
            assert np.all(np.isfinite(tau))
            applied = controller._evaluator.applied
            assert applied is not None and applied.t_measured <= t + 1e-12
            a = dyn.forward_dynamics(q, v, tau)
            q, v = q + 1e-3 * v, v + 1e-3 * a
        assert controller._thread is not None and controller._thread.is_alive()
    assert controller._thread is None and sys.getswitchinterval() == switch
    assert controller.timing.plan.count >= 1


def test_reset_refuses_a_state_outside_the_limits(bench):
    """reset() with a joint beyond its velocity limit is refused, naming the joint."""
    controller = OwnLoopController(bench.robot, bench.task.trajectory,
                                   start=Start(q0=tuple(bench.q0)))  # fmt: skip
    with pytest.raises(StartError, match="A2' = 25"):
        controller.reset(0.0, bench.q0, np.array([0.0, 25.0, 0.0]))


def test_moving_target_predictions():
    """hold keeps the last position; constant_velocity extrapolates p + v (t - t_p), with
    v given or estimated from the last two reports; given follows a callable, its
    derivatives by central differences."""
    held = MovingTarget((1.0, 2.0), prediction="hold")
    held.set(0.5, (1.5, 2.5))
    p, dp, _ = held.evaluate(np.array([0.5, 0.9]))
    assert np.array_equal(p, [[1.5, 2.5], [1.5, 2.5]]) and not dp.any()
    cv = MovingTarget((0.0, 0.0))
    cv.set(1.0, (0.1, 0.0))
    cv.set(1.1, (0.2, 0.05))  # velocity (1, 0.5) from the two reports
    p, dp, ddp = cv.evaluate(np.array([1.3]))
    assert np.max(np.abs(p[0] - [0.4, 0.15])) < PREDICTION_TOL
    assert np.max(np.abs(dp[0] - [1.0, 0.5])) < PREDICTION_TOL and not ddp.any()
    given = MovingTarget((0.0, 0.0), prediction="given")
    given.follow(lambda t: np.stack([np.sin(t), t**2], axis=1))
    p, dp, ddp = given.evaluate(np.array([0.3]))
    assert np.max(np.abs(dp[0] - [np.cos(0.3), 0.6])) < DIFFERENCE_TOL
    assert np.max(np.abs(ddp[0] - [-np.sin(0.3), 2.0])) < DIFFERENCE_TOL
    with pytest.raises(PathError, match="axes"):
        given.follow(StraightLine(start=(0, 0, 0), end=(1, 0, 0)))
    with pytest.raises(PathError, match="2 finite values"):
        cv.set(2.0, (1.0, 2.0, 3.0))


def test_streamed_target_follows_as_well_as_one_given_in_advance(bench):
    """A target moving at constant velocity, reported every tick (position only) and
    predicted at constant velocity, is tracked within 1.1x of the RMS of the same motion
    given in advance."""
    p0 = bench.task.trajectory.position(0.0)
    velocity = np.array([-0.1, 0.05])
    rms = {}
    for name in ("advance", "streamed"):
        target = MovingTarget(p0, velocity if name == "advance" else None)
        controller = OwnLoopController(bench.robot, target, start=Start(q0=tuple(bench.q0)))
        dyn = bench.dynamics.create_data()
        q, v, h = bench.q0.copy(), bench.v0.copy(), 1e-3
        controller.reset(0.0, q, v)
        errors = []
        for k in range(800):
            t = k * h
            if name == "streamed":
                target.set(t, p0 + velocity * t)
            errors.append(np.linalg.norm(p0 + velocity * t - dyn.tcp_position(q)[:2]))
            tau = controller.step(t, q, v)
            a = dyn.forward_dynamics(q, v, tau)
            q, v = q + h * v + 0.5 * h * h * a, v + h * a
        rms[name] = float(np.sqrt(np.mean(np.square(errors))))
    assert rms["streamed"] <= MOVING_TARGET_FLOOR * rms["advance"]
