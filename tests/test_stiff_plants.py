"""Plants on a stiff arm: RK4 sub-steps (Pinocchio) and implicit Euler (MuJoCo) where a
mode is too fast for the plant step (:mod:`predictive_control.sim.substeps`), checked
against a much finer reference integration and against each other on the flexible arm."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from predictive_control.control.contract import ControllerBase
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.passive_modes import fastest_free_mode
from predictive_control.model.robot import load_robot
from predictive_control.sim.plants import PinocchioPlant
from predictive_control.sim.simulator import (
    DivergenceBounds,
    SimulationSettings,
    ZeroTorque,
    simulate,
)
from predictive_control.sim.substeps import MAX_SUBSTEP_RATE, substeps_for
from predictive_control.task.trajectory import StraightLine

STEP_S = 1e-3
"""The plant step of every benchmark [s]."""
RUN_S = 0.5
"""Simulated time of the comparisons [s]."""
SINE_AMPLITUDE_NM = np.array([0.5, 0.2])
SINE_FREQUENCY_HZ = np.array([3.0, 7.0])
"""The known torque on the two motors: tau_j = A_j sin(2 pi f_j t)."""
REFERENCE_RTOL, REFERENCE_ATOL = 1e-11, 1e-13
"""Radau (implicit, order 5) at tight tolerances: its own error is below 1e-13 here (RK4 at
140 sub-steps meets it to 5e-15 rad/s)."""
SUBSTEP_TOL_Q_RAD = 1e-12
SUBSTEP_TOL_V_RAD_S = 1e-10
"""The sub-stepped plant (the rule's 35 sub-steps) against the reference after 0.5 s.
RK4's global error scales as (h / n)^4 (test below); measured 1.4e-14 rad and 2.1e-12 rad/s,
dominated by the fastest modes' per-step error (|z|^5 / 120 = 2.6e-4 of their content at
|z| = 0.5). The bounds are ~50x that, and below what 10 sub-steps give (2.3e-12 rad,
6e-10 rad/s at h |lambda| = 1.75), which a plant nearer RK4's stability edge (2.785)
would make."""
ORDER_RANGE = (3.8, 5.2)
"""The observed order of the sub-stepped plant's error (log2 of the ratio between 20 and 40
sub-steps): RK4's global order 4 on the slow modes, up to its local order 5 on the fast,
decaying modes whose errors do not accumulate (measured 4.3 from 20 to 40, 4.5 from 10 to
20), with 0.2 of margin."""
FD_STEP = 1e-7
FD_RTOL = 1e-5
"""The fastest mode of the analytic linearisation against central finite differences of
the forward dynamics (step 1e-7: truncation ~1e-14 x q''', rounding ~eps |q''| / 1e-7 ~
1e-9 x 1e5 rad/s^2 on the light bars' rows, relative to rates of 1e4 1/s: ~1e-6)."""
SEED = 5


def sine_torque(t: float) -> np.ndarray:
    return SINE_AMPLITUDE_NM * np.sin(2 * np.pi * SINE_FREQUENCY_HZ * t)


class SineTorque(ControllerBase):
    """The known open-loop torque :func:`sine_torque` (a function of time only)."""

    name = "sine"

    def reset(self, t0, q, v):
        pass

    def update(self, t, q, v, acceleration):
        pass

    def torque(self, t, q, v):
        return sine_torque(t)


class StageTimes(ControllerBase):
    """Zero torque; keeps the times it was asked at."""

    name = "stage-times"

    def __init__(self, m: int):
        self.times: list[float] = []
        self._zero = np.zeros(m)

    def reset(self, t0, q, v):
        pass

    def update(self, t, q, v, acceleration):
        pass

    def torque(self, t, q, v):
        self.times.append(t)
        return self._zero


@pytest.fixture(scope="module")
def arm():
    """The flexible arm in its horizontal plane, its dynamics."""
    robot = load_robot("flexible_arm", load_visuals=False)
    return robot, PartitionedDynamics(robot)


def run_sine(dynamics, plant):
    """0.5 s of the sine torque from rest, straight; the final (q, v) and the result."""
    q0 = np.zeros(dynamics.nv)
    r0 = dynamics.tcp_position(q0)
    settings = SimulationSettings(
        duration_s=RUN_S, dt_s=STEP_S, bounds=DivergenceBounds(max_tracking_error_m=math.inf)
    )
    result = simulate(dynamics, SineTorque(), StraightLine(r0, r0, duration_s=RUN_S), q0,
                      settings=settings, plant=plant)  # fmt: skip
    return result.q[-1], result.v[-1], result


@pytest.fixture(scope="module")
def reference(arm):
    """The sine run by Radau at tight tolerances: (q, v) at 0.5 s."""
    _, dynamics = arm
    work = dynamics.create_data()
    f = dynamics.nv

    def rhs(t, x):
        return np.concatenate([x[f:], work.forward_dynamics(x[:f], x[f:], sine_torque(t))])

    sol = solve_ivp(rhs, (0.0, RUN_S), np.zeros(2 * f), method="Radau",
                    rtol=REFERENCE_RTOL, atol=REFERENCE_ATOL)  # fmt: skip
    assert sol.success, sol.message
    return sol.y[:f, -1], sol.y[f:, -1]


def test_fastest_free_mode_matches_finite_differences(arm):
    """fastest_free_mode's rate is the largest |eigenvalue| of the Jacobian of
    (q', q'') by central finite differences of the forward dynamics (torque held)."""
    robot, dynamics = arm
    rng = np.random.default_rng(SEED)
    q, v, tau = rng.uniform(-0.5, 0.5, 8), rng.uniform(-1, 1, 8), rng.uniform(-1, 1, 2)
    f = robot.nv

    def rhs(x):
        return np.concatenate([x[f:], dynamics.forward_dynamics(x[:f], x[f:], tau)])

    x0 = np.concatenate([q, v])
    J = np.empty((2 * f, 2 * f))
    for i in range(2 * f):
        dx = np.zeros(2 * f)
        dx[i] = FD_STEP
        J[:, i] = (rhs(x0 + dx) - rhs(x0 - dx)) / (2 * FD_STEP)
    expected = np.abs(np.linalg.eigvals(J)).max()
    mode = fastest_free_mode(robot, q, v, tau)
    assert mode.rate == pytest.approx(expected, rel=FD_RTOL)
    position = math.sqrt(np.abs(np.linalg.eigvals(J[f:, :f])).max())
    assert mode.position_rate == pytest.approx(position, rel=FD_RTOL)


def test_rule_takes_the_fewest_substeps_within_the_bound():
    """substeps_for: the least n with (h / n) rate <= MAX_SUBSTEP_RATE; 1 for a slow arm."""
    for rate in (17491.2, 2675.9, 500.0, 4.2):
        n = substeps_for(rate, STEP_S)
        assert STEP_S / n * rate <= MAX_SUBSTEP_RATE
        assert n == 1 or STEP_S / (n - 1) * rate > MAX_SUBSTEP_RATE
    assert substeps_for(17491.2, STEP_S) == 35 and substeps_for(4.2, STEP_S) == 1


@pytest.mark.parametrize("name", ["3dof", "4dof"])
def test_benchmark_arms_keep_one_rk4_step(name):
    """The paper's arms are far from the bound (modes of 6 and 52 1/s at rest, 109 1/s on
    the 4DoF arm's free motion: h |lambda| = 0.11): one RK4 step per plant step, the
    open-loop fast path on, after a short run too."""
    bench = load_benchmark(name)
    plant = PinocchioPlant(bench.dynamics.create_data(), STEP_S)
    assert plant.integration().count == 1 and plant.supports_open_loop
    bench.simulate(ZeroTorque(bench.robot.n_actuators), SimulationSettings(duration_s=0.2),
                   plant=plant)  # fmt: skip
    assert plant.integration().count == 1
    assert plant.integration().rate_per_s * STEP_S < MAX_SUBSTEP_RATE / 2


def test_substepped_plant_matches_the_reference(arm, reference):
    """Under a sine torque the sub-stepped RK4 plant's state after 0.5 s is Radau's within
    the stated tolerances (the plant chose 35 sub-steps and said so in the meta)."""
    _, dynamics = arm
    q, v, result = run_sine(dynamics, "pinocchio")
    assert result.status == "ok", result.message
    said = result.meta["plant_integration"]
    assert said["integrator"] == "rk4" and said["substeps"] == 35
    assert said["fastest_mode_per_s"] * said["substep_s"] <= MAX_SUBSTEP_RATE
    q_ref, v_ref = reference
    assert np.abs(q - q_ref).max() <= SUBSTEP_TOL_Q_RAD
    assert np.abs(v - v_ref).max() <= SUBSTEP_TOL_V_RAD_S
    assert np.abs(v_ref).max() > 1.0, "the torque must move the arm"


def test_substep_error_is_fourth_order(arm, reference):
    """Doubling the sub-steps (20 -> 40) divides the velocity error by 2^4 to 2^5 (RK4's
    orders: global 4, local 5)."""
    _, dynamics = arm
    errors = []
    for n in (20, 40):
        _, v, _ = run_sine(dynamics, PinocchioPlant(dynamics.create_data(), STEP_S, substeps=n))
        errors.append(np.abs(v - reference[1]).max())
    low, high = ORDER_RANGE
    assert low <= math.log2(errors[0] / errors[1]) <= high


def test_without_substeps_the_stiff_arm_diverges(arm):
    """One RK4 step of 1 ms (h |lambda| = 17 > 2.785) on the same run diverges."""
    _, dynamics = arm
    plant = PinocchioPlant(dynamics.create_data(), STEP_S, substeps=1)
    _, _, result = run_sine(dynamics, plant)
    assert result.status == "diverged"
    assert plant.integration().fixed and plant.integration().count == 1


def test_each_substep_asks_the_torque_at_its_stages(arm):
    """With n sub-steps a step asks the torque at t + i h/n + (0, h/2n, h/2n, h/n) for
    i = 0 .. n-1; with n = 1 at t, t + h/2, t + h/2, t + h (the paper's stages)."""
    _, dynamics = arm
    q, v = np.zeros(8), np.zeros(8)
    for n in (1, 3):
        plant = PinocchioPlant(dynamics.create_data(), STEP_S, substeps=n)
        recorder = StageTimes(2)
        t0 = 0.25
        plant.start(t0, q, v, recorder.torque)
        plant.advance()
        h = STEP_S / n
        expected = [t0 + i * h + s for i in range(n) for s in (0.0, h / 2, h / 2, h)]
        np.testing.assert_allclose(recorder.times, expected, rtol=0, atol=1e-15)


def test_substepped_plant_leaves_the_open_loop_path(arm):
    """With sub-steps the plant declares no open-loop fast path, and if asked anyway it
    takes the stage torques from ``torque`` (the same step as start + advance)."""
    _, dynamics = arm
    plant = PinocchioPlant(dynamics.create_data(), STEP_S)
    assert plant.integration().count == 35 and not plant.supports_open_loop
    rng = np.random.default_rng(SEED)
    q, v = rng.uniform(-0.01, 0.01, 8), rng.uniform(-0.01, 0.01, 8)
    known = (np.ones(2), np.ones(2), np.ones(2))  # not the torque: must not be used

    def torque(t, q_, v_):
        return sine_torque(t)

    assert plant.step_open_loop(0.1, q, v, torque, known) is None
    _, tau = plant.start_open_loop(0.1, q, v, torque, known)
    np.testing.assert_array_equal(tau, sine_torque(0.1))
    stepped = plant.advance()
    other = PinocchioPlant(dynamics.create_data(), STEP_S)
    other.start(0.1, q, v, torque)
    for x, y in zip(stepped, other.advance()):
        np.testing.assert_array_equal(x, y)


# -- MuJoCo ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def falling_arm():
    """The flexible arm with gravity in its plane (-y), as the plants see it."""
    robot = load_robot("flexible_arm", gravity=(0.0, -9.81, 0.0), load_visuals=False)
    return robot, PartitionedDynamics(robot)


def fall(dynamics, plant, dt_s: float = STEP_S):
    """0.5 s of zero torque from the straight arm at rest: it falls and bends."""
    q0 = np.zeros(dynamics.nv)
    r0 = dynamics.tcp_position(q0)
    settings = SimulationSettings(duration_s=RUN_S, dt_s=dt_s)
    path = StraightLine(r0, r0, duration_s=RUN_S)
    return simulate(dynamics, ZeroTorque(2), path, q0, settings=settings, plant=plant)


EULER_PROPAGATION = 2.0
"""Factor on implicit Euler's summed local errors for their propagation along the run,
which the sum leaves out (the falling arm neither damps nor much amplifies them: measured
0.96 of the sum on A1's angle, 0.06 on the velocities)."""
EULER_ORDER_RTOL = 0.03
"""Implicit Euler's error is first order in its sub-step: the ratio of the errors at sub-steps
of 1/6 and 1/8 ms is 4/3 within this (measured 1.3336)."""


def test_mujoco_plant_takes_its_implicit_integrator_on_the_stiff_arm(falling_arm):
    """The rule that sub-steps the Pinocchio plant makes the MuJoCo plant implicit on the
    flexible arm (6 sub-steps for its springs' 2676 1/s); the 3DoF arm stays on RK4."""
    pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")
    from predictive_control.sim.mujoco_plant import MujocoPlant

    _, dynamics = falling_arm
    said = MujocoPlant(dynamics.create_data(), STEP_S).integration()
    assert said.integrator == "implicitfast"
    assert said.count == substeps_for(said.position_rate_per_s, STEP_S) == 6
    assert "implicitfast" in said.describe()
    bench = load_benchmark("3dof")
    plain = MujocoPlant(bench.dynamics.create_data(), STEP_S).integration()
    assert plain.integrator == "rk4" and plain.count == 1


def test_mujoco_implicit_agrees_with_substepped_pinocchio(falling_arm):
    """The falling arm after 0.5 s: MuJoCo (implicit Euler, sub-step h_s = 1/6 ms) against
    the sub-stepped Pinocchio plant within implicit Euler's global error, the sum of its
    local errors h_s^2 / 2 |x''| over the run: (h_s / 2) int |q''| dt for q and
    (h_s / 2) int |q'''| dt for v (each joint's integral from the reference's 1 ms log),
    times EULER_PROPAGATION."""
    pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")
    from predictive_control.sim.mujoco_plant import MujocoPlant

    _, dynamics = falling_arm
    reference = fall(dynamics, "pinocchio")
    result = fall(dynamics, MujocoPlant(dynamics.create_data(), STEP_S))
    assert reference.status == result.status == "ok"
    h_s = result.meta["plant_integration"]["substep_s"]
    a = reference.a
    jerk = np.diff(a, axis=0) / STEP_S
    tol_q = EULER_PROPAGATION * 0.5 * h_s * np.trapezoid(np.abs(a), dx=STEP_S, axis=0)
    tol_v = EULER_PROPAGATION * 0.5 * h_s * np.sum(np.abs(jerk), axis=0) * STEP_S
    assert np.all(np.abs(result.q[-1] - reference.q[-1]) <= tol_q)
    assert np.all(np.abs(result.v[-1] - reference.v[-1]) <= tol_v)
    assert np.ptp(reference.q[:, 0]) > 1.0, "the arm must fall"
    assert np.abs(reference.q[:, dynamics.robot.passive_v]).max() > 1e-4, "and bend"


def test_mujoco_implicit_error_is_first_order(falling_arm):
    """MuJoCo's implicit plant at sub-steps of 1/6 ms (1 ms, 6) and 1/8 ms (0.25 ms, 2):
    its error against the sub-stepped Pinocchio plant scales as the sub-step."""
    pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")
    from predictive_control.sim.mujoco_plant import MujocoPlant

    _, dynamics = falling_arm
    reference = fall(dynamics, "pinocchio")
    errors, steps = [], []
    for dt in (STEP_S, STEP_S / 4):
        result = fall(dynamics, MujocoPlant(dynamics.create_data(), dt), dt)
        errors.append(np.abs(result.q[-1] - reference.q[-1]).max())
        steps.append(result.meta["plant_integration"]["substep_s"])
    assert steps[0] / steps[1] == pytest.approx(4 / 3)
    assert errors[0] / errors[1] == pytest.approx(steps[0] / steps[1], rel=EULER_ORDER_RTOL)


@pytest.mark.slow
def test_track_says_what_the_plant_did(capsys, tmp_path):
    """``track`` on the lightly damped flexible arm (the suite's half circle, the paper's
    method: 2 s at 6 sub-steps) prints one note line with the plant's sub-steps and the
    mode that needs them, and keeps them in summary.json's meta."""
    from predictive_control.cli import main

    light = [f"--passive=A{i}:200:0.02" for i in (2, 3, 4, 6, 7, 8)]
    out = tmp_path / "run"
    argv = ["track", "flexible_arm", *light, "--q0=-0.5236,0,0,0,1.0472,0,0,0",
            "--radius", "0.1", "--path-duration", "2", "--hold", "0", "--method", "vpc-paper",
            "--quiet", "--no-plots", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    err = capsys.readouterr().err
    notes = [line for line in err.splitlines() if "sub-steps" in line]
    assert len(notes) == 1 and "6 RK4 sub-steps" in notes[0] and "2676 1/s" in notes[0]
    import json

    said = json.loads((out / "summary.json").read_text())["meta"]["plant_integration"]
    assert said["substeps"] == 6 and not said["plain"]


def test_mode_watch_checks_each_run_from_its_start(arm):
    """The fastest mode is due at a run's first step, then every RECHECK_INTERVAL_S, and
    again when time starts over (the same plant in a new run)."""
    from predictive_control.sim.substeps import RECHECK_INTERVAL_S, ModeWatch

    robot, _ = arm
    zero = np.zeros(8)
    watch = ModeWatch(robot, zero, zero, np.zeros(2))
    assert watch.due(0.0)
    watch.check(0.0, zero, zero, np.zeros(2))
    assert not watch.due(0.5 * RECHECK_INTERVAL_S) and watch.due(RECHECK_INTERVAL_S)
    watch.check(1.0, zero, zero, np.zeros(2))
    assert watch.due(0.0)
