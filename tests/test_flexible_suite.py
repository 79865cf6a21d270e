"""`benchmark --suite flexible`: the bundled flexible-link arm on a 10 cm half circle, with
its file's damping and with light damping, through ``track``'s fast-mode check."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from predictive_control.cli import main
from predictive_control.errors import FastModeError, ModelWarning, SettingsNote
from predictive_control.experiments import suites
from predictive_control.experiments.tracking import MAX_ADAPTED_SEGMENTS

START_TOL_M = 1e-12
"""The path starts at the TCP of the start configuration (forward kinematics, rounding)."""


def test_cases_start_on_the_path_with_their_damping():
    """Both cases start at rest with the TCP on the half circle's start (radius 10 cm, 2 s);
    the light case has c = 0.02 N m s/rad on all six springs, the other the file's 0.5."""
    cases = suites.flexible_suite()
    assert list(cases) == ["flexible c=0.5", "flexible c=0.02"]
    for name, scenario in cases.items():
        problem = scenario.build()
        np.testing.assert_allclose(
            problem.tcp_position(problem.q0)[:2],
            scenario.trajectory.position(np.zeros(1))[0],
            rtol=0,
            atol=START_TOL_M,
        )
        assert scenario.trajectory.radius == suites.FLEXIBLE_RADIUS_M == 0.1
        assert scenario.trajectory.duration_s == 2.0 and scenario.duration_s == 2.5
        damping = {j.damping for j in problem.robot.passive_joints}
        assert len(problem.robot.passive_joints) == 6
        assert damping == ({0.5} if name.endswith("0.5") else {suites.FLEXIBLE_LIGHT_DAMPING})


def test_file_damping_is_refused_for_its_fast_mode_today():
    """Today's section solver: the file's damping (a 15,700 1/s plan mode at the start)
    needs more segments than track raises them to, so the case is refused before its run,
    naming the joint and the segments needed (issue 22, item 1 is to lift this: then this
    test changes)."""
    case = suites.flexible_cases()[0]
    assert case.fast_mode_check and case.method == "vpc-multisegment"
    with pytest.raises(FastModeError, match="A8") as info:
        suites.run_suite_case(case)
    assert info.value.needed > MAX_ADAPTED_SEGMENTS


@pytest.mark.slow
def test_suite_rows_from_the_command_line(tmp_path):
    """The suite exits 0 with a row per case and method: the refused one with its message
    and the segments needed, the light one ok within the RMS floor, with the plant's 6 RK4
    sub-steps and the raised segments in the row; the notes are lines, not warnings."""
    out = tmp_path / "flexible.json"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = main(["benchmark", "--suite", "flexible", "--quiet", "--json", str(out)])
    assert code == 0
    rows = {(r["case"], r["method"]): r for r in json.loads(out.read_text())["rows"]}
    assert len(rows) == 4
    refused = rows["flexible c=0.5", "vpc-multisegment"]
    light = rows["flexible c=0.02", "vpc-multisegment"]
    assert refused["status"] == "refused" and refused["segments_needed"] > MAX_ADAPTED_SEGMENTS
    assert "fast mode" in refused["message"]
    assert light["status"] == "ok"
    assert light["rms_error_m"] <= suites.FLEXIBLE_RMS_FLOOR_M
    assert light["plant_integration"]["substeps"] == 6
    assert light["segments"] > 16  # raised from the default for its fast mode
    assert not [w for w in caught if issubclass(w.category, (ModelWarning, SettingsNote))]
