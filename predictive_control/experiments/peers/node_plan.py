"""What the node-based MPC peers (Crocoddyl, acados) share: the plan of the latest
re-plan, node states and controls, and the times of the re-plans."""

from __future__ import annotations

import numpy as np

from ...control.contract import ControllerBase


class NodePlanController(ControllerBase):
    """A receding-horizon peer whose plan is node states xs (N+1, 2f) and controls us
    (N, m) from a start time; subclasses re-plan and set them."""

    def _forget_plan(self, t0: float) -> None:
        """No plan yet and no re-plans (for ``reset``): the first plan starts at t0 [s]."""
        self._xs: np.ndarray | None = None
        self._us: np.ndarray | None = None
        self._t_plan = t0
        self._section_times: list[float] = []
        self._solve_times: list[float] = []

    def _record_replan(self, t: float, wall_s: float) -> None:
        """One re-plan at section time t [s] that took wall_s [s] of wall time."""
        self._section_times.append(t)
        self._solve_times.append(wall_s)

    @property
    def section_times(self) -> list[float]:
        """Start times of the re-plans so far [s]."""
        return self._section_times

    @property
    def solve_times(self) -> list[float]:
        """Wall time of each whole re-plan call [s] (references, warm start, the solver,
        reading the plan)."""
        return self._solve_times

    def plan(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(start time [s], states (N+1, 2f), controls (N, m)) of the current plan."""
        if self._xs is None:
            raise RuntimeError("no plan yet: call update() first")
        return self._t_plan, self._xs.copy(), self._us.copy()


__all__ = ["NodePlanController"]
