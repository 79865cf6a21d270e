"""Parameter sweeps of the predictive controllers: grids, a resumable table, stability edges.

The paper's Sec. 3.5 sweeps one controller setting at a time on the 3DoF arm and reports
where "stability loss" sets in (Table 6, Figs. 11-17). This module does that for any grid
of settings of a benchmark arm:

* :func:`parse_parameter` reads ``NAME=START:STOP:STEP`` (``STOP`` included when it lies on
  the grid, whatever the float rounding) or ``NAME=A,B,C``; several parameters span the full
  grid (:func:`grid`).
* Every grid point is one closed-loop run (:func:`simulate_point`: ``run_case`` with the
  settings replaced); its row is ``benchmark_row`` flattened (the paper's reference figures
  of Table 4 are dropped, per-actuator lists become ``max_abs_torque_1_Nm``, ...), plus the
  settings, the stability verdict and a stable run key (:func:`run_key`).
* Rows are appended to a CSV :class:`ResultTable` as runs finish (one line, flushed and
  fsynced). A restarted sweep reads the table and skips every key already in it, so an
  interrupted sweep resumes without recomputing or losing a finished run. The key hashes
  the resolved settings, not the code version: use a new table after changing the code.
* Runs go through the ``concurrent.futures`` interface (:func:`open_executor`): a local
  process pool, or a Dask cluster (``distributed.Client(address).get_executor()``).
* :func:`find_boundary` bisects between a stable and an unstable value of one parameter.

Stability (:class:`StabilityCriterion`): a run is *stable* when the simulator did not stop it
(``status == "ok"``: the state stayed finite, |q'| <= 100 rad/s, |E_r| <= 5 m and
|tau_j| <= 1e6 N m, :class:`~predictive_control.simulator.DivergenceBounds`) **and** its
max |E_r| over the whole run stays <= 0.5 m. The extra bound catches the paper's bounded but
useless oscillation, and makes the verdict robust to round-off: on the 3DoF arm w_r = 600 1/m
swings with max |E_r| ~ 2 m and |tau| ~ 2e4 N m, and whether the speed bound trips before
10 s depends on the last bits (one run ended "ok" with max |E_r| = 1.93 m, another tripped
|q'| > 100 rad/s at 8.1 s), while w_r = 700 1/m stays at 0.13 m and 62 N m. 0.5 m is ten
times the paper's max error at the Table 3 settings (0.0493 m) and 42 % of the path radius
(1.2 m); the largest max |E_r| of a run that ends "ok" inside the paper's Table 6 ranges is
0.20 m (Delta t_a = 0.16 s).
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import (
    FIRST_COMPLETED,
    BrokenExecutor,
    Executor,
    Future,
    ProcessPoolExecutor,
    wait,
)
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits
from tqdm import tqdm

from .benchmark import BenchmarkConfig, benchmark_row, build_controller, run_case
from .benchmark_arms import ARMS, load_benchmark
from .controller import PredictiveSettings
from .dynamics import PartitionedDynamics
from .errors import PredictiveControlError, SettingsError
from .multisegment import MultiSegmentSettings
from .result import SimulationResult
from .simulator import DivergenceBounds, SimulationSettings, simulate

PARAMETERS: dict[str, type] = {
    "w_r": float,
    "w_tau": float,
    "dt_apply_s": float,
    "horizon_s": float,
    "segments": int,
    "method": str,
}
"""Parameters a sweep can vary, with their type."""
SWEEP_METHODS = ("vpc-paper", "vpc-multisegment")
"""Methods with settings to sweep."""
SETTINGS_COLUMNS = ("w_r", "w_tau", "dt_apply_s", "horizon_s", "segments")
"""Controller settings written to every row (``segments`` empty for vpc-paper)."""
MAX_GRID_POINTS = 100_000
"""Largest grid accepted (guards against typos such as ``w_r=1:1e9:1``)."""
VALUE_DIGITS = 12
"""Significant digits grid values are rounded to, so 0.32 + 3 * 0.01 is 0.35 in every key."""
RANGE_TOLERANCE = 1e-9
"""Fraction of a step by which ``STOP`` may miss the grid and still be included."""
DEFAULT_MAX_ERROR_M = 0.5
"""Extra stability bound on max |E_r| [m] (module docstring)."""
DROPPED_KEYS = ("paper", "paper_window", "ratio_rms", "ratio_max")
"""Keys of ``benchmark_row`` that compare with the paper's Table 4 settings: not swept rows."""
UNIT_SUFFIXES = ("Nm", "m", "s", "rad")
"""Unit suffixes kept last when a list column is flattened (``max_abs_torque_1_Nm``)."""
Point = Mapping[str, Any]
Runner = Callable[["SweepBase", Point], "SimulationResult | dict[str, Any]"]


class BracketError(SettingsError):
    """The values given to :func:`find_boundary` do not bracket a stability edge."""


# -- grids ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Parameter:
    """One swept parameter.

    Attributes:
        name: One of :data:`PARAMETERS`.
        values: Its values in sweep order (units of the setting, e.g. [s] for horizon_s).
    """

    name: str
    values: tuple[Any, ...]


def parse_parameter(spec: str) -> Parameter:
    """Read ``NAME=START:STOP:STEP`` or ``NAME=A,B,C`` (``NAME=A`` for one value).

    Raises:
        SettingsError: Unknown name, malformed numbers, empty or reversed range.
    """
    name, sep, text = spec.partition("=")
    name, text = name.strip(), text.strip()
    if not sep or not name or not text:
        raise SettingsError(
            "param", spec, f"write NAME=START:STOP:STEP or NAME=A,B,C; NAME one of {_names()}"
        )
    if name not in PARAMETERS:
        raise SettingsError("param", spec, f"unknown parameter {name!r}; use one of {_names()}")
    kind = PARAMETERS[name]
    if ":" in text:
        if kind is str:
            raise SettingsError("param", spec, f"{name} takes a list A,B,C, not a range")
        values = _parse_range(spec, name, text, kind)
    else:
        values = tuple(_parse_value(spec, name, item.strip(), kind) for item in text.split(","))
    if len(set(values)) != len(values):
        raise SettingsError("param", spec, "a value is listed twice")
    if kind is str and not set(values) <= set(SWEEP_METHODS):
        raise SettingsError("param", spec, f"methods to sweep: {SWEEP_METHODS}")
    return Parameter(name, values)


def grid(parameters: Sequence[Parameter]) -> list[dict[str, Any]]:
    """The full grid of several parameters (the last one varies fastest).

    Raises:
        SettingsError: A parameter appears twice or the grid has more than
            :data:`MAX_GRID_POINTS` points.
    """
    names = [p.name for p in parameters]
    for name in names:
        if names.count(name) > 1:
            raise SettingsError("param", name, "is given twice; list all its values in one")
    size = math.prod(len(p.values) for p in parameters)
    if size > MAX_GRID_POINTS:
        raise SettingsError("param", names, f"the grid has {size} points (max {MAX_GRID_POINTS})")
    return [dict(zip(names, combo)) for combo in itertools.product(*(p.values for p in parameters))]


def _names() -> str:
    return ", ".join(PARAMETERS)


def _round(x: float) -> float:
    return float(f"{x:.{VALUE_DIGITS}g}")


def _parse_value(spec: str, name: str, text: str, kind: type) -> Any:
    if kind is str:
        if not text:
            raise SettingsError("param", spec, "an empty value")
        return text
    try:
        value = float(text)
    except ValueError:
        raise SettingsError("param", spec, f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise SettingsError("param", spec, f"{text!r} is not finite")
    if kind is int:
        if value != int(value):
            raise SettingsError("param", spec, f"{name} takes integers, not {text!r}")
        return int(value)
    return _round(value)


def _parse_range(spec: str, name: str, text: str, kind: type) -> tuple[Any, ...]:
    parts = text.split(":")
    if len(parts) != 3:
        raise SettingsError("param", spec, "a range is START:STOP:STEP (three numbers)")
    start, stop, step = (_parse_value(spec, name, p.strip(), kind) for p in parts)
    if step <= 0:
        raise SettingsError("param", spec, "the step must be positive")
    if stop < start:
        raise SettingsError("param", spec, "STOP is below START")
    n = math.floor((stop - start) / step + RANGE_TOLERANCE) + 1
    if n > MAX_GRID_POINTS:
        raise SettingsError("param", spec, f"{n} values (max {MAX_GRID_POINTS})")
    if kind is int:
        return tuple(start + i * step for i in range(n))
    return tuple(_round(start + i * step) for i in range(n))


# -- runs -------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepBase:
    """The fixed part of a sweep: arm, method and the settings a grid point replaces.

    Attributes:
        arm: Benchmark arm ("3dof" or "4dof").
        method: "vpc-paper" or "vpc-multisegment" (a grid may vary it).
        paper: Settings of the paper's controller.
        multisegment: Settings of the multi-segment controller.
        simulation: Plant settings (RK4 step, divergence bounds).
        duration_s: Simulated time [s]; None for the benchmark's 10 s.
        variant: Benchmark variant ("ccw" or "cw").
    """

    arm: str = "3dof"
    method: str = "vpc-paper"
    paper: PredictiveSettings = field(default_factory=PredictiveSettings)
    multisegment: MultiSegmentSettings = field(default_factory=MultiSegmentSettings)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    duration_s: float | None = None
    variant: str = "ccw"

    def __post_init__(self) -> None:
        if self.arm not in ARMS:
            raise SettingsError("arm", self.arm, f"use one of {ARMS}")
        if self.method not in SWEEP_METHODS:
            raise SettingsError("method", self.method, f"use one of {SWEEP_METHODS}")
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0
        ):
            raise SettingsError("duration_s", self.duration_s, "must be positive")


@dataclass(frozen=True)
class Run:
    """One grid point to simulate.

    Attributes:
        key: Stable key (:func:`run_key`).
        point: Swept parameter values.
        base: Fixed settings.
        kind: "grid" or "boundary" (who asked for the run).
    """

    key: str
    point: dict[str, Any]
    base: SweepBase
    kind: str = "grid"


def configure(base: SweepBase, point: Point) -> tuple[str, BenchmarkConfig]:
    """The method and benchmark configuration of a grid point (settings validated).

    Raises:
        SettingsError: A value is out of range, or ``segments`` is set for vpc-paper.
    """
    method = point.get("method", base.method)
    if method not in SWEEP_METHODS:
        raise SettingsError("method", method, f"use one of {SWEEP_METHODS}")
    settings = {k: v for k, v in point.items() if k != "method"}
    paper, multi = base.paper, base.multisegment
    if method == "vpc-paper":
        if "segments" in settings:
            raise SettingsError("segments", settings["segments"], "vpc-paper has no segments")
        paper = replace(paper, **settings)
    else:
        multi = replace(multi, **settings)
    config = BenchmarkConfig(
        arms=(base.arm,),
        methods=(method,),
        paper=paper,
        multisegment=multi,
        simulation=base.simulation,
        variant=base.variant,
    )
    return method, config


def run_key(base: SweepBase, point: Point) -> str:
    """A key naming the run: readable values plus a hash of every resolved setting.

    Equal settings give equal keys whichever grid or bisection asked for them, so the
    table doubles as a cache. Safe as a directory name.
    """
    method, config = configure(base, point)
    settings = config.paper if method == "vpc-paper" else config.multisegment
    described = {
        "arm": base.arm,
        "method": method,
        "variant": base.variant,
        "duration_s": base.duration_s,
        "simulation": repr(base.simulation),
        "settings": repr(settings),
    }
    digest = hashlib.sha1(json.dumps(described, sort_keys=True).encode()).hexdigest()[:10]
    values = "_".join(f"{k}={_fmt(point[k])}" for k in sorted(point) if k != "method")
    return "-".join(p for p in (base.arm, method, values, digest) if p)


def plan_runs(base: SweepBase, points: Iterable[Point], kind: str = "grid") -> list[Run]:
    """The runs of some grid points; bad settings fail here, before anything runs."""
    return [Run(run_key(base, p), dict(p), base, kind) for p in points]


def simulate_point(base: SweepBase, point: Point) -> SimulationResult:
    """The default runner: one closed-loop run of the benchmark with the point's settings.

    ``run_case`` always simulates the benchmark's 10 s; a shorter ``base.duration_s``
    builds the same case with that duration.
    """
    method, config = configure(base, point)
    if base.duration_s is None:
        return run_case(base.arm, method, config)
    bench = load_benchmark(base.arm, base.variant)
    dynamics = PartitionedDynamics(bench.robot)
    controller, settings = build_controller(method, dynamics, bench, config)
    meta = {
        "arm": base.arm,
        "method": method,
        "robot": bench.robot.name,
        "w_r": settings["w_r"],
        "w_tau": settings["w_tau"],
        "settings": settings,
        "variant": base.variant,
    }
    sim = replace(config.simulation, duration_s=base.duration_s)
    return simulate(dynamics, controller, bench.trajectory, bench.q0, settings=sim, meta=meta)


def execute_run(
    run: Run, runner: Runner = simulate_point, keep_result: bool = False
) -> tuple[dict[str, Any], SimulationResult | None]:
    """Worker side: run one point with one BLAS thread; its flat row and (maybe) result.

    A :class:`~predictive_control.errors.PredictiveControlError` of the set-up (e.g. a
    singular section problem) is a finding about the settings: it becomes a row with
    ``status = "error"``. Any other exception propagates and the run is not recorded.
    """
    with threadpool_limits(limits=1):
        try:
            out = runner(run.base, run.point)
        except PredictiveControlError as exc:
            return {"status": "error", "message": str(exc)}, None
    if isinstance(out, SimulationResult):
        row = flatten_row(benchmark_row(out))
        row["duration_s"] = out.meta.get("duration_s", run.base.duration_s)
        return row, out if keep_result else None
    return flatten_row(out), None


def flatten_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """A row with scalar cells: Table 4 references dropped, lists and dicts spread out."""
    out: dict[str, Any] = {}
    for key, value in row.items():
        if key in DROPPED_KEYS:
            continue
        if isinstance(value, Mapping):
            out.update({f"{key}_{k}": v for k, v in flatten_row(value).items()})
        elif isinstance(value, (list, tuple)):
            out.update({_indexed(key, i): v for i, v in enumerate(value, 1)})
        else:
            out[key] = value
    return out


def _indexed(key: str, i: int) -> str:
    stem, _, unit = key.rpartition("_")
    return f"{stem}_{i}_{unit}" if stem and unit in UNIT_SUFFIXES else f"{key}_{i}"


def _fmt(value: Any) -> str:
    return f"{value:.{VALUE_DIGITS}g}" if isinstance(value, float) else str(value)


# -- stability --------------------------------------------------------------------------
@dataclass(frozen=True)
class StabilityCriterion:
    """When a run counts as stable (module docstring).

    Attributes:
        max_error_m: Bound on max |E_r| over the run [m]; None keeps only the simulator's
            divergence bounds.
    """

    max_error_m: float | None = DEFAULT_MAX_ERROR_M

    def is_stable(self, row: Mapping[str, Any]) -> bool:
        """True if the run ended "ok" and (when known) its max |E_r| is within the bound."""
        if row.get("status") != "ok":
            return False
        if self.max_error_m is None or "max_error_m" not in row:
            return True
        e = row["max_error_m"]
        return e is not None and e <= self.max_error_m

    def describe(self, bounds: DivergenceBounds | None = None) -> str:
        """The criterion in words, with the simulator's divergence bounds (default ones)."""
        bounds = bounds or DivergenceBounds()
        text = (
            f"unstable = the simulator stopped the run (non-finite state, "
            f"|q'| > {bounds.max_speed:g} rad/s, |E_r| > {bounds.max_tracking_error_m:g} m or "
            f"|tau| > {bounds.max_torque:g} N m)"
        )
        if self.max_error_m is not None:
            text += f" or max |E_r| > {self.max_error_m:g} m over the run"
        return text


# -- the table --------------------------------------------------------------------------
class ResultTable:
    """A CSV table of finished runs: one line per run, durable once :meth:`append` returns.

    Opening it for writing (``with table:``) locks the file against a second sweep and
    drops a last line cut short by a crash. Columns are those of the first row; a row with
    new columns rewrites the table atomically with the wider header.

    Args:
        path: The CSV file (created on the first append).
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        self.columns: list[str] = []
        self._rows: dict[str, dict[str, Any]] = {}
        self._file: io.TextIOWrapper | None = None
        self._good_bytes = 0
        self._load()

    def _load(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        self._good_bytes = data.rfind(b"\n") + 1  # a line torn by a crash is dropped
        reader = csv.DictReader(io.StringIO(data[: self._good_bytes].decode()))
        self.columns = list(reader.fieldnames or [])
        if self.columns and "key" not in self.columns:
            raise SettingsError("table", str(self.path), "has no 'key' column: not a sweep table")
        for record in reader:
            if None in record or None in record.values():
                continue
            row = {k: _parse_cell(v) for k, v in record.items()}
            self._rows.setdefault(str(row["key"]), row)

    def __contains__(self, key: str) -> bool:
        return key in self._rows

    def __len__(self) -> int:
        return len(self._rows)

    def get(self, key: str) -> dict[str, Any] | None:
        """The row of a key, or None."""
        return self._rows.get(key)

    def rows(self) -> list[dict[str, Any]]:
        """All rows in file order (numbers parsed, empty cells None)."""
        return list(self._rows.values())

    def __enter__(self) -> ResultTable:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "a+", newline="", encoding="utf-8")
        _lock(self._file, self.path)
        self._file.truncate(self._good_bytes)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row (header first if the table is new), flush and fsync it."""
        if self._file is None:
            raise SettingsError("table", str(self.path), "open it with 'with table:' first")
        new = [k for k in row if k not in self.columns]
        if new and self._rows:
            self._rewrite(self.columns + new)
        elif new:
            self.columns += new
            self._write_line(self.columns)
        self._write_line([_format_cell(row.get(k)) for k in self.columns])
        self._rows[str(row["key"])] = {
            k: _parse_cell(_format_cell(row.get(k))) for k in self.columns
        }

    def _write_line(self, cells: Sequence[str]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        self._file.write(buf.getvalue())
        self._file.flush()
        os.fsync(self._file.fileno())

    def _rewrite(self, columns: list[str]) -> None:
        from .result import atomic_write

        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(columns)
        for r in self._rows.values():
            writer.writerow([_format_cell(r.get(k)) for k in columns])
        text = buf.getvalue().encode()
        atomic_write(self.path, lambda f: f.write(text))
        self._file.close()
        self._file = open(self.path, "a", newline="", encoding="utf-8")
        _lock(self._file, self.path)
        self.columns = columns


def _lock(file: io.TextIOWrapper, path: Path) -> None:
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return
    try:
        fcntl.flock(file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        file.close()
        raise SettingsError(
            "table", str(path), "another sweep is writing it; wait for it or use another table"
        ) from None


def _format_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return " ".join(str(value).splitlines())


def _parse_cell(text: str) -> Any:
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


# -- executors --------------------------------------------------------------------------
class InlineExecutor(Executor):
    """Runs each submitted call at once in this process (``workers=0``; debugging, tests)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:
            future.set_exception(exc)
        return future


def _init_worker() -> None:
    """Worker start: one BLAS thread, Ctrl-C left to the driver (which stops the pool)."""
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
    threadpool_limits(limits=1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _mp_context() -> multiprocessing.context.BaseContext:
    """Fork-server workers (fresh, thread-free, cheap after the first) where available."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload([__name__])
        return ctx
    return multiprocessing.get_context("spawn")


@contextlib.contextmanager
def open_executor(workers: int = 1, scheduler: str | None = None) -> Iterator[tuple[Executor, int]]:
    """A ``concurrent.futures`` executor and how many runs to keep in flight.

    Args:
        workers: Local worker processes; 0 runs everything in this process.
        scheduler: Address of a running Dask scheduler (``tcp://host:8786``); its workers
            must be able to import ``predictive_control``; start them with ``--nthreads 1``
            (a run holds the GIL). Overrides ``workers``.

    Local workers are started by a fork server (spawn where there is none): like any
    ``multiprocessing`` program, a script using them must guard its entry point with
    ``if __name__ == "__main__":``.

    Raises:
        SettingsError: Bad worker count, Dask not installed, or no scheduler there.
    """
    if scheduler is not None:
        try:
            import distributed
        except ImportError:
            raise SettingsError(
                "scheduler", scheduler, "needs Dask: pip install 'predictive-control[sweep]'"
            ) from None
        try:
            client = distributed.Client(scheduler, set_as_default=False, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise SettingsError(
                "scheduler", scheduler, f"cannot connect ({exc}); start `dask scheduler` first"
            ) from None
        try:
            slots = max(1, sum(client.nthreads().values()))
            yield client.get_executor(pure=False), 2 * slots
        finally:
            client.close()
        return
    if not isinstance(workers, int) or workers < 0:
        raise SettingsError("workers", workers, "a number of processes >= 0")
    if workers == 0:
        yield InlineExecutor(), 1
        return
    pool = ProcessPoolExecutor(workers, mp_context=_mp_context(), initializer=_init_worker)
    try:
        yield pool, workers
    except BaseException:
        _abandon(pool)
        raise
    pool.shutdown(wait=True)


def _abandon(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: pending runs are cancelled, running ones killed (not recorded)."""
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()


# -- driving the runs -------------------------------------------------------------------
@dataclass
class SweepReport:
    """What a sweep did.

    Attributes:
        table: The CSV table.
        rows: The rows of the sweep's runs in grid order (from the table or just run).
        ran: Runs simulated now.
        skipped: Runs found in the table and not recomputed.
    """

    table: Path
    rows: list[dict[str, Any]]
    ran: int
    skipped: int


@dataclass(frozen=True)
class Execution:
    """How runs are executed and recorded.

    Attributes:
        workers: Local worker processes (0: in this process).
        scheduler: Dask scheduler address, or None for local workers.
        executor: An executor to use instead (not shut down here), with ``slots``.
        slots: Runs kept in flight on ``executor``.
        runner: ``runner(base, point)`` -> SimulationResult or a row dict (picklable).
        criterion: Stability criterion of each row's ``stable``.
        save_runs: Directory for each run's ``result.npz`` (``<dir>/<key>/``), or None.
        progress: Show a tqdm bar (done/total, time left) on stderr.
        on_row: Called in the driver with each row once it is on disk.
    """

    workers: int = 1
    scheduler: str | None = None
    executor: Executor | None = None
    slots: int = 1
    runner: Runner = simulate_point
    criterion: StabilityCriterion = field(default_factory=StabilityCriterion)
    save_runs: Path | None = None
    progress: bool = True
    on_row: Callable[[dict[str, Any]], None] | None = None


def run_sweep(
    base: SweepBase,
    parameters: Sequence[Parameter],
    table: str | os.PathLike[str],
    execution: Execution = Execution(),
) -> SweepReport:
    """Simulate every grid point not yet in the table; rows are appended as runs finish.

    Raises:
        KeyboardInterrupt: After Ctrl-C; every finished run is in the table.
        PredictiveControlError: Some runs failed with an unexpected error (listed); the
            others are in the table.
    """
    runs = plan_runs(base, grid(parameters))
    with ResultTable(table) as tab:
        rows, ran = run_all(runs, tab, execution, label=f"sweep {base.arm} {base.method}")
    return SweepReport(Path(table), rows, ran, len(runs) - ran)


def run_all(
    runs: Sequence[Run], table: ResultTable, execution: Execution, label: str = "runs"
) -> tuple[list[dict[str, Any]], int]:
    """Rows of ``runs`` (same order), simulating those whose key is not in ``table``.

    The ``stable`` cell of each returned row is re-evaluated with ``execution.criterion``
    (rows found in the table may have been written under another criterion).
    """
    unique = {r.key: r for r in runs}
    todo = [r for r in unique.values() if r.key not in table]
    if todo:
        with contextlib.ExitStack() as stack:
            if execution.executor is not None:
                executor, slots = execution.executor, max(1, execution.slots)
            else:
                executor, slots = stack.enter_context(
                    open_executor(execution.workers, execution.scheduler)
                )
            _drive(todo, table, executor, slots, execution, label, len(unique))
    judge = execution.criterion.is_stable
    return [{**table.get(r.key), "stable": judge(table.get(r.key))} for r in runs], len(todo)


def _drive(
    todo: list[Run],
    table: ResultTable,
    executor: Executor,
    slots: int,
    ex: Execution,
    label: str,
    total: int,
) -> None:
    pending = iter(todo)
    in_flight: dict[Future, Run] = {}
    failures: list[str] = []
    keep = ex.save_runs is not None
    bar = tqdm(
        total=total, initial=total - len(todo), desc=label, unit="run",
        disable=not ex.progress, file=sys.stderr, dynamic_ncols=True,
    )  # fmt: skip

    def submit_next() -> None:
        run = next(pending, None)
        if run is not None:
            in_flight[executor.submit(execute_run, run, ex.runner, keep)] = run

    try:
        for _ in range(slots):
            submit_next()
        while in_flight:
            done, _ = wait(list(in_flight), return_when=FIRST_COMPLETED)
            for future in done:
                run = in_flight.pop(future)
                try:
                    raw, result = future.result()
                except BrokenExecutor:
                    raise
                except Exception as exc:
                    failures.append(f"{run.key}: {type(exc).__name__}: {exc}")
                    submit_next()
                    continue
                if raw.get("status") == "interrupted":
                    raise KeyboardInterrupt
                if keep and result is not None:
                    result.save(ex.save_runs / run.key)
                row = make_row(run, raw, ex.criterion)
                table.append(row)
                bar.update(1)
                if ex.on_row is not None:
                    ex.on_row(row)
                submit_next()
    except BrokenExecutor as exc:
        raise PredictiveControlError(
            f"the worker processes stopped: {exc}",
            "a script that starts local workers must guard its entry point with "
            "'if __name__ == \"__main__\":'; finished runs are kept in the table",
        ) from exc
    except BaseException:
        for future in in_flight:
            future.cancel()
        raise
    finally:
        bar.close()
    if failures:
        raise PredictiveControlError(
            f"{len(failures)} run(s) failed and were not recorded: " + "; ".join(failures),
            "fix the cause and run the same command again: finished runs are kept",
        )


def make_row(run: Run, raw: Mapping[str, Any], criterion: StabilityCriterion) -> dict[str, Any]:
    """The table row of a finished run: key, settings, verdict, metrics, finish time."""
    method, config = configure(run.base, run.point)
    settings = config.paper if method == "vpc-paper" else config.multisegment
    row: dict[str, Any] = {"key": run.key, "kind": run.kind, "arm": run.base.arm, "method": method}
    for name in SETTINGS_COLUMNS:
        row[name] = getattr(settings, name, None)
    row["duration_s"] = raw.get("duration_s", run.base.duration_s)
    row["status"] = raw.get("status")
    row["stable"] = criterion.is_stable(raw)
    row.update({k: v for k, v in raw.items() if k not in row})
    row["finished_at"] = datetime.datetime.now(datetime.timezone.utc).isoformat()
    return row


# -- stability edge ---------------------------------------------------------------------
@dataclass(frozen=True)
class Boundary:
    """A stability edge of one parameter, found to a resolution.

    Attributes:
        parameter: The parameter.
        stable_value: The stable value closest to the edge (on the grid
            ``stable + k * resolution`` started at the given stable value).
        unstable_value: The nearest unstable value beyond it (|difference| <= resolution).
        resolution: Requested resolution (units of the parameter).
        rows: Rows of every run the search used, in parameter order.
    """

    parameter: str
    stable_value: float
    unstable_value: float
    resolution: float
    rows: tuple[dict[str, Any], ...]


def find_boundary(
    parameter: str,
    stable_value: float,
    unstable_value: float,
    resolution: float,
    base: SweepBase,
    table: str | os.PathLike[str],
    execution: Execution = Execution(),
) -> Boundary:
    """Bisect between a stable and an unstable value until they are ``resolution`` apart.

    The values tried lie on the grid ``stable_value + k * resolution`` (the paper's Table 6
    reads "600 unstable, 700 first stable" on a grid of 100), so the result names the last
    stable grid value and the first unstable one. With several slots in flight, each
    round tries that many evenly spaced values (a multisection). If stability is not
    monotonic in the bracket, the edge nearest the stable value is returned. Every run is
    appended to the table (``kind = "boundary"``) and runs already there are reused.

    Raises:
        SettingsError: Not a numeric parameter, or resolution not positive.
        BracketError: ``stable_value`` is unstable or ``unstable_value`` is stable.
    """
    kind = PARAMETERS.get(parameter)
    if kind not in (int, float):
        raise SettingsError("boundary", parameter, f"a numeric parameter of {_names()}")
    if not (math.isfinite(resolution) and resolution > 0):
        raise SettingsError("resolution", resolution, "must be positive")
    s0, u0 = (int(v) if kind is int else _round(float(v)) for v in (stable_value, unstable_value))
    if s0 == u0:
        raise BracketError("unstable", unstable_value, "must differ from the stable value")
    direction = 1.0 if u0 > s0 else -1.0
    n = max(1, math.ceil(abs(u0 - s0) / resolution - RANGE_TOLERANCE))

    def value(k: int) -> Any:
        if k >= n:
            return u0
        x = s0 + direction * k * resolution
        return int(round(x)) if kind is int else _round(x)

    seen: dict[int, dict[str, Any]] = {}
    with ResultTable(table) as tab:

        def evaluate(indices: list[int]) -> None:
            runs = plan_runs(base, [{parameter: value(k)} for k in indices], kind="boundary")
            rows, _ = run_all(runs, tab, execution, label=f"edge {parameter}")
            seen.update(zip(indices, rows))

        evaluate([0, n])
        if not seen[0]["stable"]:
            raise BracketError(
                "stable", stable_value, f"that {parameter} is unstable ({_verdict(seen[0])})"
            )
        if seen[n]["stable"]:
            raise BracketError(
                "unstable",
                unstable_value,
                f"that {parameter} is stable ({_verdict(seen[n])}); give one beyond the edge",
            )
        lo, hi = 0, n
        slots = _slots(execution)
        while hi - lo > 1:
            p = min(slots, hi - lo - 1)
            inner = sorted({lo + max(1, round(j * (hi - lo) / (p + 1))) for j in range(1, p + 1)})
            evaluate([k for k in inner if lo < k < hi])
            for k in [k for k in inner if lo < k < hi]:
                if not seen[k]["stable"]:
                    hi = k
                    break
                lo = k
    rows = tuple(seen[k] for k in sorted(seen, key=value))
    return Boundary(parameter, value(lo), value(hi), resolution, rows)


def _slots(execution: Execution) -> int:
    if execution.executor is not None:
        return max(1, execution.slots)
    if execution.scheduler is not None:
        return 2
    return max(1, execution.workers)


def _verdict(row: Mapping[str, Any]) -> str:
    e = row.get("max_error_m")
    err = f", max |E_r| = {e:.3g} m" if isinstance(e, (int, float)) else ""
    return f"status {row.get('status')}{err}"


# -- figures ----------------------------------------------------------------------------
LABELS = {
    "w_r": "$w_r$ [1/m]",
    "w_tau": "$w_\\tau$ [1/(N m)]",
    "dt_apply_s": "$\\Delta t_a$ [s]",
    "horizon_s": "$\\Delta t_e$ [s]",
    "segments": "segments $K$ [-]",
}
"""Axis labels of the parameters, with units."""
MAX_OVERLAYS = 6
"""Runs overlaid in one error / torque figure (evenly spaced over the stable ones)."""


def plot_metrics(rows: Sequence[Mapping[str, Any]], parameter: str, path: Path) -> Path:
    """RMS and max of |E_r| and of tau_j against a parameter (the paper's Figs. 12, 14, 16).

    Stable runs are drawn as lines; unstable values are marked by dotted vertical lines.
    """
    from matplotlib.figure import Figure

    good = sorted((r for r in rows if r.get("stable")), key=lambda r: r[parameter])
    bad = sorted({r[parameter] for r in rows if not r.get("stable")})
    fig = Figure(figsize=(7.0, 6.0), dpi=100, layout="constrained")
    ax_e, ax_t = fig.subplots(2, 1, sharex=True)
    x = [r[parameter] for r in good]
    for col, name in (("rms_error_m", "RMS"), ("max_error_m", "max")):
        ax_e.plot(x, [1e3 * r[col] for r in good], "o-", label=f"{name} |E_r|")
    ax_e.set_ylabel("|E_r| [mm]")
    j = 1
    while good and f"max_abs_torque_{j}_Nm" in good[0]:
        ax_t.plot(x, [r[f"max_abs_torque_{j}_Nm"] for r in good], "o-", label=f"max |tau_{j}|")
        ax_t.plot(x, [r[f"rms_torque_{j}_Nm"] for r in good], "s--", label=f"RMS tau_{j}")
        j += 1
    ax_t.set_ylabel("torque [N m]")
    ax_t.set_xlabel(LABELS.get(parameter, parameter))
    for ax in (ax_e, ax_t):
        for i, v in enumerate(bad):
            ax.axvline(v, color="0.5", ls=":", label="unstable" if i == 0 else None)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle(f"Tracking error and torques against {parameter}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def plot_overlays(
    rows: Sequence[Mapping[str, Any]], parameter: str, runs_dir: Path, out_dir: Path
) -> list[Path]:
    """|E_r| and tau against time for several values overlaid (Figs. 11, 13, 15, 17).

    Draws up to :data:`MAX_OVERLAYS` stable runs whose ``result.npz`` is in ``runs_dir``.
    """
    from . import plots

    have = sorted(
        (r for r in rows if r.get("stable") and (runs_dir / r["key"] / "result.npz").exists()),
        key=lambda r: r[parameter],
    )
    if not have:
        return []
    step = max(1, math.ceil(len(have) / MAX_OVERLAYS))
    chosen = have[::step]
    results = {
        f"{parameter}={_fmt(r[parameter])}": SimulationResult.load(runs_dir / r["key"])
        for r in chosen
    }
    return [
        plots.plot_tracking_error(results, out_dir / f"error_{parameter}.png"),
        plots.plot_torques(results, out_dir / f"torque_{parameter}.png"),
    ]


def write_sweep_plots(
    rows: Sequence[Mapping[str, Any]],
    parameters: Sequence[str],
    out_dir: str | os.PathLike[str],
    runs_dir: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Metric figures for each numeric swept parameter with >= 2 values, and overlays.

    With several swept parameters, each figure holds the others at their first value.
    """
    out = Path(out_dir)
    written: list[Path] = []
    for name in parameters:
        if PARAMETERS.get(name) is str:
            continue
        others = [p for p in parameters if p != name]
        first = rows[0] if rows else {}
        sel = [r for r in rows if all(r.get(p) == first.get(p) for p in others)]
        if len({r[name] for r in sel}) < 2:
            continue
        written.append(plot_metrics(sel, name, out / f"metrics_{name}.png"))
        if runs_dir is not None:
            written += plot_overlays(sel, name, Path(runs_dir), out)
    return written
