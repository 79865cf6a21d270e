"""The limits' re-plan loop of a section (control/torque_limits.settle): which plan and
which torque set a section keeps when its active set settles, and when it does not."""

from __future__ import annotations

import numpy as np
import pytest

from predictive_control.control import multisegment
from predictive_control.control.multisegment import MultiSegmentSettings
from predictive_control.control.torque_limits import (
    ENTER_TOL,
    ActiveSet,
    TorqueLimits,
    settle,
)
from predictive_control.errors import NumericalError
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.sim.simulator import SimulationSettings, simulate

UPPER_NM = np.array([30.0, 24.0])
K = 4
HELD = np.zeros((K, 2))
HELD[1, 0] = 1.0
"""The set that holds motor 0's upper bound on segment 1."""


class _Plan:
    """A stand-in for a plan: its torque samples (K, 3, m) [N m]."""

    def __init__(self, samples: np.ndarray, name: str):
        self.samples, self.name = samples, name

    def torque_samples(self) -> np.ndarray:
        return self.samples


def _box() -> ActiveSet:
    return ActiveSet(TorqueLimits(UPPER_NM, ("A1", "A2")), K, weight=20.0)


def _plans() -> tuple[_Plan, _Plan]:
    """``held``: motor 0 on its bound on segment 1 (the plan of HELD), the rest inside;
    ``free``: the plan of the empty set, motor 0 beyond its bound on segment 1."""
    inside = np.full((K, 3, 2), 10.0)
    held = inside.copy()
    held[1, :, 0] = UPPER_NM[0]
    free = inside.copy()
    free[1, :, 0] = 1.2 * UPPER_NM[0]
    return _Plan(held, "held"), _Plan(free, "free")


def _cycle(box: ActiveSet):
    """(changed, resolve) of a set that never settles: it alternates between HELD and the
    empty set, and each re-plan is the plan of the set it is made with."""
    held, free = _plans()

    def changed(plan) -> bool:
        box.sign = np.zeros((K, 2)) if box.sign.any() else HELD.copy()
        return True

    def resolve():
        return held if box.sign.any() else free

    return changed, resolve


def test_holds_looks_at_the_free_pairs_only():
    """A plan holds the box when no free pair leaves it by more than ENTER_TOL; a held
    pair's torque is not looked at."""
    box = _box()
    samples = np.full((K, 3, 2), 10.0)
    samples[2, 1, 1] = UPPER_NM[1] * (1 + 0.5 * ENTER_TOL)  # within the tolerance
    assert box.holds(samples)
    samples[1, 0, 0] = -UPPER_NM[0] * (1 + 2 * ENTER_TOL)  # a free pair below the box
    assert not box.holds(samples)
    held = np.zeros((K, 2))
    held[1, 0] = -1.0
    assert box.holds(samples, held)


@pytest.mark.parametrize("iterations", [2, 4])
def test_an_unsettled_hard_set_keeps_its_last_plan_in_the_box(iterations):
    """When the set still changes at the cap and the last plan leaves the box, the section
    keeps the last plan that held it, and that plan's set."""
    box = _box()
    changed, resolve = _cycle(box)
    plan, replans = settle(_plans()[1], changed, resolve, iterations, box)
    assert (plan.name, replans) == ("held", iterations)
    assert np.array_equal(box.sign, HELD)


def test_an_unsettled_set_keeps_its_last_plan_when_it_holds_the_box():
    """An odd cap ends the same cycle on the plan that holds the box: that one is kept."""
    box = _box()
    changed, resolve = _cycle(box)
    plan, replans = settle(_plans()[1], changed, resolve, 3, box)
    assert (plan.name, replans) == ("held", 3)
    assert np.array_equal(box.sign, HELD)


def test_without_a_box_the_last_plan_is_kept():
    """With the penalty rows (no box given) the section keeps its last plan, as before."""
    box = _box()
    changed, resolve = _cycle(box)
    plan, _ = settle(_plans()[1], changed, resolve, 2, None)
    assert plan.name == "free"


def test_a_settled_set_keeps_its_plan_at_once():
    """A set that does not change keeps the first plan, without a re-plan."""
    box = _box()
    first = _plans()[0]
    box.sign = HELD.copy()
    plan, replans = settle(first, lambda plan: False, pytest.fail, 3, box)
    assert (plan, replans) == (first, 0)
    assert np.array_equal(box.sign, HELD)


def test_a_failed_replan_keeps_the_last_plan_and_its_set():
    """A re-plan that fails keeps the plan before it with the set it was made with."""
    box = _box()
    held = _plans()[0]
    box.sign = HELD.copy()

    def changed(plan) -> bool:
        box.sign = np.zeros((K, 2))
        return True

    def fail():
        raise NumericalError("singular")

    plan, replans = settle(held, changed, fail, 3, box)
    assert (plan, replans) == (held, 1)
    assert np.array_equal(box.sign, HELD)


@pytest.mark.parametrize(("bounds", "hard"), [("hard", True), ("penalty", False)])
def test_the_controller_gives_the_box_with_hard_bounds_only(monkeypatch, bounds, hard):
    """The multi-segment controller hands its torque set to the loop as the box with hard
    bounds, and no box with the penalty rows (whose plans lie just beyond the edge)."""
    seen = []

    def spy(plan, changed, resolve, iterations, box=None):
        seen.append(box)
        return settle(plan, changed, resolve, iterations, box)

    monkeypatch.setattr(multisegment, "settle", spy)
    bench = load_benchmark("3dof")
    settings = MultiSegmentSettings(
        horizon_s=0.4, segments=8, torque_bounds=bounds, torque_limits={"A1": 5.0, "A2": 5.0}
    )
    controller = registry.make_controller("vpc-multisegment", bench, settings)
    simulate(bench.dynamics, controller, bench.trajectory, bench.q0, np.zeros(3),
             SimulationSettings(duration_s=0.01), meta={})  # fmt: skip
    assert seen
    assert all((box is controller.active) if hard else box is None for box in seen)
