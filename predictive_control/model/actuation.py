"""The actuation of a robot: which coordinates the motors drive, and the matrix H of Eq. (1).

A seam of :func:`~predictive_control.model.robot.load_robot`. By default one motor per
coordinate that is not passive, its column of H the joint torque per unit motor input
(the MJCF motor's gear, 1 for a URDF); or a user's constant H of rank >= 1.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import pinocchio as pin

from ..errors import ActuationError
from .passive_joints import PassiveJoint


def build_actuation(
    model: pin.Model,
    gear: Callable[[str], float],
    passive_by_name: Mapping[str, PassiveJoint],
    actuation_matrix: np.ndarray | None,
    file: str,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(H (f, m), passive velocity indices, actuated velocity indices): by default one
    motor per non-passive coordinate, its column ``gear(joint)`` (the file's gear, 1 for
    a URDF).

    Raises:
        ActuationError: Every joint is passive, or a given H is invalid.
    """
    nv = model.nv
    passive_v = sorted(model.joints[model.getJointId(name)].idx_v for name in passive_by_name)
    actuated_v = np.array([i for i in range(nv) if i not in set(passive_v)], dtype=int)
    if actuation_matrix is None:
        H = np.zeros((nv, actuated_v.size))
        for col, iv in enumerate(actuated_v):
            H[iv, col] = gear(joint_of_coordinate(model, iv))
        if H.shape[1] == 0:
            raise ActuationError(
                "every joint is passive: there is nothing to control",
                file=file,
                hint="leave at least one joint without a spring declaration (or --passive)",
            )
    else:
        H = actuation_matrix_checked(actuation_matrix, nv, file)
    return H, np.array(passive_v, dtype=int), actuated_v


def actuation_matrix_checked(matrix: object, nv: int, file: str) -> np.ndarray:
    """A user's distribution matrix H as a finite (f, m) float array of rank >= 1."""
    try:
        H = np.array(matrix, dtype=float)
    except (TypeError, ValueError):
        raise ActuationError(
            f"actuation matrix must be a finite ({nv}, m) array of numbers, "
            f"got non-numeric entries",
            file=file,
        ) from None
    if H.ndim != 2 or H.shape[0] != nv or not np.all(np.isfinite(H)):
        raise ActuationError(
            f"actuation matrix must be a finite ({nv}, m) array, got shape {H.shape}",
            file=file,
            hint="one row per degree of freedom, one column per motor",
        )
    if H.shape[1] == 0 or np.linalg.matrix_rank(H) == 0:
        raise ActuationError(
            f"the actuation matrix (shape {H.shape}) has rank 0: no joint is driven",
            file=file,
            hint="give at least one nonzero column (a motor acting on some joint)",
        )
    return H


def joint_of_coordinate(model: pin.Model, iv: int) -> str:
    """The name of the joint that velocity coordinate ``iv`` belongs to ("" if none)."""
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        if joint.idx_v <= iv < joint.idx_v + joint.nv:
            return model.names[jid]
    return ""


__all__ = ["actuation_matrix_checked", "build_actuation", "joint_of_coordinate"]
