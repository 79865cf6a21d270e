"""Computation delay and the disturbance observer of the receding-horizon controllers."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from recorders import Recorder

from predictive_control import MultiSegmentSettings, PartitionedDynamics, StraightLine, load_robot
from predictive_control.control.multisegment import MultiSegmentController
from predictive_control.experiments.benchmark import BenchmarkConfig, run_case
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.model.model_error import ModelScale, scaled_robot
from predictive_control.sim.simulator import SimulationSettings, simulate

PREDICTION_TOL = 1e-9
"""The prediction over the delay and the plant are the same RK4 on the same model, at the
same steps: they agree to rounding [rad]."""
OBSERVER_TOL = 0.05
"""The observer's estimate against the force the model misses, relative to its size, after
the arm has held still for 1.5 s (integral action with gain 0.5 per 5 ms section)."""


def test_delayed_plans_start_from_the_predicted_state():
    """With a delay of two re-planning intervals (10 ms) each plan applies 10 ms after
    its measurement, from the state predicted over those 10 ms, which equals the plant's
    state there (model = plant, same RK4 steps)."""
    bench = load_benchmark("3dof")
    settings = MultiSegmentSettings(delay_s=0.010, disturbance_observer=False)
    controller = MultiSegmentController(bench.dynamics, bench.task, settings)
    probe = Recorder(controller)
    result = simulate(bench.dynamics, probe, bench.task, bench.q0,
                      settings=SimulationSettings(duration_s=0.5))  # fmt: skip
    assert result.status == "ok"
    assert len(probe.applied) > 50
    for applied in probe.applied[1:]:  # (the first is planned from the start state)
        # times as multiples of the 1 ms step: the rounding of a few additions of ~1 s
        assert applied.t_start - applied.t_measured == pytest.approx(0.010, abs=1e-12)
        k = int(round(applied.t_start / 1e-3))
        assert np.max(np.abs(applied.q_start - result.q[k])) < PREDICTION_TOL


def test_delay_of_the_mean_solve_time_barely_moves_the_benchmark():
    """A delay of 0.5 ms (about the mean solve time) changes the 3DoF benchmark's RMS
    error over the first 3 s by less than 1 %."""
    base = BenchmarkConfig()
    plain = run_case("3dof", "vpc-multisegment", base, duration_s=3.0)
    delayed_cfg = replace(base, multisegment=replace(base.multisegment, delay_s=0.0005))
    delayed = run_case("3dof", "vpc-multisegment", delayed_cfg, duration_s=3.0)
    assert plain.status == delayed.status == "ok"
    assert abs(delayed.rms_error() / plain.rms_error() - 1) < 0.01


def test_observer_finds_the_force_the_model_misses():
    """Known answer: a UR5 holding still under gravity whose plant carries twice the
    wrist_3 link's mass. The force the controller's model misses is the gravity of the
    extra mass, g_plant(q) - g_model(q); the observer's estimate converges to it and the
    TCP stays put."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot("ur5", load_visuals=False)
    plant_robot = scaled_robot(robot, ModelScale(link_mass=(("wrist_3_link", 2.0),)))
    dyn = PartitionedDynamics(robot)
    q0 = np.array([0.0, -1.2, 1.5, -1.8, -1.57, 0.0])
    p = dyn.tcp_position(q0)
    hold = StraightLine(start=tuple(p), end=tuple(p + 1e-9), duration_s=0.5)
    from predictive_control.task.tracking_task import TrackingTask

    controller = MultiSegmentController(dyn, TrackingTask(hold), MultiSegmentSettings())
    result = simulate(dyn, controller, TrackingTask(hold), q0, plant_robot=plant_robot,
                      settings=SimulationSettings(duration_s=1.5))  # fmt: skip
    assert result.status == "ok"
    q = result.q[-1]
    g_model = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    g_plant = pin.computeGeneralizedGravity(plant_robot.model, plant_robot.model.createData(), q)
    missing = g_model - g_plant  # the plant: M a + h_model = H tau + (g_model - g_plant)
    estimate = controller.disturbance
    assert np.linalg.norm(missing) > 0.1  # a real error [N m]
    assert np.linalg.norm(estimate - missing) <= OBSERVER_TOL * np.linalg.norm(missing)
    assert result.max_error() < 1e-3


def test_observer_keeps_model_error_within_the_floor():
    """+20 % tip mass (plant) on the 3DoF benchmark over the first 5 s: with the observer
    the RMS error stays within 1.5x of the nominal run's (without it: ~2x)."""
    base = BenchmarkConfig()
    nominal = run_case("3dof", "vpc-multisegment", base, duration_s=5.0)
    heavy = replace(base.plant, scale=ModelScale(link_mass=(("tip", 1.2),)))
    observed = run_case("3dof", "vpc-multisegment", replace(base, plant=heavy), duration_s=5.0)
    blind_settings = replace(base.multisegment, disturbance_observer=False)
    blind = run_case(
        "3dof", "vpc-multisegment", replace(base, plant=heavy, multisegment=blind_settings),
        duration_s=5.0,
    )  # fmt: skip
    assert nominal.status == observed.status == blind.status == "ok"
    assert observed.rms_error() < 1.5 * nominal.rms_error()
    assert blind.rms_error() > 1.5 * nominal.rms_error()  # the problem the observer solves
