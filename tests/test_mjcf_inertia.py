"""Body inertias MuJoCo's compiler computes (from geoms, settotalmass, ...) are the model's:
the toolkit's mass matrix, bias and TCP equal MuJoCo's on files whose inertias Pinocchio's
MJCF parser alone reads wrong (predictive_control/model/mjcf_inertia.py)."""

from __future__ import annotations

import importlib.util
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from predictive_control.errors import ModelError, ModelWarning
from predictive_control.model.mjcf_inertia import compiler_inertia_sources
from predictive_control.model.robot import load_robot

ROBOTS = Path(__file__).resolve().parent.parent / "robots"
FIXTURES = Path(__file__).resolve().parent / "fixtures"
MJCF = (
    (ROBOTS / "planar_3dof_mjcf.xml")
    .read_text(encoding="utf-8")
    .replace('gravity="0 0 -9.81"', 'gravity="0 -9.81 0"')
)  # gravity in the arm's plane, so that the bias depends on every mass
LINK3 = (
    '<inertial pos="0.3 0 0" mass="6" diaginertia="0.002 0.2 0.2"/>\n'
    '          <geom type="box" pos="0.3 0 0" size="0.3 0.02 0.02"/>'
)
COMPILER = '<compiler angle="radian" inertiafromgeom="false"/>'
VARIANTS = {
    # link3's 6 kg in a box geom instead of <inertial> (MuJoCo's default "auto")
    "box geom with mass": [
        (COMPILER, '<compiler angle="radian"/>'),
        (LINK3, '<geom type="box" pos="0.3 0 0" size="0.3 0.02 0.02" mass="6"/>'),
    ],
    # an aluminium capsule: mass from the density and the volume
    "capsule geom with density": [
        (COMPILER, '<compiler angle="radian"/>'),
        (LINK3, '<geom type="capsule" fromto="0 0 0 0.6 0 0" size="0.03" density="2700"/>'),
    ],
    # every body's geoms override its <inertial> (MuJoCo's default density 1000 kg/m^3)
    "inertiafromgeom true": [(COMPILER, '<compiler angle="radian" inertiafromgeom="true"/>')],
}
AGREEMENT_TOL = 1e-9
"""Two engines' rounding on mass matrices and biases of entries ~1-100 [kg m^2, N m]."""
STATES = 5


def _variant(tmp_path: Path, name: str) -> Path:
    text = MJCF
    for old, new in VARIANTS[name]:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "arm.xml"
    path.write_text(text, encoding="utf-8")
    return path


def _toolkit(model: pin.Model, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    data = model.createData()
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T, pin.rnea(model, data, q, 0 * q, 0 * q)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_inertias_from_mujoco_compiler_match_mujoco(tmp_path, name):
    """At 5 random configurations the loaded model's M(q) and g(q) equal MuJoCo's to
    1e-9, where Pinocchio's parser alone misses them by more than 0.1; the load's warning
    says where the inertias came from."""
    mujoco = pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")
    path = _variant(tmp_path, name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(path, load_visuals=False)
    messages = [str(w.message) for w in caught if issubclass(w.category, ModelWarning)]
    assert any("body inertias computed by MuJoCo's compiler" in m for m in messages), messages
    compiled = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(compiled)
    alone = pin.buildModelFromMJCF(str(path))
    rng = np.random.default_rng(3)
    worst_alone = 0.0
    for _ in range(STATES):
        q = rng.uniform(-1.5, 1.5, robot.nv)
        data.qpos[:], data.qvel[:] = q, 0.0
        mujoco.mj_forward(compiled, data)
        M_mj = np.zeros((compiled.nv, compiled.nv))
        mujoco.mj_fullM(compiled, data, M_mj)
        M, g = _toolkit(robot.model, q)
        np.testing.assert_allclose(M, M_mj, rtol=0, atol=AGREEMENT_TOL)
        np.testing.assert_allclose(g, data.qfrc_bias, rtol=0, atol=AGREEMENT_TOL)
        M_alone, g_alone = _toolkit(alone, q)
        worst_alone = max(worst_alone, np.abs(M_alone - M_mj).max(), np.abs(g_alone - g).max())
    assert worst_alone > 0.1


def test_without_mujoco_such_a_file_is_refused_naming_the_body(tmp_path, monkeypatch):
    """Without the mujoco package the geom-inertia file is a ModelError naming link3 and
    the extra to install, before any run."""
    path = _variant(tmp_path, "box geom with mass")
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "mujoco" else real(n, *a)
    )
    with pytest.raises(ModelError) as info:
        load_robot(path, load_visuals=False)
    assert "body 'link3'" in str(info.value) and "mujoco extra" in info.value.hint


@pytest.mark.parametrize(
    "path", [ROBOTS / "planar_3dof_mjcf.xml", *sorted(FIXTURES.glob("mjcf_*.xml"))]
)
def test_files_with_inertial_elements_keep_pinocchio_reading(path):
    """The bundled MJCF and the fixtures give every moving body an <inertial>: nothing is
    taken from MuJoCo's compiler, so their models are Pinocchio's, bit for bit."""
    root = ET.parse(path).getroot()
    assert compiler_inertia_sources(root) == []


def test_geoms_of_bodies_welded_to_the_world_and_massless_geoms_do_not_count():
    """A geom on a body without a joint on its path (it does not move) and a geom of mass
    0 (a visual) leave the file's inertias as they are."""
    text = MJCF.replace(
        "<worldbody>",
        '<worldbody>\n    <body name="pedestal"><geom type="box" size="1 1 1"/></body>',
    ).replace(COMPILER, '<compiler angle="radian"/>')
    text = text.replace(
        '<geom type="sphere" size="0.05"', '<geom type="sphere" size="0.05" mass="0"'
    )
    assert compiler_inertia_sources(ET.fromstring(text)) == []
    moving = text.replace(LINK3, '<geom type="box" size="0.3 0.02 0.02" mass="6"/>')
    assert compiler_inertia_sources(ET.fromstring(moving)) == [
        "body 'link3' from the geoms (inertiafromgeom='auto')"
    ]
