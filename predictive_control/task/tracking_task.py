"""The tracking task: which frame follows which reference on which axes (Eq. (6)).

The output is ``r(q)``, the origin of a frame (the TCP by default) on the world axes the
reference prescribes; the servo-constraint violation is ``E_r = r_d(t) - r(q)``, l rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.dynamics import PartitionedDynamics
from .trajectory import Trajectory


@dataclass(frozen=True, eq=False)
class TrackingTask:
    """A frame of the robot that must follow a reference path.

    Attributes:
        trajectory: r_d(t) with its axes.
        frame_id: Pinocchio frame whose origin is the output; None means the robot's TCP.
    """

    trajectory: Trajectory
    frame_id: int | None = None

    @property
    def axes(self) -> list[int]:
        """World axes of the output (e.g. [0, 1] for x and y)."""
        return list(self.trajectory.axes)

    @property
    def dim(self) -> int:
        """Number of outputs l."""
        return self.trajectory.dim

    def frame(self, dynamics: PartitionedDynamics) -> int:
        """The output frame's index."""
        return dynamics.robot.tcp_frame_id if self.frame_id is None else self.frame_id

    def output(self, dynamics: PartitionedDynamics, q: np.ndarray) -> np.ndarray:
        """r(q) on the task axes [m], shape (l,)."""
        return dynamics.frame_position(q, self.frame(dynamics))[self.axes]
