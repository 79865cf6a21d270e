"""The plant: the system the closed loop integrates, apart from the controller's model.

A :class:`Plant` advances the true state by one step, calling a stage torque (the
controller's torque at the measured state) wherever its integrator evaluates the
dynamics. Two engines:

* :class:`PinocchioPlant`: the paper's plant (Sec. 3), classical fourth-order Runge-Kutta
  over Pinocchio's ABA with the passive torque, the torque recomputed at each of the four
  stages. This is the default and the reference of the benchmark figures.
* :class:`~predictive_control.sim.mujoco_plant.MujocoPlant` (optional ``[mujoco]`` extra):
  MuJoCo's own RK4 (``mj_RungeKutta``) over MuJoCo's dynamics compiled from the same robot
  file, an engine independent of the controller's.

:class:`PlantSpec` says which engine and which plant robot (the controller's, another file,
or the controller's with scaled parameters, :mod:`predictive_control.model.model_error`);
:func:`build_plant` turns it into a plant.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import SettingsError
from ..model.dynamics import PartitionedDynamics
from ..model.model_error import ModelScale, load_plant_robot, scaled_robot
from ..model.robot import Robot
from . import step_kernels
from .plant_contract import Plant, PlantBase, StageTorque

ENGINES = ("pinocchio", "mujoco")
"""Plant engines."""

_stage_state, _rk4_update = step_kernels.stage_state, step_kernels.rk4_update
_stage_force, _aba = step_kernels.stage_force, pin.aba
_rk4_update_finite = step_kernels.rk4_update_finite
_open_loop_start, _open_loop_stage = step_kernels.open_loop_start, step_kernels.open_loop_stage
_open_loop_update = step_kernels.open_loop_update


class PinocchioPlant(PlantBase):
    """Fixed-step classical RK4 over Pinocchio's forward dynamics (paper Sec. 3).

    Args:
        dynamics: The plant robot's dynamics (ABA with the passive torque).
        dt_s: RK4 step h [s].
    """

    engine = "pinocchio"
    supports_open_loop = True

    def __init__(self, dynamics: PartitionedDynamics, dt_s: float):
        self.dynamics = dynamics
        self.dt_s = dt_s
        self._model = dynamics.model
        self._euclidean = self._model.nq == self._model.nv
        self._step: tuple | None = None
        self._known: tuple | None = None
        n = self._model.nv
        self._scratch = np.empty((7, n))
        """The later stages' states and force when their torques are known in advance
        (:meth:`start_open_loop`; no controller sees those states)."""
        self._work = np.empty((step_kernels.OPEN_LOOP_ROWS, n))
        """The work array of :meth:`step_open_loop` (``step_kernels.open_loop_stage``)."""
        rows = tuple(self._work)
        self._open_loop = (
            self._model, dynamics.data, dynamics.force_terms, self._work, dt_s, 0.5 * dt_s,
            rows[2], rows[3], rows[4], rows[5], rows[6], rows[7], rows[8],
        )  # fmt: skip
        """What :meth:`step_open_loop` reads, in one tuple (the rows: views of the work
        array, the stages' states and their force)."""

    def start(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque
    ) -> tuple[np.ndarray, np.ndarray]:
        """First RK4 stage k1 at (t, q, v)."""
        tau = torque(t, q, v)
        a = self.dynamics.forward_dynamics(q, v, tau)
        self._step = (t, q, v, a, torque)
        self._known = None
        return a, tau

    def start_open_loop(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque, known: tuple
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`start` for a step whose stage torques do not depend on the state (an
        open-loop plan between re-plans): ``known`` = (tau(t), tau(t + h/2), tau(t + h)).
        The step is the same as with ``torque`` at every stage (its numbers bit for bit);
        ``torque`` is called only where a known torque is not finite (the caller's check)
        or the configuration is not Euclidean."""
        if not self._euclidean:
            return self.start(t, q, v, torque)
        tau = known[0]
        if not math.isfinite(sum(tau.tolist())):
            return self.start(t, q, v, torque)
        a = self.dynamics.forward_dynamics(q, v, tau)
        self._step = (t, q, v, a, torque)
        self._known = known
        return a, tau

    def step_open_loop(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque, known: tuple
    ) -> tuple | None:
        """:meth:`start_open_loop` and :meth:`advance` in one call, for a step whose
        three stage torques ``known`` are all finite (the same numbers bit for bit).

        Returns:
            (q'' (f,), tau (m,), q+, v+, whether q+ and v+ are finite); (q'', tau, None,
            None, False) when a later stage's known torque is not finite (the step is then
            begun as :meth:`start_open_loop` begins it: :meth:`advance` finishes it, calling
            ``torque`` there, after the caller has looked at the step start); None, with
            nothing begun, where the step needs :meth:`start_open_loop` (the first torque
            not finite, or q not Euclidean).
        """
        tau = known[0]
        if not self._euclidean:
            return None
        model, data, terms, W, h, half, q2, v2, q3, v3, q4, v4, force = self._open_loop
        # The first stage's force with (q, v) kept in the work array (False: tau is not
        # finite), ABA; then each later stage's state and force in one call, ABA.
        if not _open_loop_start(q, v, tau, terms, W):
            return None
        a1 = _aba(model, data, q, v, force)
        _, tau_half, tau_end = known
        if (
            _open_loop_stage(W, 1, a1, tau_half, half, terms)
            and (a2 := _aba(model, data, q2, v2, force)) is not None
            and _open_loop_stage(W, 2, a2, tau_half, half, terms)
            and (a3 := _aba(model, data, q3, v3, force)) is not None
            and _open_loop_stage(W, 3, a3, tau_end, h, terms)
        ):
            a4 = _aba(model, data, q4, v4, force)
            n = q.shape[0]
            q_new, v_new = np.empty(n), np.empty(n)
            return a1, tau, q_new, v_new, _open_loop_update(W, a4, h, q_new, v_new)
        self._step = (t, q, v, a1, torque)
        self._known = known
        return a1, tau, None, None, False

    def advance(self) -> tuple[np.ndarray, np.ndarray]:
        """Stages k2-k4 and the RK4 update."""
        if not self._euclidean:
            return self._advance_manifold()
        if self._known is not None:
            return self._advance_known()
        t, q, v, a1, torque = self._step
        h, fd, stage, empty = self.dt_s, self.dynamics.forward_dynamics, _stage_state, np.empty
        n, half = q.shape[0], 0.5 * h
        # Every stage state a new array: a controller may keep the states it is given.
        q2, v2, q3, v3, q4, v4 = empty(n), empty(n), empty(n), empty(n), empty(n), empty(n)
        stage(q, v, v, a1, half, q2, v2)
        a2 = fd(q2, v2, torque(t + half, q2, v2))
        stage(q, v, v2, a2, half, q3, v3)
        a3 = fd(q3, v3, torque(t + half, q3, v3))
        stage(q, v, v3, a3, h, q4, v4)
        a4 = fd(q4, v4, torque(t + h, q4, v4))
        q_new, v_new = empty(n), empty(n)
        _rk4_update(q, v, v2, v3, v4, a1, a2, a3, a4, h, q_new, v_new)
        return q_new, v_new

    def _advance_known(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`advance` with the stage torques known (:meth:`start_open_loop`): each
        stage's state and force in one compiled call, then ABA."""
        t, q, v, a1, torque = self._step
        _, tau_half, tau_end = self._known
        h, model, data = self.dt_s, self._model, self.dynamics.data
        half, terms = 0.5 * h, self.dynamics.force_terms
        q2, v2, q3, v3, q4, v4, force = self._scratch
        fd = self.dynamics.forward_dynamics
        # (A torque that is not finite goes through ``torque``: the caller's verdict.)
        if _stage_force(q, v, v, a1, half, terms, tau_half, q2, v2, force):
            a2 = _aba(model, data, q2, v2, force)
        else:
            a2 = fd(q2, v2, torque(t + half, q2.copy(), v2.copy()))
        if _stage_force(q, v, v2, a2, half, terms, tau_half, q3, v3, force):
            a3 = _aba(model, data, q3, v3, force)
        else:
            a3 = fd(q3, v3, torque(t + half, q3.copy(), v3.copy()))
        if _stage_force(q, v, v3, a3, h, terms, tau_end, q4, v4, force):
            a4 = _aba(model, data, q4, v4, force)
        else:
            a4 = fd(q4, v4, torque(t + h, q4.copy(), v4.copy()))
        n = q.shape[0]
        q_new, v_new = np.empty(n), np.empty(n)
        _rk4_update(q, v, v2, v3, v4, a1, a2, a3, a4, h, q_new, v_new)
        return q_new, v_new

    def _advance_manifold(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`advance` where q is not Euclidean (``pin.integrate`` for q + dq)."""
        t, q, v, a, torque = self._step
        h = self.dt_s
        fd = self.dynamics.forward_dynamics

        def deriv(t_: float, q_: np.ndarray, v_: np.ndarray) -> np.ndarray:
            return fd(q_, v_, torque(t_, q_, v_))

        k1v, k1q = a, v
        q2, v2 = self._add(q, 0.5 * h * k1q), v + 0.5 * h * k1v
        k2v = deriv(t + 0.5 * h, q2, v2)
        q3, v3 = self._add(q, 0.5 * h * v2), v + 0.5 * h * k2v
        k3v = deriv(t + 0.5 * h, q3, v3)
        q4, v4 = self._add(q, h * v3), v + h * k3v
        k4v = deriv(t + h, q4, v4)
        q = self._add(q, h / 6.0 * (k1q + 2 * v2 + 2 * v3 + v4))
        v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        return q, v

    def _add(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return pin.integrate(self._model, q, dq)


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
