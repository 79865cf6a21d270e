"""Joint limits: read from the robot files, overridden, checked before the run, kept in
the plan, and the run's status when the motion leaves them; the tool offset and the
checks of the task against the motors."""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from predictive_control import (
    HalfCircle,
    JointLimitOverride,
    MultiSegmentSettings,
    PassiveJoint,
    RobotSource,
    RunOptions,
    Start,
    load_robot,
    track,
)
from predictive_control.control.joint_limits import JointActiveSet, plan_samples
from predictive_control.errors import (
    InfeasiblePathError,
    ModelWarning,
    SettingsError,
    StartError,
    TaskWarning,
)
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.joint_limits import parse_joint_limit
from predictive_control.problem.costs import SectionCost, Weights
from predictive_control.problem.linearisation import SectionLinearisation
from predictive_control.sim.result import SimulationResult
from predictive_control.sim.simulator import SimulationSettings
from predictive_control.solvers.multisegment import SectionSolver
from predictive_control.task.trajectory import StraightLine

ROBOTS = Path(__file__).resolve().parent.parent / "robots"
SERIES_ELASTIC = str(ROBOTS / "series_elastic_2link.urdf")
ROW_TOL = 1e-12
"""A row written as w (y + offset) evaluates to w (q - target) to rounding (a few
operations on O(1) numbers)."""
SAME_PLAN_TOL = 1e-7
"""Compiled and numpy solvers of one linear problem agree to rounding (relative; as in
test_cost_terms.py)."""
FRAME_TOL = 1e-12
"""A frame placement composed of two transforms, against Pinocchio's (rounding)."""

MJCF = """<mujoco model="limited">
  <compiler angle="degree"/>
  <worldbody><body name="a">
    <joint name="j1" type="hinge" axis="0 1 0" range="-30 45"/>
    <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="1"/>
    <body name="b" pos="0.3 0 0">
      <joint name="j2" type="hinge" axis="0 1 0" range="-10 10" limited="false"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="1"/>
      <site name="tcp" pos="0.3 0 0"/>
    </body></body></worldbody>
  <actuator><motor joint="j1"/><motor joint="j2"/></actuator>
</mujoco>"""


def quiet_load(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_robot(*args, **kwargs)


def test_urdf_limits_are_the_files():
    """A URDF's <limit lower upper velocity> become the robot's joint limits, per joint."""
    limits = quiet_load(SERIES_ELASTIC, load_visuals=False).joint_limits
    i = limits.names.index("motor1")
    assert (limits.lower[i], limits.upper[i], limits.velocity[i]) == (-0.1, 0.1, 0.2)
    j = limits.names.index("spring2")
    assert (limits.lower[j], limits.upper[j], limits.velocity[j]) == (-0.5, 0.5, 5.0)
    assert limits.passive[j] and not limits.passive[i]


def test_equal_urdf_bounds_are_no_range(tmp_path):
    """lower == upper (an exporter's "none") is no position range; the velocity stays."""
    text = (ROBOTS / "planar_3dof.urdf").read_text()
    text = text.replace('lower="-3.1416" upper="3.1416"', 'lower="0" upper="0"', 1)
    path = tmp_path / "equal.urdf"
    path.write_text(text)
    limits = quiet_load(str(path), load_visuals=False).joint_limits
    assert not limits.has_position[0] and limits.has_position[1]
    assert limits.velocity[0] == 20.0


def test_mjcf_ranges_follow_mujocos_rule(tmp_path):
    """An MJCF range counts where MuJoCo counts it limited (degrees converted); a range
    with limited="false" is no limit."""
    path = tmp_path / "limited.xml"
    path.write_text(MJCF)
    limits = quiet_load(str(path), load_visuals=False).joint_limits
    assert limits.lower[0] == pytest.approx(np.radians(-30), abs=1e-15)
    assert limits.upper[0] == pytest.approx(np.radians(45), abs=1e-15)
    assert not limits.has_position[1]
    assert not limits.has_velocity.any()


def test_overrides_and_switching_off():
    """--joint-limit replaces one joint's limits; joint_limits=False drops them all; an
    unknown joint is refused naming the joints that have limits."""
    over = RobotSource("planar_3dof", joint_limit_overrides=(parse_joint_limit("A2=-1:0.5:3"),))
    limits = over.load(load_visuals=False).joint_limits
    assert (limits.lower[1], limits.upper[1], limits.velocity[1]) == (-1.0, 0.5, 3.0)
    assert limits.lower[0] == -3.1416
    assert (
        not RobotSource("planar_3dof", joint_limits=False).load(load_visuals=False).joint_limits.any
    )
    with pytest.raises(SettingsError, match="A1, A2, A3"):
        RobotSource(
            "planar_3dof", joint_limit_overrides=(JointLimitOverride("elbow", -1, 1),)
        ).load()


@pytest.mark.parametrize("text", ["A1", "A1=1", "A1=a:b", "A1=1:0", "A1=-1:1:0", "=1:2"])
def test_bad_joint_limit_forms_are_refused(text):
    """--joint-limit takes JOINT=LO:HI[:VMAX] with LO < HI and VMAX > 0, nothing else."""
    with pytest.raises(SettingsError):
        parse_joint_limit(text)


def test_violations_name_joint_time_and_excess():
    """A motion crossing a bound at a known time gives that joint, the first sample
    beyond it and the largest excess."""
    limits = quiet_load(SERIES_ELASTIC, load_visuals=False).joint_limits
    t = np.linspace(0.0, 1.0, 11)
    Q = np.zeros((11, 4))
    Q[:, 0] = 0.15 * t  # motor1 passes 0.1 at t = 0.7 (0.105), 0.15 at the end
    V = np.zeros((11, 4))
    V[5, 2] = -6.0  # motor2 once beyond its 5 rad/s
    found = {(v.joint, v.kind): v for v in limits.violations(t, Q, V)}
    assert set(found) == {("motor1", "position"), ("motor2", "velocity")}
    pos = found[("motor1", "position")]
    assert pos.time_s == pytest.approx(0.7) and pos.excess == pytest.approx(0.05)
    assert found[("motor2", "velocity")].bound == -5.0


def test_result_status_limit_names_the_joint():
    """A finished run whose motion left a limit ends 'limit', with the joint in its message."""
    limits = quiet_load(SERIES_ELASTIC, load_visuals=False).joint_limits
    n = 5
    q = np.zeros((n, 4))
    q[3, 0] = -0.12
    z2 = np.zeros((n, 2))
    result = SimulationResult(np.arange(n) * 0.1, q, np.zeros((n, 4)), np.zeros((n, 4)), z2,
                              np.zeros((n, 3)), z2, z2, np.zeros(0), np.zeros(0))  # fmt: skip
    assert result.apply_joint_limits(limits)
    assert result.status == "limit" and "motor1" in result.message and "0.300" in result.message


def test_start_outside_the_limits_is_refused():
    """A given q0 outside a range is refused before the run, naming joint, value, range."""
    path = HalfCircle(center=(0.1, 0.0, 0.0), radius=0.05, plane="xz")
    with pytest.raises(StartError, match=r"motor1 = 0.2 outside \[-0.1, 0.1\]"):
        track(SERIES_ELASTIC, path, start=Start(q0=(0.2, 0.0, 0.0, 0.0), tolerance_m=None))


def test_path_whose_start_needs_a_joint_outside_is_infeasible():
    """A path whose computed start puts a joint outside its range is an
    InfeasiblePathError naming the joint."""
    bench = load_benchmark("3dof")
    a2 = float(bench.q0[1])
    source = RobotSource(
        "planar_3dof",
        joint_limit_overrides=(JointLimitOverride("A2", a2 + 0.1, a2 + 0.5),),
    )
    with pytest.raises(InfeasiblePathError, match="A2"):
        track(source, bench.task.trajectory, run=RunOptions(duration_s=0.1))


def test_holding_torque_above_a_limit_is_refused():
    """A motor limited below the torque that holds the arm at its start is refused with
    the joint, the torque needed and the limit."""
    robot = quiet_load(SERIES_ELASTIC, load_visuals=False)
    dyn = PartitionedDynamics(robot)
    tcp = dyn.tcp_position(robot.neutral())
    path = HalfCircle(center=(tcp[0] - 0.05, tcp[2]), radius=0.05, plane="xz")
    settings = MultiSegmentSettings(torque_limits={"motor1": 1.0})
    with pytest.raises(StartError, match=r"motor1 needs [\d.]+ N m, limit 1 N m"):
        track(SERIES_ELASTIC, path, settings=settings, run=RunOptions(duration_s=0.1))


def test_more_outputs_than_motors_is_warned():
    """A 2D path for an arm with one motor (the 3DoF arm with A2 locked: A1 and the spring
    A3) warns that only one combination of x, y can be followed independently."""
    source = RobotSource("planar_3dof", locked_joints=(("A2", 1.5),))
    path = HalfCircle(center=(0.3, 1.0), radius=0.05)
    with pytest.warns(TaskWarning, match=r"2 independent outputs \(x, y\).*only 1 combination"):
        track(source, path, start=Start(q0=(0.2, 0.0), tolerance_m=None),
              run=RunOptions(duration_s=0.02))  # fmt: skip


def test_output_the_motors_cannot_move_is_refused():
    """A TCP frame on the base (no motor moves it) is refused before the run."""
    source = RobotSource("planar_3dof", tcp_frame="base")
    bench = load_benchmark("3dof")
    with pytest.raises(StartError, match="cannot move the output frame 'base'"):
        track(source, bench.task.trajectory, start=Start(q0=tuple(bench.q0), tolerance_m=None))


def test_tcp_offset_is_a_point_on_the_frames_link():
    """--tcp FRAME:x,y,z puts the TCP at the frame's placement applied to the offset."""
    offset = np.array([0.1, -0.02, 0.05])
    plain = quiet_load("planar_3dof", load_visuals=False)
    robot = quiet_load("planar_3dof", tcp_frame="tcp", tcp_offset=offset, load_visuals=False)
    assert robot.tcp_frame == "tcp_offset" and robot.tcp_offset == tuple(offset)
    q = np.array([0.3, -0.7, 0.4])
    data = plain.model.createData()
    pin.framesForwardKinematics(plain.model, data, q)
    frame = data.oMf[plain.model.getFrameId("tcp")]
    expected = frame.translation + frame.rotation @ offset
    got = PartitionedDynamics(robot).tcp_position(q)
    assert np.max(np.abs(got - expected)) < FRAME_TOL


def test_joint_limit_rows_evaluate_to_their_definition():
    """The joint-limit rows of a section evaluate to w_p (q - q_target) and
    w_v (q' - v_target) at any (y, y'), and both solvers plan the same section with them."""
    bench = load_benchmark("3dof")
    dyn, task = bench.dynamics, bench.task
    cost = SectionCost(Weights(), np.zeros(3), np.zeros(3), joint_limit_rows=True)
    settings = MultiSegmentSettings(segments=4, horizon_s=0.2)
    section = SectionLinearisation(dyn, task, cost, settings.basis.on(settings.segment_s), 4)
    K, q_s = 4, bench.q0
    w_p, w_v = np.zeros((K, 3)), np.zeros((K, 3))
    w_p[2, 0], w_v[3, 1] = 300.0, 7.0
    target_p, target_v = 0.4, -0.3
    offset = np.where(w_p > 0, q_s[None, :] - target_p, 0.0)
    vtarget = np.where(w_v > 0, target_v, 0.0)
    points = tuple(np.repeat(x[None], K, axis=0) for x in (q_s, np.zeros(3), np.zeros(3)))
    arrays, _ = section.arrays(0.0, q_s, points, joint_limits=(w_p, offset, w_v, vtarget))
    rows_p, rows_v = section.rows["joint_position"], section.rows["joint_velocity"]
    rng = np.random.default_rng(1)
    y, dy = rng.normal(size=3), rng.normal(size=3)
    phi = section.basis.values(0.01)
    for k in range(K):
        E = arrays.beta_E[k] @ dy + arrays.gamma_E[k] @ y + arrays.P_E[k] @ phi
        want_p = w_p[k] * (q_s + y - target_p)
        want_v = w_v[k] * (dy - target_v)
        assert np.max(np.abs(E[rows_p] - want_p)) < ROW_TOL * max(1.0, np.abs(want_p).max())
        assert np.max(np.abs(E[rows_v] - want_v)) < ROW_TOL * max(1.0, np.abs(want_v).max())
    plans = [
        SectionSolver(dyn, task, settings, solver=name, cost=cost).solve(
            0.0, q_s, np.zeros(3), points, joint_limits=(w_p, offset, w_v, vtarget)
        )
        for name in ("compiled", "banded")
    ]
    a, b = (p.solution for p in plans)
    assert np.max(np.abs(a - b)) < SAME_PLAN_TOL * np.max(np.abs(b))


def test_limits_far_away_change_no_bit():
    """With limits that the motion never nears (the benchmark arm's +-pi), the closed loop
    is the same bit for bit as with the limits off."""
    bench = load_benchmark("3dof")
    off = replace(bench.robot, joint_limits=bench.robot.joint_limits.without())
    runs = []
    for robot in (bench.robot, off):
        problem = TrackingProblem.from_source(robot).with_trajectory(
            bench.task.trajectory, q0=bench.q0
        )
        controller = registry.make_controller("vpc-multisegment", problem, None)
        runs.append(problem.simulate(controller, SimulationSettings(duration_s=0.6)))
    assert runs[0].status == runs[1].status == "ok"
    assert np.array_equal(runs[0].q, runs[1].q) and np.array_equal(runs[0].tau, runs[1].tau)


@pytest.mark.slow
def test_series_elastic_motor_stays_in_its_range():
    """The issue's series-elastic arm: motor1's position stays inside +-0.1 rad and its
    speed inside 0.2 rad/s over the run (without the limits 0.28 rad and 0.23 rad/s), and
    the status is 'limit' exactly when the measured motion left a range, naming it."""
    robot = quiet_load(SERIES_ELASTIC, load_visuals=False)
    tcp = PartitionedDynamics(robot).tcp_position(robot.neutral())
    path = HalfCircle(center=(tcp[0] - 0.1, tcp[2]), radius=0.1, plane="xz")
    result = track(robot, path, run=RunOptions(duration_s=4.0))
    assert np.max(np.abs(result.q[:, 0])) < 0.1
    assert np.max(np.abs(result.v[:, 0])) < 0.2
    found = robot.joint_limits.violations(result.t, result.q, result.v)
    assert (result.status == "limit") == bool(found)
    for violation in found:
        assert violation.joint in result.message


def test_cli_run_that_leaves_a_limit_exits_13(tmp_path, capsys):
    """track with a speed limit the motion must exceed ends 'limit' with exit code 13, the
    summary line naming the joint; the tool offset and the limit come from the command
    line."""
    from predictive_control.cli import main

    out = tmp_path / "run"
    code = main(
        [
            "track", "planar_3dof", "--tcp", "tcp:0.0,0.0,0.0", "--joint-limit",
            "A1=-3:3:0.001", "--radius", "0.05", "--path-duration", "0.3", "--hold", "0",
            "--out", str(out), "--no-plots", "--quiet",
        ]
    )  # fmt: skip
    captured = capsys.readouterr()
    assert code == 13, captured.err
    assert "left the A1 velocity limit" in captured.out
    assert "A1 velocity" in captured.err
    assert SimulationResult.load(out).status == "limit"


def test_cli_bad_tcp_offset_is_one_line(capsys):
    """--tcp FRAME:x,y (two numbers) is refused before loading, naming the option."""
    from predictive_control.cli import main

    code = main(["track", "planar_3dof", "--tcp", "tcp:0.1,0.2", "--quiet"])
    assert code == 5
    assert "--tcp" in capsys.readouterr().err


class _SampledPlan:
    """The parts of a multi-segment plan the joint limits' samples read, from arrays."""

    def __init__(self, rng, K, f, q_start, scale):
        from predictive_control.problem.euler_lagrange import StateLayout

        self.layout = StateLayout(f, 1)
        self.nz, self.segment_s, self.q_start = self.layout.size, 0.05, q_start
        N = self.nz + 3
        self.starts, self._ends = (rng.normal(scale=scale, size=(K, N)) for _ in range(2))
        self._middles = {x: rng.normal(scale=scale, size=(K, N)) for x in (0.25, 0.5, 0.75)}

    def states_in_segments(self, sigma):
        return self._middles[round(sigma / self.segment_s, 2)][:, : self.nz]

    def rows_in_segments(self, sigma):  # (whole rows, as a compiled plan holds them)
        return self._middles[round(sigma / self.segment_s, 2)]

    def ends(self):
        return self._ends


def test_compiled_quick_test_agrees_with_the_numpy_one():
    """The compiled test of a plan against the edges (JointActiveSet.plan_leaves, on the
    plan's whole state rows) gives the numpy test's verdict (beyond on plan_samples, the
    rows cut to z) on 400 random plans whose samples lie around the edges, with position
    and velocity rows, a joint of no position (q_index -1) and the windows of a 5-segment
    horizon: an exact comparison, no tolerance."""
    robot = quiet_load(SERIES_ELASTIC, load_visuals=False)
    limits = robot.joint_limits
    f = limits.lower.size
    rng = np.random.default_rng(7)
    lim = replace(limits, q_index=np.where(np.arange(f) == f - 1, -1, limits.q_index),
                  velocity=np.where(np.isfinite(limits.velocity), limits.velocity, 1.5),
                  lower=np.full(f, -1.2), upper=np.full(f, 1.3))  # fmt: skip
    weights = (np.ones(f), np.ones(f))
    active = JointActiveSet(lim, 5, weights)
    verdicts = []
    for _ in range(400):
        q_start = rng.normal(scale=0.2, size=robot.nq)
        plan = _SampledPlan(rng, 5, f, q_start, scale=rng.uniform(0.05, 0.6))
        numpy_verdict = active.beyond(*plan_samples(plan, lim))
        assert active.plan_leaves(plan) == numpy_verdict
        verdicts.append(numpy_verdict)
    assert 0 < sum(verdicts) < len(verdicts)  # both verdicts were tested


def test_kept_emptiness_is_that_of_the_signs():
    """JointActiveSet.empty, kept where the signs change (update, clear), equals whether
    every sign is zero, along 300 random updates (rows entering, moving and leaving) and
    clears."""
    robot = quiet_load(SERIES_ELASTIC, load_visuals=False)
    limits = robot.joint_limits
    f = limits.lower.size
    lim = replace(limits, velocity=np.where(np.isfinite(limits.velocity), limits.velocity, 1.5),
                  lower=np.full(f, -1.2), upper=np.full(f, 1.3))  # fmt: skip
    active = JointActiveSet(lim, 5, (np.ones(f), np.ones(f)))
    rng = np.random.default_rng(3)
    seen = set()
    for i in range(300):
        if i % 37 == 36:
            active.clear()
        else:
            scale = rng.uniform(0.3, 1.6)
            active.update(rng.normal(scale=scale, size=(5, 5, f)),
                          rng.normal(scale=scale, size=(5, 5, f)))  # fmt: skip
        recomputed = not (active.sign_p.any() or active.sign_v.any())
        assert active.empty == recomputed, f"step {i}"
        seen.add(recomputed)
    assert seen == {True, False}  # both states were reached


@pytest.mark.slow
def test_a_velocity_limit_the_tracking_pulls_past_is_kept():
    """UR10 of example-robot-data on a 2 s line with a sprung wrist_3 (gravity on): the
    unconstrained plan drives wrist_1 to 4.69 rad/s against its 3.2. With the velocity
    rows' targets moved inward while the penalised plan still leaves the edge (as the
    position rows' are), the measured motion stays inside every range and speed limit
    and the run is ok (with fixed targets it ended 'limit', 0.34 rad/s over)."""
    source = RobotSource("ur10", passive=(PassiveJoint("wrist_3_joint", 5.0, 0.2),))
    robot = quiet_load("ur10", passive=source.passive, load_visuals=False)
    tcp = PartitionedDynamics(robot).tcp_position(robot.neutral())
    path = StraightLine(start=tuple(tcp), end=(0.6, 0.3, 0.5), duration_s=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        result = track(source, path, run=RunOptions(duration_s=2.5))
    assert robot.joint_limits.violations(result.t, result.q, result.v) == []
    assert result.status == "ok", result.message
