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

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import NumericalError, SettingsError
from ..experiments.benchmark_arms import Benchmark, two_link_ik
from ..model.dynamics import PartitionedDynamics
from ..model.robot import frame_index
from ..task.trajectory import Trajectory


@dataclass(frozen=True, eq=False)
class RelaxedPointPath(Trajectory):
    """Path of a point on the distal link of an equivalent two-link arm (spring relaxed).

    The arm with the passive joint locked at rest is a two-link arm with lengths
    (l1, l2); its tip follows ``tip``; the point lies ``d`` from the elbow on link 2.

    Attributes:
        tip: Reference of the tip r_d(t) (planar, 2 coordinates).
        l1: Proximal length [m].
        l2: Distal length, elbow to tip [m].
        d: Distance of the point from the elbow [m].
        elbow_sign: +1 or -1, the elbow branch.
    """

    tip: Trajectory
    l1: float = 0.8
    l2: float = 1.2
    d: float = 0.9
    elbow_sign: float = 1.0
    axes: tuple[int, ...] = field(init=False)
    duration_s: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "axes", tuple(self.tip.axes))
        object.__setattr__(self, "duration_s", self.tip.duration_s)

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, dr, ddr = self.tip.evaluate(t)
        out = np.zeros((3, t.size, 2))
        for i in range(t.size):
            q1, q2 = two_link_ik(r[i], self.l1, self.l2, self.elbow_sign)
            p1, p12 = q1, q1 + q2
            u1, u12 = (
                np.array([math.cos(p1), math.sin(p1)]),
                np.array([math.cos(p12), math.sin(p12)]),
            )
            n1, n12 = np.array([-u1[1], u1[0]]), np.array([-u12[1], u12[0]])
            J = np.column_stack([self.l1 * n1 + self.l2 * n12, self.l2 * n12])
            dth = np.linalg.solve(J, dr[i])
            w1, w12 = dth[0], dth[0] + dth[1]
            drift = -self.l1 * u1 * w1**2 - self.l2 * u12 * w12**2
            ddth = np.linalg.solve(J, ddr[i] - drift)
            a1, a12 = ddth[0], ddth[0] + ddth[1]
            out[0, i] = self.l1 * u1 + self.d * u12
            out[1, i] = self.l1 * n1 * w1 + self.d * n12 * w12
            out[2, i] = self.l1 * (n1 * a1 - u1 * w1**2) + self.d * (n12 * a12 - u12 * w12**2)
        return out[0], out[1], out[2]


class ServoConstraintController:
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
        self.dynamics = dynamics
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

    @property
    def section_times(self) -> list[float]:
        return []

    @property
    def solve_times(self) -> list[float]:
        return []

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


def original_ctc(dynamics: PartitionedDynamics, bench: Benchmark) -> ServoConstraintController:
    """The original servo-constraint CTC: the TCP itself is the output (unstable)."""
    return ServoConstraintController(
        dynamics, dynamics.robot.tcp_frame_id, bench.trajectory, name="ctc-original"
    )


def modified_ctc(dynamics: PartitionedDynamics, bench: Benchmark) -> ServoConstraintController:
    """The modified servo-constraint CTC of the 3DoF benchmark: output G3 (stable)."""
    if bench.arm != "3dof":
        raise SettingsError("arm", bench.arm, "the modified CTC is defined for the 3DoF arm")
    model = dynamics.model
    frame = frame_index(model, "link3_center")
    elbow = 1.0 if bench.q0[1] >= 0 else -1.0
    reference = RelaxedPointPath(bench.trajectory, 0.8, 1.2, 0.9, elbow)
    return ServoConstraintController(dynamics, frame, reference, name="ctc-modified")
