"""The replay scene of one run: the arm, its paths, stroboscopic copies and the camera.

:class:`ReplayScene` puts into a meshcat viewer, under its own node ``replay``:

* ``replay/robot``: the arm (``pinocchio.visualize.MeshcatVisualizer``), moved by
  :meth:`ReplayScene.display` or by the keyframes of :meth:`ReplayScene.animation`;
* ``replay/paths/desired`` and ``replay/paths/realised``: the desired path r_d(t) and the
  realised TCP path as lines (black and red);
* ``replay/strobe/NN``: semi-transparent copies of the arm at chosen instants (the
  stroboscopic view of the paper's Figs. 1, 5 and 6), one ``MeshcatVisualizer`` each.
  Arms drawn with primitive shapes are copied as they are; arms with mesh files are
  copied as simple shapes (:mod:`.primitives`), since every copy would embed the meshes
  again (a UR5 page would grow from 10 MB to 80 MB).

The camera looks at the centre of the motion, perpendicular to the plane of the task for
planar tasks: the ``replay`` node, the grid and the axes are shifted by minus that centre,
because meshcat 0.3.2 cannot move the orbit target of its camera.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import coal
import meshcat
import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation
from pinocchio.visualize import MeshcatVisualizer

from ..errors import PredictiveControlError
from ..model.robot import Robot
from ..sim.result import SimulationResult
from .plots import task_axes
from .primitives import primitive_visual_model, visual_model_for

ROOT = "replay"
"""Meshcat node under which the whole replay scene lives."""
DESIRED_COLOUR = 0x111111
"""Colour of the desired path r_d(t) (black, dashed in the paper)."""
REALISED_COLOUR = 0xD62728
"""Colour of the realised TCP path (red)."""
STROBE_ALPHA = 0.3
"""Opacity of the stroboscopic copies."""
N_STROBE_DEFAULT = 8
"""Number of stroboscopic copies when no instants are given."""
BACKGROUND_TOP = (1.0, 1.0, 1.0)
BACKGROUND_BOTTOM = (0.88, 0.9, 0.93)
CAMERA_FOV_DEG = 75.0
"""Vertical field of view of meshcat's default camera [deg]."""
ASSUMED_ASPECT = 4.0 / 3.0
"""Width/height of the browser window the camera distance is fitted to."""
FRAMING_MARGIN = 1.15
"""Extra room around the motion in the camera view."""
VIEW_DIRECTIONS = {
    (0, 1): (0.0, -0.35, 1.0),  # x-y task: from above, slightly from -y
    (0, 2): (0.0, -1.0, 0.35),  # x-z task: from -y, slightly from above
    (1, 2): (1.0, 0.0, 0.35),  # y-z task: from +x
}
OBLIQUE_VIEW = (1.0, -1.2, 0.8)
"""From where the camera looks at spatial (3D) tasks."""


def default_strobe_times(t: np.ndarray, n: int = N_STROBE_DEFAULT) -> np.ndarray:
    """``n`` instants evenly spaced over [t_0, t_end] [s] (fewer for very short runs)."""
    if t.size == 0:
        return np.zeros(0)
    return np.linspace(t[0], t[-1], min(n, t.size))


def nearest_samples(t: np.ndarray, times: Sequence[float] | np.ndarray) -> np.ndarray:
    """Index of the sample nearest to each of ``times`` [s], clipped to the run."""
    times = np.clip(np.asarray(times, dtype=float), t[0], t[-1])
    if t.size == 1:
        return np.zeros(times.shape, dtype=int)
    right = np.clip(np.searchsorted(t, times), 1, t.size - 1)
    left = right - 1
    return np.where(times - t[left] <= t[right] - times, left, right)


def finite_samples(result: SimulationResult) -> int:
    """Number of leading samples whose configuration is finite (diverged runs end early)."""
    bad = ~np.all(np.isfinite(result.q), axis=1)
    return int(np.argmax(bad)) if bad.any() else int(result.t.size)


class ReplayScene:
    """The arm, its paths and its stroboscopic copies in a meshcat viewer.

    Args:
        robot: The robot that produced ``result``.
        result: The run to show (only its finite leading samples are used).
        viewer: A meshcat visualizer (live server or :class:`SceneRecorder` window).
        strobe_times: Instants of the stroboscopic copies [s]; default
            ``N_STROBE_DEFAULT`` instants evenly spaced over the run; ``()`` for none.

    Raises:
        PredictiveControlError: When the result has no finite sample to show.
    """

    def __init__(
        self,
        robot: Robot,
        result: SimulationResult,
        viewer: meshcat.Visualizer,
        strobe_times: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        n = finite_samples(result)
        if n == 0:
            raise PredictiveControlError(
                f"{robot.name}: the result has no finite sample to replay",
                hint="check result.status and result.message",
            )
        self.robot = robot
        self.t = np.asarray(result.t[:n], dtype=float)
        self.q = np.asarray(result.q[:n], dtype=float)
        self.viewer = viewer
        self.root = viewer[ROOT]
        self.root.delete()
        self.visual_model = visual_model_for(robot)
        self.robot_viz = self._arm("robot", self.visual_model)
        self.display(self.q[0])
        desired, realised = _paths_3d(result, n)
        self._line("paths/desired", desired, DESIRED_COLOUR)
        self._line("paths/realised", realised, REALISED_COLOUR)
        if strobe_times is None:
            strobe_times = default_strobe_times(self.t)
        self.strobe_indices = (
            nearest_samples(self.t, strobe_times) if len(strobe_times) else np.zeros(0, int)
        )
        ghost = _translucent(_light_model(robot, self.visual_model), STROBE_ALPHA)
        for k, idx in enumerate(self.strobe_indices):
            self._arm(f"strobe/{k:02d}", ghost).display(self.q[idx])
        points = np.vstack([self._joint_origins(), desired, realised])
        self._frame_camera(points[np.all(np.isfinite(points), axis=1)], task_axes(result))

    def display(self, q: np.ndarray) -> None:
        """Show the arm at configuration ``q`` (shape (nq,)) [rad or m]."""
        self.robot_viz.display(q)

    def animation(self, indices: np.ndarray, fps: float) -> Animation:
        """Keyframes of the arm at the samples ``indices``, one frame each at ``fps`` [1/s]."""
        anim = Animation(default_framerate=fps)
        live = self.robot_viz.viewer
        try:
            for frame, idx in enumerate(indices):
                with anim.at_frame(live, frame) as keyframe:
                    self.robot_viz.viewer = _RigidOnly(keyframe)
                    self.robot_viz.display(self.q[idx])
        finally:
            self.robot_viz.viewer = live
        return anim

    # -- building blocks -------------------------------------------------------------
    def _arm(self, node: str, visual_model: pin.GeometryModel) -> MeshcatVisualizer:
        viz = MeshcatVisualizer(self.robot.model, visual_model=visual_model)
        viz.initViewer(viewer=self.root)
        viz.loadViewerModel(rootNodeName=node)
        return viz

    def _line(self, node: str, points: np.ndarray, colour: int) -> None:
        points = points[np.all(np.isfinite(points), axis=1)]
        if len(points) < 2:
            return
        geometry = mg.PointsGeometry(points.T.astype(np.float32))
        self.root[node].set_object(mg.Line(geometry, mg.LineBasicMaterial(color=colour)))

    def _joint_origins(self) -> np.ndarray:
        model, data = self.robot.model, self.robot.model.createData()
        points = []
        for idx in np.unique(np.linspace(0, len(self.q) - 1, 60).astype(int)):
            pin.forwardKinematics(model, data, self.q[idx])
            points.extend(data.oMi[j].translation.copy() for j in range(model.njoints))
        return np.array(points)

    def _frame_camera(self, points: np.ndarray, axes: tuple[int, ...]) -> None:
        """Shift the scene to the centre of ``points`` and fit the camera to them."""
        centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
        shift = mtf.translation_matrix(-centre)
        for node in (self.root, self.viewer["/Grid"], self.viewer["/Axes"]):
            node.set_transform(shift)
        back = np.array(VIEW_DIRECTIONS.get(tuple(axes), OBLIQUE_VIEW), dtype=float)
        back /= np.linalg.norm(back)
        right = np.cross(-back, [0.0, 0.0, 1.0])
        right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.eye(3)[0]
        up = np.cross(right, -back)
        rel = points - centre
        tan_v = math.tan(math.radians(CAMERA_FOV_DEG) / 2)
        half_u, half_v = np.max(np.abs(rel @ right)), np.max(np.abs(rel @ up))
        depth = np.max(rel @ back)
        distance = FRAMING_MARGIN * max(half_u / (tan_v * ASSUMED_ASPECT), half_v / tan_v)
        eye = back * max(distance + depth, 0.3)
        # meshcat's camera node is rotated (y up): world (x, y, z) -> camera (x, z, -y)
        camera = self.viewer["/Cameras/default/rotated/<object>"]
        camera.set_property("position", [float(eye[0]), float(eye[2]), float(-eye[1])])
        self.viewer["/Background"].set_property("top_color", list(BACKGROUND_TOP))
        self.viewer["/Background"].set_property("bottom_color", list(BACKGROUND_BOTTOM))
        self.viewer["/Axes"].set_property("visible", False)


class _RigidOnly:
    """Animation-frame proxy that strips mesh scaling, which keyframes cannot carry."""

    def __init__(self, frame: object) -> None:
        self._frame = frame

    def __getitem__(self, path: str) -> _RigidOnly:
        return _RigidOnly(self._frame[path])

    def set_transform(self, matrix: np.ndarray) -> None:
        rigid = np.array(matrix, dtype=float)
        rigid[:3, :3] /= np.linalg.norm(rigid[:3, :3], axis=0)
        self._frame.set_transform(rigid)


def _light_model(robot: Robot, visual_model: pin.GeometryModel) -> pin.GeometryModel:
    """``visual_model`` if it is made of primitive shapes only, else the simple shapes."""
    if all(isinstance(obj.geometry, coal.ShapeBase) for obj in visual_model.geometryObjects):
        return visual_model
    return primitive_visual_model(robot)


def _translucent(visual_model: pin.GeometryModel, alpha: float) -> pin.GeometryModel:
    """A copy of ``visual_model`` with every colour at opacity ``alpha``.

    ``overrideMaterial`` makes meshes (DAE files carry their own materials) take it too.
    """
    ghost = visual_model.copy()
    for obj in ghost.geometryObjects:
        obj.meshColor[3] = alpha
        obj.overrideMaterial = True
    return ghost


def _paths_3d(result: SimulationResult, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Desired and realised TCP paths in the world [m], shape (n, 3) each.

    Coordinates the task does not prescribe take the realised TCP's value at t = 0.
    """
    realised = np.asarray(result.tcp[:n], dtype=float)
    desired = np.repeat(realised[:1], n, axis=0)
    desired[:, list(task_axes(result))] = result.desired[:n]
    return desired, realised
