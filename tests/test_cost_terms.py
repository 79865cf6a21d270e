"""The section cost's terms: linear models against finite differences, known answers,
static equilibrium, torque limits, and both solvers on every term."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from predictive_control import (
    MultiSegmentSettings,
    PartitionedDynamics,
    PassiveJoint,
    StraightLine,
    TrackingTask,
    load_robot,
)
from predictive_control.control.contract import ControllerBase
from predictive_control.control.multisegment import MultiSegmentController
from predictive_control.control.torque_limits import TorqueLimits
from predictive_control.errors import SettingsError
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.registry import suggest_fix
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.model.initial_state import equilibrium_configuration_at, static_sag
from predictive_control.model.planar_chain import PlanarChainSpec, planar_chain_urdf
from predictive_control.problem.costs import SectionCost, Weights
from predictive_control.problem.linearisation import SectionLinearisation
from predictive_control.sim.simulator import SimulationSettings, simulate
from predictive_control.solvers.multisegment import SectionSolver
from predictive_control.task.trajectory import HalfCircle

FD_STEP = 1e-6
"""Central-difference step [rad, rad/s, rad/s^2]."""
FD_TOL = 1e-6
"""Central differences of smooth Pinocchio functions: O(step^2) plus rounding / step,
relative to the largest entry."""
STATIC_TOL = 1e-10
"""Static equations balanced to rounding (relative to the gravity torques)."""
SAME_PLAN_TOL = 1e-7
"""Compiled and numpy solvers of one linear problem agree to rounding (relative)."""


def nonlinear_error(dyn, task, cost, q, v, a, q_ref, limit_w, target):
    """E(q, q', q'') of every cost term from plain Pinocchio calls, without the
    reference r_d (which enters the fitted terms only)."""
    robot, model, data = dyn.robot, dyn.model, dyn.model.createData()
    w = cost.weights
    pin.framesForwardKinematics(model, data, q)
    r = data.oMf[task.frame(dyn)].translation[task.axes]
    ID = pin.rnea(model, data, q, v, a) - robot.passive_torque(q, v)
    G = pin.computeGeneralizedGravity(model, data, q) - robot.passive_torque(q, 0 * v)
    rows = [-w.w_r * r, w.w_tau * dyn.torque_map @ (ID - (G if w.static_effort else 0))]
    if cost.has_posture:
        rows.append(cost.posture_weights * pin.difference(model, q_ref, q))
    if cost.has_velocity:
        rows.append(cost.velocity_weights * v)
    if cost.has_limits:
        rows.append(limit_w * (dyn.torque_map @ ID - target))
    return np.concatenate(rows)


def test_linear_models_match_finite_differences(ur5):
    """Every term's alpha, beta, gamma (tracking, static effort, posture, velocity, limit
    rows) equals the central difference of its nonlinear error in q'', q', q, and its
    constant part equals E minus the Jacobians times the point (Eqs. (20)-(21))."""
    _, dyn, q0 = ur5
    task = TrackingTask(HalfCircle(center=(0.3, 0.1, 0.3), radius=0.1, plane="xz"))
    weights = Weights(2000.0, 1.0, 0.7, 0.4, static_effort=True)
    cost = SectionCost.uniform(weights, dyn.nv, limit_weight=5.0)
    section = SectionLinearisation(dyn, task, cost, MultiSegmentSettings().basis.on(0.1), 1)
    rng = np.random.default_rng(3)
    q_ref = q0 + rng.uniform(-0.2, 0.2, 6)  # the section start: y measured from it
    q = q_ref + rng.uniform(-0.1, 0.1, 6)
    v, a = rng.uniform(-1, 1, 6), rng.uniform(-3, 3, 6)
    q_post = q0 - 0.1
    offset = pin.difference(dyn.model, q_post, q_ref)
    limit_w, target = np.array([[5.0, 0.0, 5.0, 0.0]]), np.array([[30.0, 0.0, -12.0, 0.0]])
    arrays, _ = section.arrays(0.5, q_ref, (q[None], v[None], a[None]), posture_offset=offset,
                                 limit_w=limit_w, limit_target=target)  # fmt: skip
    assert section.static_effort  # gravity loads the UR5's motors

    def E(dq=None, dv=None, da=None):
        qq = q if dq is None else pin.integrate(dyn.model, q, dq)
        vv, aa = v if dv is None else v + dv, a if da is None else a + da
        return nonlinear_error(dyn, task, cost, qq, vv, aa, q_post, limit_w[0], target[0])

    for coeff, arg in (
        (arrays.alpha_E[0], "da"),
        (arrays.beta_E[0], "dv"),
        (arrays.gamma_E[0], "dq"),
    ):
        fd = np.empty_like(coeff)
        for j in range(dyn.nv):
            e = np.zeros(dyn.nv)
            e[j] = FD_STEP
            fd[:, j] = (E(**{arg: e}) - E(**{arg: -e})) / (2 * FD_STEP)
        assert np.max(np.abs(coeff - fd)) <= FD_TOL * np.max(np.abs(coeff)), arg
    y = pin.difference(dyn.model, q_ref, q)
    linear = (
        arrays.alpha_E[0] @ a + arrays.beta_E[0] @ v + arrays.gamma_E[0] @ y + arrays.E_const[0]
    )
    assert np.max(np.abs(linear - E())) <= 1e-9 * np.max(np.abs(E()))


def null_space_start(tmp_path):
    """A fully actuated planar 3-link arm at q0, moving in its self-motion direction."""
    spec = PlanarChainSpec(name="chain", masses=(2.0, 1.5, 1.0), inertias=(0.05, 0.03, 0.02),
                           lengths=(0.6, 0.5, 0.4), tip_mass=1.0)  # fmt: skip
    path = tmp_path / "chain.urdf"
    path.write_text(planar_chain_urdf(spec))
    dyn = PartitionedDynamics(load_robot(path))
    q0 = np.array([0.3, 0.8, 0.6])
    null = np.linalg.svd(dyn.tcp_jacobian(q0)[:2])[2][-1]
    p = dyn.tcp_position(q0)[:2]
    hold = StraightLine(start=tuple(p), end=tuple(p + 1e-9), duration_s=1.0)
    return dyn, q0, 0.5 * null, hold


@pytest.mark.parametrize(("w_posture", "w_velocity"), [(None, None), (0.0, 0.0)])
def test_posture_term_holds_the_null_space(tmp_path, w_posture, w_velocity):
    """Known answer: a fully actuated 3-link planar arm (f = 3, l = 2) holding its TCP
    still, started with a self-motion of 0.5 rad/s. q0 is the only configuration with the
    TCP on the target and no posture cost, so with the default posture and velocity
    terms (a redundant arm: on) the arm returns to q0; without them nothing holds the
    null space and the self-motion carries the arm away."""
    dyn, q0, v0, hold = null_space_start(tmp_path)
    settings = MultiSegmentSettings(w_posture=w_posture, w_velocity=w_velocity)
    controller = MultiSegmentController(dyn, TrackingTask(hold), settings)
    result = simulate(dyn, controller, hold, q0, v0, SimulationSettings(duration_s=3.0))
    assert result.status == "ok"
    assert result.max_error() < 1e-5  # the TCP is held either way [m]
    drift = np.max(np.abs(result.q[-1] - q0))
    if w_posture is None:
        assert controller.cost.has_posture and controller.cost.has_velocity
        assert drift < 1e-4, drift
    else:
        assert drift > 0.1, drift


def test_static_torque_balances_the_static_equations(ur5):
    """tau_s(q) solves the actuated rows of M 0 + h(q, 0) = H tau_s (Eq. (1) at rest), and
    equals the actuated rows of Pinocchio's RNEA at zero velocity and acceleration minus
    the passive torque (an independent evaluation), at random configurations."""
    robot, dyn, _ = ur5
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 6)
        tau_s = dyn.static_torque(q)
        h = dyn.nonlinear_terms(q, np.zeros(6))
        scale = np.max(np.abs(h))
        assert np.max(np.abs(dyn.T_a @ h - dyn.H_a @ tau_s)) <= STATIC_TOL * scale
        rnea = pin.rnea(dyn.model, dyn.model.createData(), q, np.zeros(6), np.zeros(6))
        expected = (rnea - robot.passive_torque(q, np.zeros(6)))[robot.actuated_v]
        assert np.max(np.abs(tau_s - expected)) <= STATIC_TOL * scale


def test_static_force_derivative_matches_finite_differences(ur5):
    """d(g - tau_passive(q, 0))/dq of static_force_many equals central differences."""
    _, dyn, q0 = ur5
    G, dG = dyn.static_force_many(q0[None, :])
    # one RNEA pass stacked or not: the same operations on gravity torques of ~10 N m
    assert np.allclose(G[0], dyn.static_force(q0), rtol=0, atol=1e-12)
    fd = np.empty((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = FD_STEP
        fd[:, j] = (dyn.static_force(q0 + e) - dyn.static_force(q0 - e)) / (2 * FD_STEP)
    assert np.max(np.abs(dG[0] - fd)) <= FD_TOL * np.max(np.abs(fd))


def test_equilibrium_start_satisfies_the_static_equations(ur5):
    """Without q0 the start puts the TCP on the path's first point at rest in static
    equilibrium: the unactuated rows of Eq. (1) at rest vanish (the motors hold the rest
    with tau_s)."""
    robot, dyn, q0 = ur5
    start = dyn.tcp_position(q0)
    path = HalfCircle(center=tuple(start - [0.1, 0, 0]), radius=0.1, plane="xz")
    problem = TrackingProblem.from_source(robot).with_trajectory(path)
    scale = np.max(np.abs(dyn.static_force(problem.q0)))
    assert np.max(np.abs(dyn.static_imbalance(problem.q0))) <= STATIC_TOL * scale
    # the start search's own stopping tolerance on the TCP position (1e-10 m)
    assert np.linalg.norm(dyn.tcp_position(problem.q0) - start) < 1e-9
    assert "static equilibrium" in problem.start_note


def test_sag_and_balancing_rest_positions(ur5):
    """static_sag's rest positions make q an exact equilibrium (a robot rebuilt with
    them has no imbalance), and its first-order sag is that of the relaxed solve."""
    robot, dyn, q0 = ur5
    sag, rest = static_sag(dyn, q0)
    assert set(rest) == {"wrist_1_joint", "wrist_2_joint"}
    balanced = load_robot(
        "ur5",
        passive=[PassiveJoint(p.name, p.stiffness, p.damping, rest[p.name])
                 for p in robot.passive_joints],
        load_visuals=False,
    )  # fmt: skip
    dyn_b = PartitionedDynamics(balanced)
    assert np.max(np.abs(dyn_b.static_imbalance(q0))) <= STATIC_TOL * 50.0
    q_eq = equilibrium_configuration_at(dyn, dyn.tcp_position(q0), [0, 1, 2], start=q0)
    moved = pin.difference(dyn.model, q0, q_eq)[robot.passive_v]
    # The equilibrium moves the passive joints by about the predicted sag (the motors
    # re-position the rest of the arm to keep the TCP; first order in the sag).
    assert np.allclose(moved, sag, atol=0.1 * np.max(np.abs(sag)) + 1e-6)


class BoxProbe(ControllerBase):
    """Runs a controller and records the largest excess of its plans' torque over a box
    and of the torques it applies (the Controller contract; no open-loop fast path, so
    every applied torque passes through :meth:`torque`)."""

    def __init__(self, controller, box):
        self.controller, self.box = controller, box
        self.name = controller.name
        self.plan_excess, self.applied_excess = 0.0, 0.0

    def reset(self, t0, q, v):
        self.controller.reset(t0, q, v)

    def update(self, t, q, v, acceleration):
        self.controller.update(t, q, v, acceleration)
        over = np.abs(self.controller.plan.torque_samples()) - self.box
        self.plan_excess = max(self.plan_excess, float(np.max(over)))

    def torque(self, t, q, v):
        tau = self.controller.torque(t, q, v)
        self.applied_excess = max(self.applied_excess, float(np.max(np.abs(tau) - self.box)))
        return tau

    @property
    def section_times(self):
        return self.controller.section_times

    @property
    def solve_times(self):
        return self.controller.solve_times


def test_applied_torque_never_leaves_the_box():
    """With limits, the torque the controller applies stays inside the box at every RK4
    stage of a run that wants more (3DoF benchmark at 33 / 26 N m; unlimited, its plans
    ask for 36 / 28 N m), and the active set cuts the plans' own excess at least in half."""
    bench = load_benchmark("3dof")
    dyn = PartitionedDynamics(bench.robot)
    box = np.array([33.0, 26.0])
    probes = {}
    for label, limits in (("free", None), ("limited", {"A1": 33.0, "A2": 26.0})):
        st = MultiSegmentSettings(torque_limits=limits)
        controller = MultiSegmentController(dyn, TrackingTask(bench.trajectory), st)
        controller.solver.torque_model = True  # (the limited controller has it already)
        probes[label] = probe = BoxProbe(controller, box)
        result = simulate(dyn, probe, bench.trajectory, bench.q0,
                          settings=SimulationSettings(duration_s=3.0))  # fmt: skip
        assert result.status == "ok"
    assert probes["free"].applied_excess > 2.0
    assert probes["limited"].applied_excess <= 0.0
    assert probes["limited"].plan_excess < 0.5 * probes["free"].plan_excess


def test_torque_limits_come_from_the_file_and_overrides(ur5):
    """<limit effort> gives the motors' limits (UR5: 150 / 28 N m); an override replaces
    one; an override on a passive joint is refused with the motor-driven joints named."""
    robot, _, _ = ur5
    limits = TorqueLimits.of(robot)
    assert dict(zip(limits.joints, limits.upper)) == {
        "shoulder_pan_joint": 150.0, "shoulder_lift_joint": 150.0, "elbow_joint": 150.0,
        "wrist_3_joint": 28.0,
    }  # fmt: skip
    assert TorqueLimits.of(robot, {"elbow_joint": 40.0}).upper[2] == 40.0
    with pytest.raises(SettingsError, match=r"not a motor-driven joint .*shoulder_pan_joint"):
        TorqueLimits.of(robot, {"wrist_1_joint": 5.0})


def test_both_solvers_agree_with_every_term(ur5):
    """With posture, velocity, static effort and active limit rows, the compiled section
    equals the numpy reference (dense LU of the junction system)."""
    _, dyn, q0 = ur5
    task = TrackingTask(HalfCircle(center=tuple(dyn.tcp_position(q0) - [0.1, 0, 0]),
                                   radius=0.1, plane="xz"))  # fmt: skip
    st = MultiSegmentSettings(segments=4, horizon_s=0.2)
    weights = Weights(2000.0, 1.0, 1.0, 0.3, True, 0.01)
    cost = SectionCost.uniform(weights, dyn.nv, limit_weight=20.0)
    rng = np.random.default_rng(1)
    v = rng.uniform(-0.3, 0.3, 6)
    K = st.segments
    points = (np.tile(q0, (K, 1)), np.tile(v, (K, 1)), np.zeros((K, 6)))
    terms = dict(posture_offset=np.full(6, 0.05), limit_w=np.full((K, 4), 20.0),
                 limit_target=np.full((K, 4), 10.0))  # fmt: skip
    fast = SectionSolver(dyn, task, st, cost=cost).solve(1.0, q0, v, points, **terms)
    ref = SectionSolver(dyn, task, st, solver="dense", cost=cost).solve(1.0, q0, v, points, **terms)
    for part in (fast.layout.y0, fast.layout.y1, fast.layout.y2):
        zf, zr = fast.starts[:, part], ref.starts[:, part]
        assert np.max(np.abs(zf - zr)) <= SAME_PLAN_TOL * np.max(np.abs(zr)), part


def test_a_start_the_springs_cannot_hold_is_named(ur5):
    """A given q0 far from the springs' equilibrium (UR5 wrist_1 spring at rest 0 rad, the
    joint at -1.8 rad under gravity): the start note names the joint, its sag and the rest
    positions that would balance it; balance_springs applies them and the warning goes."""
    _, _, q0 = ur5
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot("ur5", passive=[PassiveJoint("wrist_1_joint", 20.0, 1.0, 0.0)],
                           load_visuals=False)  # fmt: skip
    dyn = PartitionedDynamics(robot)
    path = HalfCircle(center=tuple(dyn.tcp_position(q0) - [0.1, 0, 0]), radius=0.1, plane="xz")
    problem = TrackingProblem(robot, dyn).with_trajectory(path, q0=q0)
    sag = static_sag(dyn, q0)[0][0]
    assert abs(sag) > 0.5  # the spring pulls the joint 1.8 rad back
    assert f"wrist_1_joint would sag by about {abs(sag):.3f} rad" in problem.start_note
    assert "wrist_1_joint=" in problem.start_note
    # the warning is kept for a divergence's suggestion: the start first, then the settings
    (warning,) = problem.start_warnings
    assert warning in problem.start_note and "--balance-springs" in warning
    tip = suggest_fix(MultiSegmentSettings(), problem.start_warnings)
    assert tip.startswith(f"The start was flagged: {warning}.")
    assert tip.endswith(suggest_fix(MultiSegmentSettings()))
    # segments far longer than the defaults' 25 ms are named; no longer horizon is
    # offered where the horizon is long already
    long = suggest_fix(MultiSegmentSettings(horizon_s=1e9))
    assert "H / K = 6.25e+07 s" in long and "a longer horizon" not in long
    assert "a longer horizon" in suggest_fix(MultiSegmentSettings())
    assert "a longer horizon" not in suggest_fix(MultiSegmentSettings(horizon_s=2.0, segments=80))
    balanced = TrackingProblem(robot, dyn).with_trajectory(path, q0=q0, balance_springs=True)
    assert "WARNING" not in balanced.start_note
    assert balanced.start_warnings == ()
    # rest positions solved from k (q - q_rest) = g(q): rounding of N m torques
    assert np.max(np.abs(balanced.dynamics.static_imbalance(q0))) < 1e-9
