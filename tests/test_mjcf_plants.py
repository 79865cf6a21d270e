"""An MJCF robot with rotor inertia, springs, gravity, joint ref offsets and a welded base
means one thing to both plants and to the controller's model: the same motion on Pinocchio
and MuJoCo, the same mass matrix in every pass that computes it, the bodies where MuJoCo
puts them."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from predictive_control.errors import ModelError, ModelWarning, UnsupportedModelError
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.robot import load_robot
from predictive_control.sim.plants import PinocchioPlant
from predictive_control.sim.simulator import SimulationSettings, ZeroTorque, simulate
from predictive_control.task.trajectory import HalfCircle

mujoco = pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")
from predictive_control.sim.mujoco_plant import MujocoPlant  # noqa: E402

FIXTURES = Path(__file__).parent / "fixtures"
CASSIE = FIXTURES / "mjcf_cassie_leg.xml"
ARM = FIXTURES / "mjcf_two_link_arm.xml"
ENGINE_FLOOR_RAD = 1e-12
"""Issue 27's floor for the two plants' zero-torque motion over 1 s at a 1 ms step. Both
integrate the same classical RK4 (same step, same stages), so they part by rounding only:
per stage the accelerations differ by about cond(M) x eps ~ 2e3 x 1.1e-16 relative (Cassie's
leg: M's eigenvalues 8.7e-4 ... 1.8), which integrated over 1 s bounds the gap by ~1e-11
rad if every rounding error pushed the same way; they do not, and the measured gap is
7e-16 rad (Cassie) and 4e-16 rad (the arm)."""
MIN_MOTION_RAD = 0.1
"""The free motion must be large for the comparison to mean something."""
ARMATURE_EFFECT_RAD = 1e-4
"""Dropping the rotor inertia from MuJoCo's plant moves the motion by more than this
(measured 2.1 rad on the leg, 0.9 rad on the arm): the comparison sees the armature."""
MODEL_TOL = 1e-12
"""The toolkit's and MuJoCo's mass matrices and inverse dynamics (rounding only)."""
KINEMATICS_TOL_M = 1e-12
"""Positions of bodies and sites by the two readers of one file [m] (rounding)."""


def _load(path, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        return load_robot(path, load_visuals=False, **options)


def _start(robot) -> np.ndarray:
    """Springs at rest, every other joint turned by +-0.3 rad: gravity swings the leg."""
    q0 = robot.neutral().copy()
    sprung = {p.name for p in robot.passive_joints if p.stiffness > 0}
    for i, name in enumerate(robot.joint_names):
        if name not in sprung:
            q0[i] += 0.3 * (-1) ** i
    return q0


def _free_motion(robot, plant):
    if plant == "pinocchio":  # one RK4 step of 1 ms on each engine (Cassie's heel spring,
        # 1218 rad/s, would take the plants' sub-steps: tests/test_stiff_plants.py)
        plant = PinocchioPlant(PartitionedDynamics(robot), 1e-3, substeps=1)
    elif plant == "mujoco":
        plant = MujocoPlant(PartitionedDynamics(robot), 1e-3, integrator="rk4")
    return simulate(
        PartitionedDynamics(robot),
        ZeroTorque(robot.n_actuators),
        HalfCircle(center=(0, 0, 0), radius=0.1, duration_s=1.0),
        _start(robot),
        settings=SimulationSettings(duration_s=1.0, dt_s=1e-3),
        plant=plant,
    )


@pytest.mark.parametrize("path", [CASSIE, ARM], ids=["cassie_leg", "two_link_arm"])
def test_zero_torque_motion_of_both_plants_agrees_with_armature_springs_and_gravity(path):
    """From the same state, Pinocchio's RK4 plant and MuJoCo's RK4 on MuJoCo's compile of
    the file stay within 1e-12 rad for 1 s (rotor inertia on the motor joints, Cassie's
    shin and heel springs, gravity, ref offsets, a base 1.1 m up); a MuJoCo plant without
    the rotor inertia parts from both, so the armature is part of what agrees."""
    robot = _load(path)
    assert np.all(robot.model.armature[robot.actuated_v] > 0)
    pin_run = _free_motion(robot, "pinocchio")
    mj_run = _free_motion(robot, "mujoco")
    assert pin_run.status == mj_run.status == "ok"
    assert np.ptp(pin_run.q, axis=0).max() > MIN_MOTION_RAD
    assert np.abs(pin_run.q - mj_run.q).max() < ENGINE_FLOOR_RAD
    no_rotor = MujocoPlant(PartitionedDynamics(robot), 1e-3, integrator="rk4")
    no_rotor.model.dof_armature[:] = 0.0
    assert np.abs(_free_motion(robot, no_rotor).q - pin_run.q).max() > ARMATURE_EFFECT_RAD


def test_every_pass_of_the_controllers_model_has_the_rotor_inertia():
    """On Cassie's leg the mass matrix and the inverse dynamics M q'' + C q' + g - tau_p of
    every pass the controller uses (CRBA, RNEA one point at a time, the one-point and the
    stacked RNEA-derivative passes, the stacked RNEA of Eq. (5)'s torques) equal MuJoCo's,
    whose mass matrix includes the joints' armature."""
    robot = _load(CASSIE)
    dynamics = PartitionedDynamics(robot)
    m = mujoco.MjModel.from_xml_path(str(CASSIE))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(27)
    K, f = 5, robot.nv
    Q, V, A = (rng.uniform(-0.5, 0.5, (K, f)) for _ in range(3))
    M_mj, ID_mj = np.empty((K, f, f)), np.empty((K, f))
    for k in range(K):
        d.qpos[:], d.qvel[:] = Q[k], V[k]
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M_mj[k])
        ID_mj[k] = M_mj[k] @ A[k] + d.qfrc_bias - robot.passive_torque(Q[k], V[k])
    assert np.all(np.diag(M_mj[0]) - np.diag(dynamics.mass_matrix(Q[0])) < MODEL_TOL)
    _, _, M_one, ID_one, _, _ = dynamics.linearise_many(Q[:1], V[:1], A[:1], robot.tcp_frame_id)
    _, _, M_many, ID_many, _, _ = dynamics.linearise_many(Q, V, A, robot.tcp_frame_id)
    for k in range(K):
        np.testing.assert_allclose(dynamics.mass_matrix(Q[k]), M_mj[k], rtol=0, atol=MODEL_TOL)
        np.testing.assert_allclose(
            dynamics.inverse_dynamics(Q[k], V[k], A[k]), ID_mj[k], rtol=0, atol=MODEL_TOL
        )
        np.testing.assert_allclose(M_many[k], M_mj[k], rtol=0, atol=MODEL_TOL)
        np.testing.assert_allclose(ID_many[k], ID_mj[k], rtol=0, atol=MODEL_TOL)
    np.testing.assert_allclose(M_one[0], M_mj[0], rtol=0, atol=MODEL_TOL)
    np.testing.assert_allclose(ID_one[0], ID_mj[0], rtol=0, atol=MODEL_TOL)
    torques = dynamics.torque_many(Q, V, A)
    np.testing.assert_allclose(torques, ID_mj @ dynamics.torque_map.T, rtol=0, atol=MODEL_TOL)


# -- the welded base and the sites, which Pinocchio 4.1's parser misplaces ----------------------
ROOT = """<mujoco model="rooted">
  <compiler angle="degree" eulerseq="zYx"/>
  <worldbody>
    <body name="base" pos="0.3 0.2 1.1" ORIENTATION>
      <inertial pos="0 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
      <site name="s0" pos="0.1 0.2 0.3"/>
      <body name="mid" pos="0.1 0 0.2" xyaxes="0 1 0 -1 0 0.3">
        <inertial pos="0 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
        <body name="link" pos="0 0 0.5">
          <joint name="j1" axis="0 1 0"/>
          <inertial pos="0.5 0 0" mass="1" diaginertia="0.1 0.1 0.1"/>
          <body name="tip" pos="1 0 0">
            <inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
            <body name="tip2" pos="0 0.2 0" zaxis="1 1 0">
              <inertial pos="0 0 0" mass="0.5" diaginertia="0.01 0.01 0.01"/>
              <frame pos="0 0.1 0" euler="10 0 30">
                <site name="tcp" pos="0.1 0.2 0.3" euler="0 40 0"/>
              </frame>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator><motor name="m" joint="j1"/></actuator>
</mujoco>
"""
ORIENTATIONS = {
    "euler": 'euler="20 90 -35"',
    "quat": 'quat="0.3 0.1 -0.5 0.7"',
    "axisangle": 'axisangle="1 2 3 40"',
    "xyaxes": 'xyaxes="1 1 0 0 1 1"',
    "zaxis": 'zaxis="0.2 -1 0.4"',
    "none": "",
}


@pytest.mark.parametrize("orientation", sorted(ORIENTATIONS))
def test_a_welded_rotated_base_and_nested_sites_are_where_mujoco_puts_them(orientation, tmp_path):
    """A welded base placed and turned in each of MJCF's orientation forms, a site in a
    body welded to a welded body and a site in a <frame>: every body and site frame, and
    the gravity torque on the joint, equal MuJoCo's."""
    path = tmp_path / "rooted.xml"
    path.write_text(ROOT.replace("ORIENTATION", ORIENTATIONS[orientation]), encoding="utf-8")
    robot = _load(path, tcp_frame="tcp")
    model, data = robot.model, robot.model.createData()
    q = np.array([0.3])
    pin.framesForwardKinematics(model, data, q)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    checked = 0
    for fid, frame in enumerate(model.frames):
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, frame.name)
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, frame.name)
        if frame.type == pin.FrameType.BODY and body > 0:
            position, rotation = d.xpos[body], d.xmat[body]
        elif frame.type == pin.FrameType.OP_FRAME and site >= 0:
            position, rotation = d.site_xpos[site], d.site_xmat[site]
        else:
            continue
        placement = data.oMf[fid]
        np.testing.assert_allclose(placement.translation, position, atol=KINEMATICS_TOL_M)
        np.testing.assert_allclose(placement.rotation.ravel(), rotation, atol=KINEMATICS_TOL_M)
        checked += 1
    assert checked == 7  # base, mid, link, tip, tip2, s0, tcp
    gravity = pin.computeGeneralizedGravity(model, data, q)
    np.testing.assert_allclose(gravity, d.qfrc_bias, atol=MODEL_TOL)


def test_a_second_moving_tree_beside_a_welded_base_is_refused(tmp_path):
    """Pinocchio builds only the first body under <worldbody>; the toolkit joins several
    moving trees under one body, but a welded base there would be misplaced: the file is
    refused naming the base (tests/test_mjcf_include.py has the trees it joins)."""
    text = ROOT.replace("ORIENTATION", "").replace(
        "  </worldbody>",
        '    <body name="other"><joint name="k1"/><inertial pos="0 0 0" mass="1" '
        'diaginertia="1 1 1"/></body>\n  </worldbody>',
    )
    path = tmp_path / "two_trees.xml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(UnsupportedModelError, match="top-level body 'base' is welded"):
        _load(path)


def test_the_mujoco_plant_stops_when_the_readers_disagree_on_the_kinematics():
    """A robot model whose first joint sits 1 mm off MuJoCo's reading of the same file: the
    MuJoCo plant refuses to build, naming the body, instead of simulating another robot."""
    robot = _load(ARM)
    shifted = robot.model.copy()
    shifted.jointPlacements[1].translation += np.array([0.001, 0.0, 0.0])
    with pytest.raises(ModelError, match=r"MuJoCo puts body '\w+' 0.001 m from"):
        MujocoPlant(PartitionedDynamics(dataclasses.replace(robot, model=shifted)), 1e-3)


DEGREE_SPRING_ARM = """<mujoco model="degree_spring">
  <compiler angle="degree" autolimits="true"/>
  <default>
    <geom type="capsule" size="0.02" density="1000"/>
    <default class="spring"><joint stiffness="5" damping="0.05" springref="10"/></default>
  </default>
  <worldbody>
    <body name="upper" pos="0 0 0.1">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-170 170" armature="0.01"/>
      <geom fromto="0 0 0 0.35 0 0"/>
      <body name="hand" pos="0.35 0 0">
        <joint name="wrist" class="spring" type="hinge" axis="0 1 0" range="-90 90"/>
        <geom fromto="0 0 0 0.15 0 0" size="0.03"/>
        <site name="tcp" pos="0.15 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="shoulder" gear="50" ctrlrange="-2 2"/></actuator>
</mujoco>"""


def test_a_spring_rest_in_degrees_means_the_same_to_both_plants(tmp_path):
    """A hinge's springref of 10 degrees (MuJoCo's default angle unit) is 0.1745 rad to the
    toolkit and to the MuJoCo plant, which writes its rest positions into the file's
    spec in the file's unit: from q = 0 (the spring deflected by 10 degrees, gravity on)
    the two plants' zero-torque motion stays within the engines' floor for 1 s (before,
    the MuJoCo plant took 0.1745 as degrees and stopped at its force check)."""
    path = tmp_path / "degree_spring.xml"
    path.write_text(DEGREE_SPRING_ARM)
    robot = _load(path)
    (spring,) = robot.passive_joints
    assert spring.rest_position == pytest.approx(np.radians(10.0), rel=1e-15)
    pin_run = _free_motion(robot, "pinocchio")
    mj_run = _free_motion(robot, "mujoco")
    assert pin_run.status == mj_run.status == "ok"
    assert np.ptp(pin_run.q, axis=0).max() > MIN_MOTION_RAD
    assert np.abs(pin_run.q - mj_run.q).max() < ENGINE_FLOOR_RAD
