"""Consistent multi-segment plans: the trust-region rows, the trust-region step, and the
redundant planar chains whose Gauss-Newton re-linearisation swings from side to side."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from tolerances import sum_bound

from predictive_control import HalfCircle, MultiSegmentSettings, TrackingTask, load_robot
from predictive_control.control import multisegment
from predictive_control.experiments import registry
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.planar_chain import alternating_chain, planar_chain_urdf
from predictive_control.problem.costs import SectionCost, Weights
from predictive_control.sim.simulator import SimulationSettings
from predictive_control.solvers.multisegment import SectionSolver

SAME_PLAN_TOL = 1e-7
"""Compiled and numpy solvers of one linear problem agree to rounding (relative; the
bound of tests/test_cost_terms.py)."""
CHAIN_RADIUS_M = 0.02
"""The scaling study's chain task (benchmarks/scaling_study.py chain_problem): a 2 cm half
circle in 2 s from the TCP, the chain bent 0.3 rad at every motor, at rest."""
CHAIN_PATH_S = 2.0
CHAIN_BEND_RAD = 0.3
CHAIN_RUN_S = 2.5
CHAIN_RMS_BOUND_M = 0.05 * CHAIN_RADIUS_M
"""The chains f = 11, 12 track within 5 % of the path's radius (1 mm) RMS: an order of
magnitude below acados' 14-17 mm on the same cases (docs/peer_acados.json; measured here
0.23 / 0.22 mm), where they diverged before the trust-region step."""


def chain_problem(n_links: int, directory) -> TrackingProblem:
    """The scaling study's planar chain with alternating passive joints and its task."""
    path = directory / f"chain{n_links}.urdf"
    path.write_text(planar_chain_urdf(alternating_chain(n_links)))
    robot = load_robot(path)
    q0 = robot.neutral().copy()
    q0[robot.actuated_v] += CHAIN_BEND_RAD
    x, y = PartitionedDynamics(robot).tcp_position(q0)[:2]
    circle = HalfCircle(center=(x - CHAIN_RADIUS_M, y), radius=CHAIN_RADIUS_M,
                        duration_s=CHAIN_PATH_S)  # fmt: skip
    problem = TrackingProblem(robot, PartitionedDynamics(robot))
    return problem.with_trajectory(circle, q0=q0)


@pytest.fixture
def ur5_section(ur5):
    """A UR5 section (K = 4, H = 0.2 s) with posture and velocity rows, linearised at
    points that drift from the start at 0.5 rad/s besides its velocity: (dynamics, task,
    settings, q0, v, points)."""
    _, dyn, q0 = ur5
    task = TrackingTask(HalfCircle(center=tuple(dyn.tcp_position(q0) - [0.1, 0, 0]),
                                   radius=0.1, plane="xz"))  # fmt: skip
    st = MultiSegmentSettings(segments=4, horizon_s=0.2)
    K = st.segments
    rng = np.random.default_rng(3)
    v = rng.uniform(-0.3, 0.3, 6)
    drift = v + 0.5 * rng.standard_normal(6) / np.sqrt(6)
    times = (np.arange(K) + 0.5) * st.segment_s
    points = (q0[None, :] + times[:, None] * drift[None, :], np.tile(drift, (K, 1)),
              np.zeros((K, 6)))  # fmt: skip
    return dyn, task, st, q0, v, points


def _cost(dyn) -> SectionCost:
    return SectionCost.uniform(Weights(2000.0, 1.0, 1.0, 0.3, False, 0.01), dyn.nv)


def test_trust_rows_are_the_weighted_deviation_from_the_points(ur5_section):
    """The trust rows of E are w_t (y - y_k) on every segment k at any time of it, y_k the
    segment's linearisation point, in the compiled solver and the numpy reference alike."""
    dyn, task, st, q0, v, points = ur5_section
    weight = 10.0
    fast = SectionSolver(dyn, task, st, cost=_cost(dyn)).trusted()
    plan = fast.solve(1.0, q0, v, points, trust_weight=weight)
    ref = SectionSolver(dyn, task, st, solver="dense", cost=_cost(dyn)).trusted()
    ref_plan = ref.solve(1.0, q0, v, points, trust_weight=weight)
    rows, lay, h = fast.rows["trust"], plan.layout, st.segment_s
    Y = points[0] - q0[None, :]
    for k in range(st.segments):
        for sigma in (0.0, 0.3 * h, 0.9 * h):
            z = plan.state(k * h + sigma)
            E = plan.error_vector(k * h + sigma, z)[rows]
            expected = weight * (z[lay.y0] - Y[k])
            scale = weight * (np.abs(z[lay.y0]) + np.abs(Y[k]))
            assert np.all(np.abs(E - expected) <= sum_bound(plan.basis.size + 2) * scale)
    for part in (lay.y0, lay.y1, lay.y2):
        zf, zr = plan.starts[:, part], ref_plan.starts[:, part]
        assert np.max(np.abs(zf - zr)) <= SAME_PLAN_TOL * np.max(np.abs(zr)), part


def test_trust_weight_holds_the_plan_at_its_points(ur5_section):
    """A zero trust weight leaves the plan as it is; a growing one brings it ever closer
    to its linearisation points (the consistency gap falls with every tenfold step, to
    under a quarter of the plain plan's at 1000 1/rad; measured 0.82 -> 0.078 rad)."""
    dyn, task, st, q0, v, points = ur5_section
    plain_solver = SectionSolver(dyn, task, st, cost=_cost(dyn))
    plain = plain_solver.solve(1.0, q0, v, points)
    trusted = plain_solver.trusted()
    zero = trusted.solve(1.0, q0, v, points, trust_weight=0.0)
    assert np.max(np.abs(zero.starts - plain.starts)) <= SAME_PLAN_TOL * np.max(
        np.abs(plain.starts)
    )
    gaps = [plain.consistency_gap] + [
        trusted.solve(1.0, q0, v, points, trust_weight=w).consistency_gap
        for w in (1.0, 10.0, 100.0, 1000.0)
    ]
    assert all(b < a for a, b in pairwise(gaps)), gaps
    assert gaps[-1] < 0.25 * gaps[0], gaps


def test_chain_gauss_newton_step_swings_back_and_the_trust_step_holds(tmp_path, monkeypatch):
    """On the 12-link chain (six motors, a 2-D task) a new plan leaves the points of a
    consistent previous plan; linearised again along it, the plan swings back to the
    points it left (a period-2 Gauss-Newton oscillation, the gap still above the
    tolerance), while the trust-region step keeps it within the tolerance. Every section
    of the run keeps a consistent plan."""
    problem = chain_problem(12, tmp_path)
    controller = registry.make_controller("vpc-multisegment", problem, MultiSegmentSettings())
    tol = controller.settings.consistency_tol_rad
    seen = {}

    def consistent_plan(solve, points_on, plan, points, *args):
        kept = original(solve, points_on, plan, points, *args)
        if args[-1] and plan.consistency_gap > tol and not seen:  # (trusted points)
            left = points_on(plan)[0]  # plan A's states, where Gauss-Newton goes next
            swung = solve(points_on(plan), 0.0)  # plan B
            seen.update(start=points[0], left=left, swung=swung, back=points_on(swung)[0],
                        kept=kept)  # fmt: skip
        return kept

    original = multisegment.consistent_plan
    monkeypatch.setattr(multisegment, "consistent_plan", consistent_plan)
    result = problem.simulate(controller, SimulationSettings(duration_s=0.2))
    assert result.summary()["status"] == "ok"
    assert seen, "no section left the points of a consistent previous plan"
    assert seen["swung"].consistency_gap > tol  # (the Gauss-Newton step does not converge)
    # Plan B's states are back nearer the points plan A left than to plan A's own:
    back = seen["back"]
    assert np.max(np.abs(back - seen["start"])) < 0.5 * np.max(np.abs(back - seen["left"]))
    assert seen["kept"].trust_steps >= 1
    assert seen["kept"].plan.consistency_gap <= tol
    assert controller.inconsistent_plans == 0


@pytest.mark.slow
@pytest.mark.parametrize("n_links", [11, 12])
def test_six_motor_chains_track_with_the_defaults(tmp_path, n_links):
    """The planar chains with six motors (f = 11, 12), which diverged with the defaults,
    track their half circle within 5 % of its radius, every plan consistent."""
    problem = chain_problem(n_links, tmp_path)
    controller = registry.make_controller("vpc-multisegment", problem, MultiSegmentSettings())
    result = problem.simulate(controller, SimulationSettings(duration_s=CHAIN_RUN_S))
    summary = result.summary()
    assert summary["status"] == "ok", summary["message"]
    assert summary["rms_error_m"] < CHAIN_RMS_BOUND_M, summary["rms_error_m"]
    assert controller.inconsistent_plans == 0
