"""Figures of closed-loop runs: tracking error, actuator torques and TCP path.

The paper's Figs. 5-10 for any set of runs: ``results`` maps a legend label (the method)
to its :class:`~predictive_control.result.SimulationResult`, and each figure overlays all
of them. Figures are drawn on ``matplotlib.figure.Figure`` with the Agg canvas, never
through ``pyplot``: no display is needed and the caller's matplotlib backend is untouched.
Diverged or interrupted runs are drawn up to their last finite sample and marked in the
legend; runs without samples are listed as "no data".
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..errors import PredictiveControlError, SettingsError
from ..sim.result import SimulationResult

FIGSIZE_IN = (7.0, 4.0)
"""Size of the error and path figures [in]; with ``DPI`` it fixes the PNG size [px]."""
TORQUE_HEIGHT_PER_ACTUATOR_IN = 2.0
"""Height of one torque subplot [in]."""
DPI = 100
"""Resolution of the written PNGs [px/in]."""
ERROR_UNITS = {"mm": 1e3, "m": 1.0}
"""Units of |E_r| and their factor from [m]."""
AXIS_NAMES = "xyz"

Results = Mapping[str, SimulationResult] | SimulationResult


def task_axes(result: SimulationResult) -> tuple[int, ...]:
    """World axes (0 = x, 1 = y, 2 = z) that the task outputs ``result.output`` prescribe.

    Taken from ``result.meta["axes"]`` when the run stored it; otherwise found by matching
    each output column against the TCP position columns (``output = tcp[:, axes]``).
    """
    stored = result.meta.get("axes", result.meta.get("task_axes"))
    if stored is not None:
        return tuple(int(a) for a in stored)
    n_out = result.output.shape[1] if result.output.ndim == 2 else 0
    rows = np.all(np.isfinite(result.tcp), axis=1) & np.all(np.isfinite(result.output), axis=1)
    axes: list[int] = []
    for c in range(n_out):
        match = [
            k
            for k in range(3)
            if k not in axes and np.allclose(result.tcp[rows, k], result.output[rows, c])
        ]
        axes.append(match[0] if match else min(set(range(3)) - set(axes)))
    return tuple(axes)


def plot_tracking_error(results: Results, path: str | os.PathLike[str], unit: str = "mm") -> Path:
    """|E_r| = |r_d - r(q)| versus time, all runs overlaid (the paper's Figs. 7-8).

    Runs that diverged or were interrupted end with a cross.

    Args:
        results: Legend label -> run (or a single run).
        path: PNG file to write.
        unit: Unit of the error axis, "mm" or "m".

    Returns:
        The written file.
    """
    if unit not in ERROR_UNITS:
        raise SettingsError("unit", unit, f"use one of {sorted(ERROR_UNITS)}")
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    ax = fig.add_subplot()
    for label, res in _as_mapping(results).items():
        if res.t.size == 0:
            ax.plot([], [], label=f"{label} (no data)")
            continue
        (line,) = ax.plot(res.t, ERROR_UNITS[unit] * res.error, label=_legend(label, res))
        if res.status != "ok":  # mark where the run stopped
            ax.plot(res.t[-1:], ERROR_UNITS[unit] * res.error[-1:], "x", color=line.get_color())
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"$|E_\\mathrm{{r}}|$ [{unit}]")
    ax.set_title("Trajectory tracking error")
    ax.set_ylim(bottom=0.0)
    _finish(ax)
    return _save(fig, path)


def plot_torques(
    results: Results,
    path: str | os.PathLike[str],
    actuator_names: Sequence[str] | None = None,
) -> Path:
    """Actuator torques tau_j versus time, one subplot per actuator (Figs. 9-10).

    Args:
        results: Legend label -> run (or a single run).
        path: PNG file to write.
        actuator_names: Subplot names, one per column of ``tau``; default tau_1 ... tau_m.

    Returns:
        The written file.
    """
    runs = _as_mapping(results)
    m = max((res.tau.shape[1] for res in runs.values() if res.tau.ndim == 2), default=0)
    rows = max(m, 1)
    height = max(FIGSIZE_IN[1], TORQUE_HEIGHT_PER_ACTUATOR_IN * rows)
    fig = Figure(figsize=(FIGSIZE_IN[0], height), dpi=DPI, layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    names = list(actuator_names or [f"\\tau_{{{j + 1}}}" for j in range(m)])
    for j, ax in enumerate(axes):
        for label, res in runs.items():
            if res.t.size == 0 or res.tau.ndim != 2 or j >= res.tau.shape[1]:
                ax.plot([], [], label=f"{label} (no data)")
                continue
            ax.plot(res.t, res.tau[:, j], label=_legend(label, res))
        _limit_to_finished_runs(ax, runs, j)
        name = names[j] if j < len(names) else "\\tau"
        ax.set_ylabel(f"${name}$ [N m]" if "\\" in name else f"{name} [N m]")
        _finish(ax, legend=j == 0)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Actuator torques")
    return _save(fig, path)


def _limit_to_finished_runs(ax, runs: Mapping[str, SimulationResult], j: int) -> None:
    """Scale the torque axis to the runs that finished, so that a diverged run's blow-up
    (shown up to the frame) does not flatten the others; no change if none finished."""
    ok = [r.tau[:, j] for r in runs.values() if r.status == "ok" and r.tau.ndim == 2 and r.t.size]
    if not ok or len(ok) == len(runs):
        return
    lo, hi = min(float(np.min(x)) for x in ok), max(float(np.max(x)) for x in ok)
    pad = 0.08 * max(hi - lo, 1e-9)
    ax.set_ylim(lo - pad, hi + pad)


def plot_tcp_path(results: Results, path: str | os.PathLike[str]) -> Path:
    """Realised TCP paths and the desired path in the task's coordinates (Figs. 5-6).

    Planar tasks are drawn in their plane with equal axes; spatial tasks on 3D axes with
    equal scales. The desired path (dashed black) is that of the first run with data.

    Args:
        results: Legend label -> run (or a single run).
        path: PNG file to write.

    Returns:
        The written file.
    """
    runs = _as_mapping(results)
    with_data = [res for res in runs.values() if res.t.size > 0]
    axes_ids = task_axes(with_data[0]) if with_data else (0, 1)
    spatial = len(axes_ids) == 3
    fig = Figure(figsize=FIGSIZE_IN, dpi=DPI, layout="constrained")
    ax = fig.add_subplot(projection="3d" if spatial else None)
    if with_data:
        desired = with_data[0].desired
        (line,) = ax.plot(*desired.T, "k--", label="desired")
        ax.plot(*desired[:1].T, "+", color=line.get_color(), markersize=9)  # seen if static
    for label, res in runs.items():
        if res.t.size == 0:
            ax.plot(*([[]] * len(axes_ids)), label=f"{label} (no data)")
            continue
        ax.plot(*res.tcp[:, list(axes_ids)].T, label=_legend(label, res))
        ax.plot(*res.tcp[:1, list(axes_ids)].T, "o", color="0.3", markersize=4)
    for setter, axis in zip(
        (ax.set_xlabel, ax.set_ylabel, getattr(ax, "set_zlabel", None)), axes_ids
    ):
        setter(f"{AXIS_NAMES[axis]} [m]")
    if spatial:  # equal scales: a cube around the data
        limits = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()])
        centre, half = limits.mean(axis=1), max(np.ptp(limits, axis=1).max() / 2, 1e-3)
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
            setter(c - half, c + half)
        ax.set_box_aspect((1.0, 1.0, 1.0))
    else:
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("TCP path (start: dot; desired start: +)")
    _finish(ax, grid=not spatial)
    return _save(fig, path)


def write_standard_plots(results: Results, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``error.png``, ``torque.png`` and ``path.png`` into ``out_dir``.

    Args:
        results: Legend label -> run (or a single run).
        out_dir: Directory, created if missing.

    Returns:
        The three written files.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_tracking_error(results, out / "error.png"),
        plot_torques(results, out / "torque.png"),
        plot_tcp_path(results, out / "path.png"),
    ]


def _as_mapping(results: Results) -> Mapping[str, SimulationResult]:
    if isinstance(results, SimulationResult):
        return {str(results.meta.get("method", "run")): results}
    if not results:
        raise PredictiveControlError(
            "no results to plot", hint="pass a mapping label -> SimulationResult"
        )
    return results


def _legend(label: str, res: SimulationResult) -> str:
    if res.status == "ok":
        return label
    at = res.diverged_at_s if res.diverged_at_s is not None else float(res.t[-1])
    return f"{label} ({res.status} at {at:.2f} s)"


def _finish(ax, legend: bool = True, grid: bool = True) -> None:
    if grid:
        ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(loc="best", fontsize="small")


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI)
    return out
