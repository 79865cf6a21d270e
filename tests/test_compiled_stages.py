"""The compiled section solve against the numpy reference, stage by stage, for the plain
variant and the torque-rate variant: (a) the first-order matrices A, P of every segment,
(b) the junction rows built from the boundary rows, (c) the junction solve (the segment
start states), (d) the whole plan. Each stage gets the same inputs on both paths, so each
tolerance is that stage's rounding, not the ones before it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla
from direct_transcription import direct_solve_torque_rate
from test_segment_kernels import moving_points
from tolerances import flow_bound, solve_bound, sum_bound

from predictive_control import MultiSegmentSettings
from predictive_control.errors import SettingsError
from predictive_control.problem.costs import SectionCost, Weights
from predictive_control.problem.euler_lagrange import BoundaryRows, EulerLagrangeSystem
from predictive_control.problem.linearisation import as_problem
from predictive_control.problem.torque_rate import TorqueRateSystem, state_rows
from predictive_control.solvers import compiled as kernels
from predictive_control.solvers.junction_system import assemble
from predictive_control.solvers.multisegment import SectionSolver


def matrix_tol(system, rate: bool) -> float:
    """A, P of a segment (relative to its largest entry): the KKT matrix A_ho (plain
    variant) or M (torque-rate variant) solved by Gaussian elimination against numpy's
    solve, so their condition x their size x eps (the bound: 2e-12 to 4e-10 on the
    benchmark arms; measured 3e-15 to 4e-13 on four code generations)."""
    K = system.problem.mass if rate else system.A_ho
    condition = max(float(np.linalg.cond(k)) for k in K)
    return solve_bound(condition, K.shape[-1])


ROWS_TOL = sum_bound(4)
"""Boundary rows: the same products of the same few numbers (relative): a reordered sum of
a handful of terms."""
JUNCTION_TOL = sum_bound(20)
"""Junction rows R_k Phi_k and their right-hand sides, relative to the same sums of
|terms|: sums of up to nz (<= 20 here) products in another order (the flows' entries span
ten decades and cancel in these sums, so the rows' own size is no scale for their
rounding)."""
SOLVE_TOL = 1e-9
"""The junction solve: block elimination against LAPACK's banded LU of the same system,
whose condition (~1e6-1e8 after equilibration) amplifies the rounding (relative)."""
PLAN_TOL = 1e-8
"""The whole plan (y, y', y'', tau at the segment starts and tau along the horizon),
relative: the compiled flows against scipy's expm, which errs by up to ~5e-12 in
balanced coordinates on these segments, times the junction system's condition."""
W_RATE = 0.01
"""Torque-rate weight w_d [s/(N m)] of these tests. Its modes grow like e^{h w_tau / w_d}
over a segment: e^2.5 here (K = 16, H = 0.4 s); at w_d = 1e-3 that is e^25 and neither
path keeps more than a few digits (the flows, exact to 1e-15, are then multiplied by
1e11)."""
TAU_START = {2: np.array([1.5, -0.8])}
"""The torque applied before the section [N m] (per number of motors)."""

COSTS = {
    "tracking": Weights(),
    "posture and velocity": Weights(w_posture=3.0, w_velocity=0.5),
}


def section(arm, K, weights=None, w_rate=0.0, terminal=0.01, H=0.4):
    """A section of a benchmark arm on both paths' inputs: (solver, its arguments
    (t, q, v, points), the section arrays, the point models, the numpy problem)."""
    bench, dyn, task = arm
    st = MultiSegmentSettings(segments=K, horizon_s=H, terminal_weight_s=terminal,
                              w_torque_rate=w_rate)  # fmt: skip
    weights = replace(Weights() if weights is None else weights, terminal_weight_s=terminal)
    cost = SectionCost.uniform(weights, dyn.nv)
    solver = SectionSolver(dyn, task, st, cost=cost)
    t, q, v, points = moving_points(bench, K, H)
    arrays, lin = solver.linearisation.arrays(t, q, points)
    return solver, (t, q, v, points), arrays, lin, as_problem(arrays, lin, solver.linearisation, t)


def rate_data(solver, lin, dyn) -> kernels.TorqueRateData:
    """The compiled torque-rate variant's data, as :class:`SectionSolver` gives it."""
    st = solver.settings
    return kernels.TorqueRateData(
        lin.M, lin.Dv, lin.Dq, np.ascontiguousarray(dyn.robot.H, dtype=float),
        state_rows(solver.rows), float(st.w_tau), float(st.w_torque_rate),
        TAU_START[dyn.n_inputs], np.ascontiguousarray(solver.basis.constant_coefficients),
    )  # fmt: skip


def compiled_system(solver, arrays, lin, dyn, rate: bool):
    """(aug, R, C) of the compiled kernel of either variant."""
    D = solver.basis.D
    if rate:
        aug, R, C, status, _ = kernels.torque_rate_system(
            arrays.beta_E,
            arrays.gamma_E,
            arrays.P_E,
            arrays.id_const,
            rate_data(solver, lin, dyn),
            D,
        )
    else:
        aug, R, C, status, _ = kernels.euler_lagrange(
            arrays.alpha_E,
            arrays.beta_E,
            arrays.gamma_E,
            arrays.P_E,
            arrays.alpha_g,
            arrays.beta_g,
            arrays.gamma_g,
            arrays.P_g,
            D,
        )
    assert status == kernels.OK
    return aug, R, C


def numpy_system(problem, dyn, solver, rate: bool):
    """The numpy reference system of either variant, and its boundary keys in the compiled
    kernel's row order."""
    if rate:
        st = solver.settings
        system = TorqueRateSystem(problem, dyn.robot.H, st.w_tau, st.w_torque_rate,
                                  state_rows(problem.rows))  # fmt: skip
        return system, system.boundary_keys
    return EulerLagrangeSystem(problem), ("y", "dy", "p1", "p0", "g", "dg")


def stacked_rows(system, keys):
    """The numpy boundary rows stacked in ``keys`` order: (R (K, nz, nz), C (K, nz, n))."""
    rows = system.boundary_rows()
    return (np.concatenate([rows.R[k] for k in keys], axis=1),
            np.concatenate([rows.C[k] for k in keys], axis=1))  # fmt: skip


def relative(a, b, axis=None) -> float:
    """max |a - b| / max |b| (over ``axis``, then the largest)."""
    scale = np.max(np.abs(b), axis=axis, keepdims=axis is not None)
    return float(np.max(np.abs(a - b) / np.maximum(scale, 1e-300)))


VARIANTS = [
    pytest.param(False, "tracking", id="plain"),
    pytest.param(True, "tracking", id="torque-rate"),
    pytest.param(True, "posture and velocity", id="torque-rate-posture-velocity"),
]


@pytest.mark.parametrize(("rate", "cost"), VARIANTS)
def test_first_order_matrices_equal_the_reference(arm, rate, cost):
    """(a) [[A_k, P_k], [0, D]] of every segment and the boundary rows (value = R z +
    C phi) of the compiled kernel equal the numpy reference's (Eqs. (36)-(40); the
    torque-rate variant of problem/torque_rate.py)."""
    solver, _, arrays, lin, problem = section(arm, 8, COSTS[cost], W_RATE if rate else 0.0)
    aug, R, C = compiled_system(solver, arrays, lin, arm[1], rate)
    system, keys = numpy_system(problem, arm[1], solver, rate)
    want = system.augmented()
    assert aug.shape == want.shape
    assert relative(aug, want, axis=(1, 2)) < matrix_tol(system, rate)
    R_np, C_np = stacked_rows(system, keys)
    assert relative(R, R_np, axis=(1, 2)) < ROWS_TOL
    assert relative(C, C_np, axis=(1, 2)) < ROWS_TOL
    if rate:  # the velocity rows enter lam'' and p0 (nonzero only with that term)
        lay = system.layout
        has_velocity = "velocity" in solver.rows
        assert (np.abs(aug[:, lay.lam1, lay.y2]).max() > 0) == has_velocity  # 2 b^T b


def junction_inputs(arm, rate, cost, K=8):
    """One section's junction system on both paths from the same inputs: numpy's flows
    (scipy's expm) and numpy's boundary rows. Returns (numpy JunctionSystem, the same
    assembled on magnitudes (:class:`Magnitudes`), compiled (X, Y, b, rows), nz, the
    number of start rows, the number of continuity rows)."""
    dyn = arm[1]
    solver, (_t, _q, v, _points), _arrays, _lin, problem = section(
        arm, K, COSTS[cost], W_RATE if rate else 0.0
    )
    system, keys = numpy_system(problem, dyn, solver, rate)
    h = solver.settings.segment_s
    T = sla.expm(h * system.augmented())
    phi0, phih = solver.basis.values(0.0), solver.basis.values(h)
    nz = system.layout.size
    flow = np.ascontiguousarray(np.concatenate([T[:, :, :nz], T[:, :, nz:] @ phi0[:, None]], 2))
    rows = system.boundary_rows()
    start = [np.zeros(dyn.nv), v] + ([TAU_START[dyn.n_inputs]] if rate else [])
    start_values = np.concatenate(start)
    R0 = np.vstack([rows.R[key][0] for key in system.start_keys])
    terminal = None
    if np.any(problem.terminal_c != 0):
        c_T, P_T = problem.terminal_c, problem.terminal_P
        terminal = (2 * c_T.T @ c_T @ rows.R["y"][K - 1], 2 * c_T.T @ P_T @ phih)
    J = assemble((R0, start_values), system, T, phi0, phih, terminal)
    # The sums of |terms|: with -|T| and -|phi(0)| every term of a row has one sign.
    J_abs = assemble((np.abs(R0), np.abs(start_values)), Magnitudes(system), -np.abs(T),
                     -np.abs(phi0), np.abs(phih),
                     None if terminal is None else tuple(np.abs(x) for x in terminal))  # fmt: skip
    R, C = (np.ascontiguousarray(x) for x in stacked_rows(system, keys))
    f, m = dyn.nv, dyn.n_inputs
    p = f + m if rate else dyn.n_constraints
    n_continuity = sum(rows.R[key].shape[1] for key in system.continuity_keys)
    blocks = kernels.junction_rows(flow, R, C, phi0, phih, start_values, n_continuity, f, p,
                                   problem.terminal_c, problem.terminal_P)  # fmt: skip
    return J, J_abs, blocks, nz, start_values.size, n_continuity


class Magnitudes:
    """A system with the absolute values of another's boundary rows: assembled with -|T|
    and -|phi(0)|, it gives minus the sums of |terms| of every junction row's entries and
    right-hand side (the scale of their rounding)."""

    def __init__(self, system):
        rows = system.boundary_rows()
        self._rows = BoundaryRows({k: np.abs(v) for k, v in rows.R.items()},
                                  {k: np.abs(v) for k, v in rows.C.items()})  # fmt: skip
        self.layout = system.layout
        for name in ("start_keys", "continuity_keys", "end_keys", "final_keys"):
            setattr(self, name, getattr(system, name))

    def boundary_rows(self) -> BoundaryRows:
        return self._rows


def dense_from_blocks(X, Y, b, rows, nz, n_start, n_continuity):
    """The compiled rows as one dense system in the numpy reference's row order (per
    junction the continuity rows before the end rows; the compiled kernel has them the
    other way round)."""
    K = X.shape[0]
    A, rhs = np.zeros((K * nz, K * nz)), np.zeros(K * nz)
    r = 0
    for k in range(K):
        order = np.arange(rows[k])
        if k < K - 1:
            first = n_start if k == 0 else 0
            end_rows = np.arange(first, first + nz - n_continuity)
            cont_rows = np.arange(first + nz - n_continuity, rows[k])
            order = np.concatenate([np.arange(first), cont_rows, end_rows])
        for i in order:
            A[r, k * nz : (k + 1) * nz] = X[k, i]
            if k < K - 1:
                A[r, (k + 1) * nz : (k + 2) * nz] = Y[k, i]
            rhs[r] = b[k, i]
            r += 1
    assert r == K * nz
    return A, rhs


@pytest.mark.parametrize(("rate", "cost"), VARIANTS)
def test_junction_rows_equal_the_assembled_system(arm, rate, cost):
    """(b) The compiled junction rows (start, continuity, end and final rows, with the
    terminal cost's gradient in p0) are the rows of numpy's assembled junction system."""
    J, J_abs, blocks, nz, n_start, n_continuity = junction_inputs(arm, rate, cost)
    A, b = dense_from_blocks(*blocks, nz, n_start, n_continuity)
    assert np.all(np.abs(A - J.A) <= JUNCTION_TOL * np.abs(J_abs.A))
    assert np.all(np.abs(b - J.b) <= JUNCTION_TOL * np.abs(J_abs.b))
    assert np.count_nonzero(A) > 0.9 * np.count_nonzero(J.A)
    assert J.lower == nz + n_start - 1  # the bandwidth the elimination relies on


@pytest.mark.parametrize(("rate", "cost"), VARIANTS)
def test_junction_solve_equals_banded_lu(arm, rate, cost):
    """(c) The compiled block elimination of the junction rows gives the segment start
    states of LAPACK's banded LU (and of a dense LU) of the same system."""
    J, _, (X, Y, b, rows), nz, _, _ = junction_inputs(arm, rate, cost)
    Z, ok = kernels.solve_junctions_blocked(X, Y, b, rows)
    assert ok
    K = X.shape[0]
    Z_banded = J.solve_banded().reshape(K, nz)
    Z_dense = J.solve_dense().reshape(K, nz)
    assert relative(Z, Z_banded, axis=0) < SOLVE_TOL
    assert relative(Z, Z_dense, axis=0) < SOLVE_TOL


@pytest.mark.parametrize("cost", list(COSTS))
@pytest.mark.parametrize("K", [8, 16])
def test_torque_rate_plan_compiled_equals_numpy(arm, K, cost):
    """(d) The torque-rate plan of the compiled path (SectionSolver's default) equals the
    numpy path's: the segment start states and the torque along the horizon; and the
    compiled plan satisfies the reference equations."""
    dyn = arm[1]
    tau0 = TAU_START[dyn.n_inputs]
    solver, args, *_ = section(arm, K, COSTS[cost], W_RATE)
    assert solver.solver == "compiled"
    cost_terms = solver.cost
    numpy_solver = SectionSolver(dyn, arm[2], solver.settings, "banded", cost=cost_terms)
    fast = solver.solve(*args, tau_start=tau0)
    ref = numpy_solver.solve(*args, tau_start=tau0)
    lay = fast.layout
    assert lay == ref.layout
    # the start condition tau(0) = tau0 out of the junction solve (cond ~1e6): 1e-12
    np.testing.assert_allclose(fast.starts[0, lay.tau], tau0, rtol=1e-12)
    for part in ("y0", "y1", "y2", "y3", "tau", "tau1"):
        sl = getattr(lay, part)
        assert relative(fast.starts[:, sl], ref.starts[:, sl]) < PLAN_TOL, part
    s = np.linspace(0.0, fast.horizon_s, 41)
    tau_fast, tau_ref = fast.states(s)[:, lay.tau], ref.states(s)[:, lay.tau]
    assert relative(tau_fast, tau_ref) < PLAN_TOL
    assert abs(fast.consistency_gap - ref.consistency_gap) <= PLAN_TOL * ref.consistency_gap
    res = fast.residuals()
    assert max(res["system"], res["corners"], res["end"], res["constraint"]) < flow_bound(fast), res


def test_torque_rate_with_posture_and_velocity_matches_direct_transcription(arm3):
    """The torque-rate variant's posture and velocity rows (new in its Euler-Lagrange
    equations and in p0) give the plan of a grid solve of the same problem, which knows
    nothing of Euler-Lagrange: motion and torque."""
    K = 4
    solver, (t, q, v, points), _arrays, _lin, problem = section(
        arm3, K, COSTS["posture and velocity"], 0.02, terminal=0.0
    )
    dyn = arm3[1]
    tau0 = TAU_START[dyn.n_inputs]
    plan = solver.solve(t, q, v, points, tau0)
    problems = [problem.segment(k) for k in range(K)]
    kept = state_rows(solver.rows)
    s, Y, TAU = direct_solve_torque_rate(
        problems, dyn.robot.H, 1.0, 0.02, 0, solver.settings.segment_s, v, tau0, 1600, kept
    )
    Z = plan.states(s)
    lay = plan.layout
    # the direct transcription's discretisation error at 1600 nodes (its O(h^2) error on
    # the motion, O(h) on the torque's kinks at the junctions), not rounding
    assert np.max(np.abs(Z[:, lay.y0] - Y)) / np.max(np.abs(Y)) < 2e-3
    assert np.max(np.abs(Z[:, lay.tau] - TAU)) / np.max(np.abs(TAU)) < 1e-2


def test_torque_rate_refuses_limits_and_static_effort(arm3):
    """The terms the torque-rate variant has no equations for are refused with a clear
    message (not silently dropped)."""
    _bench, dyn, task = arm3
    st = MultiSegmentSettings(segments=4, horizon_s=0.4, w_torque_rate=W_RATE)
    for weights, cost in ((Weights(static_effort=True), None), (Weights(), "limits")):
        c = SectionCost.uniform(weights, dyn.nv)
        if cost == "limits":
            c = replace(c, limit_weight=10.0)
        if not (c.has_limits or (weights.static_effort and dyn.static_force_varies)):
            continue
        with pytest.raises(SettingsError, match="torque-rate variant"):
            SectionSolver(dyn, task, st, cost=c)
