"""Hard torque bounds (solvers/hard_torque.py): a saturated motor's torque as a constraint
row of its segment, checked against the plan's own equations, the numpy reference solver,
the plain plan and the sign of the bound's multiplier."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_segment_kernels import moving_points
from tolerances import flow_bound

from predictive_control import MultiSegmentSettings
from predictive_control.errors import SettingsError
from predictive_control.solvers.hard_torque import HardTorqueSolver, torque_multipliers
from predictive_control.solvers.multisegment import SectionSolver, default_cost

K = 8
H = 0.4
SAME_SOLUTION_TOL = 1e-9
"""Two solvers of one exact solution (compiled flows and elimination against numpy's
expm and banded LU) agree to rounding, relative to the state's scale (as in
test_segment_kernels)."""


@pytest.fixture(scope="module")
def section(arm3):
    """A section of the 3DoF arm in motion, its plain plan, and bounds on two (segment,
    motor) pairs: motor 0 held at 80 % of its planned peak on segment 0 (the bound holds
    it back), motor 1 at 1.5x its planned mean on segment 3 (the bound pushes it out)."""
    bench, dyn, task = arm3
    st = MultiSegmentSettings(segments=K, horizon_s=H)
    t, q, v, points = moving_points(bench, K, H)
    plain = SectionSolver(dyn, task, st, torque_model=True).solve(t, q, v, points)
    tau = plain.torque_samples()
    m = dyn.n_inputs
    active, target = np.zeros((K, m)), np.zeros((K, m))
    peak = tau[0, np.argmax(np.abs(tau[0, :, 0])), 0]
    active[0, 0], target[0, 0] = 1.0, 0.8 * peak
    active[3, 1], target[3, 1] = 1.0, 1.5 * tau[3, :, 1].mean()
    cost = replace(default_cost(dyn, st), limit_weight=20.0)
    return dyn, task, st, (t, q, v, points), plain, active, target, cost


def _hard_plan(section, solver="compiled", active=None):
    dyn, task, st, (t, q, v, points), _, on, target, cost = section
    hard = HardTorqueSolver(dyn, task, st, solver, cost=cost, torque_model=True)
    on = on if active is None else active
    return hard.solve(t, q, v, points, limit_w=on, limit_target=target)


def test_active_bounds_hold_the_torque_on_the_edge(section):
    """On an active (segment, motor) pair the plan's torque equals the bound at the
    segment's start, middle and end (the constraint row, to the flows' rounding), and the
    plan satisfies its own equations (ODEs, corners, end and constraint rows)."""
    plan = _hard_plan(section)
    target = section[6]
    tau = plan.torque_samples()
    for k, j in ((0, 0), (3, 1)):
        scale = np.abs(plan.starts[k]).max() / max(abs(target[k, j]), 1.0)
        assert np.allclose(tau[k, :, j], target[k, j], rtol=flow_bound(plan) * scale, atol=0)
    res = plan.residuals()
    for key in ("system", "corners", "end", "constraint"):
        assert res[key] < flow_bound(plan), res


def test_compiled_and_numpy_hard_plans_agree(section):
    """The compiled kernels (null slots in the compiled Euler-Lagrange build) and the numpy
    reference (dense junction solve) give the same hard plan."""
    compiled, dense = _hard_plan(section), _hard_plan(section, "dense")
    scale = np.abs(dense.starts).max()
    assert np.abs(compiled.starts - dense.starts).max() <= SAME_SOLUTION_TOL * scale


def test_inactive_slots_leave_the_plan_unchanged(section):
    """With no pair active the motors' slots hold no constraint: the motion (y, y' at every
    segment start) is the plain plan's."""
    plan = _hard_plan(section, active=np.zeros_like(section[5]))
    plain = section[4]
    for name in ("y0", "y1"):
        a, b = (
            plan.starts[:, getattr(plan.layout, name)],
            plain.starts[:, getattr(plain.layout, name)],
        )
        assert np.abs(a - b).max() <= SAME_SOLUTION_TOL * np.abs(b).max()
    assert np.all(torque_multipliers(plan, section[0].n_constraints) == 0.0)


def test_without_torque_terms_every_slot_is_inactive(section):
    """Planned without torque-limit terms (the joint limits' rows alone active, as the
    controller asks then), the hard solver gives the plan with every slot inactive."""
    dyn, task, st, (t, q, v, points), _, on, _, cost = section
    hard = HardTorqueSolver(dyn, task, st, cost=cost, torque_model=True)
    bare = hard.solve(t, q, v, points)
    inactive = _hard_plan(section, active=np.zeros_like(on))
    assert np.array_equal(bare.starts, inactive.starts)


def test_the_multiplier_says_whether_a_bound_holds_the_motor_back(section):
    """sign x mu > 0 where the bound holds the torque back (the active set keeps it) and
    < 0 where it pushes the torque outward (the active set drops it)."""
    plan = _hard_plan(section)
    target = section[6]
    mu = torque_multipliers(plan, section[0].n_constraints)
    assert np.sign(target[0, 0]) * mu[0, 0] > 0
    assert np.sign(target[3, 1]) * mu[3, 1] < 0


def test_torque_bounds_setting_is_checked():
    """An unknown way of holding the torque limits is refused when the settings are made."""
    with pytest.raises(SettingsError, match="torque_bounds"):
        MultiSegmentSettings(torque_bounds="soft")
