"""acados SQP-RTI against our multi-segment controller, measured in one process (issue 22).

* the table (default): the 3DoF benchmark over 10 s with the paper's settings (w_r = 2000
  1/m, w_tau = 1 1/(N m), RK4 plant 1 ms, re-plan 5 ms, terminal weight 0.01 s), acados
  40 x 10 ms and 80 x 10 ms RK4 nodes against ours H 0.4 s / K 16 and H 0.8 s / K 32:
  RMS / max error, closed-loop cost J, acados' own ``time_tot`` and the wall time of the
  whole re-plan call per re-plan, our t_opt (the whole plan call);
* ``--limited``: the same at |tau_1| <= 33, |tau_2| <= 26 N m and at 30 / 24 N m, H 0.4 and
  0.8 s (acados with hard bounds, ours with its active set), with the peak torques;
* ``--scaling``: planar chains of f = 2..12 links with alternating passive joints
  (``alternating_chain``), a 2 cm half circle in 2 s from a start bent 0.3 rad at every
  motor, at rest, 2.5 s closed loop; acados 40 x 10 ms nodes (RK4, or IRK where the
  chain is too fast for RK4 nodes: ``node_integrator``) against ours H 0.4 s / K 16, and
  the 3DoF arm's figures of the same repeat as the base of each ratio. (The f = 2 chain
  has one motor for two outputs: neither controller can follow the path.)

Every repeat runs every case once, in turn (interleaved); every time figure is the median
over the repeats of a run's mean (or median), and the ratios ours / acados are medians of
the ratios within a repeat (this shared machine's speed drifts). Each acados solver is
built once before the repeats; its first compile time is recorded (point
``PREDICTIVE_CONTROL_CACHE`` at an empty directory to measure every compile).

    python benchmarks/peer_acados.py --json docs/peer_acados.json --limited --scaling \
        --plot docs/figures/scaling_acados.png
    python benchmarks/peer_acados.py --plot-from docs/peer_acados.json \
        --plot docs/figures/scaling_acados.png   # redraw the figure only
    python benchmarks/peer_acados.py --quick          # a short smoke run

Needs the ``[acados]`` extra (and a C compiler and make).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

from predictive_control import HalfCircle, MultiSegmentSettings, load_robot
from predictive_control.errors import PredictiveControlError
from predictive_control.experiments import registry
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
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.planar_chain import alternating_chain, planar_chain_urdf
from predictive_control.sim.result import write_json
from predictive_control.sim.simulator import SimulationSettings

sys.path.insert(0, str(Path(__file__).resolve().parent))
from speed import cpu_model, reference_workload_s

OURS = "vpc-multisegment"
TERMINAL_WEIGHT_S = 0.01
"""The multi-segment default terminal weight, the same for acados (one 10 ms node)."""
PAIRS = ((0.4, 16, 0.01), (0.8, 32, 0.01))
"""(H [s], our K, acados node duration [s]) of the table's rows."""
LIMITS = ((33.0, 26.0), (30.0, 24.0))
"""The torque-limited cases [N m] (unlimited peaks 36.4 / 28.4 N m)."""
ISSUE = {
    "acados 40 x 10 ms": {"rms_mm": 3.645, "solve_ms": 0.101},
    "acados 80 x 10 ms": {"rms_mm": 0.739, "solve_ms": 0.197},
    "ours H 0.4 / K 16": {"rms_mm": 3.351, "t_opt_ms": 0.203},
    "ours H 0.8 / K 32": {"rms_mm": 0.704, "t_opt_ms": 0.313},
    "limited 33/26 H 0.8": {"acados_rms_mm": 3.593, "ours_rms_mm": 3.758},
    "limited 30/24 H 0.8": {"acados_rms_mm": 18.58, "ours_rms_mm": 24.29},
}
"""The issue's figures, for comparison (another session on this machine)."""
TIME_KEYS = ("t_opt_mean_s", "t_opt_median_s", "t_opt_max_s", "t_sim_s")
ACADOS_KEYS = ("acados_time_tot_mean_s", "acados_time_tot_median_s", "acados_time_tot_max_s")


class Case:
    """One configuration: builds its controller once, runs it on a problem per repeat."""

    def __init__(self, label, kind, problem: TrackingProblem, make, duration_s, info):
        self.label, self.kind, self.problem = label, kind, problem
        self.duration_s, self.info = duration_s, info
        self.controller = make(problem)
        self.runs: list[dict] = []
        self.first: dict | None = None

    def run(self) -> dict:
        result = self.problem.simulate(
            self.controller, SimulationSettings(duration_s=self.duration_s)
        )
        row = result.summary()
        figures = {k: row[k] for k in TIME_KEYS}
        if isinstance(self.controller, AcadosMPC):
            figures.update({k: v for k, v in self.controller.figures().items() if k in ACADOS_KEYS})
        if self.first is None:
            peaks = row["max_abs_torque_Nm"]
            self.first = {
                k: row.get(k)
                for k in ("status", "rms_error_m", "max_error_m", "achieved_cost", "message")
            }
            self.first["max_abs_torque_Nm"] = peaks
        elif row["rms_error_m"] != self.first["rms_error_m"]:
            raise PredictiveControlError(f"{self.label}: the repeats disagree on the error")
        self.runs.append(figures)
        return row

    def summary(self) -> dict:
        out = {"label": self.label, "kind": self.kind, **self.info, **self.first}
        for key in self.runs[0]:
            values = [r[key] for r in self.runs if r.get(key) is not None]
            out[key] = statistics.median(values) if values else None
        if isinstance(self.controller, AcadosMPC):
            out["acados_compile_s"] = self.controller.compile_s
        out["runs"] = self.runs
        return out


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


def _ours(horizon_s, segments, limits=None):
    settings = MultiSegmentSettings(
        horizon_s=horizon_s,
        segments=segments,
        torque_limits=None if limits is None else {"A1": limits[0], "A2": limits[1]},
    )
    return lambda problem: registry.make_controller(OURS, problem, settings), settings


def table_cases(duration_s: float, limits_too: bool) -> list[Case]:
    bench = load_benchmark("3dof")
    cases = []
    for limits in (None, *(LIMITS if limits_too else ())):
        tag = "" if limits is None else f", |tau| <= {limits[0]:g}/{limits[1]:g} N m"
        for H, K, dt in PAIRS:
            make, st = _acados(H, dt, limits)
            info = {"horizon_s": H, "n_nodes": st.n_nodes, "node_dt_s": dt, "limits": limits}
            cases.append(Case(f"acados {st.n_nodes} x {dt * 1e3:g} ms{tag}", "acados", bench,
                              make, duration_s, info))  # fmt: skip
            make, _ = _ours(H, K, limits)
            info = {"horizon_s": H, "segments": K, "limits": limits}
            cases.append(Case(f"ours H {H:g} / K {K}{tag}", "ours", bench, make, duration_s,
                              info))  # fmt: skip
    return cases


CHAIN_RADIUS_M = 0.02
CHAIN_PATH_S = 2.0
CHAIN_RUN_S = 2.5


def chain_problem(n_links: int, directory: Path) -> TrackingProblem:
    """A planar chain with alternating passive joints, bent at its motors (0.3 rad each),
    springs relaxed, at rest; a 2 cm half circle in 2 s from its TCP."""
    path = directory / f"chain{n_links}.urdf"
    path.write_text(planar_chain_urdf(alternating_chain(n_links)))
    robot = load_robot(path)
    q0 = robot.neutral().copy()
    q0[robot.actuated_v] += 0.3
    tcp = PartitionedDynamics(robot).tcp_position(q0)
    centre = (tcp[0] - CHAIN_RADIUS_M, tcp[1])
    path_ = HalfCircle(center=centre, radius=CHAIN_RADIUS_M, duration_s=CHAIN_PATH_S)
    problem = TrackingProblem(robot, PartitionedDynamics(robot))
    return problem.with_trajectory(path_, q0=q0)


def scaling_cases(max_links: int, duration_s: float) -> list[Case]:
    cases = []
    directory = Path(tempfile.mkdtemp())
    bench = load_benchmark("3dof")
    problems = [("3dof", bench)] + [
        (f"chain f={n}", chain_problem(n, directory)) for n in range(2, max_links + 1)
    ]
    for name, problem in problems:
        integrator = node_integrator(problem.robot, problem.q0, 0.01)
        info = {"robot": name, "f": problem.robot.nv, "m": problem.robot.n_actuators,
                "integrator": integrator,
                "free_dynamics_rate": free_dynamics_rate(problem.robot, problem.q0)}  # fmt: skip
        make, _ = _acados(0.4, 0.01, integrator=integrator)
        label = f"{name} acados {integrator} 40 x 10 ms"
        cases.append(Case(label, "acados", problem, make, duration_s, info))
        make, _ = _ours(0.4, 16)
        cases.append(Case(f"{name} ours H 0.4 / K 16", "ours", problem, make, duration_s, info))
    return cases


def run_repeats(cases: list[Case], repeats: int) -> None:
    for repeat in range(repeats):
        for case in cases:
            row = case.run()
            last = case.runs[-1]
            acados = last.get("acados_time_tot_mean_s")
            print(
                f"[{repeat + 1}/{repeats}] {case.label}: {row['status']}, RMS "
                f"{1e3 * (row['rms_error_m'] or float('nan')):.3f} mm, t_opt mean "
                f"{1e3 * (last['t_opt_mean_s'] or float('nan')):.3f} ms"
                + (f", acados time_tot mean {1e3 * acados:.3f} ms" if acados else ""),
                file=sys.stderr,
                flush=True,
            )


def ratios(ours: Case, acados: Case) -> dict:
    """ours / acados per repeat (medians and ranges) of the mean times; empty unless both
    runs are ok."""
    if ours.first["status"] != "ok" or acados.first["status"] != "ok":
        return {}
    out = {}
    for key, theirs in (("t_opt_to_acados_time_tot", "acados_time_tot_mean_s"),
                        ("t_opt_to_acados_wall", "t_opt_mean_s")):  # fmt: skip
        per = [a["t_opt_mean_s"] / b[theirs] for a, b in zip(ours.runs, acados.runs)]
        out[key] = statistics.median(per)
        out[key + "_range"] = [min(per), max(per)]
    out["rms_ours_to_acados"] = ours.first["rms_error_m"] / acados.first["rms_error_m"]
    return out


def scaling_rows(scaling: list[Case]) -> list[dict]:
    """The scaling cases' rows, each with ours / acados and its ratio to the 3DoF arm's
    figure of the same repeat (the first pair of cases)."""
    rows = [c.summary() for c in scaling]
    base_acados, base_ours = scaling[0], scaling[1]
    for i in range(0, len(scaling), 2):
        acados, ours = scaling[i], scaling[i + 1]
        rows[i + 1]["ratios"] = ratios(ours, acados)
        for row, case, base, key in ((rows[i], acados, base_acados, "acados_time_tot_mean_s"),
                                     (rows[i + 1], ours, base_ours, "t_opt_mean_s")):  # fmt: skip
            per = [a[key] / b[key] for a, b in zip(case.runs, base.runs)
                   if a.get(key) is not None and b.get(key)]  # fmt: skip
            row["time_to_3dof"] = statistics.median(per) if per else None
    return rows


def plot_scaling(rows: list[dict], path: Path) -> None:
    """The scaling figure: per chain length f, the mean time per re-plan (ours t_opt,
    acados' whole call and its time_tot) and the RMS error of both, the 3DoF arm's
    figures as dashed lines; diverged runs left out (and said so in the legend)."""
    from matplotlib.figure import Figure

    chains = [r for r in rows if r["robot"].startswith("chain")]
    base = {r["kind"]: r for r in rows if r["robot"] == "3dof"}
    fig = Figure(figsize=(10, 4), dpi=110)
    time_ax, rms_ax = fig.subplots(1, 2)
    series = (
        ("ours", "t_opt_mean_s", "ours, whole plan call (H 0.4 s, K 16)", "o-"),
        ("acados", "t_opt_mean_s", "acados, whole re-plan call (40 x 10 ms)", "s-"),
        ("acados", "acados_time_tot_mean_s", "acados, its time_tot", "s:"),
    )
    for kind, key, label, style in series:
        mine = [r for r in chains if r["kind"] == kind and r["status"] == "ok"]
        failed = [r["f"] for r in chains if r["kind"] == kind and r["status"] != "ok"]
        note = f" (diverged: f = {', '.join(map(str, failed))})" if failed else ""
        line = time_ax.semilogy([r["f"] for r in mine], [1e3 * r[key] for r in mine], style,
                                label=label + note)  # fmt: skip
        if kind in base and base[kind].get(key):
            time_ax.axhline(1e3 * base[kind][key], color=line[0].get_color(), ls="--", lw=0.7)
        if key == "t_opt_mean_s":
            rms_ax.semilogy([r["f"] for r in mine], [1e3 * r["rms_error_m"] for r in mine],
                            style, label=label.split(",")[0] + note)  # fmt: skip
    time_ax.set_xlabel("chain DoF f [-]")
    time_ax.set_ylabel("mean time per re-plan [ms]")
    time_ax.set_title("solve time (dashed: the 3DoF arm)")
    time_ax.legend(fontsize=7)
    rms_ax.set_xlabel("chain DoF f [-]")
    rms_ax.set_ylabel("RMS tracking error [mm]")
    rms_ax.set_title("accuracy, 2 cm half circle in 2 s")
    rms_ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def format_rows(rows: list[dict]) -> str:
    lines = [f"{'case':44} {'RMS':>7} {'max':>7} {'time_tot':>9} {'wall':>7} {'t_opt':>7}"]
    for r in rows:
        if r["status"] != "ok":
            lines.append(f"{r['label']:44} {r['status']}: {r.get('message')}")
            continue
        tot = r.get("acados_time_tot_mean_s")
        wall = r["t_opt_mean_s"] if r["kind"] == "acados" else None
        ours = r["t_opt_mean_s"] if r["kind"] == "ours" else None
        cells = [f"{1e3 * x:7.3f}" if x is not None else "      -" for x in (tot, wall, ours)]
        lines.append(
            f"{r['label']:44} {1e3 * r['rms_error_m']:7.3f} {1e3 * r['max_error_m']:7.2f} "
            f"  {cells[0]} {cells[1]} {cells[2]}"
        )
    lines.append(
        "RMS / max |E_r| [mm]; time_tot: acados' own solve time, wall: acados' whole "
        "re-plan call, t_opt: our whole plan call, means per re-plan [ms], medians over "
        "the repeats"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=Path("peer_acados.json"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--limited", action="store_true", help="the torque-limited cases")
    parser.add_argument("--scaling", action="store_true", help="planar chains f = 2..12")
    parser.add_argument("--max-links", type=int, default=12)
    parser.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    parser.add_argument("--plot", type=Path, help="with --scaling: the scaling figure (PNG)")
    parser.add_argument("--plot-from", type=Path,
                        help="only draw --plot from the scaling rows of this JSON")  # fmt: skip
    args = parser.parse_args(argv)
    if args.plot_from is not None:
        import json

        plot_scaling(json.loads(args.plot_from.read_text())["scaling"], args.plot)
        print(f"wrote {args.plot}")
        return 0
    if args.quick:
        args.repeats, args.duration, args.max_links = 1, 0.3, 3
    load_kernels()
    try:
        table = table_cases(args.duration, args.limited)
        duration = 0.3 if args.quick else CHAIN_RUN_S
        scaling = scaling_cases(args.max_links, duration) if args.scaling else []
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
        ours.label: {"against": acados.label, **ratios(ours, acados)}
        for acados, ours in zip(table[::2], table[1::2])
    }
    write_json(args.json, doc)
    if scaling:
        run_repeats(scaling, args.repeats)
        doc["scaling"] = scaling_rows(scaling)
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
            plot_scaling(doc["scaling"], args.plot)
            print(f"wrote {args.plot}")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
