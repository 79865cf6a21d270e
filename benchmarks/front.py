"""The accuracy/speed front of ours against the Crocoddyl peer, measured in one process.

Runs our multi-segment controller over (H, K) and the Crocoddyl FDDP MPC over
{Euler, RK4} x {10 ms, 5 ms nodes} x {1, 3 iterations} x H {0.4, 0.8 s} (with the compiled
and the Python spring-damper actuation) on the 3DoF benchmark, same plant and cost,
interleaved and repeated; writes RMS / max error, J and mean / max solve time per
configuration, the ratios at equal or better accuracy, and the actuation callback's
share of a peer node, to JSON, and the front (RMS against mean solve time) as a PNG.

    python benchmarks/front.py --json docs/front.json --plot docs/figures/front.png
    python benchmarks/front.py --quick            # a short smoke run (seconds)

Needs the ``[peer]`` extra (and a C++ compiler for the compiled actuation).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from predictive_control.experiments.front import FrontConfig, quick_config
from predictive_control.experiments.front_report import run_and_write
from predictive_control.experiments.peers import PeerUnavailableError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None, help="write the rows here")
    parser.add_argument("--plot", type=Path, default=None, help="write the front PNG here")
    parser.add_argument("--quick", action="store_true", help="short smoke run")
    parser.add_argument("--repeats", type=int, default=None, help="interleaved repeats (3)")
    parser.add_argument("--duration", type=float, default=None, help="simulated time [s] (10)")
    parser.add_argument(
        "--actuation",
        choices=("native", "python", "both"),
        default=None,
        help="peer's spring-damper actuation model (default both; quick: python)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    config = quick_config() if args.quick else FrontConfig()
    changes = {}
    if args.repeats is not None:
        changes["repeats"] = args.repeats
    if args.duration is not None:
        changes["duration_s"] = args.duration
    if args.actuation is not None:
        changes["peer_actuations"] = (
            ("native", "python") if args.actuation == "both" else (args.actuation,)
        )
    if changes:
        from dataclasses import replace

        config = replace(config, **changes)
    try:
        run_and_write(config, args.json, args.plot, quiet=args.quiet, callback=not args.quick)
    except PeerUnavailableError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
