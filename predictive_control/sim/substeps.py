"""Sub-steps for stiff arms: how finely a plant must step to resolve the arm's fastest mode.

Classical RK4 multiplies a mode x' = lambda x by R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24
per step, z = h lambda. It is stable while |R(z)| <= 1: down to z = -2.785 on the
negative real axis (:data:`RK4_REAL_STABILITY`), to |z| = 2.83 on the imaginary axis. It
is accurate for much less: R(z) - e^z ~ -z^5 / 120, a relative error of 2.6e-4 per step
at |z| = 0.5. A stiff spring or a damper on a light link (a flexible link lumped into
short bars, :mod:`~predictive_control.model.flexible_link`) has modes of 1e4 1/s, beyond
what a 1 ms step can integrate; such a plant divides each step h into n equal sub-steps
with

    (h / n) |lambda_max| <= MAX_SUBSTEP_RATE,

lambda_max the fastest mode of the arm linearised with the torque given
(:func:`~predictive_control.model.passive_modes.fastest_free_mode`: the motors are not
held, the plant's modes are the whole arm's). The mode is found at the start and again
every :data:`RECHECK_INTERVAL_S` of simulated time (the inertia the springs see changes
with the configuration); n never falls within a run (:class:`ModeWatch`). Where
h |lambda_max| <= MAX_SUBSTEP_RATE already (every arm of the paper's benchmark and of the
suites, at h = 1 ms), n = 1 and the plant is the one step of before, bit for bit.

An integrator implicit in the velocity (MuJoCo's implicit Euler) takes the dampers
implicitly and the springs explicitly: its sub-steps resolve the position block's rate
instead (:attr:`~predictive_control.model.passive_modes.FreeMode.position_rate`; the
semi-implicit update is stable for an undamped oscillator while h omega < 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.passive_modes import fastest_free_mode
from ..model.robot import Robot

MAX_SUBSTEP_RATE = 0.5
"""Largest h |lambda| of a plant (sub-)step: RK4's per-step error on the fastest mode is
then below |z|^5 / 120 = 2.6e-4 of it (an overdamped mode decays by e^-0.5 a step, so the
errors add up to ~6.6e-4 of its amplitude), a fifth of its real-axis stability limit."""

RK4_REAL_STABILITY = 2.785
"""RK4's stability limit on the negative real axis, |R(-2.785)| = 1 (for reference in
messages: a plant step beyond it diverges on that mode)."""

RECHECK_INTERVAL_S = 0.05
"""Simulated time between two checks of the fastest mode along a run [s]."""


def substeps_for(rate_per_s: float, dt_s: float, bound: float = MAX_SUBSTEP_RATE) -> int:
    """Sub-steps n of a step ``dt_s`` [s] for a mode of ``rate_per_s`` [1/s]: the least
    n >= 1 with (dt_s / n) rate <= bound."""
    if not (math.isfinite(rate_per_s) and rate_per_s > 0):
        return 1
    return max(1, math.ceil(dt_s * rate_per_s / bound))


@dataclass(frozen=True)
class SubSteps:
    """What a plant did with its step: the integrator, the sub-steps and why.

    Attributes:
        integrator: "rk4" or MuJoCo's "implicitfast".
        count: Sub-steps per plant step n.
        dt_s: The plant step h [s].
        rate_per_s: The arm's fastest mode [1/s] (the largest seen in the run); RK4's
            sub-steps resolve it: (h / n) rate <= bound.
        position_rate_per_s: The position block's rate [1/s], which the implicit
            integrator's sub-steps resolve instead: (h / n) position rate <= bound.
        bound: :data:`MAX_SUBSTEP_RATE`.
        fixed: Whether n was given rather than chosen by the rule.
    """

    integrator: str
    count: int
    dt_s: float
    rate_per_s: float
    position_rate_per_s: float = 0.0
    bound: float = MAX_SUBSTEP_RATE
    fixed: bool = False

    @property
    def substep_s(self) -> float:
        """h / n [s]."""
        return self.dt_s / self.count

    @property
    def is_plain(self) -> bool:
        """One RK4 step per plant step: nothing to say."""
        return self.integrator == "rk4" and self.count == 1

    def describe(self) -> str:
        """One line, e.g. ``the plant's fastest mode, 17491 1/s, needs 35 RK4 sub-steps of
        28.6 us per 1 ms step (h |lambda| <= 0.5)``."""
        step = f"{1e6 * self.substep_s:.3g} us per {1e3 * self.dt_s:g} ms step"
        rate = f"{self.rate_per_s:.0f} 1/s"
        if self.fixed:
            name = "RK4" if self.integrator == "rk4" else f"MuJoCo {self.integrator}"
            return (
                f"the plant takes {self.count} {name} sub-step(s) of {step} (given); its "
                f"fastest mode ({rate}) gives h |lambda| = "
                f"{self.substep_s * self.rate_per_s:.2g} per sub-step"
            )
        if self.integrator != "rk4":
            return (
                f"the plant's fastest mode, {rate}, is too fast for RK4 at "
                f"{1e3 * self.dt_s:g} ms (h |lambda| > {self.bound:g}): MuJoCo's "
                f"{self.integrator} integrator (implicit in the dampers), {self.count} "
                f"sub-step(s) of {step} for the springs' {self.position_rate_per_s:.0f} 1/s"
            )
        return (
            f"the plant's fastest mode, {rate}, needs {self.count} RK4 sub-steps of {step} "
            f"(h |lambda| <= {self.bound:g})"
        )

    def meta(self) -> dict[str, object]:
        """For a result's meta (``plant_integration``)."""
        return {
            "integrator": self.integrator,
            "substeps": self.count,
            "substep_s": self.substep_s,
            "fastest_mode_per_s": self.rate_per_s,
            "position_rate_per_s": self.position_rate_per_s,
            "max_substep_rate": self.bound,
            "fixed": self.fixed,
            "plain": self.is_plain,
            "description": self.describe(),
        }


class ModeWatch:
    """The plant robot's fastest mode along a run: found at a first state, checked again
    every :data:`RECHECK_INTERVAL_S`, the largest seen kept (a workspace of one plant).

    Args:
        robot: The plant robot.
        q, v, tau: The state and torque the first check linearises at.
        recheck_s: Simulated time between checks [s] (inf: the first check only).
    """

    def __init__(
        self,
        robot: Robot,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        recheck_s: float = RECHECK_INTERVAL_S,
    ):
        self.robot = robot
        self.recheck_s = recheck_s
        self.rate_per_s = 0.0
        """Largest rate seen [1/s] (:attr:`FreeMode.rate`)."""
        self.position_rate_per_s = 0.0
        """Largest position-block rate seen [1/s] (:attr:`FreeMode.position_rate`)."""
        self._linearise(q, v, tau)
        self._next_s = -math.inf  # (the run's first state is checked at its first step)
        self._last_s = -math.inf

    def due(self, t: float) -> bool:
        """Whether a check is due at simulated time t [s] (also when t is before the last
        check: a new run of the same plant)."""
        return t >= self._next_s or t < self._last_s

    def check(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        """Linearise at (q, v, tau) and keep the larger rates; the next check is due
        ``recheck_s`` after t (a state that is not finite is not linearised: the
        simulator's divergence check reports it)."""
        self._next_s, self._last_s = t + self.recheck_s, t
        self._linearise(q, v, tau)

    def _linearise(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.all(np.isfinite(tau))):
            return
        mode = fastest_free_mode(self.robot, q, v, tau)
        self.rate_per_s = max(self.rate_per_s, mode.rate)
        self.position_rate_per_s = max(self.position_rate_per_s, mode.position_rate)


__all__ = [
    "MAX_SUBSTEP_RATE",
    "RECHECK_INTERVAL_S",
    "RK4_REAL_STABILITY",
    "ModeWatch",
    "SubSteps",
    "substeps_for",
]
