"""Executing runs: one point in a worker, and the ``concurrent.futures`` executors.

Every grid point is one closed-loop run (:func:`simulate_point`: ``run_case`` with the
settings replaced), executed by :func:`execute_run` with one BLAS thread and the compiled
kernels loaded (in every worker, whatever started it). Runs go through
the ``concurrent.futures`` interface (:func:`open_executor`): a local process pool, a Dask
cluster (``distributed.Client(address).get_executor()``), or this process
(:class:`InlineExecutor`).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits

from ...errors import PredictiveControlError, SettingsError
from ...sim.result import SimulationResult
from ..benchmark import benchmark_row, run_case, run_scenario
from ..warmup import load_kernels
from .grid import Point
from .rows import flatten_row
from .runs import Run, SweepBase, configure
from .stability import StabilityCriterion

Runner = Callable[["SweepBase", Point], "SimulationResult | dict[str, Any]"]


def simulate_point(base: SweepBase, point: Point) -> SimulationResult:
    """The default runner: one closed-loop run of the benchmark arm (or of the base's
    scenario) with the point's settings.

    The simulated time is ``base.duration_s`` if set, else ``base.simulation.duration_s``
    (the scenario's own duration for a scenario).
    """
    method, config = configure(base, point)
    if base.scenario is not None:
        return run_scenario(base.scenario, method, config, duration_s=base.duration_s)
    return run_case(base.arm, method, config, duration_s=base.duration_s)


def execute_run(
    run: Run, runner: Runner = simulate_point, keep_result: bool = False
) -> tuple[dict[str, Any], SimulationResult | None]:
    """Worker side: run one point with one BLAS thread; its flat row and (maybe) result.

    The worker's first run loads the compiled kernels before it starts, so that no solve
    time (``t_opt_max``) includes the loading; a Dask worker or a pool worker is warmed
    the same way, by the task itself.

    A :class:`~predictive_control.errors.PredictiveControlError` of the set-up (e.g. a
    singular section problem) is a finding about the settings: it becomes a row with
    ``status = "error"``. Any other exception propagates and the run is not recorded.
    """
    load_kernels()  # once per process; later calls return at once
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


DEFAULT_EXECUTION = Execution()
"""The default of ``run_sweep`` and ``find_boundary``: one local worker, progress bar."""


class InlineExecutor(Executor):
    """Runs each submitted call at once in this process (``workers=0``; debugging, tests)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:
            future.set_exception(exc)
        return future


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
