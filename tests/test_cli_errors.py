"""The command line on bad input and failure: one line on stderr, the class's exit code,
and nothing computed is lost.

Quick cases call :func:`predictive_control.cli.main` in-process; closed loops that go
wild (unreachable path, divergence) and Ctrl-C run the console script as a subprocess,
as a user would. Runs are kept short (0.3-1.5 s of simulated time where possible).
"""

from __future__ import annotations

import json
import math
import os
import select
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from predictive_control import errors
from predictive_control.cli import EXIT_INTERRUPTED, main
from predictive_control.cli import benchmark as benchmark_cmd
from predictive_control.cli import track as track_cmd
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.sim import result as result_module
from predictive_control.sim.result import SimulationResult

SCRIPT = shutil.which("predictive-control", path=str(Path(sys.executable).parent)) or shutil.which(
    "predictive-control"
)
SHORT_RUN = [
    "--method", "vpc-paper", "--path-duration", "0.3", "--hold", "0", "--quiet",
    "--max-error", "1",
]  # fmt: skip
"""A 0.3 s run of the default path (the paper's controller: cheapest per step); a half circle
in 0.3 s is tracked with ~90 mm error, so the tolerance is raised: these tests are about
files and exit codes, not accuracy."""
SUBPROCESS_TIMEOUT_S = 120.0
"""Upper bound for one console-script run on a busy 2-core machine."""

EXIT_CODES = {
    errors.PredictiveControlError: 2,
    errors.ModelError: 3,
    errors.URDFError: 3,
    errors.PassiveJointError: 3,
    errors.FrameNotFoundError: 3,
    errors.ActuationError: 3,
    errors.PathError: 4,
    errors.SettingsError: 5,
    errors.NumericalError: 6,
    errors.SingularSystemError: 6,
    errors.SylvesterResonanceError: 6,
    errors.SimulationDiverged: 7,
    errors.OutputError: 8,
    errors.OutputExistsError: 8,
    errors.RecordError: 12,
    errors.UnexcitedParameterError: 12,
}
"""The exit-code table of the README, by class."""


def run_main(capsys, *argv: str) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``main(argv)``."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def error_line(err: str) -> str:
    """The single error line on stderr (fails on tracebacks or several lines)."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got {lines}"
    assert lines[0].startswith("predictive-control: error: "), lines[0]
    return lines[0]


def run_script(*argv: str, timeout: float = SUBPROCESS_TIMEOUT_S) -> subprocess.CompletedProcess:
    assert SCRIPT is not None, "the console script predictive-control is not installed"
    return subprocess.run(
        [SCRIPT, *map(str, argv)], capture_output=True, text=True, timeout=timeout, check=False
    )


def test_exit_code_table():
    """Each error class has the exit code of the README table; interruption is 130."""
    for cls, code in EXIT_CODES.items():
        assert cls.exit_code == code, cls.__name__
    assert EXIT_INTERRUPTED == 130
    assert track_cmd.EXIT_DIVERGED == errors.SimulationDiverged.exit_code


# --- command-line values -------------------------------------------------------------------


def test_unknown_passive_joint(capsys):
    """--passive on an unknown joint: exit 3, the joint and the movable joints named."""
    code, _, err = run_main(capsys, "track", "planar_3dof", "--passive", "A9:1:1", "--quiet")
    line = error_line(err)
    assert code == 3
    assert "joint 'A9'" in line and "no such movable joint" in line
    assert "movable joints: A1, A2, A3" in line


@pytest.mark.parametrize(
    ("spec", "needle"),
    [("A3:x:2", "'x'"), ("A3:1", "JOINT:K:C"), ("A3:-1:2", "stiffness"), ("A3:1:nan", "damping")],
)
def test_malformed_passive_numbers(capsys, spec, needle):
    """A malformed or invalid --passive number: exit 3 and a line quoting what is wrong."""
    code, _, err = run_main(capsys, "track", "planar_3dof", "--passive", spec, "--quiet")
    assert code == 3
    assert needle in error_line(err)


@pytest.mark.parametrize(
    ("option", "value", "code", "needle"),
    [
        ("--center", "0.2,abc", 4, "--center"),
        ("--lock", "A1=abc", 5, "--lock"),
        ("--q0", "0.1,x,0", 5, "q0"),
        ("--hold", "-1", 5, "--hold"),
    ],
)
def test_malformed_numbers_in_options(capsys, option, value, code, needle):
    """Malformed numbers in --center, --lock, --q0, --hold: one line naming the option."""
    exit_code, _, err = run_main(capsys, "track", "planar_3dof", option, value, "--quiet")
    assert exit_code == code
    assert needle in error_line(err)


def test_non_numeric_float_option_is_usage_error(capsys):
    """A non-numeric --w-r is refused by the parser (exit 2) naming the option."""
    with pytest.raises(SystemExit) as info:
        main(["track", "planar_3dof", "--w-r", "abc"])
    assert info.value.code == 2
    assert "--w-r" in capsys.readouterr().err


CSV_CASES = {
    "missing column": ("t,x\n0,1.0\n1,1.1\n", None, "y", "lacks column"),
    "non-numeric cell": ("t,x,y\n0,1.0,0.5\n1,abc,0.5\n", 2, "x", "not a number"),
    "nan": ("t,x,y\n0,1.0,0.5\n1,nan,0.5\n", 2, "x", "not finite"),
    "time not increasing": ("t,x,y\n0,1.0,0.5\n1,1.1,0.5\n1,1.2,0.5\n", 3, "t", "not after"),
    "one row": ("t,x,y\n0,1.0,0.5\n", None, None, "at least two waypoints"),
}


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_bad_path_csv(capsys, tmp_path, case):
    """A bad --path-csv gives exit 4 and one line naming the file, the row and the column."""
    text, row, column, needle = CSV_CASES[case]
    file = tmp_path / "path.csv"
    file.write_text(text, encoding="utf-8")
    code, _, err = run_main(capsys, "track", "planar_3dof", "--path-csv", file, "--quiet")
    line = error_line(err)
    assert code == 4
    assert str(file) in line and needle in line
    if row is not None:
        assert f"row {row}" in line
    if column is not None:
        assert f"column '{column}'" in line


@pytest.mark.parametrize(
    ("args", "setting"),
    [
        (["--horizon", "0.001", "--dt-apply", "0.005"], "horizon_s"),
        (["--w-r", "0"], "w_r"),
        (["--w-r", "-1"], "w_r"),
        (["--w-tau", "nan"], "w_tau"),
        (["--dt", "0"], "dt"),
        (["--dt-apply", "-1"], "dt_apply_s"),
        (["--segments", "0"], "segments"),
    ],
)
def test_bad_settings(capsys, args, setting):
    """An out-of-range controller or plant setting: SettingsError, exit 5, naming it."""
    code, _, err = run_main(capsys, "track", "planar_3dof", *args, "--quiet")
    line = error_line(err)
    assert code == 5
    assert f"setting {setting}=" in line


def test_horizon_shorter_than_application_interval_says_why(capsys):
    """--horizon below --dt-apply names both settings."""
    _, _, err = run_main(
        capsys, "track", "planar_3dof", "--horizon", "0.001", "--dt-apply", "0.005", "--quiet"
    )
    assert "dt_apply_s=0.005" in error_line(err)


# --- output directories --------------------------------------------------------------------


def test_existing_output_is_not_overwritten(capsys, tmp_path):
    """track --out DIR twice: the second run fails with OutputExistsError (exit 8) and keeps
    the first result; with --overwrite it replaces it."""
    out = tmp_path / "run"
    code, stdout, _ = run_main(
        capsys, "track", "planar_3dof", *SHORT_RUN, "--no-plots", "--out", out
    )
    assert code == 0, stdout
    before = (out / "summary.json").read_bytes()
    code, _, err = run_main(capsys, "track", "planar_3dof", *SHORT_RUN, "--out", out)
    line = error_line(err)
    assert code == 8
    assert str(out) in line and "--overwrite" in line
    assert (out / "summary.json").read_bytes() == before
    code, _, _ = run_main(
        capsys, "track", "planar_3dof", *SHORT_RUN, "--no-plots", "--out", out, "--overwrite"
    )
    assert code == 0
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"


def test_output_path_that_is_a_file(capsys, tmp_path):
    """--out naming an existing file: exit 8 before anything is simulated."""
    file = tmp_path / "taken"
    file.write_text("not a directory")
    code, _, err = run_main(capsys, "track", "planar_3dof", *SHORT_RUN, "--out", file)
    assert code == 8
    assert "not a directory" in error_line(err)


def test_failing_write_keeps_previous_result(capsys, tmp_path, monkeypatch):
    """A write that fails (disk full at os.replace) gives exit 8 naming the directory; the
    previous result.npz and summary.json stay intact and no temporary file is left."""
    out = tmp_path / "run"
    assert run_main(capsys, "track", "planar_3dof", *SHORT_RUN, "--no-plots", "--out", out)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def disk_full(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(result_module.os, "replace", disk_full)
    code, _, err = run_main(
        capsys, "track", "planar_3dof", *SHORT_RUN, "--no-plots", "--out", out, "--overwrite"
    )
    monkeypatch.undo()
    line = error_line(err)
    assert code == 8
    assert str(out) in line and "No space left" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


# --- Ctrl-C outside the simulation -------------------------------------------------------------


def test_interrupt_while_loading(capsys, tmp_path, monkeypatch):
    """Ctrl-C while the robot loads: exit 130, 'interrupted' on stderr, no output written."""

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(TrackingProblem, "from_source", interrupted)
    code, _, err = run_main(capsys, "track", "planar_3dof", *SHORT_RUN, "--out", tmp_path / "o")
    assert code == EXIT_INTERRUPTED
    assert "interrupted" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_interrupt_while_plotting_keeps_result(capsys, tmp_path, monkeypatch):
    """Ctrl-C while the plots are drawn: exit 130, and the finished result is already saved."""
    from predictive_control.viz import plots

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "write_standard_plots", interrupted)
    out = tmp_path / "run"
    code, _, err = run_main(capsys, "track", "planar_3dof", *SHORT_RUN, "--out", out)
    assert code == EXIT_INTERRUPTED
    assert "Traceback" not in err
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"
    assert SimulationResult.load(out).t[-1] == pytest.approx(0.3)


def _fake_result(arm: str, method: str) -> SimulationResult:
    n = 3
    return SimulationResult(
        t=np.arange(n) * 1e-3,
        q=np.zeros((n, 3)),
        v=np.zeros((n, 3)),
        a=np.zeros((n, 3)),
        tau=np.zeros((n, 2)),
        tcp=np.zeros((n, 3)),
        desired=np.zeros((n, 2)),
        output=np.zeros((n, 2)),
        section_t=np.zeros(1),
        t_opt=np.zeros(1),
        meta={"arm": arm, "method": method, "w_r": 2000.0, "w_tau": 1.0},
    )


def test_benchmark_interrupt_between_cases_keeps_rows(capsys, tmp_path, monkeypatch):
    """Ctrl-C while the second case is being set up: exit 130 and the JSON keeps the first
    row and says the run was interrupted."""
    calls = []

    def run_case(arm, method, config, progress=None):
        calls.append(method)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return _fake_result(arm, method)

    monkeypatch.setattr(benchmark_cmd, "run_case", run_case)
    file = tmp_path / "rows.json"
    code, _, err = run_main(
        capsys, "benchmark", "--arm", "3dof", "--method", "vpc-paper",
        "--method", "vpc-multisegment", "--json", file, "--quiet",
    )  # fmt: skip
    assert code == EXIT_INTERRUPTED
    assert "Traceback" not in err
    doc = json.loads(file.read_text())
    assert doc["interrupted"] is True
    assert [r["method"] for r in doc["rows"]] == ["vpc-paper"]


# --- closed loops that go wrong (console script) ------------------------------------------


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _assert_finite_result(out: Path) -> SimulationResult:
    res = SimulationResult.load(out)
    assert res.t.size > 1
    for name in ("q", "v", "tau", "tcp"):
        assert np.all(np.isfinite(getattr(res, name))), f"non-finite {name} in the result"
    return res


def test_path_partly_outside_workspace_is_refused_before_the_run(tmp_path):
    """A line leaving the 2 m workspace of planar_3dof: exit 4 before the run, one line
    naming the first unreachable point and its time, nothing written."""
    out = tmp_path / "run"
    proc = run_script(
        "track", "planar_3dof", "--method", "vpc-paper", "--shape", "line",
        "--start", "1.0,0.5", "--end", "2.4,0.5", "--path-duration", "1", "--hold", "0.5",
        "--out", out, "--no-plots", "--quiet",
    )  # fmt: skip
    assert proc.returncode == 4, proc.stderr
    assert "Traceback" not in proc.stderr
    line = error_line(proc.stderr)
    assert "leaves the workspace of planar_3dof" in line and "t = 0." in line
    assert not (out / "summary.json").exists()
    assert "robot planar_3dof:" not in proc.stdout, "the run must not start"


def test_path_far_outside_workspace_is_refused_before_the_run(tmp_path):
    """A half circle of radius 5 m around planar_3dof (reach 2 m): exit 4 before the run,
    the start 3 m from the TCP named, no traceback."""
    out = tmp_path / "run"
    proc = run_script(
        "track", "planar_3dof", "--center", "0,0", "--radius", "5", "--path-duration", "1",
        "--hold", "0.5", "--out", out, "--no-plots", "--quiet",
    )  # fmt: skip
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 4, proc.stderr
    assert "starts 3000.0 mm from the TCP" in error_line(proc.stderr)
    assert not (out / "summary.json").exists()


def test_divergence_is_saved_and_explained(tmp_path):
    """An unstable horizon (0.2 s, paper's method, 3DoF benchmark path): the run stops,
    the result is saved with status 'diverged' and the time, exit 7, and stderr says which
    setting to change. (The paper's own unstable settings: test_failures.py.)"""
    out = tmp_path / "run"
    proc = run_script(
        "track", "planar_3dof", "--method", "vpc-paper", "--horizon", "0.2",
        "--center", "0.2,0.4", "--radius", "1.2", "--path-duration", "5", "--hold", "5",
        "--out", out, "--no-plots", "--quiet",
    )  # fmt: skip
    assert proc.returncode == 7, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    summary = _summary(out)
    assert summary["status"] == "diverged"
    t_div = summary["diverged_at_s"]
    assert 0.0 < t_div < 10.0
    assert summary["simulated_until_s"] == pytest.approx(t_div)
    res = _assert_finite_result(out)
    assert res.status == "diverged" and res.diverged_at_s == t_div
    assert f"diverged at t = {t_div:.3f} s" in proc.stderr
    assert "lengthen the horizon" in proc.stderr


# --- Ctrl-C during a long run (console script) ---------------------------------------------


PAUSE_AT = Path(__file__).with_name("pause_at.py")
"""The launcher that pauses a run at a simulated time until a signal arrives."""
PAUSE_AT_S = 0.5
"""Simulated time [s] at which an interrupted run waits for Ctrl-C: under way, not at its end."""


@pytest.fixture
def spawn():
    """Start console-script processes; each is ended and its pipes closed at teardown,
    also when the test fails (no unclosed pipe leaks into a later test)."""
    started: list[subprocess.Popen] = []

    def start(*argv: str, pause_at_s: float | None = None) -> subprocess.Popen:
        assert SCRIPT is not None, "the console script predictive-control is not installed"
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        if pause_at_s is None:
            command = [SCRIPT, *map(str, argv)]
        else:
            command = [sys.executable, str(PAUSE_AT), str(pause_at_s), *map(str, argv)]
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        started.append(proc)
        return proc

    yield start
    for proc in started:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=SUBPROCESS_TIMEOUT_S)  # reads and closes both pipes


def _wait_for(proc: subprocess.Popen, stream, needle: bytes, timeout: float) -> None:
    """Read ``stream`` until ``needle`` appears (the run has got that far)."""
    seen, deadline = b"", time.monotonic() + timeout
    while needle not in seen:
        left = deadline - time.monotonic()
        assert left > 0 and proc.poll() is None, f"{needle!r} never appeared: {seen[-400:]!r}"
        ready, _, _ = select.select([stream], [], [], min(left, 0.5))
        if ready:
            seen += os.read(stream.fileno(), 4096)


def _interrupt_when_paused(proc: subprocess.Popen) -> tuple[int, str, str]:
    """Ctrl-C once the run waits at :data:`PAUSE_AT_S`: (exit code, stdout, stderr)."""
    _wait_for(proc, proc.stderr, b"paused at t = ", SUBPROCESS_TIMEOUT_S)
    assert proc.poll() is None, "the run ended before Ctrl-C"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=SUBPROCESS_TIMEOUT_S)
    return proc.returncode, out.decode(), err.decode()


def test_ctrl_c_during_track_keeps_partial_result(tmp_path, spawn):
    """SIGINT during a track run (at 0.5 s of 25 s): exit 130, DIR/summary.json with status
    'interrupted' and a loadable result.npz of the samples simulated so far."""
    out = tmp_path / "run"
    proc = spawn(
        "track", "planar_3dof", "--path-duration", "5", "--hold", "20", "--out", out, "--quiet",
        pause_at_s=PAUSE_AT_S,
    )  # fmt: skip
    code, _, err = _interrupt_when_paused(proc)
    assert code == EXIT_INTERRUPTED, err
    assert "Traceback" not in err
    summary = _summary(out)
    assert summary["status"] == "interrupted"
    assert PAUSE_AT_S <= summary["simulated_until_s"] < 25.0
    res = _assert_finite_result(out)
    assert res.status == "interrupted"
    assert math.isclose(res.t[-1], summary["simulated_until_s"])
    assert "partial result" in err


def test_ctrl_c_during_benchmark_keeps_interrupted_row(tmp_path, spawn):
    """SIGINT during benchmark --arm 3dof --method vpc-paper (at 0.5 s of 10 s): exit 130
    and the JSON holds the interrupted row (status 'interrupted', the time reached)."""
    file = tmp_path / "rows.json"
    proc = spawn("benchmark", "--arm", "3dof", "--method", "vpc-paper", "--homogeneous",
                 "direct", "--json", file, "--quiet", pause_at_s=PAUSE_AT_S)  # fmt: skip
    code, _, err = _interrupt_when_paused(proc)
    assert code == EXIT_INTERRUPTED, err
    assert "Traceback" not in err
    doc = json.loads(file.read_text())
    assert doc["interrupted"] is True
    (row,) = doc["rows"]
    assert row["status"] == "interrupted"
    assert row["arm"] == "3dof" and row["method"] == "vpc-paper"
    assert PAUSE_AT_S <= row["simulated_until_s"] < 10.0


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    kids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                kids.append(int(entry.name))
    return kids


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to list child processes")
def test_sigterm_to_replay_stops_its_meshcat_server(tmp_path, spawn):
    """SIGTERM to `replay DIR` while it serves (a meshcat server on localhost, started as
    its child process): the command ends and the server process is gone."""
    out = tmp_path / "run"
    run_script("track", "planar_3dof", *SHORT_RUN, "--out", out, "--no-plots", "--quiet")
    proc = spawn("replay", out)
    _wait_for(proc, proc.stdout, b"meshcat viewer: open", SUBPROCESS_TIMEOUT_S)
    servers = _children(proc.pid)
    assert servers, "replay started no server process"
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=SUBPROCESS_TIMEOUT_S)
    deadline = time.monotonic() + SUBPROCESS_TIMEOUT_S  # a bound, not a synchronisation
    while time.monotonic() < deadline and any(_running(p) for p in servers):
        time.sleep(0.1)  # polling: the loop ends as soon as the servers are gone
    alive = [p for p in servers if _running(p)]
    assert not alive, f"meshcat server(s) {alive} still running after SIGTERM"


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        state = (Path(f"/proc/{pid}") / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"
