"""Model error: the plant robot derived from the controller's (scaled springs, dampers and
link masses) or loaded from another file with the same joints."""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from predictive_control import MultiSegmentSettings
from predictive_control.errors import ModelError, ModelWarning, PassiveJointError, SettingsError
from predictive_control.experiments.benchmark import BenchmarkConfig, run_case
from predictive_control.model.model_error import (
    ModelScale,
    as_scale,
    check_same_joints,
    load_plant_robot,
    parse_scale,
    scaled_robot,
)
from predictive_control.model.robot import load_robot
from predictive_control.sim.plants import PlantSpec

MODEL_TOL = 1e-12
"""Scaled model vs the hand-edited file: the same numbers up to rounding."""
ISSUE_TOL_MM = 0.005
"""Issue 15's figures are printed to 0.01 mm."""

SPATIAL = """<?xml version="1.0"?>
<robot name="spatial" xmlns:pc="urn:predictive-control:urdf:1">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0.1 0.2 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0.1 0.02 -0.03" rpy="0.4 -0.2 0.7"/>
      <mass value="{m1}"/>
      <inertia ixx="{a}" ixy="{b}" ixz="{c}" iyy="{d}" iyz="{e}" izz="{f}"/>
    </inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0" rpy="0 0.5 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/>
    <dynamics damping="0.3"/>
    <pc:passive stiffness="4" rest_position="0.2"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="0.15 0 0"/><mass value="1"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="fix" type="fixed">
    <parent link="l2"/><child link="payload"/>
    <origin xyz="0.3 0.05 0" rpy="0.3 0 -0.6"/>
  </joint>
  <link name="payload">
    <inertial>
      <origin xyz="0.02 0 0.01" rpy="0 0.9 0"/>
      <mass value="{m2}"/>
      <inertia ixx="{g}" ixy="0" ixz="0" iyy="{h}" iyz="0" izz="{i}"/>
    </inertial>
  </link>
</robot>
"""
L1 = {"a": 0.02, "b": 0.001, "c": -0.002, "d": 0.03, "e": 0.0015, "f": 0.025}
PAYLOAD = {"g": 0.004, "h": 0.006, "i": 0.005}


def _spatial(tmp_path, name, s1=1.0, s2=1.0):
    values = {k: s1 * v for k, v in L1.items()} | {k: s2 * v for k, v in PAYLOAD.items()}
    path = tmp_path / f"{name}.urdf"
    path.write_text(SPATIAL.format(m1=2.0 * s1, m2=0.8 * s2, **values))
    return load_robot(path, load_visuals=False)


def _same_dynamics(a, b):
    rng = np.random.default_rng(0)
    da, db = a.model.createData(), b.model.createData()
    for _ in range(5):
        q, v, acc = (rng.uniform(-1.5, 1.5, a.nv) for _ in range(3))
        np.testing.assert_allclose(
            pin.crba(a.model, da, q), pin.crba(b.model, db, q), atol=MODEL_TOL
        )
        np.testing.assert_allclose(
            pin.rnea(a.model, da, q, v, acc), pin.rnea(b.model, db, q, v, acc), atol=MODEL_TOL
        )
        np.testing.assert_allclose(a.passive_torque(q, v), b.passive_torque(q, v), atol=MODEL_TOL)


def test_scaled_masses_equal_a_hand_edited_file_with_rotated_frames(tmp_path):
    """mass:LINK scales the link's mass and central inertia (rotated inertial frames, a
    link on a moving joint and one behind a rotated fixed joint): the model equals the
    file with those numbers edited by hand, under gravity."""
    nominal = _spatial(tmp_path, "nominal")
    edited = _spatial(tmp_path, "edited", s1=1.3, s2=0.6)
    scaled = scaled_robot(nominal, parse_scale(["mass:l1=1.3", "mass:payload=0.6"]))
    _same_dynamics(scaled, edited)
    with pytest.raises(AssertionError):
        _same_dynamics(nominal, edited)  # the edit matters


def test_scaled_springs_and_tip_equal_the_hand_edited_benchmark_file(tmp_path):
    """stiffness=0.8, damping=1.5, mass:tip=1.2 on the 3DoF arm equal its URDF with k, c and
    the tip mass edited (the issue's way of asking the question)."""
    robot = load_robot("planar_3dof", load_visuals=False)
    text = Path(robot.source).read_text()
    text = text.replace('<mass value="10"/>', '<mass value="12"/>')
    text = text.replace('stiffness="10"', 'stiffness="8"').replace('damping="2"', 'damping="3"')
    path = tmp_path / "edited.urdf"
    path.write_text(text)
    edited = load_robot(path, load_visuals=False)
    scaled = scaled_robot(robot, parse_scale(["stiffness=0.8", "damping=1.5", "mass:tip=1.2"]))
    _same_dynamics(scaled, edited)
    assert scaled.passive_joints[0].stiffness == pytest.approx(8.0)
    assert robot.passive_joints[0].stiffness == 10.0  # the controller's robot is untouched


def test_per_joint_factors_multiply_the_whole_arm_factor():
    """stiffness=0.5 and stiffness:A4=2 give A2 half and A4 its nominal stiffness."""
    robot = load_robot("planar_4dof", load_visuals=False)
    scaled = scaled_robot(robot, parse_scale(["stiffness=0.5", "stiffness:A4=2", "damping:A2=0"]))
    by_name = {p.name: p for p in scaled.passive_joints}
    assert by_name["A2"].stiffness == pytest.approx(8.0)
    assert by_name["A4"].stiffness == pytest.approx(8.0)
    assert by_name["A2"].damping == 0.0 and by_name["A4"].damping == pytest.approx(2.0)


def test_identity_scale_is_the_robot_itself():
    """No factor (or all 1): the plant robot is the controller's object."""
    robot = load_robot("planar_3dof", load_visuals=False)
    assert scaled_robot(robot, ModelScale()) is robot
    assert scaled_robot(robot, parse_scale(["stiffness=1"])) is robot
    assert ModelScale().describe() == "nominal"


@pytest.mark.parametrize(
    ("items", "match"),
    [
        (["stiffnes=0.8"], "write stiffness=F"),
        (["mass=1.2"], "mass needs a link"),
        (["mass:tip=0"], "> 0"),
        (["damping=-1"], ">= 0"),
        (["stiffness=abc"], "not a number"),
        (["stiffness=inf"], "finite"),
        (["mass:tip=1.1", "mass:tip=1.2"], "given twice"),
    ],
)
def test_bad_scale_items_are_refused(items, match):
    """Malformed --plant-scale items fail with the item and the form to write."""
    with pytest.raises(SettingsError, match=match):
        parse_scale(items)


def test_scale_from_a_mapping_and_a_string_list():
    """The API takes {"stiffness": 0.8, "mass:tip": 1.2} or ["stiffness=0.8", ...]."""
    a = as_scale({"stiffness": 0.8, "mass:tip": 1.2})
    b = as_scale(["mass:tip=1.2", "stiffness=0.8"])
    assert a == b == ModelScale(stiffness=0.8, link_mass=(("tip", 1.2),))
    with pytest.raises(SettingsError):
        as_scale("stiffness=0.8")


def test_unknown_or_immovable_links_and_joints_are_named():
    """mass of an unknown link lists the links; of the base says it does not move; a
    per-joint factor on a motor-driven joint lists the passive joints."""
    robot = load_robot("planar_3dof", load_visuals=False)
    with pytest.raises(ModelError, match=r"no such link.*links: base, link1"):
        scaled_robot(robot, parse_scale(["mass:nope=2"]))
    with pytest.raises(ModelError, match="fixed to the world"):
        scaled_robot(robot, parse_scale(["mass:base=2"]))
    with pytest.raises(PassiveJointError, match="passive joints: A3"):
        scaled_robot(robot, parse_scale(["stiffness:A1=2"]))


def test_mass_scaling_of_an_mjcf_robot_says_what_to_do_instead():
    """mass:LINK reads the link's <inertial> from a URDF; on an MJCF robot it is refused
    with the alternative (a plant file)."""
    robot = load_robot("planar_3dof_mjcf", load_visuals=False)
    with pytest.raises(ModelError, match=r"URDF robots only.*--plant-robot"):
        scaled_robot(robot, parse_scale(["mass:tip=1.2"]))
    softer = scaled_robot(robot, parse_scale(["stiffness=0.5"]))
    assert softer.passive_joints[0].stiffness == 5.0
    assert softer.passive_joints[0].source == robot.passive_joints[0].source


def test_plant_file_with_other_joints_is_refused_naming_both_files(tmp_path):
    """--plant-robot with a renamed joint / a joint made motor-driven: the error names the
    plant file, the joint and the controller's file."""
    robot = load_robot("planar_3dof", load_visuals=False)
    text = Path(robot.source).read_text()
    renamed = tmp_path / "renamed.urdf"
    renamed.write_text(text.replace('name="A2"', 'name="B2"'))
    with pytest.raises(ModelError) as info:
        load_plant_robot(str(renamed), robot)
    message = str(info.value)
    assert str(renamed) in message and robot.source in message and "'B2'" in message
    motor = tmp_path / "motor.urdf"
    motor.write_text(text.replace('<pc:passive stiffness="10" rest_position="0.0"/>', ""))
    with warnings.catch_warnings():  # A3's damping is now a motor joint's: named, not modelled
        warnings.simplefilter("ignore", ModelWarning)
        with pytest.raises(ModelError, match=r"joint 'A3'.*motor-driven"):
            load_plant_robot(str(motor), robot)


def test_plant_file_with_the_same_joints_is_accepted(tmp_path):
    """A plant file differing only in numbers passes the joint check and is used."""
    robot = load_robot("planar_3dof", load_visuals=False)
    heavier = tmp_path / "heavier.urdf"
    heavier.write_text(
        Path(robot.source).read_text().replace('<mass value="10"/>', '<mass value="11"/>')
    )
    plant = load_plant_robot(str(heavier), robot)
    check_same_joints(robot, plant)
    assert plant.model.inertias[3].mass == pytest.approx(robot.model.inertias[3].mass + 1.0)


@pytest.mark.slow
def test_stiffness_error_reproduces_the_issues_hand_edited_run():
    """Multi-segment controller on the nominal model (without the disturbance observer,
    as when the issue measured it), plant springs -20 %: 7.87 / 28.29 mm RMS / max, the
    figures issue 15 measured by editing the URDF by hand."""
    blind = replace(MultiSegmentSettings(), disturbance_observer=False)
    config = BenchmarkConfig(plant=PlantSpec(scale=ModelScale(stiffness=0.8)), multisegment=blind)
    result = run_case("3dof", "vpc-multisegment", config)
    assert result.status == "ok"
    assert 1000 * result.rms_error() == pytest.approx(7.87, abs=ISSUE_TOL_MM)
    assert 1000 * result.max_error() == pytest.approx(28.29, abs=ISSUE_TOL_MM)
    assert result.meta["plant"]["scale"] == "stiffness=0.8"
