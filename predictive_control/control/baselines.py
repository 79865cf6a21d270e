"""Computed-torque control with servo-constraints (Blajer & Kolodziejczyk), the baseline.

The output point P must follow r_P,d(t); with as many outputs as inputs the index-reduced
DAE of the servo-constraint is solved for (q'', tau) at every RK4 stage:

    [ M    -H ] [q'' ]   [ -h                                           ]
    [ J_P   0 ] [tau ] = [ a_d - Jdot_P q' + K_d (v_d - J_P q') + K_p (r_d - r_P) ]

* original: P is the TCP. Its internal dynamics are unstable for the 3DoF benchmark (the
  tip lies beyond link 3's centre of percussion), so the closed loop diverges (< 1 s);
* modified: P = G3, the centre of link 3, following the path G3 would have if the passive
  joint stayed relaxed while the TCP is on r_d(t) (two-link inverse kinematics with
  lengths 0.8 and 1.2 m on the same elbow branch). The error reported is the TCP's.
"""

from __future__ import annotations

import numpy as np

from ..errors import NumericalError, SettingsError
from ..model.dynamics import PartitionedDynamics
from ..task.trajectory import Trajectory
from .contract import ControllerBase


class ServoConstraintController(ControllerBase):
    """Computed-torque control with a servo-constraint on one output point.

    Args:
        dynamics: Partitioned dynamics of the robot.
        frame_id: Frame of the output point P.
        reference: r_P,d(t) on the axes of the task.
        gains: (K_p [1/s^2], K_d [1/s]) of the stabilisation.
        name: Method name in results.
    """

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        frame_id: int,
        reference: Trajectory,
        gains: tuple[float, float] = (400.0, 40.0),
        name: str = "ctc",
    ):
        self.dynamics = dynamics.create_data()  # its own workspace
        self.frame_id = frame_id
        self.reference = reference
        self.kp, self.kd = gains
        self.name = name
        self.axes = list(reference.axes)
        f, m = dynamics.nv, dynamics.n_inputs
        if len(self.axes) != m:
            raise SettingsError(
                "output", len(self.axes), f"the servo-constraint needs l = m = {m} outputs"
            )
        self._K = np.zeros((f + m, f + m))
        self._K[:f, f:] = -dynamics.robot.H

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        pass

    def update(self, t: float, q: np.ndarray, v: np.ndarray, acceleration) -> None:
        pass

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """tau from the index-reduced servo-constraint DAE [N m]."""
        dyn, f = self.dynamics, self.dynamics.nv
        p, J, drift = dyn.frame_kinematics(q, v, self.frame_id)
        p, J, drift = p[self.axes], J[self.axes], drift[self.axes]
        r_d, v_d, a_d = self.reference.evaluate(t)
        K = self._K.copy()
        K[:f, :f] = dyn.mass_matrix(q)
        K[f:, :f] = J
        rhs = np.concatenate(
            [
                -dyn.nonlinear_terms(q, v),
                a_d - drift + self.kd * (v_d - J @ v) + self.kp * (r_d - p),
            ]
        )
        try:
            sol = np.linalg.solve(K, rhs)
        except np.linalg.LinAlgError:
            raise NumericalError(
                "the servo-constraint DAE matrix is singular (output Jacobian lost rank)"
            ) from None
        return sol[f:]
