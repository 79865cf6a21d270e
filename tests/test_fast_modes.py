"""Arms with fast optimal modes: the segment length the multi-segment solve can resolve.

A light link under a cheap torque gives the Euler-Lagrange system (Eq. (36)) fast modes;
over a segment of length h the fastest grows by e^(h rho), and beyond
:data:`~predictive_control.control.multisegment_settings.MAX_SEGMENT_GROWTH` the junction system
cannot resolve it beside the decaying modes. On the fully actuated xArm7 of
example-robot-data (0.17 kg last link) a velocity weight of 0.3 s/rad on every joint
gives rho ~ w_v / (w_tau H_77) ~ 2100 1/s at rest: with 16 segments over 0.4 s its first
plan saturates every motor and the run diverges within milliseconds. The default
velocity weight is capped on light joints (``MAX_VELOCITY_MODE_RATE``), so the default
settings run at 16 segments; with the uniform weight given explicitly, ``track`` raises
the number of segments before the run (with a note), or refuses an explicit
``--segments`` that is too few, naming the number needed.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest

from predictive_control import HalfCircle, MultiSegmentSettings
from predictive_control.cli import main
from predictive_control.control.multisegment_settings import MAX_SEGMENT_GROWTH
from predictive_control.control.section_cost import MAX_VELOCITY_MODE_RATE
from predictive_control.errors import FastModeError, ModelWarning, SettingsError, SettingsNote
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.options import RobotSource, RunOptions, Start
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.experiments.tracking import MAX_ADAPTED_SEGMENTS, prepare_track
from predictive_control.model.passive_modes import fastest_passive_mode
from predictive_control.model.planar_chain import PlanarChainSpec, planar_chain_urdf
from predictive_control.model.robot import load_robot
from predictive_control.sim.simulator import SimulationSettings
from predictive_control.solvers.compiled import SegmentData, plan_section

RHO_REL_TOL = 1e-9
"""fastest_mode (numpy Euler-Lagrange system) against the compiled kernels' matrices: two
implementations of Eq. (36), which agree to round-off."""
UNIFORM = MultiSegmentSettings(w_velocity=0.3)
"""The default velocity weight on every joint, given explicitly (so not capped)."""
MODE_REL_TOL = 0.05
"""The xArm7's fastest mode against the single-joint estimate w_v / (w_tau H_77): the
joint's coupling to the others moves it (measured 2.3 %)."""
XARM_PATH = HalfCircle(center=(0.156, 0.0, 0.1205), radius=0.05, plane="xz", duration_s=2.0)
"""A 5 cm half circle in xz that starts at the xArm7's TCP at q = 0 (0.206, 0, 0.1205)."""


def xarm_problem() -> TrackingProblem:
    problem = TrackingProblem.from_source("xarm7")
    return problem.with_trajectory(XARM_PATH, q0=np.zeros(problem.robot.nv))


@pytest.fixture(scope="module")
def quiet_xarm():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its friction and transmission notes
        return xarm_problem()


def compiled_rho(controller, q, v) -> float:
    """rho of the compiled kernels' segment matrices for the section at rest at (q, v)."""
    solver = controller.solver
    K = controller.settings.segments
    points = tuple(np.repeat(x[None, :], K, axis=0) for x in (q, v, np.zeros_like(v)))
    arrays, lin = solver.linearisation.arrays(0.0, q, points, **controller.section_terms(q))
    D, h, phi0, phih = solver._segment
    seg = SegmentData(D, h, phi0, phih, v, solver._thetas, lin.Y, solver._independent)
    out = plan_section(arrays, seg)
    nz = out.aug.shape[1] - D.shape[0]
    return max(float(np.max(np.abs(np.linalg.eigvals(A[:nz, :nz])))) for A in out.aug)


@pytest.mark.parametrize("arm", ["3dof", "4dof"])
def test_fastest_mode_matches_the_compiled_matrices(arm):
    bench = load_benchmark(arm)
    controller = registry.make_controller("vpc-multisegment", bench, MultiSegmentSettings())
    q, v = bench.q0, np.full(bench.robot.nv, 0.1)
    rho = controller.fastest_mode(q, v)
    assert rho == pytest.approx(compiled_rho(controller, q, v), rel=RHO_REL_TOL)
    # The benchmark arms are far from the bound: their segments stay as set.
    assert rho * controller.settings.segment_s < MAX_SEGMENT_GROWTH / 10
    assert controller.segments_needed(q, v)[0] == controller.settings.segments


def test_the_xarm_needs_more_segments_with_a_uniform_velocity_weight(quiet_xarm):
    controller = registry.make_controller("vpc-multisegment", quiet_xarm, UNIFORM)
    rho = controller.fastest_mode(quiet_xarm.q0, quiet_xarm.v0)
    assert rho == pytest.approx(compiled_rho(controller, quiet_xarm.q0, quiet_xarm.v0),
                                rel=RHO_REL_TOL)  # fmt: skip
    H77 = quiet_xarm.dynamics.mass_matrix(quiet_xarm.q0)[6, 6]
    assert rho == pytest.approx(0.3 / (1.0 * H77), rel=MODE_REL_TOL)
    needed, _ = controller.segments_needed(quiet_xarm.q0, quiet_xarm.v0)
    assert needed == math.ceil(0.4 * rho / MAX_SEGMENT_GROWTH)
    assert needed > 16 and 0.4 / needed * rho <= MAX_SEGMENT_GROWTH


def test_the_default_velocity_weight_keeps_the_xarm_at_16_segments(quiet_xarm):
    """The capped default: the velocity mode's rate is at most MAX_VELOCITY_MODE_RATE on
    every joint, the fastest mode stays near it, and 0.3 s of the path track."""
    controller = registry.make_controller("vpc-multisegment", quiet_xarm, MultiSegmentSettings())
    weights = controller.cost.velocity_weights
    inertia = np.diag(quiet_xarm.dynamics.mass_matrix(quiet_xarm.robot.neutral()))
    assert np.all(weights / (1.0 * inertia) <= MAX_VELOCITY_MODE_RATE * (1 + 1e-12))
    assert weights[0] == 0.3  # the heavy joints keep the default
    rho = controller.fastest_mode(quiet_xarm.q0, quiet_xarm.v0)
    assert rho < 1.2 * MAX_VELOCITY_MODE_RATE  # measured 183 1/s (2191 uncapped)
    assert controller.segments_needed(quiet_xarm.q0, quiet_xarm.v0)[0] == 16
    result = quiet_xarm.simulate(controller, SimulationSettings(duration_s=0.3))
    assert result.status == "ok" and result.rms_error() < 0.02e-3  # measured 0.006 mm


def test_track_raises_the_segments_and_the_run_tracks(quiet_xarm):
    """Uniform velocity weight: at 16 segments the first plans saturate and the run
    diverges; the prepared run (more segments, a note) tracks. 0.3 s of the path."""
    sim = SimulationSettings(duration_s=0.3)
    plain = registry.make_controller("vpc-multisegment", quiet_xarm, UNIFORM)
    assert quiet_xarm.simulate(plain, sim).status == "diverged"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        prepared = prepare_track(
            "xarm7", XARM_PATH, start=Start(q0=np.zeros(7)), run=RunOptions(duration_s=0.3),
            settings=UNIFORM,
        )  # fmt: skip
    notes = [str(w.message) for w in caught if issubclass(w.category, SettingsNote)]
    K = prepared.controller.settings.segments
    assert len(notes) == 1 and f"running with {K} segments instead of 16" in notes[0]
    result = prepared.run()
    assert result.status == "ok"
    assert result.rms_error() < 0.01e-3  # measured 0.001 mm over the full path
    assert np.max(np.abs(result.tau)) < 10.0  # measured 7.6 N m; the diverging plan: 50


def test_explicit_segments_that_are_too_few_are_refused(quiet_xarm):
    with warnings.catch_warnings(), pytest.raises(SettingsError, match=r"--segments \d+"):
        warnings.simplefilter("ignore", ModelWarning)
        prepare_track("xarm7", XARM_PATH, start=Start(q0=np.zeros(7)), settings=UNIFORM,
                      run=RunOptions(adapt_segments=False))  # fmt: skip


def test_command_line_refuses_too_few_segments_before_the_run(capsys, tmp_path):
    code = main(["track", "xarm7", "--segments", "16", "--velocity-weight", "0.3", "--quiet",
                 "--no-plots", "--out", str(tmp_path / "run")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == SettingsError.exit_code
    assert "segments=16" in err and "--segments 44" in err and "--velocity-weight" in err
    assert "Traceback" not in err
    assert not (tmp_path / "run").exists()


def test_command_line_prints_the_raised_segments_as_a_note(capsys, tmp_path):
    """Without --segments the run goes ahead with more segments and one note line (not a
    Python warning with a source line). The half circle in 1 s, no hold (~3 s here)."""
    # (The xArm7's wrist passes its 3.14 rad/s limit on this path: the joint limits are
    # off here, the segments' note is the subject; docs/own_loop.md has the limits' run.)
    code = main(["track", "xarm7", "--velocity-weight", "0.3", "--path-duration", "1",
                 "--hold", "0", "--quiet", "--no-plots", "--ignore-joint-limits",
                 "--out", str(tmp_path / "run")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 0
    notes = [line for line in err.splitlines() if "running with 44 segments" in line]
    assert len(notes) == 1 and notes[0].startswith("predictive-control: note: ")
    assert "SettingsNote" not in err and "warnings.warn" not in err


def test_an_arm_far_off_the_default_scale_gets_the_dichotomy_not_hundreds_of_segments():
    """The SO-101 hobby arm (links of 1e-5 kg m^2) would need ~150 segments with a uniform
    velocity weight: track() runs it with the dichotomy section solver instead, with one
    note naming the segments it would need and the alternatives (the weights)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        problem = TrackingProblem.from_source(RobotSource("so101", locked_joints={"gripper": 0.0}))
        q0 = np.zeros(problem.robot.nv)
        start = problem.tcp_position(q0)
        path = HalfCircle(center=tuple(start - [0.02, 0.0, 0.0]), radius=0.02, plane="xz")
        prepared = prepare_track(problem.robot, path, start=Start(q0=q0), settings=UNIFORM)
    notes = [str(w.message) for w in caught if issubclass(w.category, SettingsNote)]
    assert len(notes) == 1 and "dichotomy section solver" in notes[0] and "--w-tau" in notes[0]
    needed = int(re.search(r"would need (\d+) segments", notes[0]).group(1))
    assert needed > MAX_ADAPTED_SEGMENTS
    assert prepared.controller.settings.segment_solver == "dichotomy"
    assert prepared.controller.settings.segments == UNIFORM.segments


FLEXIBLE = PlanarChainSpec(
    name="flexible_chain",
    masses=[0.3, 0.3, 0.25, 0.25, 0.25, 0.2, 0.2, 0.2, 0.2],
    inertias=[2.5e-4] * 9,
    lengths=[0.1, 0.1, 0.09, 0.09, 0.09, 0.08, 0.08, 0.08, 0.08],
    tip_mass=0.05,
    passive={i: (200.0, 0.5) for i in (1, 2, 3, 5, 6, 7, 8)},
)
"""A beam lumped into nine light links: 2 motors (A1, A5), 7 stiff damped springs, the
flexible chain of the issue; its fastest mode comes from the dampers on the light links."""


def test_passive_mode_is_the_dampers_rate_on_a_single_light_link(tmp_path):
    """fastest_passive_mode on a chain with one passive joint at the tip: the overdamped
    mode's rate is the larger root of m s^2 - c s + k = 0 with m the link's inertia about
    the joint (an analytic answer)."""
    spec = PlanarChainSpec("one_spring", [1.0, 0.2], [0.01, 2e-4], [0.3, 0.1], 0.0,
                           passive={1: (50.0, 0.5)})  # fmt: skip
    path = tmp_path / "one.urdf"
    path.write_text(planar_chain_urdf(spec))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        robot = load_robot(path)
    mode = fastest_passive_mode(robot, robot.neutral())
    m = 2e-4 + 0.2 * 0.05**2  # the link's centroidal inertia + m (l/2)^2 about its joint
    c, k = 0.5, 50.0
    fast = (c + math.sqrt(c * c - 4 * m * k)) / (2 * m)
    assert mode.joint == "A2"
    assert mode.rate == pytest.approx(fast, rel=1e-12)
    assert mode.damping_rate == pytest.approx(c / m, rel=1e-12)


def test_a_stiff_damped_chain_is_told_its_mode_is_its_own(tmp_path):
    """The flexible chain's note names the passive joint and its damper's rate, says the
    cost weights do not change it, and names no --segments value the user did not give;
    with --segments given, the refusal names the count needed and the dichotomy."""
    path = tmp_path / "flexible.urdf"
    path.write_text(planar_chain_urdf(FLEXIBLE))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        problem = TrackingProblem.from_source(path)
    start = problem.tcp_position()
    circle = HalfCircle(center=(start[0] - 0.1, start[1]), radius=0.1, duration_s=2.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        prepare_track(path, circle)
    (note,) = [str(w.message) for w in caught if issubclass(w.category, SettingsNote)]
    assert "fast mode of its own: the passive joint" in note and "c / m" in note
    assert "the cost weights do not change this mode" in note
    assert "--w-tau" not in note and "segments=16" not in note
    assert re.search(r"would need \d+ segments", note)
    with pytest.raises(FastModeError, match="--segment-solver dichotomy") as info:
        prepare_track(path, circle, run=RunOptions(adapt_segments=False))
    assert f"--segments {info.value.needed}" in str(info.value)
