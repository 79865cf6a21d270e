"""The plant: the system the closed loop integrates, apart from the controller's model.

A :class:`Plant` advances the true state by one step, calling a stage torque (the
controller's torque at the measured state) wherever its integrator evaluates the
dynamics. Two engines:

* :class:`~predictive_control.sim.pinocchio_plant.PinocchioPlant` (re-exported here): the
  paper's plant (Sec. 3), classical fourth-order Runge-Kutta
  over Pinocchio's ABA with the passive torque, the torque recomputed at each of the four
  stages. This is the default and the reference of the benchmark figures. Where the arm
  has a mode too fast for the step (stiff springs, dampers on light links), each step is
  n RK4 sub-steps, the torque recomputed at each sub-step's stages
  (:mod:`~predictive_control.sim.substeps`).
* :class:`~predictive_control.sim.mujoco_plant.MujocoPlant` (optional ``[mujoco]`` extra):
  MuJoCo's own RK4 (``mj_RungeKutta``) over MuJoCo's dynamics compiled from the same robot
  file, an engine independent of the controller's; its implicit integrator on a stiff arm.

:class:`PlantSpec` says which engine and which plant robot (the controller's, another file,
or the controller's with scaled parameters, :mod:`predictive_control.model.model_error`);
:func:`build_plant` turns it into a plant.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from ..errors import SettingsError
from ..model.dynamics import PartitionedDynamics
from ..model.model_error import ModelScale, load_plant_robot, scaled_robot
from ..model.robot import Robot
from .pinocchio_plant import PinocchioPlant
from .plant_contract import Plant, PlantBase, StageTorque

ENGINES = ("pinocchio", "mujoco")
"""Plant engines."""


@dataclass(frozen=True)
class PlantSpec:
    """Which plant the closed loop integrates.

    Attributes:
        engine: "pinocchio" (the default RK4 plant) or "mujoco".
        robot_file: Another robot file (or name) with the controller's joints, or None for
            the controller's robot.
        scale: Factors on the plant robot's stiffness, damping and link masses.
    """

    engine: str = "pinocchio"
    robot_file: str | None = None
    scale: ModelScale = field(default_factory=ModelScale)

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise SettingsError("plant", self.engine, f"use one of {ENGINES}")
        if self.robot_file is not None:
            object.__setattr__(self, "robot_file", os.fspath(self.robot_file))
        if not isinstance(self.scale, ModelScale):
            raise SettingsError("plant_scale", self.scale, "needs a ModelScale")

    @property
    def is_default(self) -> bool:
        """The Pinocchio plant on the controller's own robot (today's closed loop)."""
        return self.engine == "pinocchio" and self.robot_file is None and self.scale.is_identity

    def describe(self) -> dict[str, object]:
        """The plant for a result's meta."""
        return {
            "engine": self.engine,
            "robot_file": self.robot_file,
            "scale": self.scale.describe(),
        }


def plant_robot(
    spec: PlantSpec, controller_robot: Robot, load_options: dict | None = None
) -> Robot:
    """The plant robot of a spec: the controller's or ``spec.robot_file``, then scaled.

    Args:
        spec: The plant.
        controller_robot: The controller's robot.
        load_options: Options the controller's robot was loaded with (passive overrides,
            locked joints, gravity); applied to ``spec.robot_file`` too.
    """
    robot = controller_robot
    if spec.robot_file is not None:
        robot = load_plant_robot(spec.robot_file, controller_robot, **(load_options or {}))
    return scaled_robot(robot, spec.scale)


def build_plant(
    spec: PlantSpec,
    controller_dynamics: PartitionedDynamics,
    dt_s: float,
    robot: Robot | None = None,
) -> Plant:
    """The plant of ``spec`` at step ``dt_s`` [s].

    Args:
        spec: Engine, plant robot file and scale.
        controller_dynamics: The controller's model; the plant on the controller's own
            robot shares its description, with a workspace of its own.
        dt_s: Plant step [s].
        robot: The plant robot if already resolved (:func:`plant_robot`), else resolved
            here without load options.
    """
    if robot is None:
        robot = plant_robot(spec, controller_dynamics.robot)
    same = robot is controller_dynamics.robot
    # The plant owns its workspace: the same description as the controller's model when
    # the plant robot is the controller's, never its Pinocchio data.
    dynamics = controller_dynamics.create_data() if same else PartitionedDynamics(robot)
    if spec.engine == "pinocchio":
        return PinocchioPlant(dynamics, dt_s)
    from .mujoco_plant import MujocoPlant

    return MujocoPlant(dynamics, dt_s, link_mass=spec.scale.link_mass)


__all__ = [
    "ENGINES",
    "PinocchioPlant",
    "Plant",
    "PlantBase",
    "PlantSpec",
    "StageTorque",
    "build_plant",
    "plant_robot",
]
