"""Parameter sweeps: grid parsing, the resumable table, executors, bisection, CLI, example.

Closed-loop runs here are short (``SHORT_S`` of the 3DoF benchmark, ~0.3 s of wall time
each), so the file stays well under a minute on two cores.
"""

from __future__ import annotations

import collections
import importlib.util
import math
import os
import sys
import threading
from pathlib import Path

import pytest

from predictive_control.cli import main as cli_main
from predictive_control.errors import SettingsError
from predictive_control.experiments.benchmark import benchmark_row
from predictive_control.experiments.sweeps import (
    BracketError,
    Execution,
    Parameter,
    ResultTable,
    StabilityCriterion,
    SweepBase,
    find_boundary,
    grid,
    parse_parameter,
    plan_runs,
    run_key,
    run_sweep,
    simulate_point,
)
from predictive_control.experiments.warmup import kernels_loaded
from predictive_control.sim.result import SimulationResult

SHORT_S = 0.3
"""Simulated time of the closed-loop runs in this file [s]: enough to exercise the loop."""
KNOWN_EDGE = 653.0
"""Edge of the synthetic stability function: stable for w_r >= 653 [1/m]."""
DASK_START_TIMEOUT_S = 60.0
"""Upper bound for two Dask worker processes to start on a busy 2-core machine [s]."""
DASK_SWEEP_TIMEOUT_S = 120.0
"""Upper bound for a 2-run sweep of ``SHORT_S`` runs on that cluster [s] (a hang fails)."""
EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "table6.py"


def threshold_runner(base: SweepBase, point: dict) -> dict:
    """A cheap synthetic run: stable iff w_r >= KNOWN_EDGE."""
    stable = point["w_r"] >= KNOWN_EDGE
    return {"status": "ok" if stable else "diverged", "max_error_m": 0.01}


class CountingRunner:
    """The real runner, logging each call's key to a file (calls happen in workers)."""

    def __init__(self, log: Path):
        self.log = log

    def __call__(self, base: SweepBase, point: dict) -> SimulationResult:
        with open(self.log, "a") as f:
            f.write(run_key(base, point) + "\n")
        return simulate_point(base, point)


def quiet(**kwargs) -> Execution:
    return Execution(progress=False, **kwargs)


def warmth_reporting_runner(base: SweepBase, point: dict) -> dict:
    """The real run's row, with whether its process had loaded the compiled kernels when
    the run began (``kernels_loaded_at_start``) and the process id (``worker_pid``)."""
    loaded = kernels_loaded()
    row = benchmark_row(simulate_point(base, point))
    return {**row, "kernels_loaded_at_start": loaded, "worker_pid": os.getpid()}


def within(timeout_s: float, fn, *args):
    """``fn(*args)`` in a daemon thread; fails the test if it has not returned in
    ``timeout_s`` (a hang must not stop the suite)."""
    out: dict = {}

    def target() -> None:
        try:
            out["value"] = fn(*args)
        except BaseException as exc:
            out["error"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        pytest.fail(f"{fn.__name__} did not return within {timeout_s:g} s")
    if "error" in out:
        raise out["error"]
    return out["value"]


@pytest.fixture
def dask_cluster():
    """(cluster, client): two one-thread Dask worker processes on loopback, closed after
    the test whatever its outcome."""
    try:
        import distributed
    except ImportError as exc:
        pytest.skip(f"dask.distributed is not installed ({exc}); pip install '.[sweep]'")
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster, set_as_default=False) as client,
    ):
        client.wait_for_workers(2, timeout=DASK_START_TIMEOUT_S)
        yield cluster, client


# -- grids ------------------------------------------------------------------------------
def test_range_includes_stop_despite_float_rounding():
    """0.32:0.45:0.01 has 14 values ending exactly at 0.45 (0.13 / 0.01 = 12.999...)."""
    p = parse_parameter("horizon_s=0.32:0.45:0.01")
    assert len(p.values) == 14
    assert p.values[0] == 0.32 and p.values[-1] == 0.45
    assert p.values[3] == 0.35  # not 0.35000000000000003


def test_range_excludes_stop_off_the_grid():
    """A stop between grid values is not included: 600:3650:100 ends at 3600."""
    p = parse_parameter("w_r=600:3650:100")
    assert p.values == tuple(float(v) for v in range(600, 3700, 100))


def test_lists_keep_types():
    """Lists give ints for segments, strings for method, floats otherwise."""
    assert parse_parameter("segments=8,16").values == (8, 16)
    assert parse_parameter("method=vpc-paper,vpc-multisegment").values == (
        "vpc-paper",
        "vpc-multisegment",
    )
    assert parse_parameter("w_tau = 1, 2.5").values == (1.0, 2.5)


def test_grid_is_the_full_product():
    """Two parameters of 2 and 3 values give 6 points, the last varying fastest."""
    points = grid([Parameter("w_r", (700.0, 800.0)), Parameter("horizon_s", (0.3, 0.4, 0.5))])
    assert len(points) == 6
    assert points[:2] == [{"w_r": 700.0, "horizon_s": 0.3}, {"w_r": 700.0, "horizon_s": 0.4}]


@pytest.mark.parametrize(
    ("spec", "fragment"),
    [
        ("w_r", "NAME=START:STOP:STEP"),
        ("gain=1,2", "unknown parameter 'gain'"),
        ("w_r=1:2", "three numbers"),
        ("w_r=a,b", "'a' is not a number"),
        ("w_r=5:1:1", "STOP is below START"),
        ("w_r=1:5:0", "step must be positive"),
        ("segments=1.5,2", "integers"),
        ("method=1:2:1", "a list"),
        ("method=ctc-original", "methods to sweep"),
        ("w_r=1,1", "listed twice"),
        ("w_r=nan", "not finite"),
    ],
)
def test_bad_specs_raise_settings_error_with_a_hint(spec, fragment):
    """Each malformed --param names the spec and what to write instead."""
    with pytest.raises(SettingsError, match="param") as info:
        parse_parameter(spec)
    assert fragment in str(info.value)
    assert spec in str(info.value)


def test_bad_settings_fail_before_anything_runs():
    """A point the controller rejects (horizon < dt_apply) fails when runs are planned."""
    with pytest.raises(SettingsError, match="horizon_s"):
        plan_runs(SweepBase(), [{"horizon_s": 0.001}])
    with pytest.raises(SettingsError, match="segments"):
        plan_runs(SweepBase(), [{"segments": 8}])


def test_run_key_ignores_parameter_order_and_names_all_settings():
    """Keys do not depend on the order of the parameters but on every setting."""
    base = SweepBase(duration_s=SHORT_S)
    a = run_key(base, {"w_r": 700.0, "horizon_s": 0.4})
    assert a == run_key(base, {"horizon_s": 0.4, "w_r": 700.0})
    assert a != run_key(SweepBase(duration_s=0.5), {"w_r": 700.0, "horizon_s": 0.4})
    assert "w_r=700" in a and "/" not in a


# -- the table --------------------------------------------------------------------------
def test_torn_last_line_is_dropped(tmp_path):
    """A line cut short by a crash is discarded when the table is reopened."""
    path = tmp_path / "t.csv"
    with ResultTable(path) as table:
        table.append({"key": "a", "status": "ok"})
    with open(path, "a") as f:
        f.write("b,o")  # the crash
    with ResultTable(path) as table:
        assert "b" not in table
        table.append({"key": "c", "status": "ok"})
    assert path.read_text().splitlines() == ["key,status", "a,ok", "c,ok"]


def test_new_columns_rewrite_the_table_with_a_wider_header(tmp_path):
    """A row with a column the header lacks widens it; earlier rows keep their values."""
    path = tmp_path / "t.csv"
    with ResultTable(path) as table:
        table.append({"key": "a", "status": "error"})
        table.append({"key": "b", "status": "ok", "rms_error_m": 0.02})
    rows = ResultTable(path).rows()
    assert rows == [
        {"key": "a", "status": "error", "rms_error_m": None},
        {"key": "b", "status": "ok", "rms_error_m": 0.02},
    ]


def test_a_second_writer_is_refused(tmp_path):
    """Two sweeps cannot append to one table at the same time."""
    path = tmp_path / "t.csv"
    with ResultTable(path), pytest.raises(SettingsError, match="another sweep"):
        ResultTable(path).__enter__()


# -- sweeps -----------------------------------------------------------------------------
def test_small_sweep_writes_one_row_per_run(tmp_path):
    """Two short closed-loop runs in a worker process give two stable rows and two npz."""
    base = SweepBase(duration_s=SHORT_S)
    table = tmp_path / "sweep.csv"
    runs = tmp_path / "runs"
    report = run_sweep(
        base, [parse_parameter("w_r=1000,2000")], table, quiet(workers=1, save_runs=runs)
    )
    assert (report.ran, report.skipped) == (2, 0)
    rows = ResultTable(table).rows()
    assert [r["w_r"] for r in rows] == [1000.0, 2000.0]
    assert all(r["status"] == "ok" and r["stable"] for r in rows)
    assert all(0 < r["rms_error_m"] < 0.01 and r["duration_s"] == SHORT_S for r in rows)
    assert table.read_text().count("key,kind,arm") == 1
    result = SimulationResult.load(runs / rows[0]["key"])
    assert math.isclose(result.t[-1], SHORT_S)


def test_interrupted_sweep_resumes_without_recomputing(tmp_path):
    """Killed after its first run, a restarted sweep runs only the others, each once."""
    base = SweepBase(duration_s=SHORT_S)
    params = [parse_parameter("w_r=1000,1500,2000")]
    table, log = tmp_path / "sweep.csv", tmp_path / "calls.log"
    runner = CountingRunner(log)

    def kill(row):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(base, params, table, quiet(workers=1, runner=runner, on_row=kill))
    (first,) = ResultTable(table).rows()
    report = run_sweep(base, params, table, quiet(workers=1, runner=runner))
    assert (report.ran, report.skipped) == (2, 1)
    rows = ResultTable(table).rows()
    assert sorted(r["w_r"] for r in rows) == [1000.0, 1500.0, 2000.0]
    assert rows[0] == first  # same t_sim_s and finished_at: not recomputed
    calls = collections.Counter(log.read_text().split())
    assert len(calls) == 3 and set(calls.values()) == {1}


def test_sweep_runs_on_a_dask_cluster(tmp_path, dask_cluster):
    """The same sweep through a Dask LocalCluster on loopback gives the same rows."""
    cluster, _ = dask_cluster
    base = SweepBase(duration_s=SHORT_S)
    report = within(
        DASK_SWEEP_TIMEOUT_S,
        run_sweep,
        base,
        [parse_parameter("w_r=1000,2000")],
        tmp_path / "dask.csv",
        quiet(scheduler=cluster.scheduler_address),
    )
    assert report.ran == 2
    assert [r["status"] for r in report.rows] == ["ok", "ok"]
    assert report.rows[0]["key"] == run_key(base, {"w_r": 1000.0})


def test_dask_workers_load_the_kernels_before_their_first_run(tmp_path, dask_cluster):
    """Dask workers start with the kernels not loaded, and each run of a sweep finds them
    loaded in its worker when it starts, so that no solve time includes the loading."""
    cluster, client = dask_cluster
    assert set(client.run(kernels_loaded).values()) == {False}
    report = within(
        DASK_SWEEP_TIMEOUT_S,
        run_sweep,
        SweepBase(duration_s=SHORT_S),
        [parse_parameter("w_r=1000,2000")],
        tmp_path / "dask.csv",
        quiet(scheduler=cluster.scheduler_address, runner=warmth_reporting_runner),
    )
    assert [r["status"] for r in report.rows] == ["ok", "ok"]
    assert [r["kernels_loaded_at_start"] for r in report.rows] == [True, True]
    assert os.getpid() not in {r["worker_pid"] for r in report.rows}


def test_pool_workers_load_the_kernels_before_their_first_run(tmp_path):
    """A local worker process finds the kernels loaded when its first run starts."""
    report = run_sweep(
        SweepBase(duration_s=SHORT_S),
        [parse_parameter("w_r=1000")],
        tmp_path / "pool.csv",
        quiet(workers=1, runner=warmth_reporting_runner),
    )
    (row,) = report.rows
    assert row["status"] == "ok" and row["kernels_loaded_at_start"] is True
    assert row["worker_pid"] != os.getpid()


# -- stability --------------------------------------------------------------------------
def test_criterion_adds_the_error_bound_to_divergence():
    """ok with max |E_r| 1.9 m is unstable under the 0.5 m bound, stable without it."""
    assert not StabilityCriterion(0.5).is_stable({"status": "ok", "max_error_m": 1.9})
    assert StabilityCriterion(0.5).is_stable({"status": "ok", "max_error_m": 0.13})
    assert StabilityCriterion(None).is_stable({"status": "ok", "max_error_m": 1.9})
    assert not StabilityCriterion(None).is_stable({"status": "diverged"})


def test_bisection_finds_a_known_edge_to_the_resolution(tmp_path):
    """Between 2000 (stable) and 100 (unstable) the edge 653 is bracketed within 10."""
    table = tmp_path / "edge.csv"
    edge = find_boundary(
        "w_r", 2000, 100, 10, SweepBase(), table, quiet(workers=0, runner=threshold_runner)
    )
    assert edge.unstable_value < KNOWN_EDGE <= edge.stable_value
    assert edge.stable_value - edge.unstable_value <= 10
    assert edge.stable_value == 660.0  # on the grid 2000 - 10 k
    rows = ResultTable(table).rows()
    assert len(rows) == len(edge.rows) <= 2 + math.ceil(math.log2(190))
    assert {r["kind"] for r in rows} == {"boundary"}


def test_a_wrong_bracket_is_reported(tmp_path):
    """A 'stable' value that is unstable raises BracketError naming it."""
    synthetic = quiet(workers=0, runner=threshold_runner)
    with pytest.raises(BracketError, match="stable=100"):
        find_boundary("w_r", 100, 2000, 10, SweepBase(), tmp_path / "t.csv", synthetic)


# -- command line and example -----------------------------------------------------------
def test_cli_sweep_prints_the_rows_and_resumes(tmp_path, capsys):
    """``predictive-control sweep`` writes the table; run again it simulates nothing."""
    argv = [
        "sweep", "--param", "w_r=1000,2000", "--duration", str(SHORT_S),
        "--table", str(tmp_path / "cli.csv"), "--workers", "0", "--quiet",
    ]  # fmt: skip
    assert cli_main(argv) == 0
    assert "2 run(s) simulated, 0 found" in capsys.readouterr().out
    assert cli_main(argv) == 0
    assert "0 run(s) simulated, 2 found" in capsys.readouterr().out


def test_cli_rejects_a_setting_both_fixed_and_swept(tmp_path, capsys):
    """--w-r with --param w_r=... exits with the settings error code (5)."""
    argv = ["sweep", "--param", "w_r=1,2", "--w-r", "3", "--table", str(tmp_path / "x.csv")]
    assert cli_main(argv) == 5
    assert "w_r" in capsys.readouterr().err


def test_table6_example_runs_quick(tmp_path, capsys, monkeypatch):
    """examples/table6.py --quick prints Table 6 with the paper's columns and our edges."""
    spec = importlib.util.spec_from_file_location("table6", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "table6", module)
    spec.loader.exec_module(module)
    assert module.main(["--quick", "--no-viz", "--quiet", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "paper: unstable" in out and "horizon_s [s]" in out
    assert (tmp_path / "table6.csv").exists()


def test_a_sweep_runs_on_any_scenario_as_track_does(tmp_path):
    """A sweep over a scenario that is not a benchmark arm (the UR5 with two passive
    wrist springs, gravity on) in a worker process: each row equals the same run made
    independently by ``track()`` (the user's entry point, which builds its own problem),
    and a second call finds both rows in the table."""
    from predictive_control import HalfCircle, MultiSegmentSettings, PassiveJoint, track
    from predictive_control.experiments.options import RobotSource, RunOptions, Start
    from predictive_control.experiments.scenario import Scenario

    passive = (
        PassiveJoint("wrist_1_joint", 20.0, 1.0, -1.8),
        PassiveJoint("wrist_2_joint", 10.0, 0.5, -1.57),
    )
    path = HalfCircle(center=(0.467, 0.109, 0.281), radius=0.15, plane="xz", duration_s=3.0)
    q0 = (0.0, -1.2, 1.5, -1.8, -1.57, 0.0)
    source, start, run = RobotSource("ur5", passive=passive), Start(q0=q0), RunOptions(SHORT_S)
    scenario = Scenario(source, path, start=start, run=run, name="ur5 wrist")
    base = SweepBase(method="vpc-multisegment", scenario=scenario)
    table = tmp_path / "sweep.csv"
    report = run_sweep(base, [parse_parameter("w_r=1000,2000")], table, quiet(workers=1))
    assert (report.ran, report.skipped) == (2, 0)
    rows = ResultTable(table).rows()
    assert [r["arm"] for r in rows] == ["ur5 wrist", "ur5 wrist"]
    assert all(r["key"].startswith("ur5_wrist-vpc-multisegment-w_r=") for r in rows)
    for row in rows:
        direct = track(source, path, start=start, run=run,
                       settings=MultiSegmentSettings(w_r=row["w_r"]))  # fmt: skip
        assert row["status"] == direct.status == "ok"
        assert math.isclose(row["duration_s"], SHORT_S)
        assert math.isclose(row["rms_error_m"], direct.rms_error(), rel_tol=1e-9)
        assert math.isclose(row["max_error_m"], direct.max_error(), rel_tol=1e-9)
    assert rows[0]["rms_error_m"] != rows[1]["rms_error_m"]  # the swept weight acts
    again = run_sweep(base, [parse_parameter("w_r=1000,2000")], table, quiet(workers=1))
    assert (again.ran, again.skipped) == (0, 2)


def test_a_scenario_and_its_benchmark_arm_are_different_runs():
    """The key of a scenario run names the scenario (not the unused default arm), so a
    table can hold both without one answering for the other."""
    from predictive_control import HalfCircle
    from predictive_control.experiments.options import RunOptions
    from predictive_control.experiments.scenario import Scenario

    path = HalfCircle(center=(1.0, 0.5), radius=0.1, plane="xy", duration_s=1.0)
    scenario = Scenario("planar_3dof", path, run=RunOptions(duration_s=SHORT_S))
    a = run_key(SweepBase(duration_s=SHORT_S), {"w_r": 1000.0})
    b = run_key(SweepBase(duration_s=SHORT_S, scenario=scenario), {"w_r": 1000.0})
    assert a.startswith("3dof-") and b.startswith("planar_3dof-") and a != b
    with pytest.raises(SettingsError, match="scenario"):
        SweepBase(scenario="ur5")


UR5_CLI = [
    "ur5", "--passive", "wrist_1_joint:20:1:-1.8", "--passive", "wrist_2_joint:10:0.5:-1.57",
    "--q0", "0,-1.2,1.5,-1.8,-1.57,0", "--shape", "half-circle", "--center", "0.467,0.109,0.281",
    "--radius", "0.15", "--plane", "xz", "--path-duration", "3", "--hold", "1",
]  # fmt: skip
"""The README's UR5 task on the command line (as ``track`` takes it)."""
TIMING_COLUMNS = ("t_opt_mean_s", "t_opt_median_s", "t_opt_max_s", "t_sim_s", "finished_at")
"""Row columns that measure wall time, not the run: they differ between equal runs."""


def test_cli_sweep_on_a_robot_equals_the_python_scenario_sweep(tmp_path, capsys):
    """``sweep ur5 --passive ... --q0 ...`` over two parameters gives the rows of the Python
    ``run_sweep`` on the equivalent Scenario (same keys, every non-timing cell equal:
    deterministic runs in one process), and each resumes the other's table."""
    from predictive_control import HalfCircle, PassiveJoint
    from predictive_control.experiments.options import RobotSource, RunOptions, Start
    from predictive_control.experiments.scenario import Scenario

    params = ["w_r=1000,2000", "horizon_s=0.3,0.4"]
    cli_table, py_table = tmp_path / "cli.csv", tmp_path / "py.csv"
    argv = [
        "sweep", *UR5_CLI, "--duration", str(SHORT_S), "--param", params[0],
        "--param", params[1], "--workers", "0", "--quiet",
    ]  # fmt: skip
    assert cli_main([*argv, "--table", str(cli_table)]) == 0
    assert "4 run(s) simulated, 0 found" in capsys.readouterr().out
    passive = (
        PassiveJoint("wrist_1_joint", 20.0, 1.0, -1.8),
        PassiveJoint("wrist_2_joint", 10.0, 0.5, -1.57),
    )
    path = HalfCircle(center=(0.467, 0.109, 0.281), radius=0.15, plane="xz", duration_s=3.0)
    scenario = Scenario(
        RobotSource("ur5", passive=passive), path,
        start=Start(q0=(0.0, -1.2, 1.5, -1.8, -1.57, 0.0)), run=RunOptions(duration_s=4.0),
    )  # fmt: skip
    base = SweepBase(method="vpc-multisegment", scenario=scenario, duration_s=SHORT_S)
    report = run_sweep(base, [parse_parameter(p) for p in params], py_table, quiet(workers=0))
    assert (report.ran, report.skipped) == (4, 0)
    cli_rows, py_rows = ResultTable(cli_table).rows(), ResultTable(py_table).rows()
    assert [r["key"] for r in cli_rows] == [r["key"] for r in py_rows]
    assert len({r["rms_error_m"] for r in py_rows}) > 1  # the swept settings act
    for a, b in zip(cli_rows, py_rows):
        assert a["status"] == "ok"
        assert {k: v for k, v in a.items() if k not in TIMING_COLUMNS} == {
            k: v for k, v in b.items() if k not in TIMING_COLUMNS
        }
    for table in (cli_table, py_table):
        assert cli_main([*argv, "--table", str(table)]) == 0
        assert "0 run(s) simulated, 4 found" in capsys.readouterr().out


def test_cli_sweep_refuses_robot_options_without_a_robot(tmp_path, capsys):
    """``sweep --passive ...`` on a benchmark arm exits 5 naming the option, not ignoring it."""
    argv = ["sweep", "--passive", "A3:10:1", "--param", "w_r=1000", "--table",
            str(tmp_path / "x.csv")]  # fmt: skip
    assert cli_main(argv) == 5
    err = capsys.readouterr().err
    assert "--passive" in err and "ROBOT" in err
    assert not (tmp_path / "x.csv").exists()


def test_a_scenario_plant_step_other_than_the_sweeps_is_refused():
    """A Scenario whose RunOptions.dt_s differs from the sweep's plant step is an error
    naming both, not a step silently replaced."""
    from predictive_control import HalfCircle
    from predictive_control.experiments.options import RunOptions
    from predictive_control.experiments.scenario import Scenario

    path = HalfCircle(center=(1.0, 0.5), radius=0.1, plane="xy", duration_s=1.0)
    scenario = Scenario("planar_3dof", path, run=RunOptions(dt_s=5e-4))
    with pytest.raises(SettingsError, match=r"simulation\.dt_s"):
        SweepBase(scenario=scenario)


def test_equal_scenarios_written_differently_get_one_key():
    """Two scenarios equal under ``==`` (integer vs float stiffness, numpy vs Python
    floats, a passive joint's provenance) get the same run key; a different stiffness a
    different one."""
    import numpy as np

    from predictive_control import HalfCircle, PassiveJoint
    from predictive_control.experiments.options import RobotSource, Start
    from predictive_control.experiments.scenario import Scenario

    path = HalfCircle(center=(0.467, 0.109, 0.281), radius=0.15, plane="xz", duration_s=3.0)

    def scenario(stiffness, source=""):
        joint = PassiveJoint("wrist_1_joint", stiffness, 1, -1.8, source=source)
        return Scenario(RobotSource("ur5", passive=(joint,)), path, start=Start(q0=[0] * 6))

    a, b = scenario(20), scenario(np.float64(20.0), source="--passive wrist_1_joint:20:1:-1.8")
    assert a == b
    key = run_key(SweepBase(method="vpc-multisegment", scenario=a), {"w_r": 1000.0})
    assert key == run_key(SweepBase(method="vpc-multisegment", scenario=b), {"w_r": 1000.0})
    other = SweepBase(method="vpc-multisegment", scenario=scenario(21))
    assert run_key(other, {"w_r": 1000.0}) != key
