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
