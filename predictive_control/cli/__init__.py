"""The ``predictive-control`` command line: benchmark, track, replay, sweep, identify.

Every toolkit error (:class:`~predictive_control.errors.PredictiveControlError`) becomes a
one-line message on stderr and the exit code of its class (README, "Exit codes"); a
diverged run exits with 7, an interrupted one with 130. A value that begins with a minus
sign may follow its option as any other value does (``--q0 -1.57,0,0``, see
:mod:`.arguments`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..errors import PredictiveControlError, caused_by_interrupt
from .arguments import Parser, join_negative_values

EXIT_INTERRUPTED = 130


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with all subcommands."""
    from . import benchmark as benchmark_cmd
    from . import identify as identify_cmd
    from . import replay as replay_cmd
    from . import sweep as sweep_cmd
    from . import track as track_cmd

    parser = Parser(
        prog="predictive-control",
        description="Variational predictive trajectory tracking for underactuated arms "
        "with passive spring-damper joints.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    benchmark_cmd.add_parser(sub)
    track_cmd.add_parser(sub)
    replay_cmd.add_parser(sub)
    sweep_cmd.add_parser(sub)
    identify_cmd.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(join_negative_values(parser, sys.argv[1:] if argv is None else argv))
    try:
        return int(args.run(args) or 0)
    except PredictiveControlError as exc:
        print(f"predictive-control: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("predictive-control: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemError as exc:  # Ctrl-C inside a compiled kernel
        if not caused_by_interrupt(exc):
            raise
        print("predictive-control: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
