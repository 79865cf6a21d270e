"""The Crocoddyl peer on any robot and path: a :class:`TrackingProblem` in, a result out.

:func:`run_crocoddyl` is the peer's counterpart of :func:`~predictive_control.track`: the
same problem (robot with its passive joints and gravity, path, initial state), the same
plant (our RK4 simulator) and the same metrics, so its rows sit beside ours.

On spatial arms with gravity the peer runs with Crocoddyl's usual regularisation
(:data:`ARM_SETTINGS`): a state term towards the start posture at rest, and the torque
term taken relative to the gravity torque, ``|tau(x, u) - g(q)|^2``
(``ResidualModelControlGrav``) instead of ``|u|^2``. This is not our cost: ours
penalises the whole torque, gravity holding included, which lets the arm sag by a
fraction of a millimetre.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from ...errors import PathError, SettingsError
from ...sim.result import SimulationResult
from ...sim.simulator import SimulationSettings
from ..tracking import TrackingProblem
from .crocoddyl_mpc import CrocoddylMPC
from .crocoddyl_settings import CrocoddylMPCSettings

ARM_STATE_WEIGHT = 0.1
"""w_x of the state regularisation on the spatial arms [1/rad, 1/(rad/s)]: a cost of
0.01 |x - x_s|^2 per second beside 4e6 |E_r|^2. Measured (``benchmarks/peer_arms.py``,
RMS over the run, gravity-relative torque term): w_x = 0 lets the UR10's first plan whip
its wrist (joint speed > 100 rad/s at 0.05 s: diverged); w_x = 0.1 gives UR5 0.087 mm,
UR10 0.032 mm, Panda 0.017 mm; w_x = 1 gives 0.088 / 0.039 / 0.018 mm. With the plain
``|u|^2`` torque term (our cost) and w_x = 0.1 the arms sag under gravity: UR5 0.42 mm,
UR10 1.52 mm, Panda 0.60 mm (and with w_x = 0 the UR10 diverges)."""

ARM_SETTINGS = CrocoddylMPCSettings(
    terminal_weight_s=0.01, state_weight=ARM_STATE_WEIGHT, effort_residual="control-grav"
)
"""The peer's settings on real arms: the benchmark's cost (w_r = 2000 1/m, w_tau = 1,
H = 0.4 s, 40 RK4 nodes of 10 ms, one node of terminal weight, one FDDP iteration per
5 ms re-plan) with the state and gravity-control regularisation."""


def run_crocoddyl(
    problem: TrackingProblem,
    settings: CrocoddylMPCSettings = ARM_SETTINGS,
    *,
    duration_s: float | None = None,
    dt_s: float = 1e-3,
    progress: Callable[[float], None] | None = None,
) -> SimulationResult:
    """Simulate the Crocoddyl MPC peer on a tracking problem with our RK4 plant.

    Args:
        problem: Robot, path and initial state (:meth:`TrackingProblem.with_trajectory`).
        settings: The peer's settings (default :data:`ARM_SETTINGS`).
        duration_s: Simulated time [s]; default the path's duration + 2 s (as ``track``).
        dt_s: Plant RK4 step [s].
        progress: Callback with the simulated time.

    Returns:
        The closed-loop result; its meta has ``method = "crocoddyl-fddp"`` and the settings.

    Raises:
        PathError: The problem has no path.
        SettingsError: A bad duration, or torque limits of the wrong length.
        PeerUnavailableError: Crocoddyl is missing or unusable here.
    """
    if problem.trajectory is None:
        raise PathError("no path attached", hint="call with_trajectory(...) first")
    if not isinstance(settings, CrocoddylMPCSettings):
        raise SettingsError("settings", type(settings).__name__, "must be CrocoddylMPCSettings")
    duration = problem.trajectory.duration_s + 2.0 if duration_s is None else duration_s
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise SettingsError("duration_s", duration, "must be a positive number of seconds")
    controller = CrocoddylMPC(problem.robot, problem.trajectory, settings)
    return problem.simulate(
        controller, SimulationSettings(duration_s=duration, dt_s=dt_s), progress=progress
    )
