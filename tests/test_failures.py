"""Failure handling of the library: bad load_robot arguments, singular systems, divergence,
and result files that survive a failing writer.

Every failure is one of the toolkit's own errors (a one-line message naming the setting,
joint or matrix and the fix) or a result with an honest status, never an exception from
inside numpy or Pinocchio and never a silent NaN. The CLI side of the same cases is in
``tests/test_cli_errors.py``; other cases are covered elsewhere:

* every joint passive -> ActuationError: ``test_urdf_errors.py``
  (``test_every_joint_passive_in_file_is_actuation_error``, ``..._by_argument_...``);
* fully actuated robots: ``test_urdf_errors.py::test_no_passive_joint_gives_identity_distribution``
  and ``test_section_solution.py::test_fully_actuated_problem_has_no_multiplier``;
* more outputs than actuators / fewer: ``test_section_solution.py::
  test_outputs_and_actuators_may_differ`` (m = 1, l = 2 and 3) and
  ``test_redundant_actuation_gives_least_norm_torque`` (m = 3, l = 2);
* Sylvester resonance: ``test_section_solution.py::test_resonance_is_reported_with_a_suggestion``.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from predictive_control import PartitionedDynamics, TimeBasis, TrackingTask
from predictive_control.control.paper import PredictiveSettings
from predictive_control.errors import (
    ActuationError,
    ModelError,
    PassiveJointError,
    PredictiveControlError,
    SettingsError,
    SingularSystemError,
)
from predictive_control.experiments.benchmark import BenchmarkConfig, run_case
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.model.passive_joints import PassiveJoint
from predictive_control.model.robot import load_robot
from predictive_control.problem.euler_lagrange import EulerLagrangeSystem
from predictive_control.problem.linearisation import Weights, linearise
from predictive_control.sim import result as result_module
from predictive_control.sim.result import SimulationResult
from predictive_control.solvers.closed_form import SectionStart, solve_section

PLANAR_3DOF = Path(__file__).resolve().parent.parent / "robots" / "planar_3dof.urdf"
H = 0.4
"""Horizon of the section tests [s] (paper Table 3)."""


def _one_line(err: Exception) -> str:
    text = str(err)
    assert "\n" not in text, f"the message must be one line: {text!r}"
    return text


# --- load_robot arguments (found by fuzzing) ---------------------------------------------


@pytest.mark.parametrize(
    "gravity",
    [(0.0, -9.81), (0.0, 0.0, -9.81, 0.0), ("a", "b", "c"), (0.0, math.nan, -9.81), 9.81],
    ids=["2 values", "4 values", "text", "nan", "scalar"],
)
def test_bad_gravity_is_settings_error(gravity):
    """Gravity that is not three finite numbers raises SettingsError naming 'gravity'."""
    with pytest.raises(SettingsError) as info:
        load_robot(PLANAR_3DOF, gravity=gravity, load_visuals=False)
    assert info.value.name == "gravity"
    assert "three finite numbers" in _one_line(info.value)


def test_gravity_is_applied():
    """A valid gravity vector becomes the model's gravity."""
    robot = load_robot(PLANAR_3DOF, gravity=[0.0, -3.0, 0.0], load_visuals=False)
    np.testing.assert_array_equal(robot.model.gravity.linear, [0.0, -3.0, 0.0])


@pytest.mark.parametrize("value", [math.nan, math.inf, "abc", "0.5", None])
def test_bad_locked_value_names_joint(value):
    """A locked joint's value that is not a finite number raises ModelError naming the joint."""
    with pytest.raises(ModelError) as info:
        load_robot(PLANAR_3DOF, locked_joints={"A1": value}, load_visuals=False)
    text = _one_line(info.value)
    assert "joint 'A1'" in text and "not a finite number" in text
    assert str(PLANAR_3DOF) in text


@pytest.mark.parametrize(
    "matrix",
    [[["a", 0.0], [0.0, 1.0], [0.0, 0.0]], [[1.0, 0.0], [0.0]], object()],
    ids=["text", "ragged", "object"],
)
def test_non_numeric_actuation_matrix(matrix):
    """An actuation matrix that is not numeric raises ActuationError giving the shape."""
    with pytest.raises(ActuationError) as info:
        load_robot(PLANAR_3DOF, actuation_matrix=matrix, load_visuals=False)
    assert "(3, m)" in _one_line(info.value)


@pytest.mark.parametrize("shape", [(3, 2), (3, 0)])
def test_zero_actuation_matrix_says_rank_0(shape):
    """An all-zero (or empty) actuation matrix is reported as rank 0, not 'every joint passive'."""
    with pytest.raises(ActuationError) as info:
        load_robot(PLANAR_3DOF, actuation_matrix=np.zeros(shape), load_visuals=False)
    text = _one_line(info.value)
    assert "rank 0" in text
    assert "every joint is passive" not in text


def test_passive_argument_on_fixed_joint_says_fixed():
    """A fixed joint given as passive is reported as fixed, with the movable joints listed."""
    with pytest.raises(PassiveJointError) as info:
        load_robot(PLANAR_3DOF, passive=[PassiveJoint("tip_joint", 1.0, 1.0)])
    text = _one_line(info.value)
    assert "is a fixed joint" in text
    assert "no such movable joint" not in text
    assert "movable joints: A1, A2, A3" in text


def test_locking_a_joint_the_file_marks_passive():
    """Locking A3 (passive in the file) drops it: a fully actuated 2-DoF arm, H = I."""
    robot = load_robot(PLANAR_3DOF, locked_joints={"A3": 0.2}, load_visuals=False)
    assert robot.nv == 2
    assert robot.passive_joints == ()
    np.testing.assert_array_equal(robot.H, np.eye(2))


def test_locking_a_joint_given_as_passive_is_an_error():
    """A joint given both as a passive argument and as locked raises PassiveJointError."""
    with pytest.raises(PassiveJointError) as info:
        load_robot(
            PLANAR_3DOF,
            passive=[PassiveJoint("A3", 5.0, 1.0)],
            locked_joints={"A3": 0.0},
            load_visuals=False,
        )
    assert info.value.joint == "A3"
    assert "locked" in _one_line(info.value)


arguments = st.fixed_dictionaries(
    {},
    optional={
        "gravity": st.lists(st.floats() | st.text(max_size=3), max_size=4),
        "locked_joints": st.dictionaries(
            st.sampled_from(["A1", "A2", "A3", "tip_joint", "nope"]),
            st.floats() | st.text(max_size=3) | st.none(),
            max_size=2,
        ),
        "actuation_matrix": st.lists(
            st.lists(st.floats() | st.text(max_size=2), max_size=3), max_size=4
        ),
        "passive": st.lists(
            st.builds(
                PassiveJoint,
                st.sampled_from(["A1", "A2", "A3", "tip_joint", "nope"]),
                st.floats(0, 100),
                st.floats(0, 10),
            ),
            max_size=2,
        ),
    },
)


@settings(max_examples=60, deadline=None)
@given(kwargs=arguments)
def test_random_arguments_load_or_raise_toolkit_error(kwargs):
    """Random gravity, locks, actuation matrix and passive joints: a Robot or a toolkit error."""
    try:
        robot = load_robot(PLANAR_3DOF, load_visuals=False, **kwargs)
    except PredictiveControlError as exc:
        _one_line(exc)
        return
    assert robot.n_actuators >= 1
    assert np.linalg.matrix_rank(robot.H) >= 1
    assert np.all(np.isfinite(robot.model.gravity.linear))


# --- singular systems ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def section_problem():
    """The 3DoF benchmark linearised at a moving state, t = 2 s, on [0, H]."""
    bench = load_benchmark("3dof")
    dyn = PartitionedDynamics(bench.robot)
    task = TrackingTask(bench.trajectory)
    q = bench.q0 + np.array([0.4, -0.3, 0.05])
    v, a = np.array([0.3, -0.2, 0.5]), np.array([1.0, -0.5, 2.0])
    problem = linearise(dyn, task, Weights(), q, (q, v, a), 2.0, TimeBasis().on(H))
    return dyn, task, (q, v, a), problem


def test_zero_torque_rows_make_A_ho_singular(section_problem):
    """Torque rows of alpha_E set to zero (w_tau -> 0) make A_z,ho singular: the error says
    so, with the section time and the hint to check w_tau."""
    *_, problem = section_problem
    alpha = problem.alpha_E.copy()
    alpha[problem.torque_rows] = 0.0
    bad = replace(problem, alpha_E=alpha)
    with pytest.raises(SingularSystemError) as info:
        EulerLagrangeSystem(bad, time_s=2.0)
    text = _one_line(info.value)
    assert "A_z,ho" in text and "w_tau" in text
    assert info.value.time_s == 2.0
    with pytest.raises(SingularSystemError, match="A_z,ho"):
        solve_section(bad, SectionStart(np.zeros(3), np.zeros(3)), H, time_s=2.0)


def test_long_direct_horizon_makes_A_bc_singular(section_problem):
    """With e^{sA} taken literally (Eq. (41)) over 15 s, A_bc (Eq. (48)) is numerically
    singular: SingularSystemError names A_bc and suggests a shorter horizon."""
    dyn, task, (q, v, a), _ = section_problem
    length = 15.0
    problem = linearise(dyn, task, Weights(), q, (q, v, a), 2.0, TimeBasis().on(length))
    with pytest.raises(SingularSystemError) as info:
        solve_section(problem, SectionStart(np.zeros(3), v), length, homogeneous="direct")
    text = _one_line(info.value)
    assert "A_bc" in text and "shorten the horizon" in text


# --- divergence -------------------------------------------------------------------------


UNSTABLE_RMS_M = 0.1
"""RMS |E_r| over [0, 7] s far above the stable run's (paper: 19.1 mm): the loop is lost."""


def _paper_run(changes: dict) -> SimulationResult:
    config = BenchmarkConfig(arms=("3dof",), paper=replace(PredictiveSettings(), **changes))
    with np.errstate(all="ignore"):
        return run_case("3dof", "vpc-paper", config)


@pytest.mark.slow
def test_paper_short_horizon_diverges_and_is_saved(tmp_path):
    """The paper's unstable horizon on the 3DoF benchmark (Table 6: Delta t_e = 0.31 s)
    diverges within the 10 s run (between 3.8 s and 7.3 s while the controller was being
    edited); the partial result keeps status, time and finite samples through save/load."""
    result = _paper_run({"horizon_s": 0.31})
    assert result.status == "diverged", result.message
    assert 0.0 < result.diverged_at_s < 10.0
    assert result.t[-1] == pytest.approx(result.diverged_at_s)
    assert np.all(np.isfinite(result.tau)) and np.all(np.isfinite(result.q))
    result.save(tmp_path)
    back = SimulationResult.load(tmp_path)
    assert back.status == "diverged" and back.diverged_at_s == result.diverged_at_s
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "diverged"
    assert summary["diverged_at_s"] == result.diverged_at_s


@pytest.mark.slow
def test_paper_low_tracking_weight_loses_the_path():
    """The paper's unstable weight (Table 6: w_r = 600 1/m) loses the path: the run either
    diverges (it did at 8.1 s) or ends with an RMS error above 0.1 m (0.52 m with a later
    controller version, below the divergence bounds); never NaN."""
    result = _paper_run({"w_r": 600.0})
    assert np.all(np.isfinite(result.tau)) and np.all(np.isfinite(result.q))
    if result.status != "diverged":  # (the lost arm may leave a joint limit on the way)
        assert result.status in ("ok", "limit")
        assert result.rms_error(7.0) > UNSTABLE_RMS_M


# --- result files ---------------------------------------------------------------------------


def _small_result(value: float) -> SimulationResult:
    n = 5
    t = np.linspace(0.0, 0.004, n)
    return SimulationResult(
        t=t,
        q=np.full((n, 3), value),
        v=np.zeros((n, 3)),
        a=np.zeros((n, 3)),
        tau=np.full((n, 2), value),
        tcp=np.zeros((n, 3)),
        desired=np.zeros((n, 2)),
        output=np.zeros((n, 2)),
        section_t=np.zeros(1),
        t_opt=np.zeros(1),
        meta={"robot": "planar_3dof", "method": "test", "value": value},
    )


def _assert_previous_intact(directory: Path) -> None:
    back = SimulationResult.load(directory)
    assert back.meta["value"] == 1.0 and np.all(back.q == 1.0)
    assert json.loads((directory / "summary.json").read_text())["meta"]["value"] == 1.0
    leftovers = sorted(p.name for p in directory.iterdir())
    assert leftovers == ["result.npz", "summary.json"], f"temporary files left: {leftovers}"


def test_failing_replace_leaves_previous_result(tmp_path, monkeypatch):
    """os.replace failing (e.g. disk full) leaves the previous result.npz and summary.json
    intact and no temporary file behind."""
    _small_result(1.0).save(tmp_path)

    def failing_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(result_module.os, "replace", failing_replace)
    with pytest.raises(OSError, match="No space"):
        _small_result(2.0).save(tmp_path)
    monkeypatch.undo()
    _assert_previous_intact(tmp_path)


def test_writer_failing_midway_leaves_previous_result(tmp_path, monkeypatch):
    """A writer that dies after writing part of result.npz (Ctrl-C, crash) leaves no
    truncated file: the previous result stays loadable and no temporary file is left."""
    _small_result(1.0).save(tmp_path)

    def half_written(file, **arrays):
        file.write(b"PK\x03\x04 truncated")
        raise KeyboardInterrupt

    monkeypatch.setattr(result_module.np, "savez_compressed", half_written)
    with pytest.raises(KeyboardInterrupt):
        _small_result(2.0).save(tmp_path)
    monkeypatch.undo()
    _assert_previous_intact(tmp_path)


def test_summary_carries_path_reachability():
    """summary() (and so summary.json) has path_reachable and unreachable_from_s when the
    run's meta has them, and omits them otherwise (benchmark rows)."""
    res = _small_result(1.0)
    assert "path_reachable" not in res.summary()
    res.meta.update(path_reachable=False, unreachable_from_s=0.5)
    row = res.summary()
    assert row["path_reachable"] is False and row["unreachable_from_s"] == 0.5
