"""Ours at acados' accuracy on the scaling study's chains: per chain, our fastest
configuration at least as accurate as acados 40 x 10 ms, and its time against acados'
(issue 22's chain floor: ours / acados time <= 1.0 at no worse RMS, at every f).

``peer_acados.py --scaling`` compares one configuration of ours (H 0.4 s / K 16, the
compiled section solver) with acados on every chain; from f = 7 on that one is 40-110x
more accurate than acados and 4-8.5x slower. Here each chain (the same problems, path,
2.5 s closed loop and plant as ``scaling_study.py``) runs acados 40 x 10 ms and 20 x 10
ms (:data:`ACADOS_GRID`) beside a small grid of ours (:data:`GRID`: the default with the
segments' reference fitted by a parabola or by a line, and the dichotomy section solver
with one to four long segments, which the chains' fast modes do not break); every repeat
runs every (chain, controller) once, in turn, and a time is the median over the repeats
of a run's mean re-plan call (our t_opt, acados' whole call). The pick per chain and
acados configuration: our ok configuration with RMS <= acados' and the smallest median
t_opt; its ratio ours / acados is the median of the per-repeat ratios.

    python benchmarks/chain_front_acados.py --repeats 3 --json docs/chain_front_acados.json

Needs the ``[acados]`` extra (and a C compiler and make).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from peer_acados import ACADOS_RATIOS, AcadosCase, _acados
from scaling_study import CHAIN_RUN_S, OURS, Case, chain_problem, ratios, run_repeats

from predictive_control import MultiSegmentSettings
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.peers import PeerUnavailableError
from predictive_control.experiments.peers.acados_tracking import (
    free_dynamics_rate,
    node_integrator,
)
from predictive_control.experiments.warmup import load_kernels
from predictive_control.problem.basis import TimeBasis
from predictive_control.sim.result import write_json

GRID = (
    ("compiled", 0.4, 16, 2),
    ("compiled", 0.4, 16, 1),
    ("dichotomy", 0.4, 4, 2),
    ("dichotomy", 0.4, 2, 2),
    ("dichotomy", 0.2, 2, 2),
    ("dichotomy", 0.3, 1, 2),
    ("dichotomy", 0.2, 1, 2),
)
"""Our configurations: (section solver, H [s], K, the order of the segments' reference
fit: 2 the default parabola, 1 a straight line); the first is the scaling study's."""
ACADOS_GRID = ((0.4, 0.01), (0.2, 0.01))
"""acados' configurations: (H [s], node duration [s]); the first is the scaling study's
(40 x 10 ms), the second its nodes over our picks' shortest horizon (20 x 10 ms)."""


def acados_case(name: str, problem, horizon_s: float, node_dt_s: float) -> Case:
    """acados on one chain: RK4 nodes, or IRK where the chain is too fast for them
    (``node_integrator``), as the scaling study's."""
    integrator = node_integrator(problem.robot, problem.q0, node_dt_s)
    info = {"robot": name, "f": problem.robot.nv, "m": problem.robot.n_actuators,
            "integrator": integrator, "acados_horizon_s": horizon_s,
            "acados_node_dt_s": node_dt_s,
            "free_dynamics_rate": free_dynamics_rate(problem.robot, problem.q0)}  # fmt: skip
    make, settings = _acados(horizon_s, node_dt_s, integrator=integrator)
    label = f"{name} acados {integrator} {settings.n_nodes} x {node_dt_s * 1e3:g} ms"
    return AcadosCase(label, "acados", problem, make, CHAIN_RUN_S, info)


def ours_case(name: str, problem, solver: str, horizon_s: float, segments: int, order: int,
              info) -> Case:  # fmt: skip
    """One configuration of ours on one chain."""
    settings = MultiSegmentSettings(
        horizon_s=horizon_s, segments=segments, segment_solver=solver,
        basis=TimeBasis(order=order),
    )  # fmt: skip

    def make(problem):
        return registry.make_controller(OURS, problem, settings)

    fit = "" if order == 2 else f", poly{order}"
    label = f"{name} ours {solver} H {horizon_s:g} / K {segments}{fit}"
    extra = {"segment_solver": solver, "horizon_s": horizon_s, "segments": segments,
             "basis_order": order}  # fmt: skip
    return Case(label, "ours", problem, make, CHAIN_RUN_S, {**info, **extra})


def pick(peer: Case, ours: list[Case]) -> dict:
    """The chain's pick (module docstring): the fastest of ours at acados' accuracy, or
    None; with every ok configuration's RMS, time and ratios."""
    row = {"acados_status": peer.first["status"], "acados_rms_m": peer.first["rms_error_m"]}
    candidates = []
    for case in ours:
        if case.first["status"] != "ok":
            continue
        entry = {
            "label": case.label,
            "rms_m": case.first["rms_error_m"],
            "t_opt_mean_s": statistics.median(r["t_opt_mean_s"] for r in case.runs),
            **ratios(case, peer, "acados", ACADOS_RATIOS),
        }
        candidates.append(entry)
    row["ok"] = candidates
    accurate = [c for c in candidates if peer.first["status"] != "ok"
                or c["rms_m"] <= peer.first["rms_error_m"]]  # fmt: skip
    row["pick"] = min(accurate, key=lambda c: c["t_opt_mean_s"]) if accurate else None
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=Path("chain_front_acados.json"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--links", type=int, nargs="+", default=list(range(4, 13)),
                        help="chain lengths f")  # fmt: skip
    args = parser.parse_args(argv)
    load_kernels()
    directory = Path(tempfile.mkdtemp())
    chains = []
    try:
        for n in args.links:
            name = f"chain f={n}"
            problem = chain_problem(n, directory)
            peers = [acados_case(name, problem, *point) for point in ACADOS_GRID]
            info = {k: v for k, v in peers[0].info.items() if not k.startswith("acados_")}
            ours = [ours_case(name, problem, *point, info) for point in GRID]
            chains.append((name, peers, ours))
    except PeerUnavailableError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    cases = [case for _, peers, ours in chains for case in (*peers, *ours)]
    run_repeats(cases, args.repeats)
    rows = []
    for name, peers, ours in chains:
        for peer in peers:
            rows.append({"chain": name, "acados": peer.label.split(" acados ")[1],
                         **peer.info, **pick(peer, ours),
                         "acados_t_opt_mean_s": statistics.median(
                             r["t_opt_mean_s"] for r in peer.runs)})  # fmt: skip
    doc = {
        "machine": machine_description(),
        "repeats": args.repeats,
        "grid": [list(point) for point in GRID],
        "acados_grid": [list(point) for point in ACADOS_GRID],
        "rows": rows,
        "cases": [case.summary() for case in cases],
    }
    write_json(args.json, doc)
    print(f"{'chain':12} {'acados':18} {'RMS':>7} {'wall':>7}   "
          "pick of ours (RMS, t_opt, ours / acados)")  # fmt: skip
    for row in rows:
        acados = (f"{row['acados']:18} {1e3 * row['acados_rms_m']:7.3f} "
                  f"{1e3 * row['acados_t_opt_mean_s']:7.3f}")  # fmt: skip
        if row["acados_status"] != "ok":
            acados = f"{row['acados']:18} {row['acados_status']:>15}"
        best = row["pick"]
        if best is None:
            text = "none at acados' accuracy"
        else:
            ratio = best.get("t_opt_to_acados_wall", float("nan"))
            text = (f"{best['label'].split(' ours ')[1]}: {1e3 * best['rms_m']:.3f} mm, "
                    f"{1e3 * best['t_opt_mean_s']:.3f} ms, {ratio:.2f}")  # fmt: skip
        print(f"{row['chain']:12} {acados}   {text}")
    print("RMS [mm], times: mean re-plan call [ms], medians over the repeats")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
