"""The table row of a run: settings, stability verdict and flattened benchmark metrics.

A run's row is ``benchmark_row`` flattened (the paper's reference figures of Table 4 are
dropped, per-actuator lists become ``max_abs_torque_1_Nm``, ...), plus the settings, the
stability verdict and the run key.
"""

from __future__ import annotations

import datetime
from collections.abc import Mapping
from typing import Any

from .grid import PLANT_PARAMETERS
from .runs import Run, configure
from .stability import StabilityCriterion

SETTINGS_COLUMNS = ("w_r", "w_tau", "dt_apply_s", "horizon_s", "segments")
"""Controller settings written to every row (``segments`` empty for vpc-paper)."""
DROPPED_KEYS = ("paper", "paper_window", "ratio_rms", "ratio_max")
"""Keys of ``benchmark_row`` that compare with the paper's Table 4 settings: not swept rows."""
UNIT_SUFFIXES = ("Nm", "m", "s", "rad")
"""Unit suffixes kept last when a list column is flattened (``max_abs_torque_1_Nm``)."""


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


def make_row(run: Run, raw: Mapping[str, Any], criterion: StabilityCriterion) -> dict[str, Any]:
    """The table row of a finished run: key, settings, verdict, metrics, finish time."""
    method, config = configure(run.base, run.point)
    settings = config.paper if method == "vpc-paper" else config.multisegment
    row: dict[str, Any] = {
        "key": run.key, "kind": run.kind, "arm": run.base.label, "method": method,
    }  # fmt: skip
    for name in SETTINGS_COLUMNS:
        row[name] = getattr(settings, name, None)
    row.update({k: v for k, v in run.point.items() if k in PLANT_PARAMETERS})
    row["duration_s"] = raw.get("duration_s", run.base.duration_s)
    row["status"] = raw.get("status")
    row["stable"] = criterion.is_stable(raw)
    row.update({k: v for k, v in raw.items() if k not in row})
    row["finished_at"] = datetime.datetime.now(datetime.timezone.utc).isoformat()
    return row


def _indexed(key: str, i: int) -> str:
    stem, _, unit = key.rpartition("_")
    return f"{stem}_{i}_{unit}" if stem and unit in UNIT_SUFFIXES else f"{key}_{i}"
