"""The option groups of a run (experiments/options.py): validated where they are built, the
same for track(), prepare_track(), Scenario and the command line, and a wrong keyword named.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from predictive_control import (
    HalfCircle,
    MeasurementNoise,
    PassiveJoint,
    PlantSpec,
    PredictiveSettings,
    RobotSource,
    RunOptions,
    SettingsError,
    SettingsTypeError,
    Start,
    prepare_track,
    track,
)
from predictive_control.experiments.scenario import Scenario

PATH = HalfCircle(center=(0.47, 0.0, 0.3), radius=0.1, plane="xz", duration_s=0.3)
"""The 3DoF benchmark's default start is planar; this path is for the planar arm below."""
PLANAR = HalfCircle(center=(1.1, 0.6), radius=0.1, plane="xy", duration_s=0.2)
SHORT = RunOptions(duration_s=0.2)


@pytest.mark.parametrize(
    ("build", "error", "field"),
    [
        (lambda: RunOptions(dt_s="0.001"), SettingsTypeError, "dt_s"),
        (lambda: RunOptions(duration_s=-1.0), SettingsError, "duration_s"),
        (lambda: RunOptions(adapt_segments=1), SettingsTypeError, "adapt_segments"),
        (lambda: Start(q0=[0.0, float("nan")]), SettingsError, "q0"),
        (lambda: Start(tolerance_m=0.0), SettingsError, "tolerance_m"),
        (lambda: RobotSource("ur5", gravity=(0.0, -9.81)), SettingsError, "gravity"),
        (lambda: RobotSource("ur5", passive=["wrist_1_joint"]), SettingsTypeError, "passive"),
        (lambda: RobotSource(""), SettingsTypeError, "robot"),
    ],
)
def test_each_group_validates_its_fields(build, error, field):
    """A wrong value is refused where the group is built, naming the field (a type error is
    also a TypeError, a range error a ValueError)."""
    with pytest.raises(error, match=field) as info:
        build()
    assert isinstance(info.value, TypeError if error is SettingsTypeError else ValueError)


def test_a_misspelt_keyword_names_track_and_its_keywords():
    """``track(..., q_0=...)``: a TypeError naming track and the keywords it takes."""
    with pytest.raises(TypeError, match=r"track\(\) got unexpected keyword argument\(s\) 'q_0'"):
        track("planar_3dof", PLANAR, q_0=[0, 0, 0])
    with pytest.raises(TypeError, match="its keywords: method, settings, start, run, plant"):
        prepare_track("planar_3dof", PLANAR, horizon=0.4)


def test_the_method_comes_from_the_settings_type():
    """PredictiveSettings() alone runs the paper's method; a mismatched method is refused."""
    prepared = prepare_track("planar_3dof", PLANAR, settings=PredictiveSettings(), run=SHORT)
    assert prepared.controller.name == "vpc-paper"
    prepared = prepare_track("planar_3dof", PLANAR, run=SHORT)
    assert prepared.controller.name == "vpc-multisegment"
    with pytest.raises(SettingsError, match="PredictiveSettings"):
        prepare_track("planar_3dof", PLANAR, method="vpc-multisegment",
                      settings=PredictiveSettings())  # fmt: skip


def test_the_previous_flat_keywords_give_the_same_run_with_a_warning():
    """``track(robot, path, q0=..., duration_s=..., noise_q=...)`` (deprecated) equals the
    grouped call exactly, and warns once naming the groups."""
    q0 = (0.3, 1.2, -0.5)
    grouped = track("planar_3dof", PLANAR, start=Start(q0=q0, tolerance_m=None),
                    run=SHORT, noise=MeasurementNoise(1e-4, 0.0, 3))  # fmt: skip
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DeprecationWarning)
        flat = track("planar_3dof", PLANAR, q0=q0, start_tolerance_m=None, duration_s=0.2,
                     noise_q=1e-4, seed=3)  # fmt: skip
    assert np.array_equal(grouped.q, flat.q) and np.array_equal(grouped.tau, flat.tau)
    messages = [str(w.message) for w in caught if issubclass(w.category, DeprecationWarning)]
    assert len(messages) == 1 and "start=Start" in messages[0]


def test_a_flat_keyword_beside_its_group_is_refused():
    with pytest.raises(TypeError, match="q0"):
        track("planar_3dof", PLANAR, start=Start(), q0=(0.0, 0.0, 0.0))


def test_a_scenario_holds_the_same_groups_as_track():
    """A Scenario with a RobotSource, Start and RunOptions builds the problem track() runs:
    the same start configuration and the same fixed-base option (the field that had
    drifted between the two lists)."""
    source = RobotSource("planar_3dof", passive=(PassiveJoint("A3", 10.0, 2.0, 0.05),))
    scenario = Scenario(source, PLANAR, start=Start(balance_springs=False), run=SHORT)
    problem = scenario.build()
    prepared = prepare_track(source, PLANAR, start=scenario.start, run=scenario.run)
    assert np.array_equal(problem.q0, prepared.problem.q0)
    assert problem.robot.passive_joints == prepared.problem.robot.passive_joints
    assert "fixed_base" in RobotSource.__dataclass_fields__
    assert Scenario("ur5", PATH).robot == RobotSource("ur5")  # a name is a plain source


def test_a_plant_spec_is_the_plant_group():
    """plant=PlantSpec(...) and the engine name alone give the same run."""
    by_spec = track("planar_3dof", PLANAR, run=SHORT, plant=PlantSpec("pinocchio"))
    by_name = track("planar_3dof", PLANAR, run=SHORT, plant="pinocchio")
    assert np.array_equal(by_spec.q, by_name.q)
