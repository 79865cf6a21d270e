"""Every example script runs headless in a shortened form and writes what it promises."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_paper_figures_example_writes_figures_7_to_10(tmp_path):
    """examples/paper_figures.py writes the error and torque figures of both arms."""
    written = load("paper_figures").main(["--duration", "0.3", "--out", str(tmp_path)])
    names = {p.name for p in written}
    for name in ("fig7_error_3dof", "fig8_error_4dof", "fig9_torque_3dof", "fig10_torque_4dof"):
        assert f"{name}.png" in names
    assert all(p.stat().st_size > 10_000 for p in written)


def test_spatial_example_tracks_in_3d(tmp_path):
    """examples/spatial_ur5.py tracks a 3D path with two passive wrist springs (l = 3)."""
    result = load("spatial_ur5").main(["--duration", "0.4", "--no-viz", "--out", str(tmp_path)])
    assert result.status == "ok"
    assert result.desired.shape[1] == 3
    assert result.max_error() < 5e-3
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "ok"


def test_peer_example_reports_when_crocoddyl_is_missing(capsys):
    """examples/peer_crocoddyl.py says how to install the peer when it is unavailable."""
    from predictive_control.experiments.peers import crocoddyl_available

    if crocoddyl_available():
        pytest.skip("crocoddyl is installed: tests/test_peer_crocoddyl.py runs the peer")
    code = load("peer_crocoddyl").main(["--arm", "3dof", "--duration", "0.1"])
    assert code != 0
    assert "[peer]" in capsys.readouterr().err


def test_own_loop_mujoco_example_tracks_like_the_mujoco_plant():
    """examples/own_loop_mujoco.py (mj_step at 1 kHz, the torque held over each step,
    MuJoCo's RK4) tracks the 3DoF benchmark within 1.05x of track's MuJoCo plant over the
    same window (the issue's floor), and its loop times are reported."""
    from predictive_control import RunOptions, Start, track
    from predictive_control.experiments.benchmark_arms import load_benchmark

    example = load("own_loop_mujoco")
    got = example.main(["--duration", "1.0", "--no-viz"])
    bench = load_benchmark("3dof")
    reference = track(str(example.ROBOT), bench.task.trajectory, plant="mujoco",
                      start=Start(q0=tuple(bench.q0)), run=RunOptions(duration_s=1.0))  # fmt: skip
    assert got["rms_error_m"] <= 1.05 * reference.rms_error()
    assert got["timing"].step.count == 1000


def test_moving_target_example_predicts_the_target():
    """examples/moving_target.py: predicting the streamed target at constant velocity
    tracks it better than holding its last position."""
    example = load("moving_target")
    cv = example.main(["--duration", "0.6", "--no-viz"])
    hold = example.main(["--duration", "0.6", "--no-viz", "--prediction", "hold"])
    assert cv["rms_error_m"] < hold["rms_error_m"]
