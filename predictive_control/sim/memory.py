"""The memory a closed-loop run keeps, checked against the machine before the run starts.

A run logs one row per plant step (time, q, q', q'', tau, the TCP, the reference) and
splits the log into its series at the end, so its peak memory grows linearly with
duration / step. ``--hold 1e6`` at a 1 ms step would ask for ~127 GiB; it is refused
before anything is allocated, with the longest duration that fits.
"""

from __future__ import annotations

import math
import os

from ..errors import SettingsError

SAFE_MEMORY_FRACTION = 0.5
"""Largest share of the available memory one run's result may take (the rest is for the
controller, the plots and the other programs on the machine)."""
BYTES_PER_VALUE = 8
"""float64."""


def result_bytes(n_steps: int, nq: int, nv: int, m: int, outputs: int) -> int:
    """Peak bytes of a run's logged series.

    The log (q, q', q'', tau, TCP: nq + 2 nv + m + 3 columns) and its split copies, the
    time and the reference (``outputs`` columns) and its output copy, for ``n_steps + 1``
    rows.
    """
    columns = 1 + 2 * (nq + 2 * nv + m + 3) + 2 * outputs
    return BYTES_PER_VALUE * (n_steps + 1) * columns


def available_memory_bytes() -> int | None:
    """The memory available to a new allocation [bytes] (Linux's MemAvailable), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def check_result_memory(
    duration_s: float,
    dt_s: float,
    nq: int,
    nv: int,
    m: int,
    outputs: int,
    available: int | None = None,
) -> None:
    """Refuse a run whose result would not fit in :data:`SAFE_MEMORY_FRACTION` of memory.

    Args:
        duration_s: Simulated time [s].
        dt_s: Plant step [s].
        nq, nv, m, outputs: Sizes of q, q', tau and the reference.
        available: Available memory [bytes]; default :func:`available_memory_bytes`.

    Raises:
        SettingsError: The estimate exceeds the bound; the message gives the estimate and
            the longest duration that fits.
    """
    n_steps = int(round(duration_s / dt_s))
    needed = result_bytes(n_steps, nq, nv, m, outputs)
    available = available_memory_bytes() if available is None else available
    if available is None:
        return
    budget = SAFE_MEMORY_FRACTION * available
    if needed <= budget:
        return
    per_second = result_bytes(int(round(1.0 / dt_s)), nq, nv, m, outputs)
    longest = math.floor(budget / per_second)
    raise SettingsError(
        "duration_s",
        duration_s,
        f"a run of {duration_s:g} s at a {1e3 * dt_s:g} ms step keeps {n_steps + 1:.3g} "
        f"samples, about {needed / 2**30:.3g} GiB, more than {SAFE_MEMORY_FRACTION:.0%} of "
        f"the {available / 2**30:.3g} GiB available; the longest run that fits is about "
        f"{longest:g} s (a shorter duration / --hold, or a longer --dt with fewer samples)",
    )


__all__ = ["SAFE_MEMORY_FRACTION", "available_memory_bytes", "check_result_memory", "result_bytes"]
