"""The accuracy/speed front plot: RMS error against mean solve time, both logarithmic."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

MARKERS = {
    ("vpc-multisegment", None, None): ("o", "tab:blue", "vpc-multisegment (H, K)"),
    ("crocoddyl-fddp", "euler", "native"): ("s", "tab:orange", "Crocoddyl FDDP, Euler"),
    ("crocoddyl-fddp", "rk4", "native"): ("^", "tab:green", "Crocoddyl FDDP, RK4"),
    ("crocoddyl-fddp", "euler", "python"): ("s", "none", "Euler, Python actuation"),
    ("crocoddyl-fddp", "rk4", "python"): ("^", "none", "RK4, Python actuation"),
    ("acados-rti", "erk", None): ("D", "tab:red", "acados SQP-RTI, RK4"),
    ("acados-rti", "irk", None): ("D", "none", "acados SQP-RTI, IRK"),
}
"""(controller, integrator, actuation) -> (marker, face colour, legend label)."""
EDGE = {
    "euler": "tab:orange",
    "rk4": "tab:green",
    "erk": "tab:red",
    "irk": "tab:red",
    None: "tab:blue",
}


def plot_front(
    rows: Sequence[dict[str, Any]], path: str | os.PathLike[str], title: str = ""
) -> Path:
    """Write the front (one marker set per controller) as a PNG; returns the path.

    Args:
        rows: Rows of :func:`~predictive_control.experiments.front.run_front`.
        path: Output file.
        title: Figure title.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    seen = set()
    for row in rows:
        if row["status"] != "ok" or not row.get("t_opt_mean_s"):
            continue
        key = (row["controller"], row.get("integrator"), row.get("actuation"))
        marker, face, label = MARKERS.get(key, ("x", "k", row["controller"]))
        ax.loglog(
            row["t_opt_mean_s"] * 1e3,
            row["rms_error_m"] * 1e3,
            marker=marker,
            markerfacecolor=face,
            markeredgecolor=EDGE.get(row.get("integrator"), "k"),
            color=EDGE.get(row.get("integrator"), "k"),
            linestyle="none",
            markersize=8,
            label=None if key in seen else label,
        )
        seen.add(key)
        ax.annotate(
            _short(row),
            (row["t_opt_mean_s"] * 1e3, row["rms_error_m"] * 1e3),
            textcoords="offset points",
            xytext=(4, -9) if _is_variant(row) else (4, 3),  # (variants below: no overlap)
            fontsize=6,
        )
    ax.set_xlabel("mean solve time per re-plan t_opt [ms]")
    ax.set_ylabel("RMS tracking error over [0, 10] s [mm]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def _is_variant(row: dict[str, Any]) -> bool:
    """A configuration of ours with a basis other than the default (e.g. poly1)."""
    return row["controller"] == "vpc-multisegment" and row.get("basis", "poly2") != "poly2"


def _short(row: dict[str, Any]) -> str:
    if row["controller"] == "vpc-multisegment":
        basis = f" {row['basis']}" if _is_variant(row) else ""
        return f"{row['horizon_s']:g}/{row['segments']}{basis}"
    return f"{row['horizon_s']:g} s {row['node_dt_s'] * 1e3:g} ms {row['iterations']}it"
