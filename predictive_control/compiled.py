"""How the toolkit's compiled loops are compiled (numba), and loaded before they are timed.

``cache=True``: the first call on a machine compiles (~40-50 s for all kernels), later
ones load the cache. ``nogil``: a kernel does not hold Python's lock. Each module with
kernels has a ``warm_up()`` that calls them on small arguments of a run's types, and
registers it here at import (:func:`register_warm_up`). :func:`load_kernels` runs every
registered warm-up once per process: the controllers' constructors, ``simulate`` and the
command line call it, so that no solve time holds the loading and a Ctrl-C never lands in
the compiler.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numba as nb

FAST_MATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
"""LLVM fast-math flags: reassociation and fused multiply-adds let the small loops
vectorise; "nnan" and "ninf" stay off, so the finiteness checks remain valid."""

jit = nb.njit(cache=True, nogil=True, fastmath=FAST_MATH)
"""Decorator of every compiled function of the toolkit (but those of :data:`jit_exact`)."""

jit_exact = nb.njit(cache=True, nogil=True)
"""Decorator of the compiled functions that must round as numpy does, operation by
operation (no fast-math: no reassociation, no fused multiply-adds), e.g. the plant's
RK4 arithmetic, which reproduces the numpy integrator bit for bit."""

_log = logging.getLogger("predictive_control.compiled")
_warm_ups: dict[str, tuple[Callable[[], None], Callable[[], bool] | None]] = {}
_loaded: set[str] = set()
_loading = False


def register_warm_up(
    module: str, warm_up: Callable[[], None], cached: Callable[[], bool] | None = None
) -> None:
    """Register a module's ``warm_up`` (called at the module's import).

    Args:
        module: The module's ``__name__``.
        warm_up: Calls the module's kernels on small arguments of a run's types.
        cached: Whether numba's cache holds them already (for the note on compiling).
    """
    _warm_ups[module] = (warm_up, cached)


def load_kernels() -> None:
    """Load every registered kernel not loaded yet in this process, compiling it the first
    time on a machine (~45 s for all, with one warning saying so); otherwise it returns at
    once."""
    global _loading
    pending = [name for name in _warm_ups if name not in _loaded]
    if not pending or _loading:
        return
    if any(_warm_ups[n][1] is not None and not _warm_ups[n][1]() for n in pending):
        _log.warning("compiling the toolkit's kernels for this machine (once, ~45 s)")
    _loading = True
    try:
        for name in pending:
            _warm_ups[name][0]()
            _loaded.add(name)
    finally:
        _loading = False


def loaded_modules() -> frozenset[str]:
    """The modules whose kernels :func:`load_kernels` has loaded in this process."""
    return frozenset(_loaded)


__all__ = ["jit", "jit_exact", "load_kernels", "loaded_modules", "register_warm_up"]
