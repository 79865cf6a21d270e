"""Which multi-segment settings keep the spatial arms accurate and fast: a grid over the
horizon with 50 ms segments (and the default H = 0.4 s / K = 16) on the real-arm suite's
cases, each run's mean t_opt as a ratio to the 3DoF H = 0.4 s / K = 16 run of the same
repeat, and the rule that picks the suite's settings (``suites.ARM_REAL_TIME_SETTINGS``).

The rule: the fastest configuration (median ratio) whose run is ok, within the suite's
floors (RMS <= 0.3 mm, max <= 1 mm, joints <= 10 rad/s) and whose RMS is at most
:data:`PEER_RMS_MARGIN` times the Crocoddyl peer's RMS on the same case
(``docs/suite_arms.json``, the peer with state and gravity-control regularisation).

    python benchmarks/spatial_settings.py --json docs/spatial_settings.json \
        --plot docs/figures/spatial_settings.png
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from predictive_control import MultiSegmentSettings
from predictive_control.experiments import registry, suites
from predictive_control.experiments.benchmark import (
    BenchmarkConfig,
    machine_description,
    run_case,
)
from predictive_control.experiments.warmup import load_kernels
from predictive_control.sim.result import write_json
from predictive_control.sim.simulator import SimulationSettings

PEER_RMS_MARGIN = 1.5
"""Largest RMS against the peer's on the same case (the suite's floor is 2x: a margin
for the drift between runs)."""
SEGMENT_S = 0.05
"""Segment length of the grid [s]."""
HORIZONS_S = (0.2, 0.25, 0.3, 0.4)
"""Horizons of the grid [s]."""
ARMS = ("ur5", "ur10", "panda")


def grid() -> list[tuple[float, int]]:
    """(H [s], K) of the grid: 50 ms segments, and the default."""
    default = MultiSegmentSettings()
    return [(default.horizon_s, default.segments)] + [(H, round(H / SEGMENT_S)) for H in HORIZONS_S]


def peer_rms(path: Path) -> dict[str, float]:
    """The peer's RMS [m] per case from a suite document."""
    rows = json.loads(path.read_text())["rows"]
    return {r["case"]: r["rms_error_m"] for r in rows if r["method"] == "crocoddyl-fddp"}


def plot(rows: list[dict], picks: dict, path: Path) -> None:
    """RMS against the solve-time ratio per arm (log-log), the peer's RMS dashed, the
    picks circled."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.5, 4.2), dpi=110)
    ax = fig.add_subplot()
    for arm in ARMS:
        mine = [r for r in rows if r["arm"] == arm]
        line = ax.loglog([r["ratio_mean_to_3dof"] for r in mine],
                         [1e3 * r["rms_error_m"] for r in mine], "o", label=arm)  # fmt: skip
        color = line[0].get_color()
        for r in mine:
            ax.annotate(f"{r['horizon_s']:g}/{r['segments']}", (r["ratio_mean_to_3dof"],
                        1e3 * r["rms_error_m"]), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")  # fmt: skip
            if picks.get(arm) == {"horizon_s": r["horizon_s"], "segments": r["segments"]}:
                ax.loglog(r["ratio_mean_to_3dof"], 1e3 * r["rms_error_m"], "o", ms=13,
                          mfc="none", color=color)  # fmt: skip
        if mine[0]["peer_rms_error_m"]:
            ax.axhline(1e3 * mine[0]["peer_rms_error_m"], color=color, ls="--", lw=0.8)
    ax.set_xlabel("mean t_opt / 3DoF H = 0.4 s, K = 16 of the same repeat [-]")
    ax.set_ylabel("RMS |E_r| [mm]")
    ax.set_title("Spatial arms: horizon / segments (circled: the suite's pick; dashed: peer)",
                 fontsize=8)  # fmt: skip
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=Path("spatial_settings.json"))
    parser.add_argument("--peer-suite", type=Path, default=Path("docs/suite_arms.json"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--plot", type=Path, default=None, help="the grid as a PNG")
    args = parser.parse_args(argv)
    peer = peer_rms(args.peer_suite)
    load_kernels()
    scenarios = suites.arm_suite()
    cases = [(arm, H, K) for arm in ARMS for H, K in grid()]
    times: dict[tuple, list[float]] = {c: [] for c in cases}
    base_times: list[float] = []
    last = {}
    with threadpool_limits(limits=1):
        for _ in range(args.repeats):
            base = run_case("3dof", "vpc-multisegment", BenchmarkConfig())
            base_times.append(float(np.mean(base.t_opt)))
            for arm, H, K in cases:
                problem = scenarios[arm].build()
                settings = MultiSegmentSettings(horizon_s=H, segments=K)
                controller = registry.make_controller("vpc-multisegment", problem, settings)
                result = problem.simulate(
                    controller, SimulationSettings(duration_s=scenarios[arm].duration_s)
                )
                times[(arm, H, K)].append(float(np.mean(result.t_opt)))
                last[(arm, H, K)] = result
                print(f"{arm} H={H:g} K={K}: RMS {1e3 * result.rms_error():.4f} mm, t_opt "
                      f"{1e3 * times[(arm, H, K)][-1]:.3f} ms", flush=True)  # fmt: skip
    rows, picks = [], {}
    for arm, H, K in cases:
        result = last[(arm, H, K)]
        ratios = [t / b for t, b in zip(times[(arm, H, K)], base_times)]
        speed = float(np.max(np.abs(result.v))) if result.v.size else float("nan")
        row = {
            "arm": arm,
            "horizon_s": H,
            "segments": K,
            "status": result.status,
            "rms_error_m": result.rms_error(),
            "max_error_m": result.max_error(),
            "max_joint_speed": speed,
            "peer_rms_error_m": peer.get(arm),
            "t_opt_mean_s": statistics.median(times[(arm, H, K)]),
            "ratio_mean_to_3dof": statistics.median(ratios),
            "ratios": ratios,
        }
        row["admissible"] = bool(
            result.status == "ok"
            and row["rms_error_m"] <= suites.ARM_RMS_FLOOR_M
            and row["max_error_m"] <= suites.ARM_MAX_FLOOR_M
            and speed <= suites.ARM_SPEED_FLOOR
            and (arm not in peer or row["rms_error_m"] <= PEER_RMS_MARGIN * peer[arm])
        )
        rows.append(row)
    for arm in ARMS:
        ok = [r for r in rows if r["arm"] == arm and r["admissible"]]
        if ok:
            best = min(ok, key=lambda r: r["ratio_mean_to_3dof"])
            picks[arm] = {"horizon_s": best["horizon_s"], "segments": best["segments"]}
    for r in rows:
        mark = "*" if picks.get(r["arm"]) == {"horizon_s": r["horizon_s"],
                                              "segments": r["segments"]} else " "  # fmt: skip
        peer_ratio = r["rms_error_m"] / r["peer_rms_error_m"] if r["peer_rms_error_m"] else None
        print(
            f"{mark} {r['arm']:5} H={r['horizon_s']:<4g} K={r['segments']:2d}: {r['status']}, "
            f"RMS {1e3 * r['rms_error_m']:.4f} mm"
            + (f" ({peer_ratio:.2f}x peer)" if peer_ratio else "")
            + f", max {1e3 * r['max_error_m']:.3f} mm, t_opt "
            f"{1e3 * r['t_opt_mean_s']:.3f} ms = x{r['ratio_mean_to_3dof']:.2f} of 3DoF K=16"
        )
    doc = {
        "machine": machine_description(),
        "rule": f"fastest ok run within the suite floors and RMS <= {PEER_RMS_MARGIN}x peer",
        "base_3dof_t_opt_mean_s": base_times,
        "rows": rows,
        "picks": picks,
    }
    write_json(args.json, doc)
    print(f"wrote {args.json}")
    if args.plot is not None:
        plot(rows, picks, args.plot)
        print(f"wrote {args.plot}")
    return doc


if __name__ == "__main__":
    main()
