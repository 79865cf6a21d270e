"""Reproduce the paper's Figs. 7-10: tracking error and torques against time.

3DoF arm: the paper's predictive method, the modified servo-constraint CTC of Blajer &
Kolodziejczyk and our multi-segment controller, overlaid; 4DoF arm: the predictive
methods. Writes ``fig7_error_3dof.png``, ``fig8_error_4dof.png``, ``fig9_torque_3dof.png``,
``fig10_torque_4dof.png`` and the TCP paths; prints the RMS / max errors.

    python examples/paper_figures.py --out figures
    python examples/paper_figures.py --duration 1 --out /tmp/quick   # a quick look
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from predictive_control.experiments.benchmark import BenchmarkConfig, run_case
from predictive_control.sim.simulator import SimulationSettings
from predictive_control.viz import plots

CASES = {
    "3dof": ("vpc-paper", "ctc-modified", "vpc-multisegment"),
    "4dof": ("vpc-paper", "vpc-multisegment"),
}
FIGURES = {
    "3dof": ("fig7_error_3dof", "fig9_torque_3dof"),
    "4dof": ("fig8_error_4dof", "fig10_torque_4dof"),
}


def main(argv: list[str] | None = None) -> list[Path]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("figures"), help="output directory")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--arm", choices=sorted(CASES), action="append", help="arm(s)")
    args = parser.parse_args(argv)
    config = replace(BenchmarkConfig(), simulation=SimulationSettings(duration_s=args.duration))
    written: list[Path] = []
    for arm in args.arm or sorted(CASES):
        results = {}
        for method in CASES[arm]:
            result = run_case(arm, method, config, duration_s=args.duration)
            results[method] = result
            print(
                f"{arm} {method:17}: RMS {1000 * result.rms_error():6.2f} mm, "
                f"max {1000 * result.max_error():6.2f} mm ({result.status})"
            )
        err_name, tau_name = FIGURES[arm]
        written.append(plots.plot_tracking_error(results, args.out / f"{err_name}.png"))
        written.append(plots.plot_torques(results, args.out / f"{tau_name}.png"))
        written.append(plots.plot_tcp_path(results, args.out / f"path_{arm}.png"))
    for path in written:
        print(f"wrote {path}")
    return written


if __name__ == "__main__":
    main()
