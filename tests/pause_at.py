"""Run the ``predictive-control`` command with a pause at a given simulated time.

Usage: ``python tests/pause_at.py T_S COMMAND [ARGS...]``.

The test-only slow-down hook of the Ctrl-C tests: the command runs as the console script
runs it (:func:`predictive_control.cli.main`), but the first time its progress callback
sees a simulated time of at least ``T_S`` it prints ``paused at t = ... s`` on stderr and
waits for a signal. A SIGINT then arrives while the run is under way on a machine of any
speed, and raises ``KeyboardInterrupt`` inside the simulation loop as a Ctrl-C at any step
would. No wall-clock sleep decides what the test sees.
"""

from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Callable, Iterator


def install(pause_at_s: float) -> None:
    """Wrap the command line's progress bar so that its callback pauses at ``pause_at_s``."""
    from predictive_control.cli import progress

    original = progress.progress_bar
    paused = False

    @contextlib.contextmanager
    def progress_bar(label: str, total_s: float, disable: bool = False) -> Iterator[Callable]:
        with original(label, total_s, disable=disable) as advance:

            def advance_then_pause(t: float) -> None:
                nonlocal paused
                advance(t)
                if not paused and t >= pause_at_s:
                    paused = True
                    print(f"paused at t = {t:.3f} s", file=sys.stderr, flush=True)
                    signal.pause()  # returns, or raises KeyboardInterrupt, on a signal

            yield advance_then_pause

    progress.progress_bar = progress_bar


if __name__ == "__main__":
    # Ctrl-C as at a terminal: a process started in the background by a non-interactive
    # shell (``cmd &``, ``nohup``, some CI runners) inherits SIGINT ignored, and Python
    # then installs no KeyboardInterrupt handler; the test's SIGINT would be lost and the
    # run stay paused until the test's timeout.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    install(float(sys.argv[1]))
    from predictive_control.cli import main

    sys.exit(main(sys.argv[2:]))
