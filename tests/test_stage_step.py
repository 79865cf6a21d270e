"""The torque table on a sub-stepping plant's stage grid: the controller tabulates its
plan's torque where the plant asks it (h / (2 n) apart with n RK4 sub-steps,
``RecedingHorizonController.set_stage_step``), from the plan's states chained on that grid,
and the values are those of the direct evaluation at the same times."""

from __future__ import annotations

import numpy as np
import pytest

from predictive_control.experiments import registry, suites
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.sim.plants import PinocchioPlant
from predictive_control.sim.simulator import SimulationSettings

STEP_S = 1e-3
"""The plant step [s]."""
RUN_S = 0.05
"""Simulated time of the closed-loop check [s] (ten sections)."""
SUBSTEPS = 35
"""The rule's sub-steps on the flexible arm at c = 0.5 (``test_stiff_plants``)."""
EPS = float(np.finfo(float).eps)


def table_tol(plan, stages: int, torque_scale_nm: float) -> float:
    """The bound on |table - direct| [N m]: growth x stages x eps x the torque's scale.

    Both sides carry rounding of about eps x the plan's growth (``DichotomyPlan.growth``,
    the largest entry of Z(sigma) over its columns' scale: ~3e3 here, how much the
    parametrisation amplifies rounding); the table's states are products of one-stage
    exponentials chained over up to ``stages`` stages (351 over an application interval),
    each product adding that much again, counted here as adding up without cancellation.
    Measured: 1.2e3 eps of the largest torque, ~1e3x below the bound; a wrong grid or a
    stale table differs by the torque's change over a stage, ~1e-3 of it."""
    return plan.growth * stages * EPS * torque_scale_nm


@pytest.fixture(scope="module")
def flexible():
    """The flexible suite's c = 0.5 case at its real-time settings (dichotomy, H 50 ms, one
    segment): its problem and a controller for a 1 ms plant."""
    problem = next(iter(suites.flexible_suite().values())).build()
    return problem, suites.FLEXIBLE_REAL_TIME_SETTINGS


def planned(flexible):
    """A fresh controller and the plan it applies from the case's start."""
    problem, settings = flexible
    controller = registry.make_controller("vpc-multisegment", problem, settings, STEP_S)
    q0 = problem.q0
    v0 = np.zeros(problem.dynamics.nv) if problem.v0 is None else problem.v0
    controller.reset(0.0, q0, v0)
    return controller, controller.replan(0.0, q0, v0, np.zeros(problem.dynamics.nv)), q0, v0


def test_table_on_the_substep_grid_matches_the_direct_torque(flexible):
    """At the stage times of 35 sub-steps over an application interval the table's torque
    equals the directly evaluated one (the plan's states by an exponential at each time)
    to growth x stages x eps (:func:`table_tol`)."""
    controller, applied, q0, v0 = planned(flexible)
    stage_s = 0.5 * STEP_S / SUBSTEPS
    times = np.arange(int(round(controller.dt_apply_s / stage_s)) + 1) * stage_s
    # Before the grid is set most of these times are off the table: evaluated directly.
    direct = np.array([controller.limits.clip(controller._torque(applied, t, q0)) for t in times])
    controller.set_stage_step(stage_s)
    assert controller.stage_step_s == stage_s
    table = np.array([controller.torque(t, q0, v0) for t in times])
    assert len(applied.torques) == len(times)  # every time came from the table
    bound = table_tol(applied.plan, len(times), np.abs(direct).max())
    assert np.abs(table - direct).max() <= bound
    assert np.abs(direct).max() > 0


def test_changing_the_grid_rebuilds_the_applied_table(flexible):
    """A new stage step (the plant's sub-steps grew mid-run) drops the applied plan's table
    and rebuilds it on the new grid: its torques then equal the direct ones there."""
    controller, applied, q0, v0 = planned(flexible)
    controller.set_stage_step(0.5 * STEP_S / 3)
    controller.torque(STEP_S / 3, q0, v0)
    assert len(applied.torques) > 0
    stage_s = 0.5 * STEP_S / SUBSTEPS
    controller.set_stage_step(stage_s)
    assert len(applied.torques) == 0
    times = np.arange(1, 2 * SUBSTEPS + 1) * stage_s  # the first plant step's stages
    table = np.array([controller.torque(t, q0, v0) for t in times])
    direct = np.array([controller.limits.clip(controller._torque(applied, t, q0)) for t in times])
    assert len(applied.torques) == controller._stages_per_plan
    bound = table_tol(applied.plan, len(applied.torques), np.abs(direct).max())
    assert np.abs(table - direct).max() <= bound


def test_sub_stepping_plant_tells_its_stage_step(flexible):
    """A Pinocchio plant says h / (2 n) when watched, again when its mode check raises n, and
    h / 2 when it does not sub-step (the grid of before: the same value as the
    controller's default)."""
    problem, _ = flexible
    dynamics = problem.dynamics
    told: list[float] = []
    plant = PinocchioPlant(dynamics.create_data(), STEP_S, substeps=1)
    plant.watch_stage_step(told.append)
    assert told == [0.5 * STEP_S]
    told.clear()
    plant = PinocchioPlant(dynamics.create_data(), STEP_S)
    plant._count = 2  # as if the neutral configuration had needed fewer sub-steps
    plant.watch_stage_step(told.append)
    q, v = problem.q0, np.zeros(dynamics.nv)
    plant.start(0.0, q, v, lambda t, q_, v_: np.zeros(dynamics.n_inputs))
    n = plant.integration().count
    assert n > 2 and told == [0.5 * STEP_S / 2, 0.5 * STEP_S / n]


@pytest.mark.parametrize("engine", ["pinocchio", "mujoco"])
def test_simulator_passes_the_plant_stage_step_and_resets_it(engine):
    """A run on a plant of n = 3 sub-steps leaves the controller's grid at h / 6 (the
    plant said so); the next run on a plant without sub-steps (Pinocchio's, which says
    h / 2, or MuJoCo's, which says nothing) puts it back to h / 2, and that run is the
    same, bit for bit, as the one of a fresh controller."""
    pytest.importorskip(engine)
    problem = load_benchmark("3dof")
    settings = SimulationSettings(duration_s=RUN_S, dt_s=STEP_S)
    controller = registry.make_controller("vpc-multisegment", problem, None, STEP_S)
    sub = PinocchioPlant(problem.dynamics.create_data(), STEP_S, substeps=3)
    problem.simulate(controller, settings, plant=sub)
    assert controller.stage_step_s == 0.5 * STEP_S / 3
    again = problem.simulate(controller, settings, plant=engine)
    assert controller.stage_step_s == 0.5 * STEP_S
    fresh = problem.simulate(
        registry.make_controller("vpc-multisegment", problem, None, STEP_S),
        settings,
        plant=engine,
    )
    np.testing.assert_array_equal(again.q, fresh.q)
    np.testing.assert_array_equal(again.tau, fresh.tau)
