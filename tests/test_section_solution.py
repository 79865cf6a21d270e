"""The closed-form section solutions against independent references (paper Sec. 2.9)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from direct_transcription import direct_solve
from tolerances import flow_bound

from predictive_control import (
    HalfCircle,
    MultiSegmentSettings,
    PartitionedDynamics,
    TimeBasis,
    TrackingTask,
    load_robot,
)
from predictive_control.errors import SylvesterResonanceError
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.model.planar_chain import PlanarChainSpec, planar_chain_urdf
from predictive_control.problem.linearisation import Weights, linearise
from predictive_control.solvers.closed_form import SectionStart, solve_section
from predictive_control.solvers.multisegment import solve_multisegment

RESIDUAL_TOL = 1e-6
"""Relative residuals of the closed form: rounding plus central differences of z(s)."""
DIRECT_TOL = 2e-3
"""Relative agreement with the grid solve at h = 0.25 ms. The grid's error is first order
(the sum over interior nodes misses the free end's half interval), so halving h halves
the gap; that convergence is asserted separately."""
SAME_SOLUTION_TOL = 1e-7
"""Two exact solutions of one linear problem agree to rounding (relative)."""

H = 0.4


def state_at(bench, t=2.0):
    """A non-trivial measured state: the reference's configuration-ish plus motion."""
    q = bench.q0 + np.array([0.4, -0.3, 0.05])
    v = np.array([0.3, -0.2, 0.5])
    a = np.array([1.0, -0.5, 2.0])
    return t, q, v, a


def paper_section(dyn, task, x, weights=None, basis=None, **kw):
    weights, basis = weights or Weights(), basis or TimeBasis()
    t, q, v, a = x
    problem = linearise(dyn, task, weights, q, (q, v, a), t, basis.on(H))
    return problem, solve_section(problem, SectionStart(np.zeros(dyn.nv), v), H, **kw)


def test_section_satisfies_its_ode_and_boundary_conditions(arm3):
    """The paper's section solution satisfies Eq. (38), Eq. (48) and g = 0 (Eq. (27))."""
    bench, dyn, task = arm3
    _, sol = paper_section(dyn, task, state_at(bench))
    res = sol.residuals()
    assert res["ode"] < RESIDUAL_TOL, res
    # Eq. (48) solved by LU (cond ~1e4 on the 3DoF arm) and Eq. (43)'s Sylvester solve:
    # condition x n x eps ~ 1e-10; the 1e-9 / 1e-10 bounds leave that margin
    assert res["boundary"] < 1e-9, res
    assert res["constraint"] < 1e-9, res
    assert res["sylvester"] < 1e-10, res


def test_section_matches_direct_transcription(arm3):
    """The closed form equals a fine-grid direct least-squares solve of the same problem."""
    bench, dyn, task = arm3
    t, q, v, a = state_at(bench)
    problem, sol = paper_section(dyn, task, (t, q, v, a))
    gaps = []
    for n in (800, 1600):
        s, Y = direct_solve([problem], H, np.zeros(3), v, n)
        ours = np.array([sol.state(x)[sol.layout.y0] for x in s])
        gaps.append(np.max(np.abs(ours - Y)) / np.max(np.abs(ours)))
    assert gaps[1] < DIRECT_TOL, gaps
    assert gaps[1] < 0.6 * gaps[0], f"the grid solve does not converge to ours: {gaps}"


def test_same_weight_ratio_gives_same_motion(arm3):
    """Scaling w_r and w_tau together leaves the optimal motion unchanged (Sec. 3.5)."""
    bench, dyn, task = arm3
    x = state_at(bench)
    _, s1 = paper_section(dyn, task, x, Weights(2000.0, 1.0))
    _, s2 = paper_section(dyn, task, x, Weights(6000.0, 3.0))
    for s in np.linspace(0, H, 9):
        y1, y2 = s1.motion(s)[0], s2.motion(s)[0]
        assert np.allclose(y1, y2, rtol=SAME_SOLUTION_TOL, atol=1e-10), (s, y1, y2)


def test_dichotomy_equals_direct_exponential(arm3):
    """Mode splitting is a reparametrisation: same motion as e^{tA} c (Eq. (41))."""
    bench, dyn, task = arm3
    x = state_at(bench)
    _, s1 = paper_section(dyn, task, x, homogeneous="dichotomy")
    _, s2 = paper_section(dyn, task, x, homogeneous="direct")
    for s in np.linspace(0, H, 9):
        # the dichotomy's and the direct exponential's rounding, through the 3DoF
        # section's growth e^{H rho} ~ 1e4: 1e-16 x 1e4 x margin, relative
        assert np.allclose(s1.motion(s)[0], s2.motion(s)[0], rtol=1e-6, atol=1e-9)


def test_integrated_particular_solution_close_to_sylvester(arm3):
    """The numerically integrated particular solution (exact r_d) agrees with the fitted one
    to the accuracy of the quadratic fit of r_d over the horizon."""
    bench, dyn, task = arm3
    x = state_at(bench)
    _, s1 = paper_section(dyn, task, x, particular="sylvester")
    _, s2 = paper_section(dyn, task, x, particular="integration")
    y1 = np.array([s1.motion(s)[0] for s in np.linspace(0, H, 9)])
    y2 = np.array([s2.motion(s)[0] for s in np.linspace(0, H, 9)])
    assert np.max(np.abs(y1 - y2)) < 0.05 * np.max(np.abs(y1)) + 1e-3


def test_resonance_is_reported_with_a_suggestion(arm3):
    """A basis that resonates with A_fof raises SylvesterResonanceError naming a fix."""
    bench, dyn, task = arm3
    x = state_at(bench)
    t, q, v, a = x
    problem = linearise(dyn, task, Weights(), q, (q, v, a), t, TimeBasis().on(H))
    # Inject a basis whose derivative operator shares a nonzero eigenvalue with A_fof.
    from predictive_control.problem.euler_lagrange import EulerLagrangeSystem

    lam = np.linalg.eigvals(EulerLagrangeSystem(problem).A_fof)
    real = lam[np.abs(lam.imag) < 1e-9].real  # real eigenvalues: |imag| at rounding level
    rate = real[np.argmax(np.abs(real))]
    basis = problem.basis
    fake = type(basis).__new__(type(basis))
    fake.__dict__.update(basis.__dict__)
    fake.D = np.diag([0.0, rate, 0.0])
    bad = replace(problem, basis=fake, P_E=problem.P_E + 1.0, P_g=problem.P_g + 1.0)
    with pytest.raises(SylvesterResonanceError, match="basis"):
        solve_section(bad, SectionStart(np.zeros(3), v), H)


def multiseg(dyn, task, x, K, linearisation_points=None, solver="compiled", terminal=0.0):
    t, q, v, a = x
    st = MultiSegmentSettings(segments=K, horizon_s=H, terminal_weight_s=terminal)
    pts = linearisation_points or [(q, v, a)] * K
    return solve_multisegment(dyn, task, st, t, q, v, pts, solver=solver)


def test_one_segment_equals_paper_method(arm3):
    """K = 1 at the measured state reproduces the paper's section solution."""
    bench, dyn, task = arm3
    x = state_at(bench)
    _, paper = paper_section(dyn, task, x)
    plan = multiseg(dyn, task, x, 1)
    for s in np.linspace(0, H, 11):
        yp, _, ddyp = paper.motion(s)
        ym, _, ddym = plan.motion(s)
        scale = np.max(np.abs(ddyp)) + 1e-12
        assert np.max(np.abs(ddyp - ddym)) < SAME_SOLUTION_TOL * 10 * scale, s
        assert np.allclose(yp, ym, rtol=SAME_SOLUTION_TOL, atol=1e-10), s


def varied_points(bench, dyn, x, K):
    """Different linearisation points along a plausible motion (piecewise problem)."""
    _, q, v, a = x
    pts = []
    for k in range(K):
        s = (k + 0.5) * H / K
        pts.append((q + v * s + 0.5 * a * s**2, v + a * s, a))
    return pts


def test_multisegment_residuals_vanish(arm3):
    """The K = 8 plan satisfies segment ODEs, corner and end conditions (residuals ~ 0)."""
    bench, dyn, task = arm3
    x = state_at(bench)
    plan = multiseg(dyn, task, x, 8, varied_points(bench, dyn, x, 8))
    res = plan.residuals()
    for key in ("system", "corners", "end", "constraint"):
        assert res[key] < flow_bound(plan), res
    assert res["ode"] < RESIDUAL_TOL, res


def test_banded_solve_equals_dense(arm3):
    """Banded elimination of the junction system equals a dense LU solve (K = 4)."""
    bench, dyn, task = arm3
    x = state_at(bench)
    pts = varied_points(bench, dyn, x, 4)
    banded = multiseg(dyn, task, x, 4, pts)
    dense = multiseg(dyn, task, x, 4, pts, solver="dense")
    ss = np.linspace(0, H, 13)
    zb = np.array([banded.state(s) for s in ss])
    zd = np.array([dense.state(s) for s in ss])
    lay = banded.layout
    for part in (lay.y0, lay.y1, lay.y2, lay.y3):
        scale = np.max(np.abs(zd[:, part]))
        assert np.max(np.abs(zb[:, part] - zd[:, part])) < SAME_SOLUTION_TOL * scale


@pytest.mark.parametrize("terminal", [0.0, 0.01])
def test_multisegment_matches_direct_transcription(arm3, terminal):
    """The piecewise-linear plan, with or without the terminal cost, equals a fine-grid
    direct solve of the same problem."""
    bench, dyn, task = arm3
    x = state_at(bench)
    K = 4
    plan = multiseg(dyn, task, x, K, varied_points(bench, dyn, x, K), terminal=terminal)
    problems = [plan.system.problem.segment(k) for k in range(K)]
    s, Y = direct_solve(
        problems, H / K, np.zeros(3), x[2], 1600, terminal_weight_s=terminal, n_outputs=2
    )
    ours = np.array([plan.state(v)[plan.layout.y0] for v in s])
    assert np.max(np.abs(ours - Y)) / np.max(np.abs(ours)) < DIRECT_TOL


def write_chain(tmp_path, passive):
    spec = PlanarChainSpec(
        name="chain",
        masses=(2.0, 1.5, 1.0),
        inertias=(0.05, 0.03, 0.02),
        lengths=(0.6, 0.5, 0.4),
        tip_mass=1.0,
        passive=passive,
    )
    path = tmp_path / "chain.urdf"
    path.write_text(planar_chain_urdf(spec))
    return path


def test_fully_actuated_problem_has_no_multiplier(tmp_path):
    """m = f: the section problem has no constraint rows and still matches the grid solve."""
    robot = load_robot(write_chain(tmp_path, {}))
    dyn = PartitionedDynamics(robot)
    q, v, a = np.array([0.1, 0.5, 0.3]), np.array([0.2, -0.1, 0.3]), np.zeros(3)
    start = dyn.tcp_position(q)[:2]
    task = TrackingTask(HalfCircle(center=(start[0] - 0.3, start[1]), radius=0.3))
    problem = linearise(dyn, task, Weights(), q, (q, v, a), 1.0, TimeBasis().on(H))
    assert problem.p == 0
    sol = solve_section(problem, SectionStart(np.zeros(3), v), H)
    s, Y = direct_solve([problem], H, np.zeros(3), v, 1600)
    ours = np.array([sol.state(x)[sol.layout.y0] for x in s])
    assert np.max(np.abs(ours - Y)) / np.max(np.abs(ours)) < DIRECT_TOL


def test_redundant_actuation_gives_least_norm_torque(tmp_path):
    """Three motors of rank two: the plan's torque is the least-norm one realising it."""
    robot = load_robot(
        write_chain(tmp_path, {2: (5.0, 1.0)}),
        actuation_matrix=np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0]]),
    )
    dyn = PartitionedDynamics(robot)
    assert dyn.n_inputs == 3 and dyn.n_constraints == 1
    task = TrackingTask(HalfCircle(center=(0.8, 0.3), radius=0.3))
    q, v, a = np.array([0.1, 0.5, 0.0]), np.zeros(3), np.zeros(3)
    problem = linearise(dyn, task, Weights(), q, (q, v, a), 1.0, TimeBasis().on(H))
    sol = solve_section(problem, SectionStart(np.zeros(3), v), H)
    y, dy, ddy = sol.motion(0.05)
    tau = dyn.torque(q + y, dy, ddy)
    force = dyn.inverse_dynamics(q + y, dy, ddy)
    # projections of torques of ~10 N m: rounding of a few products, 1e-15 x 10 x margin
    assert np.allclose(robot.H @ tau, force - dyn.T_u.T @ (dyn.T_u @ force), atol=1e-9)
    assert np.allclose(tau, np.linalg.pinv(robot.H) @ (robot.H @ tau), atol=1e-9)


@pytest.mark.parametrize("n_outputs", [2, 3])
def test_outputs_and_actuators_may_differ(tmp_path, n_outputs):
    """l != m: one actuator and two or three outputs still give a consistent solution."""
    spec = PlanarChainSpec(
        name="acro",
        masses=(1.0, 1.0),
        inertias=(0.03, 0.03),
        lengths=(0.5, 0.5),
        tip_mass=0.5,
        passive={1: (8.0, 1.0)},
    )
    path = tmp_path / "acro.urdf"
    path.write_text(planar_chain_urdf(spec))
    robot = load_robot(path)
    dyn = PartitionedDynamics(robot)
    center = (0.6, 0.2) if n_outputs == 2 else (0.6, 0.2, 0.1)
    task = TrackingTask(HalfCircle(center=center, radius=0.2))
    assert task.dim == n_outputs and dyn.n_inputs == 1
    q, v, a = np.array([0.3, 0.4]), np.array([0.1, 0.0]), np.zeros(2)
    problem = linearise(dyn, task, Weights(), q, (q, v, a), 0.5, TimeBasis().on(H))
    sol = solve_section(problem, SectionStart(np.zeros(2), v), H)
    res = sol.residuals()
    assert res["boundary"] < 1e-9 and res["ode"] < RESIDUAL_TOL, res


def test_torque_rate_plan_matches_direct_transcription(arm3):
    """With a torque-rate penalty the multi-segment plan (torque as a variable, starting
    from a given torque) equals a grid solve of the same problem, motion and torque."""
    from direct_transcription import direct_solve_torque_rate

    bench, dyn, task = arm3
    t, q, v, a = state_at(bench)
    K, w_rate = 4, 0.02
    st = MultiSegmentSettings(segments=K, horizon_s=H, terminal_weight_s=0.0, w_torque_rate=w_rate)
    tau0 = np.array([3.0, -2.0])
    points = varied_points(bench, dyn, (t, q, v, a), K)
    plan = solve_multisegment(dyn, task, st, t, q, v, points, tau_start=tau0)
    res = plan.residuals()
    assert max(res["system"], res["corners"], res["end"], res["constraint"]) < flow_bound(plan), res
    assert np.allclose(plan.starts[0, plan.layout.tau], tau0)
    problems = [plan.system.problem.segment(k) for k in range(K)]
    s, Y, TAU = direct_solve_torque_rate(
        problems, dyn.robot.H, 1.0, w_rate, 2, H / K, v, tau0, 1600
    )
    Z = np.array([plan.state(x) for x in s])
    lay = plan.layout
    assert np.max(np.abs(Z[:, lay.y0] - Y)) / np.max(np.abs(Y)) < DIRECT_TOL
    assert np.max(np.abs(Z[:, lay.tau] - TAU)) / np.max(np.abs(TAU)) < 5 * DIRECT_TOL


COMPILED_PAPER_TOL = 1e-7
"""The compiled solve of the paper's section against the closed form (relative): both
exact, the closed form's Sylvester and dichotomy against exponentials on sub-intervals;
the start jerk y''' is the most sensitive quantity (the growing modes cancel there)."""


def moving_state(bench, t=2.0):
    """A non-trivial measured state of either benchmark arm."""
    f = bench.robot.nv
    rng = np.random.default_rng(f)
    return (t, bench.q0 + rng.uniform(-0.3, 0.3, f), rng.uniform(-0.3, 0.3, f),
            rng.uniform(-1.0, 1.0, f))  # fmt: skip


def test_compiled_paper_section_equals_the_closed_form(arm):
    """The paper's section problem solved by the compiled kernels on sub-intervals of the
    horizon (one linearisation, forcing moved along the basis) has the closed form's
    motion over the whole horizon, and satisfies the reference equations."""
    from predictive_control.control.paper import PredictiveSettings, VariationalPredictiveController

    bench, dyn, task = arm
    t, q, v, a = moving_state(bench)
    plans = {}
    for solver in ("closed-form", "compiled"):
        ctrl = VariationalPredictiveController(dyn, task, PredictiveSettings(section_solver=solver))
        ctrl.reset(0.0, q, v)
        ctrl._plan(t, q, v, a)
        plans[solver] = ctrl.plan
    closed, compiled = plans["closed-form"], plans["compiled"]
    lay = compiled.layout
    for key in ("y0", "y1", "y2", "y3"):
        part = getattr(lay, key)
        want = np.array([closed.state(s)[part] for s in np.linspace(0, H, 9)])
        got = np.array([compiled.state(s)[part] for s in np.linspace(0, H, 9)])
        scale = np.max(np.abs(want)) + 1e-12
        assert np.max(np.abs(got - want)) < COMPILED_PAPER_TOL * scale, key
    res, bound = compiled.residuals(), flow_bound(compiled)
    for key in ("system", "corners", "end", "constraint"):
        assert res[key] < bound, (key, res, bound)


def test_sub_intervals_double_where_one_grows_too_much():
    """On the 4DoF arm e^{H A} grows by ~e^20: a solver told to start from one interval
    doubles it until a sub-interval grows by less than GROWTH_MAX, and then agrees with
    one started from four."""
    from predictive_control.control.paper import PredictiveSettings, VariationalPredictiveController
    from predictive_control.solvers.one_linearisation import GROWTH_MAX

    bench = load_benchmark("4dof")
    dyn, task = PartitionedDynamics(bench.robot), TrackingTask(bench.trajectory)
    t, q, v, a = moving_state(bench)
    plans = []
    for n in (1, 4):
        ctrl = VariationalPredictiveController(
            dyn, task, PredictiveSettings(section_solver="compiled", subintervals=n)
        )
        ctrl.reset(0.0, q, v)
        ctrl._plan(t, q, v, a)
        plans.append((ctrl.compiled.n, ctrl.plan))
    (n1, p1), (n4, p4) = plans
    assert n1 >= 2 and n4 == 4
    d = p1.balance
    unit = p1.flow[:, : p1.nz, : p1.nz] * d[None, None, : p1.nz] / d[None, : p1.nz, None]
    assert np.abs(unit).max() <= GROWTH_MAX
    z1, z4 = p1.starts[0, : p1.nz], p4.starts[0, : p4.nz]
    assert np.max(np.abs(z1 - z4)) < COMPILED_PAPER_TOL * np.max(np.abs(z4))


def test_compiled_paper_settings_are_checked():
    """Options that exist in the closed form only cannot be combined with the compiled
    solve (a settings error naming the alternative); 'auto' picks the closed form."""
    from predictive_control.control.paper import PredictiveSettings, VariationalPredictiveController
    from predictive_control.errors import SettingsError

    with pytest.raises(SettingsError, match="closed-form"):
        PredictiveSettings(section_solver="compiled", particular="integration")
    with pytest.raises(SettingsError, match="section_solver"):
        PredictiveSettings(section_solver="fast")
    with pytest.raises(SettingsError, match="subintervals"):
        PredictiveSettings(subintervals=0)
    bench = load_benchmark("3dof")
    dyn, task = PartitionedDynamics(bench.robot), TrackingTask(bench.trajectory)
    auto = VariationalPredictiveController(
        dyn, task, PredictiveSettings(torque_evaluation="linear", static_effort=False)
    )
    assert auto.compiled is None
    assert VariationalPredictiveController(dyn, task, PredictiveSettings()).compiled is not None
