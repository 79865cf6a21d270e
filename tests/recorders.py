"""A controller wrapper for tests that look at what the closed loop applied."""

from __future__ import annotations

import numpy as np

from predictive_control.control.contract import ControllerBase


class Recorder(ControllerBase):
    """Passes a controller through and keeps every plan it applied (``applied``) and
    every (stage time, applied plan, torque) it was asked for (``calls``)."""

    def __init__(self, controller):
        self.controller, self.name = controller, controller.name
        self.applied, self.calls = [], []

    def reset(self, t0, q, v):
        self.controller.reset(t0, q, v)

    def update(self, t, q, v, acceleration):
        self.controller.update(t, q, v, acceleration)

    def torque(self, t, q, v):
        tau = self.controller.torque(t, q, v)
        applied = self.controller._applied
        if applied is not None and (not self.applied or self.applied[-1] is not applied):
            self.applied.append(applied)
        self.calls.append((t, applied, np.array(tau)))
        return tau

    section_times = property(lambda self: self.controller.section_times)
    solve_times = property(lambda self: self.controller.solve_times)
