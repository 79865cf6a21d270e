"""Crocoddyl FDDP against our multi-segment controller on the planar chains (issue 22).

The scaling study of ``scaling_study.py`` (the 3DoF arm and planar chains of f = 2..12
links with alternating passive joints, a 2 cm half circle in 2 s, 2.5 s closed loop on
our RK4 1 ms plant) with the Crocoddyl peer beside ours H 0.4 s / K 16, interleaved in one
process: per run the RMS error, the wall time of the peer's whole re-plan call and of its
FDDP call alone, our t_opt (the whole plan call), and ours / Crocoddyl of each repeat.

The peer's settings are those of ``benchmark --peer crocoddyl`` (our cost: w_r = 2000
1/m, w_tau = 1 1/(N m), H = 0.4 s, re-plan 5 ms, the terminal weight of one 10 ms node;
one FDDP iteration per re-plan, 100 for the cold first plan; no state regularisation)
with the nodes and actuation of the fastest peer configuration at H = 0.4 s on the
accuracy / solve-time front (``docs/front.json``): 40 semi-implicit Euler nodes of 10 ms,
the spring-damper actuation compiled (``--integrator rk4 --actuation python`` gives the
benchmark's own nodes and actuation). The recorded run has ``--threads 1``: ours runs on
one thread, and Crocoddyl's default (OpenMP over the nodes, one thread per core) made its
re-plans swing by up to 14x between repeats on a shared two-core machine. On the
redundant chains (three motors or more) our controller adds its posture and velocity
terms; the peer has none.

    python benchmarks/peer_crocoddyl_scaling.py --threads 1 \
        --json docs/peer_crocoddyl_scaling.json
    python benchmarks/scaling_study.py --plot docs/figures/scaling_peers.png \
        docs/peer_acados.json docs/peer_crocoddyl_scaling.json   # the figure of both
    python benchmarks/peer_crocoddyl_scaling.py --quick          # a short smoke run

Needs the ``[peer]`` extra (and for the compiled actuation a C++ compiler).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

from predictive_control import MultiSegmentSettings
from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.peers import CrocoddylMPC, PeerUnavailableError
from predictive_control.experiments.peers.availability import installed_versions
from predictive_control.experiments.peers.crocoddyl_settings import (
    ACTUATIONS,
    INTEGRATORS,
    same_cost_as,
)
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.experiments.warmup import load_kernels
from predictive_control.sim.result import write_json

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scaling_study import (
    CHAIN_RUN_S,
    Case,
    add_study_arguments,
    plot_scaling,
    run_repeats,
    scaling_cases,
    scaling_rows,
)
from speed import cpu_model, reference_workload_s

CROCODDYL_RATIOS = {"t_opt_to_crocoddyl_wall": "t_opt_mean_s",
                    "t_opt_to_crocoddyl_fddp": "crocoddyl_fddp_mean_s"}  # fmt: skip
"""ours / Crocoddyl: our t_opt against the peer's whole re-plan call and its FDDP call."""


class CrocoddylCase(Case):
    """A case of the Crocoddyl peer: the FDDP call's own times per run."""

    def own_figures(self) -> dict:
        times = self.controller.fddp_times
        return {
            "crocoddyl_fddp_mean_s": statistics.fmean(times) if times else None,
            "crocoddyl_fddp_median_s": statistics.median(times) if times else None,
        }


def peer_settings(integrator: str, actuation: str, threads: int | None = None):
    """The peer's settings: the cost of our H 0.4 s / K 16 (``same_cost_as``), 40 nodes of
    10 ms of ``integrator``, ``actuation``, ``threads`` (None: Crocoddyl's default)."""
    ours = MultiSegmentSettings(horizon_s=0.4, segments=16)
    return same_cost_as(ours, integrator=integrator, actuation=actuation, threads=threads)


def crocoddyl_case_maker(integrator: str, actuation: str, threads: int | None = None):
    """``peer_case(name, problem, duration_s)`` of :func:`scaling_study.scaling_cases`."""
    settings = peer_settings(integrator, actuation, threads)
    label = f"Crocoddyl {settings.describe()}, {actuation}"

    def peer_case(name: str, problem: TrackingProblem, duration_s: float) -> Case:
        make = lambda p: CrocoddylMPC(p.robot, p.trajectory, settings)  # noqa: E731
        case = CrocoddylCase(f"{name} {label}", "crocoddyl", problem, make, duration_s, {})
        used = case.controller.ocp.problem.nthreads
        case.info = {"robot": name, "f": problem.robot.nv, "m": problem.robot.n_actuators,
                     "crocoddyl_threads": used,
                     "peer_label": f"{label}, {used} thread{'s' * (used > 1)}"}  # fmt: skip
        return case

    return peer_case, settings


def format_rows(rows: list[dict]) -> str:
    lines = [f"{'case':58} {'RMS':>8} {'wall':>7} {'fddp':>7} {'t_opt':>7} {'ours/peer':>9}"]
    for r in rows:
        if r["status"] != "ok":
            lines.append(f"{r['label']:58} {r['status']}: {r.get('message', '')[:60]}")
            continue
        peer = r["kind"] == "crocoddyl"
        cells = [r["t_opt_mean_s"] if peer else None, r.get("crocoddyl_fddp_mean_s"),
                 None if peer else r["t_opt_mean_s"]]  # fmt: skip
        text = [f"{1e3 * x:7.3f}" if x is not None else "      -" for x in cells]
        ratio = r.get("ratios", {}).get("t_opt_to_crocoddyl_wall")
        lines.append(
            f"{r['label']:58} {1e3 * r['rms_error_m']:8.4f} {' '.join(text)} "
            + (f"{ratio:9.3f}" if ratio is not None else "")
        )
    lines.append(
        "RMS [mm]; wall: the peer's whole re-plan call, fddp: its FDDP call, t_opt: our "
        "whole plan call, means per re-plan [ms], medians over the repeats; ours/peer: "
        "t_opt / wall, median of the per-repeat ratios"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(parser, "peer_crocoddyl_scaling.json")
    parser.add_argument("--integrator", choices=INTEGRATORS, default="euler")
    parser.add_argument("--actuation", choices=ACTUATIONS, default="native")
    parser.add_argument("--threads", type=int, help="Crocoddyl's threads (default: its own)")
    args = parser.parse_args(argv)
    duration = CHAIN_RUN_S
    if args.quick:
        args.repeats, duration, args.max_links = 1, 0.3, 3
    load_kernels()
    peer_case, settings = crocoddyl_case_maker(args.integrator, args.actuation, args.threads)
    try:
        cases = scaling_cases(args.max_links, duration, peer_case)
    except PeerUnavailableError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    crocoddyl, pinocchio = installed_versions()
    doc = {
        "machine": {
            **machine_description(),
            "cpu": cpu_model(),
            "crocoddyl": crocoddyl,
            "pin": pinocchio,
        },
        "settings": {
            "duration_s": duration,
            "repeats": args.repeats,
            "plant": "RK4 1 ms",
            "ours": "vpc-multisegment H 0.4 s, K 16 (defaults otherwise)",
            "crocoddyl": {**settings.__dict__, "torque_limits": settings.torque_limits},
            "crocoddyl_note": "FDDP, warm start from the shifted previous plan, the plan's "
            "control of the node the time falls in, open loop; no state regularisation",
        },
        "reference_workload_before_s": reference_workload_s(),
    }
    run_repeats(cases, args.repeats)
    doc["scaling"] = scaling_rows(cases, "crocoddyl", CROCODDYL_RATIOS, "t_opt_mean_s")
    doc["reference_workload_after_s"] = reference_workload_s()
    write_json(args.json, doc)
    print(format_rows(doc["scaling"]))
    if args.plot is not None:
        plot_scaling([doc["scaling"]], args.plot)
        print(f"wrote {args.plot}")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
