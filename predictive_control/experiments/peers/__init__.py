"""Peer controllers from other optimal-control stacks, run on our benchmark.

* :class:`CrocoddylMPC`: receding-horizon FDDP (Crocoddyl) with the same cost, horizon and
  re-planning interval as our controllers (optional ``[peer]`` extra).

Importing this package never imports Crocoddyl; constructing a peer does, after checking
that the installed Crocoddyl/Pinocchio pair is usable (:class:`PeerUnavailableError`).
"""

from .availability import PeerUnavailableError, crocoddyl_available, require_crocoddyl
from .crocoddyl_mpc import CrocoddylMPC, shift_guess
from .crocoddyl_settings import ACTUATIONS, INTEGRATORS, CrocoddylMPCSettings

__all__ = [
    "ACTUATIONS",
    "INTEGRATORS",
    "CrocoddylMPC",
    "CrocoddylMPCSettings",
    "PeerUnavailableError",
    "crocoddyl_available",
    "require_crocoddyl",
    "shift_guess",
]
