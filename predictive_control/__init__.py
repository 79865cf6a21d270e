"""predictive-control: variational predictive trajectory tracking of underactuated arms.

The data flow is the layout: URDF -> :func:`load_robot` (passive spring-damper joints) ->
:class:`PartitionedDynamics` (paper Eqs. (1)-(5)) -> :class:`TrackingTask` and a
reference path -> a controller (:class:`MultiSegmentController`, the paper's
:class:`VariationalPredictiveController`, or the :class:`ServoConstraintController`
baseline) -> :func:`simulate` (RK4 plant: Pinocchio, or MuJoCo with ``plant="mujoco"``;
optionally with model error, :class:`ModelScale`, and measurement noise) ->
:class:`SimulationResult` -> plots and the meshcat replay (``predictive_control.viz``).
:func:`identify` turns a record of measured motion back into the springs' k, c, q_rest and
a payload's mass (``predictive_control.identification``).

The shortest way in is :func:`track`, whose options come in groups: a
:class:`RobotSource` (or a file or name), :class:`Start`, :class:`RunOptions`,
:class:`PlantSpec` and :class:`MeasurementNoise`. A controller of one's own meets the
:class:`Controller` contract (:class:`ControllerBase` gives its optional parts).
"""

from .compiled import load_kernels
from .control.baselines import ServoConstraintController
from .control.contract import Controller, ControllerBase
from .control.multisegment import MultiSegmentController, MultiSegmentSettings
from .control.paper import PredictiveSettings, VariationalPredictiveController
from .errors import (
    ModelError,
    NumericalError,
    PathError,
    PredictiveControlError,
    RecordError,
    SettingsError,
    SettingsTypeError,
    SimulationDiverged,
    StartError,
    UnexcitedParameterError,
)
from .experiments.options import RobotSource, RunOptions, Start
from .experiments.own_loop import LoopTiming, OwnLoopController
from .experiments.tracking import TrackingProblem, prepare_track, track
from .identification import (
    ExcitationSettings,
    IdentificationResult,
    MotionRecord,
    identify,
    read_record,
    run_excitation,
    write_identified_urdf,
)
from .model.dynamics import PartitionedDynamics
from .model.joint_limits import JointLimitOverride, JointLimits
from .model.model_error import ModelScale
from .model.passive_joints import PassiveJoint
from .model.robot import Robot, load_robot
from .problem.basis import TimeBasis
from .sim.noise import MeasurementNoise
from .sim.plants import PlantSpec
from .sim.result import SimulationResult
from .sim.simulator import DivergenceBounds, SimulationSettings, simulate
from .task.moving_target import MovingTarget
from .task.tracking_task import TrackingTask
from .task.trajectory import HalfCircle, StraightLine, WaypointPath

__version__ = "0.1.0"

__all__ = [
    "Controller",
    "ControllerBase",
    "DivergenceBounds",
    "ExcitationSettings",
    "HalfCircle",
    "IdentificationResult",
    "JointLimitOverride",
    "JointLimits",
    "LoopTiming",
    "MeasurementNoise",
    "ModelError",
    "ModelScale",
    "MotionRecord",
    "MovingTarget",
    "MultiSegmentController",
    "MultiSegmentSettings",
    "NumericalError",
    "OwnLoopController",
    "PartitionedDynamics",
    "PassiveJoint",
    "PathError",
    "PlantSpec",
    "PredictiveControlError",
    "PredictiveSettings",
    "RecordError",
    "Robot",
    "RobotSource",
    "RunOptions",
    "ServoConstraintController",
    "SettingsError",
    "SettingsTypeError",
    "SimulationDiverged",
    "SimulationResult",
    "SimulationSettings",
    "Start",
    "StartError",
    "StraightLine",
    "TimeBasis",
    "TrackingProblem",
    "TrackingTask",
    "UnexcitedParameterError",
    "VariationalPredictiveController",
    "WaypointPath",
    "__version__",
    "identify",
    "load_kernels",
    "load_robot",
    "prepare_track",
    "read_record",
    "run_excitation",
    "simulate",
    "track",
    "write_identified_urdf",
]
