"""Ours against acados SQP-RTI on the flexible suite, measured in one process (issue 22's
flexible floor: at most acados' re-plan time at no worse RMS).

Both flexible-arm cases (c = 0.5 and 0.02 N m s/rad), the suite's plant (1 ms steps, RK4
sub-steps for the arm's fast mode): ours, the multi-segment controller with the dichotomy
section solver at each point of ``--ours`` ("H K", optionally the basis "polyN" and "plan"
for ``affine_terms="plan"``; default :data:`OURS`: the suite's real-time settings, 25 ms
segments over 0.1 s, one 100 ms segment with the plan's constants), against acados at
``acados_tracking.FLEXIBLE_NODES``. Each
repeat runs every (case, controller) once, in turn (interleaved: this shared machine's
speed drifts); a time is the median over the repeats of a run's mean whole re-plan call
(our t_opt; acados' wall time of its re-plan call), the ratio ours / acados the median of
the ratios within a repeat. The runs are those of ``flexible_settings.py`` and
``acados_flexible_settings.py``.

    python benchmarks/peer_acados_flexible.py --repeats 3 --json docs/peer_acados_flexible.json \
        --ours "0.05 1" "0.1 4" "0.1 8" "0.1 1 poly4 plan" "0.1 1 poly5 plan" "0.075 1 poly5 plan"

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
from predictive_control.problem.basis import TimeBasis
from predictive_control.sim.result import write_json

OURS = ("0.05 1", "0.1 4", "0.1 1 poly5 plan")
"""Our runs by default: "H K" [s], then optionally the basis ("polyN": polynomials of
order N) and "plan" (``affine_terms="plan"``: the linear models' constants along the
shifted previous plan)."""


def parse_point(text: str) -> tuple[float, int, dict]:
    """(H, K, further settings) of an ``--ours`` point (see :data:`OURS`)."""
    words = text.split()
    options = {}
    for word in words[2:]:
        if word == "plan":
            options["affine_terms"] = "plan"
        elif word.startswith("poly"):
            options["basis"] = TimeBasis(order=int(word[4:]))
        else:
            raise SystemExit(f"--ours {text!r}: unknown word {word!r} (polyN or plan)")
    return float(words[0]), int(words[1]), options


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the rows here")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time per run [s] (default: the case's)")  # fmt: skip
    parser.add_argument("--ours", nargs="*", default=list(OURS),
                        help='our points, each "H K [polyN] [plan]"')  # fmt: skip
    args = parser.parse_args(argv)
    ours = {text: parse_point(text) for text in args.ours}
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
                for point, (H, K, options) in ours.items():
                    runs[point].append(run_ours(problem, H, K, args.duration, **options))
                peer = runs["acados"][-1]
                for point in ours:
                    run = runs[point][-1]
                    print(f"[{repeat + 1}/{args.repeats}] {name} {point}: "
                          f"{run['status']}, RMS {1e3 * (run['rms_error_m'] or 0):.4f} mm, "
                          f"t_opt {1e3 * (run['t_opt_mean_s'] or 0):.3f} ms; acados RMS "
                          f"{1e3 * (peer['rms_error_m'] or 0):.4f} mm, call "
                          f"{1e3 * peer['call_mean_s']:.3f} ms", flush=True)  # fmt: skip
    rows = []
    for name, _, settings, runs in cases:
        peer = runs["acados"]
        for point, (H, K, options) in ours.items():
            mine = runs[point]
            ok = all(r["status"] == "ok" for r in mine + peer)
            basis = options.get("basis", TimeBasis())
            rows.append({
                "case": name, "horizon_s": H, "segments": K, "basis": basis.describe(),
                "affine_terms": options.get("affine_terms", "point"),
                "acados": settings.describe(),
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
    print(f"{'case':16} {'ours':24} {'RMS [mm]':>9} {'acados':>9} {'t_opt [ms]':>11} "
          f"{'max':>6} {'acados [ms]':>12} {'ours/acados':>12}")  # fmt: skip
    for r in rows:
        ours_text = f"H {r['horizon_s']:g} / K {r['segments']} {r['basis']} {r['affine_terms']}"
        print(f"{r['case']:16} {ours_text:24} "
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
