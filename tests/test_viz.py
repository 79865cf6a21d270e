"""Viewer and figures: static replay pages, the simple-shape fallback, the standard plots."""

from __future__ import annotations

import base64
import dataclasses
import logging
import re

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from PIL import Image

from predictive_control.errors import PredictiveControlError, SettingsError
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.robot import load_robot
from predictive_control.sim.simulator import SimulationSettings, ZeroTorque, simulate
from predictive_control.task.trajectory import HalfCircle
from predictive_control.viz import (
    SceneRecorder,
    close_viewer,
    export_html,
    open_viewer,
    playback_indices,
    plots,
    primitive_visual_model,
    replay,
)
from predictive_control.viz.scene import N_STROBE_DEFAULT, STROBE_ALPHA

DURATION_S = 0.5
Q0 = np.array([0.3, 0.9, -0.6])
"""A bent arm, away from the springs' rest position [rad]."""
V0 = np.array([1.5, -2.0, 3.0])
"""Initial joint speeds, so that the free motion sweeps the arm [rad/s]."""
FLOAT32_TOL_M = 1e-5
"""Positions cross the page as float32: 1e-5 m is well above their rounding at 2 m."""
GEOMETRY_TOL_M = 1e-9
"""Kinematics of the fallback shapes are exact up to rounding."""
MAX_PAGE_BYTES = 1_500_000
"""A primitive arm's page: meshcat's 0.85 MB viewer code plus a few kB of scene."""


@pytest.fixture(scope="module")
def robot():
    return load_robot("planar_3dof")


@pytest.fixture(scope="module")
def bare_robot(robot):
    """The same arm as if its visual meshes were missing."""
    return dataclasses.replace(robot, visual_model=None, visual_note="meshes missing (test)")


@pytest.fixture(scope="module")
def result(robot):
    settings = SimulationSettings(duration_s=DURATION_S)
    return simulate(
        PartitionedDynamics(robot), ZeroTorque(robot.n_actuators), HalfCircle(), Q0, V0, settings
    )


def page_commands(html: str) -> list[dict]:
    """The meshcat commands embedded in a static page, decoded."""
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def objects_under(commands: list[dict], prefix: str) -> dict[str, dict]:
    return {
        c["path"]: c["object"]
        for c in commands
        if c["type"] == "set_object" and c["path"].startswith(prefix)
    }


def test_page_plays_one_keyframe_per_frame_for_every_geometry(robot, result, tmp_path):
    """The page's animation moves every visual of the arm, one keyframe per frame."""
    fps = 30.0
    page = export_html(robot, result, tmp_path / "replay.html", fps=fps)
    animations = [c for c in page_commands(page.read_text()) if c["type"] == "set_animation"]
    assert len(animations) == 1
    assert animations[0]["options"]["play"] is True
    clips = animations[0]["animations"]
    expected = {
        f"/meshcat/replay/robot/visuals/{g.name}" for g in robot.visual_model.geometryObjects
    }
    assert {clip["path"] for clip in clips} == expected
    n_frames = len(playback_indices(result.t, fps))
    assert n_frames == round(DURATION_S * fps) + 1
    for clip in clips:
        assert clip["clip"]["fps"] == fps
        tracks = {track["name"]: track for track in clip["clip"]["tracks"]}
        assert set(tracks) == {".position", ".quaternion"}
        assert all(len(track["keys"]) == n_frames for track in tracks.values())


def test_page_is_self_contained_and_small(robot, result, tmp_path):
    """The page loads no script or data from elsewhere and stays small for a primitive arm."""
    page = export_html(robot, result, tmp_path / "replay.html")
    html = page.read_text()
    assert "<script src" not in html
    assert all(url.startswith("data:") for url in re.findall(r'fetch\("([^"]+)"', html))
    assert page.stat().st_size < MAX_PAGE_BYTES


def test_page_draws_translucent_stroboscopic_copies(robot, result, tmp_path):
    """By default N_STROBE_DEFAULT copies of the whole arm are drawn at opacity STROBE_ALPHA."""
    commands = page_commands(export_html(robot, result, tmp_path / "r.html").read_text())
    copies = objects_under(commands, "/meshcat/replay/strobe/")
    names = {path.split("/")[4] for path in copies}
    assert len(names) == N_STROBE_DEFAULT
    assert len(copies) == N_STROBE_DEFAULT * robot.visual_model.ngeoms
    for obj in copies.values():
        material = obj["materials"][0]
        assert material["transparent"] is True
        assert material["opacity"] == pytest.approx(STROBE_ALPHA)


def test_page_draws_desired_and_realised_paths(robot, result, tmp_path):
    """The realised path line passes through the logged TCP positions, in its own colour."""
    commands = page_commands(export_html(robot, result, tmp_path / "r.html").read_text())
    lines = objects_under(commands, "/meshcat/replay/paths/")
    desired = lines["/meshcat/replay/paths/desired"]
    realised = lines["/meshcat/replay/paths/realised"]
    assert desired["object"]["type"] == realised["object"]["type"] == "Line"
    assert desired["materials"][0]["color"] != realised["materials"][0]["color"]
    ext = realised["geometries"][0]["data"]["attributes"]["position"]["array"]
    points = np.frombuffer(ext.data, dtype=np.float32).reshape(-1, 3)
    np.testing.assert_allclose(points, result.tcp, atol=FLOAT32_TOL_M)


def test_fallback_draws_joints_and_links_and_logs_why(bare_robot, result, tmp_path, caplog):
    """Without a visual model the arm is drawn as spheres and cylinders, and the log says why."""
    with caplog.at_level(logging.WARNING, logger="predictive_control.viz"):
        page = export_html(bare_robot, result, tmp_path / "fallback.html")
    assert "meshes missing (test)" in caplog.text
    robot_nodes = objects_under(page_commands(page.read_text()), "/meshcat/replay/robot/")
    names = {path.rsplit("/", 1)[1] for path in robot_nodes}
    # A1 sits at the base origin: no link before it; A2, A3 and the TCP end a link each.
    assert names == {
        "joint_A1",
        "joint_A2",
        "joint_A3",
        "link_A2",
        "link_A3",
        "link_tcp",
        "tcp_tcp",
    }


def test_fallback_links_join_consecutive_joint_origins(robot):
    """Each link cylinder's end points are the origins of its two joints (or the TCP)."""
    model, data = robot.model, robot.model.createData()
    geom = primitive_visual_model(robot)
    geom_data = geom.createData()
    pin.framesForwardKinematics(model, data, Q0)
    pin.updateGeometryPlacements(model, data, geom, geom_data)
    origins = {model.names[j]: data.oMi[j].translation for j in range(model.njoints)}
    origins["tcp"] = data.oMf[robot.tcp_frame_id].translation
    previous = {"A2": "A1", "A3": "A2", "tcp": "A3"}
    for end, start in previous.items():
        gid = geom.getGeometryId(f"link_{end}")
        placement = geom_data.oMg[gid]
        half = geom.geometryObjects[gid].geometry.halfLength * placement.rotation[:, 2]
        ends = sorted([placement.translation - half, placement.translation + half], key=tuple)
        expected = sorted([origins[start], origins[end]], key=tuple)
        np.testing.assert_allclose(ends, expected, atol=GEOMETRY_TOL_M)


def test_replay_ends_at_the_final_configuration(bare_robot, result):
    """A live replay (into a recording window) leaves the TCP sphere at the last TCP position."""
    import meshcat

    recorder = SceneRecorder()
    replay(bare_robot, result, meshcat.Visualizer(window=recorder), speed=50.0)
    node = recorder.tree["meshcat"]["replay"]["robot"]["visuals"]["tcp_tcp"]
    matrix = np.array(umsgpack.unpackb(node.transform)["matrix"]).reshape(4, 4).T
    np.testing.assert_allclose(matrix[:3, 3], result.tcp[-1], atol=FLOAT32_TOL_M)


def test_playback_shows_first_and_last_sample_in_order(result):
    """Frames come every speed/fps seconds of the run, never go back, and end at t_end."""
    fps = 30.0
    # 0.5 s run: 0.5 * 30 / speed intervals, plus the end sample when it falls between.
    for speed, n_frames in ((0.25, 61), (1.0, 16), (3.0, 6), (0.7, 23)):
        idx = playback_indices(result.t, fps, speed)
        assert len(idx) == n_frames
        assert idx[0] == 0 and idx[-1] == result.t.size - 1
        assert np.all(np.diff(idx) > 0)
    with pytest.raises(SettingsError, match="speed"):
        playback_indices(result.t, fps, 0.0)


def test_diverged_run_is_shown_up_to_its_last_finite_sample(robot, result, tmp_path):
    """A run whose state became non-finite is replayed up to the last finite sample."""
    q = result.q.copy()
    q[100:] = np.nan
    broken = dataclasses.replace(result, q=q, status="diverged", diverged_at_s=0.1)
    commands = page_commands(export_html(robot, broken, tmp_path / "d.html").read_text())
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    keys = animation["animations"][0]["clip"]["tracks"][0]["keys"]
    assert len(keys) == len(playback_indices(result.t[:100]))
    empty = dataclasses.replace(result, q=np.full_like(result.q, np.nan))
    with pytest.raises(PredictiveControlError, match="no finite sample"):
        export_html(robot, empty, tmp_path / "e.html")


def test_open_viewer_starts_a_local_server_and_prints_its_url(capsys):
    """open_viewer() starts meshcat's server and prints its address; close_viewer() stops it."""
    viewer = open_viewer()
    try:
        assert viewer.url().startswith("http://127.0.0.1:")
        assert viewer.url() in capsys.readouterr().out
    finally:
        close_viewer(viewer)
    assert viewer.window.server_proc.poll() is not None


# -- plots ---------------------------------------------------------------------------------
def png_size(path) -> tuple[int, int]:
    with Image.open(path) as image:
        return image.size


def test_standard_plots_are_pngs_of_the_documented_size(result, tmp_path):
    """error.png, torque.png and path.png are written, non-empty, at FIGSIZE_IN x DPI pixels."""
    other = dataclasses.replace(result, tau=result.tau + 1.0)
    files = plots.write_standard_plots({"zero": result, "offset": other}, tmp_path / "figs")
    assert [f.name for f in files] == ["error.png", "torque.png", "path.png"]
    width, height = (round(s * plots.DPI) for s in plots.FIGSIZE_IN)
    for f in files:
        assert f.stat().st_size > 10_000
        assert png_size(f) == (width, height)


def test_plots_handle_diverged_short_and_empty_runs(result, tmp_path):
    """Runs cut short, diverged or without any sample still give all three figures."""
    short = dataclasses.replace(
        result,
        **{name: getattr(result, name)[:20] for name in ("t", "q", "v", "a", "tau", "tcp")},
        desired=result.desired[:20],
        output=result.output[:20],
        status="diverged",
        diverged_at_s=0.019,
    )
    empty = dataclasses.replace(
        result,
        **{name: getattr(result, name)[:0] for name in ("t", "q", "v", "a", "tau", "tcp")},
        desired=result.desired[:0],
        output=result.output[:0],
        status="diverged",
        diverged_at_s=0.0,
    )
    files = plots.write_standard_plots({"ok": result, "short": short, "empty": empty}, tmp_path)
    assert all(f.stat().st_size > 10_000 for f in files)
    files = plots.write_standard_plots({"empty": empty}, tmp_path / "only_empty")
    assert all(f.stat().st_size > 1_000 for f in files)


def test_spatial_task_path_is_drawn_in_3d(result, tmp_path):
    """A task prescribing x, y and z gets a 3D path figure of the standard size."""
    spatial = dataclasses.replace(
        result,
        desired=result.tcp + 0.01,
        output=result.tcp.copy(),
        meta={**result.meta, "axes": [0, 1, 2]},
    )
    assert plots.task_axes(spatial) == (0, 1, 2)
    path = plots.plot_tcp_path({"3d": spatial}, tmp_path / "path3d.png")
    assert png_size(path) == tuple(round(s * plots.DPI) for s in plots.FIGSIZE_IN)


def test_task_axes_are_found_from_the_outputs(result):
    """The outputs of the x-y half circle are the TCP's x and y; stored axes take precedence."""
    assert plots.task_axes(result) == (0, 1)
    stored = dataclasses.replace(result, meta={**result.meta, "axes": [0, 2]})
    assert plots.task_axes(stored) == (0, 2)
