"""``predictive-control benchmark``: the paper's benchmarks, our methods, the table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..experiments.benchmark import (
    METHODS,
    BenchmarkConfig,
    benchmark_row,
    cases,
    format_table,
    machine_description,
    run_case,
)
from ..experiments.benchmark_arms import ARMS
from ..experiments.warmup import load_kernels
from ..sim.result import write_json
from .options import (
    add_controller_options,
    add_plant_options,
    controller_settings,
    noise_settings,
    plant_spec,
    simulation_settings,
)
from .progress import progress_bar


def add_parser(sub) -> None:
    p = sub.add_parser(
        "benchmark",
        help="run the 3DoF and 4DoF benchmarks and print the results table",
        description="Simulate the paper's benchmark arms with the paper's predictive "
        "controller, the multi-segment controller and the servo-constraint baselines; "
        "print RMS/max tracking error, torques, solve times and the paper's values.",
    )
    p.add_argument("--arm", action="append", choices=ARMS, help="arm (repeatable; default both)")
    p.add_argument(
        "--method", action="append", choices=METHODS, help="method (repeatable; default all)"
    )
    p.add_argument("--json", type=Path, help="write the rows as JSON to this file")
    p.add_argument("--plots", type=Path, help="write error/torque/path plots (PNG) here")
    p.add_argument(
        "--peer",
        choices=("crocoddyl", "acados"),
        action="append",
        help="add rows of a peer controller: crocoddyl (the [peer] extra) or acados (the "
        "[acados] extra; its solver is compiled on first use and cached)",
    )
    p.add_argument(
        "--peer-terminal-weight",
        type=float,
        default=None,
        help="peer's terminal tracking weight as a duration [s]; default: the "
        "multi-segment controller's terminal_weight_s (0.01 s = one node, the same cost)",
    )
    p.add_argument(
        "--front",
        action="store_true",
        help="with --peer: the accuracy/speed front of ours and the peers over their "
        "configurations, in one process (--json, --plots DIR for front.png)",
    )
    p.add_argument(
        "--front-repeats", type=int, default=3, help="interleaved repeats of the front (3)"
    )
    p.add_argument(
        "--variant",
        choices=("ccw", "cw"),
        default="ccw",
        help="benchmark variant (docs/benchmark-spec.md)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument(
        "--robustness",
        action="store_true",
        help="the table of both predictive controllers (and the Crocoddyl peer where it "
        "is installed) under model error and measurement noise, on the --plant engine "
        "(default arm: 3dof)",
    )
    p.add_argument(
        "--suite",
        choices=("paper", "arms", "limited", "flexible"),
        default="paper",
        help="paper: the 3DoF/4DoF benchmark (default); arms: UR5, UR10 and Panda from "
        "example-robot-data with gravity; limited: the 3DoF arm at 33 / 26 N m over "
        "horizons of 0.4-1.2 s (with --peer crocoddyl: Box-FDDP beside it; with --peer "
        "acados: acados with hard bounds); flexible: the bundled flexible-link arm on a 10 cm "
        "half circle, damped as in its file and lightly",
    )
    add_controller_options(p)
    add_plant_options(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the cases; exit 0, or 130 when interrupted (the finished rows are kept)."""
    chosen = controller_settings(args)
    paper, multi = chosen["vpc-paper"], chosen["vpc-multisegment"]
    config = BenchmarkConfig(
        arms=tuple(args.arm or ARMS),
        methods=tuple(args.method or METHODS),
        paper=paper,
        multisegment=multi,
        simulation=simulation_settings(args, 10.0),
        variant=args.variant,
        plant=plant_spec(args),
        noise=noise_settings(args),
    )
    if args.suite != "paper":
        from .suite import run_suite

        return run_suite(args)
    if args.front:
        return run_front_command(args, config)
    if args.robustness:
        from .robustness import run_robustness

        return run_robustness(args, config)
    rows, results = [], {}
    interrupted = False

    def save_rows() -> None:
        if args.json is None:
            return
        machine = machine_description(config.plant)
        write_json(args.json, {"machine": machine, "rows": rows, "interrupted": interrupted})

    todo = list(cases(config))
    peers = args.peer or []
    try:
        load_kernels()  # here, not inside the first run (see there)
        for arm, method in todo:
            with progress_bar(f"{arm} {method}", 10.0, disable=args.quiet) as progress:
                result = run_case(arm, method, config, progress)
            row = benchmark_row(result)
            rows.append(row)
            results[(arm, method)] = result
            interrupted = result.status == "interrupted"
            save_rows()
            if interrupted:
                break
        if not interrupted:
            for peer in peers:
                from .peer import peer_rows

                for row, result in peer_rows(
                    peer, config, quiet=args.quiet, terminal_weight_s=args.peer_terminal_weight
                ):
                    rows.append(row)
                    if result is not None:
                        results[(row["arm"], row["method"])] = result
                    save_rows()
    except KeyboardInterrupt:  # outside a simulation: loading an arm, a peer's set-up
        interrupted = True
        save_rows()
    print(format_table(rows))
    if peers:
        from .peer import peer_ratios

        for line in peer_ratios(rows):
            print(line)
    if args.plots is not None and results and not interrupted:
        from ..viz import plots

        args.plots.mkdir(parents=True, exist_ok=True)
        for arm in config.arms:
            mine = {m: r for (a, m), r in results.items() if a == arm and r.t.size > 1}
            if mine:
                written = plots.write_standard_plots(mine, args.plots / arm)
                print(f"plots: {', '.join(str(p) for p in written)}")
    if args.json is not None:
        print(f"rows written to {args.json}")
    if interrupted:
        print("interrupted: the finished rows are kept", file=sys.stderr)
        return 130
    return 0


def run_front_command(args: argparse.Namespace, config: BenchmarkConfig) -> int:
    """``benchmark --peer crocoddyl|acados --front``: the front on the first arm (default
    3DoF) against the peers named."""
    from ..errors import SettingsError
    from ..experiments.front import FrontConfig
    from ..experiments.front_report import run_and_write
    from .peer import note, require_peer

    peers = tuple(dict.fromkeys(args.peer or []))
    if not peers:
        raise SettingsError("--front", True, "needs --peer crocoddyl and/or --peer acados")
    for peer in peers:
        require_peer(peer)  # a missing peer is an error here, before the front starts
    front = FrontConfig(
        arm=config.arms[0],
        multisegment=config.multisegment,
        repeats=args.front_repeats,
        peers=peers,
    )
    load_kernels()
    plot = None if args.plots is None else args.plots / "front.png"
    try:
        run_and_write(front, args.json, plot, quiet=args.quiet, notify=note)
    except KeyboardInterrupt:
        print("interrupted: the front was not finished", file=sys.stderr)
        return 130
    return 0
