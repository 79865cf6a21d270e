"""The flexible-link arm's recipe: a beam lumped into rigid bars and springs
(:mod:`predictive_control.model.flexible_link`) against the Euler-Bernoulli beam it
stands for, and the bundled files against the recipe."""

from __future__ import annotations

import math

import numpy as np
import pytest

from predictive_control.errors import SettingsError
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.flexible_link import (
    CANTILEVER_ROOT,
    FLEXIBLE_ARM,
    FLEXIBLE_BEAM,
    Beam,
    lumped_chain,
)
from predictive_control.model.passive_modes import held_frequencies
from predictive_control.model.planar_chain import planar_chain_mjcf, planar_chain_urdf
from predictive_control.model.robot import load_robot
from predictive_control.model.sources import bundled_robots

ROOT_TOL = 1e-12
"""beta_1 L against cos x cosh x = -1 (a root to double precision: the residual
cos x cosh x + 1 is ~cosh(1.875) = 3.3 times the rounding of x)."""
LUMPING_CONSTANT = 0.25
"""The centre-spring lumping overestimates omega_1 by about 0.23 / n^2 (measured 0.2295 for
n >= 8, 0.243 at n = 2): the bound used is 0.25 / n^2."""
ORDER_TOL = 0.1
"""log2 of the error ratio between n and 2n springs is 2 (second order) within this for
n >= 4 (measured 2.07 at n = 4, 2.00 at n = 16)."""
FILE_NUMBER_RTOL = 1e-9
"""The generator writes 10 significant digits (``%.10g``)."""
MODEL_TOL = 1e-12
"""Mass matrices and passive torques of the URDF and MJCF forms (rounding only)."""
SEED = 3


def chain_robot(tmp_path, spec):
    path = tmp_path / f"{spec.name}.urdf"
    path.write_text(planar_chain_urdf(spec), encoding="utf-8")
    return load_robot(path, load_visuals=False)


def test_cantilever_root_solves_the_frequency_equation():
    """beta_1 L is the smallest positive root of cos x cosh x = -1 (and near 1.875)."""
    x = CANTILEVER_ROOT
    assert abs(math.cos(x) * math.cosh(x) + 1.0) <= ROOT_TOL * math.cosh(x)
    assert x == pytest.approx(1.875, abs=1e-3)


def test_lumped_springs_and_bars_follow_the_recipe():
    """k = EI / l, c = beta k; bars l/2, l, ..., l/2 with the beam's mass and rho_A l^3 / 12."""
    beam = Beam(10.0, 0.4, 2.0, damping_time_s=1e-3)
    spec = lumped_chain("b", [(beam, 4)])
    l = 0.1
    assert spec.lengths == pytest.approx([l / 2, l, l, l, l / 2])
    assert sum(spec.lengths) == pytest.approx(beam.length_m)
    assert sum(spec.masses) == pytest.approx(beam.mass_kg)
    assert spec.inertias == pytest.approx([2.0 * b**3 / 12 for b in spec.lengths])
    assert sorted(spec.passive) == [1, 2, 3, 4]
    for k, c in spec.passive.values():
        assert (k, c) == pytest.approx((10.0 / l, 1e-3 * 10.0 / l))


@pytest.mark.parametrize("n", [2, 4, 8, 16, 32])
def test_lumped_first_mode_converges_to_the_cantilever(tmp_path, n):
    """A clamped beam of n centre springs (motor held) has its first natural frequency within
    0.25 / n^2 above the Euler-Bernoulli cantilever's (1.8751)^2 sqrt(EI / (rho_A L^4))."""
    robot = chain_robot(tmp_path, lumped_chain("beam", [(FLEXIBLE_BEAM, n)]))
    omega = held_frequencies(robot, robot.neutral())[0]
    exact = FLEXIBLE_BEAM.cantilever_frequency()
    error = omega / exact - 1.0
    assert 0.0 < error <= LUMPING_CONSTANT / n**2, f"n = {n}: {omega:.4f} vs {exact:.4f} rad/s"


def test_lumping_error_is_second_order(tmp_path):
    """The first mode's error falls by 4 (2^2) each time the springs double, n = 4 .. 32."""
    exact = FLEXIBLE_BEAM.cantilever_frequency()
    errors = []
    for n in (4, 8, 16, 32):
        robot = chain_robot(tmp_path, lumped_chain(f"beam{n}", [(FLEXIBLE_BEAM, n)]))
        errors.append(held_frequencies(robot, robot.neutral())[0] / exact - 1.0)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    np.testing.assert_allclose(orders, 2.0, atol=ORDER_TOL)


def test_arm_with_motors_held_is_one_lumped_beam_of_twice_the_length():
    """flexible_arm with both motors held: the first mode is the 0.6 m cantilever's within
    the recipe's lumping error for n = 6 (0.25 / 36)."""
    robot = load_robot("flexible_arm", load_visuals=False)
    omega = held_frequencies(robot, robot.neutral())[0]
    exact = FLEXIBLE_BEAM.cantilever_frequency(2 * FLEXIBLE_BEAM.length_m)
    assert 0.0 < omega / exact - 1.0 <= LUMPING_CONSTANT / 6**2


def test_stiffness_proportional_damping_gives_zeta_beta_omega_over_two():
    """Each underdamped mode of the held arm has the damping ratio beta omega_i / 2 (the
    damped companion's eigenvalues against the undamped frequencies)."""
    robot = load_robot("flexible_arm", load_visuals=False)
    q = robot.neutral()
    omega = held_frequencies(robot, q)
    u = robot.passive_v
    M = PartitionedDynamics(robot).mass_matrix(q)[np.ix_(u, u)]
    dK, dC = robot.passive_torque_derivatives()
    K, C = -dK[np.ix_(u, u)], -dC[np.ix_(u, u)]
    p = u.size
    companion = np.block([[np.zeros((p, p)), np.eye(p)],
                          [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])  # fmt: skip
    values = np.linalg.eigvals(companion)
    beta = FLEXIBLE_BEAM.damping_time_s
    underdamped = [w for w in omega if beta * w / 2 < 1.0]
    assert len(underdamped) >= 3
    for w in underdamped:
        lam = values[np.argmin(np.abs(np.abs(values) - w))]  # |lambda| = omega_i
        assert -lam.real / abs(lam) == pytest.approx(beta * w / 2, rel=1e-9)


def test_bundled_files_are_the_recipe():
    """robots/flexible_arm.urdf and flexible_arm_mjcf.xml are the generator's text of
    FLEXIBLE_ARM, with motors A1, A5 and k = 200 N m/rad, c = 0.5 N m s/rad on the others."""
    files = bundled_robots()
    assert files["flexible_arm"].read_text(encoding="utf-8") == planar_chain_urdf(FLEXIBLE_ARM)
    assert files["flexible_arm_mjcf"].read_text(encoding="utf-8") == planar_chain_mjcf(FLEXIBLE_ARM)
    robot = load_robot("flexible_arm", load_visuals=False)
    assert robot.nv == 8 and list(robot.actuated_v) == [0, 4]
    for joint in robot.passive_joints:
        assert (joint.stiffness, joint.damping) == pytest.approx((200.0, 0.5), rel=FILE_NUMBER_RTOL)


def test_mjcf_twin_has_the_urdf_dynamics():
    """flexible_arm_mjcf reads as flexible_arm: the same passive joints, H, mass matrix and
    passive torque at random states (its mid-span motor carries no spring)."""
    urdf = load_robot("flexible_arm", load_visuals=False)
    mjcf = load_robot("flexible_arm_mjcf", load_visuals=False)
    assert [j.name for j in mjcf.passive_joints] == [j.name for j in urdf.passive_joints]
    np.testing.assert_array_equal(mjcf.H, urdf.H)
    a, b = PartitionedDynamics(urdf), PartitionedDynamics(mjcf)
    rng = np.random.default_rng(SEED)
    for _ in range(3):
        q, v = rng.uniform(-1, 1, 8), rng.uniform(-1, 1, 8)
        np.testing.assert_allclose(b.mass_matrix(q), a.mass_matrix(q), rtol=0, atol=MODEL_TOL)
        np.testing.assert_allclose(
            mjcf.passive_torque(q, v), urdf.passive_torque(q, v), rtol=MODEL_TOL, atol=MODEL_TOL
        )


def test_beam_refuses_a_non_physical_value():
    """A beam with EI <= 0 or a negative damping time is a SettingsError naming the field."""
    with pytest.raises(SettingsError, match="bending_stiffness_Nm2"):
        Beam(0.0, 0.3, 2.5)
    with pytest.raises(SettingsError, match="damping_time_s"):
        Beam(20.0, 0.3, 2.5, damping_time_s=-1.0)
