"""Reproduce the paper's Table 6: stable ranges of w_r, Delta t_a and Delta t_e (3DoF arm).

The paper (Sec. 3.5) varies one setting of its controller at a time, the others at their
Table 3 values, and reports the first and last stable simulation. Here each edge is found
by bisection on the paper's grid (increment 100 1/m or 0.01 s) from the Table 3 value
towards the paper's first unstable value; when that value is still stable for us, the
search moves outward, doubling the distance, until it finds instability or a limit. A
coarse grid over the stable range gives the figures (paper Figs. 11-17).

Unstable means: the simulator stopped the run (non-finite state, |q'| > 100 rad/s,
|E_r| > 5 m, |tau| > 1e6 N m) or max |E_r| over the 10 s run exceeds 0.5 m
(:mod:`predictive_control.sweeps.stability`). Every run is appended to
``<out>/table6.csv``; running the script again resumes and reuses the finished runs.

    python examples/table6.py --workers 2          # 10 s runs: 10-40 min on 2 cores
    python examples/table6.py --quick --no-viz     # a few 0.3 s runs (the test suite)
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from predictive_control.experiments.sweeps import (
    DEFAULT_MAX_ERROR_M,
    BracketError,
    Execution,
    StabilityCriterion,
    SweepBase,
    find_boundary,
    parse_parameter,
    run_sweep,
    write_sweep_plots,
)


@dataclass(frozen=True)
class SimulationSet:
    """One row of Table 6.

    Attributes:
        label: The paper's set number.
        parameter: Swept setting.
        unit: Its unit.
        start: A stable value on the paper's grid where both searches start (Table 3).
        increment: The paper's increment, our resolution.
        paper: The paper's (unstable, first stable, last stable); None where it has "-".
        lower_probe: First value tried below ``start`` (the paper's unstable one); None:
            no lower search (the paper found no lower edge).
        upper_probe: First value tried above ``start`` (the paper's last stable + 1 step).
        limits: Range the outward search stays in.
        figure_grid: Coarse grid over the stable range for the figures.
    """

    label: str
    parameter: str
    unit: str
    start: float
    increment: float
    paper: tuple[float | None, float, float]
    lower_probe: float | None
    upper_probe: float
    limits: tuple[float, float]
    figure_grid: str


SETS = (
    SimulationSet("I.", "w_r", "1/m", 2000, 100, (600, 700, 3600), 600, 3700, (100, 60000),
                  "700:3700:300"),
    SimulationSet("II.", "dt_apply_s", "s", 0.01, 0.01, (None, 0.01, 0.15), None, 0.16,
                  (0.01, 0.4), "0.01:0.16:0.03"),
    SimulationSet("III.", "horizon_s", "s", 0.4, 0.01, (0.31, 0.32, 0.45), 0.31, 0.46,
                  (0.01, 2.0), "0.32:0.46:0.02"),
)  # fmt: skip
"""The paper's simulation sets (Table 6; dt_a <= dt_e = 0.4 s bounds set II)."""


def find_edge(s: SimulationSet, probe: float, base, table, execution, expansions: int):
    """(stable, unstable) values at the edge beyond ``probe``, or (last stable, None)."""
    start, anchor = s.start, s.start
    lo, hi = s.limits
    for _ in range(expansions + 1):
        try:
            edge = find_boundary(s.parameter, start, probe, s.increment, base, table, execution)
            return edge.stable_value, edge.unstable_value
        except BracketError as exc:
            if exc.name != "unstable":
                raise
        if probe in (lo, hi):
            break
        steps = round((probe - anchor) / s.increment)
        start, probe = probe, anchor + 2 * steps * s.increment
        probe = round(min(max(probe, lo), hi), 10)
    return probe, None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("table6-out"), help="output folder")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes")
    parser.add_argument("--scheduler", help="Dask scheduler address instead of local workers")
    parser.add_argument("--max-error", type=float, default=DEFAULT_MAX_ERROR_M,
                        help="max |E_r| [m] above which a run counts as unstable")  # fmt: skip
    parser.add_argument("--quick", action="store_true", help="0.3 s runs, tiny grids")
    parser.add_argument("--no-viz", action="store_true", help="no figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    args = parser.parse_args(argv)

    # Step 1: what to run; the quick variant only exercises the machinery.
    duration = 0.3 if args.quick else None
    base = SweepBase(arm="3dof", method="vpc-paper", duration_s=duration)
    criterion = StabilityCriterion(args.max_error)
    table = args.out / "table6.csv"
    execution = Execution(
        workers=0 if args.quick else args.workers,
        scheduler=args.scheduler,
        criterion=criterion,
        save_runs=None if args.no_viz else args.out / "runs",
        progress=not args.quiet,
    )
    expansions = 1 if args.quick else 6

    # Step 2: each set's edges by bisection, then its coarse grid for the figures.
    found = {}
    for s in SETS:
        lower = (
            find_edge(s, s.lower_probe, base, table, execution, expansions)
            if s.lower_probe is not None
            else None
        )
        upper = find_edge(s, s.upper_probe, base, table, execution, expansions)
        print(f"set {s.label} {s.parameter}: lower edge {lower}, upper edge {upper}", flush=True)
        spec = s.figure_grid
        if args.quick:
            spec = f"{s.start},{s.upper_probe}"
        report = run_sweep(base, [parse_parameter(f"{s.parameter}={spec}")], table, execution)
        found[s.parameter] = (lower, upper, report.rows)
        if not args.no_viz:
            figures = args.out / "figures"
            write_sweep_plots(report.rows, [s.parameter], figures, execution.save_runs)

    # Step 3: the table beside the paper's.
    print(format_table(found, duration or 10.0, criterion))
    print(f"runs: {table}" + ("" if args.no_viz else f"; figures: {args.out / 'figures'}"))
    return 0


def format_table(found: dict, duration_s: float, criterion: StabilityCriterion) -> str:
    """Table 6 with our edges beside the paper's and the differences ours - paper."""

    def num(x) -> str:
        return f"{'-':>8}" if x is None else f"{x:8g}"

    lines = [
        f"Table 6, 3DoF arm, vpc-paper, others at Table 3, {duration_s:g} s runs",
        f"stability: {criterion.describe()}",
        f"{'set':5}{'parameter':16}|{'paper: unstable':>16}{'first':>8}{'incr':>8}{'last':>8}"
        f" |{'ours: unstable':>15}{'first':>8}{'last':>8}{'unstable':>9}"
        f" | ours - paper: first, last",
    ]
    for s in SETS:
        lower, upper, rows = found[s.parameter]
        p_unstable, p_first, p_last = s.paper
        if lower is None:  # not searched: the lowest stable value simulated
            first, below = min(r[s.parameter] for r in rows if r["stable"]), None
        else:
            first, below = lower
        last, above = upper
        diff = [
            "-" if a is None or b is None else f"{a - b:+g}" + ("" if found_it else " (bound)")
            for a, b, found_it in (
                (first, p_first, lower is None or below is not None),
                (last, p_last, above is not None),
            )
        ]
        first_txt = f"<={first:g}".rjust(8) if lower and below is None else num(first)
        last_txt = f">={last:g}".rjust(8) if above is None else num(last)
        lines.append(
            f"{s.label:5}{s.parameter + ' [' + s.unit + ']':16}|{num(p_unstable):>16}"
            f"{num(p_first)}{num(s.increment)}{num(p_last)} |{num(below):>15}{first_txt}"
            f"{last_txt}{num(above):>9} | {diff[0]}, {diff[1]}"
        )
        bad = [r[s.parameter] for r in rows if not r["stable"] and first <= r[s.parameter] <= last]
        if bad:
            lines.append(f"     note: unstable grid values inside our range: {bad}")
    lines.append(
        "first/last: first and last stable value; unstable: the neighbouring unstable value "
        "(on set II the lower end is the paper's first simulation, not searched)."
    )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
