"""Measurement noise: the controller sees a noisy state, the plant is untouched."""

from __future__ import annotations

import numpy as np
import pytest

from predictive_control.errors import SettingsError
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.robot import load_robot
from predictive_control.sim.noise import MeasurementNoise
from predictive_control.sim.simulator import SimulationSettings, ZeroTorque, simulate
from predictive_control.task.trajectory import HalfCircle

STD_REL_TOL = 0.1
"""Sample standard deviation of 3 x 500 readings within 10 % of the requested one (the
standard error of a std estimate from n = 1500 normal samples is 1.8 %)."""
Q_STD, V_STD = 1e-3, 2e-2


class Recorder(ZeroTorque):
    """Zero torque; records every state the simulator lets the controller see."""

    def __init__(self, n):
        super().__init__(n)
        self.updates, self.stages = [], []

    def update(self, t, q, v, acceleration):
        self.updates.append((t, q.copy(), v.copy()))

    def torque(self, t, q, v):
        self.stages.append((t, q.copy(), v.copy()))
        return super().torque(t, q, v)


def _run(**noise):
    robot = load_robot("planar_3dof", load_visuals=False)
    q0 = robot.neutral() + np.array([0.3, 0.0, 0.5])
    controller = Recorder(robot.n_actuators)
    result = simulate(
        PartitionedDynamics(robot),
        controller,
        HalfCircle(center=(0, 0), radius=0.1, duration_s=1.0),
        q0,
        settings=SimulationSettings(duration_s=0.5, dt_s=1e-3),
        **noise,
    )
    return result, controller


def test_controller_sees_noise_of_the_requested_size_and_the_plant_does_not():
    """With noise_q / noise_v, the states at the step starts differ from the plant's by
    zero-mean noise of those standard deviations; the plant's motion is unchanged."""
    clean, _ = _run()
    noisy, seen = _run(noise_q=Q_STD, noise_v=V_STD, seed=3)
    np.testing.assert_array_equal(noisy.q, clean.q)  # zero torque: noise cannot act
    q_seen = np.array([q for _, q, _ in seen.updates])
    v_seen = np.array([v for _, _, v in seen.updates])
    dq, dv = q_seen - noisy.q, v_seen - noisy.v
    assert np.std(dq) == pytest.approx(Q_STD, rel=STD_REL_TOL)
    assert np.std(dv) == pytest.approx(V_STD, rel=STD_REL_TOL)
    assert abs(np.mean(dq)) < 4 * Q_STD / np.sqrt(dq.size)
    assert noisy.meta["noise"] == {"q_std_rad": Q_STD, "v_std_rad_s": V_STD, "seed": 3}
    assert "noise" not in clean.meta


def test_one_reading_per_step_is_used_at_all_its_stages():
    """The first stage of a step sees exactly the reading the step start's update saw."""
    _, seen = _run(noise_q=Q_STD, noise_v=V_STD, seed=1)
    first_stages = seen.stages[0::4][: len(seen.updates)]
    for (t_u, q_u, v_u), (t_s, q_s, v_s) in zip(seen.updates, first_stages):
        assert t_u == t_s
        np.testing.assert_array_equal(q_u, q_s)
        np.testing.assert_array_equal(v_u, v_s)


def test_equal_seeds_repeat_and_other_seeds_differ():
    """The noise is seeded: the same seed gives the same readings, another seed others."""
    _, a = _run(noise_q=Q_STD, seed=5)
    _, b = _run(noise_q=Q_STD, seed=5)
    _, c = _run(noise_q=Q_STD, seed=6)
    qa, qb, qc = (np.array([q for _, q, _ in r.updates]) for r in (a, b, c))
    np.testing.assert_array_equal(qa, qb)
    assert np.abs(qa - qc).max() > Q_STD


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"q_std_rad": -1e-3}, "noise_q"),
        ({"v_std_rad_s": np.inf}, "noise_v"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_bad_noise_settings_are_refused(kwargs, name):
    """Negative or non-finite deviations and non-integer seeds fail, naming the setting."""
    with pytest.raises(SettingsError, match=name):
        MeasurementNoise(**kwargs)
