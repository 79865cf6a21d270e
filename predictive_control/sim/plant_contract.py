"""The plant contract: what the closed loop needs of the system it integrates.

A plant advances the true state by one step, calling a stage torque wherever its
integrator evaluates the dynamics (:class:`Plant`); :class:`PlantBase` gives the defaults
of the one optional fast path. The engines are in :mod:`predictive_control.sim.plants`
(Pinocchio's RK4) and :mod:`predictive_control.sim.mujoco_plant`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from ..model.dynamics import PartitionedDynamics
from .substeps import SubSteps

StageTorque = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
"""``torque(t, q, v)``: the actuator torque [N m] at an integrator stage, shape (m,)."""


class Plant(Protocol):
    """What the simulator needs of a plant (states in the Pinocchio convention of the
    plant robot: q of shape (nq,), v of shape (f,)).

    One fast path is declared, not discovered: a plant with ``supports_open_loop`` takes
    a step's three stage torques in advance when the controller knows them
    (``Controller.step_torques``), through :meth:`start_open_loop` and
    :meth:`step_open_loop`; :class:`PlantBase` gives the defaults of a plant without it.
    """

    engine: str
    dynamics: PartitionedDynamics
    """The plant robot's dynamics (its own workspace; its kinematics give the logged TCP)."""
    supports_open_loop: bool

    def start(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque
    ) -> tuple[np.ndarray, np.ndarray]:
        """Begin a step at (t, q, v): the first stage's torque and the plant's q'' under it.

        Returns:
            (q'' [rad/s^2] shape (f,), tau [N m] shape (m,)).
        """

    def advance(self) -> tuple[np.ndarray, np.ndarray]:
        """Finish the step begun by :meth:`start`; ``torque`` is called at the later stages.

        Returns:
            The state (q, v) one step later.
        """

    def start_open_loop(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque, known: tuple
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`start` with the stage torques ``known`` = (tau(t), tau(t + h/2),
        tau(t + h)); :meth:`advance` finishes the step (the same numbers)."""

    def step_open_loop(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque, known: tuple
    ) -> tuple | None:
        """The whole step in one call, or None where :meth:`start_open_loop` is needed."""

    def integration(self) -> SubSteps | None:
        """What the plant did with its steps: integrator, sub-steps, the fastest mode
        (:mod:`~predictive_control.sim.substeps`); None where the plant does not say."""

    def watch_stage_step(self, callback: Callable[[float], None]) -> None:
        """Call ``callback(step_s)`` with the spacing [s] of the times the plant asks the
        stage torque at, now and whenever it changes (a sub-stepping RK4 plant's h / (2 n)),
        for a controller that tabulates its torque at those times."""


class PlantBase:
    """Defaults of a plant without the open-loop fast path: a step's known stage torques
    are not used (the plant asks ``torque`` at every stage, which gives the same values)."""

    supports_open_loop = False

    def start_open_loop(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque, known: tuple
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`start`, the known torques not used."""
        return self.start(t, q, v, torque)  # type: ignore[attr-defined]

    def step_open_loop(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque, known: tuple
    ) -> tuple | None:
        """No one-call step."""
        return None

    def integration(self) -> SubSteps | None:
        """Nothing said about the integration."""
        return None

    def watch_stage_step(self, callback: Callable[[float], None]) -> None:
        """Nothing said about the stage times (the controller keeps its grid of half the
        plant step)."""


__all__ = ["Plant", "PlantBase", "StageTorque"]
