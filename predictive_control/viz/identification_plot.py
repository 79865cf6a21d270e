"""The fit plot of an identification: measured against predicted, one panel per equation.

For a passive joint the panel shows the spring-damper torque the recorded motion needed
(``M q'' + h`` on the joint's row, with the identified inertias) against the identified law
``-k (q - q_rest) - c q'``; for a motor-driven joint the applied torque against the torque
the identified model needs for the motion. The nominal model's prediction is drawn thin,
so the panel shows what the identification changed; under each panel, the residual.
Drawn on ``matplotlib.figure.Figure`` with the Agg canvas (no display, the caller's backend
untouched), like :mod:`~predictive_control.viz.plots`.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..identification.fit_series import FitSeries
from .plots import _save

PANEL_HEIGHT_IN = 2.2
"""Height of one equation's panel [in]."""
MAX_POINTS = 4000
"""Samples drawn per series (every few samples of a long record)."""


def plot_identification_fit(
    series: FitSeries, path: str | os.PathLike[str], title: str = ""
) -> Path:
    """Write the fit plot of ``series`` (one panel per equation) as a PNG.

    Args:
        series: Measured, predicted and nominal series (``IdentificationResult.series``).
        path: The PNG to write.
        title: The figure's title.

    Returns:
        The path written.
    """
    R = len(series.names)
    fig = Figure(figsize=(8.0, PANEL_HEIGHT_IN * R + 0.6))
    step = max(1, series.t.size // MAX_POINTS)
    t = series.t[::step]
    axes = fig.subplots(R, 1, sharex=True, squeeze=False)[:, 0]
    for r, ax in enumerate(axes):
        measured = series.measured[::step, r]
        predicted = series.predicted[::step, r]
        nominal = series.nominal[::step, r]
        if series.passive[r]:
            what = "spring-damper torque"
            labels = ("from the motion", "identified law", "nominal law")
        else:
            what = "motor torque"
            labels = ("applied", "identified model", "nominal model")
        ax.plot(t, measured, color="0.2", lw=1.6, label=labels[0])
        ax.plot(t, predicted, color="tab:orange", lw=1.0, ls="--", label=labels[1])
        ax.plot(t, nominal, color="tab:blue", lw=0.6, alpha=0.7, label=labels[2])
        rms = float(np.sqrt(np.mean((series.measured[:, r] - series.predicted[:, r]) ** 2)))
        ax.set_ylabel(f"{series.names[r]}\n{what} [N m]", fontsize=8)
        ax.set_title(f"residual RMS {rms:.3g} N m", fontsize=8, loc="right")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
