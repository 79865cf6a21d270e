"""How the toolkit's compiled loops are compiled (numba), and loaded before they are timed.

``cache=True``: the first call on a machine compiles (~40-50 s for all kernels), later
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
    time on a machine (~3 min for all on a 2-core machine, with one warning saying so);
    otherwise it returns at once."""
    global _loading
    pending = [name for name in _warm_ups if name not in _loaded]
    if not pending or _loading:
        return
    if any(_warm_ups[n][1] is not None and not _warm_ups[n][1]() for n in pending):
        _log.warning("compiling the toolkit's kernels for this machine (once, ~3 min)")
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
