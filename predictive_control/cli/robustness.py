"""``predictive-control benchmark --robustness``: the model-error / noise table."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

from ..errors import SettingsError
from ..experiments.benchmark import BenchmarkConfig, machine_description
from ..experiments.robustness import (
    ROBUSTNESS_METHODS,
    format_robustness,
    peer_skip_note,
    robustness_rows,
)
from ..experiments.warmup import load_kernels
from ..sim.result import write_json
from .progress import progress_bar


def run_robustness(args: argparse.Namespace, config: BenchmarkConfig) -> int:
    """Run the table's cases; exit 0, or 130 when interrupted (finished rows printed)."""
    if not config.plant.scale.is_identity or config.noise.active:
        raise SettingsError(
            "--robustness",
            "with --plant-scale/--noise-q/--noise-v",
            "the table sets the model error and the noise itself; drop those options",
        )
    methods = tuple(m for m in (args.method or ROBUSTNESS_METHODS) if m in ROBUSTNESS_METHODS)
    if not methods:
        raise SettingsError("--method", args.method, f"--robustness runs {ROBUSTNESS_METHODS}")
    if not args.arm:
        config = replace(config, arms=("3dof",))
    note = peer_skip_note()
    if note is not None:
        print(f"peer crocoddyl-fddp left out: {note}", file=sys.stderr)
    rows, interrupted = [], False

    def progress_factory(label: str):
        return progress_bar(label, config.simulation.duration_s, disable=args.quiet)

    try:
        load_kernels()
        for row, _ in robustness_rows(
            config, methods, peer=note is None, progress_factory=progress_factory
        ):
            rows.append(row)
            _write_json(args, config, rows, interrupted=False)
    except KeyboardInterrupt:
        interrupted = True
        _write_json(args, config, rows, interrupted=True)
    print(format_robustness(rows, config.plant.engine))
    if args.json is not None:
        print(f"rows written to {args.json}")
    if interrupted:
        print("interrupted: the finished rows are kept", file=sys.stderr)
        return 130
    return 0


def _write_json(
    args: argparse.Namespace, config: BenchmarkConfig, rows: list, interrupted: bool
) -> None:
    if args.json is None:
        return
    doc = {
        "machine": machine_description(config.plant),
        "plant": config.plant.describe(),
        "rows": rows,
        "interrupted": interrupted,
    }
    write_json(args.json, doc)
