"""``affine_terms="plan"``: the linear models' constant terms along a predicted motion
(:mod:`predictive_control.problem.plan_offsets`), checked against Pinocchio's nonlinear
rows and against the points' own Taylor constants."""

from __future__ import annotations

import numpy as np
import pytest
from tolerances import sum_bound

from predictive_control import MultiSegmentSettings
from predictive_control.errors import SettingsError
from predictive_control.experiments import registry, suites
from predictive_control.problem.basis import TimeBasis
from predictive_control.problem.plan_offsets import PlanSamples, SampleGrid
from predictive_control.sim.simulator import SimulationSettings

H_S = 0.1
"""Segment length of the section checks [s] (one segment: the flexible benchmark's)."""
SHIFT_S = 0.005
"""The application interval the sample grid is a fraction of [s]."""


@pytest.fixture(scope="module")
def flexible():
    """The flexible-arm benchmark problem (c = 0.5 N m s/rad)."""
    return suites.flexible_suite()["flexible c=0.5"].build()


def _section(problem, order: int = 4):
    """A one-segment section's linearisation (the poly``order`` basis on H_S) and grid."""
    settings = MultiSegmentSettings(
        horizon_s=H_S, segments=1, segment_solver="dichotomy", basis=TimeBasis(order=order)
    )
    controller = registry.make_controller("vpc-multisegment", problem, settings)
    section = controller.solver.linearisation
    return section, SampleGrid(section.basis, 1, SHIFT_S)


def _motion(problem, s):
    """A smooth motion away from the start (q, q', q'' at times s [s]): each joint moves
    by up to 0.2 rad along a cubic in s / H_S."""
    q0 = np.asarray(problem.q0, dtype=float)
    f = q0.size
    c = np.linspace(0.1, 0.2, f) * np.where(np.arange(f) % 2, -1.0, 1.0)
    x = np.asarray(s)[:, None] / H_S
    Q = q0 + c * (x + 0.5 * x**2 - x**3)
    V = c * (1.0 + x - 3.0 * x**2) / H_S
    A = c * (1.0 - 6.0 * x) / H_S**2
    return Q, V, A


def _rows_error(problem, section, arrays, points, q_ref, s):
    """max |linear model - nonlinear rows| of the tracking, effort and constraint rows
    along :func:`_motion` at times s (section start t = 0), relative to the rows'
    magnitude."""
    dyn = problem.dynamics
    Q, V, A = _motion(problem, s)
    Y = Q - q_ref
    phi = section.basis.values(s)  # (len(s), n)
    # The reference as the models hold it (its basis fit at the fit nodes, Eqs. (22)-(23)):
    # both models share that fit, whose error is not what this compares.
    basis = section.basis
    nodes = np.asarray(section.task.trajectory.position(basis.fit_times))
    r_d = phi @ (basis.fit_matrix.T @ nodes)
    frame = section.frame_id
    axes = np.array(section.task.axes)
    w_r, w_tau = section.cost.weights.w_r, section.cost.weights.w_tau
    worst, scale = 0.0, 0.0
    for i in range(s.size):
        E = (arrays.alpha_E[0] @ A[i] + arrays.beta_E[0] @ V[i] + arrays.gamma_E[0] @ Y[i]
             + arrays.P_E[0] @ phi[i])  # fmt: skip
        g = (arrays.alpha_g[0] @ A[i] + arrays.beta_g[0] @ V[i] + arrays.gamma_g[0] @ Y[i]
             + arrays.P_g[0] @ phi[i])  # fmt: skip
        ID = dyn.inverse_dynamics(Q[i], V[i], A[i])
        tracking = w_r * (r_d[i] - dyn.frame_position(Q[i], frame)[axes])
        exact = np.concatenate([tracking, w_tau * dyn.torque_map @ ID, dyn.T_u @ ID])
        model = np.concatenate([E[section.rows["tracking"]], E[section.rows["effort"]], g])
        worst = max(worst, float(np.max(np.abs(model - exact))))
        scale = max(scale, float(np.max(np.abs(exact))))
    return worst / scale


def _points_and_samples(problem, grid):
    """The section's point (the motion's middle) and the motion on the grid."""
    s_mid = np.array([0.5 * H_S])
    points = _motion(problem, s_mid)
    s = np.arange(grid.count) * grid.step_s
    return points, PlanSamples(*_motion(problem, s), grid)


def test_values_many_equals_one_point_at_a_time(flexible):
    """values_many's stacked pass gives M q'' + h and the frame position of every point
    as inverse_dynamics and frame_position do one point at a time (to rounding)."""
    dyn = flexible.dynamics
    rng = np.random.default_rng(3)
    Q, V, A = (rng.standard_normal((7, dyn.nv)) for _ in range(3))
    frame = flexible.task.frame(dyn)
    ID, R = dyn.values_many(Q, V, A, frame)
    ID_ref = np.array([dyn.inverse_dynamics(*x) for x in zip(Q, V, A)])
    R_ref = np.array([dyn.frame_position(q, frame) for q in Q])
    np.testing.assert_allclose(ID, ID_ref, rtol=0, atol=sum_bound(dyn.nv) * np.abs(ID_ref).max())
    np.testing.assert_allclose(R, R_ref, rtol=0, atol=sum_bound(dyn.nv))


def test_samples_at_the_point_leave_the_taylor_constants(flexible):
    """A 'motion' resting at the segment's point has no residual: the arrays equal the
    points' own (the compiled builder's Taylor constants) to rounding."""
    section, grid = _section(flexible)
    q_ref = np.asarray(flexible.q0, dtype=float)
    points, _ = _points_and_samples(flexible, grid)
    rest = PlanSamples(*(np.repeat(x, grid.count, axis=0) for x in points), grid)
    plain, _ = section.arrays(0.0, q_ref, points)
    along, _ = section.arrays(0.0, q_ref, points, plan_samples=rest)
    for name in ("P_E", "P_g", "terminal_P"):
        a, b = getattr(plain, name), getattr(along, name)
        np.testing.assert_allclose(b, a, rtol=0, atol=sum_bound(4 * flexible.dynamics.nv)
                                   * max(np.abs(a).max(), 1.0), err_msg=name)  # fmt: skip
    for name in ("alpha_E", "beta_E", "gamma_E", "alpha_g", "beta_g", "gamma_g"):
        assert np.array_equal(getattr(plain, name), getattr(along, name)), name


PLAN_GAIN_MIN = 1000.0
"""Along the motion the point's models err by the second-order Taylor remainder
(|x - x_k|^2, up to 0.2 rad away: 3.6 % of the rows); the plan's constants leave only the
basis' fit error of that remainder, a smooth function: on the poly6 basis measured 1.9e4
times smaller between the samples (poly2: 9x, poly4: 52x, poly8: 6e5x, the fit's
convergence); the bound leaves a factor of 19."""


def test_plan_constants_follow_the_nonlinear_rows(flexible):
    """Between the samples, the models with the plan's constants reproduce the nonlinear
    tracking, effort and constraint rows (Pinocchio) along the motion PLAN_GAIN_MIN times
    better than the point's Taylor models do (poly6 basis)."""
    section, grid = _section(flexible, order=6)
    q_ref = np.asarray(flexible.q0, dtype=float)
    points, samples = _points_and_samples(flexible, grid)
    plain, _ = section.arrays(0.0, q_ref, points)
    along, _ = section.arrays(0.0, q_ref, points, plan_samples=samples)
    s = (np.arange(grid.count - 1) + 0.37) * grid.step_s  # (between the samples)
    point_error = _rows_error(flexible, section, plain, points, q_ref, s)
    plan_error = _rows_error(flexible, section, along, points, q_ref, s)
    assert point_error > 1e-3  # (the motion leaves the point's models far behind)
    assert plan_error * PLAN_GAIN_MIN < point_error


def test_settings_refuse_what_plan_does_not_cover(flexible):
    """affine_terms takes "point" or "plan"; "plan" needs the previous plan's points, no
    torque-rate penalty, and a segment that a fraction of dt_apply_s divides."""
    with pytest.raises(SettingsError, match="affine_terms"):
        MultiSegmentSettings(affine_terms="planned")
    with pytest.raises(SettingsError, match="previous_plan"):
        MultiSegmentSettings(affine_terms="plan", linearisation="measured")
    with pytest.raises(SettingsError, match="torque-rate"):
        MultiSegmentSettings(affine_terms="plan", w_torque_rate=0.01)
    settings = MultiSegmentSettings(horizon_s=0.1, segments=1, dt_apply_s=0.0049,
                                    affine_terms="plan", segment_solver="dichotomy")  # fmt: skip
    with pytest.raises(SettingsError, match="multiple of dt_apply_s"):
        registry.make_controller("vpc-multisegment", flexible, settings)


CLOSED_LOOP_S = 0.5
"""Simulated time of the closed-loop check [s]."""
CLOSED_LOOP_GAIN_MIN = 5.0
"""RMS of the point's constants over the plan's on the flexible arm (H 0.1 s, K 1, poly4):
measured 21x over the first 0.5 s (0.0058 against 0.00027 mm); the bound leaves a factor
of 4."""


def test_plan_constants_track_the_flexible_arm_better(flexible):
    """In closed loop on the flexible arm (the suite's plant), one linearisation per
    section with the plan's constants tracks CLOSED_LOOP_GAIN_MIN times better than with
    the point's, at the same settings otherwise."""
    rms = {}
    for terms in ("point", "plan"):
        settings = MultiSegmentSettings(horizon_s=0.1, segments=1, segment_solver="dichotomy",
                                        basis=TimeBasis(order=4), affine_terms=terms)  # fmt: skip
        controller = registry.make_controller("vpc-multisegment", flexible, settings)
        summary = flexible.simulate(controller, SimulationSettings(duration_s=CLOSED_LOOP_S))
        summary = summary.summary()
        assert summary["status"] == "ok", terms
        rms[terms] = summary["rms_error_m"]
    assert rms["plan"] * CLOSED_LOOP_GAIN_MIN < rms["point"]


def test_plan_constants_follow_the_torque_limit_rows(flexible):
    """With a torque limit active on both motors, the penalty rows w_lim (tau_j - target)
    (docs: problem/costs.py) with the plan's constants reproduce the nonlinear rows along
    the motion PLAN_GAIN_MIN times better than the point's Taylor models (poly6 basis)."""
    dyn = flexible.dynamics
    names = dyn.robot.joint_names_by_velocity
    motors = [names[i] for i in dyn.robot.actuated_v]
    settings = MultiSegmentSettings(
        horizon_s=H_S, segments=1, segment_solver="dichotomy", basis=TimeBasis(order=6),
        torque_limits={name: 1.0 for name in motors},
    )  # fmt: skip
    controller = registry.make_controller("vpc-multisegment", flexible, settings)
    section = controller.limited_solver.linearisation
    rows = section.rows["limits"]
    grid = SampleGrid(section.basis, 1, SHIFT_S)
    q_ref = np.asarray(flexible.q0, dtype=float)
    points, samples = _points_and_samples(flexible, grid)
    m = len(motors)
    limit_w, target = np.full((1, m), 2.0), np.array([[0.5, -0.5]])
    kwargs = {"limit_w": limit_w, "limit_target": target}
    plain, _ = section.arrays(0.0, q_ref, points, **kwargs)
    along, _ = section.arrays(0.0, q_ref, points, plan_samples=samples, **kwargs)
    s = (np.arange(grid.count - 1) + 0.37) * grid.step_s
    Q, V, A = _motion(flexible, s)
    Y, phi = Q - q_ref, section.basis.values(s)
    exact = np.array([limit_w[0] * (dyn.torque_map @ dyn.inverse_dynamics(*x) - target[0])
                      for x in zip(Q, V, A)])  # fmt: skip
    error = {}
    for name, arrays in (("point", plain), ("plan", along)):
        model = np.array([(arrays.alpha_E[0] @ A[i] + arrays.beta_E[0] @ V[i]
                           + arrays.gamma_E[0] @ Y[i] + arrays.P_E[0] @ phi[i])[rows]
                          for i in range(s.size)])  # fmt: skip
        error[name] = np.abs(model - exact).max() / np.abs(exact).max()
    assert error["point"] > 1e-3
    assert error["plan"] * PLAN_GAIN_MIN < error["point"], error


def test_the_command_line_option_reaches_the_settings():
    """``--affine-terms plan`` sets the multi-segment settings' field; without it the
    default, "point", stays; another value is refused by the parser."""
    from predictive_control.cli import build_parser
    from predictive_control.cli.options import controller_settings

    parser = build_parser()
    given = parser.parse_args(["track", "planar_3dof", "--affine-terms", "plan"])
    assert controller_settings(given)["vpc-multisegment"].affine_terms == "plan"
    default = controller_settings(parser.parse_args(["track", "planar_3dof"]))
    assert default["vpc-multisegment"].affine_terms == "point"
    with pytest.raises(SystemExit):
        parser.parse_args(["track", "planar_3dof", "--affine-terms", "points"])
