"""Identification of the springs and a payload: known answers on synthetic records.

The records are closed loops of the excitation PD on the Pinocchio RK4 plant with the
springs 20 % softer and the payload 20 % heavier than the model: the plant's values are the
known answer. Without noise the record's q'' and torques satisfy the plant's equation of
motion to roundoff, so the identification is exact; with noise added to q, q' the estimates
must fall within their stated intervals.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from predictive_control import PassiveJoint, load_robot
from predictive_control.errors import UnexcitedParameterError
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.identification import MotionRecord, identify, record_from_result
from predictive_control.identification.differentiation import (
    SmoothingDifferentiator,
    estimate_noise_std,
)
from predictive_control.identification.estimation import Fit, noise_bias
from predictive_control.identification.excitation import (
    ExcitationSettings,
    MultiSine,
    joint_amplitudes,
    run_excitation,
)
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.model_error import ModelScale, scaled_robot
from predictive_control.model.physical_parameters import link_inertia, with_parameters

SCALE = ModelScale(stiffness=0.8, link_mass=(("tip", 1.2),))
"""The plant's model error in the 3DoF records."""
EXACT_TOL = 1e-9
"""Relative error of an estimate from an exact record: the record's q'' and torque satisfy
ABA to ~1e-14 of the torques, the column-scaled regressor's condition number is below
CONDITION_BOUND, so the least-squares error is ~1e-12; 1e-9 leaves a margin of 1e3."""
CONDITION_BOUND = 1e2
"""The excitation's column-scaled regressors are well conditioned (checked)."""
CI_MARGIN = 2.0
"""A noisy record's estimate lies within CI_MARGIN times its 95 % interval plus its
estimated noise bias (2x the 95 % half-width is ~4 sigma: one seeded draw, no flakiness)."""


@pytest.fixture(scope="module")
def arm3_record():
    """(model, exact record) of a 3 s excitation of the 3DoF arm on the mismatched plant."""
    robot = load_robot("planar_3dof", load_visuals=False)
    q0 = load_benchmark("3dof").q0
    result = run_excitation(
        robot, q0, ExcitationSettings(duration_s=3.0, ramp_s=0.5), plant_scale=SCALE
    )
    assert result.status == "ok"
    return robot, record_from_result(result, robot, "excitation")


@pytest.fixture(scope="module")
def ur5_record():
    """(model, exact record) of a 2 s excitation of the UR5 with passive wrists, gravity,
    on a plant with both springs 20 % softer and the last link 20 % heavier."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot(
            "ur5",
            passive=[
                PassiveJoint("wrist_1_joint", 20.0, 1.0, -1.8),
                PassiveJoint("wrist_2_joint", 10.0, 0.5, -1.57),
            ],
            load_visuals=False,
        )
    q0 = np.array([0.0, -1.2, 1.5, -1.8, -1.57, 0.0])
    scale = ModelScale(stiffness=0.8, link_mass=(("wrist_3_link", 1.2),))
    result = run_excitation(
        robot, q0, ExcitationSettings(duration_s=2.0, ramp_s=0.3), plant_scale=scale
    )
    assert result.status == "ok"
    return robot, record_from_result(result, robot, "excitation")


def relative(value: float, true: float) -> float:
    return abs(value - true) / abs(true)


def test_exact_record_gives_the_plant_values(arm3_record):
    """Without noise, k, c, q_rest of A3 and the tip mass are the plant's to 1e-9."""
    robot, record = arm3_record
    found = identify(record, robot, masses=["tip"])
    assert found.excitation.condition < CONDITION_BOUND
    assert relative(found.estimate("A3.stiffness").value, 8.0) < EXACT_TOL
    assert relative(found.estimate("A3.damping").value, 2.0) < EXACT_TOL
    assert abs(found.estimate("A3.rest_position").value) < EXACT_TOL
    assert relative(found.estimate("tip.mass").value, 12.0) < EXACT_TOL
    assert found.differentiator is None and found.equation_filter is None


def test_exact_record_gives_the_payload_inertia_and_holds_what_a_planar_motion_hides(
    arm3_record,
):
    """The tip's m, m c_x, m c_y and I_zz (about A3's origin) are the plant's to 1e-9; the
    six parameters a motion about parallel z axes cannot excite are held, by name."""
    robot, record = arm3_record
    found = identify(record, robot, inertials=["tip"])
    true = 1.2 * link_inertia(robot, "tip", "test").in_joint_frame()
    for name, index in (("m", 0), ("m_cx", 1), ("I_zz", 9)):
        assert relative(found.estimate(f"tip.{name}").value, true[index]) < EXACT_TOL, name
    assert abs(found.estimate("tip.m_cy").value) < EXACT_TOL * true[0]
    held = sorted(name for name, _ in found.excitation.held)
    assert held == sorted(f"tip.{n}" for n in ("m_cz", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz"))


def test_exact_ur5_record_gives_both_wrist_springs_and_the_last_link_mass(ur5_record):
    """UR5 with gravity: both wrist springs' k, c, q_rest and wrist_3_link's mass to 1e-9."""
    robot, record = ur5_record
    found = identify(record, robot, masses=["wrist_3_link"])
    for joint, k, c, rest in (
        ("wrist_1_joint", 16.0, 1.0, -1.8),
        ("wrist_2_joint", 8.0, 0.5, -1.57),
    ):
        assert relative(found.estimate(f"{joint}.stiffness").value, k) < EXACT_TOL
        assert relative(found.estimate(f"{joint}.damping").value, c) < EXACT_TOL
        assert relative(found.estimate(f"{joint}.rest_position").value, rest) < EXACT_TOL
    mass = 1.2 * link_inertia(robot, "wrist_3_link", "test").inertia.mass
    assert relative(found.estimate("wrist_3_link.mass").value, mass) < EXACT_TOL


def test_noisy_record_estimates_lie_within_their_intervals(arm3_record):
    """Encoder-like noise on q, q' (q'' differentiated): every estimate is within
    CI_MARGIN x its 95 % interval (plus its estimated noise bias) of the plant's value."""
    robot, record = arm3_record
    rng = np.random.default_rng(7)
    noisy = MotionRecord(
        record.t, record.q + rng.normal(0, 1e-4, record.q.shape),
        record.v + rng.normal(0, 1e-2, record.v.shape), None, record.tau, "noisy",
    )  # fmt: skip
    found = identify(noisy, robot, masses=["tip"])
    assert found.differentiator is not None and found.differentiator.delay_s == 0.0
    assert np.allclose(found.noise.q, 1e-4, rtol=0.1)
    assert np.allclose(found.noise.v, 1e-2, rtol=0.1)
    for name, true in (("A3.stiffness", 8.0), ("A3.damping", 2.0), ("A3.rest_position", 0.0),
                       ("tip.mass", 12.0)):  # fmt: skip
        e = found.estimate(name)
        assert abs(e.value - true) <= CI_MARGIN * e.ci95 + abs(e.bias), (name, e)


def test_record_at_rest_is_refused_naming_the_damping(arm3_record):
    """A record in which the passive joint does not move cannot give its damping."""
    robot, _ = arm3_record
    n = 200
    q0 = load_benchmark("3dof").q0
    t = np.arange(n) * 1e-3
    dyn = PartitionedDynamics(robot)
    rest = MotionRecord(
        t, np.tile(q0, (n, 1)), np.zeros((n, 3)), np.zeros((n, 3)),
        np.tile(dyn.static_torque(q0), (n, 1)), "at rest",
    )  # fmt: skip
    with pytest.raises(UnexcitedParameterError, match=r"A3\.damping"):
        identify(rest, robot)


def test_collinear_columns_are_refused_naming_both_parameters(arm3_record):
    """A passive joint that stays at one angle while its velocity varies (a record that is
    not a motion): its stiffness and spring offset columns are collinear, both are named."""
    robot, record = arm3_record
    q = np.array(record.q)
    q[:, 2] = 0.3
    broken = MotionRecord(record.t, q, record.v, record.a, record.tau, "collinear")
    with pytest.raises(UnexcitedParameterError) as info:
        identify(broken, robot)
    assert {"A3.stiffness", "A3.spring_offset"} <= set(info.value.parameters)


def test_identified_robot_is_the_plant(arm3_record):
    """The identified robot's mass matrix and spring torque are the plant robot's."""
    robot, record = arm3_record
    found = identify(record, robot, masses=["tip"])
    mine, plant = found.identified_robot(), scaled_robot(robot, SCALE)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)
        M1 = pin.crba(mine.model, mine.model.createData(), q)
        M2 = pin.crba(plant.model, plant.model.createData(), q)
        assert np.allclose(M1, M2, rtol=1e-9, atol=1e-9)
        assert np.allclose(mine.passive_torque(q, v), plant.passive_torque(q, v), atol=1e-8)


def test_with_parameters_equals_the_scaled_robot():
    """A robot given the scaled payload and springs by value equals the scaled robot."""
    robot = load_robot("planar_3dof", load_visuals=False)
    scaled = scaled_robot(robot, SCALE)
    tip = link_inertia(robot, "tip", "test").inertia
    heavier = pin.Inertia(1.2 * tip.mass, tip.lever, 1.2 * tip.inertia)
    mine = with_parameters(robot, scaled.passive_joints, {"tip": heavier})
    q = np.array([0.3, -0.7, 1.1])
    assert np.allclose(
        pin.crba(mine.model, mine.model.createData(), q),
        pin.crba(scaled.model, scaled.model.createData(), q),
        rtol=1e-12,
    )
    assert mine.passive_joints == scaled.passive_joints


def test_gaussian_derivatives_of_a_sine_are_exact():
    """L D^d of sin(w t) is -w^2 ... times the Gaussian's gain and the central difference's
    factor exactly (to roundoff): the derivatives are those of the one smoothed series."""
    dt, sigma, w = 1e-3, 0.02, 2 * np.pi * 3.0
    filt = SmoothingDifferentiator(sigma, dt)
    t = np.arange(3000) * dt
    x = np.sin(w * t)
    centre = t[filt.edge : t.size - filt.edge]
    k = np.arange(-filt.half_width, filt.half_width + 1)
    g = np.exp(-0.5 * (k * dt / sigma) ** 2)
    gain = float(np.sum(g * np.cos(w * k * dt)) / g.sum())  # the sampled Gaussian's response
    first = np.sin(w * dt) / dt
    second = (2 - 2 * np.cos(w * dt)) / dt**2
    assert np.allclose(filt.apply(x), gain * np.sin(w * centre), atol=1e-12)
    assert np.allclose(filt.apply(x, 1), gain * first * np.cos(w * centre), atol=1e-9)
    assert np.allclose(filt.apply(x, 2), -gain * second * np.sin(w * centre), atol=1e-7)


def test_noise_gain_is_the_filtered_noise_std():
    """White noise of std s leaves L D^d with std s x noise_gain(d) (200000 samples: the
    sample std is within 1 %)."""
    filt = SmoothingDifferentiator(0.01, 1e-3)
    noise = np.random.default_rng(0).normal(0.0, 1.0, 200_000)
    for d in range(3):
        assert np.std(filt.apply(noise, d)) == pytest.approx(filt.noise_gain(d), rel=0.01)


def test_noise_estimate_of_a_noisy_smooth_signal():
    """The third-difference estimate finds the std of white noise on a smooth signal."""
    t = np.arange(20000) * 1e-3
    signal = np.column_stack([np.sin(2 * t), 0.3 * np.cos(5 * t)])
    noise = np.random.default_rng(1).normal(0.0, [1e-4, 1e-2], signal.shape)
    assert estimate_noise_std(signal + noise) == pytest.approx([1e-4, 1e-2], rel=0.03)


def test_noise_bias_predicts_the_attenuation_of_a_noisy_regressor():
    """y = x a with a measured as a + n: least squares attenuates x by var(a) / (var(a) +
    s^2); the replay's bias estimate is that (to the sampling error of 100000 rows)."""
    rng = np.random.default_rng(2)
    n, s, x = 100_000, 0.5, 3.0
    a = rng.normal(0.0, 1.0, n)
    measured = a + rng.normal(0.0, s, n)
    replay = measured + rng.normal(0.0, s, n)
    A = measured[:, None, None]
    y = (x * a)[:, None]
    x_hat = float(measured @ (x * a) / (measured @ measured))
    fit = Fit(np.array([x_hat]), np.zeros((1, 1)), y - A[:, :, 0] * x_hat, np.ones(1), np.ones(1))
    bias = noise_bias(
        A, (replay - measured)[:, None, None], np.zeros((n, 1)), fit, np.ones(1, bool)
    )
    expected = x_hat - x  # the actual attenuation, -x s^2 / (1 + s^2) = -0.6
    assert bias[0] == pytest.approx(expected, rel=0.05)


def test_multisine_derivatives_and_envelope():
    """The references' q' and q'' are their derivatives (central differences to 1e-5), they
    start and end at rest on q0, stay within the amplitudes, and no two joints share a
    frequency."""
    settings = ExcitationSettings(duration_s=6.0, ramp_s=1.0)
    refs = MultiSine(np.array([0.1, -0.2]), np.array([0.3, 0.2]), settings)
    h = 1e-5
    for t in (0.4, 2.3, 5.7):
        q_m, _, _ = refs(t - h)
        q_p, _, _ = refs(t + h)
        _, v, a = refs(t)
        v_m, v_p = refs(t - h)[1], refs(t + h)[1]
        assert np.allclose((q_p - q_m) / (2 * h), v, atol=1e-5)
        assert np.allclose((v_p - v_m) / (2 * h), a, atol=1e-4)
    for t in (0.0, settings.duration_s):
        q, v, a = refs(t)
        assert np.allclose(q, refs.q0, atol=1e-12) and np.allclose(v, 0, atol=1e-12)
    grid = np.linspace(0, settings.duration_s, 3001)
    peak = np.max(np.abs([refs(t)[0] - refs.q0 for t in grid]), axis=0)
    assert np.all(peak <= np.array([0.3, 0.2]) * (1 + 1e-6))
    assert not set(refs.omega[0]) & set(refs.omega[1])


def test_amplitudes_respect_joint_limits():
    """A joint that starts near its limit moves less (limit_margin of the distance)."""
    robot = load_robot("planar_3dof", load_visuals=False)
    q0 = np.array([3.0, 0.0, 0.0])  # 0.1416 rad below A1's upper limit
    amplitudes = joint_amplitudes(robot, q0, ExcitationSettings(amplitude_rad=0.3))
    assert amplitudes[0] == pytest.approx(0.8 * (3.1416 - 3.0))
    assert amplitudes[1] == pytest.approx(0.3)
