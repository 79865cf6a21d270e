"""Parameter sweeps of the predictive controllers: grids, a resumable table, stability edges.

The paper's Sec. 3.5 sweeps one controller setting at a time on the 3DoF arm and reports
where "stability loss" sets in (Table 6, Figs. 11-17). This package does that for any grid
of settings of a benchmark arm, in the order of the data flow:

* :mod:`.grid`: :func:`parse_parameter` reads ``NAME=START:STOP:STEP`` (``STOP`` included
  when it lies on the grid, whatever the float rounding) or ``NAME=A,B,C``; several
  parameters span the full grid (:func:`grid`).
* :mod:`.runs`: every grid point of a :class:`SweepBase` is one :class:`Run` with a stable
  key (:func:`run_key`) hashing the resolved settings, not the code version: use a new
  table after changing the code.
* :mod:`.execution`: one closed-loop run (:func:`simulate_point`: ``run_case`` with the
  settings replaced) per point, through the ``concurrent.futures`` interface
  (:func:`open_executor`): a local process pool, or a Dask cluster
  (``distributed.Client(address).get_executor()``).
* :mod:`.rows` and :mod:`.stability`: a run's row is ``benchmark_row`` flattened plus the
  settings and the verdict of a :class:`StabilityCriterion` (the simulator's divergence
  bounds and max |E_r| <= 0.5 m; the reason is in :mod:`.stability`).
* :mod:`.table` and :mod:`.driver`: rows are appended to a CSV :class:`ResultTable` as runs
  finish (:func:`run_sweep`). A restarted sweep skips every key already in the table, so an
  interrupted sweep resumes without recomputing or losing a finished run.
* :mod:`.boundary`: :func:`find_boundary` bisects between a stable and an unstable value of
  one parameter.
* :mod:`.figures`: metrics against a parameter and time series overlaid
  (:func:`write_sweep_plots`).
"""

from ...errors import BracketError
from .boundary import Boundary, find_boundary
from .driver import SweepReport, run_all, run_sweep
from .execution import Execution, InlineExecutor, Runner, execute_run, open_executor, simulate_point
from .figures import LABELS, MAX_OVERLAYS, plot_metrics, plot_overlays, write_sweep_plots
from .grid import (
    MAX_GRID_POINTS,
    PARAMETERS,
    RANGE_TOLERANCE,
    SWEEP_METHODS,
    VALUE_DIGITS,
    Parameter,
    Point,
    grid,
    parse_parameter,
)
from .rows import DROPPED_KEYS, SETTINGS_COLUMNS, UNIT_SUFFIXES, flatten_row, make_row
from .runs import Run, SweepBase, configure, plan_runs, run_key
from .stability import DEFAULT_MAX_ERROR_M, StabilityCriterion
from .table import ResultTable

__all__ = [
    "DEFAULT_MAX_ERROR_M",
    "DROPPED_KEYS",
    "LABELS",
    "MAX_GRID_POINTS",
    "MAX_OVERLAYS",
    "PARAMETERS",
    "RANGE_TOLERANCE",
    "SETTINGS_COLUMNS",
    "SWEEP_METHODS",
    "UNIT_SUFFIXES",
    "VALUE_DIGITS",
    "Boundary",
    "BracketError",
    "Execution",
    "InlineExecutor",
    "Parameter",
    "Point",
    "ResultTable",
    "Run",
    "Runner",
    "StabilityCriterion",
    "SweepBase",
    "SweepReport",
    "configure",
    "execute_run",
    "find_boundary",
    "flatten_row",
    "grid",
    "make_row",
    "open_executor",
    "parse_parameter",
    "plan_runs",
    "plot_metrics",
    "plot_overlays",
    "run_all",
    "run_key",
    "run_sweep",
    "simulate_point",
    "write_sweep_plots",
]
