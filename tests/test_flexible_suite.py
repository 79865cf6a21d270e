"""`benchmark --suite flexible`: the bundled flexible-link arm on a 10 cm half circle, with
its file's damping and with light damping, through ``track``'s fast-mode check."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from predictive_control.cli import main
from predictive_control.errors import ModelWarning, SettingsNote
from predictive_control.experiments import registry, suites
from predictive_control.experiments.tracking import segments_for_fast_modes

START_TOL_M = 1e-12
"""The path starts at the TCP of the start configuration (forward kinematics, rounding)."""


def test_cases_start_on_the_path_with_their_damping():
    """Both cases start at rest with the TCP on the half circle's start (radius 10 cm, 2 s);
    the light case has c = 0.02 N m s/rad on all six springs, the other the file's 0.5."""
    cases = suites.flexible_suite()
    assert list(cases) == ["flexible c=0.5", "flexible c=0.02"]
    for name, scenario in cases.items():
        problem = scenario.build()
        np.testing.assert_allclose(
            problem.tcp_position(problem.q0)[:2],
            scenario.trajectory.position(np.zeros(1))[0],
            rtol=0,
            atol=START_TOL_M,
        )
        assert scenario.trajectory.radius == suites.FLEXIBLE_RADIUS_M == 0.1
        assert scenario.trajectory.duration_s == 2.0 and scenario.duration_s == 2.5
        damping = {j.damping for j in problem.robot.passive_joints}
        assert len(problem.robot.passive_joints) == 6
        assert damping == ({0.5} if name.endswith("0.5") else {suites.FLEXIBLE_LIGHT_DAMPING})


def test_file_damping_takes_the_dichotomy_solver():
    """The file's damping (a 15,700 1/s plan mode at the start, 315 compiled segments) is
    more than track raises the segments to: the suite's multi-segment case goes through
    track's fast-mode check, which switches it to the dichotomy section solver with one
    note (no refusal)."""
    case = suites.flexible_cases()[0]
    assert case.fast_mode_check and case.method == "vpc-multisegment"
    problem = case.problem()
    controller = registry.make_controller(case.method, problem, case.settings)
    with pytest.warns(SettingsNote, match="dichotomy section solver"):
        controller = segments_for_fast_modes(controller, problem, case.method, 1e-3, True)
    assert controller.settings.segment_solver == "dichotomy"


SUITE_TEST_S = 0.3
"""The command-line suite test runs each case's first 0.3 s (the whole suite takes ~1 min:
`benchmark --suite flexible` writes docs/suite_flexible.json)."""


@pytest.mark.slow
def test_suite_rows_from_the_command_line(tmp_path, monkeypatch):
    """The suite exits 0 with a row per case and method (and the real-time rows, ok within
    the RMS floor): the light case ok within the RMS
    floor, with the plant's 6 RK4 sub-steps and the raised segments in its row, the
    file's damping with 35; the notes are lines, not warnings (each case's first 0.3 s)."""
    from dataclasses import replace

    from predictive_control.experiments.options import RunOptions

    whole = suites.flexible_suite
    monkeypatch.setattr(suites, "flexible_suite", lambda: {
        name: replace(s, run=RunOptions(duration_s=SUITE_TEST_S)) for name, s in whole().items()
    })  # fmt: skip
    out = tmp_path / "flexible.json"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = main(["benchmark", "--suite", "flexible", "--quiet", "--json", str(out)])
    assert code == 0
    rows = {(r["case"], r["method"]): r for r in json.loads(out.read_text())["rows"]}
    assert len(rows) == 6
    st = suites.FLEXIBLE_REAL_TIME_SETTINGS
    for case in suites.flexible_suite():  # the real-time rows: ok within the RMS floor
        real_time = rows[f"{case} H={st.horizon_s:g} K={st.segments}", "vpc-multisegment"]
        assert real_time["status"] == "ok", real_time["message"]
        assert real_time["rms_error_m"] <= suites.FLEXIBLE_RMS_FLOOR_M
        assert real_time["segments"] == st.segments and real_time["horizon_s"] == st.horizon_s
    stiff = rows["flexible c=0.5", "vpc-multisegment"]
    light = rows["flexible c=0.02", "vpc-multisegment"]
    assert stiff["plant_integration"]["substeps"] == 35
    assert light["status"] == "ok"
    assert light["rms_error_m"] <= suites.FLEXIBLE_RMS_FLOOR_M
    assert light["plant_integration"]["substeps"] == 6
    assert light["segments"] > 16  # raised from the default for its fast mode
    assert not [w for w in caught if issubclass(w.category, (ModelWarning, SettingsNote))]


def _acados_unavailable() -> str | None:
    from predictive_control.experiments.peers import PeerUnavailableError
    from predictive_control.experiments.peers.acados_availability import require_acados

    try:
        require_acados()
    except PeerUnavailableError as exc:
        return str(exc)
    return None


ACADOS_UNAVAILABLE = _acados_unavailable()


def test_acados_peer_cases_have_our_cost_and_irk_nodes():
    """The acados peer's flexible rows are the suite's two cases with our multi-segment
    defaults' cost (w_r, w_tau, terminal weight, re-plan interval) on the chosen node grid,
    IRK nodes on both (the free dynamics' rate times the node far beyond RK4's 2), and no
    torque bounds (the bundled arm's motors are unlimited)."""
    from predictive_control import MultiSegmentSettings
    from predictive_control.cli.suite import peer_cases
    from predictive_control.experiments.peers.acados_tracking import (
        FLEXIBLE_NODES,
        RK4_NODE_RATE_MAX,
        free_dynamics_rate,
    )

    ours = MultiSegmentSettings()
    cases = peer_cases("flexible", "acados")
    assert [name for name, _, _ in cases] == list(suites.flexible_suite())
    for _, build, settings in cases:
        problem = build()
        assert (settings.horizon_s, settings.node_dt_s) == FLEXIBLE_NODES
        assert (settings.w_r, settings.w_tau, settings.terminal_weight_s,
                settings.replan_interval_s) == (ours.w_r, ours.w_tau, ours.terminal_weight_s,
                                                ours.dt_apply_s)  # fmt: skip
        rate = free_dynamics_rate(problem.robot, problem.q0)
        assert settings.node_dt_s * rate > RK4_NODE_RATE_MAX and settings.integrator == "irk"
        assert not settings.torque_limits


def _recorded_pick(doc: dict, keys: tuple[str, str], ok, time_key: str) -> tuple:
    """The rule of the grid benchmarks, applied to a recorded grid (four points, both
    cases each): of the points whose rows are all ``ok``, the one whose slower case has
    the smallest ``time_key``."""
    points: dict[tuple, list[dict]] = {}
    for row in doc["rows"]:
        points.setdefault(tuple(row[k] for k in keys), []).append(row)
    assert len(points) == 4 and all(len(rows) == 2 for rows in points.values())
    admissible = {
        point: max(r[time_key] for r in rows)
        for point, rows in points.items()
        if all(ok(r) for r in rows)
    }
    return min(admissible, key=admissible.get)


def test_acados_nodes_are_the_measured_pick():
    """The peer's flexible node grid is the one ``benchmarks/acados_flexible_settings.py``
    picked and recorded (``docs/acados_flexible_settings.json``), and the recorded rows
    give it by the rule: of the grid points ok within the RMS floor on both cases, the
    smallest mean re-plan call on the slower case (a change to either must be made to both
    and the grid re-run)."""
    from pathlib import Path

    from predictive_control.experiments.peers.acados_tracking import FLEXIBLE_NODES

    path = Path(__file__).parents[1] / "docs" / "acados_flexible_settings.json"
    doc = json.loads(path.read_text())
    assert tuple(doc["pick"]) == FLEXIBLE_NODES
    ok = lambda r: r["status"] == "ok" and r["rms_error_m"] <= suites.FLEXIBLE_RMS_FLOOR_M  # noqa: E731
    assert _recorded_pick(doc, ("horizon_s", "node_dt_s"), ok, "call_mean_s") == FLEXIBLE_NODES


def test_real_time_settings_are_the_measured_pick():
    """The flexible suite's real-time settings are the ones ``benchmarks/flexible_settings.py``
    picked and recorded (``docs/flexible_settings.json``), and the recorded rows give them
    by the rule: of the grid points ok within the RMS and max-time floors on both cases,
    the smallest mean t_opt on the slower case."""
    from pathlib import Path

    path = Path(__file__).parents[1] / "docs" / "flexible_settings.json"
    doc = json.loads(path.read_text())
    st = suites.FLEXIBLE_REAL_TIME_SETTINGS
    assert tuple(doc["pick"]) == (st.horizon_s, st.segments)
    assert st.segment_solver == "dichotomy"

    def ok(r):
        return (r["status"] == "ok" and r["rms_error_m"] <= suites.FLEXIBLE_RMS_FLOOR_M
                and r["t_opt_max_s"] < suites.FLEXIBLE_T_OPT_MAX_FLOOR_S)  # fmt: skip

    assert _recorded_pick(doc, ("horizon_s", "segments"), ok, "t_opt_mean_s") == tuple(doc["pick"])


@pytest.mark.slow
@pytest.mark.skipif(ACADOS_UNAVAILABLE is not None, reason=str(ACADOS_UNAVAILABLE))
def test_acados_joins_the_suite_on_the_same_plant(tmp_path, monkeypatch):
    """``--suite flexible --peer acados``: beside our six rows an acados row per case,
    each ok with its RMS within the suite's floor, on the same sub-stepped plant as our
    rows (35 and 6 RK4 sub-steps), with acados' own time_tot (at most the wall time of
    its whole re-plan call) and no failed QP (each case's first 0.3 s)."""
    from dataclasses import replace

    from predictive_control.experiments.options import RunOptions

    whole = suites.flexible_suite
    monkeypatch.setattr(suites, "flexible_suite", lambda: {
        name: replace(s, run=RunOptions(duration_s=SUITE_TEST_S)) for name, s in whole().items()
    })  # fmt: skip
    out = tmp_path / "flexible.json"
    argv = ["benchmark", "--suite", "flexible", "--peer", "acados", "--quiet", "--json", str(out)]
    assert main(argv) == 0
    rows = {(r["case"], r["method"]): r for r in json.loads(out.read_text())["rows"]}
    assert len(rows) == 8
    for case in suites.flexible_suite():
        peer, ours = rows[case, "acados-rti"], rows[case, "vpc-multisegment"]
        assert peer["status"] == "ok", peer.get("message")
        assert peer["rms_error_m"] <= suites.FLEXIBLE_RMS_FLOOR_M
        for key in ("integrator", "substeps"):
            assert peer["plant_integration"][key] == ours["plant_integration"][key]
        assert 0 < peer["acados_time_tot_mean_s"] <= peer["t_opt_mean_s"]
        assert peer["acados_qp_failures"] == 0
