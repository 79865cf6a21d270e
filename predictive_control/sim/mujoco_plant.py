"""MuJoCo as an independent plant: the same robot file, MuJoCo's dynamics and RK4.

The MuJoCo model is compiled by MuJoCo's own URDF (or MJCF) reader from the plant robot's
file; the toolkit then only sets what URDF cannot say or what its convention fixes:

* passive joints: ``stiffness`` k, ``springref`` q_rest and ``damping`` c, so that MuJoCo's
  passive force ``-k (q - springref) - c q'`` is :meth:`Robot.passive_torque
  <predictive_control.model.robot.Robot.passive_torque>`; every other joint gets no
  stiffness or damping (the toolkit does not model the damping of motor-driven joints:
  the motors supply it); friction loss, spring polynomials and plastic yield are zero;
  the armature is the robot model's (zero from a URDF; from MJCF the joint's, which
  Pinocchio reads, plus its actuator's rotor inertia x gear^2, which the toolkit adds);
  a joint's ``ref`` stays (Pinocchio reads it as MuJoCo does: q is MuJoCo's qpos);
* no constraints (``mjDSBL_CONSTRAINT``: no joint limits, contacts or friction loss; the
  file's other option flags are reset), no actuators (the torque enters as
  ``qfrc_applied = H tau``; the torque limits are the controller's), no fluid forces, no
  gravity compensation, as in the Pinocchio plant;
* URDF: geometry is removed before compiling (it does not enter the dynamics, and
  ``package://`` meshes need not be found) with ``inertiafromgeom="false"``,
  ``balanceinertia="false"``, ``fusestatic="false"`` (links stay bodies, so link masses can
  be scaled by name), ``boundmass`` / ``boundinertia`` 0: the inertias are the file's.
  MJCF, MuJoCo's own format, keeps its compiler settings and geometry;
* the plant robot's gravity; ``mjINT_RK4`` at the plant step; link-mass factors on the
  bodies' mass and inertia (the convention of :mod:`~predictive_control.model.model_error`).

A stiff arm (h |lambda_max| > :data:`~predictive_control.sim.substeps.MAX_SUBSTEP_RATE`,
the rule of the Pinocchio plant's sub-steps, :mod:`~predictive_control.sim.substeps`)
gets MuJoCo's ``mjINT_IMPLICITFAST`` instead: implicit Euler in the velocity, which takes
the dampers (the fast, overdamped modes) implicitly, the springs explicitly, in n
sub-steps of h / n with (h / n) omega_springs <= the same bound (the position block's
rate, :attr:`~predictive_control.model.passive_modes.FreeMode.position_rate`). Its error
is first order in h / n. The choice is made when the plant is built (neutral
configuration), checked at the run's first step and along the run, and said in the
result's meta (``plant_integration``).

At construction the plant checks MuJoCo's body positions and passive force against the
toolkit's at a test state (:data:`KINEMATICS_CHECK_TOL_M`, :data:`PASSIVE_CHECK_TOL`), so a
file the two read differently (a joint ``ref``, a welded root body) or a parameter MuJoCo
applies that the toolkit does not (e.g. a tendon spring in an MJCF file) stops the build
instead of the agreement.

Stage-dependent torque: ``mj_RungeKutta`` runs ``mj_forwardSkip`` at each of its stages with
``d.time``, ``d.qpos``, ``d.qvel`` set to the stage, and ``mj_forwardSkip`` calls the global
control callback ``mjcb_control`` before actuation. The plant installs a callback that asks
the controller for the torque at the stage and writes ``H tau`` into ``qfrc_applied``, so the
controller is called at every RK4 stage exactly as in the Pinocchio plant. The callback is
installed only while this plant steps (it is process-global) and the previous one restored.
With ``stage_torque=False`` the torque of the step start is held over the step instead.

Continuous joints: Pinocchio stores (cos q, sin q), MuJoCo the angle; the toolkit's spring
acts on the deflection wrapped to (-pi, pi], MuJoCo's on the unwrapped angle. They agree
while a continuous passive joint stays within pi of its rest position; beyond, the plant
stops the run with the reason (status "diverged").
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

import numpy as np
import pinocchio as pin

from ..checks import one_of
from ..errors import ModelError, SettingsError, URDFError
from ..model.dynamics import PartitionedDynamics
from ..model.mjcf import is_mjcf
from ..model.model_error import Factors
from ..model.passive_joints import parse_xml, read_urdf_text
from .plant_contract import PlantBase
from .substeps import MAX_SUBSTEP_RATE, ModeWatch, SubSteps, substeps_for

StageTorque = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
"""``torque(t, q, v)`` at an RK4 stage [N m] (as :data:`.plants.StageTorque`, not imported:
:mod:`.plants` imports this module)."""

PASSIVE_CHECK_TOL = 1e-9
"""Relative agreement of MuJoCo's passive force with ``Robot.passive_torque`` required
when the model is built (a check of the parameters set here, not of the engine)."""


KINEMATICS_CHECK_TOL_M = 1e-9
"""Agreement of MuJoCo's body positions with the robot model's at the test state [m]
(rounding of products of a few transforms of metre-sized links)."""


MIN_MUJOCO = (4, 1)
"""Oldest MuJoCo the plant was written and checked against (its ``MjSpec`` joint springs
and dampers are polynomial coefficient arrays from 4.x on)."""


def import_mujoco():
    """The ``mujoco`` module, or a :class:`SettingsError` saying how to install it."""
    hint = "pip install 'predictive-control[mujoco]'"
    try:
        import mujoco
    except ImportError:
        raise SettingsError("plant", "mujoco", f"MuJoCo is not installed: {hint}") from None
    release = tuple(int(p) for p in mujoco.__version__.split(".")[:2] if p.isdigit())
    if release < MIN_MUJOCO:
        raise SettingsError(
            "plant",
            "mujoco",
            f"needs MuJoCo >= {'.'.join(map(str, MIN_MUJOCO))}, found {mujoco.__version__}: {hint}",
        )
    return mujoco


def _is_mjcf(source: str) -> bool:
    """Whether a robot file is MJCF (root ``<mujoco>``), read as the toolkit reads it."""
    return is_mjcf(parse_xml(read_urdf_text(source), source))


def model_nq(robot, joint: str) -> int:
    """Configuration size of a joint of the robot's Pinocchio model (2: continuous)."""
    return robot.model.joints[robot.model.getJointId(joint)].nq


class MujocoPlant(PlantBase):
    """MuJoCo's RK4 over MuJoCo's dynamics of the plant robot's file.

    Args:
        dynamics: The plant robot's dynamics (its robot gives the file, passive joints,
            gravity and H; its kinematics the logged TCP).
        dt_s: Plant step [s] (MuJoCo's ``opt.timestep``).
        link_mass: Factors on links' mass and inertia (already applied to ``dynamics``'
            Pinocchio model by :func:`~predictive_control.model.model_error.scaled_robot`).
        stage_torque: Call the torque at every RK4 stage (default) or hold the step
            start's torque over the step.
        integrator: "auto" (RK4, or implicit Euler in sub-steps on a stiff arm: module
            docstring) or "rk4" (RK4 at the plant step whatever the arm, e.g. to compare
            it with the Pinocchio plant's single RK4 step).

    Raises:
        URDFError: MuJoCo cannot read or compile the file.
        ModelError: A joint MuJoCo reads is not one of the robot's (e.g. a locked joint),
            or a joint type it cannot represent.
    """

    engine = "mujoco"

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        dt_s: float,
        link_mass: Factors = (),
        stage_torque: bool = True,
        integrator: str = "auto",
    ):
        one_of("integrator", integrator, ("auto", "rk4"))
        self._mj = mujoco = import_mujoco()
        self.dynamics = dynamics
        self.dt_s = dt_s
        self.stage_torque = stage_torque
        robot = dynamics.robot
        self.robot = robot
        spec = self._read(robot.source)
        self._configure(spec, link_mass)
        try:
            self.model = spec.compile()
        except Exception as exc:  # mujoco raises ValueError with the compiler's message
            raise URDFError(f"MuJoCo cannot compile the model: {exc}", file=robot.source) from None
        m = self.model
        m.opt.timestep = dt_s
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        m.opt.gravity[:] = robot.model.gravity.linear
        m.opt.disableflags = int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        m.opt.enableflags = 0
        m.opt.density, m.opt.viscosity = 0.0, 0.0
        m.opt.wind[:] = 0.0
        self.data = mujoco.MjData(m)
        self._index(m)
        self._H = robot.H
        self._wrapped = [
            (name, m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)])
            for name in (p.name for p in robot.passive_joints)
            if model_nq(robot, name) == 2
        ]
        self._torque: StageTorque | None = None
        self._tau = np.zeros(robot.n_actuators)
        self._check_kinematics()
        self._check_passive()
        self._watch = ModeWatch(
            robot, robot.neutral(), np.zeros(robot.nv), np.zeros(robot.n_actuators)
        )
        self._implicit, self._count = False, 1
        self._adapt = integrator == "auto"
        self._choose_integrator()

    def _choose_integrator(self) -> None:
        """RK4 at the plant step, or (a stiff arm: module docstring) implicit Euler in
        sub-steps; once implicit, it stays so, and its sub-steps never fall."""
        watch, h = self._watch, self.dt_s
        if not self._adapt or (not self._implicit and h * watch.rate_per_s <= MAX_SUBSTEP_RATE):
            return
        self._implicit = True
        self._count = max(self._count, substeps_for(watch.position_rate_per_s, h))
        m = self.model
        m.opt.integrator = self._mj.mjtIntegrator.mjINT_IMPLICITFAST
        m.opt.timestep = h / self._count

    def integration(self) -> SubSteps:
        """The integrator, its sub-steps and the fastest mode seen so far."""
        watch = self._watch
        return SubSteps(
            "implicitfast" if self._implicit else "rk4",
            self._count,
            self.dt_s,
            watch.rate_per_s,
            watch.position_rate_per_s,
            fixed=not self._adapt,
        )

    # -- building --------------------------------------------------------------------
    def _read(self, source: str):
        try:
            return self._mj.MjSpec.from_file(source)
        except Exception as exc:
            raise URDFError(f"MuJoCo cannot read the file: {exc}", file=source) from None

    def _configure(self, spec, link_mass: Factors) -> None:
        mujoco, robot = self._mj, self.robot
        if not _is_mjcf(robot.source):
            compiler = spec.compiler
            compiler.fusestatic = False
            compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
            compiler.balanceinertia = False
            compiler.boundmass = 0.0
            compiler.boundinertia = 0.0
            for geom in list(spec.geoms):
                spec.delete(geom)
            for mesh in list(spec.meshes):
                spec.delete(mesh)
        for actuator in list(spec.actuators):
            spec.delete(actuator)
        for body in spec.bodies:
            body.gravcomp = 0.0
        model = robot.model
        k_all, c_all = (-np.diag(d) for d in robot.passive_torque_derivatives())
        q_rest = robot.neutral()
        known = set(robot.joint_names)
        # The spec keeps the file's angle unit: a hinge's springref is in degrees under
        # <compiler angle="degree"> (MuJoCo's default) and converted when compiled.
        per_radian = 180.0 / np.pi if spec.compiler.degree else 1.0
        hinge = mujoco.mjtJoint.mjJNT_HINGE
        for joint in spec.joints:
            if joint.name not in known:
                raise ModelError(
                    "MuJoCo plant: the file has a movable joint the robot does not "
                    "(a locked joint?)",
                    file=robot.source,
                    element=f"joint '{joint.name}'",
                    hint="the MuJoCo plant does not support --lock / locked_joints; "
                    "fix the joint in the file instead",
                )
            pj = model.joints[model.getJointId(joint.name)]
            iv, iq = pj.idx_v, pj.idx_q
            rest = q_rest[iq] if pj.nq == 1 else np.arctan2(q_rest[iq + 1], q_rest[iq])
            joint.stiffness[:] = 0.0
            joint.damping[:] = 0.0
            joint.stiffness[0] = k_all[iv]
            joint.damping[0] = c_all[iv]
            joint.springref = float(rest) * (per_radian if joint.type == hinge else 1.0)
            joint.armature = float(model.armature[iv])
            joint.frictionloss = 0.0
            joint.springdamper[:] = 0.0
            joint.springyield = 0.0
            joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        bodies = [b.name for b in spec.bodies]
        for link, factor in link_mass:
            body = spec.body(link)
            if body is None:
                raise ModelError(
                    f"MuJoCo plant: no body for link '{link}'",
                    file=robot.source,
                    hint=f"bodies: {', '.join(bodies)}",
                )
            body.mass *= factor
            if np.isnan(body.fullinertia[0]):
                body.inertia *= factor
            else:
                body.fullinertia *= factor

    def _index(self, m) -> None:
        """Maps between Pinocchio's (q, v) and MuJoCo's (qpos, qvel)."""
        mujoco, model = self._mj, self.robot.model
        self._qadr, self._dof, self._unit = [], [], []
        for jid in range(1, model.njoints):
            name = model.names[jid]
            joint = model.joints[jid]
            mj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            kind = int(m.jnt_type[mj]) if mj >= 0 else None
            hinge, slide = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
            if mj < 0 or joint.nv != 1 or kind not in (hinge, slide):
                raise ModelError(
                    "MuJoCo plant: only revolute, continuous and prismatic joints that "
                    "MuJoCo reads as hinge or slide joints are supported",
                    file=self.robot.source,
                    element=f"joint '{name}'",
                )
            self._qadr.append(m.jnt_qposadr[mj])
            self._dof.append(m.jnt_dofadr[mj])
            self._unit.append(joint.nq == 2)  # continuous: (cos, sin) in Pinocchio
        self._qadr = np.array(self._qadr, dtype=int)
        self._dof = np.array(self._dof, dtype=int)
        self._unit = np.array(self._unit, dtype=bool)
        self._euclidean = not self._unit.any()
        self._iq = np.array([model.joints[j].idx_q for j in range(1, model.njoints)])

    def _check_kinematics(self) -> None:
        """Every body of the robot's model is where MuJoCo puts it at a test state (a joint
        ``ref`` or a welded root body read differently would show here)."""
        mujoco, m, d = self._mj, self.model, self.data
        model = self.robot.model
        data = model.createData()
        q_mj = np.random.default_rng(1).uniform(-1.0, 1.0, m.nq)
        d.qpos[:] = q_mj
        mujoco.mj_kinematics(m, d)
        pin.framesForwardKinematics(model, data, self._to_pin(d.qpos))
        worst, where = 0.0, ""
        for fid, frame in enumerate(model.frames):
            if frame.type != pin.FrameType.BODY:
                continue
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, frame.name)
            if bid <= 0:
                continue
            gap = float(np.abs(data.oMf[fid].translation - d.xpos[bid]).max())
            if gap > worst:
                worst, where = gap, frame.name
        if worst > KINEMATICS_CHECK_TOL_M:
            raise ModelError(
                f"MuJoCo puts body '{where}' {worst:.3g} m from where the toolkit's model "
                "(Pinocchio's reading of the file) does",
                file=self.robot.source,
                hint="the two readers of the file disagree on its kinematics; report it",
            )
        mujoco.mj_resetData(m, d)

    def _check_passive(self) -> None:
        """MuJoCo's passive force equals ``Robot.passive_torque`` at a test state."""
        mujoco, m, d = self._mj, self.model, self.data
        rng = np.random.default_rng(0)
        q_mj = rng.uniform(-1.0, 1.0, m.nq)
        v_mj = rng.uniform(-1.0, 1.0, m.nv)
        d.qpos[:], d.qvel[:] = q_mj, v_mj
        mujoco.mj_forward(m, d)
        q, v = self._to_pin(d.qpos), self._to_pin_v(d.qvel)
        expected = self.robot.passive_torque(q, v)
        got = self._to_pin_v(d.qfrc_passive)
        if not np.allclose(got, expected, rtol=PASSIVE_CHECK_TOL, atol=PASSIVE_CHECK_TOL):
            raise ModelError(
                f"MuJoCo's passive joint force {got} differs from the toolkit's "
                f"-k (q - q_rest) - c q' = {expected}",
                file=self.robot.source,
                hint="this MuJoCo version sets joint springs differently; report it",
            )
        mujoco.mj_resetData(m, d)

    # -- conversions -----------------------------------------------------------------
    def _to_pin(self, qpos: np.ndarray) -> np.ndarray:
        if self._euclidean:
            return qpos[self._qadr].copy()
        q = np.empty(self.robot.model.nq)
        for angle, iq, unit in zip(qpos[self._qadr], self._iq, self._unit):
            if unit:
                q[iq], q[iq + 1] = np.cos(angle), np.sin(angle)
            else:
                q[iq] = angle
        return q

    def _to_pin_v(self, x: np.ndarray) -> np.ndarray:
        return x[self._dof].copy()

    def _set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        d = self.data
        if self._euclidean:
            d.qpos[self._qadr] = q
        else:
            for adr, iq, unit in zip(self._qadr, self._iq, self._unit):
                d.qpos[adr] = np.arctan2(q[iq + 1], q[iq]) if unit else q[iq]
        d.qvel[self._dof] = v

    # -- stepping ----------------------------------------------------------------------
    def _control(self, m, d) -> None:
        """``mjcb_control``: the torque at the stage MuJoCo is evaluating."""
        tau = self._torque(d.time, self._to_pin(d.qpos), self._to_pin_v(d.qvel))
        self._tau = tau
        d.qfrc_applied[self._dof] = self._H @ tau

    @contextlib.contextmanager
    def _callback(self, install: bool) -> Iterator[None]:
        if not install:
            yield
            return
        mujoco = self._mj
        previous = mujoco.get_mjcb_control()
        mujoco.set_mjcb_control(self._control)
        try:
            yield
        finally:
            mujoco.set_mjcb_control(previous)

    def start(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque
    ) -> tuple[np.ndarray, np.ndarray]:
        """Set the state, evaluate the first RK4 stage (``mj_forward``) with its torque."""
        d = self.data
        self._torque = torque
        d.time = t
        self._set_state(q, v)
        d.qfrc_applied[:] = 0.0
        with self._callback(True):
            self._mj.mj_forward(self.model, d)
        if self._watch.due(t):
            self._watch.check(t, q, v, self._tau)
            self._choose_integrator()
        return self._to_pin_v(d.qacc), self._tau

    def advance(self) -> tuple[np.ndarray, np.ndarray]:
        """Stages 2-4 and the update: MuJoCo's ``mj_RungeKutta(m, d, 4)``; on a stiff arm
        ``mj_implicit`` in each sub-step, the torque asked at each sub-step's start."""
        d = self.data
        with self._callback(self.stage_torque):
            if self._implicit:
                t_end = d.time + self.dt_s
                for i in range(self._count):
                    if i > 0:  # (the first sub-step's forward pass is the step start's)
                        self._mj.mj_forward(self.model, d)
                    self._mj.mj_implicit(self.model, d)
                d.time = t_end
            else:
                self._mj.mj_RungeKutta(self.model, d, 4)
        for name, adr in self._wrapped:
            deflection = d.qpos[adr] - self.model.qpos_spring[adr]
            if abs(deflection) > np.pi:
                raise ModelError(
                    f"the continuous passive joint '{name}' turned {deflection:.3g} rad from "
                    "its rest position: beyond pi, MuJoCo's spring (on the angle) and the "
                    "toolkit's (on the wrapped deflection) differ",
                    file=self.robot.source,
                    element=f"joint '{name}'",
                    hint="use the Pinocchio plant for this motion",
                )
        return self._to_pin(d.qpos), self._to_pin_v(d.qvel)

    # -- inspection ----------------------------------------------------------------------
    def body_position(self, q: np.ndarray, body: str) -> np.ndarray:
        """World position of a body's origin at q by MuJoCo's kinematics [m], shape (3,)."""
        mujoco, d = self._mj, self.data
        self._set_state(q, np.zeros(self.robot.nv))
        mujoco.mj_kinematics(self.model, d)
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            raise ModelError(f"MuJoCo plant: no body '{body}'", file=self.robot.source)
        return d.xpos[bid].copy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """MuJoCo's joint-space inertia matrix at q in Pinocchio's order [kg m^2]."""
        mujoco, m, d = self._mj, self.model, self.data
        self._set_state(q, np.zeros(self.robot.nv))
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        return full[np.ix_(self._dof, self._dof)]
