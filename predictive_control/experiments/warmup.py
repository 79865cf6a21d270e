"""Loading the compiled kernels before a run (the application layer's job).

A kernel compiled inside a run would count in that run's first solve time, and numba's
compiler can swallow a Ctrl-C that arrives during compilation (in llvmlite's callbacks),
so that the run would go on. The command line therefore calls :func:`load_kernels` before
a run starts (and the test suite once, in a session fixture); :func:`track` calls it, and
so does every sweep worker (process pool, Dask, this process) before its run
(``sweeps.execution.execute_run``). The controllers themselves do no hidden work: a
program that builds a controller and runs its own loop (:func:`simulate`,
``TrackingProblem.simulate``, ``benchmark.run_case``) calls :func:`load_kernels` first,
or its first solve time includes the loading.
"""

from __future__ import annotations

import logging

from ..control import observer
from ..model import dynamics, stacked_model
from ..problem import linearisation
from ..sim import step_kernels
from ..solvers import compiled as solver_kernels
from ..solvers import multisegment_plan, one_linearisation
from ..task import trajectory

_log = logging.getLogger(__name__)
_loaded = False

KERNEL_MODULES = (
    trajectory,
    dynamics,
    stacked_model,
    linearisation,
    solver_kernels,
    multisegment_plan,
    one_linearisation,
    step_kernels,
    observer,
)
"""Every module with compiled kernels, each with its ``warm_up()``."""


def load_kernels() -> None:
    """Load every compiled function of the toolkit, compiling it the first time on a
    machine (~40 s, with one warning); later calls in the same process do nothing."""
    global _loaded
    if _loaded:
        return
    if not solver_kernels.compiled_here():
        _log.warning("compiling the toolkit's kernels for this machine (once, ~45 s)")
    for module in KERNEL_MODULES:
        module.warm_up()
    _loaded = True


def kernels_loaded() -> bool:
    """Whether :func:`load_kernels` has run in this process."""
    return _loaded
