"""The compiled dichotomy section solve (solvers/compiled/dichotomy.py) against its numpy
reference (solvers/dichotomy.py), stage by stage: (a) the LAPACK wrappers against scipy's
routines and their defining equations, (b) one segment's split and its Z(sigma) against
the numpy split of the same matrix, (c) the whole plan on the same section, (d) the stage
states' vector recursion against Z(j step) c."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from test_segment_kernels import moving_points
from tolerances import solve_bound, sum_bound

from predictive_control import MultiSegmentSettings, TrackingTask
from predictive_control.experiments import registry, suites
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.solvers.compiled import dichotomy as kernel
from predictive_control.solvers.compiled import lapack
from predictive_control.solvers.compiled_dichotomy import CompiledDichotomyPlan
from predictive_control.solvers.dichotomy import DichotomyPlan, SegmentBasis
from predictive_control.solvers.multisegment import SectionSolver, solve_multisegment

pytestmark = pytest.mark.quick

FLEXIBLE_SETTINGS = ((0.05, 1), (0.1, 4))
"""(H [s], K) of the flexible arm's sections compared: the suite's real-time settings
and 25 ms segments over 0.1 s."""


def badly_scaled(n: int, seed: int = 0) -> np.ndarray:
    """A random n x n matrix whose rows span six decades (as q and mu do)."""
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, n)) * np.logspace(-3, 3, n)[:, None]


def test_lapack_wrappers_solve_their_equations():
    """balance_scaling is scipy's matrix_balance (powers of two: exact); real_schur gives
    Q T Q^T = A with Q orthogonal and T quasi-triangular; reorder_schur puts the selected
    eigenvalues first and keeps the similarity; sylvester_triangular solves S11 Y - Y S22
    = C; solve_band solves the banded system: each to the rounding of its sums."""
    A = badly_scaled(30)
    n = A.shape[0]
    d = lapack.balance_scaling(A)
    _, (expected, _) = sla.matrix_balance(A, permute=False, separate=True)
    assert np.array_equal(d, expected)
    B = A / d[:, None] * d[None, :]
    T, Q, info = lapack.real_schur(B)
    assert info == 0
    size = np.abs(B).max()
    assert np.abs(Q @ T @ Q.T - B).max() < sum_bound(n * n) * size
    assert np.abs(Q.T @ Q - np.eye(n)).max() < sum_bound(n)
    assert not np.tril(T, -2).any()
    select = (np.diag(T) < 0.0).astype(np.int32)
    wanted = np.sort(np.linalg.eigvals(B).real[np.linalg.eigvals(B).real < 0.0])
    m, info = lapack.reorder_schur(T, Q, select)
    assert info == 0 and m == wanted.size
    assert np.abs(Q @ T @ Q.T - B).max() < sum_bound(n * n) * size
    lead = np.sort(np.linalg.eigvals(T[:m, :m]).real)
    assert np.abs(lead - wanted).max() < solve_bound(np.linalg.cond(B), n) * size
    S11, S12, S22 = (np.ascontiguousarray(x) for x in (T[:m, :m], T[:m, m:], T[m:, m:]))
    Y, info = lapack.sylvester_triangular(S11, S22, S12)
    assert info == 0
    scale = np.abs(S11) @ np.abs(Y) + np.abs(Y) @ np.abs(S22) + np.abs(S12)
    assert (np.abs(S11 @ Y - Y @ S22 - S12) / scale).max() < sum_bound(n)
    kl, ku = 3, 5
    M = np.triu(np.tril(badly_scaled(n, 1), ku), -kl) + 10 * np.eye(n)
    band = np.array([[M[i, j] if 0 <= (i := j + dd - ku) < n else 0.0 for j in range(n)]
                     for dd in range(kl + ku + 1)])  # fmt: skip
    b = np.arange(1.0, n + 1)
    x, info = lapack.solve_band(band, kl, ku, b)
    assert info == 0
    reference = np.linalg.solve(M, b)
    err = np.abs(x - reference).max() / np.abs(reference).max()
    assert err < solve_bound(np.linalg.cond(M), n)


@pytest.fixture(scope="module")
def flexible_sections():
    """The flexible arm's first section at each of FLEXIBLE_SETTINGS: (controller, the
    arguments of its solvers' solve), from the suite's c = 0.5 case."""
    problem = next(iter(suites.flexible_suite().values())).build()
    out = {}
    for horizon_s, segments in FLEXIBLE_SETTINGS:
        settings = MultiSegmentSettings(
            horizon_s=horizon_s, segments=segments, segment_solver="dichotomy"
        )
        controller = registry.make_controller("vpc-multisegment", problem, settings)
        q, v = problem.q0, problem.v0 + 0.1  # (moving: the plan is not zero)
        points = controller.linearisation_points(q, v, np.zeros_like(v))
        out[horizon_s, segments] = (controller, (0.0, q, v, points),
                                    controller.section_terms(q))  # fmt: skip
    return out


def solve_both(controller, args, terms) -> tuple[CompiledDichotomyPlan, DichotomyPlan]:
    """The same section by the compiled dichotomy and by its numpy reference."""
    plans = []
    for name in ("dichotomy", "dichotomy-numpy"):
        solver = SectionSolver(controller.dynamics, controller.task, controller.settings,
                               name, cost=controller.cost)  # fmt: skip
        plans.append(solver.solve(*args, **terms))
    return plans[0], plans[1]


def plan_bound(plan: DichotomyPlan) -> float:
    """Two paths' plans of one section differ by the rounding of their junction systems'
    inputs (Z_k at the segment ends: sums over the columns of the split, relative to the
    parametrisation's growth), amplified by the junction system's condition (after the
    solve's equilibration)."""
    A, _ = plan.reference.junction
    A = A / np.abs(A).max(axis=1, keepdims=True)
    A = A / np.abs(A).max(axis=0, keepdims=True)
    N = plan.c.shape[1]
    return solve_bound(np.linalg.cond(A), N) * max(plan.growth, 1.0)


def test_a_segment_split_is_the_numpy_split(flexible_sections):
    """On a flexible-arm segment (fast modes 15,000 1/s): the same S_1 size, the blocks'
    invariance B V = V S (balanced), and Z at the quarter points equal to the numpy
    SegmentBasis's on the same matrix, relative to each column's largest entry over the
    segment, to the rounding of sums carrying the parametrisation's growth."""
    controller, args, terms = flexible_sections[0.05, 1]
    plan, _ = solve_both(controller, args, terms)
    B, h = np.ascontiguousarray(plan.augmented[0]), plan.segment_s
    N = B.shape[0]
    V, S = np.zeros((N, N)), np.zeros((N, N))
    d, m, ok = kernel.segment_dichotomy(B, h, V, S)
    reference = SegmentBasis(B, h)
    assert ok and m == reference.solution.S1.shape[0] < N
    Bb = B / d[:, None] * d[None, :]
    residual = np.abs(Bb @ V - V @ S).max() / (np.abs(Bb).max() * np.abs(V).max())
    assert residual < sum_bound(N, reference.growth)
    quarters = np.empty((kernel.QUARTERS + 1, N, N))
    kernel._quarter_matrices(d, V, S, m, h, quarters)
    expected = np.array([reference.matrix(h if j == kernel.QUARTERS else j * 0.25 * h)
                         for j in range(kernel.QUARTERS + 1)])  # fmt: skip
    scale = np.abs(expected).max(axis=(0, 1))  # each column's largest entry over the segment
    err = (np.abs(quarters - expected) / scale).max(axis=(1, 2))
    assert (err < sum_bound(N * N, reference.growth)).all(), err


@pytest.mark.parametrize(("horizon_s", "segments"), FLEXIBLE_SETTINGS)
def test_the_flexible_arm_plan_is_the_numpy_plan(flexible_sections, horizon_s, segments):
    """The flexible arm's section: the compiled plan's y, y', y'' over the horizon, its
    states at the next section's points and its consistency gap equal the numpy plan's
    to :func:`plan_bound`."""
    compiled, numpy_plan = solve_both(*flexible_sections[horizon_s, segments])
    assert isinstance(compiled, CompiledDichotomyPlan)
    assert type(numpy_plan) is DichotomyPlan
    bound = plan_bound(numpy_plan)
    s = np.linspace(0.0, horizon_s, 41)
    za, zb = compiled.states(s), numpy_plan.states(s)
    for part in ("y0", "y1", "y2"):
        sl = getattr(compiled.layout, part)
        rel = np.abs(za[:, sl] - zb[:, sl]).max() / np.abs(zb[:, sl]).max()
        assert rel < bound, (part, rel, bound)
    for sigma, states in numpy_plan.states_at.items():
        rel = np.abs(compiled.states_at[sigma] - states).max() / np.abs(states).max()
        assert rel < bound, (sigma, rel, bound)
    y_scale = np.abs(zb[:, compiled.layout.y0]).max()
    assert abs(compiled.consistency_gap - numpy_plan.consistency_gap) < bound * y_scale


@pytest.mark.parametrize(("K", "H"), [(4, 0.4), (16, 0.4)])
def test_the_benchmark_plan_is_the_numpy_plan(K, H):
    """The 4DoF benchmark arm's section (no fast mode: some segments without a growing
    block): the compiled plan's y, y', y'' equal the numpy dichotomy's to
    :func:`plan_bound`, and its residuals in the reference equations are rounding."""
    bench = load_benchmark("4dof")
    st = MultiSegmentSettings(segments=K, horizon_s=H, segment_solver="dichotomy")
    t, q, v, points = moving_points(bench, K, H)
    task = TrackingTask(bench.trajectory)
    plans = [solve_multisegment(bench.dynamics, task, st, t, q, v, points, solver=name)
             for name in ("dichotomy", "dichotomy-numpy")]  # fmt: skip
    compiled, numpy_plan = plans
    assert isinstance(compiled, CompiledDichotomyPlan)
    bound = plan_bound(numpy_plan)
    s = np.linspace(0.0, H, 37)
    za, zb = compiled.states(s), numpy_plan.states(s)
    for part in ("y0", "y1", "y2"):
        sl = getattr(compiled.layout, part)
        rel = np.abs(za[:, sl] - zb[:, sl]).max() / np.abs(zb[:, sl]).max()
        assert rel < bound, (part, rel, bound)
    res = compiled.residuals()
    rounding = sum_bound(compiled.c.size, compiled.growth)
    for key in ("system", "corners", "end", "constraint"):
        assert res[key] < rounding, (key, res, rounding)


def test_the_stage_states_equal_the_direct_evaluation(flexible_sections):
    """The stage states' vector recursion (e^{step S_1} forward, e^{-step S_2} backward)
    gives Z(j step) c at every step of a segment whose growing modes reach e^{h rho} ~
    e^{780}, to the rounding of count products relative to the columns' scale."""
    controller, args, terms = flexible_sections[0.05, 1]
    plan, _ = solve_both(controller, args, terms)
    basis, c = plan.bases[0], plan.c[0]
    step, count = plan.segment_s / 20, 21
    chain = basis.states_chain(c, step, count)
    for j in (0, 7, 20):
        direct = basis.matrix(j * step)
        scale = (np.abs(direct) + np.abs(basis.matrix(basis.h))) @ np.abs(c)
        err = (np.abs(chain[j] - direct @ c) / scale).max()
        assert err < sum_bound(count * chain.shape[1], basis.growth), (j, err)


def test_a_schur_form_lapack_cannot_reorder_falls_back_to_the_numpy_plan(
    flexible_sections, monkeypatch
):
    """Where the compiled kernel reports SCHUR_FAILED (here forced: no input was found that
    makes LAPACK's reordering fail), the section solver returns the numpy dichotomy's plan
    of the same section, the very plan "dichotomy-numpy" gives (bit for bit)."""
    import predictive_control.solvers.compiled_dichotomy as module

    real = module.dichotomy_section
    status = kernel.DichotomySection._fields.index("status")
    calls = []

    def failing(*args):
        calls.append(1)
        out = list(real(*args))
        out[status] = kernel.SCHUR_FAILED
        return tuple(out)

    monkeypatch.setattr(module, "dichotomy_section", failing)
    fallback, numpy_plan = solve_both(*flexible_sections[0.05, 1])
    assert calls, "the compiled kernel was not asked"
    assert type(fallback) is DichotomyPlan and type(numpy_plan) is DichotomyPlan
    s = np.linspace(0.0, 0.05, 11)
    assert np.array_equal(fallback.states(s), numpy_plan.states(s))
