"""Reference paths: the compiled half-circle sampler against the closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from predictive_control.task.trajectory import HalfCircle

POSITION_TOL = 1e-12
"""|r_d| of the compiled sampler vs numpy's closed form [m]: the same formula in another
order (observed ~1e-13 on radii ~1 m)."""

FD_TOL = 1e-6
"""Velocity vs a central difference of the positions (step 1e-5 s) [m/s]."""


@pytest.mark.parametrize(
    "path",
    [
        HalfCircle(),
        HalfCircle(center=(0.1, -0.2, 0.5), radius=0.15, plane="xz", sweep_rad=-math.pi),
        HalfCircle(center=(0.0, 0.3), radius=0.4, plane="yz", start_angle_rad=1.0),
    ],
)
def test_half_circle_positions_match_the_closed_form(path):
    """Positions at times before, during and after the motion (held at both ends)."""
    t = np.linspace(-1.0, path.duration_s + 1.0, 201)
    u = np.clip(t / path.duration_s, 0.0, 1.0)
    s = 126 * u**5 - 420 * u**6 + 540 * u**7 - 315 * u**8 + 70 * u**9
    theta = path.start_angle_rad + path.sweep_rad * s
    expected = np.zeros((t.size, len(path.center)))
    expected[:] = path.center
    i, j = (
        {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}[path.plane] if len(path.center) == 3 else (0, 1)
    )
    expected[:, i] += path.radius * np.cos(theta)
    expected[:, j] += path.radius * np.sin(theta)
    np.testing.assert_allclose(path.position(t), expected, rtol=0, atol=POSITION_TOL)
    np.testing.assert_allclose(path.position(t), path.evaluate(t)[0], rtol=0, atol=POSITION_TOL)
    assert path.position(0.5).shape == (len(path.center),)
    eps = 1e-5
    fd = (path.position(t + eps) - path.position(t - eps)) / (2 * eps)
    np.testing.assert_allclose(path.velocity(t), fd, rtol=0, atol=FD_TOL)
