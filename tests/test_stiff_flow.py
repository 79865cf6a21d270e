"""The stiff segments' flows (``stiff_flow``, ``stiff_expm``) against exact exponentials and
the paper's kernels, and the plans they give against the numpy reference."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from tolerances import solve_bound, sum_bound

from predictive_control import (
    HalfCircle,
    MultiSegmentSettings,
    PartitionedDynamics,
    TrackingTask,
    load_robot,
)
from predictive_control.model.planar_chain import alternating_chain, planar_chain_urdf
from predictive_control.solvers import compiled as kernels
from predictive_control.solvers.compiled.expm import MAX_TAYLOR_TERMS
from predictive_control.solvers.compiled.stiff_expm import expm_stiff
from predictive_control.solvers.compiled.stiff_flow import flows_direct
from predictive_control.solvers.multisegment import solve_multisegment

EXACT_DIGITS = 40
"""Digits of the reference exponentials (mpmath)."""


def chain_section(tmp_path, links: int, seed: int = 8):
    """A light planar chain (alternating passive joints) in motion and one section's
    linearisation points: (dynamics, task, settings, q, v, points)."""
    path = tmp_path / f"chain{links}.urdf"
    path.write_text(planar_chain_urdf(alternating_chain(links)))
    robot = load_robot(path)
    dyn = PartitionedDynamics(robot)
    rng = np.random.default_rng(seed)
    q = robot.neutral() + rng.uniform(-0.3, 0.3, robot.nv)
    start = dyn.tcp_position(q)
    task = TrackingTask(HalfCircle(center=(start[0] - 0.05, start[1]), radius=0.05))
    st = MultiSegmentSettings()
    K, f = st.segments, robot.nv
    v, a = rng.uniform(-1, 1, f), rng.uniform(-5, 5, f)
    points = (np.repeat(q[None], K, 0), np.repeat(v[None], K, 0), np.repeat(a[None], K, 0))
    return dyn, task, st, q, v, points


def balanced_error(E, exact, d):
    """|E - exact| / |exact| in the balanced coordinates diag(d)^-1 E diag(d) (Frobenius),
    where the entries, spanning ten decades, compare relatively."""
    scale = d[None, :] / d[:, None]
    return np.linalg.norm((E - exact) * scale) / np.linalg.norm(exact * scale)


def expm_exact(A: np.ndarray) -> np.ndarray:
    """e^A in 40-digit arithmetic, rounded to float: an independent reference."""
    mpmath = pytest.importorskip("mpmath")
    with mpmath.workdps(EXACT_DIGITS):
        return np.array(mpmath.expm(mpmath.matrix(A.tolist())).tolist(), dtype=float)


def test_stiff_exponential_equals_the_exact_one_with_fewer_squarings(tmp_path):
    """On the light 8-link chain (||h B||_1 ~ 2000, rho ~ 8) expm_stiff's exponential
    equals the 40-digit one as closely as expm_balanced's does (each within the rounding
    of its series and squarings, carried by the exponential's growth), with at most half
    its squarings."""
    dyn, task, st, q, v, points = chain_section(tmp_path, 8)
    plan = solve_multisegment(dyn, task, st, 0.0, q, v, points)
    h, d = st.segment_s, plan.balance
    for k in (0, plan.augmented.shape[0] - 1):
        A = plan.augmented[k]
        exact = expm_exact(h * A)
        E_new, s_new = expm_stiff(A, h, d)
        E_old, s_old = kernels.expm_balanced(A, h, d)
        growth = np.abs(exact * d[None, :] / d[:, None]).max()
        # MAX_TAYLOR_TERMS terms of N-long products, then s squarings of N-long products,
        # each relative error carried by the growth of the balanced exponential
        n = A.shape[0]
        tol = sum_bound((MAX_TAYLOR_TERMS + s_old) * n, growth)
        assert balanced_error(E_new, exact, d) < tol, k
        assert balanced_error(E_old, exact, d) < tol, k
        assert 0 < s_new <= s_old // 2, (s_new, s_old)


def test_stiff_exponential_of_a_normal_matrix_equals_scipy():
    """A matrix whose norm is its spectral radius (symmetric): expm_stiff equals scipy's
    expm to the rounding of its sums (no growth)."""
    rng = np.random.default_rng(4)
    X = rng.normal(size=(9, 9))
    A = 3.0 * (X + X.T)
    E, s = expm_stiff(A, 1.0, np.ones(9))
    assert s > 0
    ref = sla.expm(A)
    assert np.abs(E - ref).max() < sum_bound((MAX_TAYLOR_TERMS + s) * 9) * np.abs(ref).max()


def test_direct_flows_equal_the_paper_kernels_flows(tmp_path, arm):
    """flows_direct gives the flows of segment_flow_shifted (the kernels of the paper's
    method) to rounding: on the light 8-link chain, whose segments all need scaling (there
    by expm_stiff instead of the column-by-column series first), and on the benchmark arm,
    whose series converge (there the same arithmetic)."""
    dyn, task, st, q, v, points = chain_section(tmp_path, 8)
    chain = solve_multisegment(dyn, task, st, 0.0, q, v, points)
    bench, dyn_arm, task_arm = arm
    K, f = st.segments, dyn_arm.nv
    rng = np.random.default_rng(f)
    q_arm = bench.q0 + rng.uniform(-0.4, 0.4, f)
    v_arm, a_arm = rng.uniform(-0.5, 0.5, f), rng.uniform(-2, 2, f)
    arm_points = (np.repeat(q_arm[None], K, 0), np.repeat(v_arm[None], K, 0),
                  np.repeat(a_arm[None], K, 0))  # fmt: skip
    arm_plan = solve_multisegment(dyn_arm, task_arm, st, 2.0, q_arm, v_arm, arm_points)
    for plan, p in ((chain, dyn.n_constraints), (arm_plan, dyn_arm.n_constraints)):
        h, d, A = st.segment_s, plan.balance, plan.augmented
        f = (plan.nz - 2 * p) // 4
        phi0 = plan.starts[0, plan.nz :]
        stack = kernels.balanced_stack(A, h, d)
        new, steps_new = flows_direct(A, h, d, f, p, phi0, stack)
        old, steps_old = kernels.segment_flow_shifted(A, h, d, f, p, phi0, stack)
        cols = np.concatenate([d[: plan.nz], [1.0]])
        scale = cols[None, None, :] / d[None, :, None]
        growth = max(1.0, np.abs(old * scale).max())
        tol = sum_bound((MAX_TAYLOR_TERMS + steps_old.max()) * A.shape[1], growth)
        err = np.linalg.norm((new - old) * scale) / np.linalg.norm(old * scale)
        assert err < tol, (err, tol)
        assert np.all(steps_new <= steps_old)


@pytest.mark.parametrize("links", [5, 8])
def test_stiff_chain_plans_equal_the_previous_and_the_dense_ones(tmp_path, links):
    """The compiled plan of a light chain's section (stiff segments by flows_direct)
    equals the plan of the previous flows (the paper's entry _plan_section on the same
    coefficients, whose independent segments take segment_flow_shifted) and the numpy
    reference's (scipy's expm, dense LU): every segment's start state, relative to the
    largest, within the junction system's condition number (equilibrated, computed here:
    1e9-1e13 on these sections) x its size x eps."""
    from predictive_control.problem.linearisation import as_problem
    from predictive_control.solvers.compiled.section import _plan_section
    from predictive_control.solvers.multisegment import SectionSolver
    from predictive_control.solvers.reference import ReferenceSolve

    dyn, task, st, q, v, points = chain_section(tmp_path, links)
    solver = SectionSolver(dyn, task, st)
    arrays, lin = solver.linearisation.arrays(0.0, q, points)
    D, h, phi0, phih = solver._segment
    seg = kernels.SegmentData(D, h, phi0, phih, v, solver._thetas, lin.Y, solver._independent)
    new = kernels.plan_section(arrays, seg).starts
    previous = _plan_section(arrays, seg)[4]
    dense = solve_multisegment(dyn, task, st, 0.0, q, v, points, solver="dense").starts
    junction = ReferenceSolve(as_problem(arrays, lin, solver.linearisation, 0.0), dyn, st, v)
    A = junction.junction.A
    A = A / np.abs(A).max(axis=1)[:, None]
    A = A / np.abs(A).max(axis=0)[None, :]
    nz = solver.layout.size
    tol = solve_bound(np.linalg.cond(A), A.shape[0])
    for other in (previous, dense):
        err = np.abs(new[:, :nz] - other[:, :nz]).max() / np.abs(other[:, :nz]).max()
        assert err <= tol, (err, tol)
