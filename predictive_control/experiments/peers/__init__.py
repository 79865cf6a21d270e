"""Peer controllers from other optimal-control stacks, run on our benchmark.

* :class:`CrocoddylMPC`: receding-horizon FDDP (Crocoddyl) with the same cost, horizon and
  re-planning interval as our controllers (optional ``[peer]`` extra).
* :class:`AcadosMPC`: receding-horizon SQP-RTI (acados, HPIPM) with the same cost terms,
  horizon, terminal weight and torque limits (optional ``[acados]`` extra; its solver is
  generated and compiled on first use and cached).

Importing this package imports neither Crocoddyl nor acados; constructing a peer does,
after checking that it is usable (:class:`PeerUnavailableError`, of which
:class:`AcadosUnavailableError` is one).
"""

from .acados_availability import AcadosUnavailableError, acados_available, require_acados
from .acados_mpc import AcadosMPC
from .acados_settings import AcadosMPCSettings
from .availability import PeerUnavailableError, crocoddyl_available, require_crocoddyl
from .crocoddyl_mpc import CrocoddylMPC
from .crocoddyl_settings import ACTUATIONS, INTEGRATORS, CrocoddylMPCSettings
from .warm_start import shift_guess

__all__ = [
    "ACTUATIONS",
    "INTEGRATORS",
    "AcadosMPC",
    "AcadosMPCSettings",
    "AcadosUnavailableError",
    "CrocoddylMPC",
    "CrocoddylMPCSettings",
    "PeerUnavailableError",
    "acados_available",
    "crocoddyl_available",
    "require_acados",
    "require_crocoddyl",
    "shift_guess",
]
