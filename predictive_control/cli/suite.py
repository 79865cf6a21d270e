"""``benchmark --suite arms|limited|flexible``: real arms under gravity, the torque-limited
3DoF arm, the flexible-link arm, with the Crocoddyl and acados peers beside ours
(``--peer crocoddyl``, ``--peer acados``; on the flexible arm only acados, whose rows run
on the suite's plant with IRK nodes: ``acados_tracking.FLEXIBLE_NODES``)."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import warnings
from typing import Any

import numpy as np

from ..errors import ModelWarning, SettingsNote
from ..experiments import suites
from ..experiments.benchmark import machine_description
from ..experiments.warmup import load_kernels
from ..sim.result import write_json
from .progress import progress_bar

PEER_NAMES = ("crocoddyl-fddp", "acados-rti")
"""Method names of the peers' rows."""


def peer_cases(suite: str, peer: str = "crocoddyl") -> list[tuple[str, Any, Any]]:
    """(case, problem factory, peer settings) of a peer's rows of a suite."""
    if peer == "acados":
        from ..experiments.peers.acados_tracking import suite_cases

        return suite_cases(suite)
    from ..experiments.peers.crocoddyl_settings import CrocoddylMPCSettings
    from ..experiments.peers.crocoddyl_tracking import ARM_SETTINGS

    if suite == "arms":
        return [(name, s.build, ARM_SETTINGS) for name, s in suites.arm_suite().items()]
    limits = tuple(suites.LIMITS_3DOF.values())
    out = []
    for H, _ in suites.LIMITED_HORIZONS:  # Box-FDDP, Euler 10 ms nodes, 1 iteration
        settings = CrocoddylMPCSettings(horizon_s=H, integrator="euler", torque_limits=limits,
                                        terminal_weight_s=0.01)  # fmt: skip
        out.append((f"3dof 33/26 H={H:g}", lambda: suites.load_benchmark("3dof"), settings))
    return out


@contextlib.contextmanager
def model_warnings_as_notes():
    """Print each ModelWarning (of loading a robot) and SettingsNote (e.g. segments raised
    for a fast mode) once, as one line."""
    notes = (ModelWarning, SettingsNote)
    with warnings.catch_warnings(record=True) as caught:
        for category in notes:
            warnings.simplefilter("always", category)
        yield
    for message in dict.fromkeys(str(w.message) for w in caught
                                 if issubclass(w.category, notes)):  # fmt: skip
        print(f"predictive-control: note: {message}", file=sys.stderr)


SUITE_CASES = {
    "arms": suites.arm_cases,
    "limited": suites.limited_cases,
    "flexible": suites.flexible_cases,
}
"""The cases of each suite."""


def row_of(case: str, method: str, result, limits) -> dict[str, Any]:
    """A suite row: the summary plus the suite's checks."""
    row = {"case": case, **result.summary(), "method": method}
    row.update(suites.suite_checks(result, limits))
    return row


def run_suite(args: argparse.Namespace) -> int:
    """Run the suite; exit 0, 130 when interrupted (finished rows kept)."""
    suite = args.suite
    with model_warnings_as_notes():
        cases = SUITE_CASES[suite]()
    rows: list[dict[str, Any]] = []
    interrupted = False

    def save_rows() -> None:
        if args.json is not None:
            write_json(args.json, {"machine": machine_description(), "suite": suite, "rows": rows})

    load_kernels()
    try:
        for case in cases:
            with (
                progress_bar(
                    f"{case.case} {case.method}", case.duration_s, disable=args.quiet
                ) as bar,
                model_warnings_as_notes(),
            ):
                result, limits = suites.run_suite_case(case, progress=bar)
            row = row_of(case.case, case.method, result, limits)
            integration = result.meta.get("plant_integration")
            if integration is not None and not integration["plain"]:
                row["plant_integration"] = integration
            settings = result.meta.get("settings") or {}
            row.update({k: settings[k] for k in ("horizon_s", "segments") if k in settings})
            rows.append(row)
            save_rows()
            if result.status == "interrupted":
                interrupted = True
                break
        for peer in dict.fromkeys(args.peer or []) if not interrupted else ():
            if suite == "flexible" and peer != "acados":
                print(f"peer skipped: the flexible suite has no {peer} settings yet",
                      file=sys.stderr)  # fmt: skip
                continue
            rows.extend(peer_rows(suite, args.quiet, peer))
            save_rows()
    except KeyboardInterrupt:
        interrupted = True
        save_rows()
    print(format_suite(rows, suite))
    if interrupted:
        print("interrupted: the finished rows are kept", file=sys.stderr)
        return 130
    return 0


def peer_rows(suite: str, quiet: bool, peer: str = "crocoddyl") -> list[dict[str, Any]]:
    """A peer on the suite's cases (a skipped row when it is unavailable). An acados row
    also has acados' own solve times (``acados_time_tot_*_s``)."""
    from ..experiments.peers import PeerUnavailableError
    from .peer import controller_name, note

    name = controller_name(peer)
    out = []
    for case, build, settings in peer_cases(suite, peer):
        with model_warnings_as_notes():
            problem = build()
        try:
            controller = _peer_controller(peer, problem, settings, note)
        except PeerUnavailableError as exc:
            print(f"peer skipped: {exc}", file=sys.stderr)
            return [{"case": "-", "method": name, "status": "skipped", "message": str(exc)}]
        with progress_bar(f"{case} {name}", problem.default_duration_s(),
                          disable=quiet) as bar:  # fmt: skip
            result = problem.simulate(controller, progress=bar, meta={"case": case})
        limits = _peer_limits(controller, settings, problem)
        row = row_of(case, name, result, limits)
        integration = result.meta.get("plant_integration")
        if integration is not None and not integration["plain"]:
            row["plant_integration"] = integration
        if peer == "acados":
            row.update(controller.figures())
            row.update(horizon_s=settings.horizon_s, acados_nodes=settings.describe())
        out.append(row)
    return out


def _peer_controller(peer: str, problem, settings, notify):
    if peer == "acados":
        from ..experiments.peers import AcadosMPC

        return AcadosMPC(problem.robot, problem.trajectory, settings, notify=notify)
    from ..experiments.peers import CrocoddylMPC

    return CrocoddylMPC(problem.robot, problem.trajectory, settings)


def _peer_limits(controller, settings, problem) -> np.ndarray:
    """The torque limits a peer's row is checked against [N m]."""
    if getattr(settings, "torque_limits", None) is not None and not isinstance(
        settings.torque_limits, dict
    ):
        return np.array(settings.torque_limits, dtype=float)  # Crocoddyl: one per motor
    if controller.limits is not None:
        return controller.limits.upper
    from ..control.torque_limits import TorqueLimits  # the arm's file limits, for the check

    return TorqueLimits.of(problem.robot).upper


def format_suite(rows: list[dict[str, Any]], suite: str) -> str:
    """The suite's rows as a table, with each case's ratio of our RMS to the peer's."""

    def mm(x):
        return "    -  " if x is None or not math.isfinite(x) else f"{1000 * x:7.3f}"

    header = (
        f"{'case':22} {'method':17} {'status':9} {'RMS [mm]':>9} {'max [mm]':>9} "
        f"{'|q.|max':>8} {'max|tau|/limit':>20} {'t_opt mean/max [ms]':>20}"
    )
    lines = [f"suite {suite}", header, "-" * len(header)]
    peer_rms = {
        (r["case"], r["method"]): r.get("rms_error_m") for r in rows if r["method"] in PEER_NAMES
    }
    for r in rows:
        if r.get("status") == "skipped":
            lines.append(f"{r['case']:22} {r['method']:17} {r['status']}: {r.get('message', '')}")
            continue
        ok = r["status"] in ("ok", "poor")
        over = r.get("torque_over_limit")
        over_text = "/".join(f"{x:.2f}" for x in over) if over else "-"
        t_opt = (
            f"{1000 * r['t_opt_mean_s']:.2f}/{1000 * r['t_opt_max_s']:.1f}"
            if r.get("t_opt_mean_s") is not None
            else "-"
        )
        status = r["status"] if r["status"] != "diverged" else f"div@{r['diverged_at_s']:.2f}"
        speed = float("nan") if r.get("max_joint_speed") is None else r["max_joint_speed"]
        line = (
            f"{r['case']:22} {r['method']:17} {status:9} "
            f"{mm(r['rms_error_m'] if ok else None):>9} {mm(r['max_error_m'] if ok else None):>9} "
            f"{speed:8.2f} {over_text:>20} {t_opt:>20}"
        )
        for peer_name in PEER_NAMES:
            peer = peer_rms.get((r["case"], peer_name))
            if r["method"] not in PEER_NAMES and peer and ok and r.get("rms_error_m") is not None:
                line += f"  RMS ours/{peer_name.split('-')[0]} {r['rms_error_m'] / peer:.2f}"
        if r.get("acados_time_tot_mean_s") is not None:
            line += f"  (acados time_tot mean {1000 * r['acados_time_tot_mean_s']:.2f} ms)"
        lines.append(line)
    for r in rows:
        if "plant_integration" in r:
            said = r["plant_integration"]
            segments = f"; {r['segments']} segments" if "segments" in r else ""
            lines.append(
                f"{r['case']} {r['method']}: plant {said['integrator']}, {said['substeps']} "
                f"sub-steps of {1e6 * said['substep_s']:.3g} us (fastest mode "
                f"{said['fastest_mode_per_s']:.0f} 1/s){segments}"
            )
    if suite == "flexible":
        met = [f"{r['case']} {r['method']}" for r in rows if suites.flexible_floors_ok(r)]
        lines.append(
            f"floors (issue 22): status ok, RMS <= {1000 * suites.FLEXIBLE_RMS_FLOOR_M:g} mm, "
            f"mean t_opt < {1000 * suites.FLEXIBLE_T_OPT_MEAN_FLOOR_S:g} ms, max t_opt < "
            f"{1000 * suites.FLEXIBLE_T_OPT_MAX_FLOOR_S:g} ms; met by: "
            f"{', '.join(met) or 'none'}."
        )
        nodes = {
            r["acados_nodes"] for r in rows if r["method"] == "acados-rti" and "acados_nodes" in r
        }
        if nodes:
            lines.append(
                f"the acados peer: SQP-RTI, {', '.join(sorted(nodes))}, our cost "
                "and terminal weight, no torque bounds (the arm's motors are unlimited), "
                "on the same plant; its t_opt is the whole re-plan call, the max includes "
                "its cold first plan (50 iterations)."
            )
    elif suite == "arms":
        lines.append(
            f"floors: status ok, RMS <= {1000 * suites.ARM_RMS_FLOOR_M:g} mm, max <= "
            f"{1000 * suites.ARM_MAX_FLOOR_M:g} mm, <= 2x the peer's RMS, joints <= "
            f"{suites.ARM_SPEED_FLOOR:g} rad/s, torques within the file's limits."
        )
    else:
        lines.append(
            "limits |tau_1| <= 33, |tau_2| <= 26 N m (acados also 30 / 24); the Crocoddyl "
            "peer is Box-FDDP (Euler, 10 ms nodes, 1 iteration, re-plan 5 ms), the acados "
            "peer SQP-RTI with hard bounds (RK4, 10 ms nodes); max|tau|/limit <= 1 by "
            "construction."
        )
    return "\n".join(lines)
