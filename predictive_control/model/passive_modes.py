"""The passive joints' own modes: how fast a spring-damper chain moves.

With the actuated joints held still, the passive coordinates u obey
``M_uu u'' = -K u - C u'`` (the passive block of the mass matrix M of Eq. (1), the spring
and damper matrices of the passive joints). Its eigenvalues are those of the companion
matrix ``[[0, I], [-M_uu^-1 K, -M_uu^-1 C]]``. A stiff spring or a damper on a light link
gives a fast mode (an overdamped joint relaxes at about c / m_uu); no cost weight of the
controller changes it, so a message about a fast mode has to say where it comes from.

A plant integrates the arm with the motors' torque given, not held still: its modes are
those of the whole linearised Eq. (1), x' = A x with x = (dq, dv),

    A = [[0, I], [d q''/dq, d q''/dv]]

(:func:`fastest_free_mode`: the derivatives of Pinocchio's ABA at the generalised force
``H tau + tau_passive`` held fixed, plus M^-1 dK and M^-1 dC for the passive torque's own
derivatives dK = -K, dC = -C), which a fixed-step integrator must resolve.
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
    M = _mass_matrix(robot, q)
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


def held_frequencies(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Natural frequencies of the undamped passive joints with the motors held,
    sqrt(eig(M_uu^-1 K)) at configuration ``q`` [rad/s], ascending, shape (p,).

    Args:
        robot: The robot (its springs' k, its model's inertias).
        q: Configuration, shape (nq,).
    """
    passive = robot.passive_v
    if passive.size == 0:
        return np.zeros(0)
    M = _mass_matrix(robot, q)
    K = -robot.passive_torque_derivatives()[0][np.ix_(passive, passive)]
    squared = np.linalg.eigvals(np.linalg.solve(M[np.ix_(passive, passive)], K))
    return np.sort(np.sqrt(np.maximum(squared.real, 0.0)))


@dataclass(frozen=True)
class FreeMode:
    """The fastest mode of the linearised Eq. (1) with the torque given (module docstring).

    Attributes:
        rate: max |lambda| of A [1/s].
        position_rate: sqrt(max |lambda|) of the position block d q''/dq alone [1/s]:
            the fastest oscillation the springs (and gravity) drive without the
            dampers; what an integrator implicit in the velocity only (MuJoCo's implicit
            Euler) still treats explicitly.
    """

    rate: float
    position_rate: float


def fastest_free_mode(robot: Robot, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> FreeMode:
    """The fastest mode of the arm under the motor torque ``tau`` held fixed, linearised
    at (q, v) (module docstring).

    Args:
        robot: The robot.
        q: Configuration, shape (nq,).
        v: Velocity, shape (f,).
        tau: Motor torque [N m], shape (m,).

    Returns:
        Its rate and the position block's rate (0 for an arm without modes).
    """
    model = robot.model
    q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
    generalised = robot.H @ np.asarray(tau, dtype=float) + robot.passive_torque(q, v)
    data = model.createData()
    pin.computeABADerivatives(model, data, q, v, generalised)
    M_inv = np.linalg.inv(_mass_matrix(robot, q))
    dK, dC = robot.passive_torque_derivatives()
    a_q = data.ddq_dq + M_inv @ dK
    a_v = data.ddq_dv + M_inv @ dC
    f = model.nv
    A = np.block([[np.zeros((f, f)), np.eye(f)], [a_q, a_v]])
    rate = float(np.abs(np.linalg.eigvals(A)).max()) if f else 0.0
    position = float(np.sqrt(np.abs(np.linalg.eigvals(a_q)).max())) if f else 0.0
    return FreeMode(rate=rate, position_rate=position)


def _mass_matrix(robot: Robot, q: np.ndarray) -> np.ndarray:
    """M(q) by CRBA, symmetric [kg m^2], shape (f, f)."""
    M = pin.crba(robot.model, robot.model.createData(), np.asarray(q, dtype=float))
    return np.triu(M) + np.triu(M, 1).T


__all__ = [
    "FreeMode",
    "PassiveMode",
    "fastest_free_mode",
    "fastest_passive_mode",
    "held_frequencies",
]
