"""The front as text, JSON and PNG (``benchmark --peer crocoddyl --front``, ``front.py``)."""

from __future__ import annotations

import os
import sys
from typing import Any

from ..sim.result import write_json
from .benchmark import machine_description
from .front import FrontConfig, callback_share, front_ratios, peer_front_ratios, run_front


def format_front(rows: list[dict[str, Any]]) -> str:
    """One line per configuration: RMS / max [mm], J, t_opt mean / max [ms], status (and
    acados' own mean time_tot after an acados row)."""
    header = f"{'configuration':52} {'RMS':>7} {'max':>7} {'J':>7} {'t mean':>8} {'t max':>8}"
    lines = [header, "-" * len(header)]
    for r in rows:
        if r["status"] != "ok":
            lines.append(f"{r['label']:52} {r['status']}")
            continue
        lines.append(
            f"{r['label']:52} {r['rms_error_m'] * 1e3:7.3f} {r['max_error_m'] * 1e3:7.2f} "
            f"{r['achieved_cost']:7.0f} {r['t_opt_mean_s'] * 1e3:8.3f} "
            f"{r['t_opt_max_s'] * 1e3:8.2f}"
            + (
                f"  (acados time_tot mean {r['acados_time_tot_mean_s'] * 1e3:.3f}, median "
                f"{r['acados_time_tot_median_s'] * 1e3:.3f})"
                if r.get("acados_time_tot_mean_s") is not None
                else ""
            )
        )
    lines.append(
        "RMS / max |E_r| over the run [mm]; J closed-loop cost; t mean / max: solve time per "
        "re-plan [ms], medians over the repeats"
    )
    return "\n".join(lines)


def format_ratios(ratios: list[dict[str, Any]]) -> str:
    """Ours / the fastest peer configuration at equal or better RMS (or, from
    :func:`~.front.peer_front_ratios`, the fastest of ours as accurate as a peer's)."""
    lines = []
    for e in ratios:
        if e["peer"] is None:
            lines.append(f"{e['ours']}: no peer configuration is as accurate")
            continue
        if e["ours"] is None:
            lines.append(f"{e['peer']}: none of our configurations is as accurate")
            continue
        lo, hi = e["ratio_t_mean_range"]
        lines.append(
            f"{e['ours']} / {e['peer']}: RMS {e['ratio_rms']:.3f}, max {e['ratio_max']:.3f}, "
            f"J {e['ratio_J']:.3f}, mean t_opt {e['ratio_t_mean']:.3f} "
            f"(repeats {lo:.3f}-{hi:.3f}), max t_opt {e['ratio_t_max']:.3f}"
        )
    return "\n".join(lines)


def format_shares(shares: list[dict[str, Any]]) -> str:
    """The actuation callback's share of a peer node."""
    return "\n".join(
        f"{s['integrator']} {s['n_nodes']} x {s['node_dt_s'] * 1e3:g} ms: "
        f"{s['t_node_python_s'] * 1e6:.1f} us per node and iteration with the Python "
        f"actuation, {s['t_node_native_s'] * 1e6:.1f} us compiled: callback share "
        f"{100 * s['callback_share']:.0f} % ({s['calc_calls_per_node']:g} calc + "
        f"{s['calcdiff_calls_per_node']:g} calcDiff calls per node)"
        for s in shares
    )


def run_and_write(
    config: FrontConfig,
    json_path: str | os.PathLike[str] | None,
    plot_path: str | os.PathLike[str] | None,
    quiet: bool = False,
    callback: bool = True,
    notify=None,
) -> dict[str, Any]:
    """Run the front (and the Crocoddyl callback share), print the tables, write JSON and
    PNG.

    The JSON is rewritten after every run, so an interrupted front keeps its finished
    repeats' rows. ``notify`` gets note lines (acados compiling a solver).
    """
    doc: dict[str, Any] = {
        "machine": machine_description(),
        "config": _config_dict(config),
        "rows": [],
        "complete": False,
    }

    def write() -> None:
        if json_path is None:
            return
        write_json(json_path, doc)

    partial: dict[str, dict[str, Any]] = {}

    def on_run(label: str, repeat: int, row: dict[str, Any]) -> None:
        partial[label] = row
        doc["rows"] = list(partial.values())  # rows so far, times of the repeats so far
        write()
        if not quiet:
            last = row["runs"][-1]
            mean = last["t_opt_mean_s"]
            print(
                f"[{repeat + 1}/{config.repeats}] {label}: {row['status']}, RMS "
                f"{(row['rms_error_m'] or float('nan')) * 1e3:.3f} mm, t_opt mean "
                f"{(mean or float('nan')) * 1e3:.3f} ms",
                file=sys.stderr,
                flush=True,
            )

    if callback and "crocoddyl" in config.peers:  # first: seconds; needs no finished front
        doc["callback_share"] = callback_share(config.arm)
        write()
        print(format_shares(doc["callback_share"]), flush=True)
    rows = run_front(config, on_run=on_run, notify=notify)
    doc["rows"] = rows
    doc["complete"] = True
    doc["ratios"] = front_ratios(rows)
    doc["peer_ratios"] = peer_front_ratios(rows)
    crocoddyl = "crocoddyl" in config.peers
    doc["ratios_python_actuation"] = (
        front_ratios(rows, actuation="python")
        if crocoddyl and "python" in config.peer_actuations
        else None
    )
    if len(config.peers) > 1:
        doc["ratios_by_peer"] = {
            name: front_ratios(rows, peer=name) for name in ("crocoddyl-fddp", "acados-rti")
        }
    write()
    print(format_front(rows))
    print("ours / fastest peer configuration with equal or better RMS:")
    print(format_ratios(doc["ratios"]))
    print("for each peer configuration, the fastest of ours with equal or better RMS:")
    print(format_ratios(doc["peer_ratios"]))
    for name, ratios in doc.get("ratios_by_peer", {}).items():
        print(f"the same against {name} only:")
        print(format_ratios(ratios))
    if doc["ratios_python_actuation"]:
        print("the same against the peer with its Python actuation only:")
        print(format_ratios(doc["ratios_python_actuation"]))
    if plot_path is not None:
        from ..viz.front_plot import plot_front

        both = crocoddyl and len(config.peer_actuations) > 1
        title = f"{config.arm}, same cost and plant, {config.repeats} repeat(s) in one process"
        if crocoddyl:
            title += f"; Crocoddyl actuation: {' and '.join(config.peer_actuations)}" + (
                " (open markers: python)" if both else ""
            )
        print(f"front plot: {plot_front(rows, plot_path, title)}")
    if json_path is not None:
        print(f"rows written to {json_path}")
    return doc


def _config_dict(config: FrontConfig) -> dict[str, Any]:
    out = {}
    for key, value in config.__dict__.items():
        out[key] = value.__dict__ if hasattr(value, "__dict__") else value
    return out
