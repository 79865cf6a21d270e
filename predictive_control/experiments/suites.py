"""Benchmark suites beyond the paper's arms: real arms under gravity, torque limits.

``benchmark --suite arms`` runs three arms of ``example-robot-data`` with gravity, each
as a user would set it up (:func:`arm_suite`):

* ``ur5``: two passive wrist springs (wrist_1 20 N m/rad, wrist_2 10 N m/rad), the
  README's 3D half circle of 15 cm in the xz plane, 3 s + 1 s hold;
* ``ur10``: fully actuated (6 motors, 3 outputs: redundant), an 8 cm half circle in xz
  from the TCP in 2 s + 0.5 s hold;
* ``panda``: fingers locked, panda_joint5 and panda_joint7 passive (20 and 10 N m/rad)
  with rest positions that balance gravity at the start, a 5 cm half circle in xz in
  2 s + 0.5 s hold.

``benchmark --suite limited`` runs the 3DoF benchmark with the motors limited to
|tau_1| <= 33 N m and |tau_2| <= 26 N m (unlimited peaks 36.4 / 28.4 N m), over horizons
of 0.4, 0.8 and 1.2 s (:func:`limited_suite`).

``benchmark --suite flexible`` runs the bundled flexible-link arm (``robots/flexible_arm.md``:
two motors, six stiff, damped springs) on a 10 cm half circle in 2 s + 0.5 s hold, with the
file's damping (c = 0.5 N m s/rad) and with light damping (c = 0.02), the multi-segment
controller through the same fast-mode check as ``track`` (more segments, or the dichotomy
section solver beyond them, with a note), the paper's method beside it, and the
multi-segment controller at real-time settings (:data:`FLEXIBLE_REAL_TIME_SETTINGS`)
(:func:`flexible_cases`). Its floors (:data:`FLEXIBLE_RMS_FLOOR_M`, ...) are issue 22's.

Every row carries the suite's checks (:func:`suite_checks`): status, RMS and max error,
the fastest joint, the torques against the limits.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

from ..control.multisegment import MultiSegmentController, MultiSegmentSettings
from ..control.paper import PredictiveSettings
from ..model.flexible_link import FLEXIBLE_ARM
from ..model.passive_joints import PassiveJoint
from ..model.robot import load_robot
from ..sim.result import SimulationResult
from ..sim.simulator import SimulationSettings
from ..task.trajectory import HalfCircle
from . import registry
from .benchmark_arms import load_benchmark
from .options import RobotSource, RunOptions, Start
from .scenario import Scenario, TrackingProblem
from .tracking import segments_for_fast_modes

UR_Q0 = (0.0, -1.2, 1.5, -1.8, -1.57, 0.0)
PANDA_Q0 = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
PANDA_LOCKED = (("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0))

ARM_RMS_FLOOR_M = 0.3e-3
"""Largest RMS error of a real-arm case [m] (issue floor)."""
ARM_MAX_FLOOR_M = 1e-3
"""Largest max error of a real-arm case [m]."""
ARM_SPEED_FLOOR = 10.0
"""Fastest joint of a real-arm case [rad/s]."""
LIMITS_3DOF = {"A1": 33.0, "A2": 26.0}
"""The limited 3DoF variant's motor limits [N m]."""
LIMITED_HORIZONS = ((0.4, 16), (0.8, 32), (1.2, 48))
"""(H [s], K) of the limited suite's multi-segment rows."""
ARM_REAL_TIME_SETTINGS = {
    "ur5": MultiSegmentSettings(horizon_s=0.25, segments=5),
    "ur10": MultiSegmentSettings(horizon_s=0.4, segments=8),
    "panda": MultiSegmentSettings(horizon_s=0.2, segments=4),
}
"""The multi-segment settings of the suite's spatial arms (issue 13's solve-time floors
are on the UR5 and the Panda): 50 ms segments over the shortest horizon that keeps the
case accurate. Picked by ``benchmarks/spatial_settings.py`` (``docs/spatial_settings.json``):
the fastest run of a grid over H in {0.2, 0.25, 0.3, 0.4} s (and the defaults) whose RMS
stays within the suite's floors and within 1.5x the Crocoddyl peer's. ``track`` keeps
the defaults for every arm."""

FLEXIBLE_Q0 = (-math.pi / 6, 0.0, 0.0, 0.0, math.pi / 3, 0.0, 0.0, 0.0)
"""The flexible arm's start: motors at -30 and +60 deg, springs relaxed (TCP at
(0.5196, 0) m)."""
FLEXIBLE_RADIUS_M = 0.1
"""The flexible arm's half circle: radius 10 cm, from the TCP, counter-clockwise."""
FLEXIBLE_LIGHT_DAMPING = 0.02
"""The light-damping variant's c on every spring [N m s/rad] (the file's: 0.5)."""
FLEXIBLE_RMS_FLOOR_M = 0.5e-3
"""Issue 22's floors for the flexible arm: RMS error [m], ..."""
FLEXIBLE_T_OPT_MEAN_FLOOR_S = 5e-3
"""... mean solve time [s] ..."""
FLEXIBLE_T_OPT_MAX_FLOOR_S = 10e-3
"""... and longest solve time [s] (and status ok)."""
FLEXIBLE_REAL_TIME_SETTINGS = MultiSegmentSettings(
    horizon_s=0.05, segments=1, segment_solver="dichotomy"
)
"""The multi-segment settings of the flexible suite's real-time rows (beside the rows at
``track``'s defaults, H 0.4 s / K 16): the dichotomy section solver over the horizon and
segments picked by ``benchmarks/flexible_settings.py`` (``docs/flexible_settings.json``):
of a grid of 50 ms segments over H in {0.05, 0.1, 0.2} s and 25 ms segments over 0.1 s,
the point within the RMS and max-time floors on both cases whose slower case has the
smallest mean t_opt."""


@lru_cache(maxsize=8)
def _tcp_at(robot: str, q0: tuple[float, ...], locked: tuple = ()) -> np.ndarray:
    from ..model.dynamics import PartitionedDynamics

    loaded = load_robot(robot, locked_joints=dict(locked) or None, load_visuals=False)
    return PartitionedDynamics(loaded).tcp_position(np.array(q0))


def arm_suite() -> dict[str, Scenario]:
    """The real-arm cases (module docstring)."""
    ur10_tcp = _tcp_at("ur10", UR_Q0)
    panda_tcp = _tcp_at("panda", PANDA_Q0, PANDA_LOCKED)
    return {
        "ur5": Scenario(
            RobotSource(
                "ur5",
                passive=(
                    PassiveJoint("wrist_1_joint", 20.0, 1.0, -1.8),
                    PassiveJoint("wrist_2_joint", 10.0, 0.5, -1.57),
                ),
            ),
            HalfCircle(center=(0.467, 0.109, 0.281), radius=0.15, plane="xz", duration_s=3.0),
            start=Start(q0=UR_Q0),
            run=RunOptions(duration_s=4.0),
            name="ur5",
        ),
        "ur10": Scenario(
            "ur10",
            HalfCircle(
                center=tuple(ur10_tcp - [0.08, 0.0, 0.0]), radius=0.08, plane="xz", duration_s=2.0
            ),
            start=Start(q0=UR_Q0),
            run=RunOptions(duration_s=2.5),
            name="ur10",
        ),
        "panda": Scenario(
            RobotSource(
                "panda",
                passive=(
                    PassiveJoint("panda_joint5", 20.0, 1.0, 0.0),
                    PassiveJoint("panda_joint7", 10.0, 0.5, 0.0),
                ),
                locked_joints=PANDA_LOCKED,
            ),
            HalfCircle(
                center=tuple(panda_tcp - [0.05, 0.0, 0.0]), radius=0.05, plane="xz", duration_s=2.0
            ),
            start=Start(q0=PANDA_Q0, balance_springs=True),
            run=RunOptions(duration_s=2.5),
            name="panda",
        ),
    }


def flexible_suite() -> dict[str, Scenario]:
    """The flexible-arm cases: the file's damping and the light one (module docstring)."""
    tcp = _tcp_at("flexible_arm", FLEXIBLE_Q0)
    path = HalfCircle(
        center=(tcp[0] - FLEXIBLE_RADIUS_M, tcp[1]), radius=FLEXIBLE_RADIUS_M, duration_s=2.0
    )
    light = tuple(
        PassiveJoint(f"A{i + 1}", k, FLEXIBLE_LIGHT_DAMPING) for i, (k, _) in
        sorted(FLEXIBLE_ARM.passive.items())
    )  # fmt: skip
    start, run = Start(q0=FLEXIBLE_Q0), RunOptions(duration_s=2.5)
    light_name = f"flexible c={FLEXIBLE_LIGHT_DAMPING:g}"
    return {
        "flexible c=0.5": Scenario("flexible_arm", path, start, run, name="flexible c=0.5"),
        light_name: Scenario(
            RobotSource("flexible_arm", passive=light), path, start, run, name=light_name
        ),
    }


@dataclass(frozen=True)
class SuiteCase:
    """One row to run: a problem, a method and its settings.

    Attributes:
        case: The case's name (e.g. ``ur5``, ``3dof H=0.8``).
        problem: Builds the tracking problem.
        method: A registered method, or ``crocoddyl-fddp`` (the peer).
        settings: The method's settings.
        duration_s: The run's simulated time [s] (for progress bars).
        fast_mode_check: Run ``track``'s fast-mode check on the multi-segment controller
            before the run (more segments, or the dichotomy solver, with a SettingsNote).
    """

    case: str
    problem: Callable[[], TrackingProblem]
    method: str
    settings: Any = None
    duration_s: float = 10.0
    fast_mode_check: bool = False


def arm_cases(methods: tuple[str, ...] = ("vpc-multisegment",)) -> list[SuiteCase]:
    """Every arm with every method: the multi-segment controller with
    :data:`ARM_REAL_TIME_SETTINGS` where given, else default settings (the cost terms
    resolve per arm)."""
    return [
        SuiteCase(name, scenario.build, m, arm_settings(name, m), duration_s=scenario.duration_s)
        for name, scenario in arm_suite().items()
        for m in methods
    ]


def arm_settings(case: str, method: str = "vpc-multisegment") -> Any:
    """The settings a real-arm case runs with (None: the method's defaults)."""
    return ARM_REAL_TIME_SETTINGS.get(case) if method == "vpc-multisegment" else None


def limited_cases() -> list[SuiteCase]:
    """The 3DoF benchmark at 33 / 26 N m: ours over the horizons, the paper's method
    (clipped) and the unlimited multi-segment reference."""

    def bench() -> TrackingProblem:
        return load_benchmark("3dof")

    cases = [SuiteCase("3dof unlimited", bench, "vpc-multisegment", MultiSegmentSettings())]
    for H, K in LIMITED_HORIZONS:
        st = MultiSegmentSettings(horizon_s=H, segments=K, torque_limits=LIMITS_3DOF)
        cases.append(SuiteCase(f"3dof 33/26 H={H:g}", bench, "vpc-multisegment", st))
    clip = replace(MultiSegmentSettings(torque_limits=LIMITS_3DOF), max_limit_iterations=0)
    cases.append(SuiteCase("3dof 33/26 clip only", bench, "vpc-multisegment", clip))
    cases.append(SuiteCase("3dof 33/26 H=0.4", bench, "vpc-paper",
                           PredictiveSettings(torque_limits=LIMITS_3DOF)))  # fmt: skip
    return cases


def flexible_cases(
    methods: tuple[str, ...] = ("vpc-multisegment", "vpc-paper"),
) -> list[SuiteCase]:
    """The flexible arm with both dampings, each method at its defaults (the multi-segment
    controller through ``track``'s fast-mode check), and the multi-segment controller at
    :data:`FLEXIBLE_REAL_TIME_SETTINGS`."""
    cases = []
    st = FLEXIBLE_REAL_TIME_SETTINGS
    for name, s in flexible_suite().items():
        cases += [SuiteCase(name, s.build, m, None, s.duration_s, fast_mode_check=True)
                  for m in methods]  # fmt: skip
        if "vpc-multisegment" in methods:
            real_time = f"{name} H={st.horizon_s:g} K={st.segments}"
            cases.append(SuiteCase(real_time, s.build, "vpc-multisegment", st, s.duration_s))
    return cases


def run_suite_case(case: SuiteCase, progress=None) -> tuple[SimulationResult, np.ndarray]:
    """Simulate one case (our controllers; the peer's rows come from the peer module).

    Returns:
        (result, the motors' torque limits [N m]).
    """
    problem = case.problem()
    controller = registry.make_controller(case.method, problem, case.settings)
    if case.fast_mode_check and isinstance(controller, MultiSegmentController):
        dt_s = SimulationSettings().dt_s  # (the plant step problem.simulate takes)
        controller = segments_for_fast_modes(controller, problem, case.method, dt_s, True)
    result = problem.simulate(controller, progress=progress, meta={"case": case.case})
    return result, controller.limits.upper


def flexible_floors_ok(row: dict[str, Any]) -> bool:
    """Whether a flexible-arm row meets issue 22's floors (status ok, RMS, mean and max
    solve time)."""
    mean, worst = row.get("t_opt_mean_s"), row.get("t_opt_max_s")
    return (
        row.get("status") == "ok"
        and (row.get("rms_error_m") or math.inf) <= FLEXIBLE_RMS_FLOOR_M
        and mean is not None and mean < FLEXIBLE_T_OPT_MEAN_FLOOR_S
        and worst is not None and worst < FLEXIBLE_T_OPT_MAX_FLOOR_S
    )  # fmt: skip


def suite_checks(result: SimulationResult, limits: np.ndarray | None) -> dict[str, Any]:
    """The figures the suite's floors are about."""
    speed = float(np.max(np.abs(result.v))) if result.v.size else None  # (None: no step)
    out = {
        "max_joint_speed": speed,
        "speed_ok": speed is not None and bool(speed <= ARM_SPEED_FLOOR),
    }
    if limits is not None and np.any(np.isfinite(limits)):
        peak = np.max(np.abs(result.tau), axis=0)
        finite = np.isfinite(limits)
        out["torque_over_limit"] = [float(x) for x in np.where(finite, peak / limits, 0.0)]
        out["limits_ok"] = bool(np.all(peak[finite] <= limits[finite] * (1 + 1e-12)))
    return out
