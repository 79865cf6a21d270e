"""The path against the joint speed limits, checked before a run (experiments/run_checks)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from predictive_control import HalfCircle, RunOptions, Start, track
from predictive_control.errors import TaskWarning
from predictive_control.experiments.run_checks import check_path_speeds, required_speed_scale

LP_TOL = 1e-7
"""HiGHS' default primal feasibility tolerance: the linear program's optimum to this."""


@pytest.mark.parametrize(
    ("J", "rate", "vmax", "scale"),
    [
        # q1 + q2 = 3 with |q1| <= s, |q2| <= 2 s: 3 s = 3.
        ([[1.0, 1.0]], [3.0], [1.0, 2.0], 1.0),
        # Only q1 moves the output; q2 has no limit.
        ([[1.0, 0.0]], [2.0], [1.0, np.inf], 2.0),
        # Two outputs, one joint each: the faster one decides.
        ([[1.0, 0.0], [0.0, 1.0]], [0.5, -3.0], [1.0, 1.0], 3.0),
        # A joint without a limit carries the whole rate: s = 0.
        ([[1.0, 1.0]], [5.0], [1.0, np.inf], 0.0),
    ],
)
def test_required_speed_scale_analytic(J, rate, vmax, scale):
    """The least speed factor of the linear program equals the hand-solved one, and its
    joint speeds give the rate within the limits times that factor."""
    J, rate, vmax = np.array(J), np.array(rate), np.array(vmax)
    s, v = required_speed_scale(J, rate, vmax)
    assert s == pytest.approx(scale, abs=LP_TOL)
    np.testing.assert_allclose(J @ v, rate, atol=LP_TOL)
    limited = np.isfinite(vmax)
    assert np.all(np.abs(v[limited]) <= s * vmax[limited] + LP_TOL)


def test_unreachable_rate_is_infinite():
    """A rate no joint speed gives (a zero Jacobian) needs an infinite factor."""
    s, _ = required_speed_scale(np.zeros((1, 2)), np.array([1.0]), np.array([1.0, 1.0]))
    assert s == np.inf


def _circle(dynamics, q0, duration_s, radius_m=0.12):
    """An xz half circle that starts at the TCP of q0."""
    tcp = dynamics.tcp_position(q0)
    return HalfCircle(center=(tcp[0] - radius_m, tcp[2]), radius=radius_m, duration_s=duration_s,
                      plane="xz")  # fmt: skip


def test_speed_factor_scales_with_the_duration(ur5):
    """The kinematic pass samples the same fractions of the path whatever its duration,
    so the joint speeds, and the factor, scale as 1/T: a path 1.25x faster needs 1.25x the
    factor (to the linear program's tolerance), and both are warned about."""
    _, dynamics, q0 = ur5
    factors = []
    for T in (0.4, 0.32):
        with pytest.warns(TaskWarning, match="needs joint speeds beyond the limits"):
            factors.append(check_path_speeds(dynamics, _circle(dynamics, q0, T), q0))
    assert factors[0] > 1.0
    assert factors[1] == pytest.approx(1.25 * factors[0], rel=10 * LP_TOL)


def test_slow_path_is_not_warned(ur5):
    """The same circle over 4 s stays inside the UR5's speed limits: no warning."""
    _, dynamics, q0 = ur5
    with warnings.catch_warnings():
        warnings.simplefilter("error", TaskWarning)
        factor = check_path_speeds(dynamics, _circle(dynamics, q0, 4.0), q0)
    assert factor <= 1.0


def test_track_warns_before_the_run(ur5):
    """``track`` warns before the run starts, naming the joints, their limits and the
    slower duration (on the UR5 from its stretched zero configuration, a 12 cm circle in
    1 s diverged at 2.4 s with its elbow at the 3.15 rad/s limit: the warning's case)."""
    robot, dynamics, q0 = ur5
    path = _circle(dynamics, q0, 0.4)
    with pytest.warns(TaskWarning, match=r"rad/s \(limit 3\.\d+\).*--path-duration"):
        track(robot, path, start=Start(q0=tuple(q0)), run=RunOptions(duration_s=0.01))
