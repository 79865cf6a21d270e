"""`benchmark --suite arms`: UR5, UR10 and Panda from example-robot-data under gravity,
run from the command line as a user would, checked against issue 13's floors."""

from __future__ import annotations

import json
import warnings

import pytest

from predictive_control.cli import main
from predictive_control.errors import ModelWarning

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def suite_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite") / "arms.json"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = main(["benchmark", "--suite", "arms", "--quiet", "--json", str(out)])
    leaked = [w for w in caught if issubclass(w.category, ModelWarning)]
    return code, json.loads(out.read_text())["rows"], leaked


def test_suite_exits_zero_with_every_arm(suite_run):
    code, rows, _ = suite_run
    assert code == 0
    assert [r["case"] for r in rows] == ["ur5", "ur10", "panda"]


@pytest.mark.parametrize("case", ["ur5", "ur10", "panda"])
def test_suite_case_meets_the_floors(suite_run, case):
    """Status ok, RMS <= 0.3 mm, max <= 1 mm, no joint above 10 rad/s, every torque
    within the file's effort limits (issue 13)."""
    row = next(r for r in suite_run[1] if r["case"] == case)
    assert row["status"] == "ok"
    assert row["rms_error_m"] <= 0.3e-3
    assert row["max_error_m"] <= 1.0e-3
    assert row["max_joint_speed"] <= 10.0
    assert row["limits_ok"] is True
    assert max(row["torque_over_limit"]) <= 1.0


def test_model_notes_are_printed_once_not_raised_as_warnings(suite_run):
    """The Panda's unmodelled content is reported as a note line, not also as a Python
    warning with a source line (it used to appear both ways)."""
    assert suite_run[2] == []


def test_suite_settings_are_the_measured_picks():
    """The suite's spatial-arm settings are those ``benchmarks/spatial_settings.py`` picked
    and recorded (``docs/spatial_settings.json``); a change to either must be made to both
    (and the grid re-run)."""
    from pathlib import Path

    from predictive_control.experiments import suites

    doc = json.loads((Path(__file__).parents[1] / "docs" / "spatial_settings.json").read_text())
    for arm, pick in doc["picks"].items():
        settings = suites.arm_settings(arm)
        if settings is None:  # the defaults were the pick
            from predictive_control import MultiSegmentSettings

            settings = MultiSegmentSettings()
        assert (settings.horizon_s, settings.segments) == (pick["horizon_s"], pick["segments"])
    picked = [r for r in doc["rows"] if doc["picks"].get(r["arm"]) == {
        "horizon_s": r["horizon_s"], "segments": r["segments"]}]  # fmt: skip
    assert all(r["admissible"] for r in picked) and len(picked) == len(doc["picks"]) == 3
