"""Driving a sweep: submit the runs not yet in the table, record each row as it finishes.

:func:`run_sweep` simulates every grid point; :func:`run_all` is the loop under it (also
used by the bisection): it keeps a bounded number of runs in flight on an executor,
appends each finished row to the :class:`~predictive_control.sweeps.table.ResultTable`
and reports failures once every other run is recorded.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Executor, Future, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ...errors import PredictiveControlError
from .execution import DEFAULT_EXECUTION, Execution, execute_run, open_executor
from .grid import Parameter, grid
from .rows import make_row
from .runs import Run, SweepBase, plan_runs
from .table import ResultTable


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


def run_sweep(
    base: SweepBase,
    parameters: Sequence[Parameter],
    table: str | os.PathLike[str],
    execution: Execution = DEFAULT_EXECUTION,
) -> SweepReport:
    """Simulate every grid point not yet in the table; rows are appended as runs finish.

    Raises:
        KeyboardInterrupt: After Ctrl-C; every finished run is in the table.
        PredictiveControlError: Some runs failed with an unexpected error (listed); the
            others are in the table.
    """
    runs = plan_runs(base, grid(parameters))
    with ResultTable(table) as tab:
        rows, ran = run_all(runs, tab, execution, label=f"sweep {base.label} {base.method}")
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
