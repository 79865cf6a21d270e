"""The Crocoddyl MPC peer: availability checks, warm start, actuation model, closed loop.

The first group runs everywhere (no Crocoddyl needed). The rest needs the ``[peer]``
extra (pin==4.0.0 with crocoddyl==3.2.1, in its own environment) and is skipped, with the
reason, where Crocoddyl is missing or paired with an incompatible Pinocchio.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from predictive_control.errors import PredictiveControlError, SettingsError
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.peers import (
    CrocoddylMPCSettings,
    PeerUnavailableError,
    availability,
    shift_guess,
)
from predictive_control.model.robot import load_robot

FD_STEP = 1e-6
"""Central finite-difference step [rad, rad/s, N m]."""
FD_TOL = 1e-6
"""The actuation map is affine: central differences are exact up to round-off."""
DYNAMICS_FD_TOL = 1e-5
"""d(q'')/d(x, u) against central differences, relative to the largest entry: measured
<= 3.3e-10 on both arms (truncation plus round-off); dropping the spring-damper Jacobian
gives errors of order 1."""
QUADRATURE_REL_TOL = 1e-6
"""RK4 cost quadrature on 10 ms nodes against a 0.1 ms RK4 + trapezoid reference: measured
1.4e-8 relative; a wrong weight scaling (w^2 instead of 2 w^2) would be off by 100 %."""
RECTANGLE_REL_TOL = 1e-9
"""Euler's rectangle rule against the same sum written out: round-off only."""
EULER_STATE_TOL = 1e-10
"""Crocoddyl's Euler rollout against ours, 4 steps [rad, rad/s]: round-off only."""
BOX_TOL = 1e-9
"""Box-FDDP projects the controls on the box: they may exceed it by round-off only [N m]."""
TRACKING_MAX_ERROR_M = 0.005
"""Max TCP error over the first second [m]: measured 1.7 mm (the 10 s run peaks at 13.7 mm
near t = 2 s); 3x margin covers solver details (regularisation, line search), not a
change of behaviour."""


def _example():
    path = Path(__file__).resolve().parents[1] / "examples" / "peer_crocoddyl.py"
    spec = importlib.util.spec_from_file_location("peer_crocoddyl_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _central_differences(f, x: np.ndarray) -> np.ndarray:
    """Jacobian of f at x by central differences with step FD_STEP."""
    return np.column_stack(
        [(f(x + FD_STEP * e) - f(x - FD_STEP * e)) / (2 * FD_STEP) for e in np.eye(x.size)]
    )


def _unavailable_reason() -> str | None:
    try:
        availability.require_crocoddyl()
    except PeerUnavailableError as exc:
        return str(exc)
    return None


UNAVAILABLE = _unavailable_reason()
needs_crocoddyl = pytest.mark.skipif(UNAVAILABLE is not None, reason=str(UNAVAILABLE))


# -- everywhere -----------------------------------------------------------------------------
def test_pin_4_1_with_crocoddyl_3_2_1_is_refused():
    """The measured bad pair (garbage, then segfault) is refused; the tested pair is not."""
    assert availability.incompatibility("3.2.1", "4.1.0") is not None
    assert availability.incompatibility("3.2.1", "4.0.0") is None


def test_bad_pair_is_refused_before_crocoddyl_is_imported(monkeypatch):
    """With pin 4.1.0 installed, require_crocoddyl raises without importing Crocoddyl."""
    monkeypatch.setattr(availability, "installed_versions", lambda: ("3.2.1", "4.1.0"))

    def no_import(name):
        raise AssertionError(f"{name} must not be imported")

    monkeypatch.setattr(availability.importlib, "import_module", no_import)
    with pytest.raises(PeerUnavailableError, match=r"pip install 'predictive-control\[peer\]'"):
        availability.require_crocoddyl()


def test_missing_crocoddyl_raises_peer_unavailable(monkeypatch):
    """Without Crocoddyl the error derives from the root and says how to install it."""
    monkeypatch.setattr(availability, "installed_versions", lambda: (None, "4.1.0"))

    def missing(name):
        raise ImportError(f"No module named '{name}'")

    monkeypatch.setattr(availability.importlib, "import_module", missing)
    with pytest.raises(PeerUnavailableError) as info:
        availability.require_crocoddyl()
    assert isinstance(info.value, PredictiveControlError)
    assert "install the [peer] extra" in str(info.value)


def test_horizon_must_be_whole_nodes():
    """A horizon that is not a whole number of nodes fails when the settings are built."""
    with pytest.raises(SettingsError, match="horizon_s"):
        CrocoddylMPCSettings(horizon_s=0.405, node_dt_s=0.01)


def test_shift_by_one_node_is_exact():
    """Shifting by a whole node moves states and controls by one index, holding the end."""
    model = load_robot("planar_3dof", load_visuals=False).model
    rng = np.random.default_rng(1)
    xs, us = rng.normal(size=(5, 6)), rng.normal(size=(4, 2))
    new_xs, new_us = shift_guess(model, xs, us, 1.0)
    np.testing.assert_allclose(new_xs[:-1], xs[1:], atol=1e-14)
    np.testing.assert_allclose(new_xs[-1], xs[-1], atol=1e-14)
    np.testing.assert_allclose(new_us[:-1], us[1:], atol=1e-14)
    np.testing.assert_allclose(new_us[-1], us[-1], atol=1e-14)


def test_half_node_shift_interpolates():
    """A half-node shift gives node midpoints and the time average of the old controls."""
    model = load_robot("planar_3dof", load_visuals=False).model
    rng = np.random.default_rng(2)
    xs, us = rng.normal(size=(5, 6)), rng.normal(size=(4, 2))
    new_xs, new_us = shift_guess(model, xs, us, 0.5)
    np.testing.assert_allclose(new_xs[:-1], 0.5 * (xs[:-1] + xs[1:]), atol=1e-14)
    np.testing.assert_allclose(new_us[:-1], 0.5 * (us[:-1] + us[1:]), atol=1e-14)


# -- with Crocoddyl -------------------------------------------------------------------------
@pytest.fixture(scope="module", params=["planar_3dof", "planar_4dof"])
def robot(request):
    return load_robot(request.param, load_visuals=False)


def _actuation(robot):
    crocoddyl = availability.require_crocoddyl()
    from predictive_control.experiments.peers.crocoddyl_problem import PassiveSpringDamperActuation

    state = crocoddyl.StateMultibody(robot.model)
    return crocoddyl, state, PassiveSpringDamperActuation(state, robot)


@needs_crocoddyl
def test_actuation_torque_is_motors_plus_springs(robot):
    """tau = H u + Robot.passive_torque(q, v) at random states and inputs."""
    _, _, actuation = _actuation(robot)
    data = actuation.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, u = rng.normal(size=2 * robot.nv), rng.normal(size=robot.n_actuators)
        actuation.calc(data, x, u)
        expected = robot.H @ u + robot.passive_torque(x[: robot.nq], x[robot.nq :])
        np.testing.assert_allclose(data.tau, expected, atol=1e-12)


@needs_crocoddyl
def test_actuation_derivatives_match_finite_differences(robot):
    """dtau/dx and dtau/du from calcDiff equal central differences of calc."""
    _, _, actuation = _actuation(robot)
    data = actuation.createData()
    rng = np.random.default_rng(4)
    x, u = rng.normal(size=2 * robot.nv), rng.normal(size=robot.n_actuators)

    def tau(x_, u_):
        actuation.calc(data, x_, u_)
        return np.array(data.tau)

    fd_x = _central_differences(lambda x_: tau(x_, u), x)
    fd_u = _central_differences(lambda u_: tau(x, u_), u)
    actuation.calcDiff(data, x, u)
    np.testing.assert_allclose(data.dtau_dx, fd_x, atol=FD_TOL)
    np.testing.assert_allclose(data.dtau_du, fd_u, atol=FD_TOL)


@needs_crocoddyl
def test_forward_dynamics_derivatives_match_finite_differences(robot):
    """Crocoddyl's Fx, Fu with our actuation equal central differences of its q''."""
    crocoddyl, state, actuation = _actuation(robot)
    costs = crocoddyl.CostModelSum(state, robot.n_actuators)
    dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, costs)
    data = dam.createData()
    rng = np.random.default_rng(5)
    x, u = rng.normal(size=2 * robot.nv), rng.normal(size=robot.n_actuators)

    def acc(x_, u_):
        dam.calc(data, x_, u_)
        return np.array(data.xout)

    fd_x = _central_differences(lambda x_: acc(x_, u), x)
    fd_u = _central_differences(lambda u_: acc(x, u_), u)
    dam.calc(data, x, u)
    dam.calcDiff(data, x, u)
    scale = max(1.0, float(np.max(np.abs(fd_x))))
    np.testing.assert_allclose(data.Fx, fd_x, atol=DYNAMICS_FD_TOL * scale)
    np.testing.assert_allclose(data.Fu, fd_u, atol=DYNAMICS_FD_TOL * scale)


COST_TEST_REFS = np.array(
    [[1.4, 0.4, 0.0], [1.39, 0.42, 0.0], [1.38, 0.45, 0.0], [1.36, 0.47, 0.0]]
)
COST_TEST_X0 = np.array([-0.69, 1.55, 0.0, 0.0, 0.0, 0.0])
COST_TEST_U = np.array([3.0, -2.0])


def _rollout_cost(integrator: str, terminal_weight_s: float = 0.0):
    """Crocoddyl's running and terminal costs of a constant-torque rollout (4 x 10 ms)."""
    from predictive_control.experiments.peers.crocoddyl_problem import CrocoddylProblem

    robot = load_robot("planar_3dof", load_visuals=False)
    settings = CrocoddylMPCSettings(
        horizon_s=0.04, integrator=integrator, terminal_weight_s=terminal_weight_s
    )
    ocp = CrocoddylProblem(robot, (0, 1), settings)
    ocp.set_references(np.vstack([COST_TEST_REFS, COST_TEST_REFS[-1:]]))
    ocp.problem.x0 = COST_TEST_X0
    us = [COST_TEST_U] * settings.n_nodes
    xs = ocp.problem.rollout(us)
    ocp.problem.calc(xs, us)
    running = sum(d.cost for d in ocp.problem.runningDatas)
    return robot, np.array(xs), running, ocp.problem.terminalData.cost


def _integrand(dyn, ref: np.ndarray, q: np.ndarray, w_r=2000.0, w_tau=1.0) -> float:
    e = ref[:2] - dyn.tcp_position(q)[:2]
    return w_r**2 * e @ e + w_tau**2 * COST_TEST_U @ COST_TEST_U


@needs_crocoddyl
def test_running_cost_is_our_integral():
    """RK4 nodes: Crocoddyl's running cost equals int (w_r^2 |E_r|^2 + w_tau^2 |u|^2) dt.

    Checked on a rollout with constant torques, against a fine trapezoid of the same
    integrand (same piecewise-constant reference), with the terminal cost switched off.
    """
    from predictive_control.model.dynamics import PartitionedDynamics

    robot, _, crocoddyl_cost, _ = _rollout_cost("rk4")
    dyn = PartitionedDynamics(robot)
    u, n, dt = COST_TEST_U, 4, 0.01
    h, x, integral = 1e-4, COST_TEST_X0.copy(), 0.0
    for k in range(n):
        values = []
        for step in range(round(dt / h) + 1):
            values.append(_integrand(dyn, COST_TEST_REFS[k], x[:3]))
            if step == round(dt / h):
                break
            f = lambda x_: np.concatenate([x_[3:], dyn.forward_dynamics(x_[:3], x_[3:], u)])  # noqa: E731
            k1 = f(x)
            k2 = f(x + h / 2 * k1)
            k3 = f(x + h / 2 * k2)
            k4 = f(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        integral += np.trapezoid(values, dx=h)
    assert crocoddyl_cost == pytest.approx(integral, rel=QUADRATURE_REL_TOL)


@needs_crocoddyl
def test_euler_running_cost_is_the_rectangle_rule_of_our_integral():
    """Euler nodes: the running cost is sum_k dt (w_r^2 |E_r(x_k)|^2 + w_tau^2 |u_k|^2).

    The left rectangle rule of the same integral, evaluated along an independent
    semi-implicit Euler rollout (v+ = v + dt q'', q+ = q + dt v+) of our dynamics; a
    weight without the factor dt (or w^2 instead of 2 w^2) would be off by 100x (2x).
    """
    from predictive_control.model.dynamics import PartitionedDynamics

    robot, xs, crocoddyl_cost, _ = _rollout_cost("euler")
    dyn = PartitionedDynamics(robot)
    dt, x, total = 0.01, COST_TEST_X0.copy(), 0.0
    for k in range(4):
        np.testing.assert_allclose(xs[k], x, atol=EULER_STATE_TOL)
        total += dt * _integrand(dyn, COST_TEST_REFS[k], x[:3])
        v = x[3:] + dt * dyn.forward_dynamics(x[:3], x[3:], COST_TEST_U)
        x = np.concatenate([x[:3] + dt * v, v])
    assert crocoddyl_cost == pytest.approx(total, rel=RECTANGLE_REL_TOL)


@needs_crocoddyl
@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_terminal_cost_is_the_end_error_times_its_duration(integrator):
    """The terminal cost is w_r^2 |E_r(x_N)|^2 * terminal_weight_s for both integrators."""
    from predictive_control.model.dynamics import PartitionedDynamics

    robot, xs, _, terminal = _rollout_cost(integrator, terminal_weight_s=0.01)
    e = COST_TEST_REFS[-1, :2] - PartitionedDynamics(robot).tcp_position(xs[-1, :3])[:2]
    assert terminal == pytest.approx(2000.0**2 * 0.01 * e @ e, rel=RECTANGLE_REL_TOL)


@needs_crocoddyl
def test_feedback_torque_equals_plan_on_the_plan():
    """With feedback gains on, the torque at the plan's own state is the plan's u0."""
    from predictive_control.experiments.peers import CrocoddylMPC

    bench = load_benchmark("3dof")
    mpc = CrocoddylMPC(bench.robot, bench.trajectory, CrocoddylMPCSettings(use_feedback_gains=True))
    q0 = bench.q0
    mpc.reset(0.0, q0, np.zeros(3))
    mpc.update(0.0, q0, np.zeros(3), lambda: np.zeros(3))
    _, xs, us = mpc.plan()
    np.testing.assert_allclose(mpc.torque(0.0, xs[0, :3], xs[0, 3:]), us[0], atol=1e-9)
    np.testing.assert_allclose(mpc.torque(0.01 - 1e-8, xs[1, :3], xs[1, 3:]), us[0], atol=1e-6)


@needs_crocoddyl
def test_closed_loop_one_second_tracks():
    """1 s of the 3DoF benchmark (the example, shortened): finite and within 5 mm."""
    example = _example()
    settings = CrocoddylMPCSettings()
    result = example.run("3dof", settings, duration_s=1.0)
    assert result.status == "ok", result.message
    assert np.all(np.isfinite(result.tau))
    assert result.max_error() < TRACKING_MAX_ERROR_M
    assert len(result.section_t) == 201  # a re-plan every 5 ms, t = 0 included
    assert "3dof" in example.report(result, "3dof", settings)


@needs_crocoddyl
def test_example_main_runs(capsys):
    """The example's main() runs headless in a shortened form and prints both windows."""
    example = _example()
    assert example.main(["--arm", "4dof", "--duration", "0.1", "--no-viz"]) == 0
    out = capsys.readouterr().out
    assert "RMS" in out and "J =" in out


# -- configurable peer: settings everywhere, the rest with Crocoddyl -------------------------
@pytest.mark.parametrize(
    "field, value",
    [
        ("integrator", "rk2"),
        ("actuation", "cuda"),
        ("effort_residual", "torque"),
        ("torque_limits", (33.0, -26.0)),
        ("torque_limits", [33.0, 26.0]),
        ("state_weight", -1.0),
        ("threads", 0),
        ("threads", 1.5),
    ],
)
def test_bad_peer_settings_are_refused(field, value):
    """Unknown integrators, actuations, effort terms, bad limits and thread counts fail when
    built."""
    with pytest.raises(SettingsError, match=field):
        CrocoddylMPCSettings(**{field: value})


def _native_or_skip():
    from predictive_control.experiments.peers import native_actuation

    try:
        native_actuation.load_native_actuation()
    except PeerUnavailableError as exc:
        pytest.skip(str(exc))
    return native_actuation


@needs_crocoddyl
def test_native_actuation_equals_the_python_one(robot):
    """The compiled spring-damper map gives the Python model's tau, dtau/dx and dtau/du."""
    _, state, python = _actuation(robot)
    native = _native_or_skip().native_spring_damper_actuation(state, robot)
    d_py, d_cpp = python.createData(), native.createData()
    rng = np.random.default_rng(6)
    for _ in range(5):
        x, u = rng.normal(size=2 * robot.nv), rng.normal(size=robot.n_actuators)
        python.calc(d_py, x, u)
        native.calc(d_cpp, x, u)
        native.calcDiff(d_cpp, x, u)
        np.testing.assert_allclose(d_cpp.tau, d_py.tau, atol=1e-12)
        np.testing.assert_allclose(d_cpp.dtau_dx, d_py.dtau_dx, atol=0)
        np.testing.assert_allclose(d_cpp.dtau_du, d_py.dtau_du, atol=0)


@needs_crocoddyl
def test_native_actuation_dynamics_match_finite_differences(robot):
    """Crocoddyl's Fx, Fu with the compiled actuation equal central differences of q''."""
    crocoddyl, state, _ = _actuation(robot)
    native = _native_or_skip().native_spring_damper_actuation(state, robot)
    dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
        state, native, crocoddyl.CostModelSum(state, robot.n_actuators)
    )
    data = dam.createData()
    rng = np.random.default_rng(7)
    x, u = rng.normal(size=2 * robot.nv), rng.normal(size=robot.n_actuators)

    def acc(x_, u_):
        dam.calc(data, x_, u_)
        return np.array(data.xout)

    fd_x = _central_differences(lambda x_: acc(x_, u), x)
    dam.calc(data, x, u)
    dam.calcDiff(data, x, u)
    scale = max(1.0, float(np.max(np.abs(fd_x))))
    np.testing.assert_allclose(data.Fx, fd_x, atol=DYNAMICS_FD_TOL * scale)


@needs_crocoddyl
def test_box_fddp_plan_and_applied_torque_stay_in_the_limits():
    """With torque limits the plan's controls are inside the box and so is the torque
    applied with feedback gains, even at a state far from the plan."""
    from predictive_control.experiments.peers import CrocoddylMPC

    bench = load_benchmark("3dof")
    limits = (0.2, 0.2)  # the unconstrained first plan needs 0.31 N m on motor 1
    settings = CrocoddylMPCSettings(torque_limits=limits, use_feedback_gains=True)
    mpc = CrocoddylMPC(bench.robot, bench.trajectory, settings)
    assert type(mpc.ocp.solver).__name__ == "SolverBoxFDDP"
    q0 = bench.q0
    mpc.reset(0.0, q0, np.zeros(3))
    mpc.update(0.0, q0, np.zeros(3), lambda: np.zeros(3))
    _, _, us = mpc.plan()
    assert np.all(np.abs(us) <= np.array(limits) + BOX_TOL)
    assert np.max(np.abs(us[:, 0])) > 0.9 * limits[0]  # the box is active
    tau = mpc.torque(0.0, q0 + 0.3, np.full(3, 2.0))
    assert np.all(np.abs(tau) <= np.array(limits))


@needs_crocoddyl
def test_torque_limits_need_one_value_per_actuator():
    """Three limits for the two motors of the 3DoF arm fail before any solve."""
    from predictive_control.experiments.peers import CrocoddylMPC

    bench = load_benchmark("3dof")
    with pytest.raises(SettingsError, match="one limit per actuator"):
        CrocoddylMPC(
            bench.robot, bench.trajectory, CrocoddylMPCSettings(torque_limits=(1.0, 1.0, 1.0))
        )


@needs_crocoddyl
def test_regularisation_residuals():
    """The state residual is x - (q_start, 0) and the gravity-control one tau(x, u) - g(q)."""
    import pinocchio as pin

    from predictive_control.experiments.peers import CrocoddylMPC
    from predictive_control.experiments.peers.crocoddyl_problem import EFFORT_COST, STATE_COST

    robot = load_robot("planar_3dof", load_visuals=False, gravity=(0.0, -9.81, 0.0))
    bench = load_benchmark("3dof")
    settings = CrocoddylMPCSettings(state_weight=0.5, effort_residual="control-grav")
    mpc = CrocoddylMPC(robot, bench.trajectory, settings)
    q_start = bench.q0
    mpc.reset(0.0, q_start, np.zeros(3))
    model = mpc.ocp.running_models[0].differential
    data = model.createData()
    rng = np.random.default_rng(8)
    x, u = rng.normal(size=6), rng.normal(size=2)
    model.calc(data, x, u)
    state_r = data.costs.costs[STATE_COST].residual.r
    np.testing.assert_allclose(state_r, x - np.concatenate([q_start, np.zeros(3)]), atol=1e-12)
    effort_r = data.costs.costs[EFFORT_COST].residual.r
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), x[:3])
    tau = robot.H @ u + robot.passive_torque(x[:3], x[3:])
    np.testing.assert_allclose(effort_r, tau - g, atol=1e-10)
    assert np.linalg.norm(g) > 1.0  # gravity acts in this plane: the check is not trivial


THREADS_PLAN_TOL = 1e-9
"""Node evaluations split over threads sum the same terms per node; 100 cold-start FDDP
iterations of O(1e2) N m torques may differ at ~1e-12 by reduction order; 1e-9 leaves
margin and still catches any change of the problem (torques differ by >= 1e-3)."""


@needs_crocoddyl
def test_thread_setting_reaches_the_shooting_problem_and_keeps_the_plan():
    """``threads`` sets Crocoddyl's node threads (None keeps its default); one thread and
    the default plan the same first step to rounding (the nodes are independent)."""
    from predictive_control.experiments.peers import CrocoddylMPC

    bench = load_benchmark("3dof")
    plans = []
    for threads in (None, 1):
        mpc = CrocoddylMPC(bench.robot, bench.trajectory, CrocoddylMPCSettings(threads=threads))
        assert threads is None or mpc.ocp.problem.nthreads == threads
        mpc.reset(0.0, bench.q0, np.zeros(3))
        mpc.update(0.0, bench.q0, np.zeros(3), lambda: np.zeros(3))
        plans.append(mpc.plan()[2])
    np.testing.assert_allclose(plans[0], plans[1], rtol=THREADS_PLAN_TOL, atol=THREADS_PLAN_TOL)


@needs_crocoddyl
def test_peer_runs_on_a_tracking_problem():
    """run_crocoddyl simulates any TrackingProblem: 0.2 s of the 3DoF arm's half circle
    from the problem's own relaxed start, with the benchmark's accuracy (< 5 mm)."""
    from predictive_control.experiments.peers.crocoddyl_tracking import run_crocoddyl
    from predictive_control.experiments.scenario import TrackingProblem
    from predictive_control.task.trajectory import HalfCircle

    problem = TrackingProblem.from_source("planar_3dof").with_trajectory(
        HalfCircle(center=(0.2, 0.4), radius=1.2, duration_s=5.0)
    )
    result = run_crocoddyl(problem, CrocoddylMPCSettings(), duration_s=0.2)
    assert result.status == "ok", result.message
    assert result.meta["method"] == "crocoddyl-fddp"
    assert result.max_error() < TRACKING_MAX_ERROR_M
    assert len(result.section_t) == 41


def test_peer_needs_a_path():
    """A problem without a path is refused with PathError before Crocoddyl is touched."""
    from predictive_control.errors import PathError
    from predictive_control.experiments.peers.crocoddyl_tracking import run_crocoddyl
    from predictive_control.experiments.scenario import TrackingProblem

    with pytest.raises(PathError):
        run_crocoddyl(TrackingProblem.from_source("planar_3dof"))
