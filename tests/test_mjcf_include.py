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

from predictive_control.errors import UnsupportedModelError, URDFError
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


TABLE = (
    '<body name="table" pos="0.5 0.5 -0.2"><geom type="box" size="0.3 0.3 0.02" mass="5"/></body>'
)
WELDED_BASE = '<body name="base" pos="0.1 0.2 1" euler="0.3 0.2 0.1">' + (
    '<inertial pos="0 0 0" mass="3" diaginertia="0.1 0.1 0.1"/><body name="link1" pos="0 0 0">'
)
SPINNER = (
    '<body name="spinner" pos="2 0 0"><joint name="spin"/>'
    '<inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/></body>'
)
LAYOUTS = {
    # a static table before the arm: Pinocchio alone built the table and no joint
    "table first": lambda t: t.replace("<worldbody>", f"<worldbody>\n    {TABLE}"),
    # the arm on a welded, rotated and raised base, the table before it
    "table, then a welded base": lambda t: (
        t.replace('<body name="link1" pos="0 0 0">', WELDED_BASE)
        .replace("  </worldbody>", "  </body>\n  </worldbody>")
        .replace("<worldbody>", f"<worldbody>\n    {TABLE}")
    ),
    # two moving trees (as dm_control's finger and its spinner)
    "arm and a spinner": lambda t: t.replace("  </worldbody>", f"    {SPINNER}\n  </worldbody>"),
}


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_several_top_level_bodies_load_as_mujoco_builds_them(tmp_path, layout):
    """Welded props are left out of the dynamics, several moving trees are joined under one
    body at the origin: at random configurations the mass matrix, the gravity torques (in
    the arm's plane) and the TCP site equal MuJoCo's to 1e-9."""
    mujoco = pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")
    text = LAYOUTS[layout](ARM.replace('gravity="0 0 -9.81"', 'gravity="0 -9.81 0"'))
    path = tmp_path / "scene.xml"
    path.write_text(text, encoding="utf-8")
    robot = _load(path)
    compiled = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(compiled)
    assert [compiled.joint(j).name for j in range(compiled.njnt)] == list(robot.model.names)[1:]
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(-2, 2, robot.nv)
        data.qpos[:], data.qvel[:] = q, 0.0
        mujoco.mj_forward(compiled, data)
        M_mj = np.zeros((compiled.nv, compiled.nv))
        mujoco.mj_fullM(compiled, data, M_mj)
        M, g = _mass_and_gravity(robot, q)
        np.testing.assert_allclose(M, M_mj, rtol=0, atol=1e-9)
        np.testing.assert_allclose(g, data.qfrc_bias, rtol=0, atol=1e-9)
        pin_data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, pin_data, q)
        tcp = pin_data.oMf[robot.model.getFrameId("tcp")].translation
        np.testing.assert_allclose(tcp, data.site("tcp").xpos, rtol=0, atol=1e-12)


def test_a_welded_base_beside_another_moving_tree_is_refused(tmp_path):
    """Pinocchio misplaces a welded body under the joining body: such a file is refused,
    naming the body, rather than built wrong."""
    text = LAYOUTS["arm and a spinner"](ARM)
    text = text.replace('<body name="link1" pos="0 0 0">', WELDED_BASE).replace(
        f"    {SPINNER}", f"  </body>\n    {SPINNER}"
    )
    path = tmp_path / "scene.xml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(UnsupportedModelError, match="top-level body 'base' is welded"):
        _load(path)
