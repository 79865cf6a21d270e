"""The closed loop's fast paths against the direct evaluations they replace: the applied
plan's tabulated stage torques, the plan states behind them, the compiled RK4 arithmetic
of the plant, Eq. (1)'s compiled right-hand side and Eq. (5) at many points."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from recorders import Recorder
from tolerances import sum_bound

from predictive_control import MultiSegmentSettings, PartitionedDynamics, load_robot
from predictive_control.control.contract import ControllerBase
from predictive_control.control.paper import PredictiveSettings
from predictive_control.errors import ModelWarning
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.model.passive_joints import PassiveJoint
from predictive_control.sim import step_kernels
from predictive_control.sim.plants import PinocchioPlant
from predictive_control.sim.simulator import DivergenceBounds, SimulationSettings, simulate

TABLE_TOL = sum_bound(64, growth=100.0)
"""Tabulated against directly evaluated torque, relative to the largest |tau|: the same
formula on the same plan states, its sums (up to ~64 products of the plan's state and
basis) in another order; the torque is a difference of terms up to ~100 times its size
(the inertial and spring terms of a near-static arm)."""
ROUNDING_TOL = sum_bound(8)
"""Compiled against numpy arithmetic of the same expression, relative: the same
operations, whose few sums (of up to f + 2 terms) a CPU may fuse or reorder (exactly
equal on IEEE hardware without fused multiply-adds)."""
PLANT_STEP_S = 1e-3
RUN_S = 0.03
"""Long enough for six sections (and, with a delay, pending plans)."""

H_GENERAL_3DOF = np.array([[1.0, 0.5], [0.2, 1.0], [0.3, -0.4]])
"""Two motors driving all three joints (a general actuation matrix, not a selection)."""

MULTISEGMENT_VARIANTS = {
    "planned, observer": MultiSegmentSettings(),
    "no observer": MultiSegmentSettings(disturbance_observer=False),
    "linear evaluation": MultiSegmentSettings(torque_evaluation="linear"),
    "torque rate": MultiSegmentSettings(w_torque_rate=0.003),
    # (the first 30 ms need at most ~0.4 N m: limits that bind there)
    "torque limits": MultiSegmentSettings(torque_limits={"A1": 0.25, "A2": 0.2}),
    "delay on the stage grid": MultiSegmentSettings(delay_s=0.0015),
}


def _run(method: str, settings):
    problem = load_benchmark("3dof")
    controller = registry.make_controller(method, problem, settings, PLANT_STEP_S)
    recorder = Recorder(controller)
    dyn = problem.dynamics
    result = simulate(
        dyn, recorder, problem.trajectory, problem.q0, settings=SimulationSettings(RUN_S)
    )
    assert result.status == "ok", result.message
    return controller, recorder


def _direct(controller, applied, t: float) -> np.ndarray:
    """The torque evaluated at t without the table (the path of any other time)."""
    return controller.limits.clip(controller._torque(applied, t, None))


@pytest.mark.parametrize("variant", list(MULTISEGMENT_VARIANTS))
def test_tabulated_stage_torques_are_the_directly_evaluated_ones(variant):
    """At every stage time s_j = j h / 2 of every applied plan's application interval, the
    table holds the torque the direct evaluation gives (Eq. (5) on the planned motion, the
    linearised torque rows, or the plan's torque state; clipped to the limits)."""
    controller, recorder = _run("vpc-multisegment", MULTISEGMENT_VARIANTS[variant])
    assert len(recorder.applied) >= 5
    n = int(round(2 * controller.dt_apply_s / PLANT_STEP_S)) + 1
    for applied in recorder.applied:
        table = controller.stage_torques(applied, n)
        direct = np.array([_direct(controller, applied, applied.t_start + j * PLANT_STEP_S / 2)
                           for j in range(n)])  # fmt: skip
        scale = max(np.abs(direct).max(), 1.0)
        assert np.abs(np.array(table[:n]) - direct).max() <= TABLE_TOL * scale, variant
    if variant == "torque limits":
        upper = controller.limits.upper
        clipped = [tau for _, _, tau in recorder.calls if np.any(np.abs(tau) >= upper - 1e-12)]
        assert clipped, "the limits never bound: the clipping was not exercised"


def test_paper_method_tabulates_its_stage_torques_too():
    """The paper's controller (closed-form section, cached powers of the step exponential)
    gets the same table as its direct evaluation at every stage time."""
    controller, recorder = _run("vpc-paper", PredictiveSettings())
    n = int(round(2 * controller.dt_apply_s / PLANT_STEP_S)) + 1
    for applied in recorder.applied:
        table = np.array(controller.stage_torques(applied, n)[:n])
        direct = np.array([_direct(controller, applied, applied.t_start + j * PLANT_STEP_S / 2)
                           for j in range(n)])  # fmt: skip
        assert np.abs(table - direct).max() <= TABLE_TOL * max(np.abs(direct).max(), 1.0)


def test_torques_the_plant_received_are_the_direct_ones():
    """Every torque the plant was handed in a closed-loop run with the observer on is the
    direct evaluation of the plan applied at that stage time (the table is looked up at
    the right index, across plan changes)."""
    controller, recorder = _run("vpc-multisegment", MultiSegmentSettings())
    checked = 0
    for t, applied, tau in recorder.calls:
        if applied is None:
            continue
        direct = _direct(controller, applied, t)
        assert np.abs(tau - direct).max() <= TABLE_TOL * max(np.abs(direct).max(), 1.0), t
        checked += 1
    assert checked >= 4 * int(RUN_S / PLANT_STEP_S) - 4


def test_table_extends_past_the_application_interval():
    """Asked for stage times beyond one application interval (a plan that stays applied
    longer) and beyond the plan's first segment, the table goes on with the direct values."""
    controller, recorder = _run("vpc-multisegment", MultiSegmentSettings())
    applied = recorder.applied[-1]
    plan = applied.plan
    n = int(round(2 * 1.5 * plan.segment_s / PLANT_STEP_S))  # into the second segment
    table = np.array(controller.stage_torques(applied, n)[:n])
    direct = np.array([_direct(controller, applied, applied.t_start + j * PLANT_STEP_S / 2)
                       for j in range(n)])  # fmt: skip
    assert np.abs(table - direct).max() <= TABLE_TOL * max(np.abs(direct).max(), 1.0)


@pytest.mark.parametrize("method", ["vpc-multisegment", "vpc-paper"])
def test_stage_states_are_the_cached_propagation(method):
    """A plan's stage_states(count, step) row j is state_near_start(j step, step), inside
    and beyond the stretch the cached propagation covers."""
    settings = MultiSegmentSettings() if method == "vpc-multisegment" else PredictiveSettings()
    _, recorder = _run(method, settings)
    plan = recorder.applied[-1].plan
    step = PLANT_STEP_S / 2
    count = 70 if method == "vpc-multisegment" else 20  # past segment 0 (25 ms) / within
    Z = plan.stage_states(count, step)
    for j in range(count):
        reference = plan.state_near_start(j * step, step)
        np.testing.assert_allclose(Z[j], reference, rtol=0, atol=0, err_msg=f"j={j}")


@pytest.mark.parametrize("actuation", ["selection", "general"])
def test_compiled_rk4_step_is_the_numpy_step(actuation):
    """The plant's compiled RK4 step (Euclidean configurations) gives the numpy step's
    state, for a torque that depends on time and state."""
    options = {} if actuation == "selection" else {"actuation_matrix": H_GENERAL_3DOF}
    robot = load_robot("planar_3dof", load_visuals=False, **options)
    dyn = PartitionedDynamics(robot)
    plant = PinocchioPlant(dyn, PLANT_STEP_S)
    rng = np.random.default_rng(3)

    def torque(t, q, v):
        return 5.0 * np.array([math.sin(50 * t), math.cos(30 * t)]) - 0.3 * v[:2] + q[1:]

    for _ in range(5):
        q, v, t = rng.normal(size=3), rng.normal(size=3), float(rng.uniform(0, 1))
        plant.start(t, q, v, torque)
        fast = plant.advance()
        slow = plant._advance_manifold()
        for x, y in zip(fast, slow):
            np.testing.assert_allclose(x, y, rtol=ROUNDING_TOL, atol=ROUNDING_TOL)


@pytest.mark.parametrize("actuation", ["selection", "general"])
def test_compiled_forward_dynamics_is_aba_of_the_numpy_right_hand_side(actuation):
    """forward_dynamics (compiled H tau + tau_passive + force) is Pinocchio's ABA of the
    numpy expression with Robot.passive_torque, with and without a further force."""
    options = {} if actuation == "selection" else {"actuation_matrix": H_GENERAL_3DOF}
    robot = load_robot("planar_3dof", load_visuals=False, **options)
    dyn = PartitionedDynamics(robot)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, v, tau, force = rng.normal(size=3), rng.normal(size=3), rng.normal(size=2), None
        for force in (None, rng.normal(size=3)):
            rhs = robot.H @ tau + robot.passive_torque(q, v)
            if force is not None:
                rhs = rhs + force
            reference = pin.aba(robot.model, robot.model.createData(), q, v, rhs)
            np.testing.assert_allclose(
                dyn.forward_dynamics(q, v, tau, force), reference, rtol=ROUNDING_TOL, atol=1e-12
            )


@pytest.mark.parametrize("points", [1, 11, 40])
def test_torque_many_is_eq5_point_by_point(points):
    """torque_many (stacked RNEA, in chunks past 48 DoF, and a compiled Eq. (5)) is
    torque() at each point, with the further force subtracted, for a general H."""
    robot = load_robot("planar_3dof", load_visuals=False, actuation_matrix=H_GENERAL_3DOF)
    dyn = PartitionedDynamics(robot)
    rng = np.random.default_rng(7)
    Q, V, A = (rng.normal(size=(points, 3)) for _ in range(3))
    force = rng.normal(size=3)
    many = dyn.torque_many(Q, V, A, force)
    for k in range(points):
        generalised = dyn.inverse_dynamics(Q[k], V[k], A[k]) - force
        # the same RNEA on the stacked model and a compiled Eq. (5): reordered sums of ~f
        # products on torques of ~10 N m
        np.testing.assert_allclose(many[k], dyn.torque_map @ generalised, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(
        dyn.torque_many(Q, V, A), [dyn.torque(*x) for x in zip(Q, V, A)], rtol=1e-13, atol=1e-12
    )


def test_torque_many_on_a_manifold_configuration():
    """torque_many on a robot with a continuous joint ((cos, sin) coordinates) is torque()
    point by point."""
    with warnings.catch_warnings():  # the pendulum's motor damping is named, not modelled
        warnings.simplefilter("ignore", ModelWarning)
        robot = load_robot(
            "double_pendulum_continuous",
            load_visuals=False,
            passive=[PassiveJoint("joint2", 5.0, 0.3, 0.4)],
        )
    dyn = PartitionedDynamics(robot)
    rng = np.random.default_rng(9)
    Q = np.array([pin.randomConfiguration(robot.model) for _ in range(4)])
    V, A = rng.normal(size=(4, robot.nv)), rng.normal(size=(4, robot.nv))
    np.testing.assert_allclose(
        dyn.torque_many(Q, V, A), [dyn.torque(*x) for x in zip(Q, V, A)], rtol=1e-13, atol=1e-12
    )


@pytest.mark.parametrize(
    ("case", "inside"),
    [
        ("ordinary", True),
        ("nan configuration", False),
        ("speed over", False),
        ("nan speed", False),
        ("error over", False),
        ("torque over", False),
        ("nan torque", False),
    ],
)
def test_within_bounds_flags_every_step_the_full_check_would_stop(case, inside):
    """The compiled bounds test is True only where the simulator's full check passes (it
    is the guard in front of that check)."""
    bounds = DivergenceBounds(max_speed=10.0, max_tracking_error_m=0.5, max_torque=50.0)
    q, v, tau = np.array([0.1, 0.2, 0.3]), np.array([1.0, -2.0, 3.0]), np.array([5.0, -6.0])
    tcp, axes, desired = np.array([0.3, 0.4, 0.0]), np.array([0, 1]), np.array([0.3, 0.35])
    if case == "nan configuration":
        q[1] = np.nan
    elif case == "speed over":
        v[2] = -11.0
    elif case == "nan speed":
        v[0] = np.nan
    elif case == "error over":
        desired[0] = -0.3
    elif case == "torque over":
        tau[1] = 51.0
    elif case == "nan torque":
        tau[0] = np.nan
    limits = (bounds.max_speed, bounds.max_tracking_error_m, bounds.max_torque)
    assert step_kernels.within_bounds(q, v, tau, tcp, axes, desired, *limits) is inside


def test_finite_state_flags_any_non_finite_entry():
    """finite_state is False for a NaN or an infinity in q or v, True otherwise."""
    q, v = np.zeros(3), np.ones(3)
    assert step_kernels.finite_state(q, v)
    for array, value in ((q, np.nan), (v, np.inf), (v, -np.inf)):
        bad = array.copy()
        bad[1] = value
        args = (bad, v) if array is q else (q, bad)
        assert not step_kernels.finite_state(*args)


def test_delay_off_the_stage_grid_falls_back_to_direct_evaluation():
    """With a delay that puts the plans' starts between stage times, the plant's torques
    are the direct evaluations (the table covers stage times only)."""
    settings = replace(MULTISEGMENT_VARIANTS["no observer"], delay_s=0.0007)
    controller, recorder = _run("vpc-multisegment", settings)
    for t, applied, tau in recorder.calls:
        if applied is not None and applied.t_start > 0:
            np.testing.assert_allclose(tau, _direct(controller, applied, t), rtol=0, atol=0)


class _PerStage(ControllerBase):
    """A controller passed through without its ``step_torques`` (ControllerBase's: None):
    the plant asks for the torque at every stage (the path the open-loop one must
    reproduce)."""

    def __init__(self, controller):
        self.controller, self.name = controller, controller.name

    def reset(self, t0, q, v):
        self.controller.reset(t0, q, v)

    def update(self, t, q, v, acceleration):
        self.controller.update(t, q, v, acceleration)

    def torque(self, t, q, v):
        return self.controller.torque(t, q, v)

    section_times = property(lambda self: self.controller.section_times)
    solve_times = property(lambda self: self.controller.solve_times)


OPEN_LOOP_CASES = {
    **{name: ("vpc-multisegment", settings) for name, settings in MULTISEGMENT_VARIANTS.items()},
    "paper": ("vpc-paper", PredictiveSettings()),
}


@pytest.mark.parametrize("case", list(OPEN_LOOP_CASES))
def test_open_loop_steps_are_the_per_stage_steps(case):
    """The plant integrating a step from the controller's stage torques taken in advance
    (step_torques, start_open_loop) runs the closed loop of the per-stage torque calls bit
    for bit (the same compiled arithmetic in the same order), and step_torques gives what
    torque gives at the three stage times."""
    method, settings = OPEN_LOOP_CASES[case]
    problem = load_benchmark("3dof")
    runs, used = [], []
    for wrap in (lambda c: c, _PerStage):
        controller = registry.make_controller(method, problem, settings, PLANT_STEP_S)
        calls = []
        if wrap is not _PerStage:
            original = controller.step_torques

            def spy(t, dt_s, original=original, calls=calls):
                known = original(t, dt_s)
                calls.append(known is not None)
                return known

            controller.step_torques = spy
        result = simulate(
            problem.dynamics, wrap(controller), problem.trajectory, problem.q0,
            settings=SimulationSettings(RUN_S),
        )  # fmt: skip
        assert result.status == "ok", result.message
        runs.append(result)
        used.append(calls)
    if case.startswith("delay"):  # both paths ran: the per-stage one while a plan pends
        assert 0 < sum(used[0]) < len(used[0])
    else:  # the open-loop path on every step (the first plan applies from t = 0)
        assert all(used[0])
    fast, slow = runs
    for name in ("q", "v", "a", "tau", "tcp"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    # step_torques against torque at the stage times of the last plan's interval
    controller = registry.make_controller(method, problem, settings, PLANT_STEP_S)
    simulate(problem.dynamics, controller, problem.trajectory, problem.q0,
             settings=SimulationSettings(RUN_S))  # fmt: skip
    t = controller._applied.t_start + PLANT_STEP_S
    known = controller.step_torques(t, PLANT_STEP_S)
    if known is not None:
        for tau, s in zip(known, (t, t + PLANT_STEP_S / 2, t + PLANT_STEP_S)):
            np.testing.assert_array_equal(tau, controller.torque(s, None, None))


def test_open_loop_step_with_a_non_finite_torque_ends_as_the_per_stage_one():
    """A non-finite torque taken in advance goes through the per-stage call (the
    simulator's check): the run ends at the same step with the same reason."""
    problem = load_benchmark("3dof")
    results = []
    for per_stage in (False, True):
        controller = registry.make_controller(
            "vpc-multisegment", problem, MultiSegmentSettings(), PLANT_STEP_S
        )
        original_torque = controller.torque

        def torque(t, q, v, original_torque=original_torque):
            tau = original_torque(t, q, v)
            return np.full_like(tau, np.nan) if t > 0.0104 else tau  # from a later stage

        original_known = controller.step_torques

        def step_torques(t, dt_s, original_known=original_known):
            known = original_known(t, dt_s)
            if known is None:
                return None
            times = (t, t + dt_s / 2, t + dt_s)
            return tuple(np.full_like(x, np.nan) if s > 0.0104 else x
                         for x, s in zip(known, times))  # fmt: skip

        controller.torque, controller.step_torques = torque, step_torques
        run = _PerStage(controller) if per_stage else controller
        results.append(simulate(
            problem.dynamics, run, problem.trajectory, problem.q0,
            settings=SimulationSettings(RUN_S),
        ))  # fmt: skip
    fast, slow = results
    assert fast.status == slow.status == "diverged"
    assert "non-finite torque" in fast.message and fast.message == slow.message
    assert fast.t.size == slow.t.size and fast.diverged_at_s == slow.diverged_at_s
    np.testing.assert_array_equal(fast.q, slow.q)


@pytest.mark.parametrize("method", ["vpc-multisegment", "vpc-paper"])
def test_stage_points_are_the_stage_states_split(method):
    """A plan's stage_points(first, count, step, q_start) are q_start + y, y', y'' of its
    stage_states rows first .. first + count - 1, bit for bit: computed with the
    propagation (cold cache), from the cache, and beyond segment 0."""
    settings = MultiSegmentSettings() if method == "vpc-multisegment" else PredictiveSettings()
    _, recorder = _run(method, settings)
    applied = recorder.applied[-1]
    plan, q_start, step = applied.plan, applied.q_start, PLANT_STEP_S / 2
    beyond = int(plan.segment_s / step) + 5  # a few stage times into segment 1
    cases = [(0, 11), (3, 8), (0, 1)]
    if method == "vpc-multisegment":
        cases.append((beyond - 20, 20))
    plan._step_cache.clear()
    for first, count in cases:  # the first case with the cache empty
        Q, V, A = plan.stage_points(first, count, step, q_start)
        Z = plan.stage_states(first + count, step)[first:]
        lay = plan.layout
        for got, want in ((Q, q_start + Z[:, lay.y0]), (V, Z[:, lay.y1]), (A, Z[:, lay.y2])):
            assert got.flags.c_contiguous
            np.testing.assert_array_equal(got, want, err_msg=f"{first}, {count}")


def test_log_step_writes_the_rows_and_checks_the_bounds():
    """log_step sets row k of the log to the step's (q, v, a, tau, tcp) side by side, in
    the columns log_columns names, leaves the other rows alone, and returns within_bounds
    of the step."""
    rng = np.random.default_rng(11)
    q, v, a, tau, tcp = (rng.normal(size=n) for n in (3, 3, 3, 2, 3))
    columns = step_kernels.log_columns(3, 3, 2)
    log = np.full((4, 14), np.nan)
    axes, desired = np.array([0, 1]), rng.normal(size=(4, 2))
    for limits in ((10.0, 10.0, 10.0), (10.0, 1e-3, 10.0)):
        inside = step_kernels.log_step(2, q, v, a, tau, tcp, log, axes, desired, *limits)
        assert inside is step_kernels.within_bounds(q, v, tau, tcp, axes, desired[2], *limits)
    assert not step_kernels.log_step(2, q, v, a, tau, tcp, log, axes, desired, 10.0, 1e-3, 10.0)
    assert [c.stop - c.start for c in columns] == [3, 3, 3, 2, 3] and columns[-1].stop == 14
    for c, value in zip(columns, (q, v, a, tau, tcp)):
        np.testing.assert_array_equal(log[2, c], value)
    assert np.isnan(np.delete(log, 2, axis=0)).all()


def _open_loop_step_case(seed: int):
    """A 3DoF plant, a state and three finite stage torques."""
    robot = load_robot("planar_3dof", load_visuals=False)
    plant = PinocchioPlant(PartitionedDynamics(robot), PLANT_STEP_S)
    rng = np.random.default_rng(seed)
    q, v, t = rng.normal(size=3), rng.normal(size=3), float(rng.uniform(0, 1))
    known = tuple(rng.normal(size=2) * 5.0 for _ in range(3))
    return plant, q, v, t, known


def _never(t, q, v):
    raise AssertionError("the stage torque was called though the torques were known")


def test_step_open_loop_is_start_open_loop_then_advance():
    """The whole open-loop step in one call gives start_open_loop's (q'', tau) and then
    advance's (q+, v+) bit for bit, with the finiteness of the new state."""
    for seed in range(4):
        plant, q, v, t, known = _open_loop_step_case(seed)
        a, tau, q_new, v_new, finite = plant.step_open_loop(t, q, v, _never, known)
        a_ref, tau_ref = plant.start_open_loop(t, q, v, _never, known)
        q_ref, v_ref = plant.advance()
        for x, y in ((a, a_ref), (tau, tau_ref), (q_new, q_ref), (v_new, v_ref)):
            np.testing.assert_array_equal(x, y)
        assert finite is True


def test_step_open_loop_leaves_non_finite_torques_to_the_per_stage_path():
    """A first known torque that is not finite: nothing is begun (None). A later one: the
    step is begun as start_open_loop begins it, and advance finishes it through the stage
    torque, as before."""
    plant, q, v, t, known = _open_loop_step_case(7)
    nan = np.full(2, np.nan)
    assert plant.step_open_loop(t, q, v, _never, (nan, known[1], known[2])) is None
    later = (known[0], known[1], nan)
    calls = []

    def torque(t_, q_, v_):
        calls.append(t_)
        return nan

    a, tau, q_new, v_new, finite = plant.step_open_loop(t, q, v, torque, later)
    assert q_new is None and v_new is None and finite is False and not calls
    a_ref, _ = plant.start_open_loop(t, q, v, torque, later)
    np.testing.assert_array_equal(a, a_ref)
    np.testing.assert_array_equal(tau, known[0])
    q_end, v_end = plant.advance()
    assert calls == [t + PLANT_STEP_S]  # the last stage went through the stage torque
    assert not step_kernels.finite_state(q_end, v_end)


def test_open_loop_kernels_are_the_stage_kernels_on_one_work_array():
    """open_loop_start's force is forward_dynamics' right-hand side (_generalised_force
    with no further force), open_loop_stage writes stage_force's state and force into the
    work array's rows (keeping the previous slope), open_loop_update is
    rk4_update_finite of those rows, all bit for bit; a torque that is not finite gives
    False and leaves the force row (open_loop_start: the whole array) unwritten."""
    from predictive_control.model.dynamics import _generalised_force

    plant, q, v, _, known = _open_loop_step_case(3)
    terms, h = plant.dynamics.force_terms, PLANT_STEP_S
    rng = np.random.default_rng(5)
    W = np.full((step_kernels.OPEN_LOOP_ROWS, 3), np.nan)
    assert step_kernels.open_loop_start(q, v, known[0], terms, W)
    force = np.empty(3)
    _generalised_force(terms, known[0], q, v, np.zeros(3), force)
    np.testing.assert_array_equal(W[8], force)
    np.testing.assert_array_equal(W[:2], [q, v])
    slopes, dq = rng.normal(size=(4, 3)), v
    for k, step, tau in ((1, h / 2, known[1]), (2, h / 2, known[1]), (3, h, known[2])):
        q_s, v_s, out = np.empty(3), np.empty(3), np.empty(3)
        assert step_kernels.stage_force(q, v, dq, slopes[k - 1], step, terms, tau, q_s, v_s, out)
        assert step_kernels.open_loop_stage(W, k, slopes[k - 1], tau, step, terms)
        for got, want in ((W[2 * k], q_s), (W[2 * k + 1], v_s), (W[8], out),
                          (W[8 + k], slopes[k - 1])):  # fmt: skip
            np.testing.assert_array_equal(got, want)
        dq = v_s
    new, ref = (np.empty(3), np.empty(3)), (np.empty(3), np.empty(3))
    finite = step_kernels.open_loop_update(W, slopes[3], h, *new)
    args = (q, v, W[3], W[5], W[7], *slopes[:3], slopes[3], h)
    assert finite is step_kernels.rk4_update_finite(*args, *ref) is True
    np.testing.assert_array_equal(new, ref)
    nan = np.full(2, np.nan)
    before = W.copy()
    assert not step_kernels.open_loop_stage(W, 2, slopes[1], nan, h / 2, terms)
    np.testing.assert_array_equal(W[8], before[8])
    fresh = np.full_like(W, 7.0)
    assert not step_kernels.open_loop_start(q, v, nan, terms, fresh)
    assert (fresh == 7.0).all()


def test_rk4_update_finite_is_the_update_and_its_finite_check():
    """rk4_update_finite writes rk4_update's state bit for bit and returns finite_state's
    verdict on it, for finite and non-finite slopes."""
    rng = np.random.default_rng(5)
    for bad in (None, np.nan, np.inf):
        args = [rng.normal(size=3) for _ in range(9)]
        if bad is not None:
            args[6][1] = bad  # a stage's acceleration
        out, ref = (np.empty(3), np.empty(3)), (np.empty(3), np.empty(3))
        verdict = step_kernels.rk4_update_finite(*args, PLANT_STEP_S, *out)
        step_kernels.rk4_update(*args, PLANT_STEP_S, *ref)
        np.testing.assert_array_equal(out[0], ref[0])
        np.testing.assert_array_equal(out[1], ref[1])
        assert verdict == step_kernels.finite_state(*ref) == (bad is None)
