"""The section cost that a controller's settings resolve to on one robot and task.

The paper's two terms always; posture and joint-velocity regularisation where the task
leaves joints undetermined (more motors than task outputs: a redundant arm), the
static-equilibrium effort reference where gravity or springs load the motors. The terms
themselves are written once, in :mod:`~predictive_control.problem.costs`; this module only
decides which apply and with what weights.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import SettingsError
from ..model.dynamics import PartitionedDynamics
from ..problem.costs import SectionCost, Weights
from ..task.tracking_task import TrackingTask
from .settings import RecedingHorizonSettings

DEFAULT_W_POSTURE = 1.0
"""Posture weight w_q [1/rad] of a redundant arm when the settings leave it open."""
DEFAULT_W_VELOCITY = 0.3
"""Joint-velocity weight w_v [s/rad] of a redundant arm when the settings leave it open
(capped per joint by :data:`MAX_VELOCITY_MODE_RATE`)."""
MAX_VELOCITY_MODE_RATE = 200.0
"""Largest rate [1/s] of the optimal mode that the default velocity weight adds on a
joint. Against the effort term, w_v^2 q'^2 + w_tau^2 (H_ii q'')^2 has the mode
q ~ e^(lambda t) with lambda = w_v / (w_tau H_ii): on a light wrist (the xArm7's last
link, H_ii = 1.4e-4 kg m^2) 2100 1/s, which needs segments of 10 ms or less
(:data:`~predictive_control.control.multisegment_settings.MAX_SEGMENT_GROWTH`). The default w_v,i
is therefore min(w_v, rate w_tau H_ii) with H_ii at the neutral configuration: the
xArm7 then runs at the default 16 segments (1.2 ms per section, 0.006 mm RMS on a 5 cm
half circle), the UR10's wrist_3 gets 0.105 instead of 0.3 (the same 0.030 mm RMS; its
solve time 7.9x the 3DoF benchmark's instead of 10.3x); the UR5's and Panda's weights are
unchanged."""


def is_redundant(dynamics: PartitionedDynamics, task: TrackingTask) -> bool:
    """More independent motors than task outputs: the task leaves joints undetermined."""
    return dynamics.n_inputs > task.dim


def resolve_cost(
    settings: RecedingHorizonSettings,
    dynamics: PartitionedDynamics,
    task: TrackingTask,
    terminal_weight_s: float = 0.0,
) -> SectionCost:
    """The section cost of these settings on this robot and task (module docstring)."""
    redundant = is_redundant(dynamics, task)
    w_q = settings.w_posture
    if w_q is None:
        w_q = DEFAULT_W_POSTURE if redundant else 0.0
    w_v = settings.w_velocity
    velocity_weights = None
    if w_v is None:
        w_v = DEFAULT_W_VELOCITY if redundant else 0.0
        if w_v > 0:
            inertia = np.diag(dynamics.mass_matrix(dynamics.robot.neutral()))
            velocity_weights = np.minimum(w_v, MAX_VELOCITY_MODE_RATE * settings.w_tau * inertia)
    static = settings.static_effort
    if static is None:
        static = dynamics.static_force_varies
    if static and settings.torque_evaluation == "linear":
        raise SettingsError(
            "torque_evaluation",
            "linear",
            "the linear torque evaluation reads tau from the effort rows, which hold "
            "tau - tau_s(q) with static_effort; use 'planned' or static_effort=False",
        )
    reference = None
    if settings.posture_reference is not None:
        reference = np.asarray(settings.posture_reference, dtype=float)
        if reference.shape != (dynamics.model.nq,):
            raise SettingsError(
                "posture_reference",
                settings.posture_reference,
                f"needs {dynamics.model.nq} values (one per coordinate)",
            )
    weights = Weights(
        settings.w_r, settings.w_tau, w_q, w_v, bool(static), float(terminal_weight_s)
    )
    cost = SectionCost.uniform(weights, dynamics.nv, reference)
    if velocity_weights is not None:
        cost = replace(cost, velocity_weights=velocity_weights)
    return cost
