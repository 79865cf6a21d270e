"""Figures of a sweep: metrics against a parameter, and time series overlaid.

The paper's Figs. 12, 14 and 16 (:func:`plot_metrics`) and 11, 13, 15 and 17
(:func:`plot_overlays`); :func:`write_sweep_plots` draws both for every swept parameter.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ...sim.result import SimulationResult
from .grid import PARAMETERS, format_value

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
    from ...viz import plots

    have = sorted(
        (r for r in rows if r.get("stable") and (runs_dir / r["key"] / "result.npz").exists()),
        key=lambda r: r[parameter],
    )
    if not have:
        return []
    step = max(1, math.ceil(len(have) / MAX_OVERLAYS))
    chosen = have[::step]
    results = {
        f"{parameter}={format_value(r[parameter])}": SimulationResult.load(runs_dir / r["key"])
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
