"""The accuracy/speed front: the ratio logic everywhere, a quick run with Crocoddyl."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from predictive_control.errors import SettingsError
from predictive_control.experiments.front import (
    FrontConfig,
    front_ratios,
    our_label,
    peer_front_ratios,
    quick_config,
)
from predictive_control.experiments.peers import crocoddyl_available


def _row(label, controller, rms, t_means, actuation=None):
    return {
        "label": label,
        "controller": controller,
        "status": "ok",
        "rms_error_m": rms,
        "max_error_m": 3 * rms,
        "achieved_cost": 1000 * rms,
        "actuation": actuation,
        "t_opt_mean_s": sorted(t_means)[len(t_means) // 2],
        "runs": [{"t_opt_mean_s": t, "t_opt_max_s": 4 * t} for t in t_means],
    }


def test_ratio_is_against_the_fastest_peer_at_equal_or_better_rms():
    """Of three peer rows the fast inaccurate one is skipped; the faster of the two as
    accurate ones is chosen, and the time ratio is the median of the per-repeat ratios."""
    rows = [
        _row("ours", "vpc-multisegment", 3.0, [1.0, 2.0, 3.0]),
        _row("fast but worse", "crocoddyl-fddp", 3.1, [0.5, 0.5, 0.5]),
        _row("slow", "crocoddyl-fddp", 2.0, [10.0, 10.0, 10.0]),
        _row("equal", "crocoddyl-fddp", 3.0, [4.0, 4.0, 6.0]),
    ]
    (entry,) = front_ratios(rows)
    assert entry["peer"] == "equal"
    assert entry["ratio_rms"] == pytest.approx(1.0)
    assert entry["ratio_t_mean"] == pytest.approx(0.5)  # median of 1/4, 2/4, 3/6
    assert entry["ratio_t_mean_range"] == pytest.approx([0.25, 0.5])


def test_no_peer_as_accurate_is_said():
    """When every peer row is less accurate the entry names no peer."""
    rows = [
        _row("ours", "vpc-multisegment", 1.0, [1.0]),
        _row("worse", "crocoddyl-fddp", 2.0, [1.0]),
    ]
    assert front_ratios(rows) == [{"ours": "ours", "peer": None}]


def test_each_peer_row_gets_the_fastest_of_ours_as_accurate():
    """The floors' view: for each peer row the fastest of our rows with RMS <= the peer's
    (a faster but less accurate row of ours is skipped), and a peer row that none of ours
    reaches names none."""
    rows = [
        _row("ours fast", "vpc-multisegment", 3.5, [1.0, 1.0, 1.0]),
        _row("ours slow", "vpc-multisegment", 2.0, [3.0, 2.0, 4.0]),
        _row("peer coarse", "acados-rti", 3.6, [2.0, 2.0, 2.0]),
        _row("peer fine", "acados-rti", 2.5, [4.0, 4.0, 4.0]),
        _row("peer finest", "acados-rti", 1.0, [9.0, 9.0, 9.0]),
    ]
    coarse, fine, finest = peer_front_ratios(rows)
    assert (coarse["ours"], coarse["peer"]) == ("ours fast", "peer coarse")
    assert coarse["ratio_t_mean"] == pytest.approx(0.5)
    assert (fine["ours"], fine["peer"]) == ("ours slow", "peer fine")
    assert fine["ratio_t_mean"] == pytest.approx(0.75)  # median of 3/4, 2/4, 4/4
    assert fine["ratio_rms"] == pytest.approx(0.8)
    assert finest == {"ours": None, "peer": "peer finest"}


def test_front_grid_is_the_issue_grid():
    """The default front is ours over 13 configurations (25 ms segments over 0.4-1.2 s,
    H 0.8 s / K 24 and H 1.15-1.2 s / K 44-60 for the acados grids, some with the order-1
    reference fit and the end-average linearisation) and the peer over 2 x 2 x 2 x 2 per
    actuation model, all with our cost (weights, re-planning, terminal weight)."""
    config = FrontConfig()
    peers = config.peer_settings()
    ours = [(st.horizon_s, st.segments, st.basis.order, st.linearisation[0])
            for st in config.our_settings()]  # fmt: skip
    assert ours == [(0.4, 8, 2, "p"), (0.4, 8, 1, "p"), (0.4, 16, 2, "p"), (0.6, 24, 2, "p"),
                    (0.8, 24, 2, "p"), (0.8, 24, 1, "p"), (0.8, 32, 2, "p"), (1.2, 48, 2, "p"),
                    (1.15, 44, 1, "e"), (1.2, 46, 1, "e"), (1.2, 48, 1, "e"), (1.2, 60, 2, "p"),
                    (1.2, 60, 1, "p")]  # fmt: skip
    labels = [our_label(st) for st in config.our_settings()]
    assert labels[:2] == ["vpc-multisegment H 0.4 s, K 8", "vpc-multisegment H 0.4 s, K 8, poly1"]
    assert labels[9] == "vpc-multisegment H 1.2 s, K 46, poly1, end_average"
    assert len(set(labels)) == len(labels)
    assert len(peers) == 16 * len(config.peer_actuations)
    ours = config.multisegment
    for st in peers:
        assert (st.w_r, st.w_tau, st.replan_interval_s) == (ours.w_r, ours.w_tau, 0.005)
        assert st.terminal_weight_s == ours.terminal_weight_s


def test_bad_front_config_is_refused():
    """Zero repeats or an unknown integrator fail when the config is built."""
    with pytest.raises(SettingsError, match="repeats"):
        FrontConfig(repeats=0)
    with pytest.raises(SettingsError, match="peer_integrators"):
        FrontConfig(peer_integrators=("rk2",))
    with pytest.raises(SettingsError, match="ours"):
        FrontConfig(ours=((0.4,),))
    with pytest.raises(SettingsError, match="linearisation"):
        FrontConfig(ours=((0.4, 8, 2, "midway"),)).our_settings()
    with pytest.raises(SettingsError, match="basis order"):
        FrontConfig(ours=((0.4, 8, 13),)).our_settings()


@pytest.mark.slow
@pytest.mark.skipif(not crocoddyl_available(), reason="needs the [peer] extra")
def test_quick_front_writes_rows_that_match_direct_runs(tmp_path):
    """``benchmarks/front.py --quick`` writes JSON and PNG; its rows' errors equal those of
    the same configurations simulated directly (the runner adds nothing to a run)."""
    from predictive_control.experiments.front import _run_ours, _run_peer

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "front.py"
    spec = importlib.util.spec_from_file_location("front_script", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out, png = tmp_path / "front.json", tmp_path / "front.png"
    assert script.main(["--quick", "--quiet", "--json", str(out), "--plot", str(png)]) == 0
    doc = json.loads(out.read_text())
    assert png.stat().st_size > 10_000
    config = quick_config()
    ours, peer = doc["rows"]
    assert ours["rms_error_m"] == _run_ours(config, config.our_settings()[0], None).rms_error()
    assert peer["rms_error_m"] == _run_peer(config, config.peer_settings()[0], None).rms_error()
    assert doc["ratios"][0]["ours"] == ours["label"]
