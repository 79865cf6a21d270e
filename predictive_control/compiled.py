"""How the toolkit's compiled loops are compiled (numba), in one place.

``cache=True``: the first call on a machine compiles (~40-50 s for all kernels), later
ones load the cache. ``nogil``: a kernel does not hold Python's lock. :func:`load_kernels`
does all of it at once, before a run.
"""

from __future__ import annotations

import logging

import numba as nb

FAST_MATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
"""LLVM fast-math flags: reassociation and fused multiply-adds let the small loops
vectorise; "nnan" and "ninf" stay off, so the finiteness checks remain valid."""

jit = nb.njit(cache=True, nogil=True, fastmath=FAST_MATH)
"""Decorator of every compiled function of the toolkit."""

_log = logging.getLogger(__name__)
_checked = False


def warn_if_compiling() -> None:
    """Log once per process that the kernels are compiled now, when numba's cache does
    not hold them yet (a new machine or a new version: ~45 s, once)."""
    global _checked
    if _checked:
        return
    _checked = True
    from .solvers.kernels import compiled_here

    if not compiled_here():
        _log.warning("compiling the toolkit's kernels for this machine (once, ~45 s)")


def load_kernels() -> None:
    """Load every compiled function of the toolkit, compiling it the first time on a
    machine (~40 s): plan one section of each controller on the bundled 3DoF arm and
    evaluate the plan the ways a run does.

    The command line calls it before a run starts. A function compiled inside a run would
    count in that run's first solve time, and numba's compiler can swallow a Ctrl-C that
    arrives during compilation (in llvmlite's callbacks), so that the run would go on.
    """
    import numpy as np

    from .control.multisegment import MultiSegmentController
    from .control.predictive import VariationalPredictiveController
    from .experiments.benchmark_arms import load_benchmark
    from .model.dynamics import PartitionedDynamics
    from .solvers.kernels import balance
    from .task.tracking_task import TrackingTask

    warn_if_compiling()
    bench = load_benchmark("3dof")  # its half circle compiles the reference sampler
    dynamics, task = PartitionedDynamics(bench.robot), TrackingTask(bench.trajectory)
    v = np.zeros(dynamics.nv)
    for controller in (
        VariationalPredictiveController(dynamics, task),  # the stacked Pinocchio pass
        MultiSegmentController(dynamics, task),  # section kernels, in-segment states
    ):
        controller.reset(0.0, bench.q0, v)
    balance(np.eye(3))  # the numpy reference path's balancing
