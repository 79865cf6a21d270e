"""An acados OCP solver generated, compiled and cached on first use; one re-plan per call.

:func:`load_solver` looks the problem up by its hash (:func:`.acados_problem.ocp_key`) in
``<cache>/acados/<key>`` (the cache directory is ``$PREDICTIVE_CONTROL_CACHE`` or
``~/.cache/predictive-control``). When it is missing, acados renders its C templates and
casadi generates the model's functions (x', y and their derivatives) into a temporary
directory beside it, ``make`` compiles them with the system's C compiler into one shared
library, and the directory is renamed into place (atomic: a parallel run never sees half a
build). Compiling takes seconds (the time is returned); later runs load the library.

:class:`CompiledSolver` runs a re-plan through a small C helper
(``native/acados_replan.c``, built once per acados install beside the solvers): initial
state, references, warm start, the SQP-RTI iterations and the plan read back in one call,
where acados' ctypes wrapper would cost ~9 us per field and node.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from .acados_availability import AcadosUnavailableError, acados_root, c_compiler, require_acados
from .acados_problem import OcpDescription
from .native_actuation import cache_directory

REPLAN_SOURCE = Path(__file__).with_name("native") / "acados_replan.c"
"""The C helper of one re-plan."""
JSON_NAME = "acados_ocp.json"
CODE_DIR = "c_generated_code"

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def acados_cache_directory() -> Path:
    """Where the compiled acados solvers are kept."""
    return cache_directory() / "acados"


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence file descriptor 1: acados prints (also from its renderer, a subprocess)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def load_solver(
    description: OcpDescription, label: str, notify: Callable[[str], None] | None = None
) -> tuple[CompiledSolver, float | None]:
    """The compiled solver of a problem, built on first use.

    Args:
        description: The problem (:func:`~.acados_problem.describe_ocp`).
        label: What it is, for the note (e.g. "planar_3dof, erk 40 x 10 ms").
        notify: Called with a one-line note before and after a compilation.

    Returns:
        (solver, seconds spent compiling, or None when it was loaded from the cache).

    Raises:
        AcadosUnavailableError: acados is unusable, or generating or compiling failed
            (the compiler's last output lines are in the message).
    """
    template = require_acados()
    directory = acados_cache_directory() / description.key
    compile_s = None
    if not (directory / JSON_NAME).is_file():
        if notify is not None:
            notify(f"acados compiles its solver for {label} on first use into {directory}")
        start = time.perf_counter()
        _build(description, directory, template)
        compile_s = time.perf_counter() - start
        if notify is not None:
            notify(f"acados solver for {label} compiled in {compile_s:.1f} s (cached)")
    with _quiet_stdout():
        solver = template.AcadosOcpSolver(
            description.ocp,
            json_file=str(directory / JSON_NAME),
            build=False,
            generate=False,
            verbose=False,
        )
    return CompiledSolver(solver, description), compile_s


def _build(description: OcpDescription, directory: Path, template) -> None:
    """Generate and compile the solver in a temporary directory, then rename it."""
    directory.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=directory.name[:16] + ".", dir=directory.parent))
    try:
        ocp = description.ocp
        ocp.code_export_directory = str(tmp / CODE_DIR)
        cwd = os.getcwd()
        try:
            with _quiet_stdout():
                template.AcadosOcpSolver.generate(ocp, json_file=str(tmp / JSON_NAME))
        except Exception as exc:  # acados raises bare Exceptions
            raise AcadosUnavailableError(f"acados could not generate the solver: {exc}") from None
        finally:
            os.chdir(cwd)  # (acados' renderer changes directories)
        done = subprocess.run(
            ["make", "ocp_shared_lib"], cwd=tmp / CODE_DIR, capture_output=True, text=True
        )
        if done.returncode != 0:
            raise AcadosUnavailableError(
                f"compiling the acados solver failed (make ocp_shared_lib in {tmp / CODE_DIR}):\n"
                + (done.stderr or done.stdout)[-2000:]
            )
        final = directory / CODE_DIR
        doc = json.loads((tmp / JSON_NAME).read_text())
        doc["code_export_directory"] = str(final)
        (tmp / JSON_NAME).write_text(json.dumps(doc))
        try:
            os.replace(tmp, directory)
        except OSError:  # another process finished the same build first
            if not (directory / JSON_NAME).is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


_replan: ctypes.CDLL | None = None


def replan_library() -> ctypes.CDLL:
    """The compiled re-plan helper (built on first use, cached by its source's hash)."""
    global _replan
    if _replan is not None:
        return _replan
    require_acados()
    root = acados_root() / "install"
    key = hashlib.sha256(REPLAN_SOURCE.read_bytes() + str(root).encode()).hexdigest()[:16]
    target = acados_cache_directory() / f"libpc_acados_replan_{key}.so"
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        include = root / "include"
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            built = Path(tmp) / target.name
            command = [
                c_compiler(), "-O2", "-shared", "-fPIC", "-std=c99",
                f"-I{include}", f"-I{include / 'blasfeo' / 'include'}",
                f"-I{include / 'hpipm' / 'include'}", str(REPLAN_SOURCE),
                f"-L{root / 'lib'}", "-lacados", f"-Wl,-rpath,{root / 'lib'}", "-o", str(built),
            ]  # fmt: skip
            done = subprocess.run(command, capture_output=True, text=True)
            if done.returncode != 0:
                raise AcadosUnavailableError(f"the re-plan helper failed to build:\n{done.stderr}")
            os.replace(built, target)
    library = ctypes.CDLL(str(target))
    function = library.pc_acados_replan
    function.argtypes = (
        [ctypes.c_void_p] * 5
        + [ctypes.c_int] * 4
        + [_DOUBLE_P] * 5
        + [
            ctypes.c_int,
            _DOUBLE_P,
        ]
    )
    function.restype = ctypes.c_int
    _replan = library
    return library


class CompiledSolver:
    """A loaded acados solver and its re-plan call.

    Args:
        solver: acados' ``AcadosOcpSolver`` (kept alive here; its memory is the plan's).
        description: The problem it was built from.

    Attributes:
        solver: The ``AcadosOcpSolver`` (its ``get``/``set`` for tests and inspection).
    """

    def __init__(self, solver, description: OcpDescription):
        self.solver = solver
        self.description = description
        self.n_nodes = solver.N
        self.nx, self.nu = description.nx, description.nu
        self.ny = description.layout.size
        self._call = replan_library().pc_acados_replan
        self._pointers = (
            solver.nlp_config,
            solver.nlp_dims,
            solver.nlp_in,
            solver.nlp_out,
            solver.nlp_solver,
        )
        self._time = ctypes.c_double(0.0)

    def replan(
        self,
        x0: np.ndarray,
        xs: np.ndarray,
        us: np.ndarray,
        yref: np.ndarray,
        yref_e: np.ndarray,
        iterations: int,
    ) -> tuple[int, float]:
        """Solve from x0 with the guess (xs, us) and references; xs, us become the plan.

        Args:
            x0: Initial state, shape (nx,).
            xs: Guess of the node states, shape (N+1, nx), C-contiguous float; overwritten
                with the plan's.
            us: Guess of the controls, shape (N, nu), likewise.
            yref: References of stages 0..N-1, shape (N, ny).
            yref_e: Terminal reference, shape (l,).
            iterations: SQP-RTI iterations.

        Returns:
            (acados status of the last iteration, acados' ``time_tot`` summed [s]).
        """
        status = self._call(
            *self._pointers,
            self.n_nodes,
            self.nx,
            self.nu,
            self.ny,
            _pointer(x0),
            _pointer(xs),
            _pointer(us),
            _pointer(yref),
            _pointer(yref_e),
            int(iterations),
            ctypes.byref(self._time),
        )
        return int(status), float(self._time.value)


def _pointer(array: np.ndarray):
    if not (array.dtype == np.float64 and array.flags["C_CONTIGUOUS"]):
        raise TypeError("the re-plan arrays must be C-contiguous float64")
    return array.ctypes.data_as(_DOUBLE_P)
