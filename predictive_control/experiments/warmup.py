"""Every compiled kernel of the toolkit loaded before a run.

A kernel compiled inside a run would count in that run's first solve time, and numba's
compiler can swallow a Ctrl-C that arrives during compilation (in llvmlite's callbacks),
so that the run would go on. :func:`load_kernels` imports every module with kernels and
loads them all (:func:`predictive_control.compiled.load_kernels`); the command line calls
it before a run starts, the test suite once in a session fixture, :func:`track` and every
sweep worker (process pool, Dask, this process) before its run. The controllers'
constructors and ``simulate`` load the kernels they use themselves, so a program that runs
its own loop gets no loading in its first solve either.
"""

from __future__ import annotations

from .. import compiled
from ..control import observer
from ..model import dynamics, stacked_model
from ..problem import linearisation
from ..sim import step_kernels
from ..solvers import compiled as solver_kernels
from ..solvers import multisegment_plan, one_linearisation
from ..solvers.compiled import dichotomy as dichotomy_kernels
from ..task import trajectory

KERNEL_MODULES = (
    trajectory,
    dynamics,
    stacked_model,
    linearisation,
    solver_kernels,
    dichotomy_kernels,
    multisegment_plan,
    one_linearisation,
    step_kernels,
    observer,
)
"""Every module with compiled kernels, each with its ``warm_up()`` (registered at import;
the compiled dichotomy's by :mod:`predictive_control.solvers.compiled`)."""


def load_kernels() -> None:
    """Load every compiled function of the toolkit, compiling it the first time on a
    machine (~2-3 min, with one warning); later calls in the same process do nothing."""
    compiled.load_kernels()


def kernels_loaded() -> bool:
    """Whether every module's kernels are loaded in this process."""
    return {m.__name__ for m in KERNEL_MODULES} <= compiled.loaded_modules()
