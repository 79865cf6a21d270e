"""The path of a point on the distal link when a passive joint stays relaxed.

The modified servo-constraint baseline (Blajer & Kolodziejczyk) tracks not the TCP but a
point on link 3 whose path is known in advance: the path it has when the spring does not
deflect and the TCP is on r_d(t). With the passive joint at rest the arm is a planar
two-link arm, so the point follows from two-link inverse kinematics (:func:`two_link_ik`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import PathError
from .trajectory import Trajectory


def two_link_ik(
    target: np.ndarray, l1: float, l2: float, elbow_sign: float = 1.0
) -> tuple[float, float]:
    """Joint angles (q1, q2) [rad] of a planar two-link arm reaching ``target`` [m].

    Raises:
        PathError: The target is out of reach.
    """
    x, y = float(target[0]), float(target[1])
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if abs(c2) > 1:
        raise PathError(f"point ({x:.3f}, {y:.3f}) m is out of reach of the arm")
    q2 = elbow_sign * math.acos(c2)
    q1 = math.atan2(y, x) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    return q1, q2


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
