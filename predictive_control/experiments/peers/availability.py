"""Is the Crocoddyl peer usable here? Version checks and the lazy import.

Crocoddyl is an optional dependency (the ``[peer]`` extra). Its Python wheel links
against whatever ``libpinocchio`` is installed, without pinning it: crocoddyl 3.2.1 built
against pinocchio 4.0 loads next to pinocchio 4.1.0 but returns garbage and then segfaults.
:func:`require_crocoddyl` therefore checks the installed versions *before* importing
Crocoddyl and refuses a known-incompatible pair with :class:`PeerUnavailableError`.

Nothing in this module imports Crocoddyl at import time, so ``predictive_control.peers``
imports (and its errors can be raised and tested) on a machine without the extra.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import re
from types import ModuleType

from ...errors import PredictiveControlError

INSTALL_HINT = "install the [peer] extra: pip install 'predictive-control[peer]'"
"""How to get a working pair; the ``[peer]`` extra pins pin==4.0.0 and crocoddyl==3.2.1."""

TESTED_PAIRS = (("3.2.1", "4.0.0"),)
"""(crocoddyl, pinocchio) versions this peer has been run with."""


class PeerUnavailableError(PredictiveControlError):
    """The Crocoddyl peer cannot run: Crocoddyl missing or paired with a bad Pinocchio.

    Attributes:
        crocoddyl_version: Installed Crocoddyl version, or None when it is missing.
        pinocchio_version: Installed Pinocchio version.
    """

    exit_code = 10

    def __init__(
        self, reason: str, *, crocoddyl_version: str | None, pinocchio_version: str | None
    ):
        self.crocoddyl_version = crocoddyl_version
        self.pinocchio_version = pinocchio_version
        super().__init__(f"the Crocoddyl peer is unavailable: {reason}", INSTALL_HINT)


def _release(version: str) -> tuple[int, ...]:
    """The numeric release of a version string: "4.1.0" -> (4, 1, 0), "3.2.1rc1" -> (3, 2, 1)."""
    match = re.match(r"^\s*v?(\d+(?:\.\d+)*)", version)
    return tuple(int(p) for p in match.group(1).split(".")) if match else ()


def incompatibility(crocoddyl_version: str, pinocchio_version: str) -> str | None:
    """Why this (crocoddyl, pinocchio) pair must not be used, or None when it may be.

    The rule encodes what was measured: crocoddyl 3.2.x wheels are built against
    pinocchio 4.0, and pinocchio 4.1.0 under them returns garbage, then segfaults.
    Newer Pinocchio minor releases are refused too (same ABI risk, not tested).

    Args:
        crocoddyl_version: e.g. "3.2.1".
        pinocchio_version: e.g. "4.1.0".
    """
    croc, pin = _release(crocoddyl_version), _release(pinocchio_version)
    if croc[:2] == (3, 2) and pin[:2] >= (4, 1):
        return (
            f"crocoddyl {crocoddyl_version} is built against pinocchio 4.0 and returns "
            f"garbage, then segfaults, with pinocchio {pinocchio_version}; "
            "use pin==4.0.0 in a separate virtual environment"
        )
    return None


def _installed_version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def installed_versions() -> tuple[str | None, str | None]:
    """(crocoddyl, pinocchio) versions from the package metadata, without importing them.

    Pinocchio's version comes from the imported module when the metadata is missing (e.g.
    a source or conda install); Crocoddyl's stays None then and is read after import.
    """
    croc = _installed_version("crocoddyl")
    pin = _installed_version("pin")
    if pin is None:
        import pinocchio

        pin = getattr(pinocchio, "__version__", None)
    return croc, pin


def require_crocoddyl() -> ModuleType:
    """Import and return ``crocoddyl`` after checking that it can work with Pinocchio.

    Raises:
        PeerUnavailableError: Crocoddyl is not importable, or the installed
            (crocoddyl, pinocchio) pair is known to be incompatible.
    """
    croc_version, pin_version = installed_versions()
    if croc_version is not None and pin_version is not None:
        reason = incompatibility(croc_version, pin_version)
        if reason is not None:
            raise PeerUnavailableError(
                reason, crocoddyl_version=croc_version, pinocchio_version=pin_version
            )
    try:
        crocoddyl = importlib.import_module("crocoddyl")
    except ImportError as exc:
        raise PeerUnavailableError(
            f"crocoddyl cannot be imported ({exc})",
            crocoddyl_version=None,
            pinocchio_version=pin_version,
        ) from None
    if croc_version is None:  # no metadata: check the imported module's own version
        croc_version = getattr(crocoddyl, "__version__", None)
        reason = incompatibility(croc_version or "", pin_version or "")
        if reason is not None:
            raise PeerUnavailableError(
                reason, crocoddyl_version=croc_version, pinocchio_version=pin_version
            )
    return crocoddyl


def crocoddyl_available() -> bool:
    """True when :func:`require_crocoddyl` would succeed (imports Crocoddyl if so)."""
    try:
        require_crocoddyl()
    except PeerUnavailableError:
        return False
    return True
