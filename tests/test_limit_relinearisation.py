"""MultiSegmentSettings.limit_relinearisation: the re-plans of the limits' active sets
linearised at the states of the plan before each of them (docs/guide/limits.md)."""

from __future__ import annotations

import numpy as np
import pytest

from predictive_control.control import multisegment
from predictive_control.control.multisegment import MultiSegmentController, MultiSegmentSettings
from predictive_control.errors import SettingsError
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.sim.simulator import SimulationSettings

GAP_RATIO = 0.5
"""The re-linearised plans' median consistency gap against the plain ones' at most (a
Gauss-Newton step per active-set change: measured 0.0025 against 0.014 rad on the first
3 s of the 30 / 24 N m case at K 48, so a factor 5 below this bound)."""


def _controller(bench, relinearise: bool, segments: int = 8, limits=(1.0, 1.0), **extra):
    settings = MultiSegmentSettings(
        horizon_s=0.4 if segments == 8 else 0.8,
        segments=segments,
        torque_bounds="hard",
        torque_limits={"A1": limits[0], "A2": limits[1]},
        limit_relinearisation=relinearise,
        **extra,
    )
    return registry.make_controller("vpc-multisegment", bench, settings)


def test_the_setting_is_a_boolean():
    """A non-boolean limit_relinearisation is refused when the settings are built."""
    with pytest.raises(SettingsError):
        MultiSegmentSettings(limit_relinearisation="yes")


@pytest.mark.parametrize("relinearise", [False, True])
def test_each_replan_is_linearised_where_the_plan_before_it_lies(monkeypatch, relinearise):
    """With the setting, every re-plan of the active-set loop is solved at the
    mid-segment states of the plan the sets were updated from; without it, at the
    section's own points (those of its first plan)."""
    bench = load_benchmark("3dof")
    controller = _controller(bench, relinearise)
    solved = []  # (points, plan) of every solve, in order
    for solver in (controller.solver, controller.limited_solver):
        original = solver.solve

        def spy(t, q, v, points, *args, _original=original, **kwargs):
            plan = _original(t, q, v, points, *args, **kwargs)
            solved.append((points, plan))
            return plan

        monkeypatch.setattr(solver, "solve", spy)
    checked = []
    settle = multisegment.settle

    def settle_spy(plan, changed, resolve, iterations, box=None):
        section_points = next(p for p, solution in solved if solution is plan)
        last = []

        def changed_spy(candidate):
            last.append(candidate)
            return changed(candidate)

        def resolve_spy():
            expected = controller._points_on(last[-1], 0.0) if relinearise else section_points
            out = resolve()
            for got, want in zip(solved[-1][0], expected):
                np.testing.assert_array_equal(got, want)
            checked.append(True)
            return out

        return settle(plan, changed_spy, resolve_spy, iterations, box)

    monkeypatch.setattr(multisegment, "settle", settle_spy)
    bench.simulate(controller, SimulationSettings(duration_s=0.2))
    assert len(checked) > 0, "no active-set re-plan in the run: the check did not run"


@pytest.mark.slow
def test_relinearised_replans_lie_nearer_their_linear_models(monkeypatch):
    """Where the 30 / 24 N m limits bind hard (the first 3 s of the 3DoF benchmark, H 0.8
    s, K 48, 8 iterations), the plans kept after active-set re-plans have a median
    consistency gap at most GAP_RATIO of the plain re-plans' (their points are the
    states of the plan they follow, not of the section's first plan)."""
    bench = load_benchmark("3dof")
    original = MultiSegmentController._plan
    medians = {}
    for relinearise in (False, True):
        gaps = []

        def spy(self, t, q, v, a, _gaps=gaps):
            before = self.limit_replans
            original(self, t, q, v, a)
            if self.limit_replans > before:
                _gaps.append(self.plan.consistency_gap)

        monkeypatch.setattr(MultiSegmentController, "_plan", spy)
        controller = _controller(
            bench, relinearise, segments=48, limits=(30.0, 24.0), max_limit_iterations=8
        )
        result = bench.simulate(controller, SimulationSettings(duration_s=3.0))
        assert result.status == "ok"
        assert len(gaps) > 100, f"only {len(gaps)} sections re-planned"
        medians[relinearise] = float(np.median(gaps))
    assert medians[True] <= GAP_RATIO * medians[False], medians


def test_command_line_options_reach_the_settings():
    """``--limit-relinearisation on --limit-iterations 8`` set the multi-segment settings'
    fields (and leave the defaults without them)."""
    from predictive_control.cli import build_parser
    from predictive_control.cli.options import controller_settings

    parser = build_parser()
    given = parser.parse_args(
        ["track", "planar_3dof", "--limit-relinearisation", "on", "--limit-iterations", "8"]
    )
    settings = controller_settings(given)["vpc-multisegment"]
    assert settings.limit_relinearisation is True
    assert settings.max_limit_iterations == 8
    default = controller_settings(parser.parse_args(["track", "planar_3dof"]))
    assert default["vpc-multisegment"].limit_relinearisation is False
    assert default["vpc-multisegment"].max_limit_iterations == 3
