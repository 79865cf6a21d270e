"""Closed-loop regressions: the paper's Tables 4 and Sec. 3.4, our method, the baselines."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from predictive_control import HalfCircle, MultiSegmentSettings, RunOptions, Start, track
from predictive_control.experiments.benchmark import BenchmarkConfig, benchmark_row, run_case
from predictive_control.model.planar_chain import PlanarChainSpec, planar_chain_urdf
from predictive_control.sim.simulator import SimulationSettings

PAPER_TOL = 0.03
"""Relative agreement with the paper's Table 4 / Sec. 3.4 figures: they are rounded to
three digits, and choices the paper leaves open move the errors by ~1e-4 m (spec)."""
CTC_TOL = 0.05
"""The issue's floor for the modified CTC: within 5 % of the paper's figures."""
REGRESSION_TOL = 0.01
"""Our own figures may drift by 1 % (platform rounding) before this test calls it a change."""


@pytest.fixture(scope="module")
def rows():
    """Every benchmark case the tests below look at, simulated once."""
    out = {}
    config = BenchmarkConfig()
    for arm, method in [
        ("3dof", "vpc-paper"),
        ("4dof", "vpc-paper"),
        ("3dof", "vpc-multisegment"),
        ("3dof", "ctc-modified"),
        ("3dof", "ctc-original"),
    ]:
        out[(arm, method)] = benchmark_row(run_case(arm, method, config))
    return out


@pytest.mark.slow
def test_paper_3dof_table4(rows):
    """3DoF, paper's method: RMS and max |E_r| over [0, 7] s match Table 4 (19.1 / 49.3 mm)."""
    r = rows[("3dof", "vpc-paper")]
    assert r["status"] == "ok"
    assert r["rms_error_7s_m"] == pytest.approx(0.0191, rel=PAPER_TOL)
    assert r["max_error_7s_m"] == pytest.approx(0.0493, rel=PAPER_TOL)


@pytest.mark.slow
def test_paper_4dof_section_3_4(rows):
    """4DoF, paper's method: RMS and max |E_r| over [0, 7] s match Sec. 3.4 (3.1 / 7.5 mm)."""
    r = rows[("4dof", "vpc-paper")]
    assert r["status"] == "ok"
    assert r["rms_error_7s_m"] == pytest.approx(0.0031, rel=PAPER_TOL)
    assert r["max_error_7s_m"] == pytest.approx(0.0075, rel=PAPER_TOL)


@pytest.mark.slow
def test_modified_ctc_table4(rows):
    """Modified servo-constraint CTC: RMS / max over [0, 10] s within 5 % of Table 4."""
    r = rows[("3dof", "ctc-modified")]
    assert r["status"] == "ok"
    assert r["rms_error_m"] == pytest.approx(0.0916, rel=CTC_TOL)
    assert r["max_error_m"] == pytest.approx(0.2841, rel=CTC_TOL)


@pytest.mark.slow
def test_original_ctc_diverges_and_is_reported(rows):
    """The original CTC (tip output) is detected as diverged within 1 s, with finite rows."""
    r = rows[("3dof", "ctc-original")]
    assert r["status"] == "diverged"
    assert 0.05 < r["diverged_at_s"] < 1.0
    assert all(np.isfinite(x) for x in r["max_abs_torque_Nm"])


@pytest.mark.slow
def test_multisegment_beats_paper_method(rows):
    """Multi-segment (K = 16, 0.4 s) is about 4x more accurate than the paper's method and
    beats the Crocoddyl MPC figures of the design (3.84 / 13.1 mm, J = 4069)."""
    ours, paper = rows[("3dof", "vpc-multisegment")], rows[("3dof", "vpc-paper")]
    assert ours["status"] == "ok"
    assert ours["rms_error_m"] < 0.3 * paper["rms_error_m"]
    assert ours["rms_error_m"] == pytest.approx(3.338e-3, rel=REGRESSION_TOL)
    assert ours["rms_error_m"] < 3.84e-3
    assert ours["max_error_m"] < 13.1e-3
    assert ours["achieved_cost"] < 4069


@pytest.mark.slow
def test_multisegment_4dof_floor():
    """4DoF, multi-segment K = 16, 0.4 s: RMS |E_r| over [0, 10] s below 0.10 mm."""
    r = benchmark_row(run_case("4dof", "vpc-multisegment", BenchmarkConfig()))
    assert r["status"] == "ok"
    assert r["rms_error_m"] < 1.0e-4


def test_unstable_paper_setting_diverges_quickly():
    """The paper's method with a too-short horizon (0.2 s < 0.32 s, Table 6) is detected as
    diverged, with a time, instead of crashing or returning NaN."""
    config = BenchmarkConfig()
    config = replace(
        config,
        paper=replace(config.paper, horizon_s=0.2),
        simulation=SimulationSettings(duration_s=10.0),
    )
    r = benchmark_row(run_case("3dof", "vpc-paper", config))
    assert r["status"] == "diverged"
    assert r["diverged_at_s"] is not None and r["diverged_at_s"] < 10.0


def test_fully_actuated_arm_tracks(tmp_path):
    """With no passive joint (m = f) the multi-segment controller tracks a circle closely."""
    spec = PlanarChainSpec(
        name="full",
        masses=(2.0, 1.5),
        inertias=(0.05, 0.03),
        lengths=(0.6, 0.5),
        tip_mass=1.0,
        passive={},
    )
    path = tmp_path / "full.urdf"
    path.write_text(planar_chain_urdf(spec))
    result = track(
        path,
        HalfCircle(center=(0.6, 0.3), radius=0.2, duration_s=1.0),
        settings=MultiSegmentSettings(segments=8),
        run=RunOptions(duration_s=1.5),
    )
    assert result.status == "ok"
    assert result.rms_error() < 2e-3


def test_relinearisation_keeps_an_aggressive_move_bounded():
    """A fast 0.5 m move in 1 s, where the previous plan's linearisation points go stale,
    stays bounded because the controller linearises again along an inconsistent plan."""
    import math

    from predictive_control import StraightLine

    q0 = [-0.85286, 2.01783, 0.0]  # elbow up, TCP at (1.0, 0.5), spring relaxed
    path = StraightLine(start=(1.0, 0.5), end=(1.5, 0.5), duration_s=1.0)
    result = track("planar_3dof", path, start=Start(q0=q0),
                   run=RunOptions(duration_s=2.0, max_error_m=0.1))  # fmt: skip
    assert result.status == "ok"  # (not 'poor': max error below 0.1 m)
    assert result.max_error() < 0.1
    assert all(math.isfinite(x) and x < 500 for x in result.max_abs_torque())


def test_torque_rate_penalty_removes_the_section_start_jumps():
    """The torque-rate penalty (w_d = 0.003 s/Nm) makes the applied torque continuous
    across section starts: the jumps shrink several-fold at a small cost in accuracy."""
    config = BenchmarkConfig()
    plain = run_case("3dof", "vpc-multisegment", config, duration_s=2.0)
    rated = run_case(
        "3dof",
        "vpc-multisegment",
        replace(config, multisegment=replace(config.multisegment, w_torque_rate=0.003)),
        duration_s=2.0,
    )
    assert plain.status == rated.status == "ok"
    assert np.mean(rated.torque_jumps()) < 0.3 * np.mean(plain.torque_jumps())
    assert rated.rms_error() < 1.1 * plain.rms_error()


COMPILED_PAPER_TCP_TOL_M = 1e-6
"""The paper's method solved by the compiled kernels follows the closed form's closed loop
to within this TCP distance [m] (issue 16; measured: 6e-13 m on the 3DoF arm, 9e-11 m on
the 4DoF arm over 10 s)."""


def _paper_runs(arm: str, duration_s: float):
    from predictive_control.control.paper import PredictiveSettings

    out = {}
    for solver in ("closed-form", "compiled"):
        config = BenchmarkConfig(
            paper=PredictiveSettings(section_solver=solver),
            simulation=SimulationSettings(duration_s=duration_s),
        )
        out[solver] = run_case(arm, "vpc-paper", config)
    return out["closed-form"], out["compiled"]


@pytest.mark.parametrize("arm", ["3dof", "4dof"])
def test_compiled_paper_method_follows_the_closed_form_shortly(arm):
    """Half a second of the paper's controller: the compiled solve's TCP path is the
    closed form's."""
    closed, compiled = _paper_runs(arm, 0.5)
    assert compiled.status == closed.status == "ok"
    gap = np.max(np.linalg.norm(closed.tcp - compiled.tcp, axis=1))
    assert gap < COMPILED_PAPER_TCP_TOL_M, gap


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["3dof", "4dof"])
def test_compiled_paper_method_follows_the_closed_form(arm):
    """The whole 10 s benchmark run: the compiled solve's TCP path is the closed form's
    (issue 16's floor)."""
    closed, compiled = _paper_runs(arm, 10.0)
    assert compiled.status == closed.status == "ok"
    gap = np.max(np.linalg.norm(closed.tcp - compiled.tcp, axis=1))
    assert gap < COMPILED_PAPER_TCP_TOL_M, gap
