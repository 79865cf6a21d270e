"""``identify()``: the passive joints and a payload from a record of measured motion.

>>> from predictive_control import identify
>>> from predictive_control.identification import describe
>>> found = identify("out/run", "planar_3dof", masses=["tip"])        # doctest: +SKIP
>>> print(describe(found))                                            # doctest: +SKIP
>>> robot = found.identified_robot()   # track(robot, ...) plans with it  # doctest: +SKIP

The rows of :mod:`~predictive_control.identification.regressor` are built from the
record and solved by :mod:`~predictive_control.identification.estimation`, in two filter
stages (:mod:`~predictive_control.identification.differentiation`):

1. **Differentiation.** Where the record has no q'', q', q'' come from a light Gaussian
   L1 (sigma :data:`PRE_SIGMA_SAMPLES` samples) over central differences, and q, tau go
   through the same L1; the rows are built from these series at every sample.
2. **Averaging the equations.** The rows, linear in the parameters, are then low-passed by
   a second Gaussian L2: ``L2(A) x = L2(y)`` holds exactly wherever ``A x = y`` does, so L2
   removes noise without distorting the dynamics (a single heavy smoothing before the
   regressor does: its products do not commute with the low-pass; on the benchmark arm it
   biased a stiffness by -0.3 %). L2's sigma is chosen here from a geometric series (0 =
   none first): the shortest whose noise bias, estimated by replaying the record's own
   noise (errors in variables), is within :data:`BIAS_TARGET` on every stiffness, damping
   and mass and :data:`REST_BIAS_TARGET_RAD` on every rest position; where none up to a
   kernel of :data:`MAX_KERNEL_FRACTION` of the record is, the least biased is taken, with
   a warning.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..model.robot import Robot, load_robot
from .differentiation import (
    FilteredMotion,
    SmoothingDifferentiator,
    choose_routes,
    estimate_noise_std,
    filter_motion,
)
from .estimates import IdentificationResult, NoiseReport
from .estimation import Fit, check_excitation, noise_bias, solve
from .records import MotionRecord, configurations, joint_positions
from .regressor import Parameters, Regressor
from .sources import read_record

PRE_SIGMA_SAMPLES = 3.0
"""Sigma of the differentiation's smoother L1 [samples]: enough to difference twice, too
short to distort the dynamics (noise is removed by L2 after the regressor)."""
BIAS_TARGET = 2e-3
"""Relative noise bias of a stiffness, damping or mass at which L2 suffices."""
REST_BIAS_TARGET_RAD = 1e-4
"""Noise bias of a rest position [rad or m] at which L2 suffices."""
SMOOTHING_GROWTH = 1.4
"""Ratio of consecutive candidate sigmas of L2."""
SMALLEST_SIGMA_SAMPLES = 2.0
"""The first nonzero candidate sigma of L2 [samples]."""
SELECTION_ROWS = 4000
"""Rows (every few samples) each candidate is solved on while choosing L2."""
MAX_KERNEL_FRACTION = 1.0 / 8.0
"""Longest candidate kernel of L2 (2 edge + 1 samples) as a fraction of the record."""
LAG_SIGMAS = 8.0
"""The residuals' correlation length used for the intervals: L2's kernel width."""


@dataclass(frozen=True)
class _Candidate:
    post: SmoothingDifferentiator | None
    worst: float
    """The largest noise bias over its target (<= 1: filtered enough)."""


def identify(
    record: MotionRecord | str | os.PathLike[str],
    robot: Robot | str | os.PathLike[str],
    *,
    passive: Iterable[str] | None = None,
    masses: Iterable[str] = (),
    inertials: Iterable[str] = (),
    smoothing_s: float | None = None,
    differentiate: bool = False,
    seed: int = 0,
) -> IdentificationResult:
    """Identify passive joints and links of ``robot`` from a record of its motion.

    Args:
        record: A :class:`MotionRecord`, or a ``track`` result directory, its
            ``result.npz`` or a CSV log (:mod:`~predictive_control.identification.record_csv`).
        robot: The model (a loaded robot, or a file or name loaded as is): its passive
            joints' values and the file's inertias are the nominal ones.
        passive: Passive joints whose stiffness, damping and rest position are identified
            (default: every passive joint of the model).
        masses: Links whose mass is identified, the file's centre of mass and shape kept.
        inertials: Links whose mass, centre of mass and inertia are identified (what the
            motion does not excite is held at the file's values, with a warning).
        smoothing_s: Sigma of the equations' low-pass L2 [s] (0: none; default: chosen
            from the record).
        differentiate: Differentiate q'' even where the record holds it.
        seed: Seed of the noise replay that estimates the noise bias.

    Raises:
        RecordError: The record cannot be used (missing column, bad time, too short).
        UnexcitedParameterError: The motion does not excite a spring's parameter.
        ModelError, PassiveJointError, SettingsError: A parameter that the robot does not
            have, or a bad setting.
    """
    if not isinstance(robot, Robot):
        robot = load_robot(robot, load_visuals=False)
    if not isinstance(record, MotionRecord):
        record = read_record(record, robot, use_acceleration=not differentiate)
    record.check_robot(robot)
    chosen = [pj.name for pj in robot.passive_joints] if passive is None else list(passive)
    regressor = Regressor(robot, Parameters(tuple(chosen), tuple(masses), tuple(inertials)))
    positions = joint_positions(robot, record.q)
    accel = None if differentiate else record.a
    noise = NoiseReport(
        q=estimate_noise_std(positions),
        v=estimate_noise_std(record.v),
        a=None if accel is None else estimate_noise_std(accel),
    )
    pre = routes = None
    if accel is None:
        pre = SmoothingDifferentiator(PRE_SIGMA_SAMPLES * record.dt_s, record.dt_s)
        routes = choose_routes(pre, noise.q, noise.v)
    rng = np.random.default_rng(seed)
    motion = _motion(record.t, positions, record.v, accel, record.tau, pre, routes)
    A1, y1 = _rows(regressor, motion)
    noisy = _motion(
        record.t, positions + rng.normal(size=positions.shape) * noise.q,
        record.v + rng.normal(size=record.v.shape) * noise.v,
        None if accel is None else accel + rng.normal(size=accel.shape) * noise.a,
        record.tau, pre, routes,
    )  # fmt: skip
    A2, y2 = _rows(regressor, noisy)
    dA1, dy1 = A2 - A1, y2 - y1
    holdable = np.array([u.kind == "inertial" for u in regressor.unknowns])
    if smoothing_s is not None:
        post = SmoothingDifferentiator(float(smoothing_s), record.dt_s) if smoothing_s else None
        selection = "L2: none, as given" if post is None else (
            f"L2: sigma {1e3 * post.sigma_s:.3g} ms, as given"
        )  # fmt: skip
    else:
        post, selection = _select(record, regressor, A1, y1, dA1, dy1, holdable)
    A, y, dA, dy = (_post(post, x) for x in (A1, y1, dA1, dy1))
    excitation = check_excitation(
        A.reshape(-1, A.shape[2]), regressor.names, holdable, record.source or None
    )
    fit = solve(A, y, excitation.free, regressor.nominal, _lag(post))
    bias = noise_bias(A, dA, dy, fit, excitation.free)
    fitted = FilteredMotion(
        t=motion.t if post is None else motion.t[post.edge : motion.t.size - post.edge],
        q=_post(post, motion.q), v=_post(post, motion.v), a=_post(post, motion.a),
        tau=_post(post, motion.tau),
        index=motion.index if post is None else motion.index[post.edge : -post.edge],
    )  # fmt: skip
    return IdentificationResult(
        robot=robot, record=record, regressor=regressor, motion=fitted, fit=fit, bias=bias,
        excitation=excitation, differentiator=pre, equation_filter=post, routes=routes,
        noise=noise, smoothing_selection=selection, A=A, y=y,
    )  # fmt: skip


def _motion(t, q, v, a, tau, pre, routes) -> FilteredMotion:
    """The series the rows are built from: L1-filtered, or the record's own with q''."""
    if pre is None:
        return FilteredMotion(t, q, v, a, tau, np.arange(t.size))
    return filter_motion(t, q, v, tau, pre, routes)


def _rows(regressor: Regressor, motion: FilteredMotion) -> tuple[np.ndarray, np.ndarray]:
    return regressor.build(
        configurations(regressor.robot, motion.q), motion.v, motion.a, motion.tau, motion.q
    )


def _post(post: SmoothingDifferentiator | None, x: np.ndarray) -> np.ndarray:
    """L2 applied along time (nothing for None)."""
    return x if post is None else post.apply(x)


def _lag(post: SmoothingDifferentiator | None, stride: int = 1) -> int:
    """The residuals' correlation length in rows: L2's width (L1's few samples without)."""
    if post is None:
        return max(1, int(round(LAG_SIGMAS * PRE_SIGMA_SAMPLES / stride)))
    return max(1, int(round(LAG_SIGMAS * post.sigma_s / post.dt_s / stride)))


def _candidates(record: MotionRecord) -> list[float]:
    """The candidate sigmas of L2 [s]: 0, then a geometric series up to
    :data:`MAX_KERNEL_FRACTION` of the record."""
    dt = record.dt_s
    out, sigma = [0.0], SMALLEST_SIGMA_SAMPLES * dt
    while 2 * SmoothingDifferentiator(sigma, dt).edge + 1 <= MAX_KERNEL_FRACTION * record.n_samples:
        out.append(sigma)
        sigma *= SMOOTHING_GROWTH
    return out


def _select(record, regressor, A1, y1, dA1, dy1, holdable):
    """L2 (see the module docstring) and a sentence on how it was chosen."""
    tried: list[_Candidate] = []
    for sigma in _candidates(record):
        post = SmoothingDifferentiator(sigma, record.dt_s) if sigma else None
        A, y, dA, dy = (_post(post, x) for x in (A1, y1, dA1, dy1))
        stride = max(1, A.shape[0] // SELECTION_ROWS)
        A, y, dA, dy = (x[::stride] for x in (A, y, dA, dy))
        excitation = check_excitation(
            A.reshape(-1, A.shape[2]), regressor.names, holdable, record.source or None
        )
        fit = solve(A, y, excitation.free, regressor.nominal, _lag(post, stride))
        bias = noise_bias(A, dA, dy, fit, excitation.free)
        candidate = _Candidate(post, _worst_bias(regressor, fit, bias))
        what = "none" if post is None else f"sigma {1e3 * sigma:.3g} ms"
        if candidate.worst <= 1.0:
            return (
                post,
                f"L2: {what}, the least filtering whose estimated noise bias is within the targets",
            )
        tried.append(candidate)
    best = min(tried, key=lambda c: c.worst)
    what = "none" if best.post is None else f"sigma {1e3 * best.post.sigma_s:.3g} ms"
    return best.post, (
        f"L2: {what}, the least biased of the candidates; its estimated noise bias "
        f"is {best.worst:.1f}x the target (WARNING: a longer motion or a less noisy sensor "
        "would help)"
    )


def _worst_bias(regressor: Regressor, fit: Fit, bias: np.ndarray) -> float:
    """The largest ratio of a noise bias to its target (stiffness, damping, masses
    relative; rest positions absolute)."""
    worst = 0.0
    x = fit.x
    for j, unknown in enumerate(regressor.unknowns):
        name = unknown.name
        if name.endswith((".stiffness", ".damping", ".mass", ".m")):
            scale = max(abs(x[j]), abs(unknown.nominal), 1e-12)
            worst = max(worst, abs(bias[j]) / (BIAS_TARGET * scale))
        elif name.endswith(".spring_offset"):
            k, bk = x[j - 2], bias[j - 2]
            if abs(k) > 1e-12:
                rest_bias = bias[j] / k - x[j] * bk / k**2
                worst = max(worst, abs(rest_bias) / REST_BIAS_TARGET_RAD)
    return worst
