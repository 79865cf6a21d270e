"""MuJoCo as an independent plant: the same robot file, another engine, the same motion."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from predictive_control.errors import ModelError, ModelWarning
from predictive_control.experiments.benchmark import BenchmarkConfig, run_case
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.model_error import ModelScale, scaled_robot
from predictive_control.model.passive_joints import PassiveJoint
from predictive_control.model.robot import load_robot
from predictive_control.sim.plants import PinocchioPlant, PlantSpec
from predictive_control.sim.simulator import SimulationSettings, ZeroTorque, simulate
from predictive_control.task.trajectory import HalfCircle

mujoco = pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")
from predictive_control.sim.mujoco_plant import MujocoPlant  # noqa: E402

ENGINE_AGREEMENT_RAD = 1e-6
"""Issue 15: zero-torque states of the two engines after 1 s at a 1 ms step (two
independent implementations of the same RK4 on the same file; measured ~1e-14 rad)."""
ENGINE_AGREEMENT_TIGHT = 1e-11
"""What the engines actually reach on these arms (measured 9e-15 rad on the UR5): a
tighter guard, so that a lost digit (e.g. a parameter read differently) shows."""
MIN_MOTION_RAD = 0.1
"""The free motion must be large enough for the comparison to mean something."""
MODEL_TOL = 1e-12
"""Mass matrices, passive forces and kinematics of the two engines (rounding only)."""
ENERGY_TOL_J = 1e-6
"""Energy balance of 1 s of RK4 at 1 ms on MuJoCo's own energy (measured 1.8e-8 J of 29 J
dissipated; the
dissipated work is integrated by Simpson's rule from the 1 ms samples)."""
CLOSED_LOOP_TOL = 0.01
"""Issue 15: the 3DoF benchmark RMS on the MuJoCo plant within 1 % of the Pinocchio
plant's (measured: 5e-15 relative with the torque at every stage)."""
HOLD_DIFFERENCE_RAD = 1e-6
"""Holding the step start's torque over the step must change a fast open-loop motion by
more than this (it changes it by ~1e-4 rad), so the stage callback demonstrably acts."""

UR5_PASSIVE = [
    PassiveJoint("wrist_1_joint", stiffness=20, damping=1, rest_position=-1.8),
    PassiveJoint("wrist_2_joint", stiffness=10, damping=0.5, rest_position=-1.57),
]
UR5_Q0 = np.array([0, -1.2, 1.5, -1.8, -1.57, 0])
_MJCF_ARM = Path(__file__).resolve().parent.parent / "robots" / "planar_3dof_mjcf.xml"


def _robot(name: str):
    if name == "ur5":
        return load_robot("ur5", passive=UR5_PASSIVE, load_visuals=False), UR5_Q0.copy()
    robot = load_robot(f"planar_{name}", load_visuals=False)  # 3dof_mjcf: the MJCF arm
    q0 = robot.neutral().copy()
    q0[robot.passive_v] += 0.5  # deflected springs: the arm swings
    q0[0] += 0.3
    return robot, q0


def _free_motion(robot, q0, plant, duration_s=1.0):
    dynamics = PartitionedDynamics(robot)
    trajectory = HalfCircle(center=(0, 0, 0), radius=0.1, duration_s=1.0)
    settings = SimulationSettings(duration_s=duration_s, dt_s=1e-3)
    return simulate(
        dynamics, ZeroTorque(robot.n_actuators), trajectory, q0, settings=settings, plant=plant
    )


@pytest.mark.parametrize("arm", ["3dof", "4dof", "ur5", "3dof_mjcf"])
def test_zero_torque_motion_agrees_between_engines(arm):
    """Zero-torque motion from the same state: Pinocchio's RK4 and MuJoCo's RK4 on the
    model MuJoCo compiles from the same file end 1 s later within 1e-6 rad (UR5: gravity
    and two passive wrist springs; the MJCF arm: MuJoCo's own format, motors removed)."""
    robot, q0 = _robot(arm)
    pin_run = _free_motion(robot, q0, "pinocchio")
    mj_run = _free_motion(robot, q0, "mujoco")
    assert pin_run.status == mj_run.status == "ok"
    assert mj_run.meta["plant"]["engine"] == "mujoco"
    assert np.ptp(pin_run.q, axis=0).max() > MIN_MOTION_RAD
    dq = np.abs(pin_run.q[-1] - mj_run.q[-1]).max()
    assert dq < ENGINE_AGREEMENT_RAD
    assert np.abs(pin_run.q - mj_run.q).max() < ENGINE_AGREEMENT_TIGHT
    assert np.abs(pin_run.v - mj_run.v).max() < 1e3 * ENGINE_AGREEMENT_TIGHT


H_GENERAL_3DOF = np.array([[1.0, 0.5], [0.2, 1.0], [0.3, -0.4]])
"""Two motors driving all three joints (qfrc_applied = H tau, not a selection)."""


@pytest.mark.parametrize(
    ("name", "options", "dq0"),
    [
        (
            "double_pendulum_continuous",
            {"passive": [PassiveJoint("joint2", 5.0, 0.3, 0.4)]},
            [0.7, -0.5],
        ),
        ("planar_3dof", {"actuation_matrix": H_GENERAL_3DOF}, [0.3, 0.3, 0.3]),
    ],
)
def test_driven_motion_agrees_for_continuous_joints_and_coupled_motors(name, options, dq0):
    """Driven by an open-loop torque 2 sin(20 t) for 1 s: a continuous passive joint under
    gravity ((cos, sin) in Pinocchio, an angle in MuJoCo) and a coupled actuation matrix
    move the same on both engines (one RK4 step of 1 ms on each)."""
    with warnings.catch_warnings():  # the pendulum's motor damping is named, not modelled
        warnings.simplefilter("ignore", ModelWarning)
        robot = load_robot(name, load_visuals=False, **options)
    dynamics = PartitionedDynamics(robot)
    q0 = pin.integrate(robot.model, pin.neutral(robot.model), np.array(dq0))

    class Sine(ZeroTorque):
        def torque(self, t, q, v):
            return np.full(robot.n_actuators, 2.0 * np.sin(20.0 * t))

    trajectory = HalfCircle(center=(0, 0, 0), radius=0.1, duration_s=1.0)
    st = SimulationSettings(duration_s=1.0, dt_s=1e-3)
    # The same single RK4 step on both engines: the pendulum's damper on its light link
    # nears the sub-step bound (h |lambda| ~ 0.5), where the plants would part ways.
    plants = (PinocchioPlant(dynamics.create_data(), 1e-3, substeps=1),
              MujocoPlant(dynamics.create_data(), 1e-3, integrator="rk4"))  # fmt: skip
    runs = [
        simulate(dynamics, Sine(robot.n_actuators), trajectory, q0, settings=st, plant=p)
        for p in plants
    ]
    assert runs[0].status == runs[1].status == "ok"
    assert np.ptp(runs[0].v, axis=0).max() > MIN_MOTION_RAD
    gap = max(np.abs(pin.difference(robot.model, a, b)).max() for a, b in zip(*(r.q for r in runs)))
    assert gap < ENGINE_AGREEMENT_TIGHT


def test_continuous_spring_beyond_pi_stops_the_mujoco_run():
    """A continuous passive joint driven more than pi from its rest: the conventions part,
    and the MuJoCo plant ends the run naming the joint instead of going on silently."""
    with pytest.warns(ModelWarning, match="damping"):
        robot = load_robot(
            "double_pendulum_continuous",
            passive=[PassiveJoint("joint2", 0.1, 0.0, 0.0)],
            load_visuals=False,
        )
    q0 = pin.integrate(robot.model, pin.neutral(robot.model), np.array([0.0, 3.0]))
    result = simulate(
        PartitionedDynamics(robot),
        ZeroTorque(1),
        HalfCircle(center=(0, 0, 0), radius=0.1, duration_s=1.0),
        q0,
        v0=np.array([0.0, 5.0]),
        settings=SimulationSettings(duration_s=0.5, dt_s=1e-3),
        plant="mujoco",
    )
    assert result.status == "diverged"
    assert "joint2" in result.message and "pi" in result.message


def test_mjcf_armature_is_in_both_plants(tmp_path):
    """An MJCF joint's armature (which Pinocchio reads into its model) is the MuJoCo plant's
    too: with armature 0.3 on A1 the free motions agree (dropping it: 9e-3 rad apart)."""
    text = _MJCF_ARM.read_text().replace('<joint name="A1"/>', '<joint name="A1" armature="0.3"/>')
    path = tmp_path / "armature.xml"
    path.write_text(text)
    robot = load_robot(path, load_visuals=False)
    assert robot.model.armature[0] == 0.3
    q0 = robot.neutral() + np.array([0.3, 0.0, 0.5])
    pin_run = _free_motion(robot, q0, "pinocchio")
    mj_run = _free_motion(robot, q0, "mujoco")
    assert np.abs(pin_run.q - mj_run.q).max() < ENGINE_AGREEMENT_TIGHT


def test_mujoco_energy_balance_of_the_free_ur5():
    """On MuJoCo's own energy (gravity + springs, kinetic): E(1 s) + int c q'^2 dt = E(0)
    for the falling UR5 with damped wrist springs, independently of Pinocchio."""
    robot, q0 = _robot("ur5")
    plant = MujocoPlant(PartitionedDynamics(robot), 1e-3)
    m, d = plant.model, plant.data
    m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    run = _free_motion(robot, q0, plant)

    def energy(q, v):
        plant._set_state(q, v)
        mujoco.mj_forward(m, d)
        return float(d.energy[0] + d.energy[1])

    damping = -np.diag(robot.passive_torque_derivatives()[1])
    power = (run.v**2) @ damping
    dissipated = _simpson(power, 1e-3)
    assert dissipated > 1e-3  # the dampers work
    balance = energy(run.q[-1], run.v[-1]) + dissipated - energy(run.q[0], run.v[0])
    assert abs(balance) < ENERGY_TOL_J


def _simpson(y: np.ndarray, h: float) -> float:
    assert (y.size - 1) % 2 == 0
    return float(h / 3 * (y[0] + y[-1] + 4 * y[1:-1:2].sum() + 2 * y[2:-1:2].sum()))


@pytest.mark.parametrize("arm", ["3dof", "ur5"])
def test_mujoco_passive_force_is_the_toolkits(arm):
    """MuJoCo's joint stiffness / springref / damping give -k (q - q_rest) - c q' with the
    toolkit's signs, at random states (UR5: non-zero rest positions)."""
    robot, _ = _robot(arm)
    plant = MujocoPlant(PartitionedDynamics(robot), 1e-3)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, v = rng.uniform(-2, 2, robot.nq), rng.uniform(-3, 3, robot.nv)
        plant._set_state(q, v)
        mujoco.mj_forward(plant.model, plant.data)
        got = plant._to_pin_v(plant.data.qfrc_passive)
        np.testing.assert_allclose(got, robot.passive_torque(q, v), atol=MODEL_TOL)
    assert np.all(plant.model.dof_armature == 0) and np.all(plant.model.dof_frictionloss == 0)
    assert plant.model.ngeom == 0  # geometry stripped: no mesh file was needed


def test_motor_joint_damping_and_friction_of_the_file_are_not_in_the_plant(tmp_path):
    """<dynamics damping friction> on a motor-driven joint: the toolkit ignores it, so
    the MuJoCo plant has no damping or friction loss there (and passes the force check)."""
    robot, _ = _robot("3dof")
    text = Path(robot.source).read_text()
    marker = '<joint name="A1" type="revolute">'
    assert marker in text
    text = text.replace(marker, marker + '<dynamics damping="0.7" friction="0.3"/>', 1)
    path = tmp_path / "damped_motor.urdf"
    path.write_text(text)
    with pytest.warns(ModelWarning, match="damping"):
        damped = load_robot(path, load_visuals=False)
    plant = MujocoPlant(PartitionedDynamics(damped), 1e-3)
    assert plant.model.dof_damping.tolist() == [0.0, 0.0, 2.0]
    assert plant.model.dof_frictionloss.tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(("arm", "body"), [("3dof", "tcp"), ("ur5", "tool0")])
def test_mujoco_kinematics_and_inertia_are_pinocchios(arm, body):
    """MuJoCo's TCP body position and joint-space inertia equal Pinocchio's at random q
    (fixed joints and frames handled, inertias the file's)."""
    robot, _ = _robot(arm)
    dynamics = PartitionedDynamics(robot)
    plant = MujocoPlant(dynamics, 1e-3)
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(-2, 2, robot.nq)
        np.testing.assert_allclose(
            plant.body_position(q, body), dynamics.tcp_position(q), atol=MODEL_TOL
        )
        np.testing.assert_allclose(plant.mass_matrix(q), dynamics.mass_matrix(q), atol=MODEL_TOL)


def test_mujoco_link_mass_scaling_matches_pinocchios():
    """mass:LINK on MuJoCo's bodies gives the inertia matrix of the Pinocchio plant robot
    scaled the same way (a link on a moving joint and a fixed link)."""
    robot, _ = _robot("3dof")
    scale = ModelScale(link_mass=(("tip", 1.2), ("link2", 0.7)))
    dynamics = PartitionedDynamics(scaled_robot(robot, scale))
    plant = MujocoPlant(dynamics, 1e-3, link_mass=scale.link_mass)
    q = np.array([0.3, -0.8, 1.1])
    nominal = PartitionedDynamics(robot).mass_matrix(q)
    assert np.abs(dynamics.mass_matrix(q) - nominal).max() > 0.1
    np.testing.assert_allclose(plant.mass_matrix(q), dynamics.mass_matrix(q), atol=MODEL_TOL)


def test_time_varying_torque_is_applied_at_every_stage():
    """With an open-loop torque sin(40 t), the MuJoCo plant's stage callback reproduces the
    Pinocchio plant (torque at every RK4 stage); holding the step start's torque does not."""
    robot, q0 = _robot("3dof")
    dynamics = PartitionedDynamics(robot)

    class Sine(ZeroTorque):
        def torque(self, t, q, v):
            return np.full(robot.n_actuators, 20.0 * np.sin(40.0 * t))

    trajectory = HalfCircle(center=(0, 0), radius=0.1, duration_s=1.0)
    st = SimulationSettings(duration_s=0.3, dt_s=1e-3)

    def run(plant):
        return simulate(dynamics, Sine(2), trajectory, q0, settings=st, plant=plant)

    reference = run("pinocchio")
    staged = run(MujocoPlant(dynamics, 1e-3))
    held = run(MujocoPlant(dynamics, 1e-3, stage_torque=False))
    assert np.abs(staged.q - reference.q).max() < ENGINE_AGREEMENT_TIGHT
    assert np.abs(held.q - reference.q).max() > HOLD_DIFFERENCE_RAD
    assert mujoco.get_mjcb_control() is None  # the process-global callback is restored


def test_controller_failure_inside_mujocos_step_ends_the_run_as_diverged():
    """A non-finite torque at an RK4 stage inside mj_RungeKutta ends the run as diverged
    with the reason (the exception crosses MuJoCo's callback), and frees the callback."""
    robot, q0 = _robot("3dof")
    dynamics = PartitionedDynamics(robot)

    class Bad(ZeroTorque):
        def torque(self, t, q, v):
            return np.full(2, np.nan if t > 0.0102 else 0.0)

    trajectory = HalfCircle(center=(0, 0), radius=0.1, duration_s=1.0)
    st = SimulationSettings(duration_s=0.1, dt_s=1e-3)
    result = simulate(dynamics, Bad(2), trajectory, q0, settings=st, plant="mujoco")
    assert result.status == "diverged"
    assert "non-finite torque" in result.message
    assert result.diverged_at_s == pytest.approx(0.010)
    assert mujoco.get_mjcb_control() is None


def test_mujoco_plant_refuses_a_locked_joint():
    """A joint locked in the controller's robot is still movable in the file MuJoCo reads:
    the plant refuses it, naming the joint."""
    robot = load_robot("planar_3dof", locked_joints={"A1": 0.2}, load_visuals=False)
    with pytest.raises(ModelError, match="joint 'A1'"):
        MujocoPlant(PartitionedDynamics(robot), 1e-3)


@pytest.mark.slow
def test_benchmark_closed_loop_on_mujoco_within_one_percent():
    """3DoF benchmark, multi-segment controller planning with Pinocchio: the RMS error on the
    MuJoCo plant is within 1 % of the Pinocchio plant's (10 s)."""
    pin_run = run_case("3dof", "vpc-multisegment", BenchmarkConfig())
    mj_run = run_case("3dof", "vpc-multisegment", BenchmarkConfig(plant=PlantSpec("mujoco")))
    assert pin_run.status == mj_run.status == "ok"
    assert mj_run.rms_error() == pytest.approx(pin_run.rms_error(), rel=CLOSED_LOOP_TOL)
    assert mj_run.max_error() == pytest.approx(pin_run.max_error(), rel=CLOSED_LOOP_TOL)
