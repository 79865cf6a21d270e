"""How the toolkit's compiled loops are compiled (numba), in one place.

``cache=True``: the first call on a machine compiles (~40-50 s for all kernels), later
ones load the cache. ``nogil``: a kernel does not hold Python's lock. Each module with
kernels has a ``warm_up()`` that loads them; the application layer calls them before a
run (:func:`predictive_control.experiments.warmup.load_kernels`).
"""

from __future__ import annotations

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
