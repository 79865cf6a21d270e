"""The acados MPC peer: settings, availability, its casadi dynamics, its cost, a closed loop.

The first group runs everywhere (no acados needed). The casadi dynamics need the
``[acados]`` extra (it ships casadi); the OCP tests also compile solvers with the system's
C compiler (about 1-3 s each on first use, then cached). Without the extra they are
skipped with the reason.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pinocchio as pin
import pytest

from predictive_control import MultiSegmentSettings, PassiveJoint, load_robot
from predictive_control.errors import PredictiveControlError, SettingsError, UnsupportedModelError
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.peers import (
    AcadosMPCSettings,
    AcadosUnavailableError,
    PeerUnavailableError,
    acados_availability,
    shift_guess,
)
from predictive_control.experiments.peers.acados_settings import same_cost_as
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.planar_chain import alternating_chain, planar_chain_urdf
from predictive_control.sim.simulator import SimulationSettings

DYNAMICS_REL_TOL = 1e-10
"""The casadi ABA against Pinocchio's, relative to the largest |q''| (the issue's bound):
both are the same recursion in float64 in a different operation order, so they differ by
a few hundred roundings at most (measured <= 3e-15 on every robot here)."""
KINEMATICS_TOL_M = 1e-12
"""The casadi TCP position against Pinocchio's [m]: roundoff of a chain of <= 9 products."""
COST_REL_TOL = 1e-12
"""acados' cost of a trajectory against the sum written out: the same 41 terms summed in
another order (relative roundoff ~ 41 eps)."""
BOUND_TOL_NM = 1e-9
"""A plan's control may exceed a hard bound by this much [N m]: HPIPM's interior point
returns bounds met to ~1e-15 (measured); more would be a bound not imposed."""
SHORT_RUN_S = 0.5
TRACKING_RMS_M = 0.5e-3
"""RMS TCP error of the 0.5 s run, 40 x 10 ms nodes [m]: measured 0.197 mm; 2.5x margin
for solver details, not a change of behaviour (without tracking the error reaches
centimetres within 0.5 s)."""
BINDING_LIMITS_NM = {"A1": 6.0, "A2": 3.0}
"""Limits below the unlimited run's peaks over the first 0.5 s (7.4 / 3.8 N m): they bind."""
SAMPLES = 12
"""Random states per robot for the dynamics comparison."""

MIXED_URDF = """<robot name="mixed">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0.0 0.0 0.1" rpy="0.1 0.2 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <link name="l1"><inertial><origin xyz="0.1 0.02 -0.01" rpy="0.3 0.1 0"/><mass value="1.2"/>
    <inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.03" iyz="0.0005" izz="0.025"/>
  </inertial></link>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0.0 0.0" rpy="0 0.4 0"/><axis xyz="0.6 0.8 0"/>
    <limit lower="-0.5" upper="0.5" effort="50" velocity="1"/></joint>
  <link name="l2"><inertial><origin xyz="0.05 0 0"/><mass value="0.8"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.011"/></inertial></link>
  <joint name="weld" type="fixed"><parent link="l2"/><child link="l2b"/>
    <origin xyz="0.1 0.05 0" rpy="0.2 0 0.1"/></joint>
  <link name="l2b"><inertial><origin xyz="0 0.03 0.02"/><mass value="0.5"/>
    <inertia ixx="0.004" ixy="0.0002" ixz="0" iyy="0.005" iyz="0" izz="0.006"/></inertial></link>
  <joint name="j3" type="revolute"><parent link="l2b"/><child link="l3"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="0.3 -0.5 0.8124"/>
    <limit lower="-3" upper="3" effort="5" velocity="5"/></joint>
  <link name="l3"><inertial><origin xyz="0.1 0 0"/><mass value="0.4"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/></inertial></link>
  <joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tcp"/>
    <origin xyz="0.15 0.01 0.02"/></joint>
  <link name="tcp"/>
</robot>
"""
"""Revolute, prismatic, a fixed joint merged into its parent and a revolute joint about
an unaligned axis, with off-diagonal inertias: the joint kinds the casadi model covers."""

CONTINUOUS_URDF = """<robot name="wheel">
  <link name="base"/>
  <joint name="spin" type="continuous"><parent link="base"/><child link="wheel"/>
    <axis xyz="0 0 1"/></joint>
  <link name="wheel"><inertial><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
</robot>
"""


def _unavailable_reason() -> str | None:
    try:
        acados_availability.require_acados()
    except PeerUnavailableError as exc:
        return str(exc)
    return None


UNAVAILABLE = _unavailable_reason()
needs_acados = pytest.mark.skipif(UNAVAILABLE is not None, reason=str(UNAVAILABLE))


# -- everywhere -----------------------------------------------------------------------------
def test_missing_package_is_a_peer_unavailable_error(monkeypatch):
    """Without the package, require_acados raises AcadosUnavailableError (a
    PeerUnavailableError, exit code 10) naming the extra to install."""
    import importlib

    real = importlib.import_module

    def no_acados(name, *args):
        if name == "acados":
            raise ImportError("No module named 'acados'")
        return real(name, *args)

    acados_availability.require_acados.cache_clear()
    monkeypatch.setattr(importlib, "import_module", no_acados)
    try:
        with pytest.raises(AcadosUnavailableError, match=r"\[acados\] extra") as info:
            acados_availability.require_acados()
    finally:
        monkeypatch.undo()
        acados_availability.require_acados.cache_clear()
    assert isinstance(info.value, PeerUnavailableError)
    assert info.value.exit_code == 10 and "cannot be imported" in str(info.value)


def test_missing_compiler_is_named(monkeypatch):
    """Without a C compiler on PATH the peer is unavailable, and the message says so."""
    if importlib_missing("acados"):
        pytest.skip("the [acados] extra is not installed")
    acados_availability.require_acados.cache_clear()
    monkeypatch.setattr(acados_availability, "c_compiler", lambda: None)
    try:
        with pytest.raises(AcadosUnavailableError, match="no C compiler"):
            acados_availability.require_acados()
    finally:
        monkeypatch.undo()
        acados_availability.require_acados.cache_clear()


def importlib_missing(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is None


def test_cached_shift_equals_shift_guess():
    """The acados peer's shift with cached weights gives shift_guess's warm start bit for
    bit: whole, half and fractional shifts, and shifts beyond the horizon (held)."""
    from predictive_control.experiments.peers.warm_start import ShiftedGuess

    model = load_robot("planar_3dof").model
    rng = np.random.default_rng(5)
    for n_nodes in (1, 2, 40):
        xs, us = rng.random((n_nodes + 1, 6)), rng.random((n_nodes, 2))
        shifted = ShiftedGuess(n_nodes)
        for shift in (0.0, 0.3, 0.5, 1.0, 1.7, n_nodes - 0.5, n_nodes, n_nodes + 3.0):
            for ours, reference in zip(shifted(xs, us, shift), shift_guess(model, xs, us, shift)):
                assert np.array_equal(ours, reference), (n_nodes, shift)


def test_bad_settings_are_refused():
    """A horizon of no whole number of nodes, an unknown integrator, zero iterations, a
    shell character in the compiler flags and a negative limit fail when built."""
    with pytest.raises(SettingsError, match="whole number of nodes"):
        AcadosMPCSettings(horizon_s=0.405)
    with pytest.raises(SettingsError, match="integrator"):
        AcadosMPCSettings(integrator="rk2")
    with pytest.raises(SettingsError, match="iterations"):
        AcadosMPCSettings(iterations=0)
    with pytest.raises(SettingsError, match="compile_flags"):
        AcadosMPCSettings(compile_flags="-O2; rm -rf x")
    with pytest.raises(SettingsError, match="torque_limits"):
        AcadosMPCSettings(torque_limits={"A1": -1.0})


def test_same_cost_as_copies_our_cost_and_refuses_a_delay():
    """The peer takes our weights, horizon, re-planning, terminal weight, regularising
    terms and limits; a computation delay, which it does not model, is an error."""
    ours = MultiSegmentSettings(horizon_s=0.8, segments=32, torque_limits={"A1": 33.0})
    peer = same_cost_as(ours)
    assert (peer.w_r, peer.w_tau, peer.horizon_s) == (ours.w_r, ours.w_tau, 0.8)
    assert peer.replan_interval_s == ours.dt_apply_s
    assert peer.terminal_weight_s == ours.terminal_weight_s
    assert peer.torque_limits == {"A1": 33.0} and peer.n_nodes == 80
    with pytest.raises(SettingsError, match="delay"):
        same_cost_as(dataclasses.replace(ours, delay_s=0.002))


# -- the casadi dynamics ----------------------------------------------------------------------
def _robots():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {
            "3dof": load_robot("planar_3dof"),
            "4dof": load_robot("planar_4dof"),
            "ur5": load_robot(
                "ur5",
                passive=[
                    PassiveJoint("wrist_1_joint", 20.0, 1.0, -1.8),
                    PassiveJoint("wrist_2_joint", 10.0, 0.5, -1.57),
                ],
                load_visuals=False,
            ),
            "panda": load_robot(
                "panda",
                locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
                passive=[PassiveJoint("panda_joint5", 20.0, 1.0, 0.3)],
                load_visuals=False,
            ),
        }


def _with_armature(robot, armature):
    model = pin.Model(robot.model)
    model.armature = np.asarray(armature, dtype=float)
    return dataclasses.replace(robot, model=model)


def _casadi_functions(robot):
    import casadi as ca

    from predictive_control.experiments.peers.acados_dynamics import CasadiChain

    chain = CasadiChain(robot)
    f, m = robot.nv, robot.n_actuators
    q, v, u = ca.SX.sym("q", f), ca.SX.sym("v", f), ca.SX.sym("u", m)
    return ca.Function(
        "dynamics",
        [q, v, u],
        [chain.acceleration(q, v, u), chain.frame_position(q, robot.tcp_frame_id),
         chain.gravity_torque(q)],
    )  # fmt: skip


def _compare(robot, seed=0):
    """Largest relative q'' error, TCP error [m] and relative gravity error over random
    states (Pinocchio's ABA with the spring-damper torque of Robot.passive_torque)."""
    functions = _casadi_functions(robot)
    data = robot.model.createData()
    rng = np.random.default_rng(seed)
    worst = [0.0, 0.0, 0.0]
    for _ in range(SAMPLES):
        q = rng.uniform(-1.5, 1.5, robot.nv)
        v = rng.uniform(-3.0, 3.0, robot.nv)
        u = rng.uniform(-20.0, 20.0, robot.n_actuators)
        a, r, g = (np.array(x).ravel() for x in functions(q, v, u))
        a_ref = pin.aba(robot.model, data, q, v, robot.H @ u + robot.passive_torque(q, v))
        pin.framesForwardKinematics(robot.model, data, q)
        r_ref = data.oMf[robot.tcp_frame_id].translation
        g_ref = pin.computeGeneralizedGravity(robot.model, data, q)
        worst[0] = max(worst[0], np.max(np.abs(a - a_ref)) / np.max(np.abs(a_ref)))
        worst[1] = max(worst[1], np.max(np.abs(r - r_ref)))
        scale = max(1.0, np.max(np.abs(g_ref)))
        worst[2] = max(worst[2], np.max(np.abs(g - g_ref)) / scale)
    return worst


@needs_acados
@pytest.mark.parametrize("name", ["3dof", "4dof", "ur5", "panda"])
def test_casadi_dynamics_equal_pinocchio(name):
    """q'' of Eq. (1) by the casadi ABA equals Pinocchio's ABA with the spring-damper
    torque, the TCP position its forward kinematics and g(q) its gravity, on random states
    (UR5 and Panda with gravity and passive joints)."""
    accel, tcp, gravity = _compare(_robots()[name])
    assert accel < DYNAMICS_REL_TOL, accel
    assert tcp < KINEMATICS_TOL_M, tcp
    assert gravity < DYNAMICS_REL_TOL, gravity


@needs_acados
def test_casadi_dynamics_of_a_planar_chain_and_with_armature(tmp_path):
    """The f = 8 planar chain with alternating passive joints, and the UR5 with a rotor
    armature on every joint (Pinocchio adds it to M's diagonal), match Pinocchio too."""
    path = tmp_path / "chain8.urdf"
    path.write_text(planar_chain_urdf(alternating_chain(8)))
    for robot in (load_robot(path), _with_armature(_robots()["ur5"], [0.3, 0.2, 0.1] * 2)):
        accel, tcp, _ = _compare(robot, seed=1)
        assert accel < DYNAMICS_REL_TOL and tcp < KINEMATICS_TOL_M, (robot.name, accel, tcp)


@needs_acados
def test_casadi_dynamics_of_prismatic_fixed_and_unaligned_joints(tmp_path):
    """A chain with a prismatic joint, a fixed joint merged into its parent, an unaligned
    revolute axis, off-diagonal inertias, gravity and a passive joint matches Pinocchio."""
    path = tmp_path / "mixed.urdf"
    path.write_text(MIXED_URDF)
    robot = load_robot(path, passive=[PassiveJoint("j3", 4.0, 0.3, 0.2)], tcp_frame="tcp")
    kinds = [j.shortname() for j in robot.model.joints[1:]]
    assert any("Prismatic" in k for k in kinds) and any("Unaligned" in k for k in kinds)
    accel, tcp, gravity = _compare(robot, seed=2)
    assert accel < DYNAMICS_REL_TOL and tcp < KINEMATICS_TOL_M and gravity < DYNAMICS_REL_TOL


@needs_acados
def test_a_continuous_joint_is_refused_by_name(tmp_path):
    """A joint of nq = 2 (continuous) is an UnsupportedModelError naming it and the fix."""
    from predictive_control.experiments.peers.acados_dynamics import CasadiChain

    path = tmp_path / "wheel.urdf"
    path.write_text(CONTINUOUS_URDF)
    robot = load_robot(path)
    with pytest.raises(UnsupportedModelError, match=r"joint 'spin'.*revolute and prismatic"):
        CasadiChain(robot)


# -- the OCP and the closed loop ----------------------------------------------------------
@pytest.fixture(scope="module")
def bench():
    return load_benchmark("3dof")


@pytest.fixture(scope="module")
def peer(bench):
    """The benchmark's peer: 40 x 10 ms nodes, one node of terminal weight."""
    from predictive_control.experiments.peers import AcadosMPC

    return AcadosMPC(bench.robot, bench.trajectory, AcadosMPCSettings(terminal_weight_s=0.01))


def _set_trajectory(controller, xs, us, t_s):
    """Write a trajectory and the references of a re-plan at t_s into the solver; its
    cost there (acados' own evaluation)."""
    solver = controller.solver.solver
    solver.solve()  # (acados points its terminal stage at the iterate in its first solve)
    s = controller.settings
    layout = controller.description.layout
    yref = np.zeros(layout.size)
    for k in range(s.n_nodes):
        solver.set(k, "x", xs[k])
        solver.set(k, "u", us[k])
        yref[layout.tracking] = controller.trajectory.position(t_s + k * s.node_dt_s)
        if layout.posture is not None:
            yref[layout.posture] = xs[0][: controller.robot.nq]
        solver.cost_set(k, "yref", yref)
    solver.set(s.n_nodes, "x", xs[s.n_nodes])
    solver.cost_set(s.n_nodes, "yref", controller.trajectory.position(t_s + s.horizon_s))
    return solver.get_cost()


def _known_trajectory(robot, n_nodes, seed):
    rng = np.random.default_rng(seed)
    q0 = robot.neutral() + rng.uniform(-0.5, 0.5, robot.nq)
    xs = np.array(
        [np.concatenate([q0 + 0.01 * k * rng.uniform(-1, 1, robot.nq),
                         rng.uniform(-1, 1, robot.nv)]) for k in range(n_nodes + 1)]
    )  # fmt: skip
    return xs, rng.uniform(-30, 30, (n_nodes, robot.n_actuators))


@needs_acados
def test_ocp_cost_is_the_rectangle_rule_of_our_cost(peer):
    """acados' cost of a known trajectory is sum_k dt (w_r^2 |r_d(t_k) - r(q_k)|^2 +
    w_tau^2 |u_k|^2) + terminal_weight_s w_r^2 |r_d(t + H) - r(q_N)|^2, with r from
    Pinocchio: the weights and the terminal weight are ours, scaled by the node."""
    robot, s = peer.robot, peer.settings
    xs, us = _known_trajectory(robot, s.n_nodes, seed=3)
    t_s = 1.7
    acados_cost = _set_trajectory(peer, xs, us, t_s)
    dyn = PartitionedDynamics(robot)
    axes = list(peer.trajectory.axes)
    expected = 0.0
    for k in range(s.n_nodes):
        e = peer.trajectory.position(t_s + k * s.node_dt_s) - dyn.tcp_position(xs[k, :3])[axes]
        expected += s.node_dt_s * (s.w_r**2 * e @ e + s.w_tau**2 * us[k] @ us[k])
    e = peer.trajectory.position(t_s + s.horizon_s) - dyn.tcp_position(xs[-1, :3])[axes]
    expected += s.terminal_weight_s * s.w_r**2 * e @ e
    assert acados_cost == pytest.approx(expected, rel=COST_REL_TOL)


@needs_acados
def test_ocp_cost_has_our_static_effort_posture_and_velocity_terms(bench):
    """With gravity in the arm's plane and the regularising terms on, the cost is our
    section cost's rows by hand: w_tau^2 |u - tau_s(q)|^2 (tau_s from Pinocchio),
    w_q^2 |q - q_ref|^2 and w_v^2 |q'|^2 beside the tracking term."""
    from predictive_control.experiments.peers import AcadosMPC

    robot = load_robot("planar_3dof", gravity=(0.0, -9.81, 0.0))
    settings = AcadosMPCSettings(
        horizon_s=0.1, static_effort=True, w_posture=0.7, w_velocity=0.2, terminal_weight_s=0.0
    )
    controller = AcadosMPC(robot, bench.trajectory, settings)
    assert controller.cost.weights.static_effort and controller.cost.has_posture
    xs, us = _known_trajectory(robot, settings.n_nodes, seed=4)
    t_s = 0.6
    acados_cost = _set_trajectory(controller, xs, us, t_s)
    dyn = PartitionedDynamics(robot)
    expected = 0.0
    for k in range(settings.n_nodes):
        q, v = xs[k, :3], xs[k, 3:]
        e = bench.trajectory.position(t_s + k * 0.01) - dyn.tcp_position(q)[:2]
        effort = us[k] - dyn.static_torque(q)
        expected += 0.01 * (
            2000.0**2 * e @ e + effort @ effort + 0.7**2 * np.sum((q - xs[0, :3]) ** 2)
            + 0.2**2 * v @ v
        )  # fmt: skip
    assert np.any(np.abs(dyn.static_torque(xs[0, :3])) > 1.0)  # gravity loads the motors
    assert acados_cost == pytest.approx(expected, rel=COST_REL_TOL)


@needs_acados
def test_warm_start_is_the_previous_plan_shifted(bench, peer, monkeypatch):
    """The second re-plan starts from the first plan shifted by half a node (5 ms of
    10 ms) with the measured state first; the first plan is a cold start (x held, u 0)."""
    guesses = []
    replan = peer.solver.replan

    def recording(x0, xs, us, yref, yref_e, iterations):
        guesses.append((x0.copy(), xs.copy(), us.copy(), iterations))
        return replan(x0, xs, us, yref, yref_e, iterations)

    monkeypatch.setattr(peer.solver, "replan", recording)
    q0, v0 = bench.q0, np.zeros(3)
    peer.reset(0.0, q0, v0)
    peer.update(0.0, q0, v0, lambda: np.zeros(3))
    _, xs1, us1 = peer.plan()
    q1, v1 = xs1[0, :3] + 1e-4, xs1[0, 3:] - 1e-3  # a measured state off the plan
    peer.update(0.005, q1, v1, lambda: np.zeros(3))
    (x0a, xsa, usa, it_a), (x0b, xsb, usb, it_b) = guesses
    assert np.array_equal(xsa, np.tile(x0a, (41, 1))) and not np.any(usa)
    assert (it_a, it_b) == (peer.settings.initial_iterations, 1)
    shifted_xs, shifted_us = shift_guess(bench.robot.model, xs1, us1, 0.5)
    assert np.array_equal(usb, shifted_us)
    assert np.array_equal(xsb[1:], shifted_xs[1:])
    assert np.array_equal(xsb[0], np.concatenate([q1, v1])) and np.array_equal(x0b, xsb[0])
    assert np.allclose(shifted_us[:-1], 0.5 * (us1[:-1] + us1[1:]))  # half a node later


@needs_acados
def test_short_closed_loop_tracks(bench, peer):
    """0.5 s of the 3DoF benchmark: status ok and the RMS TCP error below its bound; one
    re-plan every 5 ms, acados' own time recorded for each."""
    result = bench.simulate(peer, SimulationSettings(duration_s=SHORT_RUN_S))
    assert result.status == "ok", result.message
    assert result.rms_error() < TRACKING_RMS_M
    assert len(peer.section_times) == 101 == len(peer.acados_times)
    assert all(t > 0 for t in peer.acados_times) and peer.figures()["acados_qp_failures"] == 0


@needs_acados
def test_hard_torque_bounds_hold_in_every_plan(bench):
    """With limits that bind, every plan's controls (before the clip of the applied
    torque) stay within the bounds to the QP's tolerance, and the bound is reached."""
    from predictive_control.experiments.peers import AcadosMPC

    settings = AcadosMPCSettings(terminal_weight_s=0.01, torque_limits=BINDING_LIMITS_NM)
    controller = AcadosMPC(bench.robot, bench.trajectory, settings)
    limits = np.array(list(BINDING_LIMITS_NM.values()))
    assert np.array_equal(controller.limits.upper, limits)
    peaks = []
    update = controller.update

    def recording(t, q, v, acceleration):
        update(t, q, v, acceleration)
        if controller.section_times and controller.section_times[-1] == t:
            peaks.append(np.max(np.abs(controller.plan()[2]), axis=0))

    controller.update = recording
    result = bench.simulate(controller, SimulationSettings(duration_s=SHORT_RUN_S))
    assert result.status == "ok", result.message
    worst = np.max(peaks, axis=0)
    assert np.all(worst <= limits + BOUND_TOL_NM), worst
    assert np.allclose(np.max(np.abs(result.tau), axis=0), limits, rtol=0, atol=BOUND_TOL_NM)


@needs_acados
def test_second_build_loads_the_cached_solver(bench, peer):
    """The same problem is not compiled twice (its hash names the cache entry); another
    node grid is another entry."""
    from predictive_control.experiments.peers import AcadosMPC

    again = AcadosMPC(bench.robot, bench.trajectory, peer.settings)
    assert again.compile_s is None and again.description.key == peer.description.key
    other = dataclasses.replace(peer.settings, horizon_s=0.1)
    from predictive_control.experiments.peers.acados_problem import describe_ocp

    description = describe_ocp(
        PartitionedDynamics(bench.robot), bench.trajectory.axes, peer.cost, other,
        peer.limits.upper,
    )  # fmt: skip
    assert description.key != peer.description.key


@needs_acados
def test_unknown_limit_joint_is_refused_before_compiling(bench):
    """A torque limit on a joint no motor drives fails at construction, naming it."""
    from predictive_control.experiments.peers import AcadosMPC

    with pytest.raises(PredictiveControlError, match="'A3' is not a motor-driven joint"):
        AcadosMPC(bench.robot, bench.trajectory, AcadosMPCSettings(torque_limits={"A3": 5.0}))


# -- the command line and the front -----------------------------------------------------
def test_unavailable_peer_gives_a_skipped_row_with_the_reason(tmp_path, monkeypatch, capsys):
    """``benchmark --peer acados`` where acados cannot run: our row, then a skipped
    acados row saying why, exit 0."""
    import json

    from predictive_control.cli import main

    def missing():
        raise AcadosUnavailableError("acados/casadi cannot be imported (test)")

    monkeypatch.setattr(acados_availability, "require_acados", missing)
    out = tmp_path / "rows.json"
    argv = ["benchmark", "--arm", "3dof", "--method", "vpc-paper", "--peer", "acados",
            "--quiet", "--json", str(out)]  # fmt: skip
    assert main(argv) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["method"] for r in rows] == ["vpc-paper", "acados-rti"]
    assert rows[1]["status"] == "skipped" and "cannot be imported (test)" in rows[1]["message"]
    assert "acados-rti        skipped" in capsys.readouterr().out


def test_front_and_suite_cases_are_the_issue_grids():
    """The front's acados configurations are 40 x 10, 80 x 5, 80 x 10 and 120 x 10 ms with
    our cost; the limited suite's are 33 / 26 N m at 0.4, 0.8, 1.2 s and 30 / 24 N m at
    0.4, 0.8 s with one node of terminal weight."""
    from predictive_control.cli.suite import peer_cases
    from predictive_control.experiments.front import FrontConfig
    from predictive_control.experiments.peers.acados_front import acados_front_settings

    front = FrontConfig(peers=("acados",))
    grid = [(st.n_nodes, st.node_dt_s) for st in acados_front_settings(front)]
    assert grid == [(40, 0.01), (80, 0.005), (80, 0.01), (120, 0.01)]
    for st in acados_front_settings(front):
        assert (st.w_r, st.w_tau, st.replan_interval_s) == (2000.0, 1.0, 0.005)
        assert st.terminal_weight_s == front.multisegment.terminal_weight_s
    cases = {name: st for name, _, st in peer_cases("limited", "acados")}
    assert set(cases) == {"3dof 33/26 H=0.4", "3dof 33/26 H=0.8", "3dof 33/26 H=1.2",
                          "3dof 30/24 H=0.4", "3dof 30/24 H=0.8"}  # fmt: skip
    assert cases["3dof 30/24 H=0.8"].torque_limits == {"A1": 30.0, "A2": 24.0}
    assert all(st.terminal_weight_s == 0.01 for st in cases.values())
    with pytest.raises(SettingsError, match="peers"):
        FrontConfig(peers=("ipopt",))


@needs_acados
def test_quick_front_with_acados_has_its_own_solve_times(bench):
    """A short front of one configuration of ours and one of acados: both rows are there,
    the acados row has acados' time_tot beside the wall time of the re-plan call (not
    larger than it), and the ratio is taken against the acados row."""
    from predictive_control.experiments.front import FrontConfig, front_ratios, run_front

    config = FrontConfig(ours=((0.4, 16),), peers=("acados",), acados_nodes=((0.4, 0.01),),
                         repeats=1, duration_s=0.3)  # fmt: skip
    rows = run_front(config)
    ours, acados = rows
    assert acados["controller"] == "acados-rti" and acados["status"] == "ok"
    assert 0 < acados["acados_time_tot_median_s"] <= acados["t_opt_median_s"]
    (ratio,) = front_ratios(rows)
    assert ratio["ours"] == ours["label"]
    assert ratio["peer"] in (None, acados["label"])
