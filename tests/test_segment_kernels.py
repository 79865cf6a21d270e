"""The compiled multi-segment kernels against scipy and the numpy reference modules."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from tolerances import flow_bound, sum_bound

from predictive_control import MultiSegmentSettings, PartitionedDynamics, TrackingTask
from predictive_control.control.multisegment import MultiSegmentController
from predictive_control.errors import SingularSystemError
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.sim.simulator import SimulationSettings, simulate
from predictive_control.solvers import compiled as kernels
from predictive_control.solvers.multisegment import solve_multisegment

SAME_SOLUTION_TOL = 1e-9
"""Two implementations of one exact solution agree to rounding (relative)."""
EXPM_TOL = 1e-11
"""Against scipy.linalg.expm (itself accurate to ~1e-13 relative on these matrices)."""


def balanced(F, d):
    """Norm of flows (K, N, nz + 1) in the balanced coordinates diag(d)^-1 F diag(d, 1):
    the entries of these matrices span ten decades, so only there is a relative error
    meaningful."""
    nz = F.shape[2] - 1
    cols = np.concatenate([d[:nz], [1.0]])
    return np.linalg.norm(F * cols[None, None, :] / d[None, :, None], axis=(1, 2))


def moving_points(bench, K, H, t=2.0):
    """A measured state and linearisation points along a plausible motion."""
    f = bench.robot.model.nv
    rng = np.random.default_rng(f)
    q = bench.q0 + rng.uniform(-0.4, 0.4, f)
    v, a = rng.uniform(-0.5, 0.5, f), rng.uniform(-2, 2, f)
    s = (np.arange(K) + 0.5) * H / K
    Q = q[None] + v[None] * s[:, None] + 0.5 * a[None] * s[:, None] ** 2
    return t, q, v, (Q, v[None] + a[None] * s[:, None], np.repeat(a[None], K, axis=0))


@pytest.mark.parametrize(("K", "H", "terminal"), [(4, 0.4, 0.0), (16, 0.4, 0.01), (32, 0.8, 0.01)])
def test_compiled_plan_equals_numpy_reference(arm, K, H, terminal):
    """Linear models, Euler-Lagrange matrices, flows and the junction solve of the kernels
    give the plan of the numpy modules (dense LU of the whole junction system). (K = 1 is
    compared with the paper's method in test_section_solution.py: one 0.4 s exponential of
    the 4DoF arm grows by e^20 and no two implementations agree to rounding there.)"""
    bench, dyn, task = arm
    st = MultiSegmentSettings(segments=K, horizon_s=H, terminal_weight_s=terminal)
    t, q, v, points = moving_points(bench, K, H)
    fast = solve_multisegment(dyn, task, st, t, q, v, points)
    ref = solve_multisegment(dyn, task, st, t, q, v, points, solver="dense")
    scale = np.abs(ref.augmented).max(axis=(1, 2), keepdims=True)
    assert np.max(np.abs(fast.augmented - ref.augmented) / scale) < SAME_SOLUTION_TOL
    for part in (fast.layout.y0, fast.layout.y1, fast.layout.y2, fast.layout.y3):
        zf, zr = fast.starts[:, part], ref.starts[:, part]
        assert np.max(np.abs(zf - zr)) <= SAME_SOLUTION_TOL * 1e2 * np.max(np.abs(zr)), part
    res = fast.residuals()  # the kernels' solution in the reference equations
    for key in ("system", "corners", "end", "constraint"):
        assert res[key] < flow_bound(fast), res
    # The consistency gap: from the kernel, from the reference, and by hand from the plan.
    mids = fast.states_in_segments(0.5 * fast.segment_s)[:, fast.layout.y0]
    by_hand = np.max(np.abs(q[None] + mids - points[0]))
    assert by_hand > 1e-3  # the points are not on the plan: the check has something to see
    assert abs(fast.consistency_gap - by_hand) <= 1e-9 * by_hand
    assert abs(ref.consistency_gap - by_hand) <= 1e-6 * by_hand


def expm_exact(A: np.ndarray) -> np.ndarray:
    """e^A in 40-digit arithmetic (mpmath), rounded to float: an independent reference."""
    mpmath = pytest.importorskip("mpmath")
    with mpmath.workdps(40):
        return np.array(mpmath.expm(mpmath.matrix(A.tolist())).tolist(), dtype=float)


def flow_of(E: np.ndarray, nz: int, phi0: np.ndarray) -> np.ndarray:
    """The flow block [E[:, :nz], E[:, nz:] phi0] of a full exponential."""
    return np.concatenate([E[..., :nz], E[..., nz:] @ phi0[:, None]], axis=-1)


def test_flows_equal_the_exact_exponential(arm):
    """The flows e^{h [[A, P], [0, D]]} [I, 0; 0, phi(0)] of the batched series and of
    scaling and squaring equal the exact ones to rounding (scipy's expm, unbalanced Pade
    with ~15 squarings, is further off), and so do the states within the segments."""
    bench, dyn, task = arm
    K = 16
    st = MultiSegmentSettings(segments=K, horizon_s=0.4)
    t, q, v, points = moving_points(bench, K, 0.4)
    plan = solve_multisegment(dyn, task, st, t, q, v, points)
    h, nz, d = st.segment_s, plan.nz, plan.balance
    phi0 = plan.starts[0, nz:]
    stack = kernels.balanced_stack(plan.augmented, h, d)
    F, _ = kernels.segment_flow_batched(plan.augmented, h, d, nz, phi0, stack)
    F_scaled, _ = kernels.segment_flow(plan.augmented, h, d, nz, phi0)
    for k in (0, 7, 15):
        exact = flow_of(expm_exact(h * plan.augmented[k]), nz, phi0)
        for flow in (F[k], F_scaled[k]):
            ours = balanced((flow - exact)[None], d)[0] / balanced(exact[None], d)[0]
            assert ours < EXPM_TOL, (k, ours)
        scipy_err = flow_of(sla.expm(h * plan.augmented[k]), nz, phi0) - exact
        assert balanced(scipy_err[None], d)[0] >= balanced((F[k] - exact)[None], d)[0]
    thetas = np.array([0.5, 0.7])
    W = kernels.states_within(plan.augmented, plan.starts, h, d, thetas)
    for m, theta in enumerate(thetas):
        for k in (0, 15):
            want = expm_exact(theta * h * plan.augmented[k]) @ plan.starts[k]
            err = np.linalg.norm((W[m, k] - want) / d) / np.linalg.norm(want / d)
            assert err < EXPM_TOL, (theta, k, err)


def test_long_segment_is_scaled_and_squared(arm):
    """One 0.4 s segment (K = 1): scaled and squared, and still exact."""
    bench, dyn, task = arm
    st = MultiSegmentSettings(segments=1, horizon_s=0.4)
    t, q, v, points = moving_points(bench, 1, 0.4)
    plan = solve_multisegment(dyn, task, st, t, q, v, points)
    nz, d, A = plan.nz, plan.balance, plan.augmented[0]
    phi0 = plan.starts[0, nz:]
    F, steps = kernels.segment_flow(plan.augmented, 0.4, d, nz, phi0)
    assert steps[0] > 0
    exact = flow_of(expm_exact(0.4 * A), nz, phi0)
    assert balanced((F[0] - exact)[None], d)[0] < 1e-9 * balanced(exact[None], d)[0]
    # One state: its error is bounded by the conditioning of e^{sigma A} w (on the 4DoF
    # arm the plan cancels modes growing like e^{18}), in balanced coordinates.
    w = plan.starts[0]
    E = expm_exact(0.37 * A)
    want = E @ w
    cond = np.linalg.norm(E * d[None, :] / d[:, None], 2) * np.linalg.norm(w / d)
    got = kernels.propagate(A, w, 0.37, d)
    assert np.linalg.norm((got - want) / d) < 1e-13 * cond


def test_stiff_matrix_is_scaled_and_squared():
    """An augmented matrix whose series would need far more than 30 terms is scaled and
    squared and still matches scipy."""
    rng = np.random.default_rng(3)
    A = np.zeros((6, 6))
    A[:5, :] = rng.normal(size=(5, 6)) * 8.0  # [[A, P], [0, D]] with D = 0 (phi = 1)
    d = kernels.balance(A)
    F, steps = kernels.segment_flow(A[None], 1.0, d, 5, np.ones(1))
    assert steps[0] > 0
    E = sla.expm(A)
    ref = np.concatenate([E[:, :5], E[:, 5:] @ np.ones((1, 1))], axis=1)
    assert np.max(np.abs(F[0] - ref)) < EXPM_TOL * np.max(np.abs(ref))


CHAIN_TOL = sum_bound(20)
"""The chained propagation against step-by-step :func:`propagate` (the same arithmetic:
equal up to the compiler's freedom to vectorise a sum of nz <= 20 products differently;
relative, balanced)."""


@pytest.mark.parametrize("stiff", [False, True])
def test_propagation_chain_equals_single_steps(arm, stiff):
    """propagate_chain's rows are the chain of propagate calls, each from the one before
    (the plan's stage states), also where the series needs the whole exponential."""
    bench, dyn, task = arm
    if stiff:  # a series that needs > MAX_VECTOR_TERMS terms: scaling and squaring
        rng = np.random.default_rng(5)
        A = np.zeros((6, 6))
        A[:5, :] = rng.normal(size=(5, 6)) * 8.0
        A[:5, :5] -= 30.0 * np.eye(5)  # decaying: no overflow over the chain
        w, step, d = rng.normal(size=6), 1.0, kernels.balance(A)
    else:
        st = MultiSegmentSettings()
        t, q, v, points = moving_points(bench, st.segments, st.horizon_s)
        plan = solve_multisegment(dyn, task, st, t, q, v, points)
        A, w, step, d = plan.augmented[0], plan.starts[0], 5e-4, plan.balance
    chain = kernels.propagate_chain(A, w, step, d, 12)
    assert np.array_equal(chain[0], w)
    single = w
    for row in chain[1:]:
        single = kernels.propagate(A, single, step, d)
        scale = np.linalg.norm(single / d)
        assert np.linalg.norm((row - single) / d) <= CHAIN_TOL * scale
    if stiff:  # the series cancels (terms >> the sum), so the exponential served it
        E = sla.expm(step * A)
        B = step * A * d[None, :] / d[:, None]
        term, biggest = w / d, 0.0
        for j in range(1, 80):
            term = B @ term / j
            biggest = max(biggest, np.linalg.norm(term))
        assert biggest > kernels.expm.TAYLOR_GROWTH_MAX * np.linalg.norm(E @ w / d)
        assert np.linalg.norm(chain[1] - E @ w) < EXPM_TOL * np.linalg.norm(E @ w)


def test_balance_is_an_exact_similarity():
    """The balancing diagonal is made of powers of two and shrinks the 1-norm."""
    A = np.array([[1.0, 1e6, 0.0], [1e-6, 2.0, 3e5], [0.0, 1e-5, 3.0]])
    d = kernels.balance(A)
    assert np.all(np.log2(d) == np.round(np.log2(d)))
    B = A * d[None, :] / d[:, None]
    assert np.abs(B).sum(axis=0).max() < 1e-3 * np.abs(A).sum(axis=0).max()
    assert np.allclose(np.sort(np.linalg.eigvals(B).real), np.sort(np.linalg.eigvals(A).real))


def test_states_from_the_series_equal_propagation(arm):
    """Mid-segment states taken from the flow's own series equal a separate propagation."""
    bench, dyn, task = arm
    st = MultiSegmentSettings(segments=16, horizon_s=0.4)
    t, q, v, points = moving_points(bench, 16, 0.4)
    plan = solve_multisegment(dyn, task, st, t, q, v, points)
    sigma = 0.5 * st.segment_s
    assert sigma in plan.states_at
    cached = plan.states_in_segments(sigma)
    direct = np.array([plan.state(k * st.segment_s + sigma) for k in range(16)])
    # the series' partial sums against the full propagation: the growth of half a
    # segment (e^{h rho / 2} < e^10) x nz x eps, relative
    assert np.max(np.abs(cached - direct)) < 1e-10 * np.max(np.abs(direct))


def test_singular_junction_system_is_reported():
    """Rows that vanish make the junction system singular: a toolkit error, no NaN."""
    K, nz, f = 2, 6, 1
    X = np.zeros((K, nz + 2 * f, nz))
    Y = np.zeros_like(X)
    b = np.ones((K, nz + 2 * f))
    rows = np.array([nz + 2 * f, nz - 2 * f])
    _, ok = kernels.solve_junctions(X, Y, b, rows)
    assert not ok

    bench = load_benchmark("3dof")
    dyn = PartitionedDynamics(bench.robot)
    task = TrackingTask(bench.trajectory)
    st = MultiSegmentSettings(segments=4, horizon_s=0.4)
    t, q, v, (Q, V, A) = moving_points(bench, 4, 0.4)
    with pytest.raises(SingularSystemError):
        solve_multisegment(dyn, task, st, t, q, v * np.nan, (Q, V, A))


def test_batched_kernels_equal_per_segment_ones(arm):
    """The kernels with the segment index innermost give the per-segment results."""
    bench, dyn, task = arm
    st = MultiSegmentSettings(segments=16, horizon_s=0.4)
    t, q, v, points = moving_points(bench, 16, 0.4)
    plan = solve_multisegment(dyn, task, st, t, q, v, points)
    h, nz, d, A = st.segment_s, plan.nz, plan.balance, plan.augmented
    phi0 = plan.starts[0, nz:]
    stack = kernels.balanced_stack(A, h, d)
    F1, _ = kernels.segment_flow(A, h, d, nz, phi0)
    F2, _ = kernels.segment_flow_batched(A, h, d, nz, phi0, stack)
    # the same series, its sums of nz products ordered differently per batch
    assert balanced(F1 - F2, d).max() < sum_bound(plan.nz) * balanced(F1, d).max()
    thetas = np.array([0.5, 0.7, 1.0])
    W1 = kernels.states_within(A, plan.starts, h, d, thetas)
    W2 = kernels.states_within_batched(A, plan.starts, h, d, thetas, stack)
    assert np.max(np.abs((W1 - W2) / d)) < sum_bound(plan.nz) * np.max(np.abs(W1 / d))


@pytest.mark.parametrize("links", [3, 12])
def test_stiff_and_large_chains_equal_the_reference(tmp_path, links):
    """A light planar chain (rho(h A) ~ 5: every segment's series needs scaling and
    squaring) and a large one (state size 63: solved by the numpy path) give the
    reference plan."""
    from predictive_control import HalfCircle, load_robot
    from predictive_control.model.planar_chain import alternating_chain, planar_chain_urdf

    path = tmp_path / "chain.urdf"
    path.write_text(planar_chain_urdf(alternating_chain(links)))
    robot = load_robot(path)
    dyn = PartitionedDynamics(robot)
    q = robot.neutral() + 0.1
    start = dyn.tcp_position(q)
    task = TrackingTask(HalfCircle(center=(start[0] - 0.05, start[1]), radius=0.05))
    st = MultiSegmentSettings()
    K, f = st.segments, robot.nv
    v = np.full(f, 0.1)
    points = (np.repeat(q[None], K, 0), np.repeat(v[None], K, 0), np.zeros((K, f)))
    fast = solve_multisegment(dyn, task, st, 0.0, q, v, points)
    ref = solve_multisegment(dyn, task, st, 0.0, q, v, points, solver="dense")
    if links == 3:
        _, steps = kernels.segment_flow(
            fast.augmented, st.segment_s, fast.balance, fast.nz, fast.starts[0, fast.nz :]
        )
        assert np.all(steps > 0)
    # (f = 12: banded against dense LU of a system with cond ~1e10)
    tol = 1e-7 if links == 3 else 1e-5
    if links == 3:  # the flows from the shift structure, unscaled, equal the exponentials
        h, d, f, p = st.segment_s, fast.balance, dyn.nv, dyn.n_constraints
        phi0 = fast.starts[0, fast.nz :]
        stack = kernels.balanced_stack(fast.augmented, h, d)
        shifted, steps = kernels.segment_flow_shifted(fast.augmented, h, d, f, p, phi0, stack)
        scaled, _ = kernels.segment_flow(fast.augmented, h, d, fast.nz, phi0)
        assert np.all(steps == 0)
        assert (balanced(shifted - scaled, d) / balanced(scaled, d)).max() < EXPM_TOL
    for part in (fast.layout.y0, fast.layout.y1, fast.layout.y2):
        zf, zr = fast.starts[:, part], ref.starts[:, part]
        assert np.max(np.abs(zf - zr)) <= tol * np.max(np.abs(zr)), part


def test_kernels_are_cached_after_a_solve(arm):
    """After a section has been solved, numba's cache holds the kernels (later imports
    load them instead of compiling), and the controller's warning stays off."""
    bench, dyn, task = arm
    st = MultiSegmentSettings(segments=4, horizon_s=0.4)
    t, q, v, points = moving_points(bench, 4, 0.4)
    solve_multisegment(dyn, task, st, t, q, v, points)
    assert kernels.compiled_here()


def test_load_kernels_compiles_what_a_run_calls():
    """The command line's warm-up leaves every entry point a run calls compiled, with the
    argument types of a run (a later call with them adds no signature)."""
    from predictive_control.control import observer
    from predictive_control.control.paper import VariationalPredictiveController
    from predictive_control.experiments.warmup import load_kernels
    from predictive_control.model import dynamics, stacked_model
    from predictive_control.problem import costs, linearisation
    from predictive_control.sim import step_kernels
    from predictive_control.solvers import multisegment_plan, one_linearisation
    from predictive_control.task import trajectory

    load_kernels()
    entries = [
        kernels.section._plan_multisegment, kernels.section._plan_torque_rate_section,
        kernels.states_in_segments, kernels.propagate,
        kernels.balance, stacked_model.copy_blocks, trajectory._circle_positions,
        linearisation._linear_models, dynamics._generalised_force, dynamics._motor_torques,
        kernels.propagate_chain, step_kernels.stage_state, step_kernels.stage_force,
        step_kernels.rk4_update, step_kernels.rk4_update_finite,
        step_kernels.log_step, step_kernels.finite_state, one_linearisation._plan,
        step_kernels.open_loop_start, step_kernels.open_loop_stage, step_kernels.open_loop_update,
        dynamics._point_blocks,
        kernels.torque_samples, observer._window_fit, observer._record,
        multisegment_plan._chain_points, multisegment_plan._split_states,
        costs.add_joint_limit_rows, costs.add_trust_rows,
    ]  # fmt: skip
    assert all(len(f.signatures) >= 1 for f in entries), [f.__name__ for f in entries]
    before = [len(f.signatures) for f in entries]
    bench = load_benchmark("3dof")
    dyn, task = PartitionedDynamics(bench.robot), TrackingTask(bench.trajectory)
    st = MultiSegmentSettings()
    rate = MultiSegmentSettings(w_torque_rate=0.003)  # (the compiled torque-rate path)
    for controller in (MultiSegmentController(dyn, task, st),
                       MultiSegmentController(dyn, task, rate),
                       VariationalPredictiveController(dyn, task)):  # fmt: skip
        result = simulate(
            dyn, controller, bench.trajectory, bench.q0,
            settings=SimulationSettings(duration_s=0.05),
        )  # fmt: skip
        assert result.status == "ok"
    assert [len(f.signatures) for f in entries] == before


SHIFTED_TOL = sum_bound(20, growth=5.0)
"""The flows from the few summed columns and the shift structure against the series on
every column (balanced, relative): the derived columns carry the summed ones' rounding
(sums of nz <= 20 products) times the cancellation seen on the benchmark arms (up to ~5;
the guard admits 100, tested separately)."""


def shifted_flows(bench, dyn, task):
    """The shifted-series flows of a moving section at H = 0.4 s, K = 16, with what they
    were computed from: (flows, squarings, A, h, nz, d, phi0, stack)."""
    st = MultiSegmentSettings(segments=16, horizon_s=0.4)
    t, q, v, points = moving_points(bench, 16, 0.4)
    plan = solve_multisegment(dyn, task, st, t, q, v, points)
    h, nz, d, A = st.segment_s, plan.nz, plan.balance, plan.augmented
    phi0 = plan.starts[0, nz:]
    stack = kernels.balanced_stack(A, h, d)
    shifted, steps = kernels.segment_flow_shifted(A, h, d, dyn.nv, dyn.n_constraints, phi0, stack)
    return shifted, steps, A, h, nz, d, phi0, stack


def test_shifted_flows_equal_the_exact_exponential(arm):
    """The flows from f + p + 1 summed columns and the shift structure of Eq. (39) equal
    the exact exponential (40-digit) and the series summed on every column."""
    shifted, steps, A, h, nz, d, phi0, stack = shifted_flows(*arm)
    every_column, _ = kernels.segment_flow_batched(A, h, d, nz, phi0, stack)
    assert np.all(steps == 0)  # no segment needed scaling: the shifted path was taken
    diff = balanced(shifted - every_column, d) / balanced(every_column, d)
    assert diff.max() < SHIFTED_TOL, diff.max()
    for k in (0, 15):
        exact = flow_of(expm_exact(h * A[k]), nz, phi0)
        err = balanced((shifted[k] - exact)[None], d)[0] / balanced(exact[None], d)[0]
        assert err < EXPM_TOL, (k, err)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_series_stopped_on_their_tail_equal_the_exact_exponential(name):
    """The spatial arms' series need 17-25 terms (rho(h A) ~ 1 and ~ 2.6); they stop on
    the predicted tail of their terms (one term early): the flows still equal the exact
    exponential (40-digit), as tightly as those of the benchmark arms (EXPM_TOL)."""
    import warnings

    from predictive_control.experiments.suites import arm_suite

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bench = arm_suite()[name].build()
    shifted, steps, A, h, nz, d, phi0, _ = shifted_flows(bench, bench.dynamics, bench.task)
    assert np.all(steps == 0)  # the shifted series, not scaling and squaring
    exact = flow_of(expm_exact(h * A[0]), nz, phi0)
    err = balanced((shifted[0] - exact)[None], d)[0] / balanced(exact[None], d)[0]
    assert err < EXPM_TOL, err


def test_shared_flow_equals_the_flows_of_the_sub_intervals(arm):
    """Sub-intervals of one linearisation (forcing P e^{kh D}) have one matrix moved along
    the basis: the flows from segment 0's series equal those of every sub-interval."""
    from predictive_control.control.paper import PredictiveSettings, VariationalPredictiveController

    bench, dyn, task = arm
    ctrl = VariationalPredictiveController(dyn, task, PredictiveSettings(section_solver="compiled"))
    t, q, _, (Q, V, Acc) = moving_points(bench, 1, 0.4)
    solver = ctrl.compiled
    arrays = solver.sub_arrays(solver.linearisation.arrays(t, q, (Q, V, Acc))[0], 4)
    h, phih, _, phi_starts, _ = solver.split(4)
    A = kernels.euler_lagrange(
        arrays.alpha_E,
        arrays.beta_E,
        arrays.gamma_E,
        arrays.P_E,
        arrays.alpha_g,
        arrays.beta_g,
        arrays.gamma_g,
        arrays.P_g,
        solver.basis.D,
    )[0]
    f, p = dyn.nv, dyn.n_constraints
    nz = 4 * f + 2 * p
    d = kernels.balance(A[0])
    shared, _ = kernels.shared_segment_flow(A, h, d, f, p, phi_starts, phih)
    each, _ = kernels.segment_flow(A, h, d, nz, solver.basis.values(0.0))
    diff = balanced(shared - each, d) / balanced(each, d)
    # the same series moved along the basis: nz-long sums reordered, through the
    # derivation's cancellation (bounded by DERIVATION_GROWTH_MAX = 100)
    assert diff.max() < sum_bound(nz, growth=100.0), diff.max()


def test_blocked_elimination_equals_the_plain_one(arm):
    """The junction system eliminated in panels gives the solution of the column-by-column
    elimination (the same pivots; rounding of a system with cond ~1e8-1e10 apart)."""
    bench, dyn, task = arm
    st = MultiSegmentSettings(segments=16, horizon_s=0.4)
    t, q, v, points = moving_points(bench, 16, 0.4)
    plan = solve_multisegment(dyn, task, st, t, q, v, points)
    f, p = dyn.nv, dyn.n_constraints
    A = plan.augmented
    _, R, C, _, _ = kernels.euler_lagrange(*_arrays_of(plan, dyn, task, st, t, q, points))
    phi0, phih = plan.basis.values(0.0), plan.basis.values(st.segment_s)
    none = (np.zeros((1, f)), np.zeros((1, phi0.size)))
    X, Y, b, rows = kernels.junction_blocks(plan.flow, R, C, phi0, phih, v, f, p, *none)
    Z1, ok1 = kernels.solve_junctions(X.copy(), Y.copy(), b.copy(), rows)
    Z2, ok2 = kernels.solve_junctions_blocked(X.copy(), Y.copy(), b.copy(), rows)
    assert ok1 and ok2
    scale = np.abs(Z1).max(axis=0)
    # two elimination orders of one system whose condition after equilibration is
    # ~1e6-1e8 (see SOLVE_TOL of test_compiled_stages): condition x n x eps
    assert np.max(np.abs(Z1 - Z2) / scale) < 1e-8
    assert A.shape[0] == 16


def _arrays_of(plan, dyn, task, st, t, q, points):
    """The Euler-Lagrange kernel's arguments of a section."""
    from predictive_control.solvers.multisegment import SectionSolver

    solver = SectionSolver(dyn, task, st)
    arrays, _ = solver.linearisation.arrays(t, q, points)
    return (
        arrays.alpha_E,
        arrays.beta_E,
        arrays.gamma_E,
        arrays.P_E,
        arrays.alpha_g,
        arrays.beta_g,
        arrays.gamma_g,
        arrays.P_g,
        solver.basis.D,
    )


def test_torque_samples_equal_the_linear_model(arm):
    """The compiled torque samples are T_m (M y'' + D_v y' + D_q y + c) at the segments'
    starts, middles and ends (written out in numpy here)."""
    bench, dyn, task = arm
    st = MultiSegmentSettings(segments=8, horizon_s=0.4)
    t, q, v, points = moving_points(bench, 8, 0.4)
    from predictive_control.solvers.multisegment import SectionSolver

    plan = SectionSolver(dyn, task, st, torque_model=True).solve(t, q, v, points)
    model, lay, nz = plan.torque_model, plan.layout, plan.nz
    got = plan.torque_samples()
    mids = kernels.states_in_segments(
        plan.augmented, plan.starts, np.full(8, 0.5 * st.segment_s), plan.balance
    )
    for s, Z in enumerate((plan.starts[:, :nz], mids[:, :nz], plan.ends()[:, :nz])):
        rows = (np.einsum("kij,kj->ki", model.mass, Z[:, lay.y2])
                + np.einsum("kij,kj->ki", model.d_dv, Z[:, lay.y1])
                + np.einsum("kij,kj->ki", model.d_dq, Z[:, lay.y0]) + model.constant)  # fmt: skip
        want = rows @ model.torque_map.T
        # the torque model's sums against einsum: nz products through the torque's
        # cancellation (inertial against spring terms, up to ~1e4 here), relative
        assert np.allclose(got[:, s], want, rtol=1e-10, atol=1e-10 * np.abs(want).max())


def test_segment_ends_are_the_flows_applied_to_the_starts(arm):
    """A plan's ends w_k(h) (a compiled loop, computed once) are Phi_k w_k(0) + gamma_k of
    its flows (numpy's product here), row by row to the rounding of an nz-term sum."""
    bench, dyn, task = arm
    st = MultiSegmentSettings(segments=8, horizon_s=0.4)
    t, q, v, points = moving_points(bench, 8, 0.4)
    from predictive_control.solvers.multisegment import SectionSolver

    plan = SectionSolver(dyn, task, st).solve(t, q, v, points)
    nz = plan.nz
    terms = plan.flow[:, :, :nz] * plan.starts[:, None, :nz]
    want = terms.sum(axis=2) + plan.flow[:, :, nz]
    scale = np.abs(terms).sum(axis=2) + np.abs(plan.flow[:, :, nz])  # no cancellation: 1
    got = plan.ends()
    assert got is plan.ends()  # computed once
    assert np.all(np.abs(got - want) <= sum_bound(nz + 1) * scale)


def test_derived_columns_that_cancel_are_summed_instead(tmp_path):
    """On a light 8-link chain in motion the derivation of the columns cancels (by far more
    than DERIVATION_GROWTH_MAX on some segments: a few digits lost); those segments are
    summed column by column, and every flow equals the scaled and squared exponential."""
    from predictive_control import HalfCircle, load_robot
    from predictive_control.model.planar_chain import alternating_chain, planar_chain_urdf
    from predictive_control.solvers.compiled import shift_flow

    path = tmp_path / "chain8.urdf"
    path.write_text(planar_chain_urdf(alternating_chain(8)))
    robot = load_robot(path)
    dyn = PartitionedDynamics(robot)
    rng = np.random.default_rng(8)
    q = robot.neutral() + rng.uniform(-0.3, 0.3, robot.nv)
    start = dyn.tcp_position(q)
    task = TrackingTask(HalfCircle(center=(start[0] - 0.05, start[1]), radius=0.05))
    st = MultiSegmentSettings()
    K, f = st.segments, robot.nv
    v, a = rng.uniform(-1, 1, f), rng.uniform(-5, 5, f)
    points = (np.repeat(q[None], K, 0), np.repeat(v[None], K, 0), np.repeat(a[None], K, 0))
    plan = solve_multisegment(dyn, task, st, 0.0, q, v, points)
    h, d, A, p = st.segment_s, plan.balance, plan.augmented, dyn.n_constraints
    phi0 = plan.starts[0, plan.nz :]
    F, _, growth = shift_flow.flows_shifted(
        A, h, d, f, p, phi0[None], kernels.balanced_stack(A, h, d)
    )
    assert growth.max() > shift_flow.DERIVATION_GROWTH_MAX
    scaled, _ = kernels.segment_flow(A, h, d, plan.nz, phi0)
    # summed where the derivation cancels: the flows' own rounding through their growth
    # (above DERIVATION_GROWTH_MAX = 100): 30 terms x nz x eps x 1e3, relative
    assert (balanced(F - scaled, d) / balanced(scaled, d)).max() < 1e-10
