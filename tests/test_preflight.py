"""Everything checked before the run: paths the robot cannot follow (exit 4), --q0/--v0,
outputs and settings (one line, the class's exit code, no traceback); 'poor' runs; result
files with the user's umask; package:// meshes found from a robot's path."""

from __future__ import annotations

import os
import stat
import warnings

import numpy as np
import pytest

from predictive_control import errors
from predictive_control.cli import main
from predictive_control.cli.track import EXIT_POOR
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.robot import load_robot
from predictive_control.model.sources import erd_robots
from predictive_control.sim.result import SimulationResult
from predictive_control.task.feasibility import (
    check_path_feasible,
    error_tolerance,
    fixed_directions,
)
from predictive_control.task.path_files import read_path_csv
from predictive_control.task.trajectory import HalfCircle, StraightLine


@pytest.fixture(scope="module")
def arm():
    return PartitionedDynamics(load_robot("planar_3dof", load_visuals=False))


def test_planar_arm_has_z_as_its_only_fixed_direction(arm):
    """The 3DoF arm's TCP moves in the x-y plane: the fixed direction is +-z."""
    fixed = fixed_directions(arm)
    assert fixed.shape == (3, 1)
    np.testing.assert_allclose(np.abs(fixed[:, 0]), [0, 0, 1], atol=1e-12)  # an SVD's rounding


def test_3d_path_on_planar_arm_is_refused(arm, tmp_path):
    """A CSV path rising to z = 0.2 m is refused: 'cannot move along z', 200 mm, t = 4 s."""
    csv = tmp_path / "path3d.csv"
    csv.write_text("t,x,y,z\n0,1.7,0,0\n2,1.6,0.1,0.1\n4,1.5,0.2,0.2\n")
    trajectory = read_path_csv(csv)
    q0 = np.array([0.3, -0.6, 0.0])
    with pytest.raises(errors.InfeasiblePathError) as info:
        check_path_feasible(arm, trajectory, q0)
    message = str(info.value)
    assert "cannot move along z" in message and "200.0 mm" in message
    assert "t = 4.00 s" in message and "columns t,x,y" in message
    assert info.value.exit_code == 4


def test_path_in_the_plane_passes(arm):
    """The default half circle from the relaxed start is feasible."""
    q0 = np.array([0.2, 0.5, 0.0])
    start = arm.tcp_position(q0)
    path = HalfCircle(center=[start[0] - 0.1, start[1]], radius=0.1, duration_s=5.0)
    check_path_feasible(arm, path, q0)


def test_start_far_from_the_tcp_is_refused(arm):
    """A path starting 2 cm beside the TCP at q0 is refused (tolerance 1 cm) and named."""
    q0 = np.array([0.2, 0.5, 0.0])
    start = arm.tcp_position(q0)[:2] + np.array([0.02, 0.0])
    end = start + np.array([-0.2, 0.0])
    path = StraightLine(start=list(start), end=list(end), duration_s=2.0)
    with pytest.raises(errors.InfeasiblePathError, match=r"starts 20\.0 mm from the TCP"):
        check_path_feasible(arm, path, q0)
    check_path_feasible(arm, path, q0, start_tolerance_m=0.03)  # a wider tolerance


def test_path_out_of_reach_is_refused(arm):
    """A line from the reach limit (2 m) out to 2.5 m is refused with the first bad time."""
    path = StraightLine(start=[1.9, 0.0], end=[2.5, 0.0], duration_s=2.0)
    q0 = np.array([0.0, 0.0, 0.0])
    q0[1] = np.arccos((1.9**2 - 0.8**2 - 1.2**2) / (2 * 0.8 * 1.2))
    q0[0] = -np.arctan2(1.2 * np.sin(q0[1]), 0.8 + 1.2 * np.cos(q0[1]))
    np.testing.assert_allclose(arm.tcp_position(q0)[:2], [1.9, 0.0], atol=1e-9)  # cosine law
    with pytest.raises(errors.InfeasiblePathError, match="leaves the workspace"):
        check_path_feasible(arm, path, q0)


def test_default_tolerance_is_five_percent_of_the_extent():
    """Half circle of radius 0.1 m: bounding box 0.2 x 0.1 m, tolerance 0.05 * 0.2236 m."""
    path = HalfCircle(center=[1.0, 0.0], radius=0.1, duration_s=5.0)
    assert error_tolerance(path) == pytest.approx(0.05 * np.hypot(0.2, 0.1), rel=1e-3)
    assert error_tolerance(path, 0.002) == 0.002
    with pytest.raises(errors.SettingsError):
        error_tolerance(path, -1.0)


def _result(error_m: float, status: str = "ok") -> SimulationResult:
    t = np.linspace(0, 1, 11)
    z = np.zeros((11, 2))
    out = z.copy()
    out[5, 0] = error_m
    return SimulationResult(
        t, np.zeros((11, 3)), np.zeros((11, 3)), np.zeros((11, 3)), np.zeros((11, 2)),
        np.zeros((11, 3)), z, out, np.zeros(1), np.zeros(1), status=status,
    )  # fmt: skip


def test_run_above_tolerance_is_poor_and_below_is_ok():
    """max error 3 mm against 2 mm: 'poor' with the numbers; 1 mm: stays 'ok'."""
    bad = _result(0.003)
    assert bad.apply_error_tolerance(0.002) and bad.status == "poor"
    assert "3.0 mm exceeds the tolerance 2.0 mm" in bad.message
    assert bad.summary()["status"] == "poor"
    good = _result(0.001)
    assert not good.apply_error_tolerance(0.002) and good.status == "ok"
    diverged = _result(0.5, status="diverged")
    assert not diverged.apply_error_tolerance(0.002) and diverged.status == "diverged"


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_result_files_follow_the_umask(tmp_path, umask):
    """result.npz and summary.json get 0666 & ~umask, not mkstemp's 0600."""
    old = os.umask(umask)
    try:
        _result(0.0).save(tmp_path)
    finally:
        os.umask(old)
    for name in ("result.npz", "summary.json"):
        mode = stat.S_IMODE((tmp_path / name).stat().st_mode)
        assert mode == 0o666 & ~umask, f"{name}: {oct(mode)}"


# -- the command line: one line, the exit code, before the run ------------------------------
@pytest.mark.parametrize(
    ("argv", "code", "fragment"),
    [
        (["--q0", "0.1,0.2"], 5, "needs 3 finite values, one per joint"),
        (["--q0", "0.1,0.2,nan"], 5, "finite"),
        (["--v0", "1,2"], 5, "needs 3 values"),
        (["--max-error", "-1"], 5, "--max-error"),
        (["--start-tolerance", "0"], 5, "--start-tolerance"),
        (["--radius", "-0.1"], 5, "--radius"),
        (["--dt", "0"], 5, "dt"),
        (["--shape", "line", "--start", "1.9,0", "--end", "2.5,0"], 4, "leaves the workspace"),
    ],
)
def test_track_refuses_bad_input_before_the_run(capsys, argv, code, fragment):
    """Each bad option gives one 'predictive-control: error:' line and its exit code, with
    nothing simulated (no robot description printed)."""
    assert main(["track", "planar_3dof", *argv]) == code
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("predictive-control: error:")
    assert fragment in lines[0]
    assert "robot planar_3dof:" not in captured.out


def test_unwritable_out_and_html_fail_before_the_run(tmp_path, capsys):
    """--out below a file, --html that is a directory: exit 8 before anything is loaded."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["track", "planar_3dof", "--out", str(blocker / "sub")]) == 8
    assert "file is not a directory" in capsys.readouterr().err
    assert main(["track", "planar_3dof", "--html", str(tmp_path)]) == 8
    assert "is a directory" in capsys.readouterr().err
    assert not list(tmp_path.glob(".predictive-control-*")), "probe file left behind"


def test_track_with_max_error_exits_poor(tmp_path, capsys):
    """A 0.3 s run judged against 0.1 mm ends 'poor' with exit code 10 and its reason."""
    code = main(
        ["track", "planar_3dof", "--method", "vpc-paper", "--path-duration", "0.3", "--hold",
         "0", "--quiet", "--max-error", "0.0001", "--out", str(tmp_path), "--no-plots"]
    )  # fmt: skip
    assert code == EXIT_POOR == 11
    err = capsys.readouterr().err
    assert "predictive-control: poor: max tracking error" in err
    summary = SimulationResult.load(tmp_path)
    assert summary.status == "poor" and summary.meta["max_error_tolerance_m"] == 0.0001
    assert summary.meta["passive_joints"][0]["source"].startswith("<pc:passive> in")


@pytest.mark.filterwarnings("ignore::predictive_control.errors.ModelWarning")
def test_erd_robot_loaded_by_path_finds_its_meshes():
    """ur5 loaded by its file path (as replay does) has the same mesh geometry as by name."""
    by_name = load_robot("ur5")
    with warnings.catch_warnings():
        by_path = load_robot(str(erd_robots()["ur5"]))
    assert by_path.visual_note == "" and by_path.visual_model is not None
    assert by_path.visual_model.ngeoms == by_name.visual_model.ngeoms
    meshes = {g.meshPath for g in by_path.visual_model.geometryObjects}
    assert all(m.endswith((".dae", ".stl", ".obj")) for m in meshes)


def test_track_api_takes_what_load_robot_takes():
    """track() applies locked_joints, gravity and v0 like the command line does, and a
    loaded Robot given with loading options is an error naming them (never ignored)."""
    from predictive_control import (
        HalfCircle,
        PassiveJoint,
        RobotSource,
        RunOptions,
        Start,
        load_robot,
        track,
    )  # fmt: skip
    from predictive_control.errors import SettingsError

    path = HalfCircle(center=(1.3, 0.4), radius=0.1, duration_s=1.0)
    robot = load_robot("planar_3dof", load_visuals=False)
    with pytest.raises(
        SettingsError, match="passive and tcp_frame cannot be applied to a loaded robot"
    ):
        track(robot, path, passive=[PassiveJoint("A2", 5.0, 1.0)], tcp_frame="tcp")
    short = RunOptions(duration_s=0.2, max_error_m=1.0)
    result = track(RobotSource("planar_3dof", gravity=(0.0, 0.0, -9.81)), path,
                   start=Start(v0=[0.0, 0.0, 0.1]), run=short)  # fmt: skip
    assert result.v[0, 2] == 0.1
    path4 = HalfCircle(center=(1.2, 0.4), radius=0.1, duration_s=1.0)
    locked = track(RobotSource("planar_4dof", locked_joints={"A4": 0.0}), path4, run=short)
    assert locked.q.shape[1] == 3 and locked.status == "ok"
