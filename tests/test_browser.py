"""The exported replay page renders in a real browser (headless Chromium, software WebGL).

Chromium's own screenshot mode is driven through ``subprocess``; its console goes to
stderr (``--enable-logging=stderr``), where uncaught JavaScript errors appear as lines
containing ``"Uncaught``. Skipped, with the reason, when Chromium is not installed.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.robot import load_robot
from predictive_control.sim.simulator import SimulationSettings, ZeroTorque, simulate
from predictive_control.task.trajectory import HalfCircle
from predictive_control.viz import export_html

pytestmark = pytest.mark.browser

CHROMIUM_PATHS = ("/usr/bin/chromium", "chromium", "chromium-browser")
WINDOW_PX = (800, 600)
BUDGET_MS = 8000
"""Virtual time the page runs before the screenshot [ms]."""
TIMEOUT_S = 45
"""Wall-clock limit of one Chromium run [s] (a run takes about 3 s)."""
LINK_RGB = np.array([0.25, 0.45, 0.85])
"""The bundled arms' link colour (URDF material ``link``)."""
LINK_HUE_TOL_DEG = 10.0
"""A pixel shows an opaque link when its colour points within this angle of LINK_RGB..."""
OPAQUE_MIN_SATURATION = 0.5
"""...and is saturated like it (LINK_RGB has saturation 0.71; shading keeps it > 0.5)."""
GHOST_SATURATION = (0.12, 0.5)
"""Saturation of blue pixels of the 30 % opaque copies over the white background."""
MIN_LINK_PIXELS = 1000
"""The arm's opaque links cover about 5000 pixels of 800 x 600."""
MIN_GHOST_PIXELS = 5000
"""The stroboscopic copies cover about 30000 pixels (about 400 without them)."""
MIN_DISTINCT_COLOURS = 500
"""A shaded scene has thousands of colours; a blank or failed page a few hundred at most."""
MIN_MOVED_PIXELS = 200
"""Link pixels that differ between screenshots a quarter of the motion apart."""


def find_chromium() -> str | None:
    for candidate in CHROMIUM_PATHS:
        found = shutil.which(candidate)
        if found:
            return found
    return None


def screenshot(chromium: str, page: Path, png: Path, budget_ms: int = BUDGET_MS) -> str:
    """Render ``page`` headless into ``png``; return Chromium's stderr (console included)."""
    with tempfile.TemporaryDirectory() as profile:
        args = [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            f"--user-data-dir={profile}",
            f"--window-size={WINDOW_PX[0]},{WINDOW_PX[1]}",
            f"--virtual-time-budget={budget_ms}",
            "--enable-logging=stderr",
            "--v=0",
            f"--screenshot={png}",
            page.resolve().as_uri(),
        ]
        run = subprocess.run(
            args, capture_output=True, text=True, timeout=TIMEOUT_S, env={**os.environ}
        )
    assert run.returncode == 0 and png.exists(), f"Chromium failed:\n{run.stderr[-3000:]}"
    return run.stderr


def pixels(png: Path) -> np.ndarray:
    with Image.open(png) as image:
        return np.asarray(image.convert("RGB"), dtype=float)


def link_masks(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of opaque links and of the pale blue translucent copies."""
    top, bottom = rgb.max(axis=-1), rgb.min(axis=-1)
    saturation = (top - bottom) / np.maximum(top, 1.0)
    unit = rgb / np.maximum(np.linalg.norm(rgb, axis=-1, keepdims=True), 1.0)
    cos = np.clip(unit @ (LINK_RGB / np.linalg.norm(LINK_RGB)), -1.0, 1.0)
    opaque = (np.degrees(np.arccos(cos)) < LINK_HUE_TOL_DEG) & (saturation > OPAQUE_MIN_SATURATION)
    blue = (rgb[..., 2] > rgb[..., 1]) & (rgb[..., 1] > rgb[..., 0]) & (rgb[..., 2] > 180)
    ghost = blue & (saturation > GHOST_SATURATION[0]) & (saturation <= GHOST_SATURATION[1])
    return opaque, ghost


@pytest.fixture(scope="module")
def chromium() -> str:
    found = find_chromium()
    if found is None:
        pytest.skip(
            "headless Chromium not found (looked for /usr/bin/chromium, chromium, "
            "chromium-browser on PATH): install it with `apt-get install -y chromium`"
        )
    return found


@pytest.fixture(scope="module")
def page(tmp_path_factory) -> Path:
    robot = load_robot("planar_3dof")
    result = simulate(
        PartitionedDynamics(robot),
        ZeroTorque(robot.n_actuators),
        HalfCircle(),
        np.array([0.3, 0.9, -0.6]),
        np.array([1.5, -2.0, 3.0]),
        SimulationSettings(duration_s=0.5),
    )
    return export_html(robot, result, tmp_path_factory.mktemp("page") / "replay.html")


@pytest.fixture(scope="module")
def rendered(chromium, page) -> tuple[np.ndarray, str]:
    png = page.with_suffix(".png")
    stderr = screenshot(chromium, page, png)
    return pixels(png), stderr


def test_page_runs_without_javascript_errors(rendered):
    """The page's scripts raise no uncaught exception."""
    _, stderr = rendered
    errors = [line for line in stderr.splitlines() if '"Uncaught' in line]
    assert not errors, "JavaScript errors:\n" + "\n".join(errors)


def test_page_draws_the_arm_and_its_stroboscopic_copies(rendered):
    """The screenshot shows a shaded scene, the arm's blue links and their pale copies."""
    rgb, _ = rendered
    assert rgb.shape[:2] == (WINDOW_PX[1], WINDOW_PX[0])
    n_colours = len(np.unique(rgb.reshape(-1, 3), axis=0))
    assert n_colours >= MIN_DISTINCT_COLOURS, f"only {n_colours} colours: blank page?"
    opaque, ghost = link_masks(rgb)
    assert opaque.sum() >= MIN_LINK_PIXELS, f"{opaque.sum()} link-coloured pixels"
    assert ghost.sum() >= MIN_GHOST_PIXELS, f"{ghost.sum()} pixels of translucent copies"


def test_page_plays_the_animation(chromium, page, tmp_path):
    """Screenshots a quarter of the motion apart (0.125 s of 0.5 s) show the arm elsewhere."""
    early, late = tmp_path / "early.png", tmp_path / "late.png"
    screenshot(chromium, page, early, budget_ms=2000)
    screenshot(chromium, page, late, budget_ms=2125)
    moved = link_masks(pixels(early))[0] ^ link_masks(pixels(late))[0]
    assert moved.sum() >= MIN_MOVED_PIXELS, f"only {moved.sum()} link pixels changed"
