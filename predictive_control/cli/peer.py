"""Peer rows of ``benchmark --peer crocoddyl``: the same arms, cost, horizon and plant
(``--plant``, model error and noise included)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from typing import Any

from ..experiments.benchmark import BenchmarkConfig, benchmark_row, run_peer_case
from ..sim.result import SimulationResult
from .progress import progress_bar


def peer_rows(
    peer: str,
    config: BenchmarkConfig,
    quiet: bool = False,
    terminal_weight_s: float | None = None,
) -> Iterator[tuple[dict[str, Any], SimulationResult | None]]:
    """Run the peer on every arm of ``config``, yielding each row as it finishes (a
    skipped row when the peer is unavailable).

    The peer uses the multi-segment settings' weights, horizon, re-planning interval and
    terminal weight (the same cost), unless ``terminal_weight_s`` is given.
    """
    from ..experiments.peers import PeerUnavailableError, require_crocoddyl

    name = controller_name(peer)
    for arm in config.arms:
        try:
            require_crocoddyl()
        except PeerUnavailableError as exc:
            print(f"peer {peer} skipped: {exc}", file=sys.stderr)
            yield skipped_row(arm, name, str(exc)), None
            continue
        with progress_bar(f"{arm} {name}", 10.0, disable=quiet) as bar:
            result = run_peer_case(arm, config, bar, terminal_weight_s)
        yield benchmark_row(result), result


def controller_name(peer: str) -> str:
    """Method name of a peer's rows."""
    return {"crocoddyl": "crocoddyl-fddp"}.get(peer, peer)


def skipped_row(arm: str, method: str, reason: str) -> dict[str, Any]:
    """A row that says why a peer did not run."""
    return {
        "arm": arm,
        "method": method,
        "rms_error_m": None,
        "max_error_m": None,
        "rms_error_7s_m": None,
        "max_error_7s_m": None,
        "max_abs_torque_Nm": [],
        "t_opt_mean_s": None,
        "t_opt_max_s": None,
        "t_sim_s": 0.0,
        "status": "skipped",
        "diverged_at_s": None,
        "message": reason,
    }


def peer_ratios(rows: list[dict[str, Any]], ours: str = "vpc-multisegment") -> list[str]:
    """Lines 'ours / peer' for every arm that has both rows."""
    lines = []
    for peer_row in rows:
        if not str(peer_row["method"]).startswith("crocoddyl") or peer_row["status"] != "ok":
            continue
        mine = next((r for r in rows if r["arm"] == peer_row["arm"] and r["method"] == ours), None)
        if mine is None or mine["status"] != "ok":
            continue
        parts = []
        for key, label in (
            ("rms_error_m", "RMS"),
            ("max_error_m", "max"),
            ("achieved_cost", "J"),
            ("t_opt_mean_s", "mean t_opt"),
            ("t_opt_median_s", "median t_opt"),
            ("t_opt_max_s", "max t_opt"),
        ):
            a, b = mine.get(key), peer_row.get(key)
            if a is not None and b:
                parts.append(f"{label} {a / b:.3f}")
        lines.append(f"{peer_row['arm']}: {ours} / {peer_row['method']}: " + ", ".join(parts))
    return lines
