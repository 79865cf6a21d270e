"""Ours against acados SQP-RTI on the flexible suite, measured in one process (issue 22's
flexible floor: at most acados' re-plan time at no worse RMS).

Both flexible-arm cases (c = 0.5 and 0.02 N m s/rad), the suite's plant (1 ms steps, RK4
sub-steps for the arm's fast mode): ours, the multi-segment controller with the dichotomy
section solver at each (H, K) of ``--ours`` (default the suite's real-time settings and
25 ms segments over 0.1 s), against acados at ``acados_tracking.FLEXIBLE_NODES``. Each
repeat runs every (case, controller) once, in turn (interleaved: this shared machine's
speed drifts); a time is the median over the repeats of a run's mean whole re-plan call
(our t_opt; acados' wall time of its re-plan call), the ratio ours / acados the median of
the ratios within a repeat. The runs are those of ``flexible_settings.py`` and
``acados_flexible_settings.py``.

    python benchmarks/peer_acados_flexible.py --repeats 3 --json docs/peer_acados_flexible.json

Needs the ``[acados]`` extra (and a C compiler and make).
"""

from __future__ import annotations

import argparse
import statistics

from acados_flexible_settings import run_once as run_acados
from flexible_settings import run_once as run_ours
from threadpoolctl import threadpool_limits

from predictive_control.experiments import suites
from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.peers import AcadosMPC
from predictive_control.experiments.peers.acados_tracking import FLEXIBLE_NODES, flexible_settings
from predictive_control.experiments.warmup import load_kernels
from predictive_control.sim.result import write_json

OURS = ((0.05, 1), (0.1, 4))
"""(H [s], K) of our runs by default."""


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the rows here")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time per run [s] (default: the case's)")  # fmt: skip
    parser.add_argument("--ours", nargs="*", default=[f"{H} {K}" for H, K in OURS],
                        help='our (H, K) points, each "H K"')  # fmt: skip
    args = parser.parse_args(argv)
    ours = [(float(p.split()[0]), int(p.split()[1])) for p in args.ours]
    load_kernels()
    cases = []
    for name, scenario in suites.flexible_suite().items():
        problem = scenario.build()
        settings = flexible_settings(problem, *FLEXIBLE_NODES)
        AcadosMPC(problem.robot, problem.trajectory, settings)  # compiled before timing
        runs = {"acados": [], **{point: [] for point in ours}}
        cases.append((name, problem, settings, runs))
    with threadpool_limits(limits=1):
        for repeat in range(args.repeats):
            for name, problem, settings, runs in cases:
                runs["acados"].append(run_acados(problem, settings, args.duration))
                for H, K in ours:
                    runs[H, K].append(run_ours(problem, H, K, args.duration))
                peer = runs["acados"][-1]
                for H, K in ours:
                    run = runs[H, K][-1]
                    print(f"[{repeat + 1}/{args.repeats}] {name} H {H:g} / K {K}: "
                          f"{run['status']}, RMS {1e3 * (run['rms_error_m'] or 0):.4f} mm, "
                          f"t_opt {1e3 * (run['t_opt_mean_s'] or 0):.3f} ms; acados RMS "
                          f"{1e3 * (peer['rms_error_m'] or 0):.4f} mm, call "
                          f"{1e3 * peer['call_mean_s']:.3f} ms", flush=True)  # fmt: skip
    rows = []
    for name, _, settings, runs in cases:
        peer = runs["acados"]
        for H, K in ours:
            mine = runs[H, K]
            ok = all(r["status"] == "ok" for r in mine + peer)
            rows.append({
                "case": name, "horizon_s": H, "segments": K, "acados": settings.describe(),
                "status": "ok" if ok else "failed",
                "rms_m": statistics.median(r["rms_error_m"] or float("nan") for r in mine),
                "acados_rms_m": statistics.median(r["rms_error_m"] or float("nan") for r in peer),
                "t_opt_mean_s": statistics.median(r["t_opt_mean_s"] or float("nan") for r in mine),
                "t_opt_max_s": max(r["t_opt_max_s"] or float("nan") for r in mine),
                "acados_call_mean_s": statistics.median(r["call_mean_s"] for r in peer),
                "acados_call_max_warm_s": max(r["call_max_warm_s"] or 0.0 for r in peer),
                "ratio_ours_acados_median": statistics.median(
                    (a["t_opt_mean_s"] or float("nan")) / b["call_mean_s"]
                    for a, b in zip(mine, peer)
                ),
            })  # fmt: skip
    print(f"{'case':16} {'ours':12} {'RMS [mm]':>9} {'acados':>9} {'t_opt [ms]':>11} "
          f"{'max':>6} {'acados [ms]':>12} {'ours/acados':>12}")  # fmt: skip
    for r in rows:
        print(f"{r['case']:16} H {r['horizon_s']:g} / K {r['segments']:<3} "
              f"{1e3 * r['rms_m']:9.4f} {1e3 * r['acados_rms_m']:9.4f} "
              f"{1e3 * r['t_opt_mean_s']:11.3f} {1e3 * r['t_opt_max_s']:6.2f} "
              f"{1e3 * r['acados_call_mean_s']:12.3f} "
              f"{r['ratio_ours_acados_median']:12.2f}")  # fmt: skip
    document = {"machine": machine_description(), "repeats": args.repeats,
                "duration_s": args.duration, "acados_nodes": list(FLEXIBLE_NODES),
                "rows": rows}  # fmt: skip
    if args.json:
        write_json(args.json, document)
    return document


if __name__ == "__main__":
    main()
