"""Actuator torque limits: the box |tau_j| <= tau_max,j, hard for the applied torque, known
to the plan through an active set.

The limits come from the robot file (``Robot.motor_limits``: a URDF's ``<limit effort>``,
an MJCF motor's ranges; absent: unlimited) and may be overridden per joint (settings
``torque_limits``, the command line's ``--torque-limit JOINT=N``). Both are joint torques
[N m]; a motor whose column of H has one nonzero entry g (an MJCF gear) has the input
limit |tau| <= limit / |g|. The applied torque is clipped to the box, so it never leaves
it, by construction.

The multi-segment plan sees the box through an active set (:class:`ActiveSet`): where a
plan's torque of motor j leaves the box on segment k, the next plan of the section adds
the penalty rows ``w_lim (tau_j - tau_target)`` with the target on the box's edge to that
segment (:mod:`~predictive_control.problem.costs`, limit rows), and drops them again where
the penalised torque comes back inside (for a binding bound the penalised optimum lies
just beyond the edge: the sign of tau - target is that of the bound's multiplier).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import NumericalError, SettingsError
from ..model.motor_limits import effort_unit
from ..model.robot import Robot

ENTER_TOL = 1e-3
"""A planned torque counts as beyond the limit when it exceeds it by this fraction."""
LEAVE_TOL = 1e-3
"""An active segment is released when its mean penalised torque is this fraction inside."""
OVERRIDE_SOURCE = "torque_limits setting (--torque-limit)"
"""The source of a limit given by the settings rather than the robot file."""


@dataclass(frozen=True, eq=False)
class TorqueLimits:
    """|tau_i| <= upper_i per motor (inf: unlimited).

    Attributes:
        upper: Limit of each motor's input (column of H), shape (m,) [N m for a motor
            with gear 1; joint torque / |gear| otherwise].
        joints: The joint each motor drives (None for a motor of a general H).
        gears: Joint torque per unit input of each motor (its column's one entry; 1 for
            a motor of a general H).
        sources: Where each finite limit comes from (empty for unlimited motors).
        units: Each limit's unit at its joint ("N m"; "N" on a prismatic joint).
    """

    upper: np.ndarray
    joints: tuple[str | None, ...]
    gears: tuple[float, ...] = ()
    sources: tuple[str, ...] = ()
    units: tuple[str, ...] = ()

    @classmethod
    def of(cls, robot: Robot, overrides: Mapping[str, float] | None = None) -> TorqueLimits:
        """The robot file's limits, overridden by joint name (both joint torques [N m]).

        Raises:
            SettingsError: An override names no motor-driven joint.
        """
        H = robot.H
        names = robot.joint_names_by_velocity
        file_limits = {m.joint: m for m in robot.motor_limits}
        model = robot.model
        joints, gears, sources, units = [], [], [], []
        upper = np.full(H.shape[1], math.inf)
        for i in range(H.shape[1]):
            rows = np.flatnonzero(H[:, i])
            gear = float(abs(H[rows[0], i])) if rows.size == 1 else 1.0
            joint = names[rows[0]] if rows.size == 1 else None
            joints.append(joint)
            gears.append(gear)
            axis = model.joints[model.getJointId(joint)] if joint is not None else None
            units.append(effort_unit(axis) if axis is not None else "N m")
            limit = file_limits.get(joint) if joint is not None else None
            if limit is not None:
                upper[i] = limit.joint_torque / gear
            sources.append(limit.source if limit is not None else "")
        for joint, value in (overrides or {}).items():
            if joint not in joints:
                driven = ", ".join(j for j in joints if j) or "none"
                raise SettingsError(
                    "torque_limits",
                    f"{joint}={value}",
                    f"{joint!r} is not a motor-driven joint (motor-driven: {driven})",
                )
            i = joints.index(joint)
            upper[i] = float(value) / gears[i]
            sources[i] = OVERRIDE_SOURCE
        upper.setflags(write=False)
        return cls(upper, tuple(joints), tuple(gears), tuple(sources), tuple(units))

    @property
    def joint_torque(self) -> np.ndarray:
        """Each motor's limit at its joint, |gear| x upper [N m], shape (m,)."""
        gears = np.array(self.gears) if self.gears else np.ones(self.upper.size)
        return gears * self.upper

    @cached_property
    def any(self) -> bool:
        """Whether some motor is limited."""
        return bool(np.any(np.isfinite(self.upper)))

    def clip(self, tau: np.ndarray) -> np.ndarray:
        """tau clipped to the box [N m]."""
        if not self.any:
            return tau
        return np.clip(tau, -self.upper, self.upper)

    def describe(self) -> str:
        """e.g. ``A1 33 N m, knee 195.2 N m (|u| <= 12.2 x gear 16)``."""
        items = []
        for i, (joint, bound) in enumerate(zip(self.joints, self.joint_torque)):
            if not math.isfinite(bound):
                continue
            gear = self.gears[i] if self.gears else 1.0
            unit = self.units[i] if self.units else "N m"
            text = f"{joint or f'motor {i}'} {bound:g} {unit}"
            if gear != 1.0:
                text += f" (|u| <= {self.upper[i]:g} x gear {gear:g})"
            if self.sources and self.sources[i] == OVERRIDE_SOURCE:
                text += " (set by --torque-limit)"
            items.append(text)
        return ", ".join(items) or "none"


class ActiveSet:
    """Which (segment, motor) pairs of a section carry the limit penalty, and its target.

    Args:
        limits: The torque limits.
        segments: Number of segments K.
        weight: Penalty weight w_lim [1/(N m)].
    """

    def __init__(self, limits: TorqueLimits, segments: int, weight: float):
        self.limits = limits
        m = limits.upper.size
        self.sign = np.zeros((segments, m))
        """+1 (upper bound active), -1 (lower) or 0 per segment and motor."""
        self.weight = weight
        self._upper = np.where(np.isfinite(limits.upper), limits.upper, 0.0)

    @property
    def empty(self) -> bool:
        return not np.any(self.sign)

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(weight, target) of the limit rows, shapes (K, m)."""
        active = self.sign != 0
        return self.weight * active, self.sign * self._upper[None, :]

    def holds(self, samples: np.ndarray, sign: np.ndarray | None = None) -> bool:
        """Whether a plan's torque stays in the box on every free pair (a pair the set
        does not hold: sign 0), to ``ENTER_TOL``; the held pairs are not looked at.

        Args:
            samples: The plan's torque at a few times of each segment, shape (K, S, m).
            sign: The set the plan was made with, (K, m); default the current one.
        """
        sign = self.sign if sign is None else sign
        free = (sign == 0)[:, None, :]
        beyond = np.abs(samples) > self.limits.upper * (1 + ENTER_TOL)
        return not np.any(free & beyond)

    def update(self, samples: np.ndarray, multipliers: np.ndarray | None = None) -> bool:
        """Add the pairs whose planned torque leaves the box, drop the active ones whose
        penalised torque is back inside (with ``multipliers``: whose hard bound pushes
        the torque outward); True when the set changed.

        Args:
            samples: The plan's torque at a few times of each segment, shape (K, S, m).
            multipliers: With hard bounds (:mod:`~predictive_control.solvers.hard_torque`):
                each active bound's multiplier mu in the middle of its segment, (K, m).
                A hard bound holds the torque on the edge, so the mean cannot tell; the
                bound is dropped where sign x mu < 0.
        """
        if not self.sign.any() and np.all(
            np.abs(samples).max(axis=(0, 1)) <= self.limits.upper * (1 + ENTER_TOL)
        ):  # nothing active, nothing enters (most sections: two array operations)
            return False
        upper = self.limits.upper[None, :]
        finite = np.isfinite(upper)
        high = np.max(samples, axis=1)
        low = np.min(samples, axis=1)
        mean = np.mean(samples, axis=1)
        new = self.sign.copy()
        enter_hi = finite & (new == 0) & (high > upper * (1 + ENTER_TOL))
        enter_lo = finite & (new == 0) & (low < -upper * (1 + ENTER_TOL))
        new[enter_hi] = 1.0
        new[enter_lo & ~enter_hi] = -1.0
        if multipliers is None:
            leave = ((self.sign > 0) & (mean < upper * (1 - LEAVE_TOL))) | (
                (self.sign < 0) & (mean > -upper * (1 - LEAVE_TOL))
            )
        else:
            leave = self.sign * multipliers < 0
        new[leave] = 0.0
        changed = bool(np.any(new != self.sign))
        self.sign = new
        return changed


def settle(
    plan,
    changed: Callable[[object], bool],
    resolve: Callable[[], object],
    iterations: int,
    box: ActiveSet | None = None,
) -> tuple[object, int]:
    """Re-plan a section while its active sets change, at most ``iterations`` times.

    Args:
        plan: The section's first plan (made with the sets as they are).
        changed: Updates the sets from a plan; True when one changed.
        resolve: Plans the section again with the updated sets (may raise
            :class:`~predictive_control.errors.NumericalError`: the last plan is kept).
        iterations: The cap on re-plans.
        box: With hard torque bounds: the torque limits' active set. A section whose
            sets have not settled by the cap (the hard set can alternate between a bound
            held over whole segments, whose multipliers push outward, and no bound, whose
            torque leaves the box) keeps the last of its plans whose free torque stayed in
            the box (:meth:`ActiveSet.holds`) and the set it was made with, when its last
            plan leaves the box. None: the last plan is kept.

    Returns:
        (the plan kept, how many re-plans were made).
    """
    sign = None if box is None else box.sign.copy()
    inside = None
    replans = 0
    for _ in range(iterations):
        if box is not None and box.holds(plan.torque_samples(), sign):
            inside = (plan, sign)
        if not changed(plan):
            return plan, replans
        replans += 1
        try:
            plan = resolve()
        except NumericalError:
            break
        sign = None if box is None else box.sign.copy()
    if box is None:
        return plan, replans
    if inside is not None and not box.holds(plan.torque_samples(), sign):
        plan, sign = inside
    box.sign = sign.copy()
    return plan, replans
