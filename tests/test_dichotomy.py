"""The multi-segment section by the segments' dichotomies (solvers/dichotomy.py): the same
plan as the compiled solve where that runs, and a plan where fast modes break it.

The flexible chain is the one of ``test_fast_modes.py``: nine light links, seven stiff
damped springs, a fastest mode of ~6000 1/s (e^150 over a 25 ms segment).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from test_fast_modes import FLEXIBLE
from test_segment_kernels import moving_points
from tolerances import flow_bound, solve_bound, sum_bound

from predictive_control import HalfCircle, MultiSegmentSettings, RunOptions, TrackingTask
from predictive_control.errors import FastModeError, ModelWarning, SettingsNote
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.experiments.tracking import prepare_track
from predictive_control.model.planar_chain import planar_chain_urdf
from predictive_control.sim.simulator import SimulationSettings
from predictive_control.solvers.dichotomy import DichotomyPlan
from predictive_control.solvers.multisegment import SectionSolver, solve_multisegment

ODE_TOL = 1e-6
"""Central differences with eps = 1e-4 h of the plan against z' = A z + P phi (relative):
truncation eps^2 |z'''| / 6 over |z'|, as in test_section_solution.py's RESIDUAL_TOL."""


@pytest.mark.parametrize("arm", ["3dof", "4dof"])
@pytest.mark.parametrize(("K", "H"), [(4, 0.4), (16, 0.4), (32, 0.8)])
def test_the_dichotomy_plan_is_the_compiled_plan(arm, K, H):
    """Where the compiled solve runs, the two plans' y, y', y'' agree over the horizon to
    the rounding of two backward-stable solves of one problem: its condition (of the
    equilibrated junction system) times the size times eps, plus the compiled flows'
    rounding (flow_bound)."""
    bench = load_benchmark(arm)
    st = MultiSegmentSettings(segments=K, horizon_s=H)
    t, q, v, points = moving_points(bench, K, H)
    task = TrackingTask(bench.trajectory)
    compiled = solve_multisegment(bench.dynamics, task, st, t, q, v, points)
    dichotomy = solve_multisegment(bench.dynamics, task, st, t, q, v, points, solver="dichotomy")
    assert isinstance(dichotomy, DichotomyPlan)
    s = np.linspace(0.0, H, 37)
    za, zb = compiled.states(s), dichotomy.states(s)
    A, _ = dichotomy.reference.junction
    A = A / np.abs(A).max(axis=1, keepdims=True)
    A = A / np.abs(A).max(axis=0, keepdims=True)
    bound = flow_bound(compiled) + solve_bound(np.linalg.cond(A), dichotomy.c.shape[1])
    for part in ("y0", "y1", "y2"):
        sl = getattr(compiled.layout, part)
        rel = np.abs(za[:, sl] - zb[:, sl]).max() / np.abs(za[:, sl]).max()
        assert rel < bound, (part, rel, bound)


@pytest.mark.parametrize("arm", ["3dof", "4dof"])
def test_the_dichotomy_plan_satisfies_the_reference_equations(arm):
    """Its junction system, corner, end and segment-end conditions hold to rounding of
    bounded terms, and z' = A z + P phi inside the segments."""
    bench = load_benchmark(arm)
    st = MultiSegmentSettings(segments=8, horizon_s=0.4)
    t, q, v, points = moving_points(bench, 8, 0.4)
    plan = solve_multisegment(bench.dynamics, TrackingTask(bench.trajectory), st, t, q, v,
                              points, solver="dichotomy")  # fmt: skip
    res = plan.residuals()
    bound = sum_bound(plan.c.size, plan.growth)
    for key in ("system", "corners", "end", "constraint"):
        assert res[key] < bound, (key, res, bound)
    assert res["ode"] < ODE_TOL, res


def test_the_benchmark_closed_loop_is_the_same_with_either_solver():
    """1 s of the 3DoF benchmark: the two solvers' closed loops agree to 1e-9 relative RMS
    (plans equal to ~1e-12; the closed loop does not amplify it over 1 s)."""
    bench = load_benchmark("3dof")
    sim = SimulationSettings(duration_s=1.0)
    runs = {}
    for solver in ("compiled", "dichotomy"):
        controller = registry.make_controller(
            "vpc-multisegment", bench, MultiSegmentSettings(segment_solver=solver)
        )
        runs[solver] = bench.simulate(controller, sim)
    a, b = runs["compiled"], runs["dichotomy"]
    assert a.status == b.status == "ok"
    assert abs(a.rms_error() - b.rms_error()) <= 1e-9 * a.rms_error()


@pytest.fixture(scope="module")
def flexible(tmp_path_factory):
    """The flexible chain and a 10 cm half circle at its TCP."""
    path = tmp_path_factory.mktemp("flexible") / "flexible.urdf"
    path.write_text(planar_chain_urdf(FLEXIBLE))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        problem = TrackingProblem.from_source(path)
    start = problem.tcp_position()
    return path, HalfCircle(center=(start[0] - 0.1, start[1]), radius=0.1, duration_s=2.0)


def test_a_section_with_modes_growing_by_e150_is_solved(flexible):
    """On the flexible chain (16 segments of 25 ms, e^{h rho} ~ e^150) the compiled solve
    is refused, the dichotomy's plan satisfies the reference equations, and its
    parametrisation stays bounded (growth ~1, not e^150)."""
    path, circle = flexible
    with pytest.raises(FastModeError):
        prepare_track(path, circle, run=RunOptions(adapt_segments=False))
    problem = TrackingProblem.from_source(path).with_trajectory(circle)
    controller = registry.make_controller(
        "vpc-multisegment", problem, MultiSegmentSettings(segment_solver="dichotomy")
    )
    rho = controller.fastest_mode(problem.q0, problem.v0)
    assert rho * controller.settings.segment_s > 100  # the case the compiled solve refuses
    controller.reset(0.0, problem.q0, problem.v0)
    controller.update(0.0, problem.q0, problem.v0, lambda: np.zeros(problem.robot.nv))
    plan = controller.plan
    res = plan.residuals()
    assert plan.growth < 1e4
    bound = sum_bound(plan.c.size, plan.growth)
    for key in ("system", "corners", "end", "constraint"):
        assert res[key] < bound, (key, res, bound)


@pytest.mark.slow
def test_the_flexible_chain_tracks_with_the_dichotomy(flexible):
    """track() on the flexible chain switches to the dichotomy by itself (one note, no
    refusal) and tracks the half circle's first 0.3 s within 0.05 mm on a plant fine
    enough for its springs (0.1 ms RK4 steps: h |lambda| < 1)."""
    path, circle = flexible
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        prepared = prepare_track(path, circle, run=RunOptions(duration_s=0.3, dt_s=1e-4))
    notes = [str(w.message) for w in caught if issubclass(w.category, SettingsNote)]
    assert len(notes) == 1 and "dichotomy section solver" in notes[0]
    assert prepared.controller.settings.segment_solver == "dichotomy"
    result = prepared.run()
    assert result.status == "ok", result.message
    assert result.max_error() < 0.05e-3  # measured 0.0016 mm


def test_the_stage_chain_equals_the_direct_evaluation(flexible):
    """SegmentBasis.chain (the numpy path's products that only contract) gives Z(j step)
    of a segment whose growing modes reach e^150, equal to the direct exponentials
    (relative, per column scale) to rounding; a forward product from e^{-h S2} would not
    (3000x per step)."""
    from predictive_control.solvers.dichotomy import SegmentBasis

    path, circle = flexible
    problem = TrackingProblem.from_source(path).with_trajectory(circle)
    controller = registry.make_controller(
        "vpc-multisegment", problem, MultiSegmentSettings(segment_solver="dichotomy")
    )
    controller.solver = SectionSolver(controller.dynamics, controller.task, controller.settings,
                                      "dichotomy-numpy", cost=controller.cost)  # fmt: skip
    controller.reset(0.0, problem.q0, problem.v0)
    controller.update(0.0, problem.q0, problem.v0, lambda: np.zeros(problem.robot.nv))
    basis: SegmentBasis = controller.plan.bases[0]
    step, count = 5e-4, 11
    chain = basis.chain(step, count)
    for j in (0, 5, 10):
        direct = basis.solution.matrix(j * step)
        scale = np.abs(direct).max(axis=0) + np.abs(basis.matrix(basis.h)).max(axis=0)
        err = (np.abs(chain[j] - direct) / scale).max()
        assert err < sum_bound(count * chain.shape[1], basis.growth), (j, err)
