"""MJCF <include> is expanded as MuJoCo expands it (predictive_control/model/mjcf_include.py):
a Menagerie-style scene that includes its robot loads as the robot's own file does, and a
broken include is refused naming it."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from predictive_control.errors import URDFError
from predictive_control.model.robot import load_robot

ROBOTS = Path(__file__).resolve().parent.parent / "robots"
ARM = (ROBOTS / "planar_3dof_mjcf.xml").read_text(encoding="utf-8")


def _split(tmp_path: Path) -> Path:
    """The bundled arm as a scene (compiler, option, a floor) that includes the robot
    (its defaults, body tree and motors) from a subfolder, which includes its defaults."""
    defaults = re.search(r"  <default>.*?\n  </default>\n", ARM, re.S).group(0)
    world = re.search(r"  <worldbody>.*?</actuator>\n", ARM, re.S).group(0)
    (tmp_path / "arm").mkdir()
    (tmp_path / "arm" / "defaults.xml").write_text(f"<mujoco>\n{defaults}</mujoco>\n")
    (tmp_path / "arm" / "arm.xml").write_text(
        f'<mujoco model="arm">\n  <include file="arm/defaults.xml"/>\n{world}</mujoco>\n'
    )
    scene = tmp_path / "scene.xml"
    scene.write_text(
        '<mujoco model="scene">\n  <compiler angle="radian" inertiafromgeom="false"/>\n'
        '  <option gravity="0 0 -9.81"/>\n  <include file="arm/arm.xml"/>\n'
        '  <worldbody><geom name="floor" type="plane" size="2 2 0.1" pos="0 0 -1"/>'
        "</worldbody>\n</mujoco>\n"
    )
    return scene


def _load(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_robot(path, load_visuals=False)


def test_a_scene_including_its_robot_loads_as_the_robot_file(tmp_path):
    """The same joints, passive spring (A3, k = 10, c = 2), motors, TCP site and, at random
    configurations, the same mass matrix and gravity torques as the one-file arm, to
    rounding (1e-12)."""
    one, scene = _load(ROBOTS / "planar_3dof_mjcf.xml"), _load(_split(tmp_path))
    assert [j.name for j in scene.passive_joints] == ["A3"]
    assert (scene.passive_joints[0].stiffness, scene.passive_joints[0].damping) == (10.0, 2.0)
    np.testing.assert_array_equal(scene.H, one.H)
    assert scene.model.names.tolist() == one.model.names.tolist()
    assert scene.model.existFrame("tcp")
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = rng.uniform(-2, 2, one.nv)
        (M_one, g_one), (M_scene, g_scene) = (_mass_and_gravity(r, q) for r in (one, scene))
        np.testing.assert_allclose(M_scene, M_one, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g_scene, g_one, rtol=0, atol=1e-12)


def _mass_and_gravity(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    data = robot.model.createData()
    M = pin.crba(robot.model, data, q)
    return np.triu(M) + np.triu(M, 1).T, pin.computeGeneralizedGravity(robot.model, data, q)


@pytest.mark.parametrize(
    ("include", "fragment"),
    [
        ('<include file="missing.xml"/>', "no such file"),
        ("<include/>", "no file"),
        ('<include file="robot.urdf"/>', "its root is <robot>"),
        ('<include file="arm/arm.xml"/>', "included twice"),
    ],
)
def test_a_broken_include_is_refused_naming_it(tmp_path, include, fragment):
    """A missing file, no file attribute, a file that is not MJCF, a file included twice."""
    scene = _split(tmp_path)
    (tmp_path / "robot.urdf").write_text('<robot name="r"><link name="a"/></robot>')
    text = scene.read_text().replace("</mujoco>", f"  {include}\n</mujoco>")
    scene.write_text(text)
    with pytest.raises(URDFError) as info:
        _load(scene)
    assert "scene.xml" in str(info.value) and fragment in str(info.value), str(info.value)


def test_two_worldbody_sections_in_one_file_are_merged_as_mujoco_merges_them(tmp_path):
    """A second <worldbody> (a floor) in the arm's own file: three joints, not the first
    tree twice (Pinocchio 4.0-4.1's parser alone builds six), and the visuals of both
    sections."""
    floor = '  <worldbody><geom name="floor" type="plane" size="2 2 0.1"/></worldbody>\n'
    path = tmp_path / "arm.xml"
    path.write_text(ARM.replace("  <actuator>", floor + "  <actuator>"), encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot(path)
        one = load_robot(ROBOTS / "planar_3dof_mjcf.xml")
    assert robot.model.names.tolist() == ["universe", "A1", "A2", "A3"]
    names = {o.name for o in robot.visual_model.geometryObjects}
    assert len(names) == len(one.visual_model.geometryObjects) + 1 and "floor" in names
