"""acados SQP-RTI against our multi-segment controller, measured in one process (issue 22).

* the table (default): the 3DoF benchmark over 10 s with the paper's settings (w_r = 2000
  1/m, w_tau = 1 1/(N m), RK4 plant 1 ms, re-plan 5 ms, terminal weight 0.01 s), acados
  40 x 10 ms and 80 x 10 ms RK4 nodes against ours H 0.4 s / K 16 and H 0.8 s / K 32:
  RMS / max error, closed-loop cost J, acados' own ``time_tot`` and the wall time of the
  whole re-plan call per re-plan, our t_opt (the whole plan call);
* ``--limited``: the same at |tau_1| <= 33, |tau_2| <= 26 N m and at 30 / 24 N m, H 0.4 and
  0.8 s (acados with hard bounds, ours with its active set), with the peak torques;
* ``--scaling``: the scaling study of ``scaling_study.py`` (planar chains of f = 2..12
  links with alternating passive joints, a 2 cm half circle in 2 s, 2.5 s closed loop):
  acados 40 x 10 ms nodes (RK4, or IRK where the chain is too fast for RK4 nodes:
  ``node_integrator``) against ours H 0.4 s / K 16, and the 3DoF arm's figures of the
  same repeat as the base of each ratio. (The f = 2 chain
  has one motor for two outputs: neither controller can follow the path.)

Every repeat runs every case once, in turn (interleaved); every time figure is the median
over the repeats of a run's mean (or median), and the ratios ours / acados are medians of
the ratios within a repeat (this shared machine's speed drifts). Each acados solver is
built once before the repeats; its first compile time is recorded (point
``PREDICTIVE_CONTROL_CACHE`` at an empty directory to measure every compile).

    python benchmarks/peer_acados.py --json docs/peer_acados.json --limited --scaling
    python benchmarks/peer_acados.py --plot-from docs/peer_acados.json \
        --plot scaling_acados.png   # redraw acados' figure only (both peers: scaling_study.py)
    python benchmarks/peer_acados.py --quick          # a short smoke run

Needs the ``[acados]`` extra (and a C compiler and make).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.peers import (
    AcadosMPC,
    AcadosMPCSettings,
    PeerUnavailableError,
)
from predictive_control.experiments.peers.acados_availability import installed_version
from predictive_control.experiments.peers.acados_tracking import (
    free_dynamics_rate,
    node_integrator,
)
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.experiments.warmup import load_kernels
from predictive_control.sim.result import write_json

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scaling_study import (
    CHAIN_RUN_S,
    Case,
    add_study_arguments,
    ours_maker,
    plot_scaling,
    ratios,
    run_repeats,
    scaling_cases,
    scaling_rows,
)
from speed import cpu_model, reference_workload_s

TERMINAL_WEIGHT_S = 0.01
"""The multi-segment default terminal weight, the same for acados (one 10 ms node)."""
PAIRS = ((0.4, 16, 0.01), (0.8, 32, 0.01))
"""(H [s], our K, acados node duration [s]) of the table's rows."""
LIMITS = ((33.0, 26.0), (30.0, 24.0))
"""The torque-limited cases [N m] (unlimited peaks 36.4 / 28.4 N m)."""
LIMITED_OURS = {0.4: ((16, "penalty"), (24, "penalty"), (16, "hard")),
                0.8: ((32, "penalty"), (48, "penalty"), (32, "hard"), (48, "hard"))}  # fmt: skip
"""Per horizon [s], our (K, torque_bounds) beside acados in the torque-limited rows."""
ISSUE = {
    "acados 40 x 10 ms": {"rms_mm": 3.645, "solve_ms": 0.101},
    "acados 80 x 10 ms": {"rms_mm": 0.739, "solve_ms": 0.197},
    "ours H 0.4 / K 16": {"rms_mm": 3.351, "t_opt_ms": 0.203},
    "ours H 0.8 / K 32": {"rms_mm": 0.704, "t_opt_ms": 0.313},
    "limited 33/26 H 0.8": {"acados_rms_mm": 3.593, "ours_rms_mm": 3.758},
    "limited 30/24 H 0.8": {"acados_rms_mm": 18.58, "ours_rms_mm": 24.29},
}
"""The issue's figures, for comparison (another session on this machine)."""
ACADOS_KEYS = ("acados_time_tot_mean_s", "acados_time_tot_median_s", "acados_time_tot_max_s")


class AcadosCase(Case):
    """A case of the acados peer: acados' own solve times per run, its compile time."""

    def own_figures(self) -> dict:
        return {k: v for k, v in self.controller.figures().items() if k in ACADOS_KEYS}

    def own_summary(self) -> dict:
        return {"acados_compile_s": self.controller.compile_s}


def _acados(horizon_s, node_dt_s, limits=None, integrator="erk"):
    settings = AcadosMPCSettings(
        horizon_s=horizon_s,
        node_dt_s=node_dt_s,
        integrator=integrator,
        terminal_weight_s=TERMINAL_WEIGHT_S,
        torque_limits=None if limits is None else {"A1": limits[0], "A2": limits[1]},
    )

    def make(problem):
        note = lambda m: print(f"note: {m}", file=sys.stderr, flush=True)  # noqa: E731
        return AcadosMPC(problem.robot, problem.trajectory, settings, notify=note)

    return make, settings


def table_cases(duration_s: float, limits_too: bool) -> list[Case]:
    bench = load_benchmark("3dof")
    cases = []
    for limits in (None, *(LIMITS if limits_too else ())):
        tag = "" if limits is None else f", |tau| <= {limits[0]:g}/{limits[1]:g} N m"
        for H, K, dt in PAIRS:
            make, st = _acados(H, dt, limits)
            info = {"horizon_s": H, "n_nodes": st.n_nodes, "node_dt_s": dt, "limits": limits}
            label = f"acados {st.n_nodes} x {dt * 1e3:g} ms{tag}"
            cases.append(AcadosCase(label, "acados", bench, make, duration_s, info))
            for K_ours, bounds in ((K, "penalty"),) if limits is None else LIMITED_OURS[H]:
                make, _ = ours_maker(H, K_ours, limits, torque_bounds=bounds)
                info = {"horizon_s": H, "segments": K_ours, "limits": limits}
                name = f"ours H {H:g} / K {K_ours}{tag}"
                if limits is not None:
                    info["torque_bounds"] = bounds
                    name += f", {bounds}"
                cases.append(Case(name, "ours", bench, make, duration_s, info))
    return cases


def against_acados(table: list[Case]) -> list[tuple[Case, Case]]:
    """(acados, ours) pairs of the table: each of ours against the acados case before it."""
    pairs, peer = [], None
    for case in table:
        if isinstance(case, AcadosCase):
            peer = case
        else:
            pairs.append((peer, case))
    return pairs


ACADOS_RATIOS = {"t_opt_to_acados_time_tot": "acados_time_tot_mean_s",
                 "t_opt_to_acados_wall": "t_opt_mean_s"}  # fmt: skip
"""ours / acados: our t_opt against acados' time_tot and against its whole re-plan call."""


def acados_chain_case(name: str, problem: TrackingProblem, duration_s: float) -> Case:
    """acados 40 x 10 ms on one problem of the scaling study: RK4 nodes, or IRK where
    the arm is too fast for them (``node_integrator``)."""
    integrator = node_integrator(problem.robot, problem.q0, 0.01)
    info = {"robot": name, "f": problem.robot.nv, "m": problem.robot.n_actuators,
            "integrator": integrator,
            "free_dynamics_rate": free_dynamics_rate(problem.robot, problem.q0)}  # fmt: skip
    make, _ = _acados(0.4, 0.01, integrator=integrator)
    label = f"{name} acados {integrator} 40 x 10 ms"
    return AcadosCase(label, "acados", problem, make, duration_s, info)


def format_rows(rows: list[dict]) -> str:
    lines = [f"{'case':56} {'RMS':>7} {'max':>7} {'time_tot':>9} {'wall':>7} {'t_opt':>7}"]
    for r in rows:
        if r["status"] != "ok":
            lines.append(f"{r['label']:56} {r['status']}: {r.get('message')}")
            continue
        tot = r.get("acados_time_tot_mean_s")
        wall = r["t_opt_mean_s"] if r["kind"] == "acados" else None
        ours = r["t_opt_mean_s"] if r["kind"] == "ours" else None
        cells = [f"{1e3 * x:7.3f}" if x is not None else "      -" for x in (tot, wall, ours)]
        peaks = ""
        if r.get("limits") is not None:
            peaks = "  peak |tau| " + "/".join(f"{x:.2f}" for x in r["max_abs_torque_Nm"][:2])
        lines.append(
            f"{r['label']:56} {1e3 * r['rms_error_m']:7.3f} {1e3 * r['max_error_m']:7.2f} "
            f"  {cells[0]} {cells[1]} {cells[2]}{peaks}"
        )
    lines.append(
        "RMS / max |E_r| [mm]; time_tot: acados' own solve time, wall: acados' whole "
        "re-plan call, t_opt: our whole plan call, means per re-plan [ms], medians over "
        "the repeats"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(parser, "peer_acados.json")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--limited", action="store_true", help="the torque-limited cases")
    parser.add_argument("--scaling", action="store_true", help="planar chains f = 2..12")
    parser.add_argument("--plot-from", type=Path,
                        help="only draw --plot from the scaling rows of this JSON")  # fmt: skip
    args = parser.parse_args(argv)
    if args.plot_from is not None:
        import json

        plot_scaling([json.loads(args.plot_from.read_text())["scaling"]], args.plot)
        print(f"wrote {args.plot}")
        return 0
    if args.quick:
        args.repeats, args.duration, args.max_links = 1, 0.3, 3
    load_kernels()
    try:
        table = table_cases(args.duration, args.limited)
        duration = 0.3 if args.quick else CHAIN_RUN_S
        scaling = scaling_cases(args.max_links, duration, acados_chain_case) if args.scaling else []
    except PeerUnavailableError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    doc = {
        "machine": {
            **machine_description(),
            "cpu": cpu_model(),
            "comma-deps-acados": installed_version(),
        },
        "settings": {
            "duration_s": args.duration,
            "repeats": args.repeats,
            "w_r": 2000.0,
            "w_tau": 1.0,
            "plant": "RK4 1 ms",
            "replan_interval_s": 0.005,
            "terminal_weight_s": TERMINAL_WEIGHT_S,
            "acados": "SQP_RTI 1 iteration, PARTIAL_CONDENSING_HPIPM, ERK 4 stages, "
            "NONLINEAR_LS, the plan's control of the node the time falls in (= its first, "
            "held: re-plans 5 ms apart, nodes >= 5 ms)",
        },
        "issue_figures": ISSUE,
        "reference_workload_before_s": reference_workload_s(),
    }
    run_repeats(table, args.repeats)
    doc["table"] = [c.summary() for c in table]
    doc["table_ratios"] = {
        ours.label: {"against": acados.label, **ratios(ours, acados, "acados", ACADOS_RATIOS)}
        for acados, ours in against_acados(table)
    }
    write_json(args.json, doc)
    if scaling:
        run_repeats(scaling, args.repeats)
        doc["scaling"] = scaling_rows(scaling, "acados", ACADOS_RATIOS, "acados_time_tot_mean_s")
    doc["reference_workload_after_s"] = reference_workload_s()
    write_json(args.json, doc)
    print(format_rows(doc["table"]))
    for label, entry in doc["table_ratios"].items():
        print(
            f"{label} / {entry['against']}: RMS {entry['rms_ours_to_acados']:.3f}, t_opt / "
            f"acados time_tot {entry['t_opt_to_acados_time_tot']:.3f}, t_opt / acados wall "
            f"{entry['t_opt_to_acados_wall']:.3f}"
        )
    if scaling:
        print(format_rows(doc["scaling"]))
        if args.plot is not None:
            plot_scaling([doc["scaling"]], args.plot)
            print(f"wrote {args.plot}")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
