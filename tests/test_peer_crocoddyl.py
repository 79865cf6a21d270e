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


@needs_crocoddyl
def test_running_cost_is_our_integral():
    """Crocoddyl's running cost equals int (w_r^2 |E_r|^2 + w_tau^2 |u|^2) dt.

    Checked on a rollout with constant torques, against a fine trapezoid of the same
    integrand (same piecewise-constant reference), with the terminal cost switched off.
    """
    from predictive_control.experiments.peers.crocoddyl_problem import CrocoddylProblem
    from predictive_control.model.dynamics import PartitionedDynamics

    robot = load_robot("planar_3dof", load_visuals=False)
    n, dt, w_r, w_tau = 4, 0.01, 2000.0, 1.0
    ocp = CrocoddylProblem(robot, (0, 1), n, dt, w_r, w_tau, terminal_weight_s=0.0)
    refs = np.array([[1.4, 0.4, 0.0], [1.39, 0.42, 0.0], [1.38, 0.45, 0.0], [1.36, 0.47, 0.0]])
    ocp.set_references(np.vstack([refs, refs[-1:]]))
    u = np.array([3.0, -2.0])
    x0 = np.array([-0.69, 1.55, 0.0, 0.0, 0.0, 0.0])
    ocp.problem.x0 = x0
    xs = ocp.problem.rollout([u] * n)
    ocp.problem.calc(xs, [u] * n)
    crocoddyl_cost = sum(d.cost for d in ocp.problem.runningDatas)

    dyn = PartitionedDynamics(robot)
    h, x, integral = 1e-4, x0.copy(), 0.0
    for k in range(n):
        values = []
        for step in range(round(dt / h) + 1):
            e = refs[k, :2] - dyn.tcp_position(x[:3])[:2]
            values.append(w_r**2 * e @ e + w_tau**2 * u @ u)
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
