"""Replay a closed-loop run in meshcat: live in the browser, or as a static HTML page.

* :func:`open_viewer` starts a local meshcat server and prints the page to open
  (:func:`close_viewer` stops it).
* :func:`replay` plays the motion in that viewer in real time (``speed=1``) or slowed
  down (``speed < 1``), with the desired and realised TCP paths and stroboscopic copies.
* :func:`export_html` writes the same scene as one self-contained page that plays the
  motion as a meshcat animation with no server, no browser and no display while writing
  (the scene is recorded by :class:`~predictive_control.viz.recorder.SceneRecorder`).

Playback samples the run at ``fps`` frames per second of wall time: frame k shows the
sample nearest to ``t_0 + k speed / fps`` [s].
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import signal
import time
from collections.abc import Sequence
from pathlib import Path

import meshcat
import numpy as np

from ..errors import SettingsError
from ..model.robot import Robot
from ..sim.result import SimulationResult
from .recorder import SceneRecorder
from .scene import ReplayScene, finite_samples, nearest_samples

DEFAULT_FPS = 30.0
"""Frames per second of playback [1/s]."""


def open_viewer(zmq_url: str | None = None) -> meshcat.Visualizer:
    """Connect to a meshcat server, starting a local one when ``zmq_url`` is None.

    Args:
        zmq_url: ZeroMQ address of a running ``meshcat-server`` (e.g.
            ``tcp://127.0.0.1:6000``); None starts a server subprocess, which stops with
            the Python process.

    Returns:
        The visualizer; its page URL is printed (and given by ``viewer.url()``).
    """
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints a two-line banner
        viewer = meshcat.Visualizer(zmq_url=zmq_url)
    print(f"meshcat viewer: open {viewer.url()} in a browser")
    return viewer


def close_viewer(viewer: meshcat.Visualizer) -> None:
    """Close the connection of ``viewer`` and stop the server :func:`open_viewer` started.

    meshcat 0.3.2's own ``Visualizer.close()`` fails (its window has no ``close``).
    """
    window = viewer.window
    socket = getattr(window, "zmq_socket", None)
    if socket is not None:
        socket.close(linger=0)
    server = getattr(window, "server_proc", None)
    if server is not None and server.poll() is None:
        server.kill()
        server.wait()
    if server is not None:
        for pipe in (server.stdout, server.stderr):
            if pipe is not None:
                pipe.close()


def playback_indices(t: np.ndarray, fps: float = DEFAULT_FPS, speed: float = 1.0) -> np.ndarray:
    """Sample index shown at each playback frame, the last sample included.

    Args:
        t: Sample times of the run [s], shape (N,), increasing.
        fps: Frames per second of wall time [1/s].
        speed: Simulated seconds per wall-clock second (1 = real time, 0.25 = 4x slower).

    Returns:
        Indices into ``t``, shape (K,).
    """
    _check_positive("fps", fps)
    _check_positive("speed", speed)
    if t.size == 0:
        return np.zeros(0, dtype=int)
    step = speed / fps
    n_frames = int(math.floor((t[-1] - t[0]) / step + 1e-9)) + 1
    times = t[0] + step * np.arange(n_frames)
    if times[-1] < t[-1]:
        times = np.append(times, t[-1])
    return nearest_samples(t, times)


def replay(
    robot: Robot,
    result: SimulationResult,
    viewer: meshcat.Visualizer | None = None,
    speed: float = 1.0,
    strobe_times: Sequence[float] | None = None,
    loop: bool = False,
    fps: float = DEFAULT_FPS,
) -> meshcat.Visualizer:
    """Animate a run in a meshcat viewer at ``speed`` times real time.

    Args:
        robot: The robot that produced ``result``.
        result: The run; a diverged run is replayed up to its last finite sample.
        viewer: Where to draw; default a new local server (:func:`open_viewer`).
        speed: Simulated seconds per wall-clock second (1 = real time, < 1 slower).
        strobe_times: Instants of the stroboscopic copies [s]; default 8 evenly spaced
            over the run; ``()`` for none.
        loop: Play again and again until Ctrl-C.
        fps: Frames per second sent to the viewer [1/s].

    Returns:
        The viewer, showing the final configuration (or the one at Ctrl-C).
    """
    indices = playback_indices(result.t[: finite_samples(result)], fps, speed)
    viewer = viewer if viewer is not None else open_viewer()
    scene = ReplayScene(robot, result, viewer, strobe_times)
    try:
        while True:
            start = time.perf_counter()
            for frame, idx in enumerate(indices):
                wait = start + frame / fps - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                scene.display(scene.q[idx])
            if not loop:
                break
    except KeyboardInterrupt:
        pass
    return viewer


def export_html(
    robot: Robot,
    result: SimulationResult,
    path: str | os.PathLike[str],
    strobe_times: Sequence[float] | None = None,
    fps: float = DEFAULT_FPS,
    speed: float = 1.0,
    loop: bool = True,
) -> Path:
    """Write a self-contained HTML page that plays the run in any browser, offline.

    The page embeds meshcat's viewer code (about 0.85 MB), the geometry (meshes included,
    so mesh robots give pages of several MB) and one keyframe per frame and geometry.

    Args:
        robot: The robot that produced ``result``.
        result: The run; a diverged run is shown up to its last finite sample.
        path: HTML file to write (parent directories are created).
        strobe_times: Instants of the stroboscopic copies [s]; default 8 evenly spaced
            over the run; ``()`` for none.
        fps: Keyframes per second of playback [1/s].
        speed: Simulated seconds per second of playback (< 1 plays slower).
        loop: Repeat the animation endlessly (else play it once and stop at the end).

    Returns:
        The written file.
    """
    indices = playback_indices(result.t[: finite_samples(result)], fps, speed)
    viewer = meshcat.Visualizer(window=SceneRecorder(title=f"{robot.name} replay"))
    scene = ReplayScene(robot, result, viewer, strobe_times)
    anim = scene.animation(indices, fps)
    viewer.set_animation(anim, play=True, repetitions=math.inf if loop else 1)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(viewer.static_html(), encoding="utf-8")
    return out


def _check_positive(name: str, value: float) -> None:
    if not (value > 0 and math.isfinite(value)):
        raise SettingsError(name, value, "must be a positive finite number")


@contextlib.contextmanager
def viewer_session():
    """A meshcat viewer for as long as the block runs: its server (a child process) is
    closed on exit, and SIGTERM ends the block as Ctrl-C does (so a killed replay leaves
    no server behind)."""

    starting, pending = True, False

    def interrupt(signum, frame) -> None:
        nonlocal pending
        if starting:  # the server may be up before `viewer` is set: stop once it is
            pending = True
            return
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    viewer = None
    try:
        viewer = open_viewer()
        starting = False
        if pending:
            raise KeyboardInterrupt
        yield viewer
    finally:
        signal.signal(signal.SIGTERM, previous)
        if viewer is not None:
            close_viewer(viewer)
