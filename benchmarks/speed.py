"""Speed figures of the controllers, written as JSON with the machine's description.

* per-section solve time t_opt (median / mean / max over a closed-loop run, several runs)
  and the whole simulation's wall time for the benchmark arms, paper's method and
  multi-segment (0.4 s / K = 16 and 0.8 s / K = 32), and for the spatial arms of issue 13
  (the real-arm suite's UR5 and Panda with two passive joints each, multi-segment with
  gravity and the regularising terms, with the suite's settings and with the defaults);
  each repeat runs every case once, and every figure is also given as
  a ratio to the 3DoF multi-segment H = 0.4 s / K = 16 figure of the same repeat (a ratio
  that the drift of this shared machine does not move);
* the compiled section solve against the numpy reference, timed alternately;
* the paper's method (its compiled solve, the default) as a ratio to the multi-segment
  K = 16 figure of the same repeat;
* scaling: t_opt against the number of DoF f for planar chains of 2 to 12 links with
  alternating passive joints, and for spatial arms of example-robot-data, with the fitted
  growth exponent (t_opt ~ f^p) and the largest f that stays real-time at Delta t_a = 5 ms.

    python benchmarks/speed.py --json speed.json --plot scaling.png
    python benchmarks/speed.py --quick            # a short smoke run

Later changes are compared against the JSON (same machine, same command).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import timeit
from pathlib import Path

import numba
import numpy as np
from threadpoolctl import threadpool_limits

from predictive_control import (
    HalfCircle,
    MultiSegmentSettings,
    PartitionedDynamics,
    PredictiveSettings,
    TrackingTask,
    load_robot,
)
from predictive_control.control.multisegment import MultiSegmentController
from predictive_control.control.paper import VariationalPredictiveController
from predictive_control.experiments import suites
from predictive_control.experiments.benchmark import BenchmarkConfig, machine_description, run_case
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.registry import make_controller
from predictive_control.experiments.warmup import load_kernels
from predictive_control.model.planar_chain import alternating_chain, planar_chain_urdf
from predictive_control.sim.result import write_json
from predictive_control.sim.simulator import SimulationSettings
from predictive_control.solvers.multisegment import solve_multisegment

REAL_TIME_BUDGET_S = 0.005
"""A controller is real-time when its mean t_opt stays below Delta t_a = 5 ms."""


CLOSED_LOOP_CASES = (
    ("3dof", "vpc-paper", None),
    ("3dof", "vpc-multisegment", MultiSegmentSettings()),
    ("3dof", "vpc-multisegment", MultiSegmentSettings(horizon_s=0.8, segments=32)),
    ("4dof", "vpc-paper", None),
    ("4dof", "vpc-multisegment", MultiSegmentSettings()),
    ("ur5", "vpc-multisegment", suites.ARM_REAL_TIME_SETTINGS["ur5"]),
    ("panda", "vpc-multisegment", suites.ARM_REAL_TIME_SETTINGS["panda"]),
    ("ur5", "vpc-multisegment", MultiSegmentSettings()),
    ("panda", "vpc-multisegment", MultiSegmentSettings()),
)
"""(arm, method, multi-segment settings): the benchmark cases of issue 7's floors and the
spatial arms of issue 13, the suite's cases (simulated for their path and hold: UR5 4 s,
Panda 2.5 s) with the suite's settings (``suites.ARM_REAL_TIME_SETTINGS``, the floors)
and with the defaults."""

SPATIAL_ARMS = ("ur5", "panda")

RATIO_BASE = ("3dof", "vpc-multisegment", 0.4, 16)
"""The case every figure is also given relative to (same repeat)."""


def reference_workload_s() -> float:
    """Wall time of a fixed single-threaded workload (10,000 products of 17x17 matrices,
    best of 5): recorded beside every figure, since this shared machine's speed drifts by
    up to 2x within an hour. Divide a figure by it to compare runs."""
    a = np.random.default_rng(0).random((17, 17))

    def work():
        for _ in range(10_000):
            a @ a

    # One BLAS thread, as in the simulations.
    with threadpool_limits(limits=1):
        return min(timeit.repeat(work, number=1, repeat=5))


def run_closed_loop(arm: str, method: str, multi, duration_s: float):
    """One closed-loop run of a case; returns the simulation result."""
    if arm in SPATIAL_ARMS:
        scenario = suites.arm_suite()[arm]
        problem = scenario.build()
        controller = make_controller(method, problem, multi)
        settings = SimulationSettings(duration_s=min(duration_s, scenario.duration_s))
        return problem.simulate(controller, settings)
    config = BenchmarkConfig(simulation=SimulationSettings(duration_s=duration_s))
    if multi is not None:
        config = BenchmarkConfig(
            simulation=SimulationSettings(duration_s=duration_s), multisegment=multi
        )
    return run_case(arm, method, config)


def case_key(arm: str, method: str, multi) -> tuple:
    return (
        arm,
        method,
        multi.horizon_s if multi else PredictiveSettings().horizon_s,
        multi.segments if multi else 1,
    )


def closed_loop_figures(duration_s: float, repeats: int) -> list[dict]:
    """t_opt and t_sim of the closed-loop cases: each repeat runs every case once, in
    turn (so that a repeat's figures are measured minutes apart at most); per run the
    mean, median and max t_opt, and over the runs the median of the means and of the
    medians, and each as a ratio to :data:`RATIO_BASE` of the same repeat (this machine's
    timings drift by +-20 % between runs, by up to 2x within an hour)."""
    runs = {case_key(*case): [] for case in CLOSED_LOOP_CASES}
    results = {}
    for _ in range(repeats):
        for arm, method, multi in CLOSED_LOOP_CASES:
            reference = reference_workload_s()
            result = run_closed_loop(arm, method, multi, duration_s)
            t = result.t_opt
            runs[case_key(arm, method, multi)].append(
                {
                    "reference_workload_s": reference,
                    "t_opt_mean_s": float(np.mean(t)),
                    "t_opt_median_s": float(np.median(t)),
                    "t_opt_max_s": float(np.max(t)),
                    "t_sim_s": result.t_sim_s,
                }
            )
            results[case_key(arm, method, multi)] = result
    base = runs[RATIO_BASE]
    rows = []
    for arm, method, multi in CLOSED_LOOP_CASES:
        key = case_key(arm, method, multi)
        case_runs, result = runs[key], results[key]
        for run, ref in zip(case_runs, base):
            run["ratio_mean_to_base"] = run["t_opt_mean_s"] / ref["t_opt_mean_s"]
            run["ratio_median_to_base"] = run["t_opt_median_s"] / ref["t_opt_median_s"]
        means = [r["t_opt_mean_s"] for r in case_runs]
        rows.append(
            {
                "arm": arm,
                "method": method,
                "horizon_s": key[2],
                "segments": key[3],
                "duration_s": float(result.t[-1]) if result.t.size else duration_s,
                "sections": int(result.t_opt.size),
                "runs": case_runs,
                "t_opt_mean_s": float(np.median(means)),
                "t_opt_mean_range_s": [float(min(means)), float(max(means))],
                "t_opt_median_s": float(np.median([r["t_opt_median_s"] for r in case_runs])),
                "t_opt_max_s": float(max(r["t_opt_max_s"] for r in case_runs)),
                "t_sim_s": float(np.median([r["t_sim_s"] for r in case_runs])),
                "ratio_mean_to_base": float(
                    np.median([r["ratio_mean_to_base"] for r in case_runs])
                ),
                "ratio_median_to_base": float(
                    np.median([r["ratio_median_to_base"] for r in case_runs])
                ),
                "real_time": bool(np.median(means) < REAL_TIME_BUDGET_S),
                "rms_error_m": result.rms_error(),
                "max_error_m": result.max_error(),
                "status": result.status,
            }
        )
        r = rows[-1]
        label = method if multi is None else f"{method} H={multi.horizon_s:g}s K={multi.segments}"
        print(
            f"{arm:5} {label:36}: t_opt mean {1e3 * r['t_opt_mean_s']:.3f} ms (runs "
            f"{1e3 * min(means):.3f}-{1e3 * max(means):.3f}), median "
            f"{1e3 * r['t_opt_median_s']:.3f} ms, max {1e3 * r['t_opt_max_s']:.2f} ms; "
            f"x{r['ratio_mean_to_base']:.2f} (mean) / x{r['ratio_median_to_base']:.2f} "
            f"(median) of 3DoF K=16; t_sim {r['t_sim_s']:.2f} s for {r['duration_s']:g} s; "
            f"RMS {1e3 * r['rms_error_m']:.2f} mm; reference workload "
            f"{1e3 * min(x['reference_workload_s'] for x in case_runs):.1f}-"
            f"{1e3 * max(x['reference_workload_s'] for x in case_runs):.1f} ms"
        )
    return rows


def kernel_speedup(repeats: int) -> list[dict]:
    """Compiled section solve against the numpy reference on the same sections, timed
    alternately in this process (a ratio that machine drift does not move)."""
    rows = []
    bench = load_benchmark("3dof")
    dyn, task = PartitionedDynamics(bench.robot), TrackingTask(bench.trajectory)
    for settings in (MultiSegmentSettings(), MultiSegmentSettings(horizon_s=0.8, segments=32)):
        K, h = settings.segments, settings.segment_s
        q, v = bench.q0 + 0.1, np.full(bench.robot.nv, 0.2)
        s = (np.arange(K) + 0.5) * h
        points = (q + np.outer(s, v), np.repeat(v[None], K, 0), np.zeros((K, bench.robot.nv)))
        times = {"compiled": [], "banded": []}
        for solver in times:  # load / compile first
            solve_multisegment(dyn, task, settings, 1.0, q, v, points, solver=solver)
        for _ in range(repeats):
            for solver, log in times.items():
                t0 = time.perf_counter()
                solve_multisegment(dyn, task, settings, 1.0, q, v, points, solver=solver)
                log.append(time.perf_counter() - t0)
        fast, ref = (statistics.median(times[k]) for k in ("compiled", "banded"))
        rows.append(
            {
                "horizon_s": settings.horizon_s,
                "segments": K,
                "compiled_median_s": fast,
                "numpy_reference_median_s": ref,
                "speedup": ref / fast,
            }
        )
        print(
            f"section solve H={settings.horizon_s:g}s K={K}: compiled {1e3 * fast:.3f} ms, "
            f"numpy reference {1e3 * ref:.3f} ms (x{ref / fast:.1f})"
        )
    return rows


def plan_time(controller, q, v, a, repeats: int) -> float:
    """Median wall time of one section plan at a fixed state [s] (fresh controller state
    each time, so the multi-segment plan linearises at the given state)."""
    times = []
    for i in range(repeats):
        controller.reset(0.0, q, v)
        t0 = time.perf_counter()
        controller._plan(0.01 * i, q, v, a)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _controllers(dyn, task):
    """The paper's controller and the multi-segment one (one solve per section, no
    re-linearisation: the cost that scales with f)."""
    paper = VariationalPredictiveController(dyn, task, PredictiveSettings())
    multi = MultiSegmentController(dyn, task, MultiSegmentSettings(max_relinearisations=0))
    return paper, multi


def scaling(repeats: int, max_links: int) -> list[dict]:
    """t_opt against f for planar chains and the spatial arms of issue 13, at a fixed
    state; each row also as a ratio to the 3DoF benchmark arm timed just before it (same
    fixed-state measurement)."""
    rows = []
    tmp = Path(tempfile.mkdtemp())
    cases = []
    for n in range(2, max_links + 1):
        path = tmp / f"chain{n}.urdf"
        path.write_text(planar_chain_urdf(alternating_chain(n)))
        robot = load_robot(path)
        dyn = PartitionedDynamics(robot)
        q = robot.neutral() + 0.1
        start = dyn.tcp_position(q)
        task = TrackingTask(HalfCircle(center=(start[0] - 0.05, start[1]), radius=0.05))
        cases.append((f"planar_chain_{n}", dyn, task, q, "planar"))
    for arm in SPATIAL_ARMS:
        problem = suites.arm_suite()[arm].build()
        cases.append((arm, problem.dynamics, TrackingTask(problem.trajectory), problem.q0,
                      "spatial"))  # fmt: skip
    bench = load_benchmark("3dof")
    base_dyn = PartitionedDynamics(bench.robot)
    base = _controllers(base_dyn, TrackingTask(bench.trajectory))
    zero = np.zeros(base_dyn.nv)
    for name, dyn, task, q, kind in cases:
        v, a = np.zeros(dyn.nv), np.zeros(dyn.nv)
        paper, multi = _controllers(dyn, task)
        n_multi = max(3, repeats // 4)
        ref_paper = plan_time(base[0], bench.q0, zero, zero, repeats)
        ref_multi = plan_time(base[1], bench.q0, zero, zero, n_multi)
        row = {
            "robot": name,
            "kind": kind,
            "f": dyn.nv,
            "m": dyn.robot.n_actuators,
            "t_opt_paper_s": plan_time(paper, q, v, a, repeats),
            "t_opt_multisegment_s": plan_time(multi, q, v, a, n_multi),
            "t_opt_3dof_paper_s": ref_paper,
            "t_opt_3dof_multisegment_s": ref_multi,
        }
        row["multisegment_ratio_to_3dof"] = row["t_opt_multisegment_s"] / ref_multi
        row["paper_ratio_to_3dof"] = row["t_opt_paper_s"] / ref_paper
        rows.append(row)
        print(
            f"{name:16} f={row['f']:2d}: paper {1e3 * row['t_opt_paper_s']:.3f} ms, "
            f"multi-segment K=16 {1e3 * row['t_opt_multisegment_s']:.3f} ms "
            f"(x{row['multisegment_ratio_to_3dof']:.1f} of the 3DoF arm's "
            f"{1e3 * ref_multi:.3f} ms)"
        )
    return rows


def fit_exponent(rows: list[dict], key: str) -> dict:
    """Least-squares fit t = c f^p over the planar chains; largest real-time f."""
    chain = [r for r in rows if r["kind"] == "planar"]
    f = np.array([r["f"] for r in chain], dtype=float)
    t = np.array([r[key] for r in chain])
    p, logc = np.polyfit(np.log(f), np.log(t), 1)
    real_time = [r["f"] for r in chain if r[key] < REAL_TIME_BUDGET_S]
    f_max = float(np.exp((np.log(REAL_TIME_BUDGET_S) - logc) / p)) if p > 0 else None
    return {
        "exponent": float(p),
        "coefficient_s": float(np.exp(logc)),
        "largest_measured_real_time_f": max(real_time) if real_time else None,
        "extrapolated_real_time_f": f_max,
    }


def plot(rows: list[dict], fits: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4), dpi=110)
    ax = fig.add_subplot()
    for key, label in (
        ("t_opt_paper_s", "paper's method"),
        ("t_opt_multisegment_s", "multi-segment K=16"),
    ):
        chain = [r for r in rows if r["kind"] == "planar"]
        line = ax.loglog(
            [r["f"] for r in chain],
            [1e3 * r[key] for r in chain],
            "o-",
            label=f"{label} (planar chains, ~f^{fits[key]['exponent']:.2f})",
        )
        spatial = [r for r in rows if r["kind"] == "spatial"]
        ax.loglog(
            [r["f"] for r in spatial],
            [1e3 * r[key] for r in spatial],
            "s",
            color=line[0].get_color(),
            label=f"{label}: " + ", ".join(r["robot"] for r in spatial),
        )
    ax.axhline(1e3 * REAL_TIME_BUDGET_S, color="k", ls="--", lw=0.8, label="Delta t_a = 5 ms")
    ax.set_xlabel("degrees of freedom f [-]")
    ax.set_ylabel("t_opt per section [ms]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def floors(closed: list[dict], rows: list[dict]) -> dict:
    """The ratios the issues' floors are stated in (issue 13 item 4, issue 16 items 2-3):
    medians over the repeats of same-repeat ratios."""

    def closed_row(arm, method, segments=16):
        for r in closed:
            if (r["arm"], r["method"], r["segments"]) == (arm, method, segments):
                return r
        return None

    out = {}
    for arm in SPATIAL_ARMS:
        r = closed_row(arm, "vpc-multisegment", suites.ARM_REAL_TIME_SETTINGS[arm].segments)
        if r is not None:
            out[f"{arm}_to_3dof_mean"] = r["ratio_mean_to_base"]
            out[f"{arm}_to_3dof_median"] = r["ratio_median_to_base"]
            out[f"{arm}_real_time"] = r["real_time"]
        r = closed_row(arm, "vpc-multisegment")
        if r is not None:
            out[f"{arm}_default_settings_to_3dof_mean"] = r["ratio_mean_to_base"]
    multi = closed_row("3dof", "vpc-multisegment")
    if multi is not None:  # issue 16: the whole closed loop against the sum of its solves
        loops = [r["t_sim_s"] / (r["t_opt_mean_s"] * multi["sections"]) for r in multi["runs"]]
        out["3dof_closed_loop_to_solve_sum"] = float(np.median(loops))
        out["3dof_closed_loop_to_solve_sum_range"] = [float(min(loops)), float(max(loops))]
    for arm in ("3dof", "4dof"):
        paper, multi = closed_row(arm, "vpc-paper", 1), closed_row(arm, "vpc-multisegment")
        if paper is not None and multi is not None:
            pairs = zip(paper["runs"], multi["runs"])
            ratios = [a["t_opt_mean_s"] / b["t_opt_mean_s"] for a, b in pairs]
            out[f"{arm}_paper_to_multisegment_mean"] = float(np.median(ratios))
    chain = [r for r in rows if r["kind"] == "planar"]
    if chain:
        largest = max(chain, key=lambda r: r["f"])
        out[f"chain_f{largest['f']}_to_3dof_fixed_state"] = largest["multisegment_ratio_to_3dof"]
    return out


def cpu_model() -> str:
    """The CPU's model name (Linux), else the platform's processor string."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=Path("speed.json"))
    parser.add_argument("--plot", type=Path, default=None, help="scaling plot (PNG)")
    parser.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    parser.add_argument("--repeats", type=int, default=5, help="closed-loop runs per case")
    args = parser.parse_args(argv)
    load_kernels()  # (a kernel compiled inside a run would count in its first solve)
    with threadpool_limits(limits=1):
        duration = 0.3 if args.quick else 10.0
        closed = closed_loop_figures(duration, 1 if args.quick else args.repeats)
        kernels = kernel_speedup(5 if args.quick else 200)
        rows = scaling(repeats=5 if args.quick else 40, max_links=4 if args.quick else 12)
    fits = {k: fit_exponent(rows, k) for k in ("t_opt_paper_s", "t_opt_multisegment_s")}
    for k, fit in fits.items():
        print(
            f"{k}: t_opt ~ f^{fit['exponent']:.2f}; real-time up to f = "
            f"{fit['largest_measured_real_time_f']} measured, "
            f"{fit['extrapolated_real_time_f']} extrapolated"
        )
    summary = floors(closed, rows)
    for key, value in summary.items():
        print(f"{key}: {value:.3f}" if isinstance(value, float) else f"{key}: {value}")
    doc = {
        "floors": summary,
        "machine": {**machine_description(), "numba": numba.__version__, "cpu": cpu_model()},
        "closed_loop": closed,
        "section_solve": kernels,
        "scaling": rows,
        "fits": fits,
    }
    write_json(args.json, doc)
    print(f"wrote {args.json}")
    if args.plot is not None:
        plot(rows, fits, args.plot)
        print(f"wrote {args.plot}")
    return doc


if __name__ == "__main__":
    main()
