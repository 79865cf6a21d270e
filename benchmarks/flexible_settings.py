"""Which multi-segment settings the flexible suite's real-time rows run: a grid over the
horizon H and the segments K (the dichotomy section solver, which the arm's fast modes
need) on both flexible-arm cases (c = 0.5 and 0.02 N m s/rad), and the rule that picks
``suites.FLEXIBLE_REAL_TIME_SETTINGS``.

Every run is the suite's: the case's problem and plant (1 ms steps, RK4 sub-steps for the
arm's fast mode), the multi-segment defaults but H, K and the solver. Each repeat runs
every (case, grid point) once, in turn; a time is the median over the repeats of a run's
mean (or the largest of the runs' maxima) of t_opt, the whole plan call.

The rule: the grid point whose run is ok with RMS <= the suite's floor (0.5 mm) and max
t_opt below its floor (10 ms) on both cases, and whose slower case has the smallest median
mean t_opt.

    python benchmarks/flexible_settings.py --json docs/flexible_settings.json
"""

from __future__ import annotations

import statistics

from grid_pick import fastest_admissible, grid_arguments
from threadpoolctl import threadpool_limits

from predictive_control import MultiSegmentSettings
from predictive_control.experiments import registry, suites
from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.warmup import load_kernels
from predictive_control.sim.result import write_json
from predictive_control.sim.simulator import SimulationSettings

GRID = ((0.05, 1), (0.1, 2), (0.2, 4), (0.1, 4))
"""(H [s], K) of the grid: 50 ms segments over three horizons, and 25 ms segments."""


def run_once(problem, horizon_s: float, segments: int, duration_s: float | None, **options) -> dict:
    """One closed-loop run of ours: status, errors and t_opt figures [s] (``options``:
    further fields of the settings, e.g. ``basis``, ``affine_terms``)."""
    settings = MultiSegmentSettings(
        horizon_s=horizon_s, segments=segments, segment_solver="dichotomy", **options
    )
    controller = registry.make_controller("vpc-multisegment", problem, settings)
    simulation = None if duration_s is None else SimulationSettings(duration_s=duration_s)
    summary = problem.simulate(controller, simulation).summary()
    return {k: summary.get(k) for k in ("status", "message", "rms_error_m", "max_error_m",
                                        "t_opt_mean_s", "t_opt_max_s")}  # fmt: skip


def summarise(runs: list[dict]) -> dict:
    """A grid row's figures over the repeats (medians of means, the largest maximum)."""
    out = {k: runs[0][k] for k in ("status", "message", "rms_error_m", "max_error_m")}
    if all(r["status"] == "ok" for r in runs):
        out["t_opt_mean_s"] = statistics.median(r["t_opt_mean_s"] for r in runs)
        out["t_opt_max_s"] = max(r["t_opt_max_s"] for r in runs)
    return out


def admissible(row: dict) -> bool:
    """Whether a row meets the suite's floors but the mean time (module docstring)."""
    return (
        row["status"] == "ok"
        and row["rms_error_m"] <= suites.FLEXIBLE_RMS_FLOOR_M
        and row["t_opt_max_s"] < suites.FLEXIBLE_T_OPT_MAX_FLOOR_S
    )


def pick(rows: list[dict]) -> tuple[float, int] | None:
    """(H, K) of the rule (module docstring), None when no grid point qualifies."""
    return fastest_admissible(
        rows, GRID, lambda r: (r["horizon_s"], r["segments"]), admissible, "t_opt_mean_s"
    )


def main(argv: list[str] | None = None) -> dict:
    args = grid_arguments(__doc__.splitlines()[0], argv)
    load_kernels()
    cases = [(name, s.build(), H, K, []) for name, s in suites.flexible_suite().items()
             for H, K in GRID]  # fmt: skip
    with threadpool_limits(limits=1):
        for repeat in range(args.repeats):
            for name, problem, H, K, runs in cases:
                run = run_once(problem, H, K, args.duration)
                runs.append(run)
                rms_mm = 1e3 * (run["rms_error_m"] or float("nan"))
                mean_ms = 1e3 * (run["t_opt_mean_s"] or float("nan"))
                print(f"repeat {repeat + 1}: {name} H {H:g} s / K {K}: {run['status']}, "
                      f"RMS {rms_mm:.4f} mm, t_opt mean {mean_ms:.2f} ms", flush=True)  # fmt: skip
    rows = [{"case": name, "horizon_s": H, "segments": K, **summarise(runs)}
            for name, _, H, K, runs in cases]  # fmt: skip
    chosen = pick(rows)
    out = {
        "machine": machine_description(),
        "grid": [list(g) for g in GRID],
        "repeats": args.repeats,
        "rows": rows,
        "pick": None if chosen is None else list(chosen),
    }
    for r in rows:
        mean = r.get("t_opt_mean_s")
        print(f"{r['case']:>16}  H {r['horizon_s']:g} / K {r['segments']}: {r['status']}, "
              f"RMS {1e3 * r['rms_error_m']:.4f} mm, t_opt mean "
              f"{'-' if mean is None else f'{1e3 * mean:.2f}'} ms")  # fmt: skip
    print(f"pick: {chosen}")
    if args.json:
        write_json(args.json, out)
    return out


if __name__ == "__main__":
    main()
