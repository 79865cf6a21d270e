"""The plant options end to end: track, benchmark --robustness and sweeps over model error."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from predictive_control import HalfCircle, track
from predictive_control.cli import main
from predictive_control.experiments.benchmark import BenchmarkConfig
from predictive_control.experiments.options import RunOptions
from predictive_control.experiments.robustness import CASES, format_robustness, robustness_rows
from predictive_control.experiments.sweeps import (
    Execution,
    ResultTable,
    SweepBase,
    parse_parameter,
    run_key,
    run_sweep,
)
from predictive_control.model.model_error import ModelScale
from predictive_control.sim.noise import MeasurementNoise
from predictive_control.sim.plants import PlantSpec
from predictive_control.sim.simulator import SimulationSettings

SHORT_S = 0.3
"""Simulated time of the closed loops in this file [s]."""
SHORT_TRACK = [
    "--method", "vpc-paper", "--path-duration", "0.3", "--hold", "0", "--quiet",
    "--max-error", "1",
]  # fmt: skip
"""A 0.3 s run (the start of a path is tracked loosely: no 'poor' verdict here)."""
SWEEP_EFFECT = 0.05
"""A 20 % spring error must move the 0.3 s RMS error by more than 5 %."""
ENGINE_TOL_M = 1e-9
"""The same closed loop on the two engines (they agree to ~1e-14 rad)."""


def test_nominal_plant_does_not_enter_the_sweep_key():
    """A run on the default plant (an identity scale included) keeps the key it had before
    the plant options existed, so earlier tables resume; any model error, another engine
    or noise gives a key of its own."""
    point = {"w_r": 2000.0}
    nominal = run_key(SweepBase(), point)
    identity = SweepBase(plant=PlantSpec("pinocchio", scale=ModelScale(stiffness=1.0)))
    assert run_key(identity, point) == nominal
    others = {
        run_key(SweepBase(plant=PlantSpec("mujoco")), point),
        run_key(SweepBase(plant=PlantSpec(scale=ModelScale(damping=1.5))), point),
        run_key(SweepBase(noise=MeasurementNoise(q_std_rad=1e-4)), point),
        run_key(SweepBase(), {**point, "plant_stiffness": 0.8}),
    }
    assert nominal not in others and len(others) == 4


def test_sweep_over_plant_stiffness_maps_the_error(tmp_path):
    """``--param plant_stiffness=0.8,1.2``: one row per factor with its column and the
    plant's scale, and the factor changes the tracking error (by ~25 % in 0.3 s)."""
    base = SweepBase(method="vpc-multisegment", duration_s=SHORT_S)
    table = tmp_path / "plant.csv"
    params = [parse_parameter("plant_stiffness=0.8,1.2")]
    run_sweep(base, params, table, Execution(workers=0, progress=False))
    rows = ResultTable(table).rows()
    assert [r["plant_stiffness"] for r in rows] == [0.8, 1.2]
    assert rows[0]["plant_scale"] == "stiffness=0.8"
    soft, stiff = rows[0]["rms_error_m"], rows[1]["rms_error_m"]
    assert abs(soft - stiff) > SWEEP_EFFECT * stiff


def test_sweep_refuses_a_plant_factor_both_fixed_and_swept(tmp_path, capsys):
    """--plant-scale stiffness=... with --param plant_stiffness=...: settings error (5)."""
    argv = [
        "sweep", "--param", "plant_stiffness=0.8,1.2", "--plant-scale", "stiffness=0.9",
        "--table", str(tmp_path / "x.csv"),
    ]  # fmt: skip
    assert main(argv) == 5
    assert "plant_stiffness" in capsys.readouterr().err


def test_robustness_rows_in_order_with_ratios_and_the_delayed_rows():
    """The table's cases run in order for each method, the delayed ones with the plans
    applied 5 and 10 ms after their measurement; the ratios are to the method's own
    nominal row."""
    config = BenchmarkConfig(arms=("3dof",), simulation=SimulationSettings(duration_s=SHORT_S))
    pairs = list(robustness_rows(config, ("vpc-multisegment",), peer=False))
    rows = [r for r, _ in pairs]
    assert [r["case"] for r in rows] == [c.label for c in CASES]
    assert all(r["status"] == "ok" for r in rows)
    delays = [res.meta["settings"]["delay_s"] for r, res in pairs if r["case"].startswith("del")]
    assert delays == [0.005, 0.010]
    by_case = {r["case"]: r for r in rows}
    assert by_case["stiffness -20 %"]["plant"]["scale"] == "stiffness=0.8"
    assert by_case["noisy (1e-4 rad, 1e-2 rad/s)"]["noise"]["q_std_rad"] == 1e-4
    text = format_robustness(rows, "pinocchio")
    nominal_line = next(line for line in text.splitlines() if " nominal " in line)
    assert "1.00     1.00" in nominal_line


def test_benchmark_robustness_refuses_its_own_settings(capsys):
    """--robustness sets the model error itself: --plant-scale with it is an error (5)."""
    assert main(["benchmark", "--robustness", "--plant-scale", "stiffness=0.8"]) == 5
    assert "--robustness" in capsys.readouterr().err


def test_track_with_a_bad_plant_scale_fails_before_the_run(capsys):
    """A malformed --plant-scale is a settings error (5) naming the item."""
    assert main(["track", "planar_3dof", *SHORT_TRACK, "--plant-scale", "stifness=1"]) == 5
    assert "stifness=1" in capsys.readouterr().err


def test_track_with_a_mismatched_plant_robot_names_the_joint(tmp_path, capsys):
    """--plant-robot with another joint set: model error (3) naming the file and joint."""
    from predictive_control.model.sources import bundled_robots

    text = bundled_robots()["planar_3dof"].read_text().replace('name="A1"', 'name="Z1"')
    plant = tmp_path / "other.urdf"
    plant.write_text(text)
    assert main(["track", "planar_3dof", *SHORT_TRACK, "--plant-robot", str(plant)]) == 3
    err = capsys.readouterr().err
    assert str(plant) in err and "'Z1'" in err


def test_track_on_mujoco_with_model_error_and_noise_writes_the_plant(tmp_path, capsys):
    """track --plant mujoco --plant-scale ... --noise-q ...: exit 0, and summary.json's meta
    records the engine, the model error and the noise."""
    pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")
    out = tmp_path / "run"
    argv = [
        "track", "planar_3dof", *SHORT_TRACK, "--plant", "mujoco",
        "--plant-scale", "stiffness=0.8", "--plant-scale", "mass:tip=1.2",
        "--noise-q", "1e-4", "--noise-v", "1e-2", "--seed", "2", "--out", str(out), "--no-plots",
    ]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    assert "plant: mujoco; model error stiffness=0.8 mass:tip=1.2" in capsys.readouterr().out
    meta = json.loads((out / "summary.json").read_text())["meta"]
    assert meta["plant"] == {
        "engine": "mujoco",
        "robot_file": None,
        "scale": "stiffness=0.8 mass:tip=1.2",
    }
    assert meta["noise"] == {"q_std_rad": 1e-4, "v_std_rad_s": 1e-2, "seed": 2}


def test_track_api_gives_the_same_closed_loop_on_both_engines():
    """track(..., plant="mujoco", plant_scale={...}) equals the Pinocchio plant's run."""
    pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")
    path = HalfCircle(center=(1.3, 0.4), radius=0.1, duration_s=0.3)
    kwargs = {
        "method": "vpc-paper",
        "duration_s": SHORT_S,
        "plant_scale": {"damping": 1.5, "mass:tip": 0.8},
        "max_error_m": 1.0,  # a 0.3 s half circle: far from 'ok' tracking, not the point
    }
    a = track("planar_3dof", path, plant="pinocchio", **kwargs)
    b = track("planar_3dof", path, plant="mujoco", **kwargs)
    assert a.status == b.status == "ok"
    assert np.abs(a.tcp - b.tcp).max() < ENGINE_TOL_M
    assert b.meta["plant"]["scale"] == "damping=1.5 mass:tip=0.8"


def test_plant_robot_file_in_the_api(tmp_path):
    """track(plant_robot=FILE): the plant is the other file (a heavier tip tracks worse)."""
    from predictive_control.model.sources import bundled_robots

    text = bundled_robots()["planar_3dof"].read_text()
    heavier = tmp_path / "heavier.urdf"
    heavier.write_text(text.replace('<mass value="10"/>', '<mass value="14"/>'))
    path = HalfCircle(center=(1.3, 0.4), radius=0.1, duration_s=0.3)
    run = RunOptions(duration_s=SHORT_S)
    nominal = track("planar_3dof", path, method="vpc-paper", run=run)
    other = track("planar_3dof", path, method="vpc-paper", run=run,
                  plant=PlantSpec(robot_file=heavier))  # fmt: skip
    assert other.meta["plant"]["robot_file"] == str(heavier)
    assert other.rms_error() != nominal.rms_error()
    assert Path(other.meta["robot_source"]).name == "planar_3dof.urdf"


def test_benchmark_config_carries_the_plant():
    """A benchmark configuration with a scaled MuJoCo plant keeps it (frozen, validated)."""
    config = replace(BenchmarkConfig(), plant=PlantSpec("mujoco", scale=ModelScale(damping=2.0)))
    assert config.plant.describe()["scale"] == "damping=2"
    with pytest.raises(Exception, match="plant"):
        PlantSpec("bullet")


def test_mujoco_plant_without_mujoco_says_how_to_install(monkeypatch, capsys):
    """--plant mujoco where MuJoCo is missing: settings error (5) naming the extra, before
    the run starts."""
    import sys

    monkeypatch.setitem(sys.modules, "mujoco", None)  # makes ``import mujoco`` fail
    assert main(["track", "planar_3dof", *SHORT_TRACK, "--plant", "mujoco"]) == 5
    assert "predictive-control[mujoco]" in capsys.readouterr().err


def test_robustness_rows_include_the_peer_on_the_configured_plant():
    """Where the Crocoddyl peer is installed, its rows follow ours, on the same plant (the
    MuJoCo one here) with the same model error."""
    from predictive_control.experiments.peers import crocoddyl_available

    pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")
    if not crocoddyl_available():
        pytest.skip("the Crocoddyl peer is not installed here")
    config = BenchmarkConfig(
        arms=("3dof",),
        simulation=SimulationSettings(duration_s=SHORT_S),
        plant=PlantSpec("mujoco"),
    )
    rows = [r for r, _ in robustness_rows(config, (), peer=True)]
    assert {r["method"] for r in rows} == {"crocoddyl-fddp"}
    softer = next(r for r in rows if r["case"] == "stiffness -20 %")
    assert softer["status"] == "ok"
    assert softer["plant"] == {"engine": "mujoco", "robot_file": None, "scale": "stiffness=0.8"}
