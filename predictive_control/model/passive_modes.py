"""The passive joints' own modes: how fast a spring-damper chain moves with the motors held.

With the actuated joints held still, the passive coordinates u obey
``M_uu u'' = -K u - C u'`` (the passive block of the mass matrix M of Eq. (1), the spring
and damper matrices of the passive joints). Its eigenvalues are those of the companion
matrix ``[[0, I], [-M_uu^-1 K, -M_uu^-1 C]]``. A stiff spring or a damper on a light link
gives a fast mode (an overdamped joint relaxes at about c / m_uu); no cost weight of the
controller changes it, so a message about a fast mode has to say where it comes from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .robot import Robot


@dataclass(frozen=True)
class PassiveMode:
    """The fastest mode of the passive joints with the motors held.

    Attributes:
        rate: Its eigenvalue modulus [1/s] (0 without passive joints).
        joint: The passive joint that dominates it (largest share of the eigenvector).
        damping_rate: c_i (M_uu^-1)_ii of that joint [1/s]: its damper on the inertia it
            sees with the other passive joints free (c / m for a single joint, the
            overdamped mode's rate).
        stiffness_rate: sqrt(k_i (M_uu^-1)_ii) of that joint [1/s], its spring's frequency
            on the same inertia.
    """

    rate: float
    joint: str
    damping_rate: float
    stiffness_rate: float

    def describe(self) -> str:
        """e.g. ``the passive joint J5 (damper on the inertia it moves: c / m = 3000 1/s,
        spring: sqrt(k / m) = 280 1/s)``."""
        return (
            f"the passive joint {self.joint} (damper on the inertia it moves: c / m = "
            f"{self.damping_rate:.0f} 1/s, spring: sqrt(k / m) = {self.stiffness_rate:.0f} 1/s)"
        )


def fastest_passive_mode(robot: Robot, q: np.ndarray) -> PassiveMode:
    """The fastest mode of the passive joints at configuration ``q`` with the motors held.

    Args:
        robot: The robot (its passive joints' k and c, its model's inertias).
        q: Configuration, shape (nq,).

    Returns:
        The mode's rate and the joint that dominates it.
    """
    passive = robot.passive_v
    if passive.size == 0:
        return PassiveMode(0.0, "", 0.0, 0.0)
    data = robot.model.createData()
    M = pin.crba(robot.model, data, np.asarray(q, dtype=float))
    M = np.triu(M) + np.triu(M, 1).T
    M_uu = M[np.ix_(passive, passive)]
    dK, dC = robot.passive_torque_derivatives()
    K, C = -dK[np.ix_(passive, passive)], -dC[np.ix_(passive, passive)]
    p = passive.size
    companion = np.zeros((2 * p, 2 * p))
    companion[:p, p:] = np.eye(p)
    companion[p:, :p] = -np.linalg.solve(M_uu, K)
    companion[p:, p:] = -np.linalg.solve(M_uu, C)
    values, vectors = np.linalg.eig(companion)
    fastest = int(np.argmax(np.abs(values)))
    share = np.abs(vectors[:p, fastest]) + np.abs(vectors[p:, fastest])
    i = int(np.argmax(share))
    inverse = np.linalg.inv(M_uu)[i, i]
    names = robot.joint_names_by_velocity
    return PassiveMode(
        rate=float(np.abs(values[fastest])),
        joint=names[passive[i]],
        damping_rate=float(C[i, i] * inverse),
        stiffness_rate=float(np.sqrt(K[i, i] * inverse)),
    )


__all__ = ["PassiveMode", "fastest_passive_mode"]
