"""End to end: a URDF no test has seen, two joints made passive on the command line, a
path from a CSV file, results, plots and a replay page."""

from __future__ import annotations

import json

import numpy as np

from predictive_control.cli import main
from predictive_control.model.planar_chain import PlanarChainSpec, planar_chain_urdf
from predictive_control.sim.result import SimulationResult
from predictive_control.task.path_files import write_path_csv

TRACK_TOL_M = 5e-3
"""A 4-link arm with two springs follows a 10 cm arc within 5 mm."""


def test_track_csv_path_with_passive_joints_from_the_command_line(tmp_path, capsys):
    """track writes result.npz, summary.json, three plots and an HTML page, and tracks."""
    spec = PlanarChainSpec(
        name="unseen_arm",
        masses=(1.5, 1.0, 1.0, 0.5),
        inertias=(0.02, 0.01, 0.01, 0.005),
        lengths=(0.4, 0.35, 0.3, 0.2),
        tip_mass=0.3,
        passive={},  # no passive joint in the file: the command line makes two
        joint_names=("shoulder", "elbow", "wrist", "flange"),
    )
    urdf = tmp_path / "unseen_arm.urdf"
    urdf.write_text(planar_chain_urdf(spec))
    t = np.linspace(0.0, 2.0, 9)
    angle = np.pi / 4 * t / 2.0
    points = np.stack([0.6 + 0.1 * np.cos(angle), 0.3 + 0.1 * np.sin(angle)], axis=1)
    csv = tmp_path / "arc.csv"
    write_path_csv(csv, t, points)
    out = tmp_path / "run"
    code = main(
        [
            "track", str(urdf),
            "--passive", "elbow:12:1.5",
            "--passive", "flange:4:0.5:0.0",
            "--path-csv", str(csv),
            "--hold", "0.5",
            "--segments", "8",
            "--out", str(out),
            "--html", str(out / "replay.html"),
            "--quiet",
        ]
    )  # fmt: skip
    printed = capsys.readouterr().out
    assert code == 0, printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok"
    assert summary["max_error_m"] < TRACK_TOL_M
    for key in ("rms_error_m", "max_abs_torque_Nm", "t_opt_mean_s", "t_sim_s", "diverged_at_s"):
        assert key in summary
    result = SimulationResult.load(out)
    assert result.t[-1] == 2.5
    assert set(result.meta["settings"]) >= {"segments", "horizon_s"}
    for name in ("error.png", "torque.png", "path.png"):
        assert (out / name).stat().st_size > 10_000
    assert (out / "replay.html").stat().st_size > 100_000
    assert "ok: RMS" in printed and "elbow (k=12" in printed


def test_spatial_arm_with_locked_joints_then_replay_as_html(tmp_path, capsys):
    """A 7-axis arm (Panda, gravity off) with its fingers locked and one joint made passive
    tracks a 3D line; `replay DIR --html` rebuilds the same reduced model and its page."""
    out = tmp_path / "panda"
    code = main(
        [
            "track", "panda",
            "--lock", "panda_finger_joint1=0", "--lock", "panda_finger_joint2=0",
            "--passive", "panda_joint6:30:1:1.5",
            "--q0", "0,-0.6,0,-2.2,0,1.5,0.8",
            "--shape", "line", "--end", "0.35,0.05,0.45",
            "--path-duration", "1", "--hold", "0.3", "--segments", "8", "--no-gravity",
            "--out", str(out), "--no-plots", "--quiet",
        ]
    )  # fmt: skip
    printed = capsys.readouterr().out
    assert code == 0, printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok"
    assert summary["max_error_m"] < 1e-3
    result = SimulationResult.load(out)
    assert result.q.shape[1] == 7 and result.desired.shape[1] == 3
    page = tmp_path / "panda.html"
    assert main(["replay", str(out), "--html", str(page), "--strobe", "4"]) == 0
    assert page.stat().st_size > 100_000


def test_singular_start_is_flagged():
    """A start where the TCP Jacobian loses rank (the stretched planar arm) is flagged in
    the problem's description, with the fix."""
    from predictive_control import HalfCircle
    from predictive_control.experiments.scenario import TrackingProblem

    problem = TrackingProblem.from_source("planar_3dof")
    stretched = problem.with_trajectory(HalfCircle(center=(1.9, 0.0), radius=0.1), q0=np.zeros(3))
    assert "singular" in stretched.describe() and "--q0" in stretched.describe()
    bent = problem.with_trajectory(HalfCircle(center=(1.2, 0.4), radius=0.1))
    assert "singular" not in bent.describe()
