"""How the toolkit's compiled loops are compiled (numba), and loaded before they are timed.

``cache=True``: the first call on a machine compiles (~2-3 min for all kernels), later
ones load the cache. numba invalidates a function's cache when the function's own file
changes, but not when a kernel it calls, in another file, does: after such an edit a
caller would run its stale compiled copy of the callee (seen when the Euler-Lagrange build
changed and the section kernel, whose file did not, kept the old one). So the caches live
in a directory named by a digest of every kernel module's source
(:func:`kernel_cache_dir`): any kernel's change compiles all of them afresh.
``nogil``: a kernel does not hold Python's lock. Each module with
kernels has a ``warm_up()`` that calls them on small arguments of a run's types, and
registers it here at import (:func:`register_warm_up`). :func:`load_kernels` runs every
registered warm-up once per process: the controllers' constructors, ``simulate`` and the
command line call it, so that no solve time holds the loading and a Ctrl-C never lands in
the compiler.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numba as nb

PACKAGE_ROOT = Path(__file__).resolve().parent
"""The package's directory (its kernel modules are found below it)."""


KERNEL_MARKERS = (b"@jit", b"import jit")
"""Text that marks a module with compiled functions (decorated, or wrapped by a call)."""
_RELATIVE_IMPORT = re.compile(rb"^\s*from (\.+)([\w.]*) import", re.MULTILINE)


def kernel_sources_digest(root: Path = PACKAGE_ROOT) -> str:
    """A digest of every Python file below ``root`` with compiled functions
    (:data:`KERNEL_MARKERS`) and of the package's modules they import (a constant a kernel
    reads, e.g. ``KKT_GROWTH_MAX``, is compiled into it), with their paths: 16 hex
    digits."""
    files = {}
    for path in root.rglob("*.py"):
        text = path.read_bytes()
        if any(marker in text for marker in KERNEL_MARKERS):
            files[path] = text
            for dots, name in _RELATIVE_IMPORT.findall(text):
                base = path.parent
                for _ in range(len(dots) - 1):
                    base = base.parent
                target = base.joinpath(*name.decode().split(".")) if name else base
                for candidate in (target.with_suffix(".py"), target / "__init__.py"):
                    if candidate.is_file() and root in candidate.parents:
                        files.setdefault(candidate, candidate.read_bytes())
    digest = hashlib.sha256()
    for path in sorted(files):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + files[path])
    return digest.hexdigest()[:16]


def kernel_cache_dir(root: Path = PACKAGE_ROOT) -> Path:
    """Where numba keeps the kernels: ``$NUMBA_CACHE_DIR`` (or ``$PREDICTIVE_CONTROL_CACHE``
    or ``~/.cache/predictive-control``, then ``numba``), then the sources' digest."""
    base = os.environ.get("NUMBA_CACHE_DIR")
    if not base:
        home = (
            os.environ.get("PREDICTIVE_CONTROL_CACHE")
            or Path.home() / ".cache" / "predictive-control"
        )
        base = Path(home) / "numba"
    return Path(base) / kernel_sources_digest(root)


def _use_kernel_cache_dir() -> None:
    """Point numba's cache at :func:`kernel_cache_dir` before any kernel is decorated
    (numba picks a function's cache directory when it is decorated); where it cannot be
    made, numba keeps its default (beside the sources)."""
    try:
        path = kernel_cache_dir()
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    nb.config.CACHE_DIR = str(path)


_use_kernel_cache_dir()

FAST_MATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
"""LLVM fast-math flags: reassociation and fused multiply-adds let the small loops
vectorise; "nnan" and "ninf" stay off, so the finiteness checks remain valid."""

jit = nb.njit(cache=True, nogil=True, fastmath=FAST_MATH)
"""Decorator of every compiled function of the toolkit (but those of :data:`jit_exact`)."""

jit_exact = nb.njit(cache=True, nogil=True)
"""Decorator of the compiled functions that must round as numpy does, operation by
operation (no fast-math: no reassociation, no fused multiply-adds), e.g. the plant's
RK4 arithmetic, which reproduces the numpy integrator bit for bit."""

BACKGROUND_WARM_UPS = (
    "predictive_control.solvers.compiled.dichotomy",
    "predictive_control.task.trajectory",
    "predictive_control.model.dynamics",
    "predictive_control.model.stacked_model",
    "predictive_control.problem.linearisation",
    "predictive_control.sim.step_kernels",
    "predictive_control.control.observer",
    "predictive_control.solvers.one_linearisation",
)
"""The warm-ups a second process compiles, in this order, on a cold cache while this one
compiles the others (the multi-segment section kernels, the longest). The one-linearisation
section comes last: it calls most of the section kernels, and by the time the worker
reaches it this process has compiled many of them into the cache, which the worker loads
(measured cold on 2 cores: 128 and 139 s against 198 and 202 s with it in this process).
Every kernel is still loaded in this process afterwards: from the cache the worker wrote,
or, if it failed, compiled here; a plan never depends on which process compiled it."""

SERIAL_COMPILE_ENV = "PREDICTIVE_CONTROL_SERIAL_COMPILE"
"""Set (to anything) to compile every kernel in the loading process; the worker has it set."""

_WORKER_CODE = (
    "import importlib, sys\n"
    "sys.path.insert(0, sys.argv[1])\n"
    "from predictive_control import compiled\n"
    "for name in sys.argv[2:]:\n"
    "    importlib.import_module(name)\n"
    "compiled.run_warm_ups(sys.argv[2:])\n"
)
"""The worker's program: argv[1] the directory this process imported the package from,
first on the worker's path. Without it ``python -c`` imports the package from its working
directory first: run from a source checkout beside an installed package (CI's pytest in
the repository), the worker compiled the checkout's copy, whose numba cache entries are
filed under other paths, and this process compiled everything again (258 s against 172 s
cold)."""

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


def run_warm_ups(names: list[str]) -> None:
    """Run the registered warm-ups ``names`` in this process (the background worker's
    job; their modules imported first), without marking them loaded."""
    for name in names:
        _warm_ups[name][0]()


def _usable_cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _start_worker(names: list[str]) -> subprocess.Popen | None:
    """A Python process that compiles the warm-ups ``names`` into the kernel cache, or None
    where none can be started (then this process compiles them)."""
    env = dict(os.environ, **{SERIAL_COMPILE_ENV: "1"})
    try:
        return subprocess.Popen(
            [sys.executable, "-c", _WORKER_CODE, str(PACKAGE_ROOT.parent), *names],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError as exc:
        _log.debug("no background compile: %s", exc)
        return None


def load_kernels() -> None:
    """Load every registered kernel not loaded yet in this process, compiling it the first
    time on a machine (~4 min for all on a 2-core machine in one process, 2-2.5 min with
    the second process of :data:`BACKGROUND_WARM_UPS`; one warning says so); otherwise it
    returns at once."""
    global _loading
    pending = [name for name in _warm_ups if name not in _loaded]
    if not pending or _loading:
        return
    cold = any(_warm_ups[n][1] is not None and not _warm_ups[n][1]() for n in pending)
    worker, deferred = None, []
    if cold:
        _log.warning("compiling the toolkit's kernels for this machine (once, 2-4 min)")
        if not os.environ.get(SERIAL_COMPILE_ENV) and _usable_cpus() >= 2:
            deferred = [n for n in BACKGROUND_WARM_UPS if n in pending]
            worker = _start_worker(deferred) if deferred else None
            if worker is None:
                deferred = []
    _loading = True
    try:
        for name in pending:
            if name not in deferred:
                _warm_ups[name][0]()
                _loaded.add(name)
        if worker is not None and worker.wait() != 0:
            _log.debug("the background compile exited with %s", worker.returncode)
        for name in deferred:  # from the worker's cache, or compiled here if it failed
            _warm_ups[name][0]()
            _loaded.add(name)
    finally:
        _loading = False
        if worker is not None and worker.poll() is None:  # interrupted: stop the worker
            worker.kill()
            worker.wait()


def loaded_modules() -> frozenset[str]:
    """The modules whose kernels :func:`load_kernels` has loaded in this process."""
    return frozenset(_loaded)


__all__ = [
    "BACKGROUND_WARM_UPS",
    "jit",
    "jit_exact",
    "load_kernels",
    "loaded_modules",
    "register_warm_up",
    "run_warm_ups",
]
