"""Tests of the partitioned dynamics (paper Eqs. (1)-(5)) against independent references.

Four kinds of check: the CRBA/RNEA model of the bundled planar arms against the hand-derived
Lagrange model of :mod:`planar_reference`; a physical invariant (energy balance with springs
and dampers under zero torque); every analytical derivative against central finite
differences; and the algebra of the transformation T of Eq. (4) and the torque of Eq. (5).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import numpy as np
import pinocchio as pin
import pytest
from planar_reference import PLANAR_3DOF_REFERENCE, PLANAR_4DOF_REFERENCE, PlanarChainReference
from scipy.integrate import cumulative_simpson

from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.passive_joints import PassiveJoint
from predictive_control.model.robot import load_robot
from predictive_control.sim.simulator import SimulationSettings, ZeroTorque, simulate
from predictive_control.task.trajectory import StraightLine

SEED = 20240613
"""Seed of every random state drawn here (failures are reproducible)."""

N_STATES = 8
"""Random states per check: enough to visit all quadrants of the joint angles."""

REFERENCE_RTOL = 1e-10
"""M, h of the toolkit vs the hand model, relative to their largest entry. Both are exact
closed forms evaluated in double precision (observed ~1e-15 relative); 1e-10 leaves five
orders of magnitude for the round-off of the recursive algorithms, while any modelling error
(a wrong inertia, lever arm, or sign of the spring) shows up at 1e-3 or more."""

FD_EPS = 1e-6
"""Step of the first-order central differences [rad, rad/s, rad/s^2]."""

FD_RTOL = 1e-6
"""Analytical vs central-difference first derivatives, relative to max(1, largest entry).
Truncation error ~ eps^2 |f'''| ~ 1e-12 and round-off ~ 1e-16 |f| / eps ~ 1e-8 (|f| ~ 1e2
for the UR5 under gravity; observed <= 7e-9); 1e-6 leaves a factor > 100, while a missing
spring or damper derivative is an error of k or c, i.e. >= 1e-1 relative."""

FD2_EPS = 1e-4
"""Time step of the second difference r(q - v e) - 2 r(q) + r(q + v e) [s]."""

FD2_RTOL = 1e-6
"""Classical drift vs second difference, relative to max(1, |drift|). Truncation
e^2 |r''''| / 12 ~ 1e-8 |v|^4 |r| and round-off 4e-16 |r| / e^2 ~ 4e-8 (observed <= 5e-8);
1e-6 covers both, while the spatial instead of the classical acceleration is off by ~0.3."""

ROUND_TRIP_RTOL = 1e-9
"""ABA followed by RNEA/Eq. (5) vs the torque put in, relative to max(1, |tau|): the loss is
about cond(M) * 1e-16 (cond(M) <= ~1e4 for these arms)."""

ORTHO_TOL = 1e-12
"""Entries of T H that must vanish, and of T T^T - I (SVD / permutation round-off)."""

ENERGY_RTOL = 1e-7
"""|E(t0) - E(t) - integral of sum c_j v_j^2| over 2 s, relative to E(t0). RK4 with h = 1 ms
has a global error O(h^4); observed 3e-10 (3DoF), 7e-9 (4DoF), 6e-9 (UR5) of E(t0), and
halving/doubling h changes it by 16x (see the order test), so it is integrator error,
not a modelling error. The Simpson quadrature of the damper power is O(h^4) as well."""

ENERGY_ORDER_RANGE = (11.0, 22.0)
"""Residual(2 h) / residual(h) of a fourth-order method: 2^4 = 16, with margin for the
higher-order terms and the quadrature."""


# -- robots under test ---------------------------------------------------------------------
pytestmark = pytest.mark.filterwarnings("ignore::predictive_control.errors.ModelWarning")
"""example-robot-data's pendulums carry <dynamics damping> on motor-driven joints, which
load_robot names in a ModelWarning (tested in test_spring_forms.py); here it is expected."""
UR5_PASSIVE = (PassiveJoint("elbow_joint", 50.0, 1.5),)
PENDULUM_PASSIVE = (PassiveJoint("joint2", 5.0, 0.3, 0.4),)
"""A spring with rest position 0.4 rad on a continuous joint (nq = 2 > nv = 1 for it), to
exercise the tangent-space (pin.integrate / pin.difference) paths under gravity."""
H_GENERAL_3DOF = np.array([[1.0, 0.5], [0.2, 1.0], [0.3, -0.4]])
"""Coupled drive of all three joints by two motors (full column rank, not a selection)."""
H_REDUNDANT_3DOF = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
"""Three motors, rank 2: the third drives A1 and A2 together (redundant actuation)."""
H_GENERAL_4DOF = np.array([[1.0, 0.0, 0.3], [0.4, 1.0, 0.0], [0.0, -0.5, 1.0], [0.2, 0.1, 0.0]])
"""Three coupled motors on the 4DoF arm (rank 3)."""

ROBOTS: dict[str, tuple[str, dict]] = {
    "planar_3dof": ("planar_3dof", {}),
    "planar_4dof": ("planar_4dof", {}),
    "ur5_passive_elbow": ("ur5", {"passive": UR5_PASSIVE}),
    "planar_3dof_general_H": ("planar_3dof", {"actuation_matrix": H_GENERAL_3DOF}),
    "planar_3dof_redundant_H": ("planar_3dof", {"actuation_matrix": H_REDUNDANT_3DOF}),
    "planar_4dof_general_H": ("planar_4dof", {"actuation_matrix": H_GENERAL_4DOF}),
    "pendulum_continuous_passive": ("double_pendulum_continuous", {"passive": PENDULUM_PASSIVE}),
}
SELECTION = ["planar_3dof", "planar_4dof", "ur5_passive_elbow", "pendulum_continuous_passive"]
GENERAL = ["planar_3dof_general_H", "planar_4dof_general_H"]
REDUNDANT = ["planar_3dof_redundant_H"]
REFERENCES: dict[str, PlanarChainReference] = {
    "planar_3dof": PLANAR_3DOF_REFERENCE,
    "planar_4dof": PLANAR_4DOF_REFERENCE,
}


@cache
def dynamics_of(key: str) -> PartitionedDynamics:
    """The (cached) partitioned dynamics of one entry of :data:`ROBOTS`."""
    source, kwargs = ROBOTS[key]
    return PartitionedDynamics(load_robot(source, load_visuals=False, **kwargs))


def random_states(dyn: PartitionedDynamics, n: int = N_STATES):
    """Seeded random (q, q', q'') with angles in [-pi, pi], |q'| <= 2, |q''| <= 5."""
    rng = np.random.default_rng(SEED)
    model = dyn.model
    for _ in range(n):
        q = pin.integrate(model, dyn.robot.neutral(), rng.uniform(-np.pi, np.pi, model.nv))
        yield q, rng.uniform(-2.0, 2.0, model.nv), rng.uniform(-5.0, 5.0, model.nv)


def assert_close(actual, expected, rtol: float, what: str) -> float:
    """Assert max |actual - expected| <= rtol * max(1, max |expected|); return the error."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    scale = max(1.0, float(np.max(np.abs(expected), initial=0.0)))
    err = float(np.max(np.abs(actual - expected), initial=0.0))
    assert err <= rtol * scale, f"{what}: max error {err:.3g} > {rtol:g} * {scale:.3g}"
    return err


def central_difference(
    fun: Callable[[np.ndarray], np.ndarray],
    x: np.ndarray,
    step: Callable[[np.ndarray, np.ndarray], np.ndarray],
    n: int,
) -> np.ndarray:
    """d fun / d x by central differences along the n tangent directions, shape (..., n)."""
    cols = []
    for i in range(n):
        dx = np.zeros(n)
        dx[i] = FD_EPS
        cols.append((fun(step(x, dx)) - fun(step(x, -dx))) / (2.0 * FD_EPS))
    return np.stack(cols, axis=-1)


def second_difference_along(fun, model: pin.Model, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """d^2/dt^2 fun(q(t)) at t = 0 on the path q(t) = q + v t (q'' = 0) [m/s^2]."""
    e = FD2_EPS
    plus, minus = pin.integrate(model, q, e * v), pin.integrate(model, q, -e * v)
    return (fun(plus) - 2.0 * fun(q) + fun(minus)) / e**2


# -- a. against the hand-derived planar model ------------------------------------------------
@pytest.mark.parametrize("key", list(REFERENCES))
def test_mass_matrix_matches_hand_derived_model(key):
    """CRBA M(q) in relative angles equals L^T M_abs(L q) L of the hand-derived model."""
    dyn, ref = dynamics_of(key), REFERENCES[key]
    for q, _, _ in random_states(dyn):
        assert_close(dyn.mass_matrix(q), ref.mass_matrix(q), REFERENCE_RTOL, f"M at q={q}")


@pytest.mark.parametrize("key", list(REFERENCES))
def test_nonlinear_terms_match_hand_derived_model(key):
    """h(q, q') (centripetal + spring + damper) equals L^T h_abs(L q, L q') of the hand model."""
    dyn, ref = dynamics_of(key), REFERENCES[key]
    for q, v, _ in random_states(dyn):
        expected = ref.nonlinear_terms(q, v)
        assert_close(dyn.nonlinear_terms(q, v), expected, REFERENCE_RTOL, f"h at q={q}, v={v}")


@pytest.mark.parametrize("key", list(REFERENCES))
def test_passive_terms_alone_match_hand_model_at_rest(key):
    """At q' = 0, h reduces to the springs k (q - 0) on the passive joints only."""
    dyn, ref = dynamics_of(key), REFERENCES[key]
    for q, _, _ in random_states(dyn):
        expected = ref.nonlinear_terms(q, np.zeros_like(q))
        assert np.count_nonzero(expected) == len(ref.springs)
        assert_close(dyn.nonlinear_terms(q, np.zeros_like(q)), expected, REFERENCE_RTOL, "h")


@pytest.mark.parametrize("key", list(REFERENCES))
def test_tcp_and_energy_match_hand_derived_model(key):
    """TCP position and kinetic + spring energy equal the hand model's (paper's A_{n+1})."""
    dyn, ref = dynamics_of(key), REFERENCES[key]
    for q, v, _ in random_states(dyn):
        r = dyn.tcp_position(q)
        assert_close(r[:2], ref.tip_position(q), REFERENCE_RTOL, "TCP x, y")
        assert abs(r[2]) <= REFERENCE_RTOL, "the planar arm leaves the plane z = 0"
        energy = dyn.kinetic_energy(q, v) + dyn.potential_energy(q)
        assert_close(energy, ref.energy(q, v), REFERENCE_RTOL, "energy")


# -- b. energy balance ------------------------------------------------------------------------
ENERGY_CASES = {
    "planar_3dof": ([0.3, 0.8, 0.6], [1.0, -1.5, 2.0]),
    "planar_4dof": ([0.3, 0.8, -0.6, 0.5], [1.0, -1.5, 2.0, -2.0]),
    "ur5_passive_elbow": ([0.2, -1.0, 1.2, -0.5, 0.7, 0.1], [0.5, 0.3, -1.0, 1.0, 0.5, -0.5]),
}


def energy_residual(key: str, dt_s: float) -> tuple[float, float, float]:
    """Simulate 2 s with zero torque; return (max |E0 - E - W|, E0, W(2 s)) [J].

    E is the hand model's energy for the planar arms (independent of Pinocchio) and the
    toolkit's kinetic + gravity + spring energy for the UR5; W is the Simpson integral of
    the damper power sum_j c_j v_j^2 computed from the URDF/argument damping constants.
    """
    dyn = dynamics_of(key)
    robot = dyn.robot
    q0, v0 = (np.array(x, dtype=float) for x in ENERGY_CASES[key])
    r0 = dyn.tcp_position(q0)
    result = simulate(
        dyn,
        ZeroTorque(robot.n_actuators),
        StraightLine(r0, r0, duration_s=1.0),
        q0,
        v0,
        SimulationSettings(duration_s=2.0, dt_s=dt_s),
    )
    assert result.status == "ok", result.message
    if key in REFERENCES:
        ref = REFERENCES[key]
        energy = np.array([ref.energy(q, v) for q, v in zip(result.q, result.v)])
        power = ref.dissipation(result.v)
    else:
        energy = np.array(
            [dyn.kinetic_energy(q, v) + dyn.potential_energy(q) for q, v in zip(result.q, result.v)]
        )
        c = np.zeros(robot.nv)
        for pj in robot.passive_joints:
            c[robot.model.joints[robot.model.getJointId(pj.name)].idx_v] = pj.damping
        power = result.v**2 @ c
    dissipated = cumulative_simpson(power, x=result.t, initial=0.0)
    residual = float(np.max(np.abs(energy[0] - energy - dissipated)))
    return residual, float(energy[0]), float(dissipated[-1])


@pytest.mark.parametrize("key", list(ENERGY_CASES))
def test_energy_balance_with_springs_and_dampers(key):
    """Zero torque: E(t0) - E(t) equals the energy the dampers dissipated, to RK4 accuracy."""
    residual, e0, dissipated = energy_residual(key, 1e-3)
    assert dissipated > 0.1 * e0, "the test motion must exercise the dampers"
    assert residual <= ENERGY_RTOL * e0, f"energy balance off by {residual:.3g} J (E0 {e0:.3g} J)"


def test_energy_balance_error_is_fourth_order_in_the_step():
    """Doubling the RK4 step multiplies the energy-balance residual by ~2^4 = 16."""
    fine, _, _ = energy_residual("planar_3dof", 1e-3)
    coarse, _, _ = energy_residual("planar_3dof", 2e-3)
    ratio = coarse / fine
    low, high = ENERGY_ORDER_RANGE
    assert low <= ratio <= high, f"residual ratio {ratio:.3g} (fine {fine:.3g} J)"


# -- c. analytical derivatives vs finite differences ----------------------------------------
FD_ROBOTS = ["planar_3dof", "planar_4dof", "ur5_passive_elbow", "pendulum_continuous_passive"]


@pytest.mark.parametrize("key", FD_ROBOTS)
def test_linearise_d_dq_matches_finite_differences(key):
    """Linearisation.d_dq equals the central difference of M q'' + h in q (tangent space)."""
    dyn = dynamics_of(key)
    model, nv = dyn.model, dyn.nv
    for q, v, a in random_states(dyn):
        lin = dyn.linearise(q, v, a)
        fd = central_difference(
            lambda x, v=v, a=a: dyn.inverse_dynamics(x, v, a),
            q,
            lambda x, dx: pin.integrate(model, x, dx),
            nv,
        )
        assert_close(lin.d_dq, fd, FD_RTOL, f"d ID / dq at q={q}")


@pytest.mark.parametrize("key", FD_ROBOTS)
def test_linearise_d_dv_matches_finite_differences(key):
    """Linearisation.d_dv (Coriolis + damper part) equals the central difference in q'."""
    dyn = dynamics_of(key)
    for q, v, a in random_states(dyn):
        lin = dyn.linearise(q, v, a)
        fd = central_difference(
            lambda x, q=q, a=a: dyn.inverse_dynamics(q, x, a), v, np.add, dyn.nv
        )
        assert_close(lin.d_dv, fd, FD_RTOL, f"d ID / dv at q={q}")


@pytest.mark.parametrize("key", FD_ROBOTS)
def test_linearise_mass_and_value(key):
    """Linearisation.mass equals d ID / d q'' (differences) and id_value equals M q'' + h."""
    dyn = dynamics_of(key)
    for q, v, a in random_states(dyn):
        lin = dyn.linearise(q, v, a)
        fd = central_difference(
            lambda x, q=q, v=v: dyn.inverse_dynamics(q, v, x), a, np.add, dyn.nv
        )
        assert_close(lin.mass, fd, FD_RTOL, "d ID / da")
        assert_close(lin.mass, lin.mass.T, ORTHO_TOL, "M symmetric")
        expected = dyn.mass_matrix(q) @ a + dyn.nonlinear_terms(q, v)
        assert_close(lin.id_value, expected, ROUND_TRIP_RTOL, "ID value")


@pytest.mark.parametrize("key", FD_ROBOTS)
def test_tcp_jacobian_matches_finite_differences(key):
    """tcp_jacobian(q) equals the central difference of tcp_position(q)."""
    dyn = dynamics_of(key)
    model = dyn.model
    for q, _, _ in random_states(dyn):
        fd = central_difference(
            dyn.tcp_position, q, lambda x, dx: pin.integrate(model, x, dx), dyn.nv
        )
        assert_close(dyn.tcp_jacobian(q), fd, FD_RTOL, f"TCP Jacobian at q={q}")
        r, J = dyn.tcp_kinematics(q)
        assert_close(r, dyn.tcp_position(q), ORTHO_TOL, "tcp_kinematics position")
        assert_close(J, fd, FD_RTOL, "tcp_kinematics Jacobian")


@pytest.mark.parametrize("key", FD_ROBOTS)
def test_tcp_acceleration_drift_matches_second_difference(key):
    """Jdot q' equals d^2 r / dt^2 along q(t) = q + q' t (where q'' = 0)."""
    dyn = dynamics_of(key)
    for q, v, _ in random_states(dyn):
        fd = second_difference_along(dyn.tcp_position, dyn.model, q, v)
        assert_close(dyn.tcp_acceleration_drift(q, v), fd, FD2_RTOL, f"Jdot q' at q={q}")


@pytest.mark.parametrize("key", FD_ROBOTS)
def test_frame_kinematics_matches_finite_differences(key):
    """frame_kinematics of every frame: position, Jacobian (FD) and drift (2nd difference)."""
    dyn = dynamics_of(key)
    model = dyn.model
    integrate = lambda x, dx: pin.integrate(model, x, dx)  # noqa: E731
    for q, v, _ in random_states(dyn, n=3):
        for fid, frame in enumerate(model.frames):

            def position(x, fid=fid):
                return dyn.frame_position(x, fid)

            r, J, drift = dyn.frame_kinematics(q, v, fid)
            what = f"frame {frame.name} at q={q}"
            assert_close(r, position(q), ORTHO_TOL, f"{what}: position")
            assert_close(J, central_difference(position, q, integrate, dyn.nv), FD_RTOL, what)
            expected = second_difference_along(position, model, q, v)
            assert_close(drift, expected, FD2_RTOL, f"{what}: drift")


STACKED_ATOL = 1e-12
"""Stacked-model pass vs one pass per point, relative to max(1, largest entry): the same
recursions on the same numbers (observed 0 to 1e-15); any wrong block, copy or frame
offset is an error of order one."""


def points_of(dyn: PartitionedDynamics, n: int):
    """n random points stacked as (Q, V, A)."""
    Q, V, A = zip(*random_states(dyn, n))
    return np.array(Q), np.array(V), np.array(A)


def one_point(dyn: PartitionedDynamics, q, v, a, frame_id: int):
    """d_dq, d_dv, M, ID, r, J at one point, straight from Pinocchio on the robot's model."""
    model, data = dyn.model, dyn.model.createData()
    dq, dv, M = (x.copy() for x in pin.computeRNEADerivatives(model, data, q, v, a))
    M = np.triu(M) + np.triu(M, 1).T
    ID = pin.rnea(model, data, q, v, a) - dyn.robot.passive_torque(q, v)
    dK, dC = dyn.robot.passive_torque_derivatives()
    J = pin.computeFrameJacobian(model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
    r = data.oMf[frame_id].translation.copy()
    return dq - dK, dv - dC, M, ID, r, J


@pytest.mark.parametrize("key", FD_ROBOTS)
def test_stacked_pass_equals_one_pass_per_point(key):
    """linearise_many (K copies in one model) equals K separate Pinocchio passes, for the
    TCP and for a frame halfway along the chain (which fewer joints move)."""
    dyn = dynamics_of(key)
    K = 5
    Q, V, A = points_of(dyn, K)
    halfway = dyn.model.frames[dyn.robot.tcp_frame_id].parentJoint // 2 + 1
    frames = {dyn.robot.tcp_frame_id, dyn.model.getFrameId(dyn.model.names[halfway])}
    names = ("d_dq", "d_dv", "M", "ID", "r", "J")
    for frame_id in frames:
        got = dyn.linearise_many(Q, V, A, frame_id)
        for k in range(K):
            expected = one_point(dyn, Q[k], V[k], A[k], frame_id)
            for name, x, y in zip(names, got, expected):
                assert_close(x[k], y, STACKED_ATOL, f"{name} of point {k}, frame {frame_id}")


@pytest.mark.parametrize("key", FD_ROBOTS)
def test_one_point_linearisation_is_the_one_copy_stacked_pass(key):
    """linearise_many at one point (its one-point path: Pinocchio's pass on the robot's
    model and one compiled call for the blocks and the spring-damper law) gives the
    one-copy stacked pass with the passive terms taken off by the numpy statements, bit
    for bit, and the independent per-point pass within STACKED_ATOL; for the TCP and a
    frame halfway along the chain."""
    from predictive_control.model.stacked_model import StackedPasses

    dyn = dynamics_of(key)
    Q, V, A = points_of(dyn, 3)
    halfway = dyn.model.frames[dyn.robot.tcp_frame_id].parentJoint // 2 + 1
    frames = {dyn.robot.tcp_frame_id, dyn.model.getFrameId(dyn.model.names[halfway])}
    dK, dC = dyn.robot.passive_torque_derivatives()
    names = ("d_dq", "d_dv", "M", "ID", "r", "J")
    for frame_id in frames:
        passes = StackedPasses(dyn.model, frame_id)
        for k in range(Q.shape[0]):
            point = Q[k : k + 1], V[k : k + 1], A[k : k + 1]
            got = dyn.linearise_many(*point, frame_id)
            Dq, Dv, M, ID, r, J = passes.evaluate(*point)
            ID -= dyn.robot.passive_torque(Q[k], V[k])
            expected = (Dq - dK, Dv - dC, M, ID, r, J)
            direct = one_point(dyn, Q[k], V[k], A[k], frame_id)
            for name, x, y, z in zip(names, got, expected, direct):
                assert x.shape == y.shape and x.flags.c_contiguous, name
                np.testing.assert_array_equal(x, y, err_msg=f"{name}, frame {frame_id}")
                assert_close(x[0], z, STACKED_ATOL, f"{name} of point {k}, frame {frame_id}")


BRANCHED_URDF = """<?xml version="1.0"?>
<robot name="two_branches">
  <link name="base"/>
  {links}
  <joint name="a1" type="revolute"><parent link="base"/><child link="la1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit effort="50" velocity="5"/></joint>
  <joint name="a2" type="revolute"><parent link="la1"/><child link="la2"/>
    <origin xyz="0.3 0 0" rpy="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit effort="50" velocity="5"/></joint>
  <joint name="b1" type="revolute"><parent link="base"/><child link="lb1"/>
    <origin xyz="0 0.2 0"/><axis xyz="1 0 0"/><limit effort="50" velocity="5"/></joint>
  <joint name="b2" type="continuous"><parent link="lb1"/><child link="lb2"/>
    <origin xyz="0 0.25 0"/><axis xyz="0 0 1"/></joint>
  <joint name="tcp_joint" type="fixed"><parent link="la2"/><child link="tcp"/>
    <origin xyz="0.2 0.05 -0.1"/></joint>
  <link name="tcp"/>
</robot>"""
"""A tree: branch a (with the TCP, at an offset from its joint) and branch b (whose
joints do not move the TCP; b2 continuous, nq = 5 > nv = 4)."""


def test_stacked_pass_on_a_branched_tree(tmp_path):
    """On a tree, the TCP Jacobian has zero columns for the other branch, and the stacked
    pass equals one Pinocchio pass per point (also with nq > nv)."""
    inertial = (
        '<inertial><mass value="{m}"/><origin xyz="0.1 0.02 0"/>'
        '<inertia ixx="0.01" iyy="0.02" izz="0.03" ixy="0.001" ixz="0" iyz="0"/></inertial>'
    )
    links = "".join(
        f'<link name="{name}">{inertial.format(m=m)}</link>'
        for name, m in (("la1", 1.0), ("la2", 0.7), ("lb1", 1.2), ("lb2", 0.5))
    )
    path = tmp_path / "tree.urdf"
    path.write_text(BRANCHED_URDF.format(links=links))
    robot = load_robot(path, load_visuals=False, passive=[PassiveJoint("a2", 10.0, 0.5)])
    dyn = PartitionedDynamics(robot)
    assert dyn.model.nq == dyn.nv + 1
    K = 7
    Q, V, A = points_of(dyn, K)
    got = dyn.linearise_many(Q, V, A, robot.tcp_frame_id)
    idx_v = {n: dyn.model.joints[dyn.model.getJointId(n)].idx_v for n in ("a1", "a2", "b1", "b2")}
    assert np.all(got[5][:, :, [idx_v["b1"], idx_v["b2"]]] == 0.0)
    assert np.all(np.abs(got[5][:, :, [idx_v["a1"], idx_v["a2"]]]).max(axis=(0, 1)) > 0.05)
    for k in range(K):
        expected = one_point(dyn, Q[k], V[k], A[k], robot.tcp_frame_id)
        for name, x, y in zip(("d_dq", "d_dv", "M", "ID", "r", "J"), got, expected):
            assert_close(x[k], y, STACKED_ATOL, f"{name} of point {k}")


def test_stacked_pass_keeps_the_armature():
    """Rotor inertia (model.armature) enters M and ID of every copy, as in the robot."""
    robot = load_robot("planar_3dof", load_visuals=False)
    robot.model.armature = np.array([0.3, 0.0, 0.7])
    dyn = PartitionedDynamics(robot)
    Q, V, A = points_of(dyn, 3)
    got = dyn.linearise_many(Q, V, A, robot.tcp_frame_id)
    for k in range(3):
        expected = one_point(dyn, Q[k], V[k], A[k], robot.tcp_frame_id)
        assert_close(got[2][k], expected[2], STACKED_ATOL, "M with armature")
        assert_close(got[3][k], expected[3], STACKED_ATOL, "ID with armature")
        without = dynamics_of("planar_3dof").mass_matrix(Q[k])
        assert_close(np.diag(got[2][k] - without), robot.model.armature, STACKED_ATOL, "M_jj")


def test_many_points_go_in_chunks():
    """More points than one stacked model holds: full chunks and a remainder, same numbers
    as one pass per point (UR5: 8 copies of 6 DoF per chunk, 19 points = 8 + 8 + 3)."""
    dyn = PartitionedDynamics(load_robot("ur5", load_visuals=False, passive=UR5_PASSIVE))
    K = 19
    Q, V, A = points_of(dyn, K)
    got = dyn.linearise_many(Q, V, A, dyn.robot.tcp_frame_id)
    passes = dyn._passes[dyn.robot.tcp_frame_id]
    assert passes.chunk == 8 and sorted(passes._stacks) == [3, 8]
    for k in range(K):
        expected = one_point(dyn, Q[k], V[k], A[k], dyn.robot.tcp_frame_id)
        for x, y in zip(got, expected):
            assert_close(x[k], y, STACKED_ATOL, f"point {k}")


# -- d. Eq. (5) round trip ---------------------------------------------------------------------
def random_torques(dyn: PartitionedDynamics):
    """Seeded random torques [N m] (|tau_j| <= 50) paired with the random states."""
    rng = np.random.default_rng(SEED + 1)
    for q, v, _ in random_states(dyn):
        yield q, v, rng.uniform(-50.0, 50.0, dyn.n_inputs)


@pytest.mark.parametrize("key", SELECTION + GENERAL)
def test_torque_round_trip_recovers_the_input(key):
    """torque(q, q', forward_dynamics(q, q', tau)) == tau for full-column-rank H (Eq. (5))."""
    dyn = dynamics_of(key)
    for q, v, tau in random_torques(dyn):
        a = dyn.forward_dynamics(q, v, tau)
        assert_close(dyn.torque(q, v, a), tau, ROUND_TRIP_RTOL, f"tau at q={q}")


@pytest.mark.parametrize("key", SELECTION + GENERAL + REDUNDANT)
def test_constraint_vanishes_on_realisable_motion(key):
    """g = M_u q'' + h_u of Eq. (3) is zero at the accelerations the plant produces."""
    dyn = dynamics_of(key)
    for q, v, tau in random_torques(dyn):
        a = dyn.forward_dynamics(q, v, tau)
        g = dyn.constraint(q, v, a)
        assert g.shape == (dyn.nv - np.linalg.matrix_rank(dyn.robot.H),)
        scale = np.abs(dyn.inverse_dynamics(q, v, a)).max()
        assert_close(g / max(1.0, scale), np.zeros_like(g), ROUND_TRIP_RTOL, f"g at q={q}")


@pytest.mark.parametrize("key", SELECTION + GENERAL + REDUNDANT)
def test_actuated_rows_of_eq2_hold(key):
    """f = M_a q'' + h_a - H_a tau of Eq. (2), from blocks(), is zero on the plant's motion."""
    dyn = dynamics_of(key)
    for q, v, tau in random_torques(dyn):
        a = dyn.forward_dynamics(q, v, tau)
        b = dyn.blocks(q, v)
        f = b["M_a"] @ a + b["h_a"] - b["H_a"] @ tau
        assert_close(f, np.zeros_like(f), ROUND_TRIP_RTOL * max(1.0, np.abs(tau).max()), "f")
        g = b["M_u"] @ a + b["h_u"]
        assert_close(g, dyn.constraint(q, v, a), ORTHO_TOL * 1e3, "g from blocks")


@pytest.mark.parametrize("key", REDUNDANT)
def test_redundant_actuation_returns_least_norm_torque(key):
    """With more motors than rank(H), torque() is pinv(H) H tau: same H tau, least norm."""
    dyn = dynamics_of(key)
    H = dyn.robot.H
    assert H.shape[1] > np.linalg.matrix_rank(H)
    null = np.linalg.svd(H)[2][np.linalg.matrix_rank(H) :]
    for q, v, tau in random_torques(dyn):
        a = dyn.forward_dynamics(q, v, tau)
        tau_hat = dyn.torque(q, v, a)
        assert_close(H @ tau_hat, H @ tau, ROUND_TRIP_RTOL, "H tau reproduced")
        assert_close(null @ tau_hat, np.zeros(len(null)), ROUND_TRIP_RTOL, "no null-space part")
        assert_close(tau_hat, np.linalg.pinv(H) @ H @ tau, ROUND_TRIP_RTOL, "least norm")
        assert np.linalg.norm(tau_hat) < np.linalg.norm(tau)


# -- e. the transformation T of Eq. (4) ------------------------------------------------------
@pytest.mark.parametrize("key", SELECTION)
def test_selection_T_is_a_permutation_with_identity_H_a(key):
    """One motor per actuated joint: T is a permutation, T H = [I; 0], actuated rows first."""
    dyn = dynamics_of(key)
    robot, T = dyn.robot, dyn.T
    m = len(robot.actuated_v)
    assert set(np.unique(T)) <= {0.0, 1.0}
    assert_close(T @ T.T, np.eye(dyn.nv), 0.0, "T T^T")
    assert_close(T @ robot.H, np.vstack([np.eye(m), np.zeros((dyn.nv - m, m))]), 0.0, "T H")
    assert_close(dyn.H_a, np.eye(m), 0.0, "H_a")
    assert list(np.argmax(dyn.T_u, axis=1)) == list(robot.passive_v)
    assert dyn.n_constraints == len(robot.passive_v)


@pytest.mark.parametrize("key", GENERAL + REDUNDANT)
def test_general_T_gives_block_form_with_full_row_rank_H_a(key):
    """General H: T is orthogonal, T H = [H_a; 0], H_a has rank(H) rows and full row rank."""
    dyn = dynamics_of(key)
    H, T = dyn.robot.H, dyn.T
    rank = np.linalg.matrix_rank(H)
    assert dyn.n_actuated_rows == rank and dyn.n_constraints == dyn.nv - rank
    assert_close(T @ T.T, np.eye(dyn.nv), ORTHO_TOL, "T T^T")
    TH = T @ H
    assert_close(TH[:rank], dyn.H_a, ORTHO_TOL, "top block of T H")
    assert_close(TH[rank:], np.zeros((dyn.nv - rank, H.shape[1])), ORTHO_TOL, "T_u H")
    singular = np.linalg.svd(dyn.H_a, compute_uv=False)
    assert singular.size == rank and singular[-1] > 1e-3 * singular[0], "H_a rank deficient"
    if H.shape[1] == rank:
        assert_close(np.linalg.inv(dyn.H_a) @ dyn.H_a, np.eye(rank), ROUND_TRIP_RTOL, "inv")


@pytest.mark.parametrize("key", SELECTION + GENERAL)
def test_blocks_are_rows_of_T_times_eq1(key):
    """[M_a; M_u] = T M and [h_a; h_u] = T h (the partition of Eq. (1) by Eq. (4))."""
    dyn = dynamics_of(key)
    for q, v, _ in random_states(dyn, n=3):
        b = dyn.blocks(q, v)
        M, h = dyn.mass_matrix(q), dyn.nonlinear_terms(q, v)
        assert_close(np.vstack([b["M_a"], b["M_u"]]), dyn.T @ M, ORTHO_TOL * 1e2, "M blocks")
        assert_close(np.concatenate([b["h_a"], b["h_u"]]), dyn.T @ h, ORTHO_TOL * 1e2, "h")
