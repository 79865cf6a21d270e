"""The spring-damper actuation model compiled: Crocoddyl without a Python callback.

Crocoddyl calls an actuation model written in Python from C++ at every dynamics
evaluation (four per RK4 node and pass); Neither Crocoddyl nor Pinocchio has joint springs
or dampers of their own (Pinocchio's ABA ignores ``model.damping``). So the affine map
``tau = S u + A x + b`` of :class:`~.crocoddyl_problem.PassiveSpringDamperActuation` is
written once more in C++ (``native/spring_damper_actuation.cpp``, ~100 lines), as a
subclass of ``crocoddyl::ActuationModelAbstract`` bound with Boost.Python, and built on
first use against the installed Crocoddyl: its headers, ``libcrocoddyl`` and
``libboost_python`` ship in the ``crocoddyl`` wheel's ``cmeel.prefix``; the Eigen headers
in ``cmeel-eigen`` (part of the ``[peer]`` extra). The build takes a few seconds and is
cached by a hash of the source, the compiler and the Crocoddyl/Python versions.

Cache directory: ``$PREDICTIVE_CONTROL_CACHE`` or ``~/.cache/predictive-control``.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path
from types import ModuleType

import numpy as np

from ...model.robot import Robot
from .availability import PeerUnavailableError, installed_versions, require_crocoddyl

SOURCE = Path(__file__).with_name("native") / "spring_damper_actuation.cpp"
"""The C++ source of the compiled actuation model."""

_loaded: ModuleType | None = None


def cache_directory() -> Path:
    """Where built modules are kept (``$PREDICTIVE_CONTROL_CACHE`` or ~/.cache/...)."""
    root = os.environ.get("PREDICTIVE_CONTROL_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "predictive-control"


def _unavailable(reason: str) -> PeerUnavailableError:
    croc, pin = installed_versions()
    return PeerUnavailableError(
        f"the compiled spring-damper actuation cannot be built: {reason} "
        "(use actuation='python', or install a C++ compiler and cmeel-eigen)",
        crocoddyl_version=croc,
        pinocchio_version=pin,
    )


def _prefix(crocoddyl: ModuleType) -> Path:
    """The cmeel prefix holding Crocoddyl's headers and libraries."""
    path = Path(crocoddyl.__file__).resolve()
    for parent in path.parents:
        if (parent / "include" / "crocoddyl" / "core" / "actuation-base.hpp").is_file():
            return parent
    raise _unavailable(f"no Crocoddyl headers above {path}")


def _build_command(prefix: Path, output: Path, module_name: str, compiler: str) -> list[str]:
    eigen = prefix / "include" / "eigen3"
    if not (eigen / "Eigen" / "Core").is_file():
        raise _unavailable(f"no Eigen headers in {eigen} (pip install cmeel-eigen)")
    lib = prefix / "lib"
    boost_python = f"boost_python{sys.version_info.major}{sys.version_info.minor}"
    if not (lib / f"lib{boost_python}.so").exists():
        raise _unavailable(f"no lib{boost_python}.so in {lib}")
    return [
        compiler,
        "-O2",
        "-std=c++17",
        "-shared",
        "-fPIC",
        "-w",
        f"-DMODULE_NAME={module_name}",
        f"-I{prefix / 'include'}",
        f"-I{eigen}",
        f"-I{sysconfig.get_paths()['include']}",
        str(SOURCE),
        f"-L{lib}",
        "-lcrocoddyl",
        f"-l{boost_python}",
        f"-Wl,-rpath,{lib}",
        "-o",
        str(output),
    ]


def load_native_actuation() -> ModuleType:
    """Build (first time) and import the compiled module; cached per process and on disk.

    Raises:
        PeerUnavailableError: Crocoddyl is unusable, or the module cannot be built (no
            compiler, no Eigen headers, compiler error: its output is in the message).
    """
    global _loaded
    if _loaded is not None:
        return _loaded
    crocoddyl = require_crocoddyl()
    compiler = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++")
    if compiler is None:
        raise _unavailable("no C++ compiler on PATH (c++, g++ or $CXX)")
    prefix = _prefix(crocoddyl)
    key = hashlib.sha256()
    for part in (
        SOURCE.read_bytes(),
        compiler.encode(),
        str(prefix).encode(),
        str(getattr(crocoddyl, "__version__", "")).encode(),
        sys.version.encode(),
    ):
        key.update(part)
    module_name = f"_spring_damper_actuation_{key.hexdigest()[:12]}"
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    target = cache_directory() / f"{module_name}{suffix}"
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            built = Path(tmp) / target.name
            command = _build_command(prefix, built, module_name, compiler)
            done = subprocess.run(command, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                raise _unavailable(f"{compiler} failed:\n{done.stderr[-2000:]}")
            os.replace(built, target)  # atomic: a parallel build never sees half a file
    spec = importlib.util.spec_from_file_location(module_name, target)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    _loaded = module
    return module


def native_available() -> bool:
    """True when :func:`load_native_actuation` succeeds (builds the module if needed)."""
    try:
        load_native_actuation()
    except PeerUnavailableError:
        return False
    return True


def native_spring_damper_actuation(state, robot: Robot):
    """The compiled ``tau = H u + tau_passive(q, v)`` for a Crocoddyl state of ``robot``.

    Raises:
        PeerUnavailableError: The module cannot be built, or the robot has a
            non-Euclidean joint (nq != nv: the passive torque is not affine in x there).
    """
    if robot.nq != robot.nv:
        raise _unavailable(
            f"{robot.name} has nq = {robot.nq} != nv = {robot.nv} (continuous joints)"
        )
    module = load_native_actuation()
    S = np.array(robot.H, dtype=float)
    dK, dC = robot.passive_torque_derivatives()
    offset = robot.passive_torque(np.zeros(robot.nq), np.zeros(robot.nv))
    return module.SpringDamperActuation(
        state, S, np.linalg.pinv(S), np.hstack([dK, dC]), np.asarray(offset, dtype=float)
    )
