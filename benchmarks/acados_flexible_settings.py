"""Which node grid the acados peer runs on the flexible suite: a grid over the horizon H in
{0.2, 0.4} s and the node duration in {5, 10} ms on both flexible-arm cases (c = 0.5 and
0.02 N m s/rad), and the rule that picks ``acados_tracking.FLEXIBLE_NODES``.

Every run is the suite's: the case's problem and plant (1 ms steps, RK4 sub-steps for the
arm's fast mode), our multi-segment defaults' cost (w_r = 2000 1/m, w_tau = 1 1/(N m),
terminal weight 0.01 s, re-plan 5 ms), SQP-RTI with RK4 or IRK nodes as
``node_integrator`` decides (IRK on every row: the arm's free dynamics reach 2,500 and
15,700 1/s). Each repeat runs every (case, grid point) once, in turn; the times are the
medians over the repeats of a run's mean (acados' own ``time_tot`` and the wall time of
the whole re-plan call), the maxima over the repeats of a run's max past its cold first
plan (50 iterations).

The rule: the grid point whose run is ok with RMS <= the suite's floor (0.5 mm) on both
cases and whose slower case has the smallest median mean re-plan call.

    python benchmarks/acados_flexible_settings.py --json docs/acados_flexible_settings.json

Needs the ``[acados]`` extra (and a C compiler and make).
"""

from __future__ import annotations

import statistics
import sys

from grid_pick import fastest_admissible, grid_arguments
from threadpoolctl import threadpool_limits

from predictive_control.experiments import suites
from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.peers import AcadosMPC
from predictive_control.experiments.peers.acados_tracking import (
    FLEXIBLE_NODES,
    flexible_settings,
    free_dynamics_rate,
)
from predictive_control.sim.result import write_json
from predictive_control.sim.simulator import SimulationSettings

HORIZONS_S = (0.2, 0.4)
"""Horizons of the grid [s]."""
NODE_DTS_S = (0.005, 0.01)
"""Node durations of the grid [s]."""


def run_once(problem, settings, duration_s: float | None) -> dict:
    """One closed-loop run of the peer: status, errors and its time figures [s]."""
    controller = AcadosMPC(problem.robot, problem.trajectory, settings)
    simulation = None if duration_s is None else SimulationSettings(duration_s=duration_s)
    result = problem.simulate(controller, simulation)
    summary = result.summary()
    warm_wall, warm_tot = controller.solve_times[1:], controller.acados_times[1:]
    return {
        "status": result.status,
        "message": result.message if result.status != "ok" else None,
        "rms_error_m": summary.get("rms_error_m"),
        "max_error_m": summary.get("max_error_m"),
        "call_mean_s": statistics.fmean(controller.solve_times),
        "call_max_warm_s": max(warm_wall) if warm_wall else None,
        "time_tot_mean_s": statistics.fmean(controller.acados_times),
        "time_tot_max_warm_s": max(warm_tot) if warm_tot else None,
        "first_plan_s": controller.solve_times[0],
        "qp_failures": controller.figures()["acados_qp_failures"],
        "substeps": (result.meta.get("plant_integration") or {}).get("substeps"),
    }


def summarise(runs: list[dict]) -> dict:
    """A grid row's figures over the repeats (medians of means, maxima of maxima)."""
    first = runs[0]
    out = {k: first[k] for k in ("status", "message", "rms_error_m", "max_error_m",
                                 "qp_failures", "substeps")}  # fmt: skip
    if all(r["status"] == "ok" for r in runs):
        for key in ("call_mean_s", "time_tot_mean_s", "first_plan_s"):
            out[key] = statistics.median(r[key] for r in runs)
        for key in ("call_max_warm_s", "time_tot_max_warm_s"):
            out[key] = max(r[key] for r in runs)
        out["rms_range_m"] = [min(r["rms_error_m"] for r in runs),
                              max(r["rms_error_m"] for r in runs)]  # fmt: skip
    return out


def pick(rows: list[dict]) -> tuple[float, float] | None:
    """(H, node dt) of the rule (module docstring), None when no grid point qualifies."""
    return fastest_admissible(
        rows,
        [(H, dt) for H in HORIZONS_S for dt in NODE_DTS_S],
        lambda r: (r["horizon_s"], r["node_dt_s"]),
        lambda r: r["status"] == "ok" and r["rms_error_m"] <= suites.FLEXIBLE_RMS_FLOOR_M,
        "call_mean_s",
    )


def main(argv: list[str] | None = None) -> dict:
    args = grid_arguments(__doc__.splitlines()[0], argv)
    cases = []
    for name, scenario in suites.flexible_suite().items():
        problem = scenario.build()
        rate = free_dynamics_rate(problem.robot, problem.q0)
        for H in HORIZONS_S:
            for dt in NODE_DTS_S:
                settings = flexible_settings(problem, H, dt)
                AcadosMPC(problem.robot, problem.trajectory, settings)  # compile before timing
                cases.append((name, problem, settings, rate, []))
    with threadpool_limits(limits=1):
        for repeat in range(args.repeats):
            for name, problem, settings, _, runs in cases:
                run = run_once(problem, settings, args.duration)
                runs.append(run)
                rms_mm = 1e3 * (run["rms_error_m"] or float("nan"))
                print(
                    f"[{repeat + 1}/{args.repeats}] {name} {settings.describe()}: "
                    f"{run['status']}, RMS {rms_mm:.4f} mm, re-plan call "
                    f"{1e3 * run['call_mean_s']:.3f} ms, time_tot "
                    f"{1e3 * run['time_tot_mean_s']:.3f} ms",
                    file=sys.stderr,
                    flush=True,
                )
    rows = []
    for name, _, settings, rate, runs in cases:
        rows.append({"case": name, "horizon_s": settings.horizon_s,
                     "node_dt_s": settings.node_dt_s, "integrator": settings.integrator,
                     "label": settings.describe(), "free_dynamics_rate_per_s": rate,
                     **summarise(runs)})  # fmt: skip
    chosen = pick(rows)
    print(f"{'case':16} {'nodes':22} {'status':7} {'RMS [mm]':>9} {'call mean/max [ms]':>19} "
          f"{'time_tot mean/max [ms]':>23}")  # fmt: skip
    for r in rows:
        ok = r["status"] == "ok"
        print(f"{r['case']:16} {r['label']:22} {r['status']:7} "
              + (f"{1e3 * r['rms_error_m']:9.4f} {1e3 * r['call_mean_s']:9.3f}/"
                 f"{1e3 * r['call_max_warm_s']:<9.2f} {1e3 * r['time_tot_mean_s']:11.3f}/"
                 f"{1e3 * r['time_tot_max_warm_s']:.2f}" if ok else str(r["message"])))  # fmt: skip
    said = f"H = {chosen[0]:g} s, {1e3 * chosen[1]:g} ms nodes" if chosen else "none"
    print(f"pick: {said} (FLEXIBLE_NODES now {FLEXIBLE_NODES})")
    document = {"machine": machine_description(), "repeats": args.repeats,
                "duration_s": args.duration, "floor_rms_m": suites.FLEXIBLE_RMS_FLOOR_M,
                "rows": rows, "pick": chosen}  # fmt: skip
    if args.json:
        write_json(args.json, document)
    return document


if __name__ == "__main__":
    main()
