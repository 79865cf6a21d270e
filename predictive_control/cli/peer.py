"""Peer rows of ``benchmark --peer crocoddyl|acados``: the same arms, cost, horizon and
plant (``--plant``, model error and noise included)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from typing import Any

from ..experiments.benchmark import BenchmarkConfig, benchmark_row, run_peer_case
from ..sim.result import SimulationResult
from .progress import progress_bar

PEERS = ("crocoddyl", "acados")
"""The peers of ``--peer``."""
PEER_METHODS = {"crocoddyl": "crocoddyl-fddp", "acados": "acados-rti"}
"""Method name of each peer's rows."""


def note(message: str) -> None:
    """Print a note line (e.g. acados compiling its solver)."""
    print(f"predictive-control: note: {message}", file=sys.stderr, flush=True)


def require_peer(peer: str) -> None:
    """Raise :class:`PeerUnavailableError` when the peer cannot run here."""
    if peer == "acados":
        from ..experiments.peers.acados_availability import require_acados

        require_acados()
    else:
        from ..experiments.peers import require_crocoddyl

        require_crocoddyl()


def _runner(peer: str) -> Callable[..., SimulationResult]:
    if peer == "acados":
        from ..experiments.peers.acados_tracking import run_acados_case

        return lambda arm, config, bar, tw: run_acados_case(arm, config, bar, tw, notify=note)
    return run_peer_case


def peer_rows(
    peer: str,
    config: BenchmarkConfig,
    quiet: bool = False,
    terminal_weight_s: float | None = None,
) -> Iterator[tuple[dict[str, Any], SimulationResult | None]]:
    """Run the peer on every arm of ``config``, yielding each row as it finishes (a
    skipped row when the peer is unavailable).

    The peer uses the multi-segment settings' weights, horizon, re-planning interval and
    terminal weight (the same cost), unless ``terminal_weight_s`` is given. An acados row
    also has acados' own solve times (``acados_time_tot_*_s``).
    """
    from ..experiments.peers import PeerUnavailableError

    name = controller_name(peer)
    for arm in config.arms:
        try:
            require_peer(peer)
        except PeerUnavailableError as exc:
            print(f"peer {peer} skipped: {exc}", file=sys.stderr)
            yield skipped_row(arm, name, str(exc)), None
            continue
        with progress_bar(f"{arm} {name}", 10.0, disable=quiet) as bar:
            result = _runner(peer)(arm, config, bar, terminal_weight_s)
        row = benchmark_row(result)
        row.update(result.meta.get("peer_figures", {}))
        yield row, result


def controller_name(peer: str) -> str:
    """Method name of a peer's rows."""
    return PEER_METHODS.get(peer, peer)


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
    """Lines 'ours / peer' for every arm that has both rows, and acados' own times."""
    lines = []
    for peer_row in rows:
        if peer_row["method"] not in PEER_METHODS.values() or peer_row["status"] != "ok":
            continue
        if peer_row.get("acados_time_tot_mean_s") is not None:
            lines.append(
                f"{peer_row['arm']}: {peer_row['method']}: acados time_tot mean / median / "
                f"max {1e3 * peer_row['acados_time_tot_mean_s']:.3f} / "
                f"{1e3 * peer_row['acados_time_tot_median_s']:.3f} / "
                f"{1e3 * peer_row['acados_time_tot_max_s']:.2f} ms (t_opt: the whole re-plan "
                "call)"
            )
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
