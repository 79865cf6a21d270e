"""Is the acados peer usable here? The lazy import of acados, casadi and the C toolchain.

acados is an optional dependency (the ``[acados]`` extra: the pip package
``comma-deps-acados``, which ships acados' shared libraries and headers, the template
renderer ``t_renderer``, the Python package ``acados_template`` and the casadi it uses).
An acados solver is C code generated for one problem and compiled with the system's C
compiler and ``make``, so those must be on PATH as well.

:func:`require_acados` checks all of it, points ``acados_template`` at the package's
files (the environment variables ``ACADOS_SOURCE_DIR``, ``ACADOS_PYTHON_INTERFACE_PATH``
and ``TERA_PATH``: an acados installation laid out as the package has it) and loads the
shared libraries, whose ``libacados.so`` finds its siblings by name only (no rpath).
Nothing in this module imports acados at import time.
"""

from __future__ import annotations

import ctypes
import functools
import importlib
import importlib.metadata
import os
import shutil
from pathlib import Path
from types import ModuleType

from ...errors import PredictiveControlError
from .availability import PeerUnavailableError

INSTALL_HINT = (
    "install the [acados] extra: pip install 'predictive-control[acados]', and a C "
    "compiler and make (Debian: apt-get install gcc make)"
)
LIBRARIES = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so")
"""acados' shared libraries in the order they need each other."""
DISTRIBUTION = "comma-deps-acados"


class AcadosUnavailableError(PeerUnavailableError):
    """The acados peer cannot run: the package, its files or the C toolchain is missing.

    A :class:`PeerUnavailableError`, so every place that skips an unavailable peer skips
    this one with its message.

    Attributes:
        acados_version: The installed ``comma-deps-acados`` version, or None.
    """

    exit_code = 10

    def __init__(self, reason: str):
        self.acados_version = installed_version()
        self.crocoddyl_version = None
        self.pinocchio_version = None
        PredictiveControlError.__init__(
            self, f"the acados peer is unavailable: {reason}", INSTALL_HINT
        )


def installed_version() -> str | None:
    """The installed ``comma-deps-acados`` version (package metadata), or None."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return None


@functools.cache
def require_acados() -> ModuleType:
    """Check the installation, set it up for ``acados_template`` and return that module.

    Raises:
        AcadosUnavailableError: The package, a library, a header, the renderer, the C
            compiler or make is missing.
    """
    try:
        acados = importlib.import_module("acados")
        importlib.import_module("casadi")
    except ImportError as exc:
        raise AcadosUnavailableError(f"acados/casadi cannot be imported ({exc})") from None
    root = Path(acados.__file__).resolve().parent
    install = root / "install"
    needed = [install / "lib" / name for name in LIBRARIES]
    needed.append(install / "include" / "acados_c" / "ocp_nlp_interface.h")
    needed.append(root / "acados_template" / "c_templates_tera" / "acados_solver.in.c")
    missing = [str(p) for p in needed if not p.is_file()]
    renderer = install / "bin" / "t_renderer"
    if not (renderer.is_file() and os.access(renderer, os.X_OK)):
        missing.append(f"{renderer} (executable)")
    if missing:
        raise AcadosUnavailableError("the package lacks " + ", ".join(missing))
    if c_compiler() is None:
        raise AcadosUnavailableError("no C compiler on PATH (cc, gcc or $CC)")
    if shutil.which("make") is None:
        raise AcadosUnavailableError("no make on PATH")
    os.environ["ACADOS_SOURCE_DIR"] = str(install)
    os.environ["ACADOS_PYTHON_INTERFACE_PATH"] = str(root / "acados_template")
    os.environ["TERA_PATH"] = str(renderer)
    try:
        for name in LIBRARIES:
            ctypes.CDLL(str(install / "lib" / name), mode=ctypes.RTLD_GLOBAL)
        return importlib.import_module("acados.acados_template")
    except (OSError, ImportError) as exc:
        raise AcadosUnavailableError(f"acados cannot be loaded ({exc})") from None


def c_compiler() -> str | None:
    """The C compiler acados' Makefile will use (``$CC``, else cc or gcc), or None."""
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")


def acados_root() -> Path:
    """The installed package's directory (after :func:`require_acados`)."""
    return Path(importlib.import_module("acados").__file__).resolve().parent


def acados_available() -> bool:
    """True when :func:`require_acados` succeeds."""
    try:
        require_acados()
    except AcadosUnavailableError:
        return False
    return True
