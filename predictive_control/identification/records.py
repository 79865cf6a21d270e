"""Motion records: what a robot's log holds, checked before anything is fitted to it.

A :class:`MotionRecord` is the measured motion of one run with time on axis 0: the joint
positions q and velocities q' as the sensors read them, the accelerations q'' where they
were measured (a simulation's exact ones), and the motor torques applied. It comes from a
``track`` result (:func:`record_from_result`) or a CSV log
(:mod:`~predictive_control.identification.record_csv`), and it refuses, with one line
naming the column or row, what the identification cannot use: a missing or misshapen
series, a value that is not finite, a time that does not increase or whose step is not
uniform (the differentiator assumes one sampling rate), a record too short.

From a ``track`` result with a noisy sensor the record holds what the controller measured
(``q_measured``, ``v_measured``), not the plant's true state, and no q'': the plant's
acceleration is not something a sensor gives, so it is differentiated from the readings as
it would be on a robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import RecordError
from ..model.robot import Robot
from ..sim.result import SimulationResult

UNIFORM_STEP_TOL = 1e-3
"""Largest relative deviation of a time step from the median step: a log's timestamps
may be rounded (1 us on a 1 kHz log is 1e-3), a dropped or doubled sample is not."""
MIN_SAMPLES = 20
"""Fewest samples of any record (the differentiator's kernel asks for more, see
:func:`~predictive_control.identification.differentiation.SmoothingDifferentiator`)."""


@dataclass(frozen=True, eq=False)
class MotionRecord:
    """Measured motion of one run (time on axis 0).

    Attributes:
        t: Sample times [s], shape (N,), increasing with a uniform step.
        q: Measured configurations, shape (N, nq) (Pinocchio's convention: a continuous
            joint as (cos, sin)) [rad or m].
        v: Measured velocities, shape (N, f) [rad/s or m/s].
        a: Measured accelerations, shape (N, f) [rad/s^2], or None (then differentiated).
        tau: Applied motor inputs, shape (N, m) (one per column of the robot's H) [N m].
        source: Where the record comes from (file or directory).
        names: Column names for messages: (q names (nq), v names (f), tau names (m)).
        noise: The sensor noise the record states (a simulation's), or an empty dict.
        notes: What the reader left out and why (one line each).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray | None
    tau: np.ndarray
    source: str = ""
    names: tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]] = ((), (), ())
    noise: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_record(self)
        for array in (self.t, self.q, self.v, self.tau, self.a):
            if array is not None:
                array.setflags(write=False)

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t.size)

    @property
    def dt_s(self) -> float:
        """The sampling step [s] (the median step)."""
        return float(np.median(np.diff(self.t)))

    @property
    def duration_s(self) -> float:
        """t[-1] - t[0] [s]."""
        return float(self.t[-1] - self.t[0])

    def check_robot(self, robot: Robot) -> None:
        """Refuse a robot whose sizes are not the record's.

        Raises:
            RecordError: nq, f or m differ (both named, with the robot's joints).
        """
        sizes = (robot.nq, robot.nv, robot.n_actuators)
        mine = (self.q.shape[1], self.v.shape[1], self.tau.shape[1])
        if sizes != mine:
            raise RecordError(
                f"the record has {mine[0]} positions, {mine[1]} velocities and {mine[2]} "
                f"torques; robot {robot.name} has {sizes[0]}, {sizes[1]} and {sizes[2]}",
                file=self.source,
                hint=f"identify with the robot the record was made with (joints: "
                f"{', '.join(robot.joint_names)}; --passive and --lock as in the run)",
            )


def check_record(record: MotionRecord) -> None:
    """Every check of :class:`MotionRecord` (shapes, finite values, time).

    Raises:
        RecordError: Naming the series (column) and the first bad sample (row, 1-based).
    """
    file = record.source or None
    t = np.asarray(record.t)
    if t.ndim != 1:
        raise RecordError(f"time must be one series, got shape {t.shape}", file=file)
    n = t.size
    q_names, v_names, tau_names = record.names
    series = [("t", t[:, None], ("t",)), ("q", record.q, q_names), ("v", record.v, v_names)]
    if record.a is not None:
        series.append(("a", record.a, tuple("a" + name[1:] for name in v_names)))
    series.append(("tau", record.tau, tau_names))
    for label, array, names in series:
        if array.ndim != 2 or array.shape[0] != n:
            raise RecordError(
                f"{label} has shape {array.shape}, expected ({n}, ...): one row per sample",
                file=file,
            )
        bad = ~np.isfinite(array)
        if bad.any():
            row, col = (int(i) for i in np.argwhere(bad)[0])
            name = names[col] if col < len(names) else f"{label}[{col}]"
            raise RecordError(
                f"{array[row, col]} is not a finite number",
                file=file,
                row=row + 1,
                column=name,
                hint="drop the samples where a sensor failed, or fill them before identifying",
            )
    if n < MIN_SAMPLES:
        raise RecordError(
            f"{n} samples are too few to identify from (at least {MIN_SAMPLES}, and more "
            "than the differentiator's kernel)",
            file=file,
            hint="record a longer motion",
        )
    step = np.diff(t)
    if np.any(step <= 0):
        row = int(np.argmax(step <= 0)) + 1
        raise RecordError(
            f"time {t[row]:.9g} s does not increase (previous sample {t[row - 1]:.9g} s)",
            file=file,
            row=row + 1,
            column="t",
            hint="sort the log by time and drop repeated samples",
        )
    median = float(np.median(step))
    deviation = np.abs(step - median) / median
    if np.any(deviation > UNIFORM_STEP_TOL):
        row = int(np.argmax(deviation > UNIFORM_STEP_TOL)) + 1
        raise RecordError(
            f"the time step {step[row - 1]:.6g} s to this sample differs from the median "
            f"step {median:.6g} s by more than {100 * UNIFORM_STEP_TOL:g} %: the sampling is "
            "not uniform",
            file=file,
            row=row + 1,
            column="t",
            hint="resample the log to a uniform rate (the differentiator needs one)",
        )


def record_from_result(
    result: SimulationResult, robot: Robot, source: str = "", *, use_acceleration: bool = True
) -> MotionRecord:
    """The measured motion of a closed-loop result.

    Without measurement noise the sensor read the plant's state: q, v and the plant's q''
    are the record (``use_acceleration=False`` drops q'' so that it is differentiated).
    With noise the controller's readings ``q_measured``, ``v_measured`` are, and q'' is
    not (a sensor does not give it; it is differentiated from the readings).

    Raises:
        RecordError: A noisy run saved without its readings (an older result file), or
            sizes that are not the robot's.
    """
    noise = dict(result.meta.get("noise") or {})
    noisy = bool(noise) and (noise.get("q_std_rad", 0) > 0 or noise.get("v_std_rad_s", 0) > 0)
    notes: list[str] = []
    if noisy:
        if result.q_measured is None or result.v_measured is None:
            raise RecordError(
                "the run had a noisy sensor but the result holds no readings "
                "(q_measured, v_measured); only the plant's true state is saved",
                file=source or None,
                hint="rerun 'track' with this version to save the readings",
            )
        q, v, a = result.q_measured, result.v_measured, None
        notes.append(
            "q, q' are the noisy sensor's readings; the plant's q'' is not used (a sensor "
            "does not give it)"
        )
    else:
        q, v = result.q, result.v
        a = result.a if use_acceleration else None
    names = column_names(robot)
    record = MotionRecord(
        t=np.array(result.t, dtype=float),
        q=np.array(q, dtype=float),
        v=np.array(v, dtype=float),
        a=None if a is None else np.array(a, dtype=float),
        tau=np.array(result.tau, dtype=float),
        source=source,
        names=names,
        noise=noise if noisy else {},
        notes=tuple(notes),
    )
    record.check_robot(robot)
    return record


def column_names(robot: Robot) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """Column names (q per coordinate, v per DoF, tau per motor) for messages."""
    model = robot.model
    q_names: list[str] = []
    for j in range(1, model.njoints):
        name = model.names[j]
        nq = model.joints[j].nq
        q_names += [f"q_{name}"] if nq == 1 else [f"q_{name}[{i}]" for i in range(nq)]
    v_names = tuple(f"v_{n}" for n in robot.joint_names_by_velocity)
    return tuple(q_names), v_names, tuple(f"tau_{n}" for n in actuator_names(robot))


def actuator_names(robot: Robot) -> list[str]:
    """One name per motor input (column of H): the joint it drives (the largest entry of
    its column)."""
    by_v = robot.joint_names_by_velocity
    return [by_v[int(np.argmax(np.abs(robot.H[:, j])))] for j in range(robot.n_actuators)]


def configurations(robot: Robot, positions: np.ndarray) -> np.ndarray:
    """Joint positions (one per DoF) -> Pinocchio configurations (a continuous joint as
    cos, sin), shape (N, nq)."""
    model = robot.model
    positions = np.asarray(positions, dtype=float)
    if model.nq == model.nv:
        return np.ascontiguousarray(positions)
    q = np.empty((positions.shape[0], model.nq))
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq == 1:
            q[:, joint.idx_q] = positions[:, joint.idx_v]
        else:
            q[:, joint.idx_q] = np.cos(positions[:, joint.idx_v])
            q[:, joint.idx_q + 1] = np.sin(positions[:, joint.idx_v])
    return q


def joint_positions(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Pinocchio configurations -> one position per DoF (the angle of a continuous joint,
    unwrapped over time; the inverse of :func:`configurations`), shape (N, f)."""
    model = robot.model
    q = np.asarray(q, dtype=float)
    if model.nq == model.nv:
        return q
    out = np.empty((q.shape[0], model.nv))
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq == 1:
            out[:, joint.idx_v] = q[:, joint.idx_q]
        else:
            angle = np.arctan2(q[:, joint.idx_q + 1], q[:, joint.idx_q])
            out[:, joint.idx_v] = np.unwrap(angle)  # continuous in time, for the filter
    return out
