"""Every controller and section solver through one contract (the Crocoddyl-style test
factory): a new method is checked the moment it is registered.

Controllers: every method of the registry on the 3DoF benchmark arm, ZeroTorque, and the
peers that import here. Each is run twice by the simulator (0.1 s) and once more without
its open-loop fast path. Section solvers: each backend's plan is judged by its residuals
in the reference equations (the numpy Euler-Lagrange system), not by agreement with
another backend.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_segment_kernels import moving_points
from tolerances import flow_bound

from predictive_control import MultiSegmentSettings, TrackingTask
from predictive_control.control.contract import Controller, ControllerBase
from predictive_control.errors import SettingsTypeError
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.sim.simulator import SimulationSettings, ZeroTorque, simulate
from predictive_control.solvers.multisegment import solve_multisegment

RUN_S = 0.1
"""Each contract run: 20 re-plans at 5 ms."""


def _peers():
    """(name, build(problem)) of the peer controllers that import here."""
    from predictive_control.experiments.peers.acados_availability import acados_available
    from predictive_control.experiments.peers.availability import crocoddyl_available

    found = []
    if crocoddyl_available():
        from predictive_control.experiments.peers.crocoddyl_mpc import CrocoddylMPC
        from predictive_control.experiments.peers.crocoddyl_settings import CrocoddylMPCSettings

        found.append(("crocoddyl", lambda p: CrocoddylMPC(p.robot, p.trajectory,
                                                          CrocoddylMPCSettings())))  # fmt: skip
    if acados_available():
        from predictive_control.experiments.peers import AcadosMPC, AcadosMPCSettings

        found.append(("acados", lambda p: AcadosMPC(p.robot, p.trajectory, AcadosMPCSettings())))
    return found


def _controllers():
    cases = [(name, lambda p, n=name: registry.make_controller(n, p, None, 1e-3))
             for name in registry.METHODS if name != "ctc-original"]  # fmt: skip
    # ctc-original diverges at 0.53 s (the paper's finding): 0.1 s still runs it
    cases.append(("ctc-original", lambda p: registry.make_controller("ctc-original", p)))
    cases.append(("zero-torque", lambda p: ZeroTorque(p.dynamics.n_inputs)))
    cases.append(("excitation-pd", _excitation))
    return cases + _peers()


def _excitation(problem):
    """The identification's excitation PD about the benchmark start."""
    from predictive_control.identification.excitation import (
        ExcitationController,
        ExcitationSettings,
        MultiSine,
    )

    settings = ExcitationSettings()
    act = problem.robot.actuated_v
    refs = MultiSine(problem.q0[act], np.full(act.size, 0.3), settings)
    return ExcitationController(problem.dynamics, refs, settings, np.full(act.size, np.inf))


CONTROLLERS = _controllers()


@pytest.fixture(scope="module")
def problem():
    return load_benchmark("3dof")


class _PerStage(ControllerBase):
    """The controller without its fast path: the plant asks ``torque`` at every stage."""

    def __init__(self, inner):
        self.inner, self.name = inner, inner.name
        self.settings, self.limits = inner.settings, inner.limits

    def reset(self, t0, q, v):
        self.inner.reset(t0, q, v)

    def update(self, t, q, v, acceleration):
        self.inner.update(t, q, v, acceleration)

    def torque(self, t, q, v):
        return self.inner.torque(t, q, v)


def _run(problem, controller):
    return simulate(problem.dynamics, controller, problem.trajectory, problem.q0,
                    settings=SimulationSettings(duration_s=RUN_S))  # fmt: skip


@pytest.mark.parametrize(("name", "build"), CONTROLLERS, ids=[c[0] for c in CONTROLLERS])
def test_controller_meets_the_contract(problem, name, build):
    """The protocol's members are there; two runs after reset are identical; torques are
    finite, of shape (m,); the fast path gives the per-stage torques exactly; the section
    and solve times are consistent (one solve time per section, increasing section
    times inside the run, finite non-negative solve times)."""
    controller = build(problem)
    assert isinstance(controller, Controller), name
    first, second = _run(problem, controller), _run(problem, controller)
    m = problem.dynamics.n_inputs
    assert first.status == "ok", (name, first.message)
    assert first.tau.shape == (first.t.size, m) and np.all(np.isfinite(first.tau))
    assert np.array_equal(first.q, second.q) and np.array_equal(first.tau, second.tau), name
    per_stage = _run(problem, _PerStage(build(problem)))
    assert np.array_equal(first.q, per_stage.q), f"{name}: step_torques != torque at stages"
    assert np.array_equal(first.tau, per_stage.tau)
    sections, solves = np.asarray(controller.section_times), np.asarray(controller.solve_times)
    assert sections.shape == solves.shape
    assert np.all(np.diff(sections) > 0) and (sections.size == 0 or 0 <= sections[0])
    assert np.all(sections <= RUN_S + 1e-12)
    assert np.all(np.isfinite(solves)) and np.all(solves >= 0)
    if name.startswith("vpc"):
        interval = controller.settings.dt_apply_s
        assert sections.size == math.floor(RUN_S / interval + 1e-9) + 1  # one per interval


def test_a_controller_that_misses_the_contract_is_named(problem):
    """An object with reset/update/torque only is refused before the run, naming what it
    lacks and the base class that gives the defaults."""

    class Bare:
        name = "bare"

        def reset(self, t0, q, v):
            pass

        def update(self, t, q, v, acceleration):
            pass

        def torque(self, t, q, v):
            return np.zeros(2)

    with pytest.raises(SettingsTypeError, match="lacks settings, limits, step_torques") as info:
        _run(problem, Bare())
    assert "ControllerBase" in str(info.value)
    assert isinstance(info.value, TypeError)


SOLVERS = {
    "compiled": {},
    "banded": {"solver": "banded"},
    "dense": {"solver": "dense"},
}
"""The multi-segment section's backends (solvers/multisegment.py)."""


@pytest.mark.parametrize("backend", list(SOLVERS))
@pytest.mark.parametrize("arm", ["3dof", "4dof"])
def test_section_solver_backends_satisfy_the_reference_equations(backend, arm):
    """Each backend's plan of one section satisfies the reference system's equations
    (junction system, corner conditions, end conditions, per-segment constraints) to the
    flows' rounding (:func:`tolerances.flow_bound`), and its motion satisfies
    z' = A_k z + P_k phi inside the segments (central differences: truncation ~1e-8)."""
    bench = load_benchmark(arm)
    st = MultiSegmentSettings(segments=8, horizon_s=0.4)
    t, q, v, points = moving_points(bench, 8, 0.4)
    plan = solve_multisegment(bench.dynamics, TrackingTask(bench.trajectory), st, t, q, v,
                              points, **SOLVERS[backend])  # fmt: skip
    res = plan.residuals()
    for key in ("system", "corners", "end", "constraint"):
        assert res[key] < flow_bound(plan), (backend, key, res)
    assert res["ode"] < 1e-6, res


@pytest.mark.parametrize("method", ["vpc-paper", "vpc-multisegment"])
def test_every_plan_meets_the_plan_contract(problem, method):
    """The plans the predictive controllers keep are Plans (solvers/plan.py), the paper's
    closed form and the compiled multi-segment solve alike."""
    from predictive_control.control.paper import PredictiveSettings
    from predictive_control.solvers.plan import Plan

    settings = {"vpc-paper": [PredictiveSettings(section_solver="closed-form"),
                              PredictiveSettings(section_solver="compiled")],
                "vpc-multisegment": [None]}[method]  # fmt: skip
    for st in settings:
        controller = registry.make_controller(method, problem, st)
        _run(problem, controller)
        assert isinstance(controller.plan, Plan), type(controller.plan)
        assert np.isfinite(list(controller.plan.residuals().values())).all()


def test_controller_plant_and_logger_each_own_a_workspace(problem):
    """The controller's model, the plant and the problem share one description (the same
    robot and matrices) but no Pinocchio data: a planning thread cannot write into the
    plant's workspace."""
    from predictive_control.sim.plants import PlantSpec, build_plant

    controller = registry.make_controller("vpc-multisegment", problem)
    plant = build_plant(PlantSpec(), problem.dynamics, 1e-3)
    owners = [problem.dynamics, controller.dynamics, plant.dynamics,
              controller.solver.dynamics]  # fmt: skip
    assert all(d.robot is problem.dynamics.robot for d in owners)
    assert all(d.torque_map is problem.dynamics.torque_map for d in owners)
    assert controller.solver.dynamics is controller.dynamics  # the controller's parts share
    datas = {id(problem.dynamics.data), id(controller.dynamics.data), id(plant.dynamics.data)}
    assert len(datas) == 3


def test_a_new_workspace_gives_the_same_numbers_and_the_description_is_fixed(problem):
    """create_data(): forward dynamics, linearisation and the TCP equal the original's bit
    for bit; rebinding a description attribute is an AttributeError."""
    dyn = problem.dynamics
    other = dyn.create_data()
    rng = np.random.default_rng(4)
    q, v, tau = rng.normal(size=3), rng.normal(size=3), rng.normal(size=2)
    assert np.array_equal(dyn.forward_dynamics(q, v, tau), other.forward_dynamics(q, v, tau))
    a = rng.normal(size=3)
    for x, y in zip(dyn.linearise(q, v, a).__dict__.values(),
                    other.linearise(q, v, a).__dict__.values()):  # fmt: skip
        assert np.array_equal(x, y)
    assert np.array_equal(dyn.tcp_position(q), other.tcp_position(q))
    with pytest.raises(AttributeError, match="description"):
        other.torque_map = np.eye(2)
