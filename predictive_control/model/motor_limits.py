"""The torque limit a robot file gives a motor-driven joint, with where it comes from.

A URDF gives it as ``<limit effort>``; MJCF as the motor's ``ctrlrange`` (times gear and
gain), its ``forcerange`` (times gear) and the joint's ``actuatorfrcrange``, the tightest
of them (:mod:`.mjcf_actuators`). Either way it ends in one :class:`MotorLimit` per joint:
the largest joint torque the motor can apply [N m, or N for a prismatic joint], which
:class:`~predictive_control.control.torque_limits.TorqueLimits` turns into the box of
the motor's input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pinocchio as pin


@dataclass(frozen=True)
class MotorLimit:
    """|joint torque| <= ``joint_torque`` for the motor of one joint.

    Attributes:
        joint: The motor-driven joint.
        joint_torque: The limit at the joint [N m or N], positive and finite.
        source: Where it was read (e.g. ``gear 16 x ctrlrange 12.2 of <motor
            name='knee'> in leg.xml``).
    """

    joint: str
    joint_torque: float
    source: str
    unit: str = "N m"
    """"N m" for a revolute joint, "N" for a prismatic one."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.joint_torque) and self.joint_torque > 0):
            raise ValueError(f"{self.joint}: a limit must be positive and finite")

    def describe(self) -> str:
        """e.g. ``knee 195.2 N m (gear 16 x ctrlrange 12.2 of <motor name='knee'>)``."""
        return f"{self.joint} {self.joint_torque:g} {self.unit} ({self.source})"


def effort_unit(joint: pin.JointModel) -> str:
    """The unit of a one-axis joint's effort: "N" for a prismatic joint, else "N m"."""
    return "N" if joint.shortname().startswith(("JointModelP", "JointModelPrismatic")) else "N m"


def urdf_motor_limits(model: pin.Model, joints: list[str], file: str) -> tuple[MotorLimit, ...]:
    """The ``<limit effort>`` of each named joint that has one (Pinocchio's
    ``effortLimit``; 0 or absent: unlimited)."""
    limits = []
    for name in joints:
        joint = model.joints[model.getJointId(name)]
        effort = float(model.effortLimit[joint.idx_v])
        if joint.nv == 1 and effort > 0 and math.isfinite(effort):
            source = f"URDF <limit effort> in {file}"
            limits.append(MotorLimit(name, effort, source, effort_unit(joint)))
    return tuple(limits)


__all__ = ["MotorLimit", "effort_unit", "urdf_motor_limits"]
